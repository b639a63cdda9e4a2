"""Reference trajectories (closed form, four derivatives) and their source."""

from bikebot_drake.trajectories.library import (
    Circle,
    FigureEight,
    Line,
    Rest,
    SmoothFigureEight,
    SpeedProfileLine,
    Trajectory,
)
from bikebot_drake.trajectories.source import REFERENCE_NAMES, TrajectorySource

__all__ = [
    "Circle",
    "FigureEight",
    "Line",
    "Rest",
    "REFERENCE_NAMES",
    "SmoothFigureEight",
    "SpeedProfileLine",
    "Trajectory",
    "TrajectorySource",
]

"""TrajectorySource (trajectories/source.py) against its docstring: one
output "reference" of 10, time only, equal to the trajectory's own
reference vector on the compiled and the generic path (docs/testing.md)."""

import numpy as np
import pytest

from bikebot_drake.trajectories.library import Circle, FigureEight, Line, Rest, SpeedProfileLine
from bikebot_drake.trajectories.source import REFERENCE_NAMES, TrajectorySource


@pytest.mark.parametrize(
    "traj",
    [
        Circle(radius=5.0, speed=2.0),
        FigureEight(radius=4.0, speed=2.1),
        Line(heading=0.3),
        SpeedProfileLine(),
        Rest(),
    ],
    ids=lambda t: type(t).__name__,
)
def test_the_output_is_the_trajectorys_reference_vector_at_the_contexts_time(traj):
    src = TrajectorySource(traj)
    assert src.num_input_ports() == 0 and src.num_output_ports() == 1
    port = src.get_output_port()
    assert port.get_name() == "reference" and port.size() == len(REFERENCE_NAMES) == 10
    ctx = src.CreateDefaultContext()
    for t in (0.0, 1.3, 17.9, 40.0):
        ctx.SetTime(t)
        np.testing.assert_allclose(port.Eval(ctx), traj.reference_vector(t), rtol=1e-12, atol=1e-12)


def test_a_non_trajectory_is_a_type_error_naming_it():
    with pytest.raises(TypeError, match=r"^TrajectorySource needs a Trajectory, got dict$"):
        TrajectorySource({"radius": 4.0})

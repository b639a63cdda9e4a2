"""The bikebot plant: its equations (written once) and its Drake systems."""

from bikebot_drake.plant import equations
from bikebot_drake.plant.bikebot import (
    ACTUATION_NAMES,
    ACTUATION_UNITS,
    DERIVED_NAMES,
    STATE_NAMES,
    STATE_UNITS,
    BikebotPlant,
    BikebotPlant_,
    BikebotSignals,
    BikebotSignals_,
    BikebotState,
)
from bikebot_drake.plant.whipple import WhippleModel, WhippleParams, WhipplePlant, WhipplePlant_

__all__ = [
    "ACTUATION_NAMES",
    "ACTUATION_UNITS",
    "DERIVED_NAMES",
    "STATE_NAMES",
    "STATE_UNITS",
    "BikebotPlant",
    "BikebotPlant_",
    "BikebotSignals",
    "BikebotSignals_",
    "BikebotState",
    "WhippleModel",
    "WhippleParams",
    "WhipplePlant",
    "WhipplePlant_",
    "equations",
]

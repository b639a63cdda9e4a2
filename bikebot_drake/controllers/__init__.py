"""Controllers: the EIC tracking-and-balance controller C (and, later, the
gyrobalancer controllers and the switch supervisor)."""

from bikebot_drake.controllers.eic import PAPER_PERIOD, EicController, EicController_, EicDiagnostics
from bikebot_drake.controllers.eic_laws import (
    DIAGNOSTIC_NAMES,
    DIAGNOSTIC_UNITS,
    V_MIN,
    BemInfeasibleError,
    EicError,
    EicGains,
    LowSpeedError,
    NonFiniteInputError,
)

__all__ = [
    "DIAGNOSTIC_NAMES",
    "DIAGNOSTIC_UNITS",
    "PAPER_PERIOD",
    "V_MIN",
    "BemInfeasibleError",
    "EicController",
    "EicController_",
    "EicDiagnostics",
    "EicError",
    "EicGains",
    "LowSpeedError",
    "NonFiniteInputError",
]

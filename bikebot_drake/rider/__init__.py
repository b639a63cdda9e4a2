"""The bikebot-rider model (Eqs. 3-4) and its EIC control (Eqs. 9-10).

:mod:`~bikebot_drake.rider.derivation` (sympy, dev only) derives the roll
dynamics; :mod:`~bikebot_drake.rider.equations` holds the closed forms;
:mod:`~bikebot_drake.rider.plant`, :mod:`~bikebot_drake.rider.eic` and
:mod:`~bikebot_drake.rider.trunk` are the Drake systems and laws;
:mod:`~bikebot_drake.rider.scenarios` runs the "8" with and without rider.
The package never imports sympy at runtime.
"""

from bikebot_drake.rider import equations
from bikebot_drake.rider.equations import STATE_NAMES, STATE_UNITS, check_rider
from bikebot_drake.rider.plant import BikebotRiderPlant, BikebotRiderPlant_

__all__ = [
    "STATE_NAMES",
    "STATE_UNITS",
    "BikebotRiderPlant",
    "BikebotRiderPlant_",
    "check_rider",
    "equations",
]

"""bikebot-drake: the gyro-balanced autonomous bikebot of Han, Yi et al.
(J. Dyn. Sys., Meas., Control, DOI 10.1115/1.4063014) in Drake.

Where things live:
    params        BikebotParams (Table 1, SI units)
    plant/        the equations (written once) and BikebotPlant
    trajectories/ reference trajectories and their Drake source
    scenarios/    runnable studies (open-loop fall, ...)
    cli           the ``bikebot`` command
"""

from bikebot_drake.params import BikebotParams
from bikebot_drake.plant import BikebotPlant, BikebotPlant_, BikebotState

__all__ = ["BikebotParams", "BikebotPlant", "BikebotPlant_", "BikebotState"]
__version__ = "0.1.0"

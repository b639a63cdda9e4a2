"""bikebot-drake: the gyro-balanced autonomous bikebot of Han, Yi et al.
(J. Dyn. Sys., Meas., Control, DOI 10.1115/1.4063014) in Drake.

Where things live:
    params        BikebotParams (Table 1, SI units)
    plant/        the equations (written once) and BikebotPlant
    trajectories/ reference trajectories and their Drake source
    controllers/  controllers C, C-bar, the gyro's stationary law and the supervisor
    simulation    the closed loop: SimulationConfig, build_diagram, simulate
    analysis/     linearization, eigenvalues, regions of attraction, switching speeds
    scenarios/    runnable studies (open-loop fall, tracking study, C against C-bar)
    rider/        the bikebot-rider model and its scenario
    viz/          figures, diagram graphs and the Meshcat animation (top layer)
    cli           the ``bikebot`` command
See docs/architecture.md for who imports whom.
"""

from bikebot_drake.params import BikebotParams
from bikebot_drake.plant import BikebotPlant, BikebotPlant_, BikebotState

__all__ = ["BikebotParams", "BikebotPlant", "BikebotPlant_", "BikebotState"]
__version__ = "0.1.0"

"""bikebot-drake: the gyro-balanced autonomous bikebot of Han, Yi et al.
(J. Dyn. Sys., Meas., Control, DOI 10.1115/1.4063014) in Drake.

    from bikebot_drake import SimulationConfig, build_diagram, run
    result = run(config=SimulationConfig(scenario="figure8", radius=6.0, speed=2.1))

Where things live (docs/architecture.md has the map):
    params        BikebotParams (Table 1, SI units)
    plant/        the equations (written once), the Model interface, the plants
    rider/        the rider's model, its EIC law and its trunk drivers
    controllers/  the control laws (pure, batched) and the one SampledLaw system
    loop/         build_diagram(config) and run(config=...): the closed loop, once
    trajectories/ reference trajectories and their Drake source
    analysis/     linearization, eigenvalues, regions of attraction, SOS
    scenarios/    studies built on run (open-loop fall, C vs C-bar, tracking study)
    viz/          figures, diagram graphs and the Meshcat animation (top layer)
    cli           the ``bikebot`` command
See docs/architecture.md for who imports whom.
"""

from bikebot_drake.controllers import (
    EicController,
    EicGains,
    EicLaw,
    GyroBalancerController,
    GyroLaw,
    Law,
    SampledLaw,
    SupervisorLaw,
    SwitchConfig,
    SwitchSupervisor,
)
from bikebot_drake.controllers.gyro_laws import OrbitGains
from bikebot_drake.loop.build import build_diagram
from bikebot_drake.loop.integrator import IntegratorConfig
from bikebot_drake.loop.run import Result, run
from bikebot_drake.params import BikebotParams
from bikebot_drake.plant import BikebotPlant, BikebotPlant_, BikebotState
from bikebot_drake.plant.bikebot import RiderlessModel
from bikebot_drake.plant.model import Model, PlantSystem
from bikebot_drake.rider.plant import BikebotRiderPlant, RiderModel
from bikebot_drake.rider.scenarios import RiderConfig
from bikebot_drake.scenarios.open_loop import OpenLoopConfig
from bikebot_drake.sensors import SensorConfig
from bikebot_drake.simulation import SimulationConfig

__all__ = [
    "BikebotParams",
    "BikebotPlant",
    "BikebotPlant_",
    "BikebotRiderPlant",
    "BikebotState",
    "EicController",
    "EicGains",
    "EicLaw",
    "GyroBalancerController",
    "GyroLaw",
    "IntegratorConfig",
    "Law",
    "Model",
    "OpenLoopConfig",
    "OrbitGains",
    "PlantSystem",
    "Result",
    "RiderConfig",
    "RiderModel",
    "RiderlessModel",
    "SampledLaw",
    "SensorConfig",
    "SimulationConfig",
    "SupervisorLaw",
    "SwitchConfig",
    "SwitchSupervisor",
    "build_diagram",
    "run",
]
__version__ = "0.1.0"

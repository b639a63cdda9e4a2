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

import importlib

#: name -> the module it is imported from, on first use (PEP 562): ``import
#: bikebot_drake`` (and so the ``bikebot`` command's start) does not load
#: Drake; the first ``bikebot_drake.run`` or ``from bikebot_drake import run``
#: does. The command needs this: Ctrl-C during the seconds Drake's import
#: takes on a loaded machine would otherwise end in a traceback from the
#: middle of pydrake (and an ImportError), before the command's own handler
#: (``cli.main``: one line, exit 130) exists.
_LAZY = {
    "EicController": "bikebot_drake.controllers",
    "EicGains": "bikebot_drake.controllers",
    "EicLaw": "bikebot_drake.controllers",
    "GyroBalancerController": "bikebot_drake.controllers",
    "GyroLaw": "bikebot_drake.controllers",
    "Law": "bikebot_drake.controllers",
    "SampledLaw": "bikebot_drake.controllers",
    "SupervisorLaw": "bikebot_drake.controllers",
    "SwitchConfig": "bikebot_drake.controllers",
    "SwitchSupervisor": "bikebot_drake.controllers",
    "OrbitGains": "bikebot_drake.controllers.gyro_laws",
    "build_diagram": "bikebot_drake.loop.build",
    "IntegratorConfig": "bikebot_drake.loop.integrator",
    "Result": "bikebot_drake.loop.run",
    "run": "bikebot_drake.loop.run",
    "BikebotParams": "bikebot_drake.params",
    "BikebotPlant": "bikebot_drake.plant",
    "BikebotPlant_": "bikebot_drake.plant",
    "BikebotState": "bikebot_drake.plant",
    "RiderlessModel": "bikebot_drake.plant.bikebot",
    "Model": "bikebot_drake.plant.model",
    "PlantSystem": "bikebot_drake.plant.model",
    "BikebotRiderPlant": "bikebot_drake.rider.plant",
    "RiderModel": "bikebot_drake.rider.plant",
    "RiderConfig": "bikebot_drake.rider.scenarios",
    "OpenLoopConfig": "bikebot_drake.scenarios.open_loop",
    "SensorConfig": "bikebot_drake.sensors",
    "SimulationConfig": "bikebot_drake.simulation",
}


def __getattr__(name: str):
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'bikebot_drake' has no attribute {name!r}")


def __dir__():
    return sorted({*globals(), *_LAZY})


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

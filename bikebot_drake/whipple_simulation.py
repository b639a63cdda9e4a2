"""The riderless scenarios on the Whipple bicycle: a config (data), its
initial state and its metrics. The laws, the trajectories, the supervisor
and the metrics are those of :mod:`bikebot_drake.simulation`; only the plant
and the servo loops between it and the laws change
(:func:`bikebot_drake.loop.build.build_diagram`):

    config = WhippleConfig(scenario="figure8", radius=6.0, speed=2.1)
    result = run(config=config)
    result.metrics["steer_torque_max_Nm"]
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from bikebot_drake.controllers.steer_servo import (
    SERVO_DIAGNOSTIC_NAMES,
    SERVO_MEMORY_NAMES,
    ServoConfig,
)
from bikebot_drake.plant.bikebot import STATE_NAMES as BIKEBOT_STATE_NAMES
from bikebot_drake.plant.bikebot import BikebotState
from bikebot_drake.plant.whipple import (
    ACTUATION_NAMES as WHIPPLE_ACTUATION_NAMES,
)
from bikebot_drake.plant.whipple import (
    BICYCLES,
    DERIVED_NAMES,
    STATE_NAMES,
    WhippleModel,
    WhippleParams,
)
from bikebot_drake.simulation import SimulationConfig


@dataclass(frozen=True)
class WhippleConfig(SimulationConfig):
    """A :class:`SimulationConfig` run on the Whipple bicycle.

    Args (beyond SimulationConfig's):
        bicycle: "bikebot" (Table 1 mapped by
            :func:`bikebot_drake.plant.whipple.bikebot`; the controllers
            believe ``params``, the plant is its dynamic counterpart) or
            "benchmark" (Meijaard 2007's bicycle, no flywheel: moving C only).
        servo: ServoConfig of the steer servo and the rear drive.
    """

    bicycle: str = "bikebot"
    servo: ServoConfig = field(default_factory=ServoConfig)

    def __post_init__(self):
        super().__post_init__()
        if self.bicycle not in BICYCLES:
            raise ValueError(f"WhippleConfig.bicycle must be one of {tuple(BICYCLES)}, got {self.bicycle!r}")
        if self.bicycle == "benchmark" and self.uses_gyro:
            raise ValueError(
                "WhippleConfig.bicycle = 'benchmark' has no flywheel: it runs controller C in the "
                f"tracking scenarios only, got controller {self.controller!r}, scenario {self.scenario!r}"
            )

    def replace(self, **changes) -> WhippleConfig:
        return dataclasses.replace(self, **changes)

    def whipple_params(self) -> WhippleParams:
        make = BICYCLES[self.bicycle]
        return make(self.params) if self.bicycle == "bikebot" else make()

    def model(self) -> WhippleModel:
        return WhippleModel(self.whipple_params())

    def measured_initial_state(self) -> np.ndarray:
        """The start as the laws see it (the riderless plant's state)."""
        return SimulationConfig.initial_state(self)

    def initial_state(self) -> np.ndarray:
        """The Whipple state of the scenario's start: position, yaw, roll,
        steer and pivot of :meth:`measured_initial_state`, rolling at its
        speed, the pitch on the contact constraint, zero roll and steer rates."""
        s = BikebotState(self.measured_initial_state())
        overrides = {n: getattr(s, n) for n in ("x", "y", "yaw", "roll", "steer", "pivot")}
        return self.model().upright_state(float(s.speed), **overrides)

    def servo_initial_memory(self) -> np.ndarray:
        """(steer_cmd, speed_cmd, accel_cmd) at the start: the measured start's."""
        s = BikebotState(self.measured_initial_state())
        return np.array([s.steer, s.speed, s.accel], float)

    def series_names(self) -> dict:
        # "state" first: Result.get finds x, y, roll, steer there; speed and
        # accel in "measured" (what the laws read), the torques in "plant_actuation".
        names = {"state": STATE_NAMES, "measured": BIKEBOT_STATE_NAMES}
        names.update({k: v for k, v in super().series_names().items() if k != "state"})
        names["plant_actuation"] = WHIPPLE_ACTUATION_NAMES
        names["servo_diagnostics"] = SERVO_DIAGNOSTIC_NAMES
        names["derived"] = DERIVED_NAMES
        return names

    def metrics(self, result, cause: str, end_time: float, wall: float) -> dict:
        """SimulationConfig's metrics plus the motors' and the model's, from
        the transient on as the others (``*_peak_*``: over the whole run,
        whose start is where the torques peak): steer_torque_max_Nm
        (applied), steer_torque_peak_Nm, steer_torque_demand_peak_Nm (before
        the limit), steer_torque_saturated_fraction,
        steer_servo_error_max_deg (|delta_c - delta|), rear_torque_max_Nm,
        front_contact_height_max_m (the pitch integration's drift)."""
        m = super().metrics(result, cause, end_time, wall)
        mask = result.t >= self.transient

        def peak(name, scale=1.0, whole=False):
            x = np.abs(result.get(name)) * scale
            x = x if whole else x[mask]
            return float(np.max(x)) if x.size else None

        saturated = result.get("steer_torque_saturated")[mask]
        m.update(
            {
                "model": "whipple",
                "bicycle": self.bicycle,
                "steer_torque_max_Nm": peak("steer_torque"),
                "steer_torque_peak_Nm": peak("steer_torque", whole=True),
                "steer_torque_demand_peak_Nm": peak("steer_torque_demand", whole=True),
                "steer_torque_saturated_fraction": float(np.mean(saturated)) if saturated.size else None,
                "steer_servo_error_max_deg": peak("steer_servo_error", 180.0 / np.pi),
                "rear_torque_max_Nm": peak("rear_torque"),
                "front_contact_height_max_m": peak("front_contact_height", whole=True),
            }
        )
        return m


__all__ = ["SERVO_MEMORY_NAMES", "ServoConfig", "WhippleConfig"]

"""The "8" with the rider model, and the riderless controller C on the same
trajectory (Figs. 5, 12 and 13 in spirit).

    config = RiderConfig(radius=3.0, speed=2.0, trunk="passive")
    result = run(config=config)              # bikebot_drake.loop.run.Result
    summary = run_rider_scenario(config, "out/rider")   # + riderless run + figure
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from bikebot_drake import config as config_io
from bikebot_drake.controllers.eic_laws import EicGains
from bikebot_drake.loop.integrator import IntegratorConfig
from bikebot_drake.params import BikebotParams
from bikebot_drake.plant import equations as eq
from bikebot_drake.rider import equations as req
from bikebot_drake.rider.eic import DIAGNOSTIC_NAMES, solve_bem
from bikebot_drake.rider.equations import RiderState
from bikebot_drake.rider.trunk import TrunkLaw
from bikebot_drake.trajectories import REFERENCE_NAMES, FigureEight

#: How the trunk is driven: "passive" (TrunkLaw, the BEM uses the measured
#: torque), "eic" (Eq. 10 sets tau_h), "replay" (a series plus the law).
TRUNK_DRIVES = ("passive", "eic", "replay")


@dataclass(frozen=True)
class RiderConfig(config_io.Record):
    """A closed-loop run of the bikebot-rider model on the "8".

    Args:
        radius: m; speed: m/s; duration: s (default: one full "8").
        trunk: one of TRUNK_DRIVES.
        law: TrunkLaw (default TrunkLaw.for_params(params)), used by
            "passive" and "replay".
        series_csv: CSV of the trunk torque to replay (trunk "replay").
        gains: EicGains; period: controller period, s.
        params: BikebotParams (rider checked by check_rider).
        start_offset: m, lateral start offset from the reference.
        transient: s excluded from the metrics. log_period: s.
        integrator: IntegratorConfig.
    """

    radius: float = 3.0
    speed: float = 2.0
    duration: float | None = None
    trunk: str = "passive"
    law: TrunkLaw | None = None
    series_csv: str | None = None
    gains: EicGains = field(default_factory=EicGains)
    period: float = 0.01
    params: BikebotParams = field(default_factory=BikebotParams)
    start_offset: float = 0.3
    transient: float = 10.0
    log_period: float = 0.02
    integrator: IntegratorConfig = field(default_factory=IntegratorConfig)

    def __post_init__(self):
        if self.trunk not in TRUNK_DRIVES:
            raise ValueError(f"RiderConfig.trunk must be one of {TRUNK_DRIVES}, got {self.trunk!r}")
        if self.trunk == "replay" and not self.series_csv:
            raise ValueError("RiderConfig.series_csv: trunk 'replay' needs a trunk torque series (CSV)")
        if self.series_csv and self.trunk != "replay":  # the file would never be read
            raise ValueError(
                f"RiderConfig.series_csv = {self.series_csv!r} is replayed by trunk 'replay' only, "
                f"got trunk {self.trunk!r}"
            )
        req.check_rider(self.params)
        for name in ("period", "log_period"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"RiderConfig.{name} must be > 0 s, got {v!r}")
        self.trajectory()  # validates radius, speed and duration

    def trajectory(self) -> FigureEight:
        return FigureEight(radius=self.radius, speed=self.speed, duration=self.duration, params=self.params)

    def trunk_law(self) -> TrunkLaw:
        return TrunkLaw.for_params(self.params) if self.law is None else self.law

    @property
    def run_duration(self) -> float:
        return self.trajectory().duration

    def initial_state(self) -> np.ndarray:
        """On the reference at t = 0, moved sideways by start_offset, at the
        rider BEM of the reference's steady turn (u_psi = 0, tau_h = 0)."""
        p = self.params
        s = self.trajectory().initial_state()
        q_e = solve_bem(p, s["speed"], s["yaw_rate"], 0.0, 0.0, 0.0)
        x = np.zeros(len(req.STATE_NAMES))
        v = RiderState(x)
        v.x = s["x"] - self.start_offset * math.sin(s["yaw"])
        v.y = s["y"] + self.start_offset * math.cos(s["yaw"])
        v.yaw, v.speed, v.accel = s["yaw"], s["speed"], s["accel"]
        v.roll, v.trunk = q_e
        v.steer = float(eq.steer_for_yaw_rate(p, s["speed"], s["yaw_rate"], v.roll))
        return x

    def warnings(self) -> list[str]:
        return []

    def series_names(self) -> dict:
        return dict(SERIES)

    def metrics(self, result, cause: str, end_time: float, wall: float) -> dict:
        return _metrics(result, cause, end_time, wall)

    def to_dict(self) -> dict:
        """The config as plain data, with the trunk law it runs (the default
        law filled in); :func:`bikebot_drake.config.save` keeps ``law: null``."""
        d = config_io.to_data(self)
        d["law"] = config_io.to_data(self.trunk_law())
        return d


SERIES = {
    "state": req.STATE_NAMES,
    "actuation": ("jerk", "steer_rate", "pivot_rate"),
    "trunk_torque": ("trunk_torque",),
    "diagnostics": DIAGNOSTIC_NAMES,
    "reference": REFERENCE_NAMES,
}


def _metrics(r, cause: str, end: float, wall: float) -> dict:
    mask = r.t >= r.config.transient
    e = r.position_error()

    def stat(fn, x):
        return float(fn(x[mask])) if mask.any() else None

    return {
        "position_error_mean_m": stat(np.mean, e),
        "position_error_max_m": stat(np.max, e),
        "roll_error_max_deg": stat(np.max, np.degrees(np.abs(r.get("roll") - r.get("roll_e")))),
        "roll_error_mean_deg": stat(np.mean, np.degrees(np.abs(r.get("roll") - r.get("roll_e")))),
        "trunk_error_max_deg": stat(np.max, np.degrees(np.abs(r.get("trunk") - r.get("trunk_e")))),
        "trunk_error_mean_deg": stat(np.mean, np.degrees(np.abs(r.get("trunk") - r.get("trunk_e")))),
        "roll_max_deg": stat(np.max, np.degrees(np.abs(r.get("roll")))),
        "trunk_max_deg": stat(np.max, np.degrees(np.abs(r.get("trunk")))),
        "steer_max_deg": stat(np.max, np.degrees(np.abs(r.get("steer")))),
        "trunk_torque_max_Nm": stat(np.max, np.abs(r.get("trunk_torque"))),
        "saturated_fraction": stat(np.mean, r.get("saturated")),
        "completed": cause == "duration reached",
        "end_cause": cause,
        "sim_time_s": end,
        "wall_time_s": wall,
    }


def riderless_on_same_eight(config: RiderConfig):
    """Controller C (Eq. 15) on BikebotPlant on the same "8", start offset and
    gains (no random perturbation), for the comparison."""
    from bikebot_drake.loop.run import run
    from bikebot_drake.simulation import SimulationConfig

    return run(
        config=SimulationConfig(
            scenario="figure8",
            radius=config.radius,
            speed=config.speed,
            duration=config.trajectory().duration,
            gains=config.gains,
            period=config.period,
            params=config.params,
            start_offset=config.start_offset,
            perturbation=0.0,
            transient=config.transient,
            log_period=config.log_period,
        )
    )


def run_rider_scenario(config: RiderConfig, out_dir, *, compare: bool = True) -> dict:
    """Rider run (and the riderless run of C), figure and JSON in ``out_dir``.

    Returns {"rider": metrics, "riderless": metrics or None, "paths": [...]}.
    """
    from bikebot_drake.viz.common import save_figure
    from bikebot_drake.viz.rider import plot_rider_comparison

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    from bikebot_drake.loop.run import run

    rider = run(config=config)
    bike = riderless_on_same_eight(config) if compare else None
    paths = save_figure(plot_rider_comparison(rider, bike), out / "rider_eight")
    np.savez(out / "rider_series.npz", t=rider.t, **rider.series)
    summary = {
        "config": config.to_dict(),
        "rider": rider.metrics,
        "riderless": None if bike is None else bike.metrics,
    }
    (out / "rider_result.json").write_text(json.dumps(summary, indent=2) + "\n")
    return {**summary, "paths": paths + [out / "rider_result.json"]}

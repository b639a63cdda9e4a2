"""The "8" with the rider model, and the riderless controller C on the same
trajectory (Figs. 5, 12 and 13 in spirit).

    config = RiderConfig(radius=3.0, speed=2.0, trunk="passive")
    result = simulate_rider(config)          # RiderResult
    comparison = compare_on_eight(config)    # rider run + riderless run + figure
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, EventStatus
from pydrake.systems.primitives import ConstantVectorSource, VectorLogSink

from bikebot_drake.controllers.eic_laws import EicError, EicGains
from bikebot_drake.params import BikebotParams
from bikebot_drake.plant import equations as eq
from bikebot_drake.plant.bikebot import NonFiniteError
from bikebot_drake.rider import equations as req
from bikebot_drake.rider.eic import DIAGNOSTIC_NAMES, RiderEicController, solve_bem
from bikebot_drake.rider.plant import BikebotRiderPlant
from bikebot_drake.rider.trunk import TrunkLaw, TrunkTorqueDriver, TrunkTorqueSeries
from bikebot_drake.trajectories import FigureEight, TrajectorySource

#: How the trunk is driven: "passive" (TrunkLaw, the BEM uses the measured
#: torque), "eic" (Eq. 10 sets tau_h), "replay" (a series plus the law).
TRUNK_DRIVES = ("passive", "eic", "replay")


@dataclass(frozen=True)
class RiderConfig:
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

    def __post_init__(self):
        if self.trunk not in TRUNK_DRIVES:
            raise ValueError(f"RiderConfig.trunk must be one of {TRUNK_DRIVES}, got {self.trunk!r}")
        if self.trunk == "replay" and not self.series_csv:
            raise ValueError("RiderConfig.series_csv: trunk 'replay' needs a trunk torque series (CSV)")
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

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["params"] = self.params.to_dict()
        d["law"] = dataclasses.asdict(self.trunk_law())
        return d


SERIES = {
    "state": req.STATE_NAMES,
    "actuation": ("jerk", "steer_rate", "pivot_rate"),
    "trunk_torque": ("trunk_torque",),
    "diagnostics": DIAGNOSTIC_NAMES,
    "reference": ("x_d", "y_d"),
}


@dataclass
class RiderResult:
    config: RiderConfig
    t: np.ndarray
    series: dict
    metrics: dict

    def get(self, name: str) -> np.ndarray:
        for group, names in SERIES.items():
            if name in names and group in self.series:
                return self.series[group][names.index(name)]
        raise KeyError(f"no series {name!r}")


def initial_state(config: RiderConfig) -> np.ndarray:
    """On the reference at t = 0, moved sideways by start_offset, at the
    rider BEM of the reference's steady turn (u_psi = 0, tau_h = 0)."""
    p = config.params
    s = config.trajectory().initial_state()
    q_e = solve_bem(p, s["speed"], s["yaw_rate"], 0.0, 0.0, 0.0)
    x = np.zeros(len(req.STATE_NAMES))
    x[0] = s["x"] - config.start_offset * math.sin(s["yaw"])
    x[1] = s["y"] + config.start_offset * math.cos(s["yaw"])
    x[2], x[3], x[4] = s["yaw"], s["speed"], s["accel"]
    x[6], x[9] = q_e
    x[5] = float(eq.steer_for_yaw_rate(p, s["speed"], s["yaw_rate"], x[6]))
    return x


def build_rider_diagram(config: RiderConfig):
    """trajectory -> RiderEicController -> BikebotRiderPlant, with the trunk
    driven as config.trunk says, and loggers. Returns (diagram, handles)."""
    p = config.params
    b = DiagramBuilder()
    traj = b.AddNamedSystem("trajectory", TrajectorySource(config.trajectory()))
    plant = b.AddNamedSystem("plant", BikebotRiderPlant(p))
    mode = "eic" if config.trunk == "eic" else "measured"
    ctl = b.AddNamedSystem("rider_eic_controller", RiderEicController(p, config.gains, mode, config.period))
    b.Connect(plant.GetOutputPort("state"), ctl.GetInputPort("state"))
    b.Connect(traj.GetOutputPort("reference"), ctl.GetInputPort("reference"))
    b.Connect(ctl.GetOutputPort("actuation"), plant.GetInputPort("actuation"))
    if config.trunk == "eic":
        zero = b.AddNamedSystem("no_measured_torque", ConstantVectorSource(np.zeros(1)))
        b.Connect(zero.get_output_port(), ctl.GetInputPort("trunk_torque"))
        tau_port = ctl.GetOutputPort("trunk_torque")
    else:
        series = TrunkTorqueSeries.load_csv(config.series_csv) if config.trunk == "replay" else None
        driver = b.AddNamedSystem("trunk_driver", TrunkTorqueDriver(p, config.trunk_law(), series))
        b.Connect(plant.GetOutputPort("state"), driver.GetInputPort("state"))
        tau_port = driver.GetOutputPort("trunk_torque")
        b.Connect(tau_port, ctl.GetInputPort("trunk_torque"))
    b.Connect(tau_port, plant.GetInputPort("trunk_torque"))
    ports = {
        "state": plant.GetOutputPort("state"),
        "actuation": ctl.GetOutputPort("actuation"),
        "trunk_torque": tau_port,
        "diagnostics": ctl.GetOutputPort("diagnostics"),
    }
    loggers = {}
    for name, port in ports.items():
        loggers[name] = b.AddNamedSystem(f"{name}_log", VectorLogSink(port.size(), config.log_period))
        b.Connect(port, loggers[name].get_input_port())
    diagram = b.Build()
    return diagram, {"plant": plant, "controller": ctl, "loggers": loggers}


def simulate_rider(config: RiderConfig) -> RiderResult:
    """Run the rider closed loop; ends early (cause in metrics["end_cause"])
    on a fall (|phi_b| > roll_fall), a controller error or a non-finite state.

    Metrics after config.transient: position_error_mean_m / _max_m,
    roll_error_max_deg and trunk_error_max_deg (against the BEM q_e),
    steer_max_deg, trunk_torque_max_Nm, completed, end_cause, sim_time_s.
    """
    diagram, h = build_rider_diagram(config)
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    plant = h["plant"]
    plant.GetMyMutableContextFromRoot(ctx).SetContinuousState(initial_state(config))
    integ = sim.get_mutable_integrator()
    integ.set_target_accuracy(1e-6)
    integ.set_maximum_step_size(config.period)
    p = config.params
    outcome = {"cause": "duration reached"}

    def monitor(root):
        x = plant.GetMyContextFromRoot(root).get_continuous_state_vector().CopyToVector()
        if abs(x[6]) > p.roll_fall:
            outcome["cause"] = "fell"
            return EventStatus.ReachedTermination(diagram, "fell")
        return EventStatus.Succeeded()

    sim.set_monitor(monitor)
    wall = time.perf_counter()
    try:
        sim.Initialize()
        sim.AdvanceTo(config.trajectory().duration)
    except (EicError, NonFiniteError, ValueError) as err:
        outcome["cause"] = f"error: {err}"
    wall = time.perf_counter() - wall
    series, t = {}, None
    for name, logger in h["loggers"].items():
        log = logger.FindLog(ctx)
        series[name] = log.data().copy()
        t = log.sample_times().copy() if t is None else t
    n = min(len(t), *(s.shape[1] for s in series.values()))
    series = {k: v[:, :n] for k, v in series.items()}
    t = t[:n]
    series["reference"] = config.trajectory().position(t)
    result = RiderResult(config, t, series, {})
    result.metrics = _metrics(result, outcome["cause"], float(ctx.get_time()), wall)
    return result


def _metrics(r: RiderResult, cause: str, end: float, wall: float) -> dict:
    mask = r.t >= r.config.transient
    e = np.hypot(r.get("x") - r.get("x_d"), r.get("y") - r.get("y_d"))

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
    from bikebot_drake.simulation import SimulationConfig, simulate

    return simulate(
        SimulationConfig(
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
    rider = simulate_rider(config)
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

"""Closed-loop simulation: a config (data), the diagram it builds, and the
result of running it.

    config = SimulationConfig(scenario="circle", radius=6.0, speed=2.1)
    diagram, handles = build_diagram(config)
    result = simulate(config)             # SimulationResult
    result.save("out/run"); SimulationResult.load("out/run")

A config is plain data (frozen dataclasses), so it can be saved as JSON,
compared, and sent to a worker process; pydrake systems cannot be pickled.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, EventStatus
from pydrake.systems.primitives import ConstantVectorSource, VectorLogSink

from bikebot_drake import config as config_io
from bikebot_drake.controllers import DIAGNOSTIC_NAMES, EicController, EicError, EicGains
from bikebot_drake.controllers.eic_laws import V_MIN as V_MIN_EIC
from bikebot_drake.controllers.eic_laws import solve_bem
from bikebot_drake.controllers.gyro import GYRO_DIAGNOSTIC_NAMES, GyroBalancerController
from bikebot_drake.controllers.gyro_laws import OrbitGains, orbit_design_problems, orbit_rates
from bikebot_drake.controllers.supervisor import (
    MODE_NAMES,
    MOVING,
    STATIONARY,
    SwitchConfig,
    SwitchSupervisor,
)
from bikebot_drake.params import BikebotParams
from bikebot_drake.plant import ACTUATION_NAMES, STATE_NAMES, BikebotPlant
from bikebot_drake.plant import equations as eq
from bikebot_drake.plant.bikebot import NonFiniteError
from bikebot_drake.sensors import SensorConfig, Sensors
from bikebot_drake.trajectories import (
    REFERENCE_NAMES,
    Circle,
    FigureEight,
    Line,
    Rest,
    SmoothFigureEight,
    SpeedProfileLine,
    Trajectory,
    TrajectorySource,
)

#: Tracking scenarios of Sec. 4.2 (Figs. 6-7) and a smooth variant.
TRACKING_SCENARIOS = ("line", "circle", "figure8", "figure8-smooth")
#: Gyro scenarios of Sec. 4.2: standstill balance (Fig. 10) and the
#: stationary-moving-stationary switch along a line (Fig. 11).
GYRO_SCENARIOS = ("stationary", "switching")
#: s, the supervisor's sampling when the controllers run continuously
#: (period=None): a mode switch is an event, not a flow.
SUPERVISOR_PERIOD = 0.01
SCENARIOS = TRACKING_SCENARIOS + GYRO_SCENARIOS
CONTROLLERS = ("C", "Cbar")
SENSOR_MODES = ("ideal", "paper")


@dataclass(frozen=True)
class SimulationConfig:
    """Everything a closed-loop run depends on.

    Args:
        scenario: one of SCENARIOS: the tracking scenarios, "stationary"
            (released at ``roll0`` at standstill, Fig. 10) or "switching" (at
            rest, accelerate along a line to ``speed``, cruise, decelerate to
            rest, Fig. 11).
        radius: m (circle and "8"; ignored otherwise).
        speed: m/s (the cruise speed of "switching"; ignored by "stationary").
        duration: s ("switching" uses its own profile's length).
        controller: "C" (Eq. 15) or "Cbar" (Eq. 24): the moving-mode law.
        gains: EicGains.
        period: controller period in s, or None for the continuous-time law.
        sensors: "ideal" (full-state feedback) or "paper" (SensorConfig noise).
        sensor_config: used when sensors == "paper".
        seed: integer >= 0; seeds the start perturbation and the sensor noise.
        params: BikebotParams of plant and controller.
        start_offset: m, lateral offset of the start from the reference (to
            the right, +Y at yaw 0).
        perturbation: scale of the seeded random part of the start: lateral
            N(0, 0.1 m), yaw N(0, 2 deg), roll N(0, 1 deg), each times this.
        transient: s; metrics are computed from this time on.
        log_period: s, sampling of the logged series.
        orbit: OrbitGains of the stationary orbital law.
        switch: SwitchConfig (v1*, v2*, transition time).
        roll0: rad, initial roll of "stationary" and "switching".
    """

    scenario: str = "circle"
    radius: float = 6.0
    speed: float = 2.1
    duration: float = 60.0
    controller: str = "C"
    gains: EicGains = field(default_factory=EicGains)
    period: float | None = 0.01
    sensors: str = "ideal"
    sensor_config: SensorConfig = field(default_factory=SensorConfig)
    seed: int = 0
    params: BikebotParams = field(default_factory=BikebotParams)
    start_offset: float = 0.3
    perturbation: float = 1.0
    transient: float = 10.0
    log_period: float = 0.01
    orbit: OrbitGains = field(default_factory=OrbitGains)
    switch: SwitchConfig = field(default_factory=SwitchConfig)
    roll0: float = math.radians(-1.2)

    def __post_init__(self):
        if self.scenario not in SCENARIOS:
            raise ValueError(f"SimulationConfig.scenario must be one of {SCENARIOS}, got {self.scenario!r}")
        if self.controller not in CONTROLLERS:
            raise ValueError(
                f"SimulationConfig.controller must be one of {CONTROLLERS}, got {self.controller!r}"
            )
        if self.sensors not in SENSOR_MODES:
            raise ValueError(f"SimulationConfig.sensors must be one of {SENSOR_MODES}, got {self.sensors!r}")
        for name in ("radius", "speed", "duration", "log_period"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"SimulationConfig.{name} must be a finite number > 0, got {v!r}")
        for name in ("start_offset", "perturbation", "transient"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v)):
                raise ValueError(f"SimulationConfig.{name} must be a finite number, got {v!r}")
        if self.perturbation < 0 or self.transient < 0:
            raise ValueError("SimulationConfig.perturbation and transient must be >= 0")
        if self.period is not None and not (math.isfinite(self.period) and self.period > 0):
            raise ValueError(f"SimulationConfig.period must be None or > 0 s, got {self.period!r}")
        if not (isinstance(self.seed, int) and self.seed >= 0):
            raise ValueError(f"SimulationConfig.seed must be an integer >= 0, got {self.seed!r}")
        self.trajectory()  # validates radius and speed against the bike
        if self.scenario not in GYRO_SCENARIOS and self.speed < V_MIN_EIC:
            raise ValueError(
                f"SimulationConfig.speed = {self.speed:g} m/s is below the EIC controller's minimum "
                f"{V_MIN_EIC:g} m/s (its external law is singular at standstill); use the stationary or "
                "switching scenario to balance at low speed"
            )
        if not (isinstance(self.roll0, (int, float)) and abs(self.roll0) < self.params.roll_fall):
            raise ValueError(
                f"SimulationConfig.roll0 = {math.degrees(self.roll0):.1f} deg must lie within the fall "
                f"angle +-{math.degrees(self.params.roll_fall):.1f} deg"
            )
        if self.scenario == "switching" and self.speed <= max(self.switch.v1, self.switch.v2):
            raise ValueError(
                f"SimulationConfig.speed = {self.speed:g} m/s: the switching scenario must cruise above "
                f"v1* = {self.switch.v1:g} and v2* = {self.switch.v2:g} m/s"
            )
        if self.uses_gyro and self.switch.v1 <= V_MIN_EIC:
            raise ValueError(
                f"SwitchConfig.v1 = {self.switch.v1:g} m/s must exceed the EIC controller's minimum "
                f"speed {V_MIN_EIC:g} m/s"
            )

    def replace(self, **changes) -> SimulationConfig:
        return dataclasses.replace(self, **changes)

    def trajectory(self) -> Trajectory:
        p = self.params
        if self.scenario == "line":
            return Line(speed=self.speed, duration=self.duration, params=p)
        if self.scenario == "circle":
            return Circle(radius=self.radius, speed=self.speed, duration=self.duration, params=p)
        if self.scenario == "figure8":
            return FigureEight(radius=self.radius, speed=self.speed, duration=self.duration, params=p)
        if self.scenario == "figure8-smooth":
            return SmoothFigureEight(radius=self.radius, speed=self.speed, duration=self.duration, params=p)
        if self.scenario == "stationary":
            return Rest(duration=self.duration, params=p)
        return SpeedProfileLine(speed=self.speed, params=p)

    @property
    def uses_gyro(self) -> bool:
        """True when the diagram holds the gyrobalancer (C-bar, or a gyro scenario)."""
        return self.controller == "Cbar" or self.scenario in GYRO_SCENARIOS

    @property
    def run_duration(self) -> float:
        return self.trajectory().duration if self.scenario == "switching" else self.duration

    # -- records (bikebot_drake.config: the YAML/JSON schema is the dataclass) --
    def to_dict(self) -> dict:
        return config_io.to_data(self)

    @classmethod
    def from_dict(cls, d: dict) -> SimulationConfig:
        """Inverse of :meth:`to_dict`; missing keys keep their defaults,
        unknown ones raise ValueError naming the key."""
        return config_io.from_data(cls, d)

    def to_json(self) -> str:
        return config_io.dumps(self, fmt="json")

    @classmethod
    def from_json(cls, text: str) -> SimulationConfig:
        return config_io.loads(cls, text)


def initial_state(config: SimulationConfig) -> np.ndarray:
    """The plant's initial state: on the reference at t = 0 (position, yaw,
    speed), moved sideways by start_offset plus the seeded perturbation,
    upright-equilibrium roll for the reference's curvature at the start
    (Eq. 13 with u_psi = 0) plus the perturbation, and the steering Eq. (1)
    needs for the reference's yaw rate."""
    p = config.params
    s = config.trajectory().initial_state()
    if config.scenario in GYRO_SCENARIOS:
        x = np.zeros(len(STATE_NAMES))
        x[0], x[1], x[2] = s["x"], s["y"], s["yaw"]
        x[6] = config.roll0
        return x
    rng = np.random.default_rng((config.seed, 7919))
    k = config.perturbation
    lateral = config.start_offset + k * 0.1 * rng.standard_normal()
    dyaw = k * math.radians(2.0) * rng.standard_normal()
    droll = k * math.radians(1.0) * rng.standard_normal()
    yaw = s["yaw"]
    w = s["yaw_rate"]
    roll_e = float(solve_bem(p, s["speed"], w, 0.0, 0.0))
    x = np.zeros(len(STATE_NAMES))
    x[0] = s["x"] - lateral * math.sin(yaw)
    x[1] = s["y"] + lateral * math.cos(yaw)
    x[2] = yaw + dyaw
    x[3] = s["speed"]
    x[4] = s["accel"]
    x[6] = roll_e + droll
    x[5] = float(eq.steer_for_yaw_rate(p, s["speed"], w, x[6]))
    return x


def build_diagram(config: SimulationConfig):
    """The closed loop: trajectory -> controller -> plant, with sensors
    between plant and controller when ``config.sensors == "paper"``, and
    loggers on state, reference, actuation and diagnostics.

    Returns:
        (diagram, handles): handles maps "trajectory", "sensors" (or None),
        "controller", "plant" and "loggers" (a dict with keys "state",
        "reference", "actuation", "diagnostics") to the systems.
    """
    builder = DiagramBuilder()
    p = config.params
    traj = builder.AddNamedSystem("trajectory", TrajectorySource(config.trajectory()))
    plant = builder.AddNamedSystem("plant", BikebotPlant(p))
    gyro = supervisor = None
    # Only a supervisor hands low speeds to the gyro; elsewhere a slow bike is
    # an error of the run, as under controller C.
    low_speed = "idle" if config.scenario in GYRO_SCENARIOS else "raise"
    ctl = builder.AddNamedSystem(
        "eic_controller", EicController(p, config.gains, config.period, on_low_speed=low_speed)
    )
    sensors = None
    feedback = plant.GetOutputPort("state")
    if config.sensors == "paper":
        sensor_cfg = config.sensor_config
        if config.period is not None:
            sensor_cfg = dataclasses.replace(
                sensor_cfg, period=config.period, gps_period=max(sensor_cfg.gps_period, config.period)
            )
        sensors = builder.AddNamedSystem("sensors", Sensors(sensor_cfg, config.seed))
        builder.Connect(plant.GetOutputPort("state"), sensors.GetInputPort("state"))
        feedback = sensors.GetOutputPort("measured_state")
    builder.Connect(feedback, ctl.GetInputPort("state"))
    builder.Connect(traj.GetOutputPort("reference"), ctl.GetInputPort("reference"))
    if config.uses_gyro:
        gyro = builder.AddNamedSystem(
            "gyro_controller",
            GyroBalancerController(
                p, config.gains, config.orbit, config.switch, config.controller, config.period
            ),
        )
        if config.scenario in GYRO_SCENARIOS:
            supervisor = builder.AddNamedSystem(
                "supervisor",
                SwitchSupervisor(config.switch, config.period or SUPERVISOR_PERIOD, initial_mode=STATIONARY),
            )
            builder.Connect(feedback, supervisor.GetInputPort("state"))
            mode_port = supervisor.GetOutputPort("mode")
        else:
            mode_port = builder.AddNamedSystem(
                "mode_moving", ConstantVectorSource(np.array([float(MOVING), 0.0, 1.0]))
            ).get_output_port()
        builder.Connect(feedback, gyro.GetInputPort("state"))
        builder.Connect(traj.GetOutputPort("reference"), gyro.GetInputPort("reference"))
        builder.Connect(ctl.GetOutputPort("actuation"), gyro.GetInputPort("eic_actuation"))
        builder.Connect(ctl.GetOutputPort("diagnostics"), gyro.GetInputPort("eic_diagnostics"))
        builder.Connect(mode_port, gyro.GetInputPort("mode"))
        actuation = gyro.GetOutputPort("actuation")
    else:
        actuation = ctl.GetOutputPort("actuation")
    builder.Connect(actuation, plant.GetInputPort("actuation"))
    loggers = {}
    ports = [
        ("state", plant.GetOutputPort("state")),
        ("reference", traj.GetOutputPort("reference")),
        ("actuation", actuation),
        ("diagnostics", ctl.GetOutputPort("diagnostics")),
    ]
    if gyro is not None:
        ports.append(("gyro_diagnostics", gyro.GetOutputPort("diagnostics")))
    for name, port in ports:
        loggers[name] = builder.AddNamedSystem(f"{name}_log", VectorLogSink(port.size(), config.log_period))
        builder.Connect(port, loggers[name].get_input_port())
    diagram = builder.Build()
    diagram.set_name("bikebot_closed_loop")
    handles = {
        "trajectory": traj,
        "sensors": sensors,
        "controller": ctl,
        "plant": plant,
        "loggers": loggers,
        "gyro": gyro,
        "supervisor": supervisor,
    }
    return diagram, handles


SERIES_NAMES = {
    "state": STATE_NAMES,
    "reference": REFERENCE_NAMES,
    "actuation": ACTUATION_NAMES,
    "diagnostics": DIAGNOSTIC_NAMES,
    "gyro_diagnostics": GYRO_DIAGNOSTIC_NAMES,
}


@dataclass
class SimulationResult:
    """Named time series and metrics of one run.

    ``series[group]`` is an array (len(names), len(t)) for group in "state",
    "reference", "actuation", "diagnostics"; :meth:`get` fetches one signal
    by name, e.g. ``result.get("roll")`` or ``result.get("roll_e")``.
    """

    config: SimulationConfig
    t: np.ndarray
    series: dict
    metrics: dict

    def get(self, name: str) -> np.ndarray:
        for group, names in SERIES_NAMES.items():
            if name in names and group in self.series:
                return self.series[group][names.index(name)]
        raise KeyError(f"no series {name!r}; names are {sum(map(list, SERIES_NAMES.values()), [])}")

    def position_error(self) -> np.ndarray:
        """|r_C2 - r_d| of the true state (m)."""
        return np.hypot(
            self.get("x") - self.series["reference"][0], self.get("y") - self.series["reference"][1]
        )

    def save(self, out_dir) -> dict:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        paths = {"series": out / "series.npz", "json": out / "result.json"}
        np.savez(paths["series"], t=self.t, **self.series)
        paths["json"].write_text(
            json.dumps({"config": self.config.to_dict(), "metrics": self.metrics}, indent=2) + "\n"
        )
        return paths

    @classmethod
    def load(cls, out_dir) -> SimulationResult:
        out = Path(out_dir)
        data = json.loads((out / "result.json").read_text())
        with np.load(out / "series.npz") as z:
            series = {k: z[k] for k in SERIES_NAMES if k in z}
            t = z["t"]
        return cls(SimulationConfig.from_dict(data["config"]), t, series, data["metrics"])


def _metrics(result: SimulationResult, cause: str, end_time: float, wall: float) -> dict:
    cfg = result.config
    t = result.t
    mask = t >= cfg.transient
    e = result.position_error()
    roll_err = np.degrees(np.abs(result.get("roll") - result.get("roll_e")))

    def stat(fn, x):
        return float(fn(x[mask])) if mask.any() else None

    gyro = _gyro_metrics(result, cause) if "gyro_diagnostics" in result.series else {}
    return {
        **gyro,
        "position_error_mean_m": stat(np.mean, e),
        "position_error_std_m": stat(np.std, e),
        "position_error_max_m": stat(np.max, e),
        "roll_error_max_deg": stat(np.max, roll_err),
        "roll_error_mean_deg": stat(np.mean, roll_err),
        "roll_error_std_deg": stat(np.std, roll_err),
        "samples": int(mask.sum()),
        "steer_max_deg": stat(np.max, np.degrees(np.abs(result.get("steer")))),
        "saturated_fraction": stat(np.mean, result.get("saturated")),
        "fell": cause == "fell",
        "end_cause": cause,
        "completed": cause == "duration reached",
        "transient_s": cfg.transient,
        "sim_time_s": end_time,
        "wall_time_s": wall,
        "real_time_factor": end_time / wall if wall > 0 else None,
    }


def _gyro_metrics(result: SimulationResult, cause: str) -> dict:
    """Switches (from the logged mode), pivot extremes, and the roll
    amplitude and the mean |E - E_d| / E_d over the last 10 s of the last
    stationary phase (None when that phase is shorter or ends in a fall), and
    the orbital law's gains and time scales."""
    t = result.t
    mode = result.get("mode").round().astype(int)
    speed = result.get("speed")
    switches = []
    for i in np.nonzero(np.diff(mode))[0] + 1:
        switches.append(
            {
                "time_s": float(t[i]),
                "from": MODE_NAMES[int(mode[i - 1])],
                "to": MODE_NAMES[int(mode[i])],
                "speed_mps": float(speed[i]),
                "state": dict(zip(STATE_NAMES, map(float, result.series["state"][:, i]), strict=True)),
            }
        )
    u_w = result.get("pivot_rate")
    # a held rate changes once per controller period, whatever the log period
    dt = np.maximum(np.diff(t), result.config.period or 0.0)
    accel = np.abs(np.diff(u_w)) / dt if len(t) > 1 else np.zeros(0)
    amplitude = energy_error = None
    stationary = mode == STATIONARY
    if stationary.any():
        # last contiguous stationary stretch
        end = int(np.nonzero(stationary)[0][-1])
        start = end
        while start > 0 and stationary[start - 1]:
            start -= 1
        window = (t >= t[end] - 10.0) & (np.arange(len(t)) >= start) & (np.arange(len(t)) <= end)
        ended_in_it = end == len(t) - 1 and cause != "duration reached"  # a fall is no orbit
        if t[end] - t[start] >= 10.0 - 1e-9 and not ended_in_it:
            roll = result.get("roll")[window]
            amplitude = float(np.degrees(0.5 * (roll.max() - roll.min())))
            E, E_d = result.get("energy")[window], result.get("energy_target")[window]
            if np.all(E_d > 0):
                energy_error = float(np.mean(np.abs(E - E_d) / E_d))
    p = result.config.params
    rates = orbit_rates(p, result.config.orbit)
    return {
        "switches": switches,
        "pivot_max_deg": float(np.degrees(np.abs(result.get("pivot")).max())),
        "pivot_rate_max_rad_s": float(np.abs(u_w).max()),
        "pivot_accel_max_rad_s2": float(accel.max()) if accel.size else 0.0,
        "pivot_limits_respected": bool(
            np.abs(result.get("pivot")).max() <= p.phi_w_max + 1e-3
            and np.abs(u_w).max() <= p.u_w_max + 1e-9
            and (accel.max() if accel.size else 0.0) <= p.gamma_w_max * (1 + 1e-6)
        ),
        "orbit_amplitude_deg": amplitude,
        "orbit_energy_error": energy_error,
        "orbit_kappa_1": rates["kappa_1"],
        "orbit_kappa_2": rates["kappa_2"],
        "orbit_energy_rate_per_s": rates["energy_rate"],
        "orbit_centering_rate_per_s": rates["centering_rate"],
        "orbit_problems": (
            orbit_design_problems(p, result.config.orbit, result.config.period)
            if result.config.scenario in GYRO_SCENARIOS
            else []
        ),
    }


def simulate(config: SimulationConfig) -> SimulationResult:
    """Run the closed loop of ``config`` for ``config.duration``.

    The run ends early, with the time and the cause in the metrics
    (``end_cause``), when the state becomes non-finite, when |roll| passes
    ``params.roll_fall`` ("fell"), when the controller raises an EicError
    (speed below its minimum, no balance equilibrium), or when the integrator
    gives up. The same config (and seed) gives bit-identical results.

    Metrics (after ``config.transient``): position_error_mean_m, _std_m,
    _max_m (true |r_C2 - r_d|), roll_error_max_deg and _mean_deg (roll
    against phi_b^e), steer_max_deg, saturated_fraction, fell, end_cause,
    completed, sim_time_s, wall_time_s, real_time_factor.
    """
    diagram, h = build_diagram(config)
    if config.scenario in GYRO_SCENARIOS:
        for problem in h["gyro"].orbit_problems:
            warnings.warn(f"stationary orbital balance: {problem}", stacklevel=2)
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    plant = h["plant"]
    x0 = initial_state(config)
    plant.GetMyMutableContextFromRoot(context).SetContinuousState(x0)
    if h["sensors"] is not None:
        h["sensors"].set_initial_measurement(h["sensors"].GetMyMutableContextFromRoot(context), x0)
    integrator = simulator.get_mutable_integrator()
    integrator.set_target_accuracy(1e-6)
    if config.period is not None:
        integrator.set_maximum_step_size(config.period)
    roll_i, p = STATE_NAMES.index("roll"), config.params
    outcome = {"cause": "duration reached"}

    def monitor(root_context):
        x = plant.GetMyContextFromRoot(root_context).get_continuous_state_vector().CopyToVector()
        if not np.all(np.isfinite(x)):
            outcome["cause"] = "non-finite state"
        elif abs(x[roll_i]) > p.roll_fall:
            outcome["cause"] = "fell"
        else:
            return EventStatus.Succeeded()
        return EventStatus.ReachedTermination(diagram, outcome["cause"])

    simulator.set_monitor(monitor)
    wall = time.perf_counter()
    try:
        simulator.Initialize()
        simulator.AdvanceTo(config.run_duration)
    except EicError as err:
        outcome["cause"] = f"controller: {err}"
    except NonFiniteError as err:
        outcome["cause"] = f"non-finite state: {err}"
    except RuntimeError as err:
        outcome["cause"] = f"integrator: {str(err).splitlines()[0]}"
    wall = time.perf_counter() - wall
    series = {}
    t = None
    for name, logger in h["loggers"].items():
        log = logger.FindLog(context)
        series[name] = log.data().copy()
        t = log.sample_times().copy() if t is None else t
    n = min(len(t), *(s.shape[1] for s in series.values()))
    series = {k: v[:, :n] for k, v in series.items()}
    result = SimulationResult(config, t[:n], series, {})
    result.metrics = _metrics(result, outcome["cause"], float(context.get_time()), wall)
    return result

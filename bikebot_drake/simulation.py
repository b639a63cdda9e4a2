"""The riderless closed-loop scenarios: a config (data), its initial state
and the metrics of its run. The diagram is built by
:func:`bikebot_drake.loop.build.build_diagram` and run by
:func:`bikebot_drake.loop.run.run`:

    config = SimulationConfig(scenario="circle", radius=6.0, speed=2.1)
    diagram, handles = build_diagram(config)   # default context = initial state
    result = run(config=config)                # Result
    result.save("out/run"); Result.load("out/run")

A config is plain data (frozen dataclasses), so it can be saved as JSON,
compared, and sent to a worker process; pydrake systems cannot be pickled.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from bikebot_drake import config as config_io
from bikebot_drake.controllers.eic_laws import DIAGNOSTIC_NAMES, EicGains, solve_bem
from bikebot_drake.controllers.eic_laws import V_MIN as V_MIN_EIC
from bikebot_drake.controllers.gyro import GYRO_DIAGNOSTIC_NAMES
from bikebot_drake.controllers.gyro_laws import OrbitGains, orbit_design_problems, orbit_rates
from bikebot_drake.controllers.supervisor import MODE_NAMES, STATIONARY, SwitchConfig
from bikebot_drake.loop.integrator import IntegratorConfig
from bikebot_drake.params import BikebotParams
from bikebot_drake.plant import ACTUATION_NAMES, STATE_NAMES, BikebotState
from bikebot_drake.plant import equations as eq
from bikebot_drake.sensors import SensorConfig
from bikebot_drake.trajectories import (
    REFERENCE_NAMES,
    Circle,
    FigureEight,
    Line,
    Rest,
    SmoothFigureEight,
    SpeedProfileLine,
    Trajectory,
)
from bikebot_drake.trajectories.progress import PROGRESS_NAMES, PathFollowing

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
class SimulationConfig(config_io.Record):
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
        integrator: IntegratorConfig (Drake's SimulatorConfig as data).
        path_following: PathFollowing, the reference on a suspended clock
            (tracking scenarios; off by default: the nominal schedule).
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
    integrator: IntegratorConfig = field(default_factory=IntegratorConfig)
    path_following: PathFollowing = field(default_factory=PathFollowing)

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
        if self.sensors == "paper" and self.period is not None:
            try:
                self.sensor_config.at_period(self.period)
            except ValueError:
                g = self.sensor_config.gps_period
                raise ValueError(
                    f"SimulationConfig.period = {self.period:g} s (--period) must divide the paper sensors' "
                    f"GPS period sensor_config.gps_period = {g:g} s or be at least that long: e.g. "
                    f"{g:g}, {g / 2:g}, {g / 5:g} or {g / 10:g} s, or any period >= {g:g} s (a GPS fix "
                    "every sample); or set sensor_config.gps_period to a multiple of the period"
                ) from None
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
        if self.path_following.enabled and self.scenario not in TRACKING_SCENARIOS:
            raise ValueError(
                f"SimulationConfig.path_following applies to the tracking scenarios {TRACKING_SCENARIOS}, "
                f"not {self.scenario!r}"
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

    def initial_state(self) -> np.ndarray:
        """The plant's initial state: on the reference at t = 0 (position, yaw,
        speed), moved sideways by start_offset plus the seeded perturbation,
        upright-equilibrium roll for the reference's curvature at the start
        (Eq. 13 with u_psi = 0) plus the perturbation, and the steering Eq. (1)
        needs for the reference's yaw rate."""
        p = self.params
        s = self.trajectory().initial_state()
        if self.scenario in GYRO_SCENARIOS:
            x = np.zeros(len(STATE_NAMES))
            v = BikebotState(x)
            v.x, v.y, v.yaw, v.roll = s["x"], s["y"], s["yaw"], self.roll0
            return x
        rng = np.random.default_rng((self.seed, 7919))
        k = self.perturbation
        lateral = self.start_offset + k * 0.1 * rng.standard_normal()
        dyaw = k * math.radians(2.0) * rng.standard_normal()
        droll = k * math.radians(1.0) * rng.standard_normal()
        yaw = s["yaw"]
        w = s["yaw_rate"]
        roll_e = float(solve_bem(p, s["speed"], w, 0.0, 0.0))
        x = np.zeros(len(STATE_NAMES))
        v = BikebotState(x)
        v.x = s["x"] - lateral * math.sin(yaw)
        v.y = s["y"] + lateral * math.cos(yaw)
        v.yaw = yaw + dyaw
        v.speed, v.accel = s["speed"], s["accel"]
        v.roll = roll_e + droll
        v.steer = float(eq.steer_for_yaw_rate(p, s["speed"], w, v.roll))
        return x

    @property
    def uses_supervisor(self) -> bool:
        return self.scenario in GYRO_SCENARIOS

    def warnings(self) -> list[str]:
        """Why the run may not show what it is meant to (the orbital law's
        design problems in the gyro scenarios)."""
        if not self.uses_supervisor:
            return []
        return [
            f"stationary orbital balance: {p}"
            for p in orbit_design_problems(self.params, self.orbit, self.period)
        ]

    def series_names(self) -> dict:
        names = dict(SERIES_NAMES)
        if not self.uses_gyro:
            names.pop("gyro_diagnostics")
        if not self.path_following.enabled:
            names.pop("progress")
        return names

    def metrics(self, result, cause: str, end_time: float, wall: float) -> dict:
        return _metrics(result, cause, end_time, wall)

    # -- records (bikebot_drake.config: the YAML/JSON schema is the dataclass) --

    def to_json(self) -> str:
        return config_io.dumps(self, fmt="json")

    @classmethod
    def from_json(cls, text: str) -> SimulationConfig:
        return config_io.loads(cls, text)


SERIES_NAMES = {
    "state": STATE_NAMES,
    "reference": REFERENCE_NAMES,
    "actuation": ACTUATION_NAMES,
    "diagnostics": DIAGNOSTIC_NAMES,
    "gyro_diagnostics": GYRO_DIAGNOSTIC_NAMES,
    "progress": PROGRESS_NAMES,
}


def _metrics(result, cause: str, end_time: float, wall: float) -> dict:
    cfg = result.config
    t = result.t
    mask = t >= cfg.transient
    e = result.position_error()
    roll_err = np.degrees(np.abs(result.get("roll") - result.get("roll_e")))

    def stat(fn, x):
        return float(fn(x[mask])) if mask.any() else None

    gyro = _gyro_metrics(result, cause) if "gyro_diagnostics" in result.series else {}
    progress = _progress_metrics(result, mask) if "progress" in result.series else {}
    return {
        **gyro,
        **progress,
        **_theorem1_metrics(result, cause),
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


def _progress_metrics(result, mask) -> dict:
    """Path following: the time lost against the nominal schedule at the
    end (t - tau, s), the slowest progress rate and the fraction of the
    samples after the transient with a target rate below 1."""
    rho, sigma, lost = (result.get(n) for n in ("progress_rate", "progress_target", "time_lost"))
    return {
        "time_lost_s": float(lost[-1]) if lost.size else 0.0,
        "nominal_time_reached_s": float(result.get("tau")[-1]) if lost.size else 0.0,
        "progress_rate_min": float(rho.min()) if rho.size else 1.0,
        "progress_slowed_fraction": float(np.mean(sigma[mask] < 1.0)) if mask.any() else None,
    }


def _theorem1_metrics(result, cause: str) -> dict:
    """Theorem 1's bound held against the run (tracking scenarios only;
    :func:`bikebot_drake.analysis.theorem1.check_run`, docs/theorem1.md)."""
    if result.config.scenario not in TRACKING_SCENARIOS:
        return {
            "theorem1_bound_m": None,
            "theorem1_holds": None,
            "theorem1_assumptions": ["a tracking scenario (Eq. 17 needs v_r > 0 and a reference)"],
        }
    # the analysis sits above this module; its import here, when a run ends, closes no cycle
    from bikebot_drake.analysis.theorem1 import check_run

    return check_run(result, cause)


def _gyro_metrics(result, cause: str) -> dict:
    """Switches (from the logged mode), pivot extremes, and the roll
    amplitude and the mean |E - E_d| / E_d over the last 10 s of the last
    stationary phase (None when that phase is shorter or ends in a fall), and
    the orbital law's gains and time scales."""
    t = result.t
    mode = result.get("mode").round().astype(int)
    speed = result.get("speed")
    # the hand-over state as the laws see it: the plant's own state, or on a
    # plant behind servos (the Whipple bicycle) the state the servos report
    key = "measured" if "measured" in result.series else "state"
    names = result.config.series_names()[key]
    switches = []
    for i in np.nonzero(np.diff(mode))[0] + 1:
        switches.append(
            {
                "time_s": float(t[i]),
                "from": MODE_NAMES[int(mode[i - 1])],
                "to": MODE_NAMES[int(mode[i])],
                "speed_mps": float(speed[i]),
                "state": dict(zip(names, map(float, result.series[key][:, i]), strict=True)),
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

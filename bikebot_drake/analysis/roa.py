"""Regions of attraction by sampling: batched sweeps of the 100 Hz closed loops.

For one speed the sweep releases the bike from every (roll, roll rate) of a
grid at once and runs the same sampled-data loop the Drake diagram of
:func:`bikebot_drake.simulation.build_diagram` runs:

- the plant is :func:`bikebot_drake.plant.equations.plant_dynamics`, batched
  over the initial conditions (one column each), integrated with RK4 between
  samples (``substeps`` steps per period);
- the controller is sampled every ``period`` s and held (zero-order hold):
  "eic" calls :func:`bikebot_drake.controllers.eic_laws.eic_control` on the
  whole batch (controller C on a straight line at the speed), "gyro" the
  stationary orbital law of :func:`bikebot_drake.controllers.gyro_laws.orbital_law`
  with amplitude 0 (upright regulation, E_d = 0), limited by Eq. (21) and
  gamma_w^max as :func:`bikebot_drake.controllers.gyro.limit_pivot_rate`
  does, with the steering brought to zero at -k_steer phi as the gyro
  controller's stationary mode does.

Recovery criterion (docs/roa.md): an initial condition *recovers* when, over
the horizon T,

1. |roll| never exceeds ``params.roll_fall`` (30 deg), the state stays
   finite and the controller never fails (no balance equilibrium, speed
   below the EIC minimum);
2. the actuator limits hold: they are enforced by the loop itself (the
   steering rate is clipped to steer_rate_max and stopped at steer_max; the
   pivot rate is clipped to f_wc of Eq. (21) and rate-limited by
   gamma_w^max, and stopped at phi_w^max), so they are not a separate test;
3. at T the roll is within ``roll_tol`` (1 deg) of its target (phi_b^e of
   Eq. (13) for the EIC, 0 for the gyro) and |roll rate| < ``rate_tol``
   (2 deg/s).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from bikebot_drake import config as config_io
from bikebot_drake.controllers import eic_laws as laws
from bikebot_drake.controllers.eic_laws import EicGains
from bikebot_drake.controllers.gyro_laws import (
    HOLD_LAG_FRACTION,
    OrbitGains,
    limit_pivot_rate,
    stationary_command,
    steer_return_rate,
)
from bikebot_drake.params import BikebotParams
from bikebot_drake.plant import equations as eq

CONTROLLERS = ("eic", "gyro")
#: Default half-widths of the grid axes (rad, rad/s): (EIC, gyro).
_AXIS_DEFAULTS = {
    "roll_max": (math.radians(30.0), math.radians(3.0)),
    "roll_rate_max": (math.radians(90.0), math.radians(10.0)),
}


@dataclass(frozen=True)
class RoaConfig:
    """One sampled region of attraction.

    Args:
        speed: m/s (the EIC's straight line; the gyro's reference is at rest
            and ``speed`` is the bike's initial speed, 0 at standstill).
        controller: "eic" (controller C, steering balance) or "gyro"
            (upright regulation of the orbital law, E_d = 0).
        grid: points per axis (>= 3).
        roll_max: rad, half-width of the roll axis (default 30 deg for the
            EIC, 3 deg for the gyro, whose flywheel holds about 1 deg).
        roll_rate_max: rad/s, half-width of the roll-rate axis (default
            90 deg/s for the EIC, 10 deg/s for the gyro).
        horizon: s, T of the criterion (> 0).
        period: s, controller period.
        substeps: RK4 steps per period.
        roll_tol: rad, |roll - target| at T.
        rate_tol: rad/s, |roll rate| at T.
        params, gains, orbit: the bike and the laws' parameters.
    """

    speed: float = 2.0
    controller: str = "eic"
    grid: int = 41
    roll_max: float | None = None
    roll_rate_max: float | None = None
    horizon: float = 10.0
    period: float = 0.01
    substeps: int = 2
    roll_tol: float = math.radians(1.0)
    rate_tol: float = math.radians(2.0)
    params: BikebotParams = field(default_factory=BikebotParams)
    gains: EicGains = field(default_factory=EicGains)
    orbit: OrbitGains = field(default_factory=lambda: OrbitGains(amplitude=0.0))

    def __post_init__(self):
        if self.controller not in CONTROLLERS:
            raise ValueError(f"RoaConfig.controller must be one of {CONTROLLERS}, got {self.controller!r}")
        for name, (eic, gyro) in _AXIS_DEFAULTS.items():
            if getattr(self, name) is None:
                object.__setattr__(self, name, eic if self.controller == "eic" else gyro)
        if not (isinstance(self.grid, int) and self.grid >= 3):
            raise ValueError(f"RoaConfig.grid must be an integer >= 3, got {self.grid!r}")
        if not (isinstance(self.substeps, int) and self.substeps >= 1):
            raise ValueError(f"RoaConfig.substeps must be an integer >= 1, got {self.substeps!r}")
        for name in ("roll_max", "roll_rate_max", "horizon", "period", "roll_tol", "rate_tol"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"RoaConfig.{name} must be a finite number > 0, got {v!r}")
        v = self.speed
        if not (isinstance(v, (int, float)) and math.isfinite(v) and 0 <= v <= self.params.v_max):
            raise ValueError(f"RoaConfig.speed must lie in [0, v_max = {self.params.v_max:g}] m/s, got {v!r}")
        if self.controller == "gyro" and v != 0:
            raise ValueError(
                f"RoaConfig.speed = {v:g} m/s: the gyro's region is computed at standstill (with the "
                "steering at zero the roll dynamics do not depend on the speed)"
            )
        if self.controller == "eic" and v < laws.V_MIN:
            raise ValueError(
                f"RoaConfig.speed = {v:g} m/s is below the EIC controller's minimum {laws.V_MIN:g} m/s"
            )

    def replace(self, **changes) -> RoaConfig:
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        return config_io.to_data(self)

    @classmethod
    def from_dict(cls, d: dict) -> RoaConfig:
        return config_io.from_data(cls, d)

    def axes(self) -> tuple[np.ndarray, np.ndarray]:
        """(rolls rad, roll rates rad/s) of the grid."""
        return (
            np.linspace(-self.roll_max, self.roll_max, self.grid),
            np.linspace(-self.roll_rate_max, self.roll_rate_max, self.grid),
        )

    def grid_states(self) -> tuple[np.ndarray, np.ndarray]:
        """(roll, roll_rate) of all grid points, flattened (roll-rate-major:
        index = i_rate * grid + i_roll)."""
        rolls, rates = self.axes()
        R, W = np.meshgrid(rolls, rates)
        return R.ravel(), W.ravel()


def initial_states(cfg: RoaConfig, roll, roll_rate) -> np.ndarray:
    """Plant states (9, N) for released (roll, roll_rate): at the origin
    heading +X at ``cfg.speed``, steering and pivot at zero."""
    roll = np.asarray(roll, float)
    x = np.zeros((9, roll.size))
    x[3] = cfg.speed
    x[6] = roll
    x[7] = np.broadcast_to(np.asarray(roll_rate, float), roll.shape)
    return x


def trajectory(cfg: RoaConfig):
    """The reference of the sweep: a line at ``speed`` for the EIC, rest for
    the gyro (raises ValueError for a speed the bike cannot run at)."""
    from bikebot_drake.trajectories import Line, Rest

    if cfg.controller == "eic":
        return Line(speed=cfg.speed, duration=cfg.horizon + 1.0, params=cfg.params)
    return Rest(duration=cfg.horizon + 1.0, params=cfg.params)


#: Step refinement for the samples in which an element reaches a stop.
REFINE = 32


def _hold_sample(p: BikebotParams, x, u, period: float, substeps: int):
    """One controller period of the plant with the actuation ``u`` held: RK4
    in ``substeps`` steps, the angles kept within their stops. Returns the
    state and whether the roll passed the fall angle on the way."""
    h = period / substeps
    down = np.zeros(x.shape[1], bool)
    for _ in range(substeps):
        k1 = eq.plant_dynamics(p, x, u)
        k2 = eq.plant_dynamics(p, x + 0.5 * h * k1, u)
        k3 = eq.plant_dynamics(p, x + 0.5 * h * k2, u)
        k4 = eq.plant_dynamics(p, x + h * k3, u)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        # The plant's stopped_rate holds an angle at its stop; a step that
        # crosses it is brought back onto it.
        x[5] = np.clip(x[5], -p.steer_max, p.steer_max)
        x[8] = np.clip(x[8], -p.phi_w_max, p.phi_w_max)
        down |= np.abs(x[6]) > p.roll_fall
    return x, down


def _reached_a_stop(p: BikebotParams, before, after):
    """Elements whose steering or pivot arrived at a stop during the sample."""
    steer_in = np.abs(before[5]) < p.steer_max
    pivot_in = np.abs(before[8]) < p.phi_w_max
    return (steer_in & (np.abs(after[5]) >= p.steer_max)) | (pivot_in & (np.abs(after[8]) >= p.phi_w_max))


@dataclass
class BatchOutcome:
    """Per initial condition: recovered (bool), fell (bool), failed (bool:
    controller or non-finite), final state (9, N), final target roll (rad)."""

    recovered: np.ndarray
    fell: np.ndarray
    failed: np.ndarray
    final_state: np.ndarray
    target: np.ndarray


def _eic_sample(cfg: RoaConfig, x, ref, guess):
    """(actuation, roll_e, ok) of controller C on the batch ``x``; elements
    where the laws raise are marked not ok (the Drake run ends there)."""
    p = cfg.params
    try:
        u, d = laws.eic_control(p, cfg.gains, x, ref, guess=guess)
        return u, d["roll_e"], np.ones(x.shape[1], bool)
    except laws.EicError:
        pass
    n = x.shape[1]
    u, roll_e, ok = np.zeros((3, n)), np.zeros(n), np.zeros(n, bool)
    for j in range(n):
        try:
            g = None if guess is None else guess[j : j + 1]
            uj, dj = laws.eic_control(p, cfg.gains, x[:, j : j + 1], ref, guess=g)
        except laws.EicError:
            continue
        u[:, j], roll_e[j], ok[j] = uj[:, 0], dj["roll_e"][0], True
    return u, roll_e, ok


def simulate_batch(cfg: RoaConfig, x0: np.ndarray) -> BatchOutcome:
    """Run the sampled closed loop of ``cfg`` from the states ``x0`` (9, N).

    Elements that fall or fail are dropped from the batch as they do, so
    the cost falls with the region.
    """
    p = cfg.params
    n = x0.shape[1]
    traj = trajectory(cfg)
    steps = int(round(cfg.horizon / cfg.period))
    x = x0.astype(float).copy()
    alive = np.arange(n)
    fell = np.zeros(n, bool)
    failed = np.zeros(n, bool)
    final = x0.astype(float).copy()
    target = np.zeros(n)
    roll_e = np.zeros(n)  # the EIC's warm start; zeros = none
    u_w_prev = np.zeros(n)
    with np.errstate(all="ignore"):
        for k in range(steps):
            if alive.size == 0:
                break
            ref = traj.reference_vector(k * cfg.period)[:, None]  # broadcasts over the batch
            if cfg.controller == "eic":
                slow = x[3] < laws.V_MIN
                u = np.zeros((3, alive.size))
                ok = ~slow
                if ok.any():
                    # As EicController: no warm start at the first sample, then phi_b^e held.
                    guess = None if k == 0 else roll_e[ok]
                    u[:, ok], re, ok_sub = _eic_sample(cfg, x[:, ok], ref, guess)
                    roll_e[ok] = re
                    ok[np.nonzero(ok)[0][~ok_sub]] = False
            else:
                jerk, u_w_cmd = stationary_command(
                    p, cfg.gains, cfg.orbit, x, ref, u_w_prev, HOLD_LAG_FRACTION * cfg.period
                )
                u_w_prev = limit_pivot_rate(p, x[8], u_w_cmd, u_w_prev, cfg.period)
                steer_rate = steer_return_rate(p, x[5])
                u = eq.stack([jerk, steer_rate, u_w_prev])
                ok = np.isfinite(u).all(axis=0)
            x_start = x
            x, down = _hold_sample(p, x, u, cfg.period, cfg.substeps)
            # Where a stop was reached within the sample, the fixed step lands
            # up to a step's travel late (first order in h); Drake's
            # error-controlled integrator resolves the impact. Redo those
            # elements with steps REFINE times smaller.
            hit = _reached_a_stop(p, x_start, x)
            if hit.any():
                x[:, hit], down[hit] = _hold_sample(
                    p, x_start[:, hit], u[:, hit], cfg.period, cfg.substeps * REFINE
                )
            bad = ~np.isfinite(x).all(axis=0) | ~ok
            fell[alive[down & ~bad]] = True
            failed[alive[bad]] = True
            keep = ~(down | bad)
            final[:, alive[~keep]] = x[:, ~keep]
            alive, x = alive[keep], x[:, keep]
            roll_e = roll_e[keep]
            u_w_prev = u_w_prev[keep]
    final[:, alive] = x
    if cfg.controller == "eic" and alive.size:
        # The target at T: phi_b^e of the controller's last sample.
        target[alive] = roll_e
    done = ~(fell | failed)
    recovered = done & (np.abs(final[6] - target) < cfg.roll_tol) & (np.abs(final[7]) < cfg.rate_tol)
    return BatchOutcome(recovered, fell, failed, final, target)


@dataclass
class RoaResult:
    """A sampled region: the grid axes (rad, rad/s), the recovered map
    (grid x grid, [i_rate, i_roll]), its area (deg x deg/s and as a fraction
    of the grid), and the wall time (s)."""

    config: RoaConfig
    rolls: np.ndarray
    roll_rates: np.ndarray
    recovered: np.ndarray
    area_deg2_per_s: float
    fraction: float
    wall_s: float

    def to_dict(self) -> dict:
        return {
            "config": self.config.to_dict(),
            "rolls_rad": self.rolls.tolist(),
            "roll_rates_rad_s": self.roll_rates.tolist(),
            "recovered": self.recovered.astype(int).tolist(),
            "area_deg2_per_s": self.area_deg2_per_s,
            "fraction": self.fraction,
            "wall_s": self.wall_s,
        }

    @classmethod
    def from_dict(cls, d: dict) -> RoaResult:
        return cls(
            RoaConfig.from_dict(d["config"]),
            np.array(d["rolls_rad"]),
            np.array(d["roll_rates_rad_s"]),
            np.array(d["recovered"], bool),
            d["area_deg2_per_s"],
            d["fraction"],
            d["wall_s"],
        )

    def contains(self, roll, roll_rate) -> np.ndarray:
        """True where (roll rad, roll_rate rad/s) falls in a recovered grid
        cell (nearest grid point; False outside the grid)."""
        roll, roll_rate = np.broadcast_arrays(np.asarray(roll, float), np.asarray(roll_rate, float))
        dr = self.rolls[1] - self.rolls[0]
        dw = self.roll_rates[1] - self.roll_rates[0]
        i = np.rint((roll - self.rolls[0]) / dr).astype(int)
        j = np.rint((roll_rate - self.roll_rates[0]) / dw).astype(int)
        inside = (i >= 0) & (i < self.rolls.size) & (j >= 0) & (j < self.roll_rates.size)
        out = np.zeros(roll.shape, bool)
        out[inside] = self.recovered[j[inside], i[inside]]
        return out


def sampled_roa(cfg: RoaConfig) -> RoaResult:
    """The sampled region of attraction of ``cfg`` on its grid."""
    import time

    wall = time.perf_counter()
    roll, rate = cfg.grid_states()
    out = simulate_batch(cfg, initial_states(cfg, roll, rate))
    rec = out.recovered.reshape(cfg.grid, cfg.grid)
    rolls, rates = cfg.axes()
    cell = math.degrees(rolls[1] - rolls[0]) * math.degrees(rates[1] - rates[0])
    return RoaResult(
        cfg,
        rolls,
        rates,
        rec,
        float(rec.sum() * cell),
        float(rec.mean()),
        time.perf_counter() - wall,
    )


# ---------------------------------------------------------------------------
# The same initial conditions through the Drake diagram
# ---------------------------------------------------------------------------


def drake_config(cfg: RoaConfig):
    """The SimulationConfig whose diagram (simulation.build_diagram) runs the
    loop of ``cfg``: the line scenario under C, or the stationary scenario
    with the orbital law at amplitude 0."""
    from bikebot_drake.simulation import SimulationConfig

    common = dict(params=cfg.params, gains=cfg.gains, period=cfg.period, duration=cfg.horizon, transient=0.0)
    if cfg.controller == "eic":
        return SimulationConfig(scenario="line", speed=cfg.speed, controller="C", **common)
    return SimulationConfig(scenario="stationary", orbit=cfg.orbit, **common)


def simulate_drake(cfg: RoaConfig, x0: np.ndarray) -> dict:
    """Run one initial state (9,) through the Drake Simulator on the real
    diagram, with simulation.simulate's integrator settings, and classify it
    with the same criterion. Returns {"recovered", "fell", "failed",
    "final_state", "target"}."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import EventStatus

    from bikebot_drake.controllers.eic_laws import DIAGNOSTIC_NAMES, EicError
    from bikebot_drake.loop.build import build_diagram
    from bikebot_drake.plant.bikebot import NonFiniteError

    p = cfg.params
    sim_cfg = drake_config(cfg)
    diagram, h = build_diagram(sim_cfg)
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    plant = h["plant"]
    plant.GetMyMutableContextFromRoot(context).SetContinuousState(np.asarray(x0, float))
    integrator = simulator.get_mutable_integrator()
    integrator.set_target_accuracy(1e-6)
    integrator.set_maximum_step_size(cfg.period)
    outcome = {"fell": False, "failed": False}

    def monitor(root_context):
        x = plant.GetMyContextFromRoot(root_context).get_continuous_state_vector().CopyToVector()
        if not np.all(np.isfinite(x)):
            outcome["failed"] = True
        elif abs(x[6]) > p.roll_fall:
            outcome["fell"] = True
        else:
            return EventStatus.Succeeded()
        return EventStatus.ReachedTermination(diagram, "fell or non-finite")

    simulator.set_monitor(monitor)
    try:
        simulator.Initialize()
        simulator.AdvanceTo(cfg.horizon)
    except (EicError, NonFiniteError, RuntimeError):
        outcome["failed"] = True
    x = plant.GetMyContextFromRoot(context).get_continuous_state_vector().CopyToVector()
    target = 0.0
    if cfg.controller == "eic":
        ctl = h["controller"]
        diag = ctl.GetOutputPort("diagnostics").Eval(ctl.GetMyContextFromRoot(context))
        target = float(diag[DIAGNOSTIC_NAMES.index("roll_e")])
    done = not (outcome["fell"] or outcome["failed"])
    recovered = bool(done and abs(x[6] - target) < cfg.roll_tol and abs(x[7]) < cfg.rate_tol)
    return {**outcome, "recovered": recovered, "final_state": x, "target": target}


def agreement(cfg: RoaConfig, n: int, seed: int = 0) -> dict:
    """Classify ``n`` random grid points of ``cfg`` by the batch and by the
    Drake Simulator; return {"n", "agree", "fraction", "disagreements":
    [(roll rad, roll_rate rad/s, batch, drake)], "batch_s_per_ic",
    "drake_s_per_ic"}."""
    import time

    roll, rate = cfg.grid_states()
    rng = np.random.default_rng(seed)
    pick = rng.choice(roll.size, size=min(n, roll.size), replace=False)
    x0 = initial_states(cfg, roll[pick], rate[pick])
    t0 = time.perf_counter()
    batch = simulate_batch(cfg, x0).recovered
    t1 = time.perf_counter()
    drake = np.array([simulate_drake(cfg, x0[:, j])["recovered"] for j in range(x0.shape[1])])
    t2 = time.perf_counter()
    same = batch == drake
    return {
        "n": int(same.size),
        "agree": int(same.sum()),
        "fraction": float(same.mean()) if same.size else 1.0,
        "disagreements": [
            (float(roll[pick][j]), float(rate[pick][j]), bool(batch[j]), bool(drake[j]))
            for j in np.nonzero(~same)[0]
        ],
        "batch_s_per_ic": (t1 - t0) / max(same.size, 1),
        "drake_s_per_ic": (t2 - t1) / max(same.size, 1),
    }

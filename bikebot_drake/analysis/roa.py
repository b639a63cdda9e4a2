"""Regions of attraction by sampling: batched sweeps of the 100 Hz closed loops.

For one speed the sweep releases the bike from every (roll, roll rate) of a
grid at once and runs the same sampled-data loop the Drake diagram of
:func:`bikebot_drake.loop.build.build_diagram` runs, with the same objects:

- the controller is the diagram's law (:func:`loop_laws`), called on the
  whole batch every ``period`` s and held (zero-order hold), its memory
  carried per element: "eic" is :class:`~bikebot_drake.controllers.eic.EicLaw`
  (controller C on a straight line at the speed; the warm start of Eq. 13),
  "gyro" :class:`~bikebot_drake.controllers.gyro.GyroLaw` in its stationary
  mode with the orbital law at amplitude 0 (upright regulation, E_d = 0;
  the held pivot rate);
- the plant is :func:`bikebot_drake.plant.equations.plant_dynamics`, batched
  over the initial conditions (one column each), integrated with RK4 between
  samples (``substeps`` steps per period). Under the held actuation the
  steering and the pivot move linearly, so the time at which one reaches
  its stop is exact: the step is split there, the angle set onto the stop,
  and the rest integrated with the rate the plant cuts
  (:func:`~bikebot_drake.plant.equations.stopped_rate`).

Where numba is present the same loop runs compiled, one element at a time
through the whole horizon (:mod:`bikebot_drake.analysis.roa_compiled`,
built from the same law and plant functions); ``simulate_batch(...,
compiled=False)`` runs the numpy batch below.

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
from bikebot_drake.controllers.eic import EicLaw
from bikebot_drake.controllers.eic_laws import DIAGNOSTIC_NAMES, EicError, EicGains
from bikebot_drake.controllers.gyro import GyroLaw
from bikebot_drake.controllers.gyro_laws import OrbitGains
from bikebot_drake.controllers.law import Law
from bikebot_drake.controllers.supervisor import STATIONARY
from bikebot_drake.params import BikebotParams
from bikebot_drake.plant import equations as eq
from bikebot_drake.plant.bikebot import ACTUATION_NAMES, BikebotState

CONTROLLERS = ("eic", "gyro")
#: Plants :func:`simulate_drake` runs: the riderless plant of the batch, or
#: the Whipple bicycle (Drake only: the batch is the kinematic plant's).
DRAKE_MODELS = ("bikebot", "whipple")
#: Default half-widths of the grid axes (rad, rad/s): (EIC, gyro).
_AXIS_DEFAULTS = {
    "roll_max": (math.radians(30.0), math.radians(3.0)),
    "roll_rate_max": (math.radians(90.0), math.radians(10.0)),
}


@dataclass(frozen=True)
class RoaConfig(config_io.Record):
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
        """A copy with ``changes``. A change of controller also changes an axis
        half-width that was the old controller's default (and is not given)
        to the new one's: ``RoaConfig().replace(controller="gyro", speed=0)``
        has the gyro's axes, as ``RoaConfig(controller="gyro", speed=0)``."""
        new = changes.get("controller", self.controller)
        if new != self.controller and self.controller in CONTROLLERS:
            old_i = CONTROLLERS.index(self.controller)
            for name, defaults in _AXIS_DEFAULTS.items():
                if name not in changes and getattr(self, name) == defaults[old_i]:
                    changes[name] = None
        return dataclasses.replace(self, **changes)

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
    s = BikebotState(x)
    s.speed, s.roll = cfg.speed, roll
    s.roll_rate = np.broadcast_to(np.asarray(roll_rate, float), roll.shape)
    return x


def trajectory(cfg: RoaConfig):
    """The reference of the sweep: a line at ``speed`` for the EIC, rest for
    the gyro (raises ValueError for a speed the bike cannot run at)."""
    from bikebot_drake.trajectories import Line, Rest

    if cfg.controller == "eic":
        return Line(speed=cfg.speed, duration=cfg.horizon + 1.0, params=cfg.params)
    return Rest(duration=cfg.horizon + 1.0, params=cfg.params)


def loop_laws(cfg: RoaConfig) -> Law:
    """The control law of :func:`drake_config`'s diagram, built from ``cfg``:
    :class:`EicLaw` for "eic" (the line scenario under C), or
    :class:`GyroLaw` sampled every ``cfg.period`` for "gyro" (the stationary
    scenario; at standstill its supervisor holds the stationary mode and
    its idle EIC law gives zeros, which :func:`simulate_batch` feeds)."""
    if cfg.controller == "eic":
        return EicLaw(cfg.params, cfg.gains)
    return GyroLaw(cfg.params, cfg.gains, cfg.orbit, period=cfg.period)


def call_law(law: Law, time: float, inputs: dict, memory: np.ndarray, errors=(EicError,)):
    """``law(time, inputs, memory)`` on a batch (samples along the last
    axis), element by element where the whole batch raises one of
    ``errors``: an element whose law raises is marked not ok (its outputs
    zero, its memory kept), as the Drake run ends there.

    Returns:
        (outputs, new_memory, ok): the law's outputs and memory, and a bool
        per element.
    """
    n = memory.shape[-1]
    try:
        outputs, new_memory = law(time, inputs, memory)
        return outputs, np.asarray(new_memory, float), np.ones(n, bool)
    except errors:
        pass
    outputs = {port: np.zeros((len(names), n)) for port, names in law.outputs.items()}
    new_memory = np.array(memory, float)
    ok = np.zeros(n, bool)
    for j in range(n):
        one = {k: v[..., j : j + 1] if np.shape(v)[-1] == n else v for k, v in inputs.items()}
        try:
            out, mem = law(time, one, memory[..., j : j + 1])
        except errors:
            continue
        for port in outputs:
            outputs[port][:, j] = np.asarray(out[port], float)[:, 0]
        new_memory[:, j] = np.asarray(mem, float)[:, 0]
        ok[j] = True
    return outputs, new_memory, ok


#: The angles the plant stops: (state index, actuation index of their rate,
#: name of the limit in BikebotParams).
_STOPS = ((5, 1, "steer_max"), (8, 2, "phi_w_max"))
#: A step that ends on a stop is shortened by this fraction, so that its last
#: RK4 stage still sees the angle inside and the rate before the stop.
_STOP_MARGIN = 1e-9


def _rk4(p: BikebotParams, x, u, h):
    k1 = eq.plant_dynamics(p, x, u)
    k2 = eq.plant_dynamics(p, x + 0.5 * h * k1, u)
    k3 = eq.plant_dynamics(p, x + 0.5 * h * k2, u)
    k4 = eq.plant_dynamics(p, x + h * k3, u)
    return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def _time_to_stops(p: BikebotParams, x, u):
    """Per element and stop, the time (s) at which the held rate brings the
    angle onto the stop it moves toward (inf if none): the rate the plant
    applies (:func:`~bikebot_drake.plant.equations.stopped_rate`) is
    constant between samples, so the angle moves linearly and the hit time
    is exact."""
    out = []
    for i, j, name in _STOPS:
        limit = getattr(p, name)
        rate = eq.stopped_rate(x[i], u[j], limit)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (np.sign(rate) * limit - x[i]) / rate
        out.append(np.where((rate != 0) & (np.abs(x[i]) < limit), t, np.inf))
    return out


def _step(p: BikebotParams, x, u, h: float):
    """Advance every element by h s under the held actuation ``u`` as the
    plant moves: a step in which an angle reaches its stop is split there
    (RK4 to the hit, the angle set onto the stop, then on with the rate the
    plant cuts). Returns the state and whether a stop was reached."""
    x = x.copy()
    left = np.full(x.shape[1], float(h))
    todo = np.arange(x.shape[1])
    reached = np.zeros(x.shape[1], bool)
    while todo.size:  # at most once per stop and once more: each stop is hit once
        xs, us, rest = x[:, todo], u[:, todo], left[todo]
        hits = _time_to_stops(p, xs, us)
        first = np.minimum(rest, np.minimum(*hits))
        stops = first < rest
        dt = np.where(stops, first * (1 - _STOP_MARGIN), rest)
        xs = _rk4(p, xs, us, dt)
        for (i, _, name), t_hit in zip(_STOPS, hits, strict=True):
            on = stops & (t_hit <= first)
            xs[i] = np.where(on, np.sign(xs[i]) * getattr(p, name), xs[i])
        x[:, todo] = xs
        left[todo] = rest - dt
        reached[todo[stops]] = True
        todo = todo[stops]
    return x, reached


def _hold_sample(p: BikebotParams, x, u, period: float, substeps: int):
    """One controller period of the plant with the actuation ``u`` held:
    ``substeps`` RK4 steps, each split at the stops (:func:`_step`). Returns
    the state, whether the roll passed the fall angle on the way and
    whether a stop was reached."""
    h = period / substeps
    down = np.zeros(x.shape[1], bool)
    reached = np.zeros(x.shape[1], bool)
    for _ in range(substeps):
        x, hit = _step(p, x, u, h)
        reached |= hit
        down |= np.abs(BikebotState(x).roll) > p.roll_fall
    return x, down, reached


@dataclass
class BatchOutcome:
    """Per initial condition: recovered (bool), fell (bool), failed (bool:
    controller or non-finite), saturated (bool: the steering or the pivot
    reached a stop), final state (9, N), final target roll (rad)."""

    recovered: np.ndarray
    fell: np.ndarray
    failed: np.ndarray
    final_state: np.ndarray
    target: np.ndarray
    saturated: np.ndarray


def simulate_batch(
    cfg: RoaConfig, x0: np.ndarray, memory0=None, t0: float = 0.0, compiled: bool | None = None
) -> BatchOutcome:
    """Run the sampled closed loop of ``cfg`` from the states ``x0`` (9, N):
    the law of :func:`loop_laws`, sampled every ``cfg.period`` s with its
    memory carried per element, and the plant held in between
    (:func:`_hold_sample`).

    ``memory0``: the law's memory at the first sample (its
    ``memory_names``, broadcast to (m, N); default its initial memory), e.g.
    the gyro's pivot rate at a hand-over; ``t0``: s, the time of the first
    sample (a law that starts from rest at t = 0, as the gyro's does, reads
    ``memory0`` only from ``t0 >= period``).

    Elements that fall or fail are dropped from the batch as they do, so
    the cost falls with the region.

    ``compiled``: None (default) runs the compiled kernel of
    :mod:`bikebot_drake.analysis.roa_compiled` where numba is available and
    the generic numpy batch otherwise; False the generic batch; True the
    kernel (ValueError without numba). The kernel hands the elements whose
    BEM Newton loop does not converge back to the generic batch. A batch
    that starts from a given ``memory0`` or at ``t0 != 0`` runs the generic
    batch (the kernel starts every law from rest at t = 0).
    """
    from bikebot_drake.analysis import roa_compiled

    fresh = memory0 is None and t0 == 0.0
    if compiled is None:
        compiled = fresh and roa_compiled.available()
    if compiled and not fresh:
        raise ValueError("simulate_batch(compiled=True) starts from rest at t0 = 0: pass memory0=None, t0=0")
    if not compiled:
        return _simulate_generic(cfg, x0, memory0, t0)
    if not roa_compiled.available():
        raise ValueError(
            "simulate_batch(compiled=True) needs numba and BIKEBOT_COMPILE other than off/python"
        )
    x0 = np.asarray(x0, float)
    final, status, target, saturated, _ = roa_compiled.simulate_compiled(cfg, x0)
    deferred = status == roa_compiled.DEFERRED
    fell, failed = status == roa_compiled.FELL, status == roa_compiled.FAILED
    if deferred.any():
        again = _simulate_generic(cfg, x0[:, deferred])
        final[:, deferred], target[deferred], saturated[deferred] = (
            again.final_state,
            again.target,
            again.saturated,
        )
        fell[deferred], failed[deferred] = again.fell, again.failed
    return _outcome(cfg, fell, failed, final, target, saturated)


def _outcome(cfg: RoaConfig, fell, failed, final, target, saturated) -> BatchOutcome:
    """The criterion of the module's docstring on a finished batch."""
    done = ~(fell | failed)
    recovered = done & (np.abs(final[6] - target) < cfg.roll_tol) & (np.abs(final[7]) < cfg.rate_tol)
    return BatchOutcome(recovered, fell, failed, final, target, saturated)


def _simulate_generic(cfg: RoaConfig, x0: np.ndarray, memory0=None, t0: float = 0.0) -> BatchOutcome:
    """:func:`simulate_batch` on numpy batches: the generic laws and plant."""
    p = cfg.params
    n = x0.shape[1]
    traj = trajectory(cfg)
    law = loop_laws(cfg)
    steps = int(round(cfg.horizon / cfg.period))
    x = x0.astype(float).copy()
    alive = np.arange(n)
    fell = np.zeros(n, bool)
    failed = np.zeros(n, bool)
    saturated = np.zeros(n, bool)
    final = x0.astype(float).copy()
    target = np.zeros(n)
    if memory0 is None:
        memory = np.repeat(law.initial_memory().astype(float)[:, None], n, axis=1)
    else:
        m0 = np.asarray(memory0, float)
        m0 = m0[:, None] if m0.ndim == 1 else m0
        memory = np.array(np.broadcast_to(m0, (len(law.memory_names), n)))
    if cfg.controller == "gyro":
        # What the diagram's idle EIC law and its supervisor give at standstill.
        fixed = {
            "eic_actuation": np.zeros((len(ACTUATION_NAMES), 1)),
            "eic_diagnostics": np.zeros((len(DIAGNOSTIC_NAMES), 1)),
            "mode": np.array([[float(STATIONARY)], [0.0], [0.0]]),
        }
    else:
        fixed = {}
    with np.errstate(all="ignore"):
        for k in range(steps):
            if alive.size == 0:
                break
            t = t0 + k * cfg.period
            ref = traj.reference_vector(t)[:, None]  # broadcasts over the batch
            inputs = {"state": x, "reference": ref, **fixed}
            outputs, memory, ok = call_law(law, t, inputs, memory)
            u = np.asarray(outputs["actuation"], float)
            ok &= np.isfinite(u).all(axis=0)
            x, down, hit = _hold_sample(p, x, u, cfg.period, cfg.substeps)
            saturated[alive[hit]] = True
            bad = ~np.isfinite(x).all(axis=0) | ~ok
            fell[alive[down & ~bad]] = True
            failed[alive[bad]] = True
            keep = ~(down | bad)
            final[:, alive[~keep]] = x[:, ~keep]
            alive, x, memory = alive[keep], x[:, keep], memory[:, keep]
    final[:, alive] = x
    if cfg.controller == "eic" and alive.size:
        # The target at T: phi_b^e of the controller's last sample (its memory).
        target[alive] = memory[0]
    return _outcome(cfg, fell, failed, final, target, saturated)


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


def drake_config(cfg: RoaConfig, model: str = "bikebot"):
    """The SimulationConfig whose diagram (loop.build.build_diagram) runs the
    loop of ``cfg``: the line scenario under C, or the stationary scenario
    with the orbital law at amplitude 0; with ``model="whipple"`` the same
    fields as a WhippleConfig (the Whipple bicycle behind its servos)."""
    from bikebot_drake.simulation import SimulationConfig
    from bikebot_drake.whipple_simulation import WhippleConfig

    if model not in DRAKE_MODELS:
        raise ValueError(f"roa model must be one of {DRAKE_MODELS}, got {model!r}")
    kind = WhippleConfig if model == "whipple" else SimulationConfig
    common = dict(params=cfg.params, gains=cfg.gains, period=cfg.period, duration=cfg.horizon, transient=0.0)
    if cfg.controller == "eic":
        return kind(scenario="line", speed=cfg.speed, controller="C", **common)
    return kind(scenario="stationary", orbit=cfg.orbit, **common)


def simulate_drake(cfg: RoaConfig, x0: np.ndarray, model: str = "bikebot") -> dict:
    """Run one initial state (9,) through the Drake Simulator on the real
    diagram, with simulation.simulate's integrator settings, and classify it
    with the same criterion. Returns {"recovered", "fell", "failed",
    "final_state", "target"}.

    ``model="whipple"``: the Whipple bicycle (:func:`drake_config`) released
    at the same roll, roll rate, steer, pivot and speed (rolling upright
    otherwise, its servos' commands at the released steer and speed); the
    criterion is applied to what the laws measure
    (:meth:`WhippleModel.measured`), "final_state" is that (9,) vector."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import EventStatus

    from bikebot_drake.controllers.eic_laws import DIAGNOSTIC_NAMES, EicError
    from bikebot_drake.loop.build import build_diagram
    from bikebot_drake.plant.model import NonFiniteError

    sim_cfg = drake_config(cfg, model)
    diagram, h = build_diagram(sim_cfg)
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    plant = h["plant"]
    x0 = np.asarray(x0, float)
    if model == "whipple":
        s0 = BikebotState(x0)
        start = {n: getattr(s0, n) for n in ("roll", "roll_rate", "steer", "pivot")}
        x_plant = plant.model.upright_state(float(s0.speed), **start)
        servo_ctx = h["servo"].GetMyMutableContextFromRoot(context)
        servo_ctx.SetContinuousState(np.array([s0.steer, s0.speed, s0.accel]))
    else:
        x_plant = x0
    plant.GetMyMutableContextFromRoot(context).SetContinuousState(x_plant)
    integrator = simulator.get_mutable_integrator()
    integrator.set_target_accuracy(1e-6)
    integrator.set_maximum_step_size(cfg.period)
    outcome = {"fell": False, "failed": False}

    def monitor(root_context):
        x = plant.GetMyContextFromRoot(root_context).get_continuous_state_vector().CopyToVector()
        if not np.all(np.isfinite(x)):
            outcome["failed"] = True
        elif plant.model.fallen(x):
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
    if model == "whipple":
        x = np.asarray(plant.model.measured(x), float)
    target = 0.0
    if cfg.controller == "eic":
        ctl = h["controller"]
        diag = ctl.GetOutputPort("diagnostics").Eval(ctl.GetMyContextFromRoot(context))
        target = float(diag[DIAGNOSTIC_NAMES.index("roll_e")])
    done = not (outcome["fell"] or outcome["failed"])
    s = BikebotState(x)
    recovered = bool(done and abs(s.roll - target) < cfg.roll_tol and abs(s.roll_rate) < cfg.rate_tol)
    return {**outcome, "recovered": recovered, "final_state": x, "target": target}


def _drake_recovered(item) -> bool:
    cfg, x0 = item
    return bool(simulate_drake(cfg, x0)["recovered"])


def drake_chunk(payload: dict) -> list[bool]:
    """A task of the sweep engine: the initial states ``payload["x0"]``
    (a list of (9,) lists) of the region ``payload["roa"]`` (RoaConfig data)
    through the Drake Simulator; whether each recovers."""
    cfg = RoaConfig.from_dict(payload["roa"])
    return [_drake_recovered((cfg, np.asarray(x, float))) for x in payload["x0"]]


def agreement(cfg: RoaConfig, n: int, seed: int = 0, jobs: int = 1, scheduler: str | None = None) -> dict:
    """Classify ``n`` random grid points of ``cfg`` (all of them when ``n``
    is at least the grid's size) by the batch and by the Drake Simulator,
    the Drake runs in this process (``jobs`` = 1) or on the sweep engine's
    local Dask cluster of ``jobs`` workers, or on the running Dask scheduler
    at ``scheduler`` (chunks of 8 points); return {"n", "agree",
    "fraction", "recovered" (by the batch), "saturated" (how many of the points drive the steering or
    the pivot onto a stop in the batch), "disagreements": [(roll rad,
    roll_rate rad/s, batch, drake)], "batch_s_per_ic", "drake_s_per_ic"
    (wall)}."""
    import time

    roll, rate = cfg.grid_states()
    if n >= roll.size:
        pick = np.arange(roll.size)
    else:
        pick = np.random.default_rng(seed).choice(roll.size, size=n, replace=False)
    x0 = initial_states(cfg, roll[pick], rate[pick])
    t0 = time.perf_counter()
    out = simulate_batch(cfg, x0)
    batch = out.recovered
    t1 = time.perf_counter()
    if jobs > 1 or scheduler is not None:
        from bikebot_drake.sweeps.engine import run_tasks

        chunks = {
            j: {"roa": cfg.to_dict(), "x0": x0[:, j : j + 8].T.tolist()} for j in range(0, x0.shape[1], 8)
        }
        done = {}
        run_tasks(drake_chunk, chunks.items(), on_result=done.__setitem__, workers=jobs, scheduler=scheduler,
                  desc="agreement", announce=lambda line: None)  # fmt: skip
        drake = np.array([b for j in sorted(done) for b in done[j]], bool)
    else:
        drake = np.array([_drake_recovered((cfg, x0[:, j])) for j in range(x0.shape[1])], bool)
    t2 = time.perf_counter()
    same = batch == drake
    return {
        "n": int(same.size),
        "agree": int(same.sum()),
        "fraction": float(same.mean()) if same.size else 1.0,
        "saturated": int(out.saturated.sum()),
        "recovered": int(batch.sum()),
        "disagreements": [
            (float(roll[pick][j]), float(rate[pick][j]), bool(batch[j]), bool(drake[j]))
            for j in np.nonzero(~same)[0]
        ],
        "batch_s_per_ic": (t1 - t0) / max(same.size, 1),
        "drake_s_per_ic": (t2 - t1) / max(same.size, 1),
    }

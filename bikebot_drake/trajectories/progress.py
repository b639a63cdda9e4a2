"""Path following with time suspension (the paper's Sec. 4.3 remedy, its Ref. 34).

The reference is any :class:`~bikebot_drake.trajectories.library.Trajectory`
played on a suspended clock: r_d(t) = p(tau(t)), where tau (s) is the
nominal time the reference has reached and rho = dtau/dt in [0, 1] its
progress rate. rho = 1 replays the nominal schedule; rho < 1 slows the
reference, and with it the bike, whose external law tracks r_d and its
derivatives. ``t - tau`` is the time lost against the nominal schedule.

The law, written once here:

- **Target rate** (:func:`progress_target`), from the controller's last
  sample: sigma = rho_min + (1 - rho_min) min(sigma_e, sigma_f), with
  sigma_e = clip((e_stop - |e_n|) / (e_stop - e_start), 0, 1) falling from 1
  at the cross-track error e_start to 0 at e_stop (m), and sigma_f = the
  ``feasibility_rate`` when the balance equilibrium is not feasible for the
  steering actuator: the internal law's steering-rate command to hold or
  reach phi_b^e (Eqs. 13-14) was cut by the rate limit or the steering stop
  (the EIC's ``saturated``), else 1. e_n is the part of e_p across the
  reference's travel (:func:`cross_track_error`): the along-track part is
  what slowing the reference creates, and fed back it would stop the
  reference altogether. rho_min (``min_rate``) keeps the bike above the
  EIC's minimum speed: a bicycle balances by moving.
- **Progress** (:func:`progress_rates`): three first-order lags in cascade,
  rho_1' = a (sigma - rho_1), rho_2' = a (rho_1 - rho_2),
  rho_3' = a (rho_2 - rho_3), and tau' = rho = rho_3. Each stage is a convex
  average of the one before, so every rho_i stays in [0, 1] when sigma does
  (and starts there), and rho has three continuous derivatives, which the
  reference's r_d'''' needs (:func:`progress_derivatives`).
- **Reference** (:func:`time_scaled`): the chain rule (Faa di Bruno) of
  p(tau(t)) up to the 4th order.

With sigma = 1 from the start, rho_i stay exactly 1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from bikebot_drake._math import clip_symmetric, stack
from bikebot_drake.trajectories.library import ORDERS, Trajectory
from bikebot_drake.trajectories.source import REFERENCE_NAMES

#: Output "progress" of :class:`PathFollowingSource`, with units.
PROGRESS_NAMES = (
    "tau",  # nominal time reached by the reference, s
    "progress_rate",  # rho = dtau/dt, 1
    "progress_target",  # sigma, the target rate of the last sample, 1
    "time_lost",  # t - tau, s
)
PROGRESS_UNITS = ("s", "1", "1", "s")


@dataclass(frozen=True)
class PathFollowing:
    """Settings of path following with time suspension (off by default).

    Args:
        enabled: False plays the reference on the nominal schedule (the
            diagram is then the plain TrajectorySource's).
        error_start_m: m, cross-track error |e_n| at which the target rate
            starts to fall below 1 (>= 0).
        error_stop_m: m, |e_n| at which it reaches min_rate (> error_start_m).
        feasibility_rate: sigma_f in [0, 1] while the balance equilibrium
            is not feasible for the steering actuator (the EIC's
            steering-rate command was limited); the default 0 sends the
            target to min_rate then (docs/tracking.md: 0.25 fell with
            paper-like sensors on one seed of two, 0 on neither).
        filter_rate_per_s: a, 1/s, the rate of each of the three lags (> 0).
        min_rate: rho_min in [0, 1], the lowest target rate.
        period: s, how often the target is re-read from the controller
            (> 0); the run's controller period when it has one.
    """

    enabled: bool = False
    error_start_m: float = 0.5
    error_stop_m: float = 1.5
    feasibility_rate: float = 0.0
    filter_rate_per_s: float = 5.0
    min_rate: float = 0.5
    period: float = 0.01

    def __post_init__(self):
        if not isinstance(self.enabled, bool):
            raise ValueError(f"PathFollowing.enabled must be true or false, got {self.enabled!r}")
        checks = (
            ("error_start_m", "m", lambda v: v >= 0, ">= 0"),
            ("error_stop_m", "m", lambda v: v > 0, "> 0"),
            ("feasibility_rate", "(1)", lambda v: 0 <= v <= 1, "in [0, 1]"),
            ("min_rate", "(1)", lambda v: 0 <= v <= 1, "in [0, 1]"),
            ("filter_rate_per_s", "1/s", lambda v: v > 0, "> 0"),
            ("period", "s", lambda v: v > 0, "> 0"),
        )
        for name, unit, ok, rule in checks:
            v = getattr(self, name)
            good = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
            if not (good and ok(v)):
                raise ValueError(f"PathFollowing.{name} must be a finite number {rule} {unit}, got {v!r}")
        if not self.error_stop_m > self.error_start_m:
            raise ValueError(
                f"PathFollowing.error_stop_m = {self.error_stop_m!r} m must exceed "
                f"error_start_m = {self.error_start_m!r} m"
            )


def cross_track_error(error_xy, velocity_xy):
    """The component of the tracking error e_p = (e_x, e_y) (m) across the
    reference's direction of travel r_d' (any units), m, signed (+ to the
    right of the travel). The along-track part is left out: slowing the
    reference makes it grow by itself."""
    speed = np.hypot(velocity_xy[0], velocity_xy[1])
    return (velocity_xy[0] * error_xy[1] - velocity_xy[1] * error_xy[0]) / speed


def progress_target(cfg: PathFollowing, cross_error, saturated):
    """sigma in [min_rate, 1], the target progress rate (module docstring):
    min(sigma_e(|``cross_error``|, m), sigma_f(``saturated``, 1 or 0)),
    elementwise."""
    span = cfg.error_stop_m - cfg.error_start_m
    sigma_e = 0.5 + clip_symmetric((cfg.error_stop_m - np.abs(cross_error)) / span - 0.5, 0.5)
    sigma_f = 1.0 - (1.0 - cfg.feasibility_rate) * saturated
    sigma = np.minimum(sigma_e, sigma_f)
    return cfg.min_rate + (1.0 - cfg.min_rate) * sigma


def progress_rates(cfg: PathFollowing, rho, sigma):
    """Time derivatives of the three lags rho = (rho_1, rho_2, rho_3) (1/s)
    under the held target ``sigma``."""
    a = cfg.filter_rate_per_s
    return stack([a * (sigma - rho[0]), a * (rho[0] - rho[1]), a * (rho[1] - rho[2])])


def progress_derivatives(cfg: PathFollowing, rho, sigma):
    """tau', tau'', tau''', tau'''' (1, 1/s, 1/s^2, 1/s^3) of the cascade
    under the held ``sigma``: tau' = rho_3 and the derivatives of the lags."""
    a = cfg.filter_rate_per_s
    r1, r2, r3 = rho
    return stack(
        [
            r3,
            a * (r2 - r3),
            a**2 * (r1 - 2 * r2 + r3),
            a**3 * (sigma - 3 * r1 + 3 * r2 - r3),
        ]
    )


def time_scaled(d, tau_derivs):
    """Derivatives (5, 2, ...) of r(t) = p(tau(t)) by the chain rule, from
    ``d`` = p and its derivatives in tau (5, 2, ..., as
    :meth:`Trajectory.derivatives` gives them at tau) and ``tau_derivs`` =
    (tau', tau'', tau''', tau'''')."""
    t1, t2, t3, t4 = tau_derivs
    return stack(
        [
            d[0],
            d[1] * t1,
            d[2] * t1**2 + d[1] * t2,
            d[3] * t1**3 + 3 * d[2] * t1 * t2 + d[1] * t3,
            d[4] * t1**4 + 6 * d[3] * t1**2 * t2 + d[2] * (3 * t2**2 + 4 * t1 * t3) + d[1] * t4,
        ]
    )


class PathFollowingSource(LeafSystem):
    """The reference on a suspended clock (module docstring).

    Input port "diagnostics": the EIC controller's diagnostics (names
    ``diagnostic_names``; ``e_p`` in m and ``saturated`` are read).
    Output ports "reference" (10, :data:`REFERENCE_NAMES`, as
    TrajectorySource) and "progress" (:data:`PROGRESS_NAMES`).
    Continuous state: (tau, rho_1, rho_2, rho_3), starting at (0, 1, 1, 1).
    Discrete state: sigma, starting at 1, re-read every ``cfg.period`` s
    from the input (the controller's held output, so the input is the
    previous sample's). The outputs depend on the state only (no direct
    feedthrough), so the loop through the controller has no algebraic loop.

    Args:
        trajectory: any Trajectory, played in its nominal time tau.
        cfg: PathFollowing.
        diagnostic_names: the names of the diagnostics input.
    """

    def __init__(self, trajectory: Trajectory, cfg: PathFollowing, diagnostic_names):
        super().__init__()
        if not isinstance(trajectory, Trajectory):
            raise TypeError(f"PathFollowingSource needs a Trajectory, got {type(trajectory).__name__}")
        self.trajectory, self.cfg = trajectory, cfg
        names = tuple(diagnostic_names)
        self._i_ex, self._i_ey = names.index("e_x"), names.index("e_y")
        self._i_sat = names.index("saturated")
        self.DeclareVectorInputPort("diagnostics", len(names))
        self.DeclareContinuousState(BasicVector([0.0, 1.0, 1.0, 1.0]))
        self._sigma = self.DeclareDiscreteState(BasicVector([1.0]))
        self.DeclarePeriodicDiscreteUpdateEvent(cfg.period, 0.0, self._update)
        state = {self.all_state_ticket()}
        self.DeclareVectorOutputPort("reference", len(REFERENCE_NAMES), self._calc_reference, state)
        self.DeclareVectorOutputPort(
            "progress", len(PROGRESS_NAMES), self._calc_progress, {*state, self.time_ticket()}
        )

    def _parts(self, context):
        x = context.get_continuous_state_vector().CopyToVector()
        sigma = context.get_discrete_state(self._sigma).GetAtIndex(0)
        return x[0], x[1:], sigma

    def _update(self, context, discrete_state):
        diag = self.get_input_port(0).Eval(context)
        tau, rho, _ = self._parts(context)
        velocity = self.trajectory.derivatives(np.asarray(tau))[1]  # direction of r_d' at tau
        cross = cross_track_error((diag[self._i_ex], diag[self._i_ey]), velocity)
        sigma = progress_target(self.cfg, cross, diag[self._i_sat])
        discrete_state.set_value(self._sigma, [float(sigma)])

    def DoCalcTimeDerivatives(self, context, derivatives):
        _, rho, sigma = self._parts(context)
        rates = progress_rates(self.cfg, rho, sigma)
        derivatives.get_mutable_vector().SetFromVector(np.concatenate([[rho[2]], rates]))

    def _calc_reference(self, context, output):
        tau, rho, sigma = self._parts(context)
        d = self.trajectory.derivatives(np.asarray(tau))
        r = time_scaled(d, progress_derivatives(self.cfg, rho, sigma))
        output.SetFromVector(np.asarray(r, float).reshape(2 * ORDERS))

    def _calc_progress(self, context, output):
        tau, rho, sigma = self._parts(context)
        output.SetFromVector([tau, rho[2], sigma, context.get_time() - tau])

"""EIC control of the bikebot-rider system (paper Sec. 2.2, Eqs. 9-10).

The external law is the riderless one (Eqs. 6-8, reused from
:mod:`bikebot_drake.controllers.eic_laws`); what changes is the internal
subsystem, now two-dimensional in q = [phi_b, phi_h]:

1. :func:`solve_bem`: the balance equilibrium q_e of Eq. (9),
   F(q_e, u^ext, tau) = B(q_e) u^ext + tau - C(q_e, 0) - G(q_e) = 0, by
   Newton's method on the 2x2 system (external state v, psi' held; the
   steering is the one Eq. (1) needs for psi' at lean phi_b, as in the
   riderless BEM).
2. :func:`bem_derivatives`: q_e and its first two directional derivatives
   along the nominal external vector field N_ext (Eq. 8).
3. :func:`internal_law`: Eq. (10), u_bar^int = [u_psi, tau_h] =
   B_tau(q)^-1 (C + G + M v^int), v^int = L^2 q_e - a1 (q' - L q_e)
   - a0 (q - q_e): the controller steers and moves the trunk (the rider's
   "neuro-controller" of the paper). When tau_h is instead a measured input
   (a passive trunk held by its own law, or a replayed series), the steering
   alone is chosen so that phi_b'' = v^int_1 exactly, and phi_h follows.

Which tau enters the BEM: with the trunk torque from Eq. (10), the BEM uses
tau_h = 0 (the relaxed trunk), which is consistent: at q = q_e, q' = 0 the
law returns tau_h = 0 again. With a measured trunk torque the BEM uses the
measured value, as the paper computes Fig. 5's BEM from measured torque.
Along N_ext the trunk torque is held (its time derivative is not known).
"""

from __future__ import annotations

import math

import numpy as np

from bikebot_drake._jets import constant, taylor_root
from bikebot_drake._math import stack
from bikebot_drake._templates import quick_scope_lookup
from bikebot_drake.controllers.eic_laws import (
    V_MIN,
    EicError,
    EicGains,
    eic_control,
    external_flow_jets,
    external_state,
)
from bikebot_drake.controllers.law import Law, check_period, is_float_vector, law_system
from bikebot_drake.params import BikebotParams
from bikebot_drake.plant import equations as eq
from bikebot_drake.rider import equations as req
from bikebot_drake.rider.equations import STATE_NAMES, RiderState
from bikebot_drake.trajectories.source import REFERENCE_NAMES

#: Newton stops when both |F_i| are below this fraction of m_b g h_b (N m).
BEM_RELATIVE_TOLERANCE = 1e-11
#: The BEM is searched with |phi_b| and |phi_b + phi_h| below 90 deg (a trunk
#: lying flat is no rider).
_LIMIT = math.pi / 2 - 1e-6
TRUNK_MODES = ("eic", "measured")


class RiderBemInfeasibleError(EicError):
    """Eq. (9) has no solution for the given external input and trunk torque.

    Attributes: time (s), speed (m/s), yaw_rate (rad/s), yaw_accel (rad/s^2),
    trunk_torque (N m), reason (str).
    """

    def __init__(self, speed, yaw_rate_, yaw_accel_, trunk_torque, reason, time=None):
        self.speed, self.yaw_rate = float(speed), float(yaw_rate_)
        self.yaw_accel, self.trunk_torque, self.reason = float(yaw_accel_), float(trunk_torque), reason
        super().__init__(
            f"no bikebot-rider balance equilibrium (Eq. 9) with |phi_b|, |phi_b + phi_h| < 90 deg for "
            f"speed {self.speed:.3f} m/s, yaw rate {self.yaw_rate:.3f} rad/s, u_psi^ext "
            f"{self.yaw_accel:.3f} rad/s^2, trunk torque {self.trunk_torque:.3f} N m: {reason}",
            time,
        )


def bem_residual(p: BikebotParams, roll, trunk, speed, yaw_rate_, yaw_accel_, trunk_torque, pivot):
    """F(q, u^ext, tau) of Eq. (9) (N m), shape (2, ...): B(q) u + tau - C(q, 0)
    - G(q) with (v, psi') held and the steering from Eq. (1) at lean phi_b."""
    steer = eq.steer_for_yaw_rate(p, speed, yaw_rate_, roll)
    D = req.drift(p, speed, steer, roll, trunk, 0 * roll, 0 * roll, pivot)
    B = req.input_matrix(p, roll, trunk)
    return stack([D[0] + B[0, 1] * yaw_accel_, D[1] + B[1, 1] * yaw_accel_ + trunk_torque])


def _newton(p, args, x, tol, h=1e-7, iterations=40, residual=None):
    res = residual or (lambda *a: bem_residual(p, *a))
    for _ in range(iterations):
        F = res(x[0], x[1], *args)
        if np.all(np.abs(F) < tol):
            return x, F
        J = np.empty((2, 2))
        for k in range(2):
            dx = np.zeros(2)
            dx[k] = h
            J[:, k] = (res(*(x + dx), *args) - res(*(x - dx), *args)) / (2 * h)
        det = J[0, 0] * J[1, 1] - J[0, 1] * J[1, 0]
        if not np.isfinite(det) or det == 0:
            return None, F
        step = -np.array([J[1, 1] * F[0] - J[0, 1] * F[1], J[0, 0] * F[1] - J[1, 0] * F[0]]) / det
        step *= min(1.0, 0.2 / np.max(np.abs(step)))  # at most 0.2 rad per step
        x = x + step
        if abs(x[0]) > _LIMIT or abs(x[0] + x[1]) > _LIMIT:
            return None, F
    F = res(x[0], x[1], *args)
    return (x, F) if np.all(np.abs(F) < tol) else (None, F)


def solve_bem(
    p: BikebotParams, speed, yaw_rate_, yaw_accel_, trunk_torque, pivot, guess=None, time=None, residual=None
):
    """q_e = (phi_b^e, phi_h^e) (rad) solving Eq. (9), for float inputs.

    Newton's method on the 2x2 system (Jacobian by central differences,
    steps limited to 0.2 rad) from ``guess`` (default: the lean
    atan(v psi' / g) with the trunk in line with the bike), then from that
    default and from a 5x5 grid of starts over +-60 deg, until both
    |F_i| < BEM_RELATIVE_TOLERANCE m_b g h_b; the root closest to the first
    start is returned.

    ``residual(roll, trunk, speed, yaw_rate, yaw_accel, trunk_torque,
    pivot)`` -> F (2,) replaces :func:`bem_residual` (the compiled float
    path, :mod:`bikebot_drake.rider.eic_compiled`: the same loop then
    calls the compiled residual).

    Raises:
        RiderBemInfeasibleError: no start converges inside |phi_b|,
            |phi_b + phi_h| < 90 deg (the message names the inputs).
        ValueError: a non-finite input.
    """
    vals = dict(speed=speed, yaw_rate=yaw_rate_, yaw_accel=yaw_accel_, trunk_torque=trunk_torque, pivot=pivot)
    for name, v in vals.items():
        if not np.isfinite(v):
            raise ValueError(f"rider solve_bem: {name} must be finite, got {v!r}")
    args = (float(speed), float(yaw_rate_), float(yaw_accel_), float(trunk_torque), float(pivot))
    tol = BEM_RELATIVE_TOLERANCE * p.m_b * p.g * p.h_b
    default = np.array([math.atan(speed * yaw_rate_ / p.g), 0.0])
    first = default if guess is None else np.asarray(guess, dtype=float)
    best_F, tried = None, 0
    with np.errstate(all="ignore"):
        for x0 in _starts(first, default):
            root, F = _newton(p, args, np.array(x0, dtype=float), tol, residual=residual)
            if root is not None:
                return root
            best_F = F if best_F is None else best_F
            tried += 1
    raise RiderBemInfeasibleError(
        *args[:4],
        reason=f"Newton did not converge from {tried} starts (|F| = {np.abs(best_F)} N m)",
        time=time,
    )


def _starts(first, default):
    """solve_bem's starts in order, made as they are needed (the grid is
    reached only when the first two fail): ``first``, ``default``, then a
    5 x 5 grid of (phi_b, phi_b + phi_h) over +-60 deg."""
    yield first
    yield default
    grid = np.radians(np.linspace(-60, 60, 5))
    for b in grid:
        for h in grid:
            yield np.array([b, h - b])


def bem_derivatives(
    p: BikebotParams, gains: EicGains, state, reference, trunk_torque, guess=None, time=None, solve=None
):
    """q_e and its first two directional derivatives along N_ext (Eq. 8),
    exactly.

    As in the riderless :func:`~bikebot_drake.controllers.eic_laws.bem_derivatives`:
    the external state and input along N_ext are the jets of
    :func:`~bikebot_drake.controllers.eic_laws.external_flow_jets` (pivot
    and trunk torque held), q_e(0) comes from :func:`solve_bem`, and its
    Taylor coefficients from the implicit function theorem on jets of
    :func:`bem_residual` (:func:`~bikebot_drake._jets.taylor_root`, with the
    2x2 Jacobian dF/dq exact too).

    Args:
        solve: q_0 = solve(speed, yaw_rate, yaw_accel, trunk_torque, pivot)
            in place of :func:`solve_bem` (the compiled path's tracing hook).

    Returns:
        (q_e, L q_e, L^2 q_e, u_r^ext, u_psi^ext): three arrays of shape (2,)
        in rad, rad/s, rad/s^2, then m/s^3 and rad/s^2 at tau = 0.
    """
    speed, _, _, w, u_r, u_psi = external_flow_jets(gains, external_state(p, state), reference)
    pivot = RiderState(state).pivot
    ext = (constant(speed), constant(w), constant(u_psi))
    if solve is None:
        q0 = solve_bem(p, *ext, trunk_torque, pivot, guess=guess, time=time)
    else:
        q0 = solve(*ext, trunk_torque, pivot)
    roll, trunk = taylor_root(
        lambda q, th: bem_residual(p, q[0], q[1], th[0], th[1], th[2], trunk_torque, pivot),
        tuple(q0),
        (speed, w, u_psi),
        2,
    )
    q_e, dq_e, ddq_e = (np.array([roll[k], trunk[k]]) for k in range(3))  # orders 0..2
    return q_e, dq_e, 2 * ddq_e, constant(u_r), constant(u_psi)


def internal_law(p: BikebotParams, gains: EicGains, state, q_e, dq_e, ddq_e, trunk_torque=None):
    """The internal law of Eq. (10).

    v^int = L^2 q_e - a1 (q' - L q_e) - a0 (q - q_e) (rad/s^2, shape (2,)).
    With ``trunk_torque`` None, [u_psi, tau_h] = B_tau^-1 (C + G + M v^int)
    with B_tau = [[B_12, 0], [B_22, 1]], so that q'' = v^int exactly (u_w = 0).
    With a measured ``trunk_torque`` (N m), u_psi makes phi_b'' = v^int_1
    exactly given that torque (row 1 of M^-1), and tau_h is the measured one.

    Returns:
        (u_psi rad/s^2, tau_h N m, v^int rad/s^2 (2,)).
    """
    speed, steer, roll, roll_rate, pivot, trunk, trunk_rate = (state[i] for i in (3, 5, 6, 7, 8, 9, 10))
    q, qd = np.array([roll, trunk]), np.array([roll_rate, trunk_rate])
    v_int = ddq_e - gains.a1 * (qd - dq_e) - gains.a0 * (q - q_e)
    D = req.drift(p, speed, steer, roll, trunk, roll_rate, trunk_rate, pivot)
    M = req.mass_matrix(p, roll, trunk, pivot)
    B = req.input_matrix(p, roll, trunk)
    if trunk_torque is None:
        rhs = M @ v_int - D  # C + G + M v^int
        u_psi = rhs[0] / B[0, 1]
        return u_psi, rhs[1] - B[1, 1] * u_psi, v_int
    det = M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0]
    u_psi = (v_int[0] * det - M[1, 1] * D[0] + M[0, 1] * (D[1] + trunk_torque)) / (
        M[1, 1] * B[0, 1] - M[0, 1] * B[1, 1]
    )
    return u_psi, trunk_torque, v_int


#: Diagnostics of one rider-EIC evaluation, in order (units in the comments).
DIAGNOSTIC_NAMES = (
    "roll_e",  # phi_b^e, rad
    "trunk_e",  # phi_h^e, rad
    "roll_e_rate",  # rad/s
    "trunk_e_rate",  # rad/s
    "roll_e_accel",  # rad/s^2
    "trunk_e_accel",  # rad/s^2
    "u_r_ext",  # m/s^3
    "u_psi_ext",  # rad/s^2
    "u_psi_int",  # rad/s^2
    "trunk_torque",  # tau_h applied (Eq. 10's or the measured one), N m
    "e_p",  # |e_p|, m
    "saturated",  # 1.0 when the steering command was limited
)


class RiderInternal:
    """The rider's internal subsystem of the one EIC law
    (:func:`~bikebot_drake.controllers.eic_laws.eic_control`): the 2-D
    equilibrium q_e of Eq. (9) with its exact derivatives along N_ext
    (:func:`bem_derivatives`) and the internal law of Eq. (10)
    (:func:`internal_law`).

    Args:
        trunk: "eic" (tau_h from Eq. 10; the BEM uses tau_h = 0) or
            "measured" (tau_h = ``trunk_torque``, N m, used by the BEM too).
        trunk_torque: the measured tau_h (N m).
    """

    def __init__(self, trunk: str = "eic", trunk_torque: float = 0.0):
        if trunk not in TRUNK_MODES:
            raise ValueError(f"rider_eic_control: trunk must be one of {TRUNK_MODES}, got {trunk!r}")
        self.trunk, self.trunk_torque = trunk, trunk_torque

    def extra_inputs(self) -> dict:
        return {"trunk_torque": self.trunk_torque}

    def law(self, p, gains, state, reference, guess, time, solve=None):
        """(u_r^ext, u_psi^ext, u_psi, diagnostics); ``solve`` as for
        :func:`bem_derivatives`."""
        measured = self.trunk == "measured"
        tau_bem = self.trunk_torque if measured else 0.0
        q_e, dq_e, ddq_e, u_r, u_psi_ext = bem_derivatives(
            p, gains, state, reference, tau_bem, guess, time, solve=solve
        )
        u_psi, tau_h, v_int = internal_law(
            p, gains, state, q_e, dq_e, ddq_e, self.trunk_torque if measured else None
        )
        diag = {
            "roll_e": q_e[0],
            "trunk_e": q_e[1],
            "roll_e_rate": dq_e[0],
            "trunk_e_rate": dq_e[1],
            "roll_e_accel": ddq_e[0],
            "trunk_e_accel": ddq_e[1],
            "trunk_torque": tau_h,
        }
        return u_r, u_psi_ext, u_psi, diag


def rider_eic_control(
    p: BikebotParams,
    gains: EicGains,
    state,
    reference,
    *,
    trunk: str = "eic",
    trunk_torque: float = 0.0,
    guess=None,
    time=None,
    v_min: float = V_MIN,
):
    """One evaluation of the bikebot-rider EIC law: the one
    :func:`~bikebot_drake.controllers.eic_laws.eic_control` with the rider's
    :class:`RiderInternal`: u_r = u_r^ext (Eq. 7), u_psi = u_psi^int and tau_h
    of Eq. (10), u_w = 0; u_psi goes to the steering rate as in the riderless
    controller (limits included).

    Returns:
        (actuation (3,), tau_h N m, diagnostics dict with DIAGNOSTIC_NAMES).

    Raises:
        NonFiniteInputError, LowSpeedError, RiderBemInfeasibleError.
    """
    internal = RiderInternal(trunk, trunk_torque)
    u, d = eic_control(p, gains, state, reference, guess=guess, time=time, v_min=v_min, internal=internal)
    return u, float(d["trunk_torque"]), d


class RiderEicLaw(Law):
    """The bikebot-rider EIC law (Eqs. 7, 9, 10) as a pure law (float only).

    Inputs: "state" (BikebotRiderPlant's 11), "reference" (TrajectorySource's
    10-vector), "trunk_torque" (the measured tau_h, N m; read only when
    trunk is "measured"). Outputs: "actuation" (jerk m/s^3, steer_rate
    rad/s, pivot_rate = 0 rad/s), "trunk_torque" (tau_h, N m: Eq. (10)'s, or
    the measured one echoed), "diagnostics" (:data:`DIAGNOSTIC_NAMES`).
    Memory: the last q_e = (roll_e_guess, trunk_e_guess) in rad, Newton's
    warm start for Eq. (9), and ``warm`` (1 once set).

    Args:
        params, gains: as for EicLaw.
        trunk: "eic" or "measured" (see :func:`rider_eic_control`).
        v_min: m/s.
    """

    name = "rider_eic_controller"
    inputs = {"state": STATE_NAMES, "reference": REFERENCE_NAMES, "trunk_torque": ("trunk_torque",)}
    outputs = {
        "actuation": ("jerk", "steer_rate", "pivot_rate"),
        "trunk_torque": ("trunk_torque",),
        "diagnostics": DIAGNOSTIC_NAMES,
    }
    memory_names = ("roll_e_guess", "trunk_e_guess", "warm")
    scalar_types = (float,)

    def __init__(self, params=None, gains=None, trunk="eic", v_min=V_MIN):
        self.params = BikebotParams() if params is None else params
        req.check_rider(self.params)
        self.gains = EicGains() if gains is None else gains
        if trunk not in TRUNK_MODES:
            raise ValueError(f"RiderEicController.trunk must be one of {TRUNK_MODES}, got {trunk!r}")
        self.trunk, self.v_min = trunk, v_min
        self._compiled = None  # the compiled float path, built on the first call

    def __getstate__(self):
        # the compiled functions are a cache, rebuilt on the first call
        return {**self.__dict__, "_compiled": None}

    def _float_call(self, time, inputs, guess):
        """The sample on the compiled path (:mod:`.eic_compiled`), or None
        where the generic path must run: compiling off, non-finite inputs, a
        speed below v_min, a domain error of the generated Python (its typed
        errors live there)."""
        from bikebot_drake._compile import CompiledDomainError
        from bikebot_drake.rider.eic_compiled import compiled_rider_eic

        x, ref, tau = inputs["state"], inputs["reference"], inputs["trunk_torque"]
        floats = is_float_vector(x, len(STATE_NAMES)) and is_float_vector(ref, 10)
        if not (floats and type(tau) is np.ndarray and tau.dtype == np.float64 and x[3] >= self.v_min):
            return None
        if self._compiled is None:
            self._compiled = compiled_rider_eic(self.params, self.gains, self.trunk) or False
        if not self._compiled:
            return None
        try:
            return self._compiled(x, ref, float(tau[0]), guess, time)
        except CompiledDomainError:
            return None

    def __call__(self, time, inputs, memory):
        guess = memory[:2] if memory[2] > 0.5 else None
        fast = self._float_call(time, inputs, guess)
        if fast is not None:
            u, tau_h, d = fast
            outputs = {"actuation": u, "trunk_torque": np.array([tau_h]), "diagnostics": d}
            return outputs, np.array([d[0], d[1], 1.0])
        u, tau_h, diag = rider_eic_control(
            self.params,
            self.gains,
            inputs["state"],
            inputs["reference"],
            trunk=self.trunk,
            trunk_torque=float(inputs["trunk_torque"][0]),
            guess=guess,
            time=time,
            v_min=self.v_min,
        )
        d = np.array([diag[k] for k in DIAGNOSTIC_NAMES], float)
        outputs = {"actuation": u, "trunk_torque": np.array([tau_h]), "diagnostics": d}
        return outputs, np.array([d[0], d[1], 1.0])


def _rider_eic_controller(params=None, gains=None, trunk="eic", period=0.01, v_min=V_MIN):
    """The rider EIC law as a Drake system: :class:`RiderEicLaw` in a
    :class:`SampledLaw_`, sampled every ``period`` s (> 0; the paper's 0.01)
    and held, so its outputs have no direct feedthrough (float only)."""
    check_period("RiderEicController", period, allow_none=False)
    return RiderEicLaw(params, gains, trunk, v_min), period, 0.0


RiderEicController_ = law_system("RiderEicController_", _rider_eic_controller, T_list=(float,))
with quick_scope_lookup():  # pydrake's lookup without inspect.stack (_templates)
    RiderEicController = RiderEicController_[None]

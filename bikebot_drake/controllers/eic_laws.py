"""The EIC tracking-and-balance laws (paper Secs. 2.2 and 3.2), written once.

Functions over numpy-style values (floats, batches with samples along the
last axis, AutoDiffXd object arrays), called by :class:`EicController`, by
the linearization in tracking-error coordinates and by batched sweeps.

The pieces, in the order the controller uses them:

1. :func:`tracking_errors`: e_p, e_p', e_p'' of the rear contact against r_d.
2. :func:`external_jerk`: u_N^ext of Eq. (6).
3. :func:`external_input`: u^ext = R_psi^-1 (Psi psi' + u_N) of Eq. (7).
4. :func:`solve_bem`: the balance equilibrium phi_b^e of Eq. (13),
   f(phi_b^e) + g_psi(phi_b^e) u_psi^ext = 0, with the external state
   (v, psi') held and the steering that Eq. (1) needs for psi' at that lean.
5. :func:`bem_derivatives`: phi_b^e and its first and second directional
   derivatives along the nominal external vector field N_ext of Eq. (8).
6. :func:`internal_yaw_accel`: u_psi^int of Eq. (14).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from pydrake.symbolic import Expression

from bikebot_drake._jets import Jet, constant, taylor_root, value_and_derivative
from bikebot_drake._math import FLOAT_OPS, clip_symmetric, hypot
from bikebot_drake.params import BikebotParams, check_positive, replace_checked
from bikebot_drake.plant import equations as eq
from bikebot_drake.plant.bikebot import STATE_NAMES, BikebotState
from bikebot_drake.trajectories.source import REFERENCE_NAMES

# ---------------------------------------------------------------------------
# Gains
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class EicGains:
    """Gains of the EIC controller.

    The tracking error obeys e''' + b2 e'' + b1 e' + b0 e = d_p (Eq. 17); the
    roll error e'' + a1 e' + a0 e = d_phi (Eq. 27). Units: a0 in 1/s^2, a1 in
    1/s, b0 in 1/s^3, b1 in 1/s^2, b2 in 1/s.

    The paper prints a0 = 25, a1 = 180 (Sec. 4.1). Those give roll-error poles
    at -0.14 and -179.9 rad/s: the slow one lets the roll drift off its
    equilibrium for tens of seconds, and the fast one is beyond what a 100 Hz
    loop can realise (docs/gains.md has the evidence). The defaults here swap
    the two numbers, a1 = 25, a0 = 180, poles -12.5 +- 4.9j rad/s, which is
    what the printed values most plausibly were; :meth:`paper` gives the
    printed set.
    """

    a0: float = 180.0
    a1: float = 25.0
    b0: float = 3.0
    b1: float = 6.0
    b2: float = 10.0

    def __post_init__(self):
        check_positive(self, ("a0", "a1", "b0", "b1", "b2"))
        if not self.b2 * self.b1 > self.b0:  # Routh-Hurwitz for a cubic
            raise ValueError(
                f"EicGains: s^3 + b2 s^2 + b1 s + b0 is not Hurwitz (needs b2 b1 > b0, "
                f"got b2 b1 = {self.b2 * self.b1:g}, b0 = {self.b0:g})"
            )

    @classmethod
    def paper(cls) -> EicGains:
        """The gains as printed in Sec. 4.1: a0 = 25, a1 = 180, b = (3, 6, 10)."""
        return cls(a0=25.0, a1=180.0)

    def replace(self, **changes) -> EicGains:
        return replace_checked(self, changes)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def tracking_poles(self) -> np.ndarray:
        """Roots of s^3 + b2 s^2 + b1 s + b0 (1/s)."""
        return np.roots([1.0, self.b2, self.b1, self.b0])

    def roll_poles(self) -> np.ndarray:
        """Roots of s^2 + a1 s + a0 (1/s)."""
        return np.roots([1.0, self.a1, self.a0])


# ---------------------------------------------------------------------------
# External law: Eqs. (6)-(7)
# ---------------------------------------------------------------------------


def external_state(p: BikebotParams, state):
    """(r, r', r'') of the rear contact from a plant state, shape (3, 2, ...)
    (a rider's state extends BikebotPlant's nine; the first nine are read)."""
    s = BikebotState(state[:9])
    yaw, speed, accel, steer, roll = s.yaw, s.speed, s.accel, s.steer, s.roll
    w = eq.yaw_rate(p, speed, steer, roll)
    return eq.stack(
        [
            eq.stack([s.x, s.y]),
            eq.rear_contact_velocity(speed, yaw),
            eq.rear_contact_acceleration(speed, accel, yaw, w),
        ]
    )


def tracking_errors(r, reference):
    """e_p, e_p', e_p'' (m, m/s, m/s^2), shape (3, 2, ...), from the external
    state ``r`` (3, 2, ...) and the reference 10-vector (order-major)."""
    return eq.stack([r[k] - eq.stack([reference[2 * k], reference[2 * k + 1]]) for k in range(3)])


def external_jerk(gains: EicGains, e, rd3):
    """u_N^ext of Eq. (6) (m/s^3): r_d''' - b2 e'' - b1 e' - b0 e."""
    return rd3 - gains.b2 * e[2] - gains.b1 * e[1] - gains.b0 * e[0]


def _external_w(speed, accel, yaw, yaw_rate_, u_N):
    P = eq.Psi(speed, accel, yaw, yaw_rate_)
    return P[0] * yaw_rate_ + u_N[0], P[1] * yaw_rate_ + u_N[1]


def external_speed_input(speed, accel, yaw, yaw_rate_, u_N):
    """u_r^ext, the first row of Eq. (7) (m/s^3): the heading component of
    Psi psi' + u_N. Unlike u_psi^ext it is defined at standstill, where it is
    the along-track part of the tracking law (the low-speed speed control)."""
    w0, w1 = _external_w(speed, accel, yaw, yaw_rate_, u_N)
    return np.cos(yaw) * w0 + np.sin(yaw) * w1


def external_input(speed, accel, yaw, yaw_rate_, u_N):
    """u^ext = R_psi^-1 (Psi psi' + u_N) of Eq. (7): returns (u_r, u_psi) in
    (m/s^3, rad/s^2). u_psi is singular at zero speed (det R_psi = v)."""
    w0, w1 = _external_w(speed, accel, yaw, yaw_rate_, u_N)
    u_r = external_speed_input(speed, accel, yaw, yaw_rate_, u_N)
    return u_r, (-np.sin(yaw) * w0 + np.cos(yaw) * w1) / speed


# ---------------------------------------------------------------------------
# Balance equilibrium manifold: Eq. (13)
# ---------------------------------------------------------------------------


class EicError(RuntimeError):
    """Base of the EIC controller's typed errors. Attributes: ``time`` (s)."""

    def __init__(self, message: str, time: float | None = None):
        self.time = time
        where_ = f"t = {time:.3f} s: " if time is not None else ""
        super().__init__(where_ + message)


class BemInfeasibleError(EicError):
    """Eq. (13) has no solution in (-pi/2, pi/2) for the given external input.

    Attributes: time (s), speed (m/s), yaw_rate (rad/s), yaw_accel (rad/s^2).
    """

    def __init__(self, speed, yaw_rate_, yaw_accel_, time=None):
        self.speed, self.yaw_rate, self.yaw_accel = float(speed), float(yaw_rate_), float(yaw_accel_)
        super().__init__(
            f"no balance equilibrium (Eq. 13) in (-90, 90) deg for speed {self.speed:.3f} m/s, "
            f"yaw rate {self.yaw_rate:.3f} rad/s, u_psi^ext {self.yaw_accel:.3f} rad/s^2",
            time,
        )


class LowSpeedError(EicError):
    """The speed is below the EIC controller's minimum: the external law is
    singular at standstill (det R_psi = v). Attributes: time (s), speed (m/s),
    v_min (m/s)."""

    def __init__(self, speed, v_min, time=None):
        self.speed, self.v_min = float(speed), float(v_min)
        super().__init__(
            f"speed {self.speed:.3f} m/s is below the EIC minimum v_min = {self.v_min:.3f} m/s "
            "(the external law of Eq. 7 is singular at standstill; the supervisor hands low "
            "speeds to the gyrobalancer)",
            time,
        )


class NonFiniteInputError(EicError):
    """The controller's state or reference input holds NaN or infinity.
    Attributes: time (s), names (the offending components)."""

    def __init__(self, names, time=None):
        self.names = list(names)
        super().__init__(f"non-finite controller input: {', '.join(self.names)}", time)


#: Newton stops when |F| is below this fraction of m_b g h_b (N m).
BEM_RELATIVE_TOLERANCE = 1e-11
_ROLL_LIMIT = math.pi / 2 - 1e-6


def bem_residual(p: BikebotParams, roll, speed, yaw_rate_, yaw_accel_, pivot):
    """F(phi_b) = f(phi_b) + g_psi(phi_b) u_psi of Eq. (13) (N m) at zero roll
    rate, with the external state (v, psi') held: the steering in f is the
    angle Eq. (1) needs for psi' at roll phi_b."""
    steer = eq.steer_for_yaw_rate(p, speed, yaw_rate_, roll)
    return eq.roll_drift(p, speed, steer, roll, 0 * roll, pivot) + eq.yaw_accel_gain(p, roll) * yaw_accel_


def _value(x):
    """The float value of x (AutoDiffXd: its value). A symbolic Expression
    or a value traced for the compiled path stays itself."""
    x = np.asarray(x)
    if x.dtype == object:
        if x.size and (isinstance(x.flat[0], Expression) or getattr(x.flat[0], "traced", False)):
            return x[()] if x.ndim == 0 else x
        return np.vectorize(lambda a: a.value() if hasattr(a, "value") else float(a), otypes=[float])(x)
    return x.astype(float)


def _newton(residual, x, args, p: BikebotParams, ops):
    """Newton's method on residual(x, *args) (Eq. 13) from x, with the
    slope by central differences and steps limited to 0.2 rad, until |F| <
    BEM_RELATIVE_TOLERANCE m_b g h_b everywhere or 30 steps: (x, F(x)).
    ``ops`` is numpy (arrays) or :data:`~bikebot_drake._math.FLOAT_OPS`
    (Python floats); the loop is the same."""
    tol = BEM_RELATIVE_TOLERANCE * p.m_b * p.g * p.h_b
    x = ops.clip(x, -_ROLL_LIMIT, _ROLL_LIMIT)
    h = 1e-7  # the slope only steers Newton; the root's accuracy is |F| < tol
    for _ in range(30):
        F = residual(x, *args)
        done = ops.abs(F) < tol
        if ops.all(done):
            return x, F  # F(x) already: not evaluated again
        dF = (residual(x + h, *args) - residual(x - h, *args)) / (2 * h)
        step = ops.clip(-F / ops.where(dF == 0, 1.0, dF), -0.2, 0.2)
        x = ops.where(done, x, ops.clip(x + step, -_ROLL_LIMIT, _ROLL_LIMIT))
    return x, residual(x, *args)


def _bracket_root(f, guess):
    """Root of scalar f in (-pi/2, pi/2) nearest to ``guess``, or None."""
    # scipy.optimize here, not at the top: it was 0.37 s of every fresh
    # interpreter that imports the controllers (docs/performance.md, `make test`)
    from scipy.optimize import brentq

    grid = np.linspace(-_ROLL_LIMIT, _ROLL_LIMIT, 721)
    vals = np.array([f(g) for g in grid])
    sign_change = np.nonzero(np.sign(vals[:-1]) * np.sign(vals[1:]) <= 0)[0]
    if sign_change.size == 0:
        return None
    roots = [brentq(f, grid[i], grid[i + 1], xtol=1e-14, rtol=1e-14) for i in sign_change]
    return min(roots, key=lambda r: abs(r - guess))


def solve_bem(
    p: BikebotParams, speed, yaw_rate_, yaw_accel_, pivot, guess=None, time=None, residual=None, newton=None
):
    """phi_b^e (rad) solving Eq. (13), elementwise over batches.

    Newton's method from ``guess`` (default: the first-order lean
    atan(v psi' / g)), with the derivative by central differences (it only
    steers the iteration) and steps limited to 0.2 rad, until
    |F| < BEM_RELATIVE_TOLERANCE * m_b g h_b. An element that does not
    converge in 30 steps is solved by bracketing on a 0.25 deg grid over
    (-90, 90) deg and Brent's method, taking the root nearest the guess. With
    AutoDiffXd inputs the float root is refined by one Newton step in
    AutoDiffXd, which carries the exact derivatives d phi_b^e / d(inputs) of
    the implicit function theorem, -F_theta / F_phi, with F_phi exact too
    (an order-1 jet of :func:`bem_residual`).

    The compiled float path (:mod:`bikebot_drake.controllers.eic_compiled`)
    calls it with Python floats and ``residual``, :func:`bem_residual`
    compiled (``residual(roll, speed, yaw_rate, yaw_accel, pivot)``): the
    same Newton loop then runs on floats (:data:`~bikebot_drake._math.FLOAT_OPS`).
    With ``newton`` too (``newton(x0, speed, yaw_rate, yaw_accel, pivot) ->
    (x, F)``: :func:`_newton`'s own text compiled by numba with that residual,
    :func:`bikebot_drake._compile.ops_loop_source`) the loop runs compiled;
    the start and the acceptance test stay here.

    Raises:
        BemInfeasibleError: no root in (-pi/2, pi/2) for some element.
    """
    args = (speed, yaw_rate_, yaw_accel_, pivot)
    floats = type(speed) is type(yaw_rate_) is type(yaw_accel_) is type(pivot) is float
    if (residual is not None or newton is not None) and floats:
        x0 = math.atan(speed * yaw_rate_ / p.g) if guess is None else float(guess)
        x, F = newton(x0, *args) if newton is not None else _newton(residual, x0, args, p, FLOAT_OPS)
        if abs(F) < BEM_RELATIVE_TOLERANCE * p.m_b * p.g * p.h_b:
            return x
        return solve_bem(p, *args, guess=guess, time=time)  # bracketing, in numpy
    v, w, u, pw = (_value(a) for a in args)
    v, w, u, pw = np.broadcast_arrays(v, w, u, pw)
    tol = BEM_RELATIVE_TOLERANCE * p.m_b * p.g * p.h_b
    x = np.arctan(v * w / p.g) if guess is None else np.broadcast_to(_value(guess), v.shape).astype(float)
    with np.errstate(all="ignore"):
        x, F = _newton(lambda r, *a: bem_residual(p, r, *a), x, (v, w, u, pw), p, np)
    bad = ~(np.abs(F) < tol)
    for idx in zip(*np.nonzero(np.atleast_1d(bad)), strict=False):
        args = tuple(np.atleast_1d(a)[idx] for a in (v, w, u, pw))
        root = _bracket_root(lambda r, a=args: bem_residual(p, r, *a), np.atleast_1d(x)[idx])
        if root is None:
            raise BemInfeasibleError(args[0], args[1], args[2], time)
        if np.ndim(x) == 0:
            x = np.asarray(root)
        else:
            x[idx] = root
    x = x[()] if np.ndim(x) == 0 else x
    if any(np.asarray(a).dtype == object for a in (speed, yaw_rate_, yaw_accel_, pivot)):
        # One Newton step in AutoDiffXd from the float root: value unchanged to
        # tolerance, derivatives -F_theta / F_phi (implicit function theorem).
        F, dF = value_and_derivative(lambda r: bem_residual(p, r, speed, yaw_rate_, yaw_accel_, pivot), x)
        return x - F / _value(dF)
    return x


# ---------------------------------------------------------------------------
# Directional derivatives along N_ext: Eq. (8)
# ---------------------------------------------------------------------------

#: Order of the jets in tau: phi_b^e and its first two derivatives.
_FLOW_ORDER = 2
#: The reference port carries r_d and its derivatives up to the 4th.
_REFERENCE_ORDER = 4


def external_flow_jets(gains: EicGains, state_r, reference, order: int = _FLOW_ORDER):
    """The external state and input along N_ext (Eq. 8) as jets in tau.

    Along the nominal external vector field the tracking error obeys the
    linear ODE e''' = -b2 e'' - b1 e' - b0 e exactly (READING-NOTES), so at
    t + tau the rear contact's r^(k) = r_d^(k)(t + tau) + e^(k)(tau), with
    the derivatives of e at tau = 0 from the ODE (A e0, A^2 e0, ...: no
    matrix exponential) and r_d(t + tau) the Taylor polynomial of the
    reference to 4th order (r_d^(5) is taken as zero: on lines it is; on
    circles it is v^5 / R^4). The same functions as at tau = 0
    (:func:`~bikebot_drake.plant.equations.kinematics_from_flat`,
    :func:`external_jerk`, :func:`external_input`) then run on the jets.

    Args:
        gains: the b_i of the tracking-error ODE.
        state_r: the external state (r, r', r''), shape (3, 2, ...), from
            :func:`external_state`.
        reference: the reference 10-vector (order-major).
        order: highest power of tau kept.

    Returns:
        (speed, accel, yaw, yaw_rate, u_r^ext, u_psi^ext) as
        :class:`~bikebot_drake._jets.Jet` of that order (m/s, m/s^2, rad,
        rad/s, m/s^3, rad/s^2); c[0] is the value at tau = 0.
    """
    e = tracking_errors(state_r, reference)
    d = [eq.stack([reference[2 * k], reference[2 * k + 1]]) for k in range(_REFERENCE_ORDER + 1)]
    de = list(e)  # e, e', e'', then e^(m) = -b2 e^(m-1) - b1 e^(m-2) - b0 e^(m-3)
    while len(de) < 3 + order:
        de.append(-gains.b2 * de[-1] - gains.b1 * de[-2] - gains.b0 * de[-3])

    def jet(seq, k, axis):
        return Jet(
            seq[k + j][axis] / math.factorial(j) if k + j < len(seq) else 0 * seq[0][axis]
            for j in range(order + 1)
        )

    et = [eq.stack([jet(de, k, a) for a in range(2)]) for k in range(3)]
    rd = [eq.stack([jet(d, k, a) for a in range(2)]) for k in range(4)]
    speed, accel, yaw, w = eq.kinematics_from_flat(rd[1] + et[1], rd[2] + et[2])
    u_r, u_psi = external_input(speed, accel, yaw, w, external_jerk(gains, et, rd[3]))
    return speed, accel, yaw, w, u_r, u_psi


def bem_taylor(p: BikebotParams, phi_0, speed, yaw_rate_, yaw_accel_, pivot):
    """(phi_e, L phi_e, L^2 phi_e) (rad, rad/s, rad/s^2) from the root phi_0
    of Eq. (13) at tau = 0 and the jets of the external state along N_ext:
    the implicit function theorem order by order
    (:func:`~bikebot_drake._jets.taylor_root`) on jets of :func:`bem_residual`."""
    (phi,) = taylor_root(
        lambda x, th: (bem_residual(p, x[0], th[0], th[1], th[2], pivot),),
        (phi_0,),
        (speed, yaw_rate_, yaw_accel_),
        _FLOW_ORDER,
    )
    return phi[0], phi[1], 2 * phi[2]


def bem_derivatives(p: BikebotParams, gains: EicGains, state, reference, guess=None, time=None, solve=None):
    """phi_b^e and its first two directional derivatives along N_ext (Eq. 8),
    exactly.

    The curve is the nominal flow of :func:`external_flow_jets`, with the
    pivot held: phi_b^e(tau) solves F(phi, v(tau), psi'(tau),
    u_psi^ext(tau)) = 0 of Eq. (13). phi_b^e(0) comes from :func:`solve_bem`;
    its Taylor coefficients follow order by order from the implicit function
    theorem (:func:`~bikebot_drake._jets.taylor_root`) on jets of
    :func:`bem_residual` itself, so L phi_e = d/dtau and L^2 phi_e =
    d^2/dtau^2 at tau = 0 hold to rounding, for floats, batches and
    AutoDiffXd alike.

    Args:
        solve: phi_0 = solve(speed, yaw_rate, yaw_accel, pivot) in place of
            :func:`solve_bem` (the compiled path's tracing hook).

    Returns:
        (phi_e, L phi_e, L^2 phi_e, u_r_ext, u_psi_ext) in (rad, rad/s,
        rad/s^2, m/s^3, rad/s^2), the last two at tau = 0.
    """
    speed, _, _, w, u_r, u_psi = external_flow_jets(gains, external_state(p, state), reference)
    pivot = BikebotState(state).pivot
    root_args = (constant(speed), constant(w), constant(u_psi), pivot)
    if solve is None:
        phi_0 = solve_bem(p, *root_args, guess=guess, time=time)
    else:
        phi_0 = solve(*root_args)
    phi = bem_taylor(p, phi_0, speed, w, u_psi, pivot)
    return (*phi, constant(u_r), constant(u_psi))


# ---------------------------------------------------------------------------
# Internal law: Eq. (14)
# ---------------------------------------------------------------------------


def internal_yaw_accel(p: BikebotParams, gains: EicGains, state, phi_e, dphi_e, ddphi_e):
    """u_psi^int of Eq. (14) (rad/s^2) and v^int (rad/s^2):

        v^int = L^2 phi_e - a1 (phi_b' - L phi_e) - a0 (phi_b - phi_e),
        u_psi^int = g_psi(phi_b)^-1 (-f(phi_b) + J_t v^int),

    with f of Eq. (12) at the actual state (steer, roll, roll rate, pivot).
    With u_w = 0 this makes phi_b'' = v^int exactly.
    """
    s = BikebotState(state)
    speed, steer, roll, roll_rate, pivot = s.speed, s.steer, s.roll, s.roll_rate, s.pivot
    v_int = ddphi_e - gains.a1 * (roll_rate - dphi_e) - gains.a0 * (roll - phi_e)
    f = eq.roll_drift(p, speed, steer, roll, roll_rate, pivot)
    u_int = (-f + eq.roll_inertia(p, pivot) * v_int) / eq.yaw_accel_gain(p, roll)
    return u_int, v_int


# ---------------------------------------------------------------------------
# One controller evaluation: Eqs. (6)-(14) and the conversion to actuation
# ---------------------------------------------------------------------------

#: Diagnostics of one EIC evaluation, in order, with units.
DIAGNOSTIC_NAMES = (
    "roll_e",  # phi_b^e of Eq. (13), rad
    "roll_e_rate",  # L phi_b^e along N_ext, rad/s
    "roll_e_accel",  # L^2 phi_b^e, rad/s^2
    "u_r_ext",  # u_r^ext of Eq. (7), m/s^3
    "u_psi_ext",  # u_psi^ext of Eq. (7), rad/s^2
    "u_psi_int",  # u_psi^int of Eq. (14), rad/s^2
    "v_int",  # v^int of Eq. (14), rad/s^2
    "d_0",  # u_psi^int - u_psi^ext of Eq. (19), rad/s^2
    "e_x",  # X - X_d, m
    "e_y",  # Y - Y_d, m
    "e_p",  # |e_p|, m
    "steer_rate_cmd",  # steering rate before saturation, rad/s
    "saturated",  # 1.0 when the steering command was limited
)
DIAGNOSTIC_UNITS = (
    "rad", "rad/s", "rad/s^2", "m/s^3", "rad/s^2", "rad/s^2", "rad/s^2", "rad/s^2",
    "m", "m", "m", "rad/s", "1",
)  # fmt: skip

#: Default minimum speed (m/s) of the EIC controller. Below about 0.51 m/s
#: the trail term outweighs the centripetal one and the steering-induced
#: balance torque changes sign (Sec. 3.4 with l_t kept), and the steering
#: rate needed for a given yaw acceleration grows as 1/v.
V_MIN = 0.5


def _clip(x, limit):
    return clip_symmetric(x, limit)


class RiderlessInternal:
    """The riderless internal subsystem of the EIC law: the BEM phi_b^e of
    Eq. (13) with its exact derivatives along N_ext (:func:`bem_derivatives`)
    and the internal law of Eq. (14) (:func:`internal_yaw_accel`).

    An internal subsystem is what the one :func:`eic_control` plugs in: the
    external law (Eqs. 6-7), the input checks and the conversion to the
    steering actuator are shared; the rider's 2-D equilibrium and Eq. (10)
    are the other subsystem (:class:`bikebot_drake.rider.eic.RiderInternal`).
    """

    #: Extra inputs (names, values) checked for finiteness with the state.
    def extra_inputs(self) -> dict:
        return {}

    def law(self, p: BikebotParams, gains: EicGains, state, reference, guess, time, solve=None):
        """(u_r^ext, u_psi^ext, u_psi^int, diagnostics) for the subsystem;
        ``solve`` as for :func:`bem_derivatives`."""
        hook = {} if solve is None else {"solve": solve}  # the float call keeps the 6-argument form
        phi_e, dphi_e, ddphi_e, u_r, u_psi_ext = bem_derivatives(
            p, gains, state, reference, guess, time, **hook
        )
        u_psi, v_int = internal_yaw_accel(p, gains, state, phi_e, dphi_e, ddphi_e)
        diag = {"roll_e": phi_e, "roll_e_rate": dphi_e, "roll_e_accel": ddphi_e, "v_int": v_int}
        return u_r, u_psi_ext, u_psi, diag


RIDERLESS = RiderlessInternal()


def eic_control(
    p: BikebotParams,
    gains: EicGains,
    state,
    reference,
    *,
    guess=None,
    time=None,
    v_min: float = V_MIN,
    internal=RIDERLESS,
):
    """One evaluation of controller C (Eq. 15): u_r = u_r^ext, u_psi = u_psi^int.

    The yaw acceleration u_psi^int goes to the steering actuator through
    :func:`~bikebot_drake.plant.equations.steer_rate_for_yaw_accel` (Eq. 1
    differentiated), limited to +-steer_rate_max and to zero against the
    steering stop; ``saturated`` says when either bit.

    Args:
        internal: the internal subsystem balanced: :data:`RIDERLESS` (Eqs.
            13-14) or the rider's (:class:`bikebot_drake.rider.eic.RiderInternal`,
            Eqs. 9-10). The state's first nine entries are BikebotPlant's.

    Returns:
        (actuation, diagnostics): actuation (jerk, steer_rate, pivot_rate =
        0) and a dict keyed by :data:`DIAGNOSTIC_NAMES` (plus the rider's
        entries with the rider subsystem).

    Raises:
        NonFiniteInputError: NaN or infinity in state, reference or the
            subsystem's extra inputs.
        LowSpeedError: the speed is below ``v_min``.
        BemInfeasibleError: the balance equilibrium has no solution.
    """
    s = BikebotState(state[:9])  # a rider's state extends BikebotPlant's nine
    speed = s.speed
    extra = internal.extra_inputs()
    values = np.concatenate(
        [_value(state).ravel(), _value(reference).ravel(), np.ravel(list(extra.values())).astype(float)]
    )
    if not np.all(np.isfinite(values)):
        # a rider's state extends the bike's nine: its extra entries by index
        state_names = [*STATE_NAMES, *(f"state[{i}]" for i in range(len(STATE_NAMES), len(state)))]
        names = [*state_names, *REFERENCE_NAMES, *extra]
        # one row per named entry, its samples along the row (a batch's trailing axes)
        rows = [
            *_value(state).reshape(len(state), -1),
            *_value(reference).reshape(len(reference), -1),
            *(np.ravel(v).astype(float) for v in extra.values()),
        ]
        bad = [n for n, row in zip(names, rows, strict=True) if not np.all(np.isfinite(row))]
        raise NonFiniteInputError(bad, time)
    if np.any(_value(speed) < v_min):
        raise LowSpeedError(np.min(_value(speed)), v_min, time)
    u_r, u_psi_ext, u_psi, diag = internal.law(p, gains, state, reference, guess, time)
    return eic_output(p, state, reference, u_r, u_psi_ext, u_psi, diag)


def eic_output(p: BikebotParams, state, reference, u_r, u_psi_ext, u_psi, diag):
    """The end of :func:`eic_control`: u_psi^int to the steering actuator
    (limited, against the stop) and the diagnostics. Returns (actuation,
    diagnostics) as :func:`eic_control` does."""
    s = BikebotState(state[:9])
    speed = s.speed
    steer_rate_cmd = eq.steer_rate_for_yaw_accel(p, speed, s.accel, s.steer, u_psi, s.roll, s.roll_rate)
    steer_rate = eq.stopped_rate(s.steer, _clip(steer_rate_cmd, p.steer_rate_max), p.steer_max)
    saturated = eq.where(
        _value(steer_rate) != _value(steer_rate_cmd), 1.0 + 0 * _value(speed), 0.0 * _value(speed)
    )
    r = external_state(p, state)
    e = tracking_errors(r, reference)
    diagnostics = {
        **diag,
        "u_r_ext": u_r,
        "u_psi_ext": u_psi_ext,
        "u_psi_int": u_psi,
        "d_0": u_psi - u_psi_ext,
        "e_x": e[0][0],
        "e_y": e[0][1],
        # |e_p| from values: for logging, and sqrt has no derivative at e = 0.
        "e_p": hypot(_value(e[0][0]), _value(e[0][1])) + 0 * e[0][0],
        "steer_rate_cmd": steer_rate_cmd,
        "saturated": saturated,
    }
    actuation = eq.stack([u_r, steer_rate, 0 * u_r])
    return actuation, diagnostics

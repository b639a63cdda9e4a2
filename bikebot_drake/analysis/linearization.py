"""Linearization at the bikebot's equilibria: the upright standstill and
straight-line motion in tracking-error coordinates.

Straight-line motion at speed v along X is not an equilibrium of the plant
(x grows), but the model is invariant under translation along X, so in the
coordinates z = (e_x, e_y, yaw, speed, accel, steer, roll, roll_rate, pivot)
with e_x = x - v t and e_y = y, the motion is the equilibrium
z* = (0, 0, 0, v, 0, 0, 0, 0, 0). At v = 0 the same z* is the upright
standstill (e_x = x). :class:`LineErrorLoop` evaluates the same plant
function and the same control-law objects as the Drake diagram there
(:func:`loop_laws`: :class:`~bikebot_drake.controllers.eic.EicLaw` and
:class:`~bikebot_drake.controllers.gyro.GyroLaw`, continuous-time): the laws
are called with the reference of the line at t = 0 and the plant state with
x = e_x, which by translation invariance is the law at any t.

The loops (``controller``):

- "open": no actuation; steering, pivot and speed held (the open loop with
  fixed steering; at v = 0 the upright standstill).
- "C": the EIC controller of Eq. (15) (pivot idle, u_w = 0): EicLaw.
- "Cbar": the gyro-enhanced controller of Eqs. (22)-(24): C's jerk, the
  pivot rate u_w^0 of Eq. (22) and the steering realising u-bar_psi of
  Eq. (23): GyroLaw (moving_law="Cbar") in its moving mode, fed with the
  EicLaw's actuation and diagnostics as in the diagram. The gyro
  acts only where |d_0| > eps_d; d_0 = 0 at the equilibrium, so for
  eps_d > 0 its linearization is C's exactly. With eps_d = 0 the law is
  u_w^0 = k d_0 on both sides of d_0 = 0 (differentiable, but the code's
  branch sits on the equilibrium), and its Jacobian is taken from Drake's
  FirstOrderTaylorApproximation just off the kink on both sides (they must
  agree) instead of Linearize.
- "gyro": GyroLaw in its stationary mode (the EIC inputs zero, as the idle
  EIC gives them at standstill): the orbital law of Eq. (31) for the pivot
  (with OrbitGains.amplitude = 0 by default, E_d = 0: upright regulation),
  the steering brought to zero at rate -k_steer phi, and the jerk u_r^ext of
  Eq. (7) (the along-track tracking law).

The gyro law runs continuous-time with an ideal pivot
(``GyroLaw(period=None, pivot_servo=False)``): the applied pivot rate is the
command within the Eq. (21) bounds, with no servo lag, so the orbital law is
evaluated at the state itself and C-bar's pivot rate is u_w^0 itself.

Continuous-time: Drake's ``Linearize`` of LineErrorLoop (scalar-converted to
AutoDiffXd; the BEM solve carries exact derivatives through the implicit
function theorem). Built with ``disturbance_input=True`` the loop has an
input port "actuation_disturbance" w added to the actuation, so Linearize
also returns B = dz'/dw; for "open" that is the plant's input matrix.

Sampled-data (the 100 Hz loops): the plant alone is linearized in the same
coordinates with the actuation as input (A, B), discretized with a zero-order
hold over the period T, and closed with the controller's static gain
K = du/dz: z[k+1] = (Phi + Gamma K) z[k], stable iff all |eig| < 1.

Limits the linearization does not see: the steering-rate and stop limits
and the pivot's bounds of Eq. (21) are all inactive at z* (the loop models
them, so they bite only away from z*); the pivot's acceleration limit
gamma_w^max (a rate limiter with memory in GyroBalancerController) is not in
the continuous loop at all. :func:`bikebot_drake.analysis.eigs.linear_range`
measures how small a roll perturbation must be for the linear response to
stay within them.
"""

from __future__ import annotations

import functools
import math
import sys
from dataclasses import dataclass

import numpy as np
from pydrake.autodiffutils import AutoDiffXd, InitializeAutoDiff
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.primitives import FirstOrderTaylorApproximation, Linearize
from pydrake.systems.scalar_conversion import TemplateSystem

from bikebot_drake._math import stack
from bikebot_drake._templates import quick_scope_lookup
from bikebot_drake.controllers.eic import EicLaw
from bikebot_drake.controllers.eic_laws import DIAGNOSTIC_NAMES, V_MIN, EicGains
from bikebot_drake.controllers.gyro import GyroLaw
from bikebot_drake.controllers.gyro_laws import STEER_RETURN_RATE, OrbitGains, predict_orbit_state
from bikebot_drake.controllers.supervisor import MOVING, STATIONARY
from bikebot_drake.params import BikebotParams
from bikebot_drake.plant import ACTUATION_NAMES, ACTUATION_UNITS, STATE_NAMES, STATE_UNITS
from bikebot_drake.plant import equations as eq

ERROR_STATE_NAMES = ("e_x", "e_y") + STATE_NAMES[2:]
ERROR_STATE_UNITS = STATE_UNITS
LOOP_CONTROLLERS = ("open", "C", "Cbar", "gyro")
#: Controllers that run on the steering (the EIC laws, singular at standstill).
STEERING_CONTROLLERS = ("C", "Cbar")
#: GyroBalancerController's default steering-return gain (1/s) in its stationary mode.
K_STEER = STEER_RETURN_RATE
#: Upright regulation: the orbital law with E_d = 0.
UPRIGHT = OrbitGains(amplitude=0.0)
_ROLL = ERROR_STATE_NAMES.index("roll")


def line_reference(speed: float) -> np.ndarray:
    """The reference 10-vector of the line X = v t, Y = 0 at t = 0."""
    ref = np.zeros(10)
    ref[2] = speed
    return ref


def line_equilibrium(speed: float) -> np.ndarray:
    """z* for straight-line motion at ``speed`` (m/s); the upright standstill at 0."""
    z = np.zeros(len(ERROR_STATE_NAMES))
    z[3] = speed
    return z


def error_dynamics(p: BikebotParams, z, actuation, speed: float):
    """z' for the plant in tracking-error coordinates of the line at ``speed``."""
    xdot = eq.plant_dynamics(p, z, actuation)
    return stack([xdot[0] - speed] + [xdot[i] for i in range(1, len(ERROR_STATE_NAMES))])


@functools.lru_cache(maxsize=32)
def loop_laws(
    p: BikebotParams,
    gains: EicGains,
    controller: str,
    orbit: OrbitGains | None = None,
    k_steer: float = K_STEER,
    v_min: float = V_MIN,
) -> tuple[EicLaw | None, GyroLaw | None]:
    """(EIC law, gyro law) that the loop ``controller`` calls, None where it
    has none: the diagram's laws, continuous-time, the gyro's with the ideal
    pivot (module docstring). Laws are pure, so they are built once."""
    eic = EicLaw(p, gains, v_min) if controller in STEERING_CONTROLLERS else None
    gyro = None
    if controller == "Cbar":
        gyro = GyroLaw(p, gains, moving_law="Cbar", period=None, k_steer=k_steer, pivot_servo=False)
    elif controller == "gyro":
        orbit = UPRIGHT if orbit is None else orbit
        gyro = GyroLaw(p, gains, orbit, period=None, k_steer=k_steer, pivot_servo=False)
    return eic, gyro


#: The "mode" inputs of the gyro law (mode, since, armed).
_MODES = {"Cbar": np.array([float(MOVING), 0.0, 1.0]), "gyro": np.array([float(STATIONARY), 0.0, 0.0])}


def loop_actuation(
    p: BikebotParams,
    gains: EicGains,
    z,
    speed: float,
    controller: str,
    *,
    orbit: OrbitGains | None = None,
    k_steer: float = K_STEER,
    v_min: float = V_MIN,
):
    """The actuation (jerk, steer_rate, pivot_rate) of ``controller`` at z:
    the laws of :func:`loop_laws` called at t = 0 with their initial memory
    (see the module docstring for the four loops)."""
    zero = 0 * z[3]
    if controller == "open":
        return stack([zero, zero, zero])
    ref = line_reference(speed)
    eic, gyro = loop_laws(p, gains, controller, orbit, k_steer, v_min)
    if eic is not None:
        out, _ = eic(0.0, {"state": z, "reference": ref}, eic.initial_memory())
        if gyro is None:
            return out["actuation"]
        eic_u, eic_d = out["actuation"], out["diagnostics"]
    else:  # the idle EIC law's outputs at standstill
        eic_u, eic_d = np.zeros(3), np.zeros(len(DIAGNOSTIC_NAMES))
    inputs = {
        "state": z,
        "reference": ref,
        "eic_actuation": eic_u,
        "eic_diagnostics": eic_d,
        "mode": _MODES[controller],
    }
    return gyro(0.0, inputs, gyro.initial_memory())[0]["actuation"]


def _check_loop(p: BikebotParams, speed, controller: str, v_min: float) -> None:
    if controller not in LOOP_CONTROLLERS:
        raise ValueError(f"LineErrorLoop.controller must be one of {LOOP_CONTROLLERS}, got {controller!r}")
    if not (isinstance(speed, (int, float)) and math.isfinite(speed) and 0 <= speed <= p.v_max):
        raise ValueError(f"speed must lie in [0, v_max = {p.v_max:g}] m/s, got {speed!r}")
    if controller in STEERING_CONTROLLERS and speed < v_min:
        raise ValueError(
            f"speed {speed:g} m/s is below controller {controller}'s minimum v_min = {v_min:g} m/s "
            "(the external law of Eq. 7 is singular at standstill)"
        )


@TemplateSystem.define("LineErrorLoop_", T_list=(float, AutoDiffXd), scope=sys.modules[__name__])
def LineErrorLoop_(T):
    class Impl(LeafSystem_[T]):
        """A loop of LOOP_CONTROLLERS in tracking-error coordinates of a
        straight line at ``speed`` (m/s; 0 is the upright standstill). 9
        continuous states named ERROR_STATE_NAMES; the controller is
        continuous-time. No ports, unless ``disturbance_input``: then one
        input port "actuation_disturbance" (jerk, steer_rate, pivot_rate)
        added to the controller's actuation.
        """

        def _construct(
            self,
            params=None,
            gains=None,
            speed=2.0,
            controller="C",
            orbit=None,
            k_steer=K_STEER,
            v_min=V_MIN,
            disturbance_input=False,
            converter=None,
        ):
            LeafSystem_[T].__init__(self, converter)
            self.params = BikebotParams() if params is None else params
            self.gains = EicGains() if gains is None else gains
            _check_loop(self.params, speed, controller, v_min)
            self.speed, self.controller = float(speed), controller
            self.orbit = UPRIGHT if orbit is None else orbit
            self.k_steer, self.v_min, self.disturbance_input = k_steer, v_min, disturbance_input
            self.DeclareContinuousState(len(ERROR_STATE_NAMES))
            if disturbance_input:
                self._w = self.DeclareVectorInputPort("actuation_disturbance", len(ACTUATION_NAMES))

        def _construct_copy(self, other, converter=None):
            Impl._construct(
                self,
                other.params,
                other.gains,
                other.speed,
                other.controller,
                other.orbit,
                other.k_steer,
                other.v_min,
                other.disturbance_input,
                converter=converter,
            )

        def DoCalcTimeDerivatives(self, context, derivatives):
            z = context.get_continuous_state_vector().CopyToVector()
            u = loop_actuation(
                self.params,
                self.gains,
                z,
                self.speed,
                self.controller,
                orbit=self.orbit,
                k_steer=self.k_steer,
                v_min=self.v_min,
            )
            if self.disturbance_input:
                u = u + self._w.Eval(context)
            derivatives.get_mutable_vector().SetFromVector(error_dynamics(self.params, z, u, self.speed))

    return Impl


with quick_scope_lookup():  # pydrake's lookup without inspect.stack (_templates)
    LineErrorLoop = LineErrorLoop_[None]


@dataclass
class LineLinearization:
    """Linearization of straight-line motion at ``speed`` (the upright
    standstill at 0).

    A: continuous-time closed-loop matrix (9 x 9) in ERROR_STATE_NAMES.
    B: its input matrix for an additive actuation disturbance (9 x 3,
        ACTUATION_NAMES); for "open", the plant's input matrix.
    K: the controller's gain du/dz (3 x 9), A = A_plant + B K.
    eigenvalues: of A (1/s), or, when ``period`` is set, the equivalent
        continuous eigenvalues log(z) / T of the sampled-data loop.
    z_eigenvalues: eigenvalues of the sampled-data loop (None if continuous).
    A_d: Phi + Gamma K, the sampled-data loop's matrix (None if continuous).
    stable: all Re < 0 (continuous) or all |z| < 1 (sampled), the neutral
        pivot mode (zero under C, which leaves the pivot idle) excluded.
    max_growth: the largest real part (1/s) of ``eigenvalues`` other than
        the neutral ones (|s| < 1e-9); negative means every mode that moves
        decays.
    neutral: how many eigenvalues are neutral (s = 0, or z = 1).
    method: "Linearize", or "Taylor, both sides of the kink" (Cbar, eps_d = 0).
    """

    speed: float
    controller: str
    period: float | None
    A: np.ndarray
    B: np.ndarray
    K: np.ndarray
    eigenvalues: np.ndarray
    z_eigenvalues: np.ndarray | None
    A_d: np.ndarray | None
    stable: bool
    max_growth: float
    neutral: int
    method: str


def _jacobian(fun, x0) -> np.ndarray:
    """d fun / dx at x0 by AutoDiffXd (entries with no derivatives are 0)."""
    xad = InitializeAutoDiff(np.asarray(x0, float)).ravel()
    y = fun(xad)
    return np.array(
        [[yi.derivatives()[j] if yi.derivatives().size else 0.0 for j in range(len(x0))] for yi in y]
    )


def _kink(p: BikebotParams, controller: str) -> bool:
    return controller == "Cbar" and p.eps_d == 0


#: Offset (rad of roll) off the kink of C-bar's law with eps_d = 0.
KINK_STEP = 1e-7


def _loop_AB(loop, speed: float, kink: bool):
    """(A, B, method) of a LineErrorLoop built with disturbance_input."""
    context = loop.CreateDefaultContext()
    loop.get_input_port(0).FixValue(context, np.zeros(len(ACTUATION_NAMES)))
    z0 = line_equilibrium(speed)
    if not kink:
        context.SetContinuousState(z0)
        lin = Linearize(loop, context, equilibrium_check_tolerance=1e-6)
        return lin.A(), lin.B(), "Linearize"
    sides = []
    for sign in (1.0, -1.0):
        z = z0.copy()
        z[_ROLL] = sign * KINK_STEP
        context.SetContinuousState(z)
        aff = FirstOrderTaylorApproximation(loop, context)
        sides.append((aff.A(), aff.B()))
    (Ap, Bp), (Am, Bm) = sides
    scale = max(np.abs(Ap).max(), 1.0)
    if np.abs(Ap - Am).max() > 1e-4 * scale:
        raise RuntimeError(
            f"C-bar with eps_d = 0: the Jacobians on the two sides of d_0 = 0 differ by "
            f"{np.abs(Ap - Am).max():.3g}; the loop is not differentiable at the equilibrium"
        )
    return 0.5 * (Ap + Am), 0.5 * (Bp + Bm), "Taylor, both sides of the kink"


def _controller_K(p, gains, speed, controller, orbit, k_steer, v_min):
    z0 = line_equilibrium(speed)

    def u(z):
        return loop_actuation(p, gains, z, speed, controller, orbit=orbit, k_steer=k_steer, v_min=v_min)

    if not _kink(p, controller):
        return _jacobian(u, z0)
    shift = np.zeros_like(z0)
    shift[_ROLL] = KINK_STEP
    return 0.5 * (_jacobian(u, z0 + shift) + _jacobian(u, z0 - shift))


def _is_pivot_mode(vec) -> bool:
    return abs(vec[8]) > 0.99 * np.linalg.norm(vec)


def zoh(A: np.ndarray, B: np.ndarray, period: float):
    """(Phi, Gamma) of the zero-order-hold discretisation of x' = A x + B u."""
    from scipy.linalg import expm  # here: scipy.linalg's import is 0.15 s (docs/performance.md)

    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    E = expm(M * period)
    return E[:n, :n], E[:n, n:]


def linearize_line(
    params: BikebotParams | None = None,
    gains: EicGains | None = None,
    *,
    speed: float,
    controller: str = "C",
    period: float | None = None,
    orbit: OrbitGains | None = None,
    k_steer: float = K_STEER,
    v_min: float = V_MIN,
    predict_lag: bool = True,
) -> LineLinearization:
    """Linearize straight-line motion at ``speed`` (m/s; 0: the upright
    standstill, for "open" and "gyro").

    ``period=None``: Drake's Linearize of the continuous-time loop.
    ``period=T``: the sampled-data loop of a controller sampled every T s
    with zero-order hold (see module docstring). For "gyro" with
    ``predict_lag`` (GyroBalancerController's default), the orbital law is
    evaluated half a period ahead, on a prediction that uses the previous
    sample's pivot rate: the loop then carries that held rate as one more
    state (A_d is 10 x 10).

    Raises:
        ValueError: unknown controller, speed outside [0, v_max] or below
            v_min for "C"/"Cbar", period not a positive number of seconds.
    """
    p = BikebotParams() if params is None else params
    g = EicGains() if gains is None else gains
    if period is not None and not (isinstance(period, (int, float)) and math.isfinite(period) and period > 0):
        raise ValueError(f"period must be None or a number of seconds > 0, got {period!r}")
    _check_loop(p, speed, controller, v_min)
    kink = _kink(p, controller)
    loop = LineErrorLoop(p, g, speed, controller, orbit, k_steer, v_min, True)
    A, B, method = _loop_AB(loop, speed, kink)
    K = _controller_K(p, g, speed, controller, orbit, k_steer, v_min)
    if period is None:
        eigs, vecs = np.linalg.eig(A)
        neutral = np.abs(eigs) < 1e-9
        keep = [i for i in range(len(eigs)) if not (neutral[i] and _is_pivot_mode(vecs[:, i]))]
        stable = bool(np.all(eigs[keep].real < 0))
        return LineLinearization(
            speed,
            controller,
            None,
            A,
            B,
            K,
            eigs,
            None,
            None,
            stable,
            _growth(eigs, neutral),
            int(neutral.sum()),
            method,
        )
    Ap, Bp = _loop_AB(LineErrorLoop(p, g, speed, "open", disturbance_input=True), speed, False)[:2]
    Phi, Gamma = zoh(Ap, Bp, period)
    A_d = Phi + Gamma @ K
    if controller == "gyro" and predict_lag:
        A_d = _predicted_gyro_loop(p, speed, K, Phi, Gamma, 0.5 * period)
    zeig, vecs = np.linalg.eig(A_d)
    neutral = np.abs(zeig - 1) < 1e-9
    keep = [i for i in range(len(zeig)) if not (neutral[i] and _is_pivot_mode(vecs[:, i]))]
    stable = bool(np.all(np.abs(zeig[keep]) < 1))
    with np.errstate(divide="ignore", invalid="ignore"):  # z = 0: a one-step (deadbeat) mode
        s_equiv = np.log(zeig.astype(complex)) / period
    return LineLinearization(
        speed,
        controller,
        period,
        A,
        B,
        K,
        s_equiv,
        zeig,
        A_d,
        stable,
        _growth(s_equiv, neutral),
        int(neutral.sum()),
        method,
    )


def _predicted_gyro_loop(p, speed, K, Phi, Gamma, horizon):
    """The 100 Hz gyro loop whose pivot law is evaluated on
    predict_orbit_state(z_k, w_{k-1}, horizon), w_{k-1} the previous sample's
    pivot rate. State (z_k, w_{k-1}):

        u_k = K z_k + k_w (dP/dz z_k + dP/dw w_{k-1}) e_3,  z_{k+1} = Phi z_k + Gamma u_k,

    with k_w the pivot row of K acting on the predicted roll, roll rate and
    pivot, and P the prediction's increment."""
    z0 = line_equilibrium(speed)
    n = len(z0)

    def increment(v):
        z, w = v[:n], v[n]
        roll, rate, pivot = predict_orbit_state(p, z, w, horizon)
        return np.array([0 * w] * 6 + [roll - z[6], rate - z[7], pivot - z[8]])

    J = _jacobian(increment, np.concatenate([z0, [0.0]]))
    k_w = np.zeros(n)
    k_w[6:9] = K[2, 6:9]  # the pivot law's dependence on roll, roll rate, pivot
    Kz = K.copy()
    Kz[2] += k_w @ J[:, :n]
    ku = np.zeros(3)
    ku[2] = k_w @ J[:, n]
    top = np.hstack([Phi + Gamma @ Kz, (Gamma @ ku)[:, None]])
    bottom = np.hstack([Kz[2], [ku[2]]])
    return np.vstack([top, bottom])


def _growth(s: np.ndarray, neutral: np.ndarray) -> float:
    moving = s[~neutral]
    return float(np.max(moving.real)) if moving.size else 0.0


def gain_stability_map(a0s, a1s, *, speed: float, period: float | None, params=None, base_gains=None):
    """Stability of the straight-line loop over a grid of roll gains.

    Returns:
        bool array (len(a1s), len(a0s)): True where the loop with gains
        (a0, a1) is stable (continuous if ``period`` is None, else sampled).
    """
    g0 = EicGains() if base_gains is None else base_gains
    out = np.zeros((len(a1s), len(a0s)), bool)
    for i, a1 in enumerate(a1s):
        for j, a0 in enumerate(a0s):
            lin = linearize_line(params, g0.replace(a0=float(a0), a1=float(a1)), speed=speed, period=period)
            out[i, j] = lin.stable
    return out


__all__ = [
    "ACTUATION_UNITS",
    "ERROR_STATE_NAMES",
    "ERROR_STATE_UNITS",
    "LOOP_CONTROLLERS",
    "LineErrorLoop",
    "LineErrorLoop_",
    "LineLinearization",
    "error_dynamics",
    "gain_stability_map",
    "line_equilibrium",
    "line_reference",
    "linearize_line",
    "loop_actuation",
    "zoh",
]

"""Linearization of straight-line motion in tracking-error coordinates.

Straight-line motion at speed v along X is not an equilibrium of the plant
(x grows), but the model is invariant under translation along X, so in the
coordinates z = (e_x, e_y, yaw, speed, accel, steer, roll, roll_rate, pivot)
with e_x = x - v t and e_y = y, the motion is the equilibrium
z* = (0, 0, 0, v, 0, 0, 0, 0, 0). :class:`LineErrorLoop` evaluates the same
single-source plant and controller functions there: the controller is
evaluated with the reference of the line at t = 0 and the plant state with
x = e_x, which by translation invariance is the law at any t.

Continuous-time: Drake's ``Linearize`` of LineErrorLoop (scalar-converted to
AutoDiffXd; the BEM solve carries exact derivatives through the implicit
function theorem).

Sampled-data (the 100 Hz loops): the plant alone is linearized in the same
coordinates with the actuation as input (A, B), discretized with a zero-order
hold over the period T, and closed with the controller's static gain
K = du/dz: z[k+1] = (Phi + Gamma K) z[k], stable iff all |eig| < 1.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.autodiffutils import AutoDiffXd, InitializeAutoDiff
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.primitives import Linearize
from pydrake.systems.scalar_conversion import TemplateSystem
from scipy.linalg import expm

from bikebot_drake._math import stack
from bikebot_drake.controllers.eic_laws import EicGains, eic_control
from bikebot_drake.params import BikebotParams
from bikebot_drake.plant import STATE_NAMES
from bikebot_drake.plant import equations as eq

ERROR_STATE_NAMES = ("e_x", "e_y") + STATE_NAMES[2:]
LOOP_CONTROLLERS = ("open", "C")


def line_reference(speed: float) -> np.ndarray:
    """The reference 10-vector of the line X = v t, Y = 0 at t = 0."""
    ref = np.zeros(10)
    ref[2] = speed
    return ref


def line_equilibrium(speed: float) -> np.ndarray:
    """z* for straight-line motion at ``speed`` (m/s)."""
    z = np.zeros(len(ERROR_STATE_NAMES))
    z[3] = speed
    return z


def error_dynamics(p: BikebotParams, z, actuation, speed: float):
    """z' for the plant in tracking-error coordinates of the line at ``speed``."""
    xdot = eq.plant_dynamics(p, z, actuation)
    return stack([xdot[0] - speed] + [xdot[i] for i in range(1, len(ERROR_STATE_NAMES))])


def loop_actuation(p: BikebotParams, gains: EicGains, z, speed: float, controller: str):
    """The actuation of ``controller`` ("open": none; "C": the EIC law) at z."""
    if controller == "open":
        return stack([0 * z[3], 0 * z[3], 0 * z[3]])
    u, _ = eic_control(p, gains, z, line_reference(speed))
    return u


@TemplateSystem.define("LineErrorLoop_", T_list=(float, AutoDiffXd))
def LineErrorLoop_(T):
    class Impl(LeafSystem_[T]):
        """Closed loop (or open loop, fixed steering) in tracking-error
        coordinates of a straight line at ``speed``. No ports; 9 continuous
        states named ERROR_STATE_NAMES; the controller is continuous-time.
        """

        def _construct(self, params=None, gains=None, speed=2.0, controller="C", converter=None):
            LeafSystem_[T].__init__(self, converter)
            if controller not in LOOP_CONTROLLERS:
                raise ValueError(
                    f"LineErrorLoop.controller must be one of {LOOP_CONTROLLERS}, got {controller!r}"
                )
            self.params = BikebotParams() if params is None else params
            self.gains = EicGains() if gains is None else gains
            self.speed, self.controller = float(speed), controller
            self.DeclareContinuousState(len(ERROR_STATE_NAMES))

        def _construct_copy(self, other, converter=None):
            Impl._construct(
                self, other.params, other.gains, other.speed, other.controller, converter=converter
            )

        def DoCalcTimeDerivatives(self, context, derivatives):
            z = context.get_continuous_state_vector().CopyToVector()
            u = loop_actuation(self.params, self.gains, z, self.speed, self.controller)
            derivatives.get_mutable_vector().SetFromVector(error_dynamics(self.params, z, u, self.speed))

    return Impl


LineErrorLoop = LineErrorLoop_[None]


@dataclass
class LineLinearization:
    """Linearization of straight-line motion at ``speed``.

    A: continuous-time closed-loop matrix (9 x 9) in ERROR_STATE_NAMES.
    eigenvalues: of A (1/s), or, when ``period`` is set, the equivalent
        continuous eigenvalues log(z) / T of the sampled-data loop.
    z_eigenvalues: eigenvalues of the sampled-data loop (None if continuous).
    stable: all Re < 0 (continuous) or all |z| < 1 (sampled), the neutral
        pivot mode (zero under C, which leaves the pivot idle) excluded.
    """

    speed: float
    controller: str
    period: float | None
    A: np.ndarray
    B: np.ndarray | None
    K: np.ndarray | None
    eigenvalues: np.ndarray
    z_eigenvalues: np.ndarray | None
    stable: bool


def _plant_AB(p: BikebotParams, speed: float):
    z0 = line_equilibrium(speed)
    n = len(z0)
    zu = InitializeAutoDiff(np.concatenate([z0, np.zeros(3)])).ravel()
    d = error_dynamics(p, zu[:n], zu[n:], speed)
    J = np.array([[di.derivatives()[j] for j in range(n + 3)] for di in d])
    return J[:, :n], J[:, n:]


def _controller_K(p: BikebotParams, gains: EicGains, speed: float, controller: str):
    z0 = line_equilibrium(speed)
    zad = InitializeAutoDiff(z0).ravel()
    u = loop_actuation(p, gains, zad, speed, controller)
    return np.array(
        [[ui.derivatives()[j] if ui.derivatives().size else 0.0 for j in range(len(z0))] for ui in u]
    )


def _is_pivot_mode(vec) -> bool:
    return abs(vec[8]) > 0.99 * np.linalg.norm(vec)


def linearize_line(
    params: BikebotParams | None = None,
    gains: EicGains | None = None,
    *,
    speed: float,
    controller: str = "C",
    period: float | None = None,
) -> LineLinearization:
    """Linearize straight-line motion at ``speed`` (m/s).

    ``period=None``: Drake's Linearize of the continuous-time loop.
    ``period=T``: the sampled-data loop of a controller sampled every T s
    with zero-order hold (see module docstring).
    """
    p = BikebotParams() if params is None else params
    g = EicGains() if gains is None else gains
    if not (np.isfinite(speed) and speed > 0):
        raise ValueError(f"linearize_line: speed must be > 0 m/s, got {speed!r}")
    loop = LineErrorLoop(p, g, speed, controller)
    context = loop.CreateDefaultContext()
    context.SetContinuousState(line_equilibrium(speed))
    A = Linearize(loop, context, equilibrium_check_tolerance=1e-6).A()
    if period is None:
        eigs, vecs = np.linalg.eig(A)
        keep = [i for i in range(len(eigs)) if not (abs(eigs[i]) < 1e-9 and _is_pivot_mode(vecs[:, i]))]
        stable = bool(np.all(eigs[keep].real < 0))
        return LineLinearization(speed, controller, None, A, None, None, eigs, None, stable)
    Ap, Bp = _plant_AB(p, speed)
    K = _controller_K(p, g, speed, controller)
    n, m = Bp.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = Ap, Bp
    E = expm(M * period)
    Phi, Gamma = E[:n, :n], E[:n, n:]
    zeig, vecs = np.linalg.eig(Phi + Gamma @ K)
    keep = [i for i in range(n) if not (abs(zeig[i] - 1) < 1e-9 and _is_pivot_mode(vecs[:, i]))]
    stable = bool(np.all(np.abs(zeig[keep]) < 1))
    with np.errstate(divide="ignore"):
        s_equiv = np.log(zeig.astype(complex)) / period
    return LineLinearization(speed, controller, period, A, Bp, K, s_equiv, zeig, stable)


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

"""Symbolic Lagrangian derivation of the bikebot-rider roll dynamics (Eqs. 3-4).

This module is the source of the closed forms in
:mod:`bikebot_drake.rider.equations`; it needs sympy (a dev dependency) and
is imported only by the tests and by ``docs/rider.md``'s derivation notes,
never by the package at runtime.

Geometry (paper Sec. 2.1, READING-NOTES "Bikebot-rider model"): frame B is N
(Z down) rotated by the yaw psi about Z, then by the roll phi_b about the new
x axis; its origin is the rear contact C2, whose planar motion (speed v,
yaw psi) is prescribed by the kinematics of Eqs. (1)-(2). The bike is a rigid
body of mass m_b and roll inertia J_b about the x axis through G = [l_b, 0,
-h_b]_B. The rider's trunk is a point mass m_h on a massless rod of length
h_h pinned at the seat S = [l_s, 0, -h_s]_B, rolled by phi_h relative to the
bike about the x axis: H = S + R_x(phi_h) [0, 0, -h_h]_B, so the trunk's
absolute roll is phi_b + phi_h. The trail shifts the support line sideways
by l_t tan(phi) x / l at a point x ahead of C2, which gives every mass the
extra potential -m g (l_t tan(phi) x / l) sin(phi_b) (the riderless term of
Eq. 12 and tests/test_lagrangian.py, now for both masses).

The generalised coordinates are q = [phi_b, phi_h]; the rider's torque
tau_h acts between seat and trunk, so its generalised force is [0, tau_h]
(the tau of Eq. 3). The flywheel of the gyrobalancer is not in this
derivation: BikebotRiderPlant adds it exactly as BikebotPlant does
(READING-NOTES convention), so that m_h -> 0 gives BikebotPlant.
"""

from __future__ import annotations

import functools

import sympy as sp

t = sp.symbols("t")
m_b, J_b, h_b, l_b, g = sp.symbols("m_b J_b h_b l_b g", positive=True)
m_h, h_h, h_s, l_s, l, l_t = sp.symbols("m_h h_h h_s l_s l l_t", positive=True)
#: The steering angle enters only through the trail's support-line shift.
steer = sp.symbols("phi")
phi_b = sp.Function("phi_b")(t)
phi_h = sp.Function("phi_h")(t)
psi = sp.Function("psi")(t)
X = sp.Function("X")(t)
Y = sp.Function("Y")(t)
#: Plain symbols for the values substituted after differentiation.
v, a, w, dw = sp.symbols("v a w dw")  # speed, accel, yaw rate, yaw accel
qb, qh, qbd, qhd, qbdd, qhdd = sp.symbols("q_b q_h qd_b qd_h qdd_b qdd_h")
#: The yaw stays as a symbol; the results do not depend on it (a test checks).
yaw = sp.symbols("yaw")

PARAM_SYMBOLS = {
    "m_b": m_b,
    "J_b": J_b,
    "h_b": h_b,
    "l_b": l_b,
    "g": g,
    "m_h": m_h,
    "h_h": h_h,
    "h_s": h_s,
    "l_s": l_s,
    "l": l,
    "l_t": l_t,
}


def _Rz(x):
    return sp.Matrix([[sp.cos(x), -sp.sin(x), 0], [sp.sin(x), sp.cos(x), 0], [0, 0, 1]])


def _Rx(x):
    return sp.Matrix([[1, 0, 0], [0, sp.cos(x), -sp.sin(x)], [0, sp.sin(x), sp.cos(x)]])


def positions():
    """Positions of G and H in frame N (m), as sympy 3-vectors."""
    R = _Rz(psi) * _Rx(phi_b)
    origin = sp.Matrix([X, Y, 0])
    rG = origin + R * sp.Matrix([l_b, 0, -h_b])
    rH = origin + R * (sp.Matrix([l_s, 0, -h_s]) + _Rx(phi_h) * sp.Matrix([0, 0, -h_h]))
    return rG, rH


def kinetic_energy():
    rG, rH = positions()
    vG, vH = sp.diff(rG, t), sp.diff(rH, t)
    return (
        sp.Rational(1, 2) * m_b * (vG.T * vG)[0]
        + sp.Rational(1, 2) * J_b * sp.diff(phi_b, t) ** 2
        + sp.Rational(1, 2) * m_h * (vH.T * vH)[0]
    )


def potential_energy():
    """Gravity (Z down, so height is -Z) plus the trail's support-line shift."""
    rG, rH = positions()
    trail = -(m_b * l_b + m_h * l_s) * g * l_t * sp.tan(steer) / l * sp.sin(phi_b)
    return -m_b * g * rG[2] - m_h * g * rH[2] + trail


def _to_symbols(expr):
    """Replace derivatives (highest first) and functions by plain symbols,
    with the planar kinematics X' = v cos psi, Y' = v sin psi."""
    subs = [
        (sp.diff(X, t, 2), a * sp.cos(psi) - v * w * sp.sin(psi)),
        (sp.diff(Y, t, 2), a * sp.sin(psi) + v * w * sp.cos(psi)),
        (sp.diff(X, t), v * sp.cos(psi)),
        (sp.diff(Y, t), v * sp.sin(psi)),
        (sp.diff(psi, t, 2), dw),
        (sp.diff(psi, t), w),
        (sp.diff(phi_b, t, 2), qbdd),
        (sp.diff(phi_h, t, 2), qhdd),
        (sp.diff(phi_b, t), qbd),
        (sp.diff(phi_h, t), qhd),
        (phi_b, qb),
        (phi_h, qh),
        (psi, yaw),
    ]
    for old, new in subs:
        expr = expr.subs(old, new)
    return sp.expand(expr)


@functools.lru_cache(maxsize=1)
def equations_of_motion():
    """The two Lagrange residuals d/dt dL/dq' - dL/dq (N m), in plain symbols.

    Eq. (3) reads residual = tau + ... with the residual split as
    M(q) q'' + C(q, q') + G(q) - B(q) u; :func:`split` does the split.
    The yaw psi drops out (the Lagrangian is invariant to rotations of N).
    """
    L = kinetic_energy() - potential_energy()
    out = []
    for q in (phi_b, phi_h):
        dq = sp.diff(q, t)
        out.append(_to_symbols(sp.diff(sp.diff(L, dq), t) - sp.diff(L, q)))
    return out


@functools.lru_cache(maxsize=1)
def split():
    """(M, C, G, B) of Eq. (3) from the Lagrange residuals.

    M: coefficients of q''; B: minus the coefficients of u = [v', psi'']
    (so that M q'' + C + G = tau + B u); G: the terms free of every rate
    (gravity and trail); C: the rest (Coriolis, centrifugal, v psi').
    """
    res = equations_of_motion()
    M = sp.Matrix([[sp.diff(r, qbdd), sp.diff(r, qhdd)] for r in res])
    B = sp.Matrix([[-sp.diff(r, a), -sp.diff(r, dw)] for r in res])
    rest = [
        sp.expand(r - M[i, 0] * qbdd - M[i, 1] * qhdd + B[i, 0] * a + B[i, 1] * dw) for i, r in enumerate(res)
    ]
    zero_rates = {qbd: 0, qhd: 0, v: 0, w: 0}
    G = sp.Matrix([r.subs(zero_rates) for r in rest])
    C = sp.Matrix([sp.expand(r - G[i]) for i, r in enumerate(rest)])
    return M, C, G, B


def jacobi_integral():
    """Energy-like first integral sum q' dL/dq' - L (J) for constant speed v
    and constant yaw rate psi' (the Lagrangian is then time-invariant), in
    plain symbols. At v = psi' = 0 it is the total energy T + V."""
    L = kinetic_energy() - potential_energy()
    h = sum(sp.diff(q, t) * sp.diff(L, sp.diff(q, t)) for q in (phi_b, phi_h)) - L
    return _to_symbols(h)

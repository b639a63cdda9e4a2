"""The bikebot-rider roll dynamics of Eqs. (3)-(4), written once.

    M(q) q'' + C(q, q') + G(q) = tau + B(q) u,   q = [phi_b, phi_h],
    tau = [0, tau_h],  u = [v_r', psi''].

Eq. (4) is unreadable as printed (READING-NOTES); these closed forms are the
Lagrangian of :mod:`bikebot_drake.rider.derivation` (bike body plus the
trunk as a point mass m_h on a massless rod h_h pinned at the seat S), and
tests/test_rider_equations.py checks them against it. In the paper's
grouping, with s_bh = sin(phi_b + phi_h) and c_bh = cos(phi_b + phi_h):

    J_a = J_b + m_b h_b^2 + m_h (h_s^2 + h_h^2) + 2 m_h h_s h_h c_h
    M   = [[J_a, m_h h_h (h_h + h_s c_h)], [m_h h_h (h_h + h_s c_h), m_h h_h^2]]
    C_1 = -m_h h_s h_h s_h (2 phi_b' + phi_h') phi_h'
          - (J_m s_b c_b + m_h h_h^2 s_bh c_bh + m_h h_s h_h sin(2 phi_b + phi_h)) psi'^2
          + (M_h c_b + m_h h_h c_bh) v psi'
    C_2 = m_h h_h h_s s_h phi_b'^2 - m_h h_h (h_h s_bh + h_s s_b) c_bh psi'^2
          + m_h h_h c_bh v psi'
    G_1 = -M_h g s_b - m_h h_h g s_bh - (m_b l_b + m_h l_s) g l_t tan(phi) c_b / l
    G_2 = -m_h h_h g s_bh
    B   = -[[0, m_b h_b l_b c_b + m_h l_s (h_s c_b + h_h c_bh)], [0, m_h h_h l_s c_bh]]

with M_h = m_b h_b + m_h h_s and J_m = m_b h_b^2 + m_h h_s^2 as printed, and
J_a with m_h (not the printed m_b) in its last term. Where the print is
legible it agrees, except: B holds cosines (the print's sin(phi_b) in B_12
contradicts the riderless g_psi = -m_b h_b l_b c_b of Eq. 12), and the sign
of C_2's phi_b'^2 term.

The bike keeps everything BikebotPlant has: the flywheel of the gyro-
balancer (its inertia in M_11 and the gyro torque of Eq. 11 in row 1, as in
Eq. 12) and the trail, which now shifts the support line under both masses.
Each row-1 function is the riderless function of
:mod:`bikebot_drake.plant.equations` plus the rider's increment, so m_h = 0
is BikebotPlant's roll equation term by term; I_z = 0 and l_t = 0 give the
paper's Eq. (4) alone.

All functions take numpy-style values (float, batched arrays, AutoDiffXd
and Expression object arrays); vectors and matrices are stacked along the
first axes. The yaw rate is psi' of Eq. (1) from (speed, steer, roll), and
u_psi = psi'' its time derivative, exactly as in BikebotPlant. Units: rad,
rad/s, m/s, N m, kg m^2.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.containers import namedview

from bikebot_drake._math import stack
from bikebot_drake.params import BikebotParams
from bikebot_drake.plant import equations as eq

#: Continuous state of BikebotRiderPlant: BikebotPlant's nine, then the trunk.
STATE_NAMES = (
    "x",
    "y",
    "yaw",
    "speed",
    "accel",
    "steer",
    "roll",
    "roll_rate",
    "pivot",
    "trunk",
    "trunk_rate",
)
STATE_UNITS = ("m", "m", "rad", "m/s", "m/s^2", "rad", "rad", "rad/s", "rad", "rad", "rad/s")
RiderState = namedview("RiderState", STATE_NAMES)
#: Heaviest trunk (kg) the model accepts: half the mass of a 300 kg person,
#: beyond any rider the bikebot (51 kg, Table 1) could carry.
M_H_MAX = 150.0
#: Longest trunk rod (m) the model accepts, seat to trunk mass centre.
H_H_MAX = 1.0


def check_rider(p: BikebotParams) -> None:
    """Raise ValueError unless the rider is physical for the model.

    m_h must lie in (0, M_H_MAX] kg (m_h = 0 makes M singular: use
    BikebotPlant), h_h in (0, H_H_MAX] m, and the seat must be above the
    ground and no higher than 2 m.
    """
    if not 0 < p.m_h <= M_H_MAX:
        raise ValueError(
            f"BikebotParams.m_h = {p.m_h!r} kg: the rider model needs 0 < m_h <= {M_H_MAX:g} kg "
            "(a heavier trunk is not a human rider; m_h = 0 is the riderless BikebotPlant)"
        )
    if not p.h_h <= H_H_MAX:
        raise ValueError(f"BikebotParams.h_h = {p.h_h!r} m: the trunk rod must be <= {H_H_MAX:g} m")
    if not p.h_s <= 2.0:
        raise ValueError(f"BikebotParams.h_s = {p.h_s!r} m: the seat must be <= 2 m above the ground")


def mass_matrix(p: BikebotParams, roll, trunk, pivot):
    """M(q) of Eq. (4) (kg m^2), shape (2, 2, ...); M_11 = J_a plus the
    flywheel's 0.5 I_z (1 + sin^2 phi_w), as J_t of Eq. (12)."""
    c_h = np.cos(trunk)
    J_a = eq.roll_inertia(p, pivot) + p.m_h * (p.h_s**2 + p.h_h**2 + 2 * p.h_s * p.h_h * c_h)
    M12 = p.m_h * p.h_h * (p.h_h + p.h_s * c_h)
    M22 = p.m_h * p.h_h**2 + 0 * M12
    return stack([stack([J_a, M12]), stack([M12, M22])])


def input_matrix(p: BikebotParams, roll, trunk):
    """B(q) of Eq. (4) (kg m^2 per unit of u = [v', psi'']), shape (2, 2, ...).
    Its first column is zero: the forward acceleration acts along the roll
    axis and makes no roll torque."""
    c_bh = np.cos(roll + trunk)
    zero = 0 * c_bh
    B12 = eq.yaw_accel_gain(p, roll) - p.m_h * p.l_s * (p.h_s * np.cos(roll) + p.h_h * c_bh)
    B22 = -p.m_h * p.h_h * p.l_s * c_bh
    return stack([stack([zero, B12]), stack([zero, B22])])


def drift(p: BikebotParams, speed, steer, roll, trunk, roll_rate, trunk_rate, pivot):
    """-(C(q, q') + G(q)) of Eq. (4) (N m), shape (2, ...), with psi' from
    Eq. (1) and the gyro torque of Eq. (11) at zero pivot rate in row 1:
    the torques at zero u, tau and u_w. Row 1 is the riderless f of Eq. (12)
    (:func:`~bikebot_drake.plant.equations.roll_drift`) plus the trunk's part.
    """
    w = eq.yaw_rate(p, speed, steer, roll)
    s_b, c_b = np.sin(roll), np.cos(roll)
    s_h = np.sin(trunk)
    s_bh, c_bh = np.sin(roll + trunk), np.cos(roll + trunk)
    mh, hh, hs = p.m_h, p.h_h, p.h_s
    rider_1 = (
        mh * hs * hh * s_h * (2 * roll_rate + trunk_rate) * trunk_rate
        + mh * (hs**2 * s_b * c_b + hh**2 * s_bh * c_bh + hs * hh * np.sin(2 * roll + trunk)) * w**2
        - mh * (hs * c_b + hh * c_bh) * speed * w
        + mh * p.g * (hs * s_b + hh * s_bh)
        + mh * p.g * p.l_t * p.l_s * np.tan(steer) * c_b / p.l
    )
    row_2 = (
        -mh * hh * hs * s_h * roll_rate**2
        + mh * hh * (hh * s_bh + hs * s_b) * c_bh * w**2
        - mh * hh * c_bh * speed * w
        + mh * p.g * hh * s_bh
    )
    return stack([eq.roll_drift(p, speed, steer, roll, roll_rate, pivot) + rider_1, row_2])


def generalized_torque(p: BikebotParams, state, actuation, trunk_torque):
    """Right-hand side of Eq. (3) moved to one side: tau + B u - C - G (N m),
    shape (2, ...), with u_psi = psi'' from Eq. (1) differentiated, the gyro
    torque of Eq. (11) at the applied pivot rate, and steer and pivot rates
    cut at their stops as in BikebotPlant."""
    speed, accel, steer, roll, roll_rate, pivot = (state[i] for i in (3, 4, 5, 6, 7, 8))
    trunk, trunk_rate = RiderState(state).trunk, RiderState(state).trunk_rate
    steer_rate = eq.stopped_rate(steer, actuation[1], p.steer_max)
    pivot_rate = eq.stopped_rate(pivot, actuation[2], p.phi_w_max)
    u_psi = eq.yaw_accel(p, speed, accel, steer, steer_rate, roll, roll_rate)
    d = drift(p, speed, steer, roll, trunk, roll_rate, trunk_rate, pivot)
    B = input_matrix(p, roll, trunk)
    g_w = eq.gyro_gain(p, roll, roll_rate, eq.yaw_rate(p, speed, steer, roll), pivot)
    return stack([d[0] + B[0, 1] * u_psi + g_w * pivot_rate, d[1] + B[1, 1] * u_psi + trunk_torque])


def solve2(M, rhs):
    """M^-1 rhs for a stack of 2x2 matrices (closed form, any scalar type)."""
    det = M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0]
    return stack([(M[1, 1] * rhs[0] - M[0, 1] * rhs[1]) / det, (M[0, 0] * rhs[1] - M[1, 0] * rhs[0]) / det])


def roll_accels(p: BikebotParams, state, actuation, trunk_torque):
    """q'' = [phi_b'', phi_h''] (rad/s^2) of Eq. (3), shape (2, ...)."""
    s = RiderState(state)
    M = mass_matrix(p, s.roll, s.trunk, s.pivot)
    return solve2(M, generalized_torque(p, state, actuation, trunk_torque))


def plant_dynamics(p: BikebotParams, state, actuation, trunk_torque):
    """Time derivative of the BikebotRiderPlant state (first axis
    STATE_NAMES): BikebotPlant's planar kinematics and actuators
    (:func:`~bikebot_drake.plant.equations.plant_dynamics`) with its roll
    acceleration replaced by Eq. (3)'s, then phi_h' and phi_h''."""
    bike = eq.plant_dynamics(p, state, actuation)
    qdd = roll_accels(p, state, actuation, trunk_torque)
    return stack([bike[i] for i in range(7)] + [qdd[0], bike[8], state[10], qdd[1]])


def energy(p: BikebotParams, state):
    """Kinetic plus potential energy (J) of the roll motion at standstill
    (v = 0, so psi' = 0), with the steering's trail potential at the present
    steering angle. Along the passive motion (u = 0, u_w = 0, tau_h = 0) it is
    conserved; the height reference is the ground."""
    steer, roll, roll_rate, pivot, trunk, trunk_rate = (state[i] for i in (5, 6, 7, 8, 9, 10))
    M = mass_matrix(p, roll, trunk, pivot)
    qd = (roll_rate, trunk_rate)
    T = 0.5 * sum(M[i, j] * qd[i] * qd[j] for i in range(2) for j in range(2))
    V = (
        p.m_b * p.g * p.h_b * np.cos(roll)
        + p.m_h * p.g * (p.h_s * np.cos(roll) + p.h_h * np.cos(roll + trunk))
        - (p.m_b * p.l_b + p.m_h * p.l_s) * p.g * p.l_t * np.tan(steer) / p.l * np.sin(roll)
    )
    return T + V

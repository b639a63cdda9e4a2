"""The riderless bikebot's equations, written once.

Every function here is plain arithmetic over numpy-style values, so it runs
on floats, on batched numpy arrays (one column per sample, broadcasting as
numpy does), and on numpy object arrays of pydrake ``AutoDiffXd`` and
``symbolic.Expression``. The Drake systems, the sweeps and the notebooks all
call these functions; nothing else restates an equation.

Conventions (paper Sec. 2.1, READING-NOTES.md): frame N has X forward at
yaw 0, Y to the right and Z down. Positive roll ``phi_b`` leans the bike
toward +Y (right); positive yaw ``psi`` turns right; positive steering
``phi`` turns right. Frame B is N rotated by yaw about Z, then by roll about
the new x axis; its origin is the rear contact C2. The gyrobalancer's pivot
axis is the body's lateral (y) axis, and its spin axis is body-vertical at
pivot angle ``phi_w = 0``.

Symbols and units: speed ``v`` = v_r (m/s), accel = v_r' (m/s^2), jerk =
u_r = v_r'' (m/s^3), steer ``phi`` (rad), steer_rate (rad/s), roll
``phi_b`` (rad), roll_rate (rad/s), pivot ``phi_w`` (rad), pivot_rate = u_w
(rad/s), yaw rate psi' (rad/s), yaw acceleration u_psi = psi'' (rad/s^2).
Torques are about the body's x (roll) axis, in N m, positive toward +roll.
"""

from __future__ import annotations

import numpy as np

from bikebot_drake._math import stack, where
from bikebot_drake.params import BikebotParams

# ---------------------------------------------------------------------------
# Kinematics: Eq. (1), its time derivative, and Eq. (2)
# ---------------------------------------------------------------------------


def yaw_rate(p: BikebotParams, speed, steer, roll):
    """Yaw rate psi' (rad/s) of Eq. (1): v tan(phi) cos(eps) / (l cos(phi_b)).

    Zero at zero speed whatever the steering: a bicycle cannot yaw without
    rolling forward (the nonholonomic constraint at C2).
    """
    return speed * np.tan(steer) * np.cos(p.eps) / (p.l * np.cos(roll))


def yaw_accel(p: BikebotParams, speed, accel, steer, steer_rate, roll, roll_rate):
    """Yaw acceleration psi'' (rad/s^2): the time derivative of Eq. (1) with
    the steering angle as a state (READING-NOTES, "Kinematics"):

        psi'' = cos(eps) / (l cos(phi_b)) * (v' tan(phi) + v sec^2(phi) phi'
                + v tan(phi) tan(phi_b) phi_b')
    """
    bracket = (
        accel * np.tan(steer)
        + speed * steer_rate / np.cos(steer) ** 2
        + speed * np.tan(steer) * np.tan(roll) * roll_rate
    )
    return np.cos(p.eps) / (p.l * np.cos(roll)) * bracket


def steer_rate_for_yaw_accel(p: BikebotParams, speed, accel, steer, yaw_accel_, roll, roll_rate):
    """Steering rate phi' (rad/s) that gives yaw acceleration ``yaw_accel_``:
    :func:`yaw_accel` solved for phi' (the conversion of u_psi to the
    steering actuator, Remark 1 differentiated). Singular at zero speed.
    """
    rest = accel * np.tan(steer) + speed * np.tan(steer) * np.tan(roll) * roll_rate
    return (yaw_accel_ * p.l * np.cos(roll) / np.cos(p.eps) - rest) * np.cos(steer) ** 2 / speed


def steer_for_yaw_rate(p: BikebotParams, speed, yaw_rate_, roll):
    """Steering angle (rad) that gives yaw rate ``yaw_rate_`` at ``speed``:
    Eq. (1) inverted, as in Remark 1. Singular at zero speed."""
    return np.arctan(yaw_rate_ * p.l * np.cos(roll) / (np.cos(p.eps) * speed))


def rear_contact_velocity(speed, yaw):
    """Planar velocity [X', Y'] of the rear contact C2 (m/s), shape (2, ...)."""
    return stack([speed * np.cos(yaw), speed * np.sin(yaw)])


def rear_contact_acceleration(speed, accel, yaw, yaw_rate_):
    """Planar acceleration [X'', Y''] of C2 (m/s^2), shape (2, ...)."""
    c, s = np.cos(yaw), np.sin(yaw)
    return stack([accel * c - speed * yaw_rate_ * s, accel * s + speed * yaw_rate_ * c])


def R_psi(speed, yaw):
    """Input matrix R_psi of Eq. (2), shape (2, 2, ...); det R_psi = v."""
    c, s = np.cos(yaw), np.sin(yaw)
    return stack([stack([c, -speed * s]), stack([s, speed * c])])


def Psi(speed, accel, yaw, yaw_rate_):
    """Vector Psi of Eq. (2) (READING-NOTES form), shape (2, ...), in m/s^2:
    [v psi' cos(psi) + 2 v' sin(psi); v psi' sin(psi) - 2 v' cos(psi)]."""
    c, s = np.cos(yaw), np.sin(yaw)
    return stack([speed * yaw_rate_ * c + 2 * accel * s, speed * yaw_rate_ * s - 2 * accel * c])


def kinematics_from_flat(r1, r2):
    """(speed, accel, yaw, yaw_rate) in (m/s, m/s^2, rad, rad/s) from the rear
    contact's velocity r1 and acceleration r2 (each (2, ...)): the inverse of
    :func:`rear_contact_velocity` and :func:`rear_contact_acceleration`.
    Undefined at zero speed."""
    speed = np.sqrt(r1[0] ** 2 + r1[1] ** 2)
    accel = (r1[0] * r2[0] + r1[1] * r2[1]) / speed
    yaw = np.arctan2(r1[1], r1[0])
    yaw_rate_ = (r1[0] * r2[1] - r1[1] * r2[0]) / speed**2
    return speed, accel, yaw, yaw_rate_


def rear_contact_jerk(speed, accel, yaw, yaw_rate_, jerk, yaw_accel_):
    """Eq. (2): r''' = R_psi [u_r, u_psi]^T - Psi psi' (m/s^3), shape (2, ...)."""
    R = R_psi(speed, yaw)
    P = Psi(speed, accel, yaw, yaw_rate_)
    return stack(
        [
            R[0, 0] * jerk + R[0, 1] * yaw_accel_ - P[0] * yaw_rate_,
            R[1, 0] * jerk + R[1, 1] * yaw_accel_ - P[1] * yaw_rate_,
        ]
    )


# ---------------------------------------------------------------------------
# Roll dynamics with the gyrobalancer: Eqs. (11), (12) and Sec. 3.4
# ---------------------------------------------------------------------------


def roll_inertia(p: BikebotParams, pivot):
    """J_t of Eq. (12) (kg m^2): m_b h_b^2 + J_b + 0.5 I_z (1 + sin^2 phi_w).

    The flywheel term is a thin disc (transverse inertia I_z / 2) whose spin
    axis tilts by phi_w in the body's x-z plane.
    """
    return p.m_b * p.h_b**2 + p.J_b + 0.5 * p.I_z * (1 + np.sin(pivot) ** 2)


def yaw_accel_gain(p: BikebotParams, roll):
    """g_psi of Eq. (12) (kg m^2): -m_b h_b l_b cos(phi_b), the roll torque
    per unit yaw acceleration (the inertial push of G, l_b ahead of C2)."""
    return -p.m_b * p.h_b * p.l_b * np.cos(roll)


def gyro_gain(p: BikebotParams, roll, roll_rate, yaw_rate_, pivot):
    """g_w of Eq. (12) (N m s): the roll torque per unit pivot rate,

        g_w = -I_z cos(phi_w) (omega_s - 0.5 phi_b' sin(phi_w)
              - 0.5 psi' cos(phi_b) cos(phi_w)),

    with the printed "phi b" read as the roll rate (READING-NOTES).
    """
    return (
        -p.I_z
        * np.cos(pivot)
        * (p.omega_s - 0.5 * roll_rate * np.sin(pivot) - 0.5 * yaw_rate_ * np.cos(roll) * np.cos(pivot))
    )


def gyro_torque(p: BikebotParams, roll, roll_rate, yaw_rate_, pivot, pivot_rate):
    """Gyroscopic roll torque tau_g of Eq. (11) (N m), with the project's
    convention (READING-NOTES): tau_g = g_w (phi_w' + psi' sin(phi_b)).

    The yaw rate enters through its component psi' sin(phi_b) along the
    body's lateral axis, the pivot axis.
    """
    g_w = gyro_gain(p, roll, roll_rate, yaw_rate_, pivot)
    return g_w * (pivot_rate + yaw_rate_ * np.sin(roll))


def gyro_torque_capacity(p: BikebotParams):
    """Largest gyro roll torque I_z omega_s u_w^max of Sec. 3.4 (N m)."""
    return p.I_z * p.omega_s * p.u_w_max


def gravity_torque(p: BikebotParams, roll):
    """Toppling torque of gravity m_b g h_b sin(phi_b) (N m)."""
    return p.m_b * p.g * p.h_b * np.sin(roll)


def trail_torque(p: BikebotParams, steer, roll):
    """Roll torque from the steering trail, m_b g l_t l_b tan(phi) cos(phi_b)
    / l (N m), the last term of f in Eq. (12). Steering right moves the front
    contact left of the frame, so gravity tips the bike right."""
    return p.m_b * p.g * p.l_t * p.l_b * np.tan(steer) * np.cos(roll) / p.l


def _rigid_roll_torque(p: BikebotParams, speed, steer, roll):
    """The terms of f in Eq. (12) that do not involve the flywheel (N m):
    centripetal, yaw-rate centrifugal, gravity and trail."""
    c, s = np.cos(roll), np.sin(roll)
    w = yaw_rate(p, speed, steer, roll)
    return (
        -p.m_b * p.h_b * c * speed * w
        + p.m_b * p.h_b**2 * c * s * w**2
        + gravity_torque(p, roll)
        + trail_torque(p, steer, roll)
    )


def roll_drift(p: BikebotParams, speed, steer, roll, roll_rate, pivot):
    """f of Eq. (12) (N m): the roll torque at zero yaw acceleration and zero
    pivot rate,

        f = -m_b h_b cos(phi_b) v psi' + m_b h_b^2 cos(phi_b) sin(phi_b) psi'^2
            + m_b g h_b sin(phi_b) + g_w psi' sin(phi_b)
            + m_b g l_t l_b tan(phi) cos(phi_b) / l,

    with psi' from Eq. (1). The gyro part g_w psi' sin(phi_b) is
    :func:`gyro_torque` at zero pivot rate (the project's convention,
    READING-NOTES).
    """
    w = yaw_rate(p, speed, steer, roll)
    return _rigid_roll_torque(p, speed, steer, roll) + gyro_torque(p, roll, roll_rate, w, pivot, 0 * roll)


def steering_torque(p: BikebotParams, speed, steer, roll):
    """Steering-induced balance torque tau_s of Sec. 3.4 (N m), a righting
    torque: unlike the other torques here, tau_s > 0 pushes toward -roll.

    It is the steering terms of f (centripetal and trail) with the sign
    flipped, as the paper defines it, so that steering to +phi rights a bike
    leaning to +roll when tau_s > 0:

        tau_s = m_b h_b cos(phi_b) v psi' - m_b g l_t l_b tan(phi) cos(phi_b) / l
              = m_b tan(phi) / l * (h_b cos(eps) v^2 - g l_t l_b cos(phi_b)).

    The paper's printed form drops l_t from the trail term, which leaves it in
    N, not N m; it is kept here (READING-NOTES). Below
    v = sqrt(g l_t l_b / (h_b cos eps)) (about 0.51 m/s for Table 1) the trail
    wins and tau_s changes sign.
    """
    c = np.cos(roll)
    w = yaw_rate(p, speed, steer, roll)
    return p.m_b * p.h_b * c * speed * w - trail_torque(p, steer, roll)


def roll_torque(
    p: BikebotParams,
    speed,
    accel,
    steer,
    steer_rate,
    roll,
    roll_rate,
    pivot,
    pivot_rate,
    disturbance_torque=None,
):
    """Right-hand side of Eq. (12) (N m): f + g_psi u_psi + g_w u_w, written
    as the rigid terms + g_psi u_psi + the gyro torque of Eq. (11), which
    holds both g_w psi' sin(phi_b) and g_w u_w; plus ``disturbance_torque``
    (N m about the body's x axis, > 0 toward +roll: a lateral gust; None,
    the paper's model, adds nothing)."""
    w = yaw_rate(p, speed, steer, roll)
    u_psi = yaw_accel(p, speed, accel, steer, steer_rate, roll, roll_rate)
    torque = (
        _rigid_roll_torque(p, speed, steer, roll)
        + yaw_accel_gain(p, roll) * u_psi
        + gyro_torque(p, roll, roll_rate, w, pivot, pivot_rate)
    )
    return torque if disturbance_torque is None else torque + disturbance_torque


def roll_accel(
    p: BikebotParams,
    speed,
    accel,
    steer,
    steer_rate,
    roll,
    roll_rate,
    pivot,
    pivot_rate,
    disturbance_torque=None,
):
    """Roll acceleration phi_b'' of Eq. (12) (rad/s^2):

        phi_b'' = (f + g_psi u_psi + g_w u_w + tau_d) / J_t,

    with u_psi = psi'' from :func:`yaw_accel`, u_w the pivot rate and tau_d
    the ``disturbance_torque`` (N m; None in the paper's model).
    """
    torque = roll_torque(
        p, speed, accel, steer, steer_rate, roll, roll_rate, pivot, pivot_rate, disturbance_torque
    )
    return torque / roll_inertia(p, pivot)


class _Spinning:
    """Parameters ``p`` with the flywheel spinning at ``omega_s`` (rad/s; a
    float, batch, AutoDiffXd or Expression) instead of ``p.omega_s``: every
    other field is read from ``p``. A view, not a copy, so it works on
    BikebotParams and on the compiler's traced parameters alike."""

    def __init__(self, p, omega_s):
        self._p, self.omega_s = p, omega_s

    def __getattr__(self, name):
        return getattr(self._p, name)


#: Entries of the plant's disturbance input, in order, with units.
DISTURBANCE_NAMES = ("roll_torque", "spin")
DISTURBANCE_UNITS = ("N m", "rad/s")


# ---------------------------------------------------------------------------
# Mechanical stops and the full plant vector field
# ---------------------------------------------------------------------------


def stopped_rate(angle, rate, limit):
    """The rate an angle actually moves at against mechanical stops at
    +-``limit``: a rate that would drive the angle further past a stop is cut
    to zero; a rate back inside passes."""
    zero = 0 * rate
    outward_pos = where(rate > 0, zero, rate)  # at +limit only negative rates pass
    outward_neg = where(rate < 0, zero, rate)  # at -limit only positive rates pass
    return where(angle >= limit, outward_pos, where(angle <= -limit, outward_neg, rate))


def at_stop(angle, limit):
    """1.0 where ``angle`` is at or beyond a stop at +-limit, else 0.0."""
    return where(angle >= limit, 1.0, where(angle <= -limit, 1.0, 0.0))


def plant_dynamics(p: BikebotParams, state, actuation, disturbance=None):
    """Time derivative of the BikebotPlant state.

    Args:
        p: parameters.
        state: array whose first axis is (x, y, yaw, speed, accel, steer,
            roll, roll_rate, pivot) in (m, m, rad, m/s, m/s^2, rad, rad,
            rad/s, rad); further axes are batch axes.
        actuation: first axis (jerk, steer_rate, pivot_rate) in (m/s^3,
            rad/s, rad/s), broadcastable against ``state[0]``.
        disturbance: None (the paper's plant), or first axis
            :data:`DISTURBANCE_NAMES`: an external roll torque (N m, > 0
            toward +roll, added to Eq. 12) and the flywheel's actual spin
            rate (rad/s, in place of ``p.omega_s`` in Eq. 11: a flywheel
            spinning down).

    Returns:
        Array of the state's shape: [v cos psi, v sin psi, psi' (Eq. 1), v',
        u_r, phi' (stopped), phi_b', phi_b'' (Eq. 12), phi_w' (stopped)].
        Steering and pivot rates are cut at their stops, ``steer_max`` and
        ``phi_w_max``, before they enter Eq. (12).
    """
    _, _, yaw, speed, accel, steer, roll, roll_rate, pivot = (state[i] for i in range(9))
    jerk, steer_rate, pivot_rate = (actuation[i] for i in range(3))
    steer_rate = stopped_rate(steer, steer_rate, p.steer_max)
    pivot_rate = stopped_rate(pivot, pivot_rate, p.phi_w_max)
    v = rear_contact_velocity(speed, yaw)
    tau_d = None
    if disturbance is not None:
        tau_d, p = disturbance[0], _Spinning(p, disturbance[1])
    return stack(
        [
            v[0],
            v[1],
            yaw_rate(p, speed, steer, roll),
            accel,
            jerk + 0 * speed,
            steer_rate + 0 * speed,
            roll_rate,
            roll_accel(p, speed, accel, steer, steer_rate, roll, roll_rate, pivot, pivot_rate, tau_d),
            pivot_rate + 0 * speed,
        ]
    )


# Names of the signals that :func:`signals` returns, in order.
SIGNAL_NAMES = (
    "yaw_rate",
    "yaw_accel",
    "roll_accel",
    "gyro_torque",
    "steering_torque",
    "gravity_torque",
    "steer_rate_applied",
    "pivot_rate_applied",
    "steer_at_stop",
    "pivot_at_stop",
    "steer_rate_over_limit",
    "pivot_rate_over_limit",
)


def signals(p: BikebotParams, state, actuation) -> dict:
    """Derived signals of a state and actuation, for logs and plots.

    Returns a dict keyed by :data:`SIGNAL_NAMES`: yaw_rate (rad/s),
    yaw_accel (rad/s^2), roll_accel (rad/s^2), gyro_torque (N m, Eq. 11),
    steering_torque (N m, tau_s of Sec. 3.4), gravity_torque (N m), the
    steering and pivot rates after the stops (rad/s), the stop flags (1.0 at
    a stop) and rate-limit flags (1.0 when the commanded rate is at or beyond
    steer_rate_max or u_w_max). Works on logged arrays (first axis = component, second =
    time) as on single samples.
    """
    _, _, _, speed, accel, steer, roll, roll_rate, pivot = (state[i] for i in range(9))
    steer_rate = stopped_rate(steer, actuation[1], p.steer_max)
    pivot_rate = stopped_rate(pivot, actuation[2], p.phi_w_max)
    w = yaw_rate(p, speed, steer, roll)
    return {
        "yaw_rate": w,
        "yaw_accel": yaw_accel(p, speed, accel, steer, steer_rate, roll, roll_rate),
        "roll_accel": roll_accel(p, speed, accel, steer, steer_rate, roll, roll_rate, pivot, pivot_rate),
        "gyro_torque": gyro_torque(p, roll, roll_rate, w, pivot, pivot_rate),
        "steering_torque": steering_torque(p, speed, steer, roll),
        "gravity_torque": gravity_torque(p, roll),
        "steer_rate_applied": steer_rate,
        "pivot_rate_applied": pivot_rate,
        "steer_at_stop": at_stop(steer, p.steer_max),
        "pivot_at_stop": at_stop(pivot, p.phi_w_max),
        # The plant applies rates as commanded (inside the stops); these flags
        # say when a command broke the actuator's rate limit.
        "steer_rate_over_limit": at_stop(actuation[1], p.steer_rate_max),
        "pivot_rate_over_limit": at_stop(actuation[2], p.u_w_max),
    }

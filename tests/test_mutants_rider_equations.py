"""The bikebot-rider closed forms of rider/equations.py (Eqs. 3-4) against
an independent computation, fast (no sympy): the rider model of
rider/derivation.py written out here with numpy, the two point masses' and
the bike's positions in frame N, their accelerations by finite differences
in time along a prescribed motion and the partial derivatives dr/dq by
finite differences in q. Lagrange's equations in d'Alembert's form,

    sum_i m_i a_i . dr_i/dq_j + J_b phi_b'' delta_j0 + dV/dq_j = Q_j,

then give the residual that M q'' - B u - drift must equal, term by term
(M from unit q'', B from unit u, the drift at zero q'' and u) and at speed
in a turn, where the B column and the v psi' and psi'^2 terms act. Also
check_rider's limits and messages. For mutation testing of the module
(tools/mutation.py); the slow sympy comparison stays in
test_rider_equations.py."""

from __future__ import annotations

import numpy as np
import pytest

from bikebot_drake.params import BikebotParams
from bikebot_drake.rider import equations as req

#: Without the flywheel: the derivation has none (BikebotPlant's gyro is
#: checked in row 1 by test_rider_equations.py's m_h -> 0 test).
P = BikebotParams().replace(I_z=0.0)
SCALE = P.m_b * P.g * P.h_b  # N m
H_T = 1e-3  # s, time step of the 5-point second difference (q'' reaches tens of rad/s^2)
H_Q = 1e-5  # rad, step of the central first difference


def _rz(x):
    return np.array([[np.cos(x), -np.sin(x), 0.0], [np.sin(x), np.cos(x), 0.0], [0.0, 0.0, 1.0]])


def _rx(x):
    return np.array([[1.0, 0.0, 0.0], [0.0, np.cos(x), -np.sin(x)], [0.0, np.sin(x), np.cos(x)]])


def _points(p, origin, yaw, qb, qh):
    """G and H in frame N (Z down, m): the bike's centre of mass and the trunk."""
    R = _rz(yaw) @ _rx(qb)
    rG = origin + R @ np.array([p.l_b, 0.0, -p.h_b])
    rH = origin + R @ (np.array([p.l_s, 0.0, -p.h_s]) + _rx(qh) @ np.array([0.0, 0.0, -p.h_h]))
    return rG, rH


def _potential(p, steer, qb, qh):
    rG, rH = _points(p, np.zeros(3), 0.0, qb, qh)
    trail = -(p.m_b * p.l_b + p.m_h * p.l_s) * p.g * p.l_t * np.tan(steer) / p.l * np.sin(qb)
    return -p.m_b * p.g * rG[2] - p.m_h * p.g * rH[2] + trail


def _residual(p, q, qd, qdd, v, a, w, dw, steer, yaw=0.3):
    """The two Lagrange residuals d/dt dL/dq' - dL/dq (N m) of the rider model."""

    def at(t):
        # a motion with the given q, q', q'', speed v, v' = a, yaw rate w and psi'' = dw at t = 0
        qb = q[0] + qd[0] * t + qdd[0] * t**2 / 2
        qh = q[1] + qd[1] * t + qdd[1] * t**2 / 2
        psi = yaw + w * t + dw * t**2 / 2
        acc = np.array([a * np.cos(yaw) - v * w * np.sin(yaw), a * np.sin(yaw) + v * w * np.cos(yaw), 0.0])
        origin = np.array([np.cos(yaw), np.sin(yaw), 0.0]) * v * t + acc * t**2 / 2
        return _points(p, origin, psi, qb, qh)

    h = H_T
    samples = [np.array(at(k * h)) for k in (-2, -1, 0, 1, 2)]
    accel = (-samples[0] + 16 * samples[1] - 30 * samples[2] + 16 * samples[3] - samples[4]) / (12 * h**2)
    out = []
    for j in range(2):
        e = np.zeros(2)
        e[j] = H_Q
        plus = np.array(_points(p, np.zeros(3), yaw, *(q + e)))
        minus = np.array(_points(p, np.zeros(3), yaw, *(q - e)))
        dr = (plus - minus) / (2 * H_Q)
        dV = (_potential(p, steer, *(q + e)) - _potential(p, steer, *(q - e))) / (2 * H_Q)
        r = p.m_b * accel[0] @ dr[0] + p.m_h * accel[1] @ dr[1] + dV
        out.append(r + (p.J_b * qdd[0] if j == 0 else 0.0))
    return np.array(out)


def _yaw_rate(p, speed, steer, roll):
    # Eq. (1), written out: v tan(phi) cos(eps) / (l cos(phi_b))
    return speed * np.tan(steer) * np.cos(p.eps) / (p.l * np.cos(roll))


def _sample(seed):
    rng = np.random.default_rng(seed)
    return dict(
        speed=rng.uniform(1.0, 4.0) * rng.choice([-1, 1]),
        steer=rng.uniform(-0.5, 0.5),
        roll=rng.uniform(-0.6, 0.6),
        trunk=rng.uniform(-0.6, 0.6),
        roll_rate=rng.uniform(-1.5, 1.5),
        trunk_rate=rng.uniform(-1.5, 1.5),
        pivot=rng.uniform(-1.2, 1.2),
    )


def test_the_numpy_lagrangian_is_the_inverted_pendulum_when_everything_else_is_still():
    # A check of the reference itself: the bike alone (m_h ~ 0) at rest, rolled by
    # phi_b, feels the gravity torque m_b g h_b sin(phi_b) and nothing else.
    p = P.replace(m_h=0.0)
    r = _residual(p, np.array([0.4, 0.0]), np.zeros(2), np.zeros(2), 0.0, 0.0, 0.0, 0.0, 0.0)
    assert r[0] == pytest.approx(-p.m_b * p.g * p.h_b * np.sin(0.4), rel=1e-9)
    assert r[1] == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("seed", range(6))
def test_mass_matrix_input_matrix_and_drift_are_the_lagrangian(seed):
    s = _sample(seed)
    q, qd = np.array([s["roll"], s["trunk"]]), np.array([s["roll_rate"], s["trunk_rate"]])
    w = _yaw_rate(P, s["speed"], s["steer"], s["roll"])
    zero = np.zeros(2)

    def res(qdd=zero, a=0.0, dw=0.0):
        return _residual(P, q, qd, qdd, s["speed"], a, w, dw, s["steer"])

    atol = 1e-7 * SCALE
    base = res()
    D = req.drift(
        P, s["speed"], s["steer"], s["roll"], s["trunk"], s["roll_rate"], s["trunk_rate"], s["pivot"]
    )
    np.testing.assert_allclose(D, -base, rtol=0, atol=atol)
    M = req.mass_matrix(P, s["roll"], s["trunk"], s["pivot"])
    for j in range(2):
        e = np.zeros(2)
        e[j] = 1.0
        np.testing.assert_allclose(M[:, j], res(qdd=e) - base, rtol=0, atol=atol)
    B = req.input_matrix(P, s["roll"], s["trunk"])
    np.testing.assert_allclose(B[:, 0], -(res(a=1.0) - base), rtol=0, atol=atol)
    np.testing.assert_allclose(B[:, 1], -(res(dw=1.0) - base), rtol=0, atol=atol)
    # the terms at speed are not small against the tolerance: the test can see them
    turning = _residual(P, q, qd, zero, s["speed"], 0.0, w, 0.0, s["steer"]) - _residual(
        P, q, qd, zero, 0.0, 0.0, 0.0, 0.0, s["steer"]
    )
    assert np.all(np.abs(turning) > 1e3 * atol) or abs(w) < 0.2


def test_drift_parts_one_at_a_time():
    # Each kind of term alone against the reference: gravity only (at rest, trunk
    # upright relative to the bike and bent), rates only (q' at zero speed), speed
    # only (no steer, so no yaw: the speed then makes no roll torque), and the trail.
    cases = [
        dict(speed=0.0, steer=0.0, roll=0.3, trunk=0.0, roll_rate=0.0, trunk_rate=0.0),
        dict(speed=0.0, steer=0.0, roll=-0.2, trunk=0.5, roll_rate=0.0, trunk_rate=0.0),
        dict(speed=0.0, steer=0.0, roll=0.2, trunk=-0.4, roll_rate=1.3, trunk_rate=0.0),
        dict(speed=0.0, steer=0.0, roll=0.1, trunk=0.7, roll_rate=0.0, trunk_rate=-1.1),
        dict(speed=3.0, steer=0.0, roll=0.25, trunk=-0.3, roll_rate=0.0, trunk_rate=0.0),
        dict(speed=0.0, steer=0.4, roll=0.25, trunk=-0.3, roll_rate=0.0, trunk_rate=0.0),
        dict(speed=2.5, steer=-0.3, roll=-0.35, trunk=0.45, roll_rate=0.0, trunk_rate=0.0),
    ]
    for s in cases:
        q, qd = np.array([s["roll"], s["trunk"]]), np.array([s["roll_rate"], s["trunk_rate"]])
        w = _yaw_rate(P, s["speed"], s["steer"], s["roll"])
        ref = -_residual(P, q, qd, np.zeros(2), s["speed"], 0.0, w, 0.0, s["steer"])
        D = req.drift(P, s["speed"], s["steer"], s["roll"], s["trunk"], s["roll_rate"], s["trunk_rate"], 0.0)
        np.testing.assert_allclose(D, ref, rtol=0, atol=1e-7 * SCALE, err_msg=str(s))


@pytest.mark.parametrize("seed", range(4))
def test_roll_accels_solve_the_lagrangian_at_the_commanded_yaw_acceleration(seed):
    # The whole chain (generalized_torque, solve2, roll_accels, plant_dynamics):
    # the q'' it returns, with psi'' the time derivative of Eq. (1) along the motion
    # (here by a finite difference), makes the Lagrange residual the trunk torque.
    rng = np.random.default_rng(50 + seed)
    s = _sample(100 + seed)
    x = np.zeros(11)
    x[2], x[3], x[4] = rng.uniform(-3, 3), s["speed"], rng.uniform(-1.0, 1.0)
    x[5], x[6], x[7], x[8], x[9], x[10] = (
        s[k] for k in ("steer", "roll", "roll_rate", "pivot", "trunk", "trunk_rate")
    )
    u = np.array([rng.uniform(-1, 1), rng.uniform(-1.5, 1.5), rng.uniform(-2, 2)])
    tau = rng.uniform(-30, 30)
    qdd = req.roll_accels(P, x, u, tau)
    h = 1e-5

    def w_at(t):
        return _yaw_rate(P, x[3] + x[4] * t, x[5] + u[1] * t, x[6] + x[7] * t)

    dw = (w_at(h) - w_at(-h)) / (2 * h)
    q, qd = np.array([x[6], x[9]]), np.array([x[7], x[10]])
    r = _residual(P, q, qd, qdd, x[3], x[4], w_at(0.0), dw, x[5], yaw=x[2])
    np.testing.assert_allclose(r, [0.0, tau], rtol=0, atol=1e-6 * SCALE)
    xdot = req.plant_dynamics(P, x, u, tau)
    np.testing.assert_allclose(xdot[[7, 9, 10]], [qdd[0], x[10], qdd[1]], rtol=1e-14)


def test_the_energy_is_the_reference_kinetic_plus_potential():
    rng = np.random.default_rng(7)
    for _ in range(4):
        s = _sample(int(rng.integers(1000)))
        x = np.zeros(11)
        x[5], x[6], x[7], x[8], x[9], x[10] = (
            s[k] for k in ("steer", "roll", "roll_rate", "pivot", "trunk", "trunk_rate")
        )
        h = 1e-6
        q, qd = np.array([x[6], x[9]]), np.array([x[7], x[10]])
        plus = np.array(_points(P, np.zeros(3), 0.0, *(q + h * qd)))
        minus = np.array(_points(P, np.zeros(3), 0.0, *(q - h * qd)))
        vel = (plus - minus) / (2 * h)
        T = 0.5 * (P.m_b * vel[0] @ vel[0] + P.m_h * vel[1] @ vel[1] + P.J_b * qd[0] ** 2)
        E = T + _potential(P, x[5], *q)
        assert req.energy(P, x) == pytest.approx(E, rel=1e-8)


def test_mass_matrix_is_positive_definite_also_where_the_coupling_vanishes():
    # M is a kinetic-energy matrix: symmetric and positive definite at every
    # configuration, including the trunk angle cos(phi_h) = -h_h / h_s where the
    # coupling M12 is exactly 0.0 in floating point (M is then diagonal, M22 the
    # trunk alone about the seat, m_h h_h^2: it must stay finite there).
    special = np.arccos(-P.h_h / P.h_s)
    trunks = np.concatenate([[special, -special], np.linspace(-np.pi, np.pi, 9)])
    M = req.mass_matrix(P, 0.2 + 0 * trunks, trunks, 0.3 + 0 * trunks)
    for k in range(trunks.size):
        Mk = M[:, :, k]
        assert np.all(np.isfinite(Mk)) and Mk[0, 1] == Mk[1, 0]
        assert np.all(np.linalg.eigvalsh(Mk) > 0)
    assert M[0, 1, 0] == 0.0 and M[1, 1, 0] == pytest.approx(P.m_h * P.h_h**2, rel=1e-15)


def test_solve2_inverts_a_stack_of_matrices():
    rng = np.random.default_rng(3)
    A = rng.uniform(-2, 2, (2, 2, 5)) + 3 * np.eye(2)[:, :, None]
    b = rng.uniform(-1, 1, (2, 5))
    x = req.solve2(A, b)
    for k in range(5):
        np.testing.assert_allclose(x[:, k], np.linalg.solve(A[:, :, k], b[:, k]), rtol=1e-12)


@pytest.mark.parametrize(
    "change",
    [
        {"m_h": 0.5},
        {"m_h": req.M_H_MAX},
        {"h_h": req.H_H_MAX},
        {"h_s": 2.0},
    ],
)
def test_the_limits_themselves_are_accepted(change):
    req.check_rider(BikebotParams().replace(**change))


@pytest.mark.parametrize(
    "change, message",
    [
        (
            {"m_h": 150.5},
            "BikebotParams.m_h = 150.5 kg: the rider model needs 0 < m_h <= 150 kg "
            "(a heavier trunk is not a human rider; m_h = 0 is the riderless BikebotPlant)",
        ),
        (
            {"m_h": 0.0},
            "BikebotParams.m_h = 0.0 kg: the rider model needs 0 < m_h <= 150 kg "
            "(a heavier trunk is not a human rider; m_h = 0 is the riderless BikebotPlant)",
        ),
        ({"h_h": 1.01}, "BikebotParams.h_h = 1.01 m: the trunk rod must be <= 1 m"),
        ({"h_s": 2.01}, "BikebotParams.h_s = 2.01 m: the seat must be <= 2 m above the ground"),
    ],
)
def test_past_a_limit_the_refusal_is_one_line_naming_it(change, message):
    with pytest.raises(ValueError) as info:
        req.check_rider(BikebotParams().replace(**change))
    assert str(info.value) == message

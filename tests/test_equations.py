"""The single-source equations: four scalar types, and checks against
independent derivations (chain rule by finite differences, closed forms)."""

import math

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd
from pydrake.symbolic import Expression, Variable

from bikebot_drake.params import BikebotParams
from bikebot_drake.plant import equations as eq

P = BikebotParams()
RNG = np.random.default_rng(7)

# (name, function of positional args only, arity)
FUNCTIONS = [
    ("yaw_rate", lambda *a: eq.yaw_rate(P, *a), 3),
    ("yaw_accel", lambda *a: eq.yaw_accel(P, *a), 6),
    ("steer_for_yaw_rate", lambda v, w, r: eq.steer_for_yaw_rate(P, v + 2.0, w, r), 3),
    ("rear_contact_velocity", eq.rear_contact_velocity, 2),
    ("rear_contact_acceleration", eq.rear_contact_acceleration, 4),
    ("R_psi", eq.R_psi, 2),
    ("Psi", eq.Psi, 4),
    ("rear_contact_jerk", eq.rear_contact_jerk, 6),
    ("roll_inertia", lambda *a: eq.roll_inertia(P, *a), 1),
    ("yaw_accel_gain", lambda *a: eq.yaw_accel_gain(P, *a), 1),
    ("gyro_gain", lambda *a: eq.gyro_gain(P, *a), 4),
    ("gyro_torque", lambda *a: eq.gyro_torque(P, *a), 5),
    ("gravity_torque", lambda *a: eq.gravity_torque(P, *a), 1),
    ("trail_torque", lambda *a: eq.trail_torque(P, *a), 2),
    ("roll_drift", lambda *a: eq.roll_drift(P, *a), 5),
    ("steering_torque", lambda *a: eq.steering_torque(P, *a), 3),
    ("roll_accel", lambda *a: eq.roll_accel(P, *a), 8),
    ("stopped_rate", lambda a, r: eq.stopped_rate(3 * a, r, 0.7), 2),
    ("plant_dynamics", lambda *a: eq.plant_dynamics(P, np.array(a[:9]), np.array(a[9:])), 12),
]


def _args(n, size=None):
    return RNG.uniform(-0.6, 0.6, (n,) if size is None else (n, size))


def _flat(y):
    return np.asarray(y, dtype=object).ravel()


@pytest.mark.parametrize("name,f,n", FUNCTIONS, ids=[f[0] for f in FUNCTIONS])
def test_batched_equals_one_sample_at_a_time(name, f, n):
    X = _args(n, 6)
    Y = np.asarray(f(*X), dtype=float)
    assert Y.shape[-1] == 6
    for j in range(6):
        np.testing.assert_allclose(Y[..., j], np.asarray(f(*X[:, j]), dtype=float), rtol=1e-13, atol=1e-13)


@pytest.mark.parametrize("name,f,n", FUNCTIONS, ids=[f[0] for f in FUNCTIONS])
def test_autodiff_derivatives_equal_finite_differences(name, f, n):
    x = _args(n)
    ad = [AutoDiffXd(x[i], np.eye(n)[i]) for i in range(n)]
    y_ad = _flat(f(*ad))
    value = np.array([y.value() for y in y_ad])
    grad = np.array([y.derivatives() if y.derivatives().size else np.zeros(n) for y in y_ad])
    np.testing.assert_allclose(value, np.asarray(f(*x), dtype=float).ravel(), rtol=1e-14, atol=1e-14)
    h = 1e-6
    fd = np.column_stack(
        [
            (np.asarray(f(*(x + h * e)), float) - np.asarray(f(*(x - h * e)), float)).ravel() / (2 * h)
            for e in np.eye(n)
        ]
    )
    np.testing.assert_allclose(grad, fd, rtol=1e-6, atol=1e-6)


# numpy reports a stale floating-point "invalid" flag after object-dtype
# ufuncs over symbolic if_then_else nodes; the values are checked below.
@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")
@pytest.mark.parametrize("name,f,n", FUNCTIONS, ids=[f[0] for f in FUNCTIONS])
def test_symbolic_expression_evaluates_to_the_float_result(name, f, n):
    x = _args(n)
    v = [Variable(f"a{i}") for i in range(n)]
    y_sym = _flat(f(*[Expression(vi) for vi in v]))
    env = dict(zip(v, x, strict=True))
    y = np.array([(e if isinstance(e, Expression) else Expression(e)).Evaluate(env) for e in y_sym])
    np.testing.assert_allclose(y, np.asarray(f(*x), dtype=float).ravel(), rtol=1e-13, atol=1e-13)


def test_yaw_accel_is_the_time_derivative_of_eq_1():
    # Independent check: chain rule by central differences along a straight-line motion in state space.
    for _ in range(20):
        v, a, phi, dphi, roll, droll = RNG.uniform(-0.8, 0.8, 6) + np.array([1.5, 0, 0, 0, 0, 0])
        h = 1e-6

        def w(s):
            return eq.yaw_rate(P, v + a * s, phi + dphi * s, roll + droll * s)

        fd = (w(h) - w(-h)) / (2 * h)
        assert math.isclose(eq.yaw_accel(P, v, a, phi, dphi, roll, droll), fd, rel_tol=1e-7, abs_tol=1e-9)


def test_yaw_rate_is_zero_at_standstill_whatever_the_steering():
    steer = np.linspace(-np.pi / 2, np.pi / 2, 41)
    assert np.all(eq.yaw_rate(P, 0.0, steer, 0.3) == 0.0)


def test_steer_for_yaw_rate_inverts_eq_1():
    v, roll = 2.0, 0.2
    steer = RNG.uniform(-0.6, 0.6, 10)
    np.testing.assert_allclose(eq.steer_for_yaw_rate(P, v, eq.yaw_rate(P, v, steer, roll), roll), steer)


def test_eq_2_is_the_third_derivative_of_planar_motion():
    # Differentiate X'' = v' c - v psi' s symbolically (by FD) along v(t), psi(t).
    for _ in range(10):
        v, a, j, yaw, w, dw = RNG.uniform(-1, 1, 6) + np.array([2, 0, 0, 0, 0, 0])
        h = 1e-5

        def acc(s):
            return eq.rear_contact_acceleration(
                v + a * s + 0.5 * j * s**2, a + j * s, yaw + w * s + 0.5 * dw * s**2, w + dw * s
            )

        fd = (acc(h) - acc(-h)) / (2 * h)
        np.testing.assert_allclose(eq.rear_contact_jerk(v, a, yaw, w, j, dw), fd, rtol=1e-7, atol=1e-8)


def test_kinematics_from_flat_inverts_the_planar_velocity_and_acceleration():
    v, a, yaw, w = RNG.uniform(0.3, 3, 8), RNG.uniform(-1, 1, 8), RNG.uniform(-3, 3, 8), RNG.uniform(-1, 1, 8)
    back = eq.kinematics_from_flat(
        eq.rear_contact_velocity(v, yaw), eq.rear_contact_acceleration(v, a, yaw, w)
    )
    for got, want in zip(back, (v, a, yaw, w), strict=True):
        np.testing.assert_allclose(got, want, atol=1e-12)


def test_det_R_psi_is_the_speed():
    v, yaw = RNG.uniform(0, 3, 5), RNG.uniform(-3, 3, 5)
    R = eq.R_psi(v, yaw)
    np.testing.assert_allclose(R[0, 0] * R[1, 1] - R[0, 1] * R[1, 0], v)


def test_gyro_torque_small_rate_limit_is_minus_momentum_times_pivot_rate():
    # Sec. 3.4: tau_g ~ -I_z omega_s u_g, u_g = cos(phi_w) u_w, when body rates vanish.
    for pivot in (0.0, 0.4, -1.0):
        tau = eq.gyro_torque(P, 0.1, 0.0, 0.0, pivot, 2.0)
        assert math.isclose(tau, -P.I_z * P.omega_s * math.cos(pivot) * 2.0, rel_tol=1e-14)
    assert math.isclose(eq.gyro_torque_capacity(P), 0.036 * 1500 * 2 * math.pi / 60 * 6.0)


def test_steering_torque_closed_form_and_sign_change_speed():
    # tau_s = m_b tan(phi) / l * (h_b cos(eps) v^2 - g l_t l_b cos(phi_b))  (Sec. 3.4 with l_t kept)
    v, phi, roll = RNG.uniform(0, 3, 8), RNG.uniform(-0.5, 0.5, 8), RNG.uniform(-0.3, 0.3, 8)
    closed = P.m_b * np.tan(phi) / P.l * (P.h_b * np.cos(P.eps) * v**2 - P.g * P.l_t * P.l_b * np.cos(roll))
    np.testing.assert_allclose(eq.steering_torque(P, v, phi, roll), closed, rtol=1e-12)
    v0 = math.sqrt(P.g * P.l_t * P.l_b / (P.h_b * math.cos(P.eps)))
    assert eq.steering_torque(P, 0.99 * v0, 0.2, 0.0) < 0 < eq.steering_torque(P, 1.01 * v0, 0.2, 0.0)


@pytest.mark.parametrize(
    "angle,rate,expected",
    [
        (0.0, 2.0, 2.0),
        (0.7, 2.0, 0.0),
        (0.8, 2.0, 0.0),
        (0.7, -2.0, -2.0),
        (-0.7, -2.0, 0.0),
        (-0.7, 2.0, 2.0),
        (0.69, 2.0, 2.0),
    ],
)
def test_stopped_rate(angle, rate, expected):
    assert eq.stopped_rate(angle, rate, 0.7) == expected


def test_signals_match_the_individual_equations():
    x = _args(9, 4)
    u = _args(3, 4)
    s = eq.signals(P, x, u)
    w = eq.yaw_rate(P, x[3], x[5], x[6])
    np.testing.assert_allclose(s["yaw_rate"], w)
    np.testing.assert_allclose(s["gyro_torque"], eq.gyro_torque(P, x[6], x[7], w, x[8], u[2]))
    np.testing.assert_allclose(s["roll_accel"], eq.plant_dynamics(P, x, u)[7])
    assert set(s) == set(eq.SIGNAL_NAMES)


def test_steer_rate_for_yaw_accel_inverts_the_yaw_acceleration():
    for _ in range(20):
        v, a, phi, roll, droll, dphi = RNG.uniform(-0.6, 0.6, 6) + np.array([1.5, 0, 0, 0, 0, 0])
        target = eq.yaw_accel(P, v, a, phi, dphi, roll, droll)
        assert eq.steer_rate_for_yaw_accel(P, v, a, phi, target, roll, droll) == pytest.approx(
            dphi, abs=1e-12
        )


def test_rate_limit_flags():
    x = np.zeros(9)
    s = eq.signals(P, x, np.array([0.0, P.steer_rate_max, -0.5 * P.u_w_max]))
    assert s["steer_rate_over_limit"] == 1.0 and s["pivot_rate_over_limit"] == 0.0

"""The EIC laws (controllers/eic_laws.py) piece by piece, without a
simulation, against their docstrings, the paper's equations typed in here,
the plant and a bracketing solve: the gains and their checks, the external
law of Eqs. (6)-(7), the typed errors, Newton's loop and the bracketing
fallback of Eq. (13), the jets along N_ext (Eq. 8), the internal law of
Eq. (14) and the conversion to the steering actuator (docs/testing.md,
mutation scores)."""

import math

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd, InitializeAutoDiff
from pydrake.symbolic import Variable
from scipy.linalg import expm
from test_independent_references import _bracketed_root, _eq13

from bikebot_drake._math import FLOAT_OPS
from bikebot_drake.controllers import eic_laws as el
from bikebot_drake.controllers.eic_laws import EicGains
from bikebot_drake.params import BikebotParams
from bikebot_drake.plant import equations as eq
from bikebot_drake.plant.bikebot import STATE_NAMES
from bikebot_drake.trajectories import Circle
from bikebot_drake.trajectories.source import REFERENCE_NAMES

P = BikebotParams()
G = EicGains()
TOL = el.BEM_RELATIVE_TOLERANCE * P.m_b * P.g * P.h_b

# x, y, yaw, speed, accel, steer, roll, roll_rate, pivot
STATE = np.array([0.3, -0.2, 0.4, 2.1, 0.3, 0.08, 0.05, -0.1, 0.2])


def _reference(t=1.3):
    return Circle(radius=6.0, speed=2.1).reference_vector(t)


# ------------------------------------------------------------------ gains


def test_gains_defaults_and_the_printed_set_are_the_documented_numbers():
    assert (G.a0, G.a1, G.b0, G.b1, G.b2) == (180.0, 25.0, 3.0, 6.0, 10.0)
    paper = EicGains.paper()
    assert (paper.a0, paper.a1, paper.b0, paper.b1, paper.b2) == (25.0, 180.0, 3.0, 6.0, 10.0)
    assert EicGains(**G.to_dict()) == G
    assert G.to_dict() == {"a0": 180.0, "a1": 25.0, "b0": 3.0, "b1": 6.0, "b2": 10.0}
    assert G.replace(b0=2.0) == EicGains(b0=2.0)


@pytest.mark.parametrize("name", ["a0", "a1", "b0", "b1", "b2"])
def test_gains_must_be_positive(name):
    with pytest.raises(ValueError, match=name):
        EicGains(**{name: 0.0})
    with pytest.raises(ValueError, match=name):
        G.replace(**{name: -1.0})


def test_gains_must_make_the_tracking_cubic_hurwitz():
    # b2 b1 = b0 puts two roots on the imaginary axis: not Hurwitz (strict).
    with pytest.raises(ValueError, match=r"not Hurwitz .*b2 b1 = 6, b0 = 6"):
        EicGains(b0=6.0, b1=3.0, b2=2.0)
    EicGains(b0=5.99, b1=3.0, b2=2.0)  # just inside


def test_poles_are_the_roots_of_the_two_error_polynomials():
    g = EicGains(a0=7.0, a1=3.0, b0=2.0, b1=5.0, b2=4.0)
    s = g.tracking_poles()
    assert len(s) == 3
    np.testing.assert_allclose(s**3 + 4.0 * s**2 + 5.0 * s + 2.0, 0, atol=1e-12)
    r = g.roll_poles()
    assert len(r) == 2
    np.testing.assert_allclose(r**2 + 3.0 * r + 7.0, 0, atol=1e-12)
    # Vieta: the sums and products of the roots
    assert np.sum(s).real == pytest.approx(-4.0)
    assert np.prod(s).real == pytest.approx(-2.0)
    assert np.prod(r).real == pytest.approx(7.0)


# --------------------------------------------------------- external law


def test_external_state_is_the_rear_contact_position_velocity_and_acceleration():
    x, y, yaw, v, a, steer, roll = STATE[:7]
    w = v * math.tan(steer) * math.cos(P.eps) / (P.l * math.cos(roll))  # Eq. (1)
    r = el.external_state(P, STATE)
    assert r.shape == (3, 2)
    np.testing.assert_allclose(r[0], [x, y])
    np.testing.assert_allclose(r[1], [v * math.cos(yaw), v * math.sin(yaw)])
    acc = [a * math.cos(yaw) - v * w * math.sin(yaw), a * math.sin(yaw) + v * w * math.cos(yaw)]
    np.testing.assert_allclose(r[2], acc)
    # a rider's longer state: only the first nine entries are read
    np.testing.assert_array_equal(el.external_state(P, np.concatenate([STATE, [9.0, 8.0]])), r)


def test_tracking_errors_subtract_the_reference_order_by_order():
    r = np.arange(6.0).reshape(3, 2)
    ref = np.arange(10.0) * 0.5 + 1.0
    e = el.tracking_errors(r, ref)
    np.testing.assert_allclose(e, r - ref[:6].reshape(3, 2))


def test_external_jerk_is_eq_6():
    g = EicGains(b0=2.0, b1=3.0, b2=7.0)
    e = np.array([[1.0, -1.0], [0.5, 2.0], [-0.25, 0.1]])
    rd3 = np.array([0.3, -0.4])
    expected = rd3 - 7.0 * e[2] - 3.0 * e[1] - 2.0 * e[0]
    np.testing.assert_allclose(el.external_jerk(g, e, rd3), expected)


def test_external_input_solves_eq_7_as_a_linear_system():
    rng = np.random.default_rng(3)
    for _ in range(5):
        v, a, yaw, w = rng.uniform(0.4, 4), rng.normal(), rng.uniform(-3, 3), rng.normal()
        u_N = rng.normal(0, 2, 2)
        R = np.array([[math.cos(yaw), -v * math.sin(yaw)], [math.sin(yaw), v * math.cos(yaw)]])
        Psi = np.array(
            [v * w * math.cos(yaw) + 2 * a * math.sin(yaw), v * w * math.sin(yaw) - 2 * a * math.cos(yaw)]
        )
        expected = np.linalg.solve(R, Psi * w + u_N)
        u_r, u_psi = el.external_input(v, a, yaw, w, u_N)
        np.testing.assert_allclose([u_r, u_psi], expected, rtol=1e-12, atol=1e-12)
        assert el.external_speed_input(v, a, yaw, w, u_N) == pytest.approx(expected[0], abs=1e-12)


def test_external_speed_input_is_finite_at_standstill():
    u_N = np.array([0.3, 0.4])
    # at v = 0 and yaw 0 the heading component of Psi psi' + u_N: -2 a sin... = u_N[0] + 2 a 0
    got = el.external_speed_input(0.0, 0.5, 0.0, 0.2, u_N)
    assert got == pytest.approx(0.3)


# ----------------------------------------------------------------- errors


def test_typed_errors_carry_their_values_and_the_time_in_the_message():
    e = el.BemInfeasibleError(2.0, 0.5, -3.25, time=1.2345)
    assert (e.speed, e.yaw_rate, e.yaw_accel, e.time) == (2.0, 0.5, -3.25, 1.2345)
    assert str(e) == (
        "t = 1.234 s: no balance equilibrium (Eq. 13) in (-90, 90) deg for speed 2.000 m/s, "
        "yaw rate 0.500 rad/s, u_psi^ext -3.250 rad/s^2"
    )
    assert isinstance(e, el.EicError) and isinstance(e, RuntimeError)
    low = el.LowSpeedError(0.25, 0.5)
    assert (low.speed, low.v_min, low.time) == (0.25, 0.5, None)
    assert str(low).startswith("speed 0.250 m/s is below the EIC minimum v_min = 0.500 m/s (")
    assert "gyrobalancer" in str(low)
    nf = el.NonFiniteInputError(("roll", "x_d"), time=0.5)
    assert nf.names == ["roll", "x_d"]
    assert str(nf) == "t = 0.500 s: non-finite controller input: roll, x_d"


# ----------------------------------------------------------- Eq. (13)


@pytest.mark.parametrize(
    "roll, v, w, u, pivot", [(0.1, 2.0, 0.4, 0.5, 0.2), (-0.3, 1.1, -0.8, -2.0, -0.9), (0.6, 3.5, 0.2, 0, 0)]
)
def test_bem_residual_is_eq_13_as_printed(roll, v, w, u, pivot):
    assert el.bem_residual(P, roll, v, w, u, pivot) == pytest.approx(
        _eq13(P, roll, v, w, u, pivot), rel=1e-12
    )


def test_value_takes_the_float_values_and_leaves_symbols_alone():
    ad = InitializeAutoDiff(np.array([1.5, -2.0])).ravel()
    got = el._value(ad)
    assert got.dtype == np.float64
    np.testing.assert_array_equal(got, [1.5, -2.0])
    assert el._value(np.array([3, 4])).dtype == np.float64
    assert el._value(AutoDiffXd(0.25)) == 0.25
    x = Variable("x")
    sym = el._value(np.array([x + 1.0]))
    assert sym.dtype == object and sym[0].EqualTo(x + 1.0)
    assert el._value(np.array(x * 2.0)[()] + 0).EqualTo(x * 2.0)


class _Recorder:
    """A residual that records where it is evaluated (the central points)."""

    def __init__(self, f):
        self.f, self.points = f, []

    def __call__(self, x, *args):
        self.points.append(x)
        return self.f(x)


@pytest.mark.parametrize("ops", [FLOAT_OPS, np], ids=["floats", "numpy"])
def test_newton_steps_are_limited_to_0_2_rad_and_stop_at_the_tolerance(ops):
    res = _Recorder(lambda x: 3.0 * (x - 0.5))
    x0 = 0.0 if ops is FLOAT_OPS else np.array(0.0)
    x, F = el._newton(res, x0, (), P, ops)
    assert float(x) == pytest.approx(0.5, abs=TOL / 3)
    assert abs(float(F)) < TOL
    centres = [float(p) for p in res.points[::3]]  # each step evaluates x, x + h, x - h
    np.testing.assert_allclose(centres, [0.0, 0.2, 0.4, 0.5], atol=1e-9)
    assert len(res.points) == 10  # three slopes, and the root evaluated once
    # from below the root the steps are limited the same way
    res = _Recorder(lambda x: 3.0 * (x + 0.5))
    el._newton(res, x0, (), P, ops)
    np.testing.assert_allclose([float(p) for p in res.points[::3]], [0.0, -0.2, -0.4, -0.5], atol=1e-9)


def test_newton_stops_strictly_below_the_tolerance():
    # |F| just below tol: done at once; |F| = tol exactly: one step more
    res = _Recorder(lambda x: 0.99 * TOL + (x - 0.25))
    el._newton(res, 0.25, (), P, FLOAT_OPS)
    assert len(res.points) == 1
    res = _Recorder(lambda x: TOL if x == 0.25 else 0.0)
    x, F = el._newton(res, 0.25, (), P, FLOAT_OPS)
    assert len(res.points) > 1
    # the tolerance scales with m_b g h_b
    q = P.replace(m_b=2 * P.m_b)
    res = _Recorder(lambda x: 1.5 * TOL + (x - 0.25))
    el._newton(res, 0.25, (), q, FLOAT_OPS)
    assert len(res.points) == 1


def test_newton_gives_up_after_30_steps_and_stays_inside_the_roll_limit():
    res = _Recorder(lambda x: x * x + 1.0)  # no root
    x, F = el._newton(res, 0.1, (), P, FLOAT_OPS)
    assert len(res.points) == 30 * 3 + 1
    assert F == pytest.approx(x * x + 1.0)
    # a flat residual (zero slope) steps by -F, limited; from outside the limit it starts at the limit
    res = _Recorder(lambda x: 1.0)
    el._newton(res, 3.0, (), P, FLOAT_OPS)
    lim = math.pi / 2 - 1e-6
    c = [p for p in res.points[::3]]
    assert c[0] == pytest.approx(lim, abs=1e-15)
    assert c[1] == pytest.approx(lim - 0.2, abs=1e-12)
    assert min(c) == pytest.approx(-lim, abs=1e-15)
    res = _Recorder(lambda x: -1.0)
    el._newton(res, -3.0, (), P, FLOAT_OPS)
    assert res.points[0] == pytest.approx(-lim, abs=1e-15) and max(res.points[::3]) == pytest.approx(lim)
    # the slope is a central difference with a small step (the root is within 1e-7 of any h used)
    res = _Recorder(lambda x: math.exp(x) - 2.0)
    x, _ = el._newton(res, 0.0, (), P, FLOAT_OPS)
    assert x == pytest.approx(math.log(2.0), abs=TOL)
    assert abs(res.points[1] - res.points[2]) == pytest.approx(2e-7, rel=1e-6)


def test_bracket_root_picks_the_root_nearest_the_guess():
    f = lambda x: math.sin(4 * x)  # noqa: E731  roots 0, +-pi/4 in (-pi/2, pi/2)
    assert el._bracket_root(f, 0.7) == pytest.approx(math.pi / 4, abs=1e-13)
    assert el._bracket_root(f, -0.5) == pytest.approx(-math.pi / 4, abs=1e-13)
    assert el._bracket_root(f, 0.1) == pytest.approx(0.0, abs=1e-13)
    assert el._bracket_root(lambda x: x * x + 1.0, 0.0) is None
    # a root exactly on the grid (F = 0 there) counts
    grid = np.linspace(-math.pi / 2 + 1e-6, math.pi / 2 - 1e-6, 721)
    g0 = grid[100]
    assert el._bracket_root(lambda x: (x - g0) ** 3, 0.0) == pytest.approx(g0, abs=1e-12)
    # roots near the ends of the range are found (the grid spans all of (-pi/2, pi/2))
    assert el._bracket_root(lambda x: x - 1.55, 0.0) == pytest.approx(1.55, abs=1e-13)
    assert el._bracket_root(lambda x: x + 1.55, 0.0) == pytest.approx(-1.55, abs=1e-13)
    # two roots 0.3 deg apart in one grid cell of 0.25 deg would be missed; 0.6 deg apart both found
    a, b = math.radians(10.0), math.radians(10.6)
    assert el._bracket_root(lambda x: (x - a) * (x - b), b + 0.01) == pytest.approx(b, abs=1e-12)


def test_solve_bem_float_and_compiled_residual_paths_agree_with_a_bracketing_solve():
    args = (2.3, 0.45, 0.7, 0.3)
    expected = _bracketed_root(P, *args)
    assert float(el.solve_bem(P, *args)) == pytest.approx(expected, abs=1e-10)

    def residual(r, *a):
        return el.bem_residual(P, r, *a)

    got = el.solve_bem(P, *args, residual=residual)
    assert np.ndim(got) == 0 and got == pytest.approx(expected, abs=1e-10)
    got = el.solve_bem(P, *args, guess=0.1, residual=residual)
    assert got == pytest.approx(expected, abs=1e-10)
    # a residual that never converges falls back to the numpy path, which solves Eq. (13)
    assert el.solve_bem(P, *args, residual=lambda r, *a: 1.0) == pytest.approx(expected, abs=1e-10)
    # the default start is the first-order lean atan(v psi' / g): Newton's first point
    seen = []
    el.solve_bem(P, *args, residual=lambda r, *a: seen.append(r) or residual(r, *a))
    assert seen[0] == pytest.approx(math.atan(2.3 * 0.45 / P.g), abs=1e-15)
    seen.clear()
    el.solve_bem(P, *args, guess=-0.2, residual=lambda r, *a: seen.append(r) or residual(r, *a))
    assert seen[0] == -0.2


_NEWTON = el._newton


def _newton_fails(monkeypatch, failing):
    """Newton as in the package, but the elements in ``failing`` (a bool mask)
    report no convergence (F = 1 N m) and stay off the root by 0.3 rad."""
    newton = _NEWTON

    def patched(residual, x, args, p, ops):
        x, F = newton(residual, x, args, p, ops)
        return np.where(failing, x + 0.3, x), np.where(failing, 1.0, F)

    monkeypatch.setattr(el, "_newton", patched)


def test_solve_bem_falls_back_to_bracketing_where_newton_fails(monkeypatch):
    v, w, u, pw = (np.array([2.0, 1.2, 3.0]), np.array([0.3, -0.6, 0.1]),
                   np.array([0.5, -1.0, 0.2]), np.array([0.1, -0.4, 0.0]))  # fmt: skip
    expected = [_bracketed_root(P, *a) for a in zip(v, w, u, pw, strict=True)]
    _newton_fails(monkeypatch, np.array([False, True, False]))
    got = el.solve_bem(P, v, w, u, pw)
    np.testing.assert_allclose(got, expected, atol=1e-10)
    # the root nearest the guess: the unconverged Newton point, 0.3 rad off
    _newton_fails(monkeypatch, np.array(True))
    got = el.solve_bem(P, 2.0, 0.3, 0.5, 0.1)
    assert np.ndim(got) == 0
    assert float(got) == pytest.approx(_bracketed_root(P, 2.0, 0.3, 0.5, 0.1), abs=1e-10)


def test_solve_bem_raises_with_the_offending_element_and_time():
    v, w, u = np.array([2.0, math.nan]), np.array([0.3, 0.4]), np.array([0.0, 0.7])
    with pytest.raises(el.BemInfeasibleError) as info:
        el.solve_bem(P, v, w, u, 0.0, time=3.5)
    err = info.value
    assert math.isnan(err.speed) and (err.yaw_rate, err.yaw_accel, err.time) == (0.4, 0.7, 3.5)
    with pytest.raises(el.BemInfeasibleError, match=r"^t = 0\.250 s"):
        el.solve_bem(P, math.nan, 0.3, 5.0, 0.0, time=0.25)


def test_solve_bem_in_autodiff_carries_the_implicit_function_derivatives():
    x = np.array([2.1, 0.35, 0.4, 0.2])
    ad = InitializeAutoDiff(x).ravel()
    # only the pivot in AutoDiffXd: the object-dtype test looks at every argument
    for k in range(4):
        args = [*x]
        args[k] = ad[k]
        phi = el.solve_bem(P, *args)
        h = 1e-6
        plus, minus = x.copy(), x.copy()
        plus[k] += h
        minus[k] -= h
        fd = (_bracketed_root(P, *plus) - _bracketed_root(P, *minus)) / (2 * h)
        assert isinstance(phi, AutoDiffXd)
        assert phi.derivatives()[k] == pytest.approx(fd, rel=1e-6, abs=1e-9)


# ----------------------------------------------------------- Eq. (8) jets


def _flow(gains, state, reference, tau):
    """(speed, accel, yaw, w, u_r, u_psi) at t + tau on the nominal flow:
    e(tau) = expm(A tau) e(0), the reference's 4th-order Taylor polynomial."""
    A = np.array([[0, 1, 0], [0, 0, 1], [-gains.b0, -gains.b1, -gains.b2]], float)
    M = expm(A * tau)
    e = el.tracking_errors(el.external_state(P, state), reference)
    et = [M[k, 0] * e[0] + M[k, 1] * e[1] + M[k, 2] * e[2] for k in range(3)]
    d = np.asarray(reference, float).reshape(5, 2)
    rd = [sum(d[j] * tau ** (j - k) / math.factorial(j - k) for j in range(k, 5)) for k in range(4)]
    speed, accel, yaw, w = eq.kinematics_from_flat(rd[1] + et[1], rd[2] + et[2])
    u_r, u_psi = el.external_input(speed, accel, yaw, w, el.external_jerk(gains, et, rd[3]))
    return np.array([speed, accel, yaw, w, u_r, u_psi])


def test_flow_jets_are_the_taylor_coefficients_of_the_nominal_flow():
    g = EicGains(b0=2.0, b1=5.0, b2=4.0)
    state = STATE.copy()
    ref = _reference()
    for order in (2, 3):
        jets = el.external_flow_jets(g, el.external_state(P, state), ref, order=order)
        c = np.array([[float(j.c[k]) for k in range(order + 1)] for j in jets])
        np.testing.assert_allclose(c[:, 0], _flow(g, state, ref, 0.0), rtol=1e-12, atol=1e-12)
        h = 1e-3
        fp, f0, fm = (_flow(g, state, ref, s * h) for s in (1, 0, -1))
        np.testing.assert_allclose(c[:, 1], (fp - fm) / (2 * h), rtol=1e-5, atol=1e-5)
        np.testing.assert_allclose(c[:, 2], (fp - 2 * f0 + fm) / h**2 / 2, rtol=1e-4, atol=1e-4)
        if order == 3:
            f2p, f2m = _flow(g, state, ref, 2 * h), _flow(g, state, ref, -2 * h)
            third = (f2p - 2 * fp + 2 * fm - f2m) / (2 * h**3)
            np.testing.assert_allclose(c[:, 3], third / 6, rtol=2e-3, atol=2e-3)


def test_bem_derivatives_are_the_derivatives_of_the_root_along_the_flow():
    ref = _reference()

    def phi(tau):
        _, _, _, w, _, u = _flow(G, STATE, ref, tau)
        v = _flow(G, STATE, ref, tau)[0]
        return _bracketed_root(P, v, w, u, STATE[8])

    got = el.bem_derivatives(P, G, STATE, ref)
    h = 1e-3
    fp, f0, fm = phi(h), phi(0.0), phi(-h)
    assert float(got[0]) == pytest.approx(f0, abs=1e-10)
    assert float(got[1]) == pytest.approx((fp - fm) / (2 * h), rel=1e-5, abs=1e-6)
    assert float(got[2]) == pytest.approx((fp - 2 * f0 + fm) / h**2, rel=1e-3, abs=1e-4)
    flow0 = _flow(G, STATE, ref, 0.0)
    assert float(got[3]) == pytest.approx(flow0[4], rel=1e-12)
    assert float(got[4]) == pytest.approx(flow0[5], rel=1e-12)
    # the solve hook replaces solve_bem and gets (v, psi', u_psi, pivot) at tau = 0
    seen = []
    hooked = el.bem_derivatives(P, G, STATE, ref, solve=lambda *a: seen.append(a) or float(got[0]))
    np.testing.assert_allclose([float(a) for a in seen[0]], [flow0[0], flow0[3], flow0[5], STATE[8]])
    np.testing.assert_allclose([float(x) for x in hooked], [float(x) for x in got], rtol=1e-12)


# ----------------------------------------------------------- Eq. (14)


def test_internal_law_makes_the_plant_roll_accelerate_at_v_int():
    phi_e, dphi_e, ddphi_e = 0.03, -0.2, 0.7
    g = EicGains(a0=50.0, a1=9.0)
    u_int, v_int = el.internal_yaw_accel(P, g, STATE, phi_e, dphi_e, ddphi_e)
    roll, roll_rate = STATE[6], STATE[7]
    assert v_int == pytest.approx(0.7 - 9.0 * (roll_rate - dphi_e) - 50.0 * (roll - phi_e))
    # the plant, steered for psi'' = u_int and with the pivot still, rolls at v_int
    x, y, yaw, v, a, steer, roll, roll_rate, pivot = STATE
    steer_rate = eq.steer_rate_for_yaw_accel(P, v, a, steer, u_int, roll, roll_rate)
    got = eq.roll_accel(P, v, a, steer, steer_rate, roll, roll_rate, pivot, 0.0)
    assert got == pytest.approx(v_int, rel=1e-10)


# ------------------------------------------------------- eic_control / output


def _state_on(traj, t, droll=0.02):
    s = traj.initial_state(t)
    steer = float(eq.steer_for_yaw_rate(P, s["speed"], s["yaw_rate"], droll))
    return np.array([s["x"], s["y"], s["yaw"], s["speed"], s["accel"], steer, droll, 0.0, 0.0])


def test_eic_control_outputs_follow_the_laws_they_are_made_of():
    ref = _reference()
    x = STATE
    u, d = el.eic_control(P, G, x, ref, time=1.0)
    phi_e, dphi_e, ddphi_e, u_r, u_psi_ext = el.bem_derivatives(P, G, x, ref)
    u_int, v_int = el.internal_yaw_accel(P, G, x, phi_e, dphi_e, ddphi_e)
    assert set(d) == set(el.DIAGNOSTIC_NAMES)
    assert len(el.DIAGNOSTIC_UNITS) == len(el.DIAGNOSTIC_NAMES)
    for k, want in [
        ("roll_e", phi_e),
        ("roll_e_rate", dphi_e),
        ("roll_e_accel", ddphi_e),
        ("u_r_ext", u_r),
        ("u_psi_ext", u_psi_ext),
        ("u_psi_int", u_int),
        ("v_int", v_int),
        ("d_0", u_int - u_psi_ext),
    ]:
        assert float(d[k]) == pytest.approx(float(want), rel=1e-12, abs=1e-12), k
    e = el.external_state(P, x)[0] - ref[:2]
    assert (float(d["e_x"]), float(d["e_y"])) == pytest.approx(tuple(e))
    assert float(d["e_p"]) == pytest.approx(math.hypot(*e))
    # the steering rate command gives psi'' = u_psi^int (Eq. 1 differentiated)
    v, a, steer, roll, roll_rate = x[3], x[4], x[5], x[6], x[7]
    psi2 = eq.yaw_accel(P, v, a, steer, float(d["steer_rate_cmd"]), roll, roll_rate)
    assert psi2 == pytest.approx(float(u_int), rel=1e-10)
    assert u.shape == (3,) and u[0] == pytest.approx(float(u_r)) and u[2] == 0.0
    if abs(d["steer_rate_cmd"]) <= P.steer_rate_max:
        assert u[1] == pytest.approx(float(d["steer_rate_cmd"])) and d["saturated"] == 0.0
    # the actuation's first entry drives Eq. (2) to u_N (the commanded jerk)
    assert el.RIDERLESS.extra_inputs() == {}


def test_eic_output_limits_the_steering_rate_and_stops_at_the_stop():
    ref = _reference()
    x = STATE.copy()
    u_r, u_ext = 0.1, 0.2
    # a yaw acceleration that needs more than steer_rate_max: limited, saturated
    need = eq.yaw_accel(P, x[3], x[4], x[5], 3 * P.steer_rate_max, x[6], x[7])
    u, d = el.eic_output(P, x, ref, u_r, u_ext, need, {})
    assert u[1] == pytest.approx(P.steer_rate_max) and d["saturated"] == 1.0
    need_neg = eq.yaw_accel(P, x[3], x[4], x[5], -3 * P.steer_rate_max, x[6], x[7])
    u, d = el.eic_output(P, x, ref, u_r, u_ext, need_neg, {})
    assert u[1] == pytest.approx(-P.steer_rate_max) and d["saturated"] == 1.0
    # within the limit: passes, not saturated
    small = eq.yaw_accel(P, x[3], x[4], x[5], 0.5 * P.steer_rate_max, x[6], x[7])
    u, d = el.eic_output(P, x, ref, u_r, u_ext, small, {"extra": 7.0})
    assert u[1] == pytest.approx(0.5 * P.steer_rate_max) and d["saturated"] == 0.0
    assert d["extra"] == 7.0 and d["d_0"] == pytest.approx(small - u_ext)
    np.testing.assert_allclose(u, [u_r, 0.5 * P.steer_rate_max, 0.0])
    # at the steering stop a rate outward is cut to zero (and reported)
    x[5] = P.steer_max
    out = eq.yaw_accel(P, x[3], x[4], x[5], 0.5 * P.steer_rate_max, x[6], x[7])
    u, d = el.eic_output(P, x, ref, u_r, u_ext, out, {})
    assert u[1] == 0.0 and d["saturated"] == 1.0
    # batches: elementwise
    xb = np.stack([STATE, STATE], axis=1)
    ub, db = el.eic_output(P, xb, ref[:, None], np.array([u_r, u_r]), np.array([u_ext, u_ext]),
                           np.array([small, need]), {})  # fmt: skip
    np.testing.assert_allclose(ub[1], [0.5 * P.steer_rate_max, P.steer_rate_max])
    np.testing.assert_array_equal(db["saturated"], [0.0, 1.0])


def test_eic_control_names_the_non_finite_inputs():
    ref = _reference()
    x = STATE.copy()
    x[STATE_NAMES.index("roll")] = math.nan
    with pytest.raises(el.NonFiniteInputError, match=r"^t = 1\.500 s: non-finite controller input: roll$"):
        el.eic_control(P, G, x, ref, time=1.5)
    r = ref.copy()
    r[REFERENCE_NAMES.index("y_d1")] = math.inf
    with pytest.raises(el.NonFiniteInputError) as info:
        el.eic_control(P, G, STATE, r)
    assert info.value.names == ["y_d1"]
    # a rider's longer state: its extra entries by index
    with pytest.raises(el.NonFiniteInputError) as info:
        el.eic_control(P, G, np.concatenate([STATE, [0.0, math.nan]]), ref)
    assert info.value.names == ["state[10]"]
    # a batch: each entry named once, whichever sample is not finite
    xb, rb = np.stack([STATE, STATE, STATE], axis=1), np.repeat(ref[:, None], 3, axis=1)
    xb[0, 1] = math.nan
    xb[6, 2] = math.inf
    rb[9, 2] = math.nan
    with pytest.raises(el.NonFiniteInputError) as info:
        el.eic_control(P, G, xb, rb)
    assert info.value.names == ["x", "roll", REFERENCE_NAMES[9]]

    # a subsystem's extra inputs are checked too, and named only when they are not finite
    class Extra(el.RiderlessInternal):
        def __init__(self, value):
            self.value = value

        def extra_inputs(self):
            return {"trunk_torque": self.value}

    with pytest.raises(el.NonFiniteInputError) as info:
        el.eic_control(P, G, x, ref, internal=Extra(2.0))
    assert info.value.names == ["roll"]
    with pytest.raises(el.NonFiniteInputError) as info:
        el.eic_control(P, G, STATE, ref, internal=Extra(math.nan))
    assert info.value.names == ["trunk_torque"]


def test_eic_control_raises_below_v_min_with_the_slowest_speed():
    ref = _reference()
    x = STATE.copy()
    x[3] = 0.4
    with pytest.raises(el.LowSpeedError) as info:
        el.eic_control(P, G, x, ref, time=2.0)
    assert (info.value.speed, info.value.v_min, info.value.time) == (0.4, el.V_MIN, 2.0)
    assert el.V_MIN == 0.5
    el.eic_control(P, G, x, ref, v_min=0.3)  # a lower minimum lets it through
    x[3] = el.V_MIN
    el.eic_control(P, G, x, ref)  # v_min itself is allowed
    xb = np.stack([STATE, STATE, STATE], axis=1)
    xb[3] = [2.0, 0.45, 0.3]
    with pytest.raises(el.LowSpeedError) as info:
        el.eic_control(P, G, xb, ref[:, None], v_min=1.0)
    assert info.value.speed == 0.3 and info.value.v_min == 1.0


# ------------------------------------------- survivors of the first run


def test_low_speed_message_in_full():
    assert str(el.LowSpeedError(0.25, 0.5, time=1.0)) == (
        "t = 1.000 s: speed 0.250 m/s is below the EIC minimum v_min = 0.500 m/s (the external "
        "law of Eq. 7 is singular at standstill; the supervisor hands low speeds to the gyrobalancer)"
    )


class _TracedLike:
    """A stand-in for the compiler's traced values: ``traced`` set, no value()."""

    traced = True


def test_value_leaves_traced_values_alone_and_reads_mixed_object_arrays():
    t = np.array([_TracedLike(), _TracedLike()], dtype=object)
    assert el._value(t) is t
    mixed = np.array([AutoDiffXd(1.5, [1.0]), 2.0, 3], dtype=object)  # a plain float and int among AutoDiffXd
    got = el._value(mixed)
    assert got.dtype == np.float64 and got.tolist() == [1.5, 2.0, 3.0]
    empty = el._value(np.array([], dtype=object))
    assert empty.dtype == np.float64 and empty.shape == (0,)


def test_newton_flat_slope_steps_by_minus_f_and_leaves_converged_elements_unmoved():
    res = _Recorder(lambda x: 0.1)  # dF = 0: the step is -F / 1
    el._newton(res, 0.5, (), P, FLOAT_OPS)
    assert res.points[3] == pytest.approx(0.4, abs=1e-12)
    # a batch: element 0 within tolerance at the start stays exactly where it is
    target = np.array([0.25, 0.5])
    x, F = el._newton(lambda x: x - target + np.array([0.5 * TOL, 0.0]), np.array([0.25, 0.0]), (), P, np)
    assert x[0] == 0.25 and abs(x[1] - 0.5) < TOL


def test_bracket_root_at_the_last_grid_point_and_in_the_last_cell():
    grid = np.linspace(-math.pi / 2 + 1e-6, math.pi / 2 - 1e-6, 721)
    assert el._bracket_root(lambda x: grid[-1] - x, 0.0) == grid[-1]
    mid = 0.5 * (grid[-2] + grid[-1])
    assert el._bracket_root(lambda x: x - mid, 0.0) == pytest.approx(mid, abs=1e-13)


def test_solve_bem_tolerances_are_relative_to_m_b_g_h_b():
    # just above the tolerance (h_b = 0.64 < 1, so * h_b and / h_b differ):
    # the float path's answer is not accepted, the numpy path solves Eq. (13)
    args = (2.3, 0.45, 0.7, 0.3)
    expected = _bracketed_root(P, *args)
    assert P.h_b < 0.8
    got = el.solve_bem(P, *args, residual=lambda r, *a: 1.5 * TOL)
    assert got == pytest.approx(expected, abs=1e-10)


def test_solve_bem_numpy_path_rejects_a_residual_just_above_the_tolerance(monkeypatch):
    newton = _NEWTON

    def patched(residual, x, args, p, ops):
        x, F = newton(residual, x, args, p, ops)
        return x + 0.3, 0 * F + 1.5 * TOL

    monkeypatch.setattr(el, "_newton", patched)
    assert float(el.solve_bem(P, 2.3, 0.45, 0.7, 0.3)) == pytest.approx(
        _bracketed_root(P, 2.3, 0.45, 0.7, 0.3)
    )


def test_solve_bem_scalars_are_not_arrays_and_the_float_fallback_keeps_the_time():
    assert not isinstance(el.solve_bem(P, 2.0, 0.3, 0.5, 0.1), np.ndarray)
    assert el.solve_bem(P, np.array([2.0]), 0.3, 0.5, 0.1).shape == (1,)

    def residual(r, *a):
        return el.bem_residual(P, r, *a)

    with pytest.raises(el.BemInfeasibleError) as info:
        el.solve_bem(P, math.nan, 0.3, 0.5, 0.1, time=2.0, residual=residual)
    assert info.value.time == 2.0


def test_flow_jets_have_the_order_asked_for():
    for order in (1, 2, 3):
        jets = el.external_flow_jets(G, el.external_state(P, STATE), _reference(), order=order)
        assert all(len(j.c) == order + 1 for j in jets)


def test_the_time_and_the_solve_hook_reach_the_bem_solve(monkeypatch):
    spy = []
    solve = el.solve_bem
    monkeypatch.setattr(el, "solve_bem", lambda *a, **k: spy.append(k) or solve(*a, **k))
    el.eic_control(P, G, STATE, _reference(), time=1.7, guess=0.02)
    assert spy[-1]["time"] == 1.7 and spy[-1]["guess"] == 0.02
    # the hook replaces the solve: its root is the one the law uses
    n = len(spy)
    root = float(el.bem_derivatives(P, G, STATE, _reference())[0])
    u_r, u_ext, u_psi, diag = el.RIDERLESS.law(
        P, G, STATE, _reference(), None, 1.0, solve=lambda *a: root + 0.01
    )
    assert len(spy) == n + 1  # only the bem_derivatives call above
    assert float(diag["roll_e"]) == pytest.approx(root + 0.01, abs=1e-14)


def test_eic_output_reads_the_first_nine_of_a_longer_state_and_e_p_at_zero_error():
    ref = _reference()
    u9, d9 = el.eic_output(P, STATE, ref, 0.1, 0.2, 0.3, {})
    u11, d11 = el.eic_output(P, np.concatenate([STATE, [5.0, -5.0]]), ref, 0.1, 0.2, 0.3, {})
    np.testing.assert_array_equal(u9, u11)
    on = STATE.copy()
    on[0], on[1] = ref[0], ref[1]  # on the reference point: e_x = e_y = 0
    _, d = el.eic_output(P, on, ref, 0.1, 0.2, 0.3, {})
    assert d["e_p"] == 0.0 and d["e_x"] == 0.0

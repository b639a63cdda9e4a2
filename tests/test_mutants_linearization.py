"""Fast tests of analysis/linearization.py's helpers, part of the module's
mutation-testing selection with tests/test_linearize.py (docs/testing.md,
scores): the line's reference against the trajectory library's, the laws
each loop calls, the AutoDiff Jacobian against derivatives by hand, and the
gain map's orientation against single linearizations."""

import math

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd

from bikebot_drake.analysis import linearization as lin
from bikebot_drake.controllers import EicGains
from bikebot_drake.controllers.eic import EicLaw
from bikebot_drake.controllers.gyro import GyroLaw
from bikebot_drake.params import BikebotParams
from bikebot_drake.plant import equations as eq
from bikebot_drake.trajectories import Line, Rest

P = BikebotParams()
G = EicGains()


@pytest.mark.parametrize("speed", [0.6, 2.1, 4.0])
def test_the_line_reference_is_the_library_line_at_t0(speed):
    np.testing.assert_allclose(lin.line_reference(speed), Line(speed=speed).reference_vector(0.0), atol=1e-15)
    z = lin.line_equilibrium(speed)
    assert z.shape == (len(lin.ERROR_STATE_NAMES),) == (9,)
    assert z[lin.ERROR_STATE_NAMES.index("speed")] == speed and np.count_nonzero(z) == 1


def test_the_standstill_reference_is_rest_at_the_origin():
    np.testing.assert_allclose(lin.line_reference(0.0), Rest().reference_vector(0.0), atol=1e-15)


def test_error_dynamics_is_the_plant_seen_from_the_moving_frame():
    rng = np.random.default_rng(4)
    z = rng.uniform(-0.3, 0.3, 9)
    z[3] = 2.0
    u = rng.uniform(-1, 1, 3)
    f = eq.plant_dynamics(P, z, u)
    e = lin.error_dynamics(P, z, u, 1.5)
    assert e.shape == (9,)
    assert e[0] == pytest.approx(f[0] - 1.5, abs=1e-14)
    np.testing.assert_array_equal(e[1:], f[1:])


@pytest.mark.parametrize("speed, controller", [(2.1, "C"), (1.2, "Cbar"), (0.0, "gyro"), (0.0, "open")])
def test_the_line_is_an_equilibrium_of_every_loop(speed, controller):
    z = lin.line_equilibrium(speed)
    u = lin.loop_actuation(P, G, z, speed, controller)
    np.testing.assert_allclose(np.asarray(u, float), 0.0, atol=1e-12)
    np.testing.assert_allclose(lin.error_dynamics(P, z, u, speed), 0.0, atol=1e-12)


def test_each_loop_calls_the_diagrams_laws_continuous_time_with_an_ideal_pivot():
    lin.loop_laws.cache_clear()  # built here, not taken from a cache filled before
    assert lin.loop_laws(P, G, "open") == (None, None)
    eic, gyro = lin.loop_laws(P, G, "C", v_min=0.7)
    assert type(eic) is EicLaw and gyro is None and eic.v_min == 0.7 and eic.gains == G
    eic, gyro = lin.loop_laws(P, G, "Cbar", k_steer=3.0)
    assert type(eic) is EicLaw and type(gyro) is GyroLaw
    assert (gyro.moving_law, gyro.period, gyro.pivot_servo, gyro.k_steer) == ("Cbar", None, False, 3.0)
    eic, gyro = lin.loop_laws(P, G, "gyro")
    assert eic is None and type(gyro) is GyroLaw
    assert (gyro.period, gyro.pivot_servo, gyro.orbit) == (None, False, lin.UPRIGHT)
    assert lin.UPRIGHT.amplitude == 0.0
    orbit = lin.OrbitGains(amplitude=math.radians(1.0))
    assert lin.loop_laws(P, G, "gyro", orbit)[1].orbit == orbit
    assert lin.loop_laws(P, G, "gyro") is lin.loop_laws(P, G, "gyro")  # built once


def test_the_jacobian_is_the_derivatives_by_hand_and_zero_for_constants():
    def f(x):
        return [x[0] * x[1], np.sin(x[2]) + 3 * x[0], AutoDiffXd(2.0)]

    x0 = np.array([0.5, -2.0, 0.3])
    J = lin._jacobian(f, x0)
    want = [[-2.0, 0.5, 0.0], [3.0, 0.0, math.cos(0.3)], [0.0, 0.0, 0.0]]
    np.testing.assert_allclose(J, want, rtol=1e-15, atol=0)
    assert lin._jacobian(f, [0.5, -2, 0]).dtype == float  # integer points too


def test_the_gain_map_holds_each_linearization_at_a1_row_and_a0_column():
    a0s, a1s = [54.0, 720.0], [7.5, 25.0, 100.0]
    out = lin.gain_stability_map(a0s, a1s, speed=2.1, period=0.01, params=P, base_gains=G)
    assert out.shape == (3, 2) and out.dtype == bool
    for i, a1 in enumerate(a1s):
        for j, a0 in enumerate(a0s):
            want = lin.linearize_line(P, G.replace(a0=a0, a1=a1), speed=2.1, period=0.01).stable
            assert out[i, j] == want
    assert out.any() and not out.all() and out[:, 0].tolist() != out[:, 1].tolist()
    # continuous-time too, with the defaults of the bike and the other gains
    cont = lin.gain_stability_map([180.0], [25.0, 7.5], speed=2.1, period=None)
    assert cont.tolist() == [[lin.linearize_line(speed=2.1).stable], [False]]


class _Affine:
    def __init__(self, A, B):
        self._A, self._B = A, B

    def A(self):
        return self._A

    def B(self):
        return self._B


def test_the_kink_takes_the_mean_of_both_sides_and_refuses_a_corner(monkeypatch):
    """C-bar with eps_d = 0 is linearized from FirstOrderTaylorApproximation
    at +-KINK_STEP of roll. A stand-in whose Jacobian varies linearly with
    the roll through the kink: the mean of the two sides is its value at the
    kink; one whose sides differ by more than 1e-4 of its scale is a corner,
    refused with a one-line error."""
    M, N = np.full((9, 9), 3.0), np.full((9, 3), 0.5)
    d = np.eye(9) * 1e-6

    def smooth(loop, context):
        roll = context.get_continuous_state_vector().CopyToVector()[6]
        return _Affine(M + roll / lin.KINK_STEP * d, N + roll / lin.KINK_STEP * 1e-7)

    loop = lin.LineErrorLoop(P.replace(eps_d=0.0), G, 1.2, "Cbar", disturbance_input=True)
    monkeypatch.setattr(lin, "FirstOrderTaylorApproximation", smooth)
    A, B, method = lin._loop_AB(loop, 1.2, True)
    np.testing.assert_allclose(A, M, rtol=0, atol=1e-15)
    np.testing.assert_allclose(B, N, rtol=0, atol=1e-15)
    assert method == "Taylor, both sides of the kink"

    def corner(loop, context):
        roll = context.get_continuous_state_vector().CopyToVector()[6]
        return _Affine(M + np.sign(roll) * 1e-3, N)

    monkeypatch.setattr(lin, "FirstOrderTaylorApproximation", corner)
    with pytest.raises(RuntimeError) as info:
        lin._loop_AB(loop, 1.2, True)
    assert str(info.value) == (
        "C-bar with eps_d = 0: the Jacobians on the two sides of d_0 = 0 differ by 0.002; "
        "the loop is not differentiable at the equilibrium"
    )

    # 1e-4 of the scale is the limit: sides 2 * 2.9e-4 apart on entries of 3 pass
    def near(loop, context):
        roll = context.get_continuous_state_vector().CopyToVector()[6]
        return _Affine(M + np.sign(roll) * 1.45e-4, N)

    monkeypatch.setattr(lin, "FirstOrderTaylorApproximation", near)
    lin._loop_AB(loop, 1.2, True)


@pytest.mark.parametrize(
    "params, gains, controller, speed, options",
    [
        (P.replace(eps_d=0.0), EicGains(a0=150.0, a1=22.0), "Cbar", 1.2, {}),  # the kink's K
        (P, G, "gyro", 0.0, {"k_steer": 3.0}),
        (P, G, "C", 0.4, {"v_min": 0.3}),
    ],
    ids=["cbar-kink", "gyro-k_steer", "C-v_min"],
)
def test_the_gain_closes_the_open_loop_into_the_linearized_one(params, gains, controller, speed, options):
    """A (Drake's Linearize, or the kink's Taylor mean) = A_open + B K, K the
    AutoDiff gain of the same law, on non-default bikes, gains and options."""
    L = lin.linearize_line(params, gains, speed=speed, controller=controller, **options)
    A_open = lin.linearize_line(params, gains, speed=speed, controller="open").A
    np.testing.assert_allclose(L.A, A_open + L.B @ L.K, rtol=1e-7, atol=1e-7 * np.abs(L.A).max())
    assert np.abs(L.K).max() > 1.0


def test_the_speed_and_v_min_limits_are_allowed_and_the_error_says_why():
    assert lin.linearize_line(P, speed=P.v_max, controller="open").speed == P.v_max
    assert lin.linearize_line(P, speed=lin.V_MIN).controller == "C"  # the default loop
    with pytest.raises(ValueError) as info:
        lin.linearize_line(P, speed=0.3, controller="Cbar", v_min=0.45)
    assert str(info.value) == (
        "speed 0.3 m/s is below controller Cbar's minimum v_min = 0.45 m/s "
        "(the external law of Eq. 7 is singular at standstill)"
    )


def test_a_loop_without_moving_modes_has_no_growth():
    assert lin._growth(np.zeros(3, complex), np.ones(3, bool)) == 0.0
    assert lin._growth(np.array([-1.0, 0.0, -3.0 + 2j]), np.array([False, True, False])) == -1.0


def test_stability_needs_every_mode_that_is_not_the_idle_pivot_to_decay():
    """docs/linearization.md: the upright regulation is neutral, never
    asymptotically stable (its neutral modes are not the pivot's); C just
    below its stability boundary grows slowly (0 < Re < 1) and is unstable."""
    gyro = lin.linearize_line(P, speed=0.0, controller="gyro")
    assert gyro.neutral >= 1 and gyro.max_growth < 1e-9 and not gyro.stable
    slow = lin.linearize_line(P, speed=0.6, controller="C")
    assert 0 < slow.max_growth < 1 and not slow.stable
    fast = lin.linearize_line(P, speed=2.1, controller="C")
    assert fast.stable and fast.max_growth < 0 and fast.neutral == 1  # C's idle pivot
    assert (fast.speed, fast.controller, fast.period) == (2.1, "C", None)


def test_sampled_stability_is_every_mode_but_the_idle_pivot_inside_the_unit_circle():
    fast = lin.linearize_line(P, speed=2.1, controller="C", period=0.01)
    assert fast.stable is True and fast.neutral == 1  # C's idle pivot at z = 1
    assert (fast.speed, fast.controller, fast.period, fast.method) == (2.1, "C", 0.01, "Linearize")
    kink = lin.linearize_line(P.replace(eps_d=0.0), speed=2.1, controller="Cbar", period=0.01)
    assert kink.method == "Taylor, both sides of the kink" and kink.stable is True
    slow = lin.linearize_line(P, speed=0.6, controller="C", period=0.01)
    assert 1 < np.abs(slow.z_eigenvalues).max() < 2 and slow.stable is False
    # the upright regulation at 100 Hz is neutral (e_y and yaw), not stable
    gyro = lin.linearize_line(P, speed=0.0, controller="gyro", period=0.01)
    assert gyro.neutral >= 2 and gyro.stable is False


def test_the_half_period_prediction_keeps_the_sampled_orbit_nearly_neutral():
    """The continuous upright regulation's orbit pair is neutral (+-j w). At
    100 Hz the held pivot rate pumps it (growth > 0); predicted half a period
    ahead, what is left is a fifth of that or less, of either sign."""
    lagging = lin.linearize_line(P, speed=0.0, controller="gyro", period=0.01, predict_lag=False)
    predicted = lin.linearize_line(P, speed=0.0, controller="gyro", period=0.01)
    assert lagging.max_growth > 0
    assert abs(predicted.max_growth) < 0.2 * lagging.max_growth


def test_a_sampled_loop_on_another_bike_is_its_nonlinear_one_step_map():
    """As test_linearize.py's one-step test, on a bike and gains other than
    the defaults: integrate the plant over one period under the held
    actuation of the law at the sample and difference the map."""
    from scipy.integrate import solve_ivp

    p, g, speed, T = P.replace(h_b=0.7, m_b=60.0), EicGains(a0=150.0, a1=22.0), 1.8, 0.02
    L = lin.linearize_line(p, g, speed=speed, controller="C", period=T)

    def step(z):
        u = lin.loop_actuation(p, g, z, speed, "C")
        sol = solve_ivp(lambda t, y: lin.error_dynamics(p, y, u, speed), (0, T), z, rtol=1e-12, atol=1e-13)
        return sol.y[:, -1]

    z0, h = lin.line_equilibrium(speed), 1e-5
    J = np.column_stack([(step(z0 + h * e) - step(z0 - h * e)) / (2 * h) for e in np.eye(9)])
    np.testing.assert_allclose(L.A_d, J, atol=1e-6)

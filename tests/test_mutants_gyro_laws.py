"""Gyro laws (controllers/gyro_laws.py) that only the closed-loop tests
reached, checked alone against their docstrings and against the plant:
the sampled pivot-rate limiter, the stationary mode's steering return, the
orbit-state predictor and the stationary command (docs/testing.md, scores)."""

import math

import numpy as np
import pytest

from bikebot_drake.controllers import gyro_laws as gl
from bikebot_drake.controllers.eic_laws import EicGains
from bikebot_drake.params import BikebotParams
from bikebot_drake.plant import equations as eq

P = BikebotParams()
DT = 0.01


def test_limit_pivot_rate_clips_to_eq21_then_to_the_acceleration_limit():
    lo, hi = gl.pivot_rate_bounds(P, 0.3)
    step = P.gamma_w_max * DT
    # within both limits: the command passes unchanged
    assert gl.limit_pivot_rate(P, 0.3, 0.5 * hi, 0.5 * hi - 0.5 * step, DT) == pytest.approx(0.5 * hi)
    # above Eq. (21)'s bound, starting at it: held at the bound
    assert gl.limit_pivot_rate(P, 0.3, 10 * hi, hi, DT) == pytest.approx(hi)
    assert gl.limit_pivot_rate(P, 0.3, 10 * lo, lo, DT) == pytest.approx(lo)
    # a jump is cut to one step of gamma_w^max dt, either way
    assert gl.limit_pivot_rate(P, 0.3, hi, 0.0, DT) == pytest.approx(step)
    assert gl.limit_pivot_rate(P, 0.3, lo, 0.0, DT) == pytest.approx(-step)
    # previous rate above the bound: it comes down by one step, not to the bound
    assert gl.limit_pivot_rate(P, 0.3, hi, hi + 3 * step, DT) == pytest.approx(hi + 2 * step)
    # the bounds depend on the side of the pivot: near +stop only the rate inward is large
    near = P.phi_w_max - 0.01
    lo_n, hi_n = gl.pivot_rate_bounds(P, near)
    assert hi_n < 0.2 * -lo_n
    assert gl.limit_pivot_rate(P, near, 5.0, hi_n, DT) == pytest.approx(hi_n)
    # batches, elementwise
    got = gl.limit_pivot_rate(P, np.array([0.3, 0.3]), np.array([hi, lo]), np.zeros(2), DT)
    np.testing.assert_allclose(got, [step, -step])


def test_steer_return_rate_is_proportional_then_saturated():
    k = gl.STEER_RETURN_RATE
    assert k == 2.0  # the documented default of GyroBalancerController.k_steer
    assert gl.steer_return_rate(P, 0.1) == pytest.approx(-0.2)
    assert gl.steer_return_rate(P, -0.1, k_steer=3.0) == pytest.approx(0.3)
    big = 2 * P.steer_rate_max / k
    assert gl.steer_return_rate(P, big, k_steer=k) == pytest.approx(-P.steer_rate_max)
    assert gl.steer_return_rate(P, -big, k_steer=k) == pytest.approx(P.steer_rate_max)
    # at a stop the return (inward) passes
    assert gl.steer_return_rate(P, P.steer_max) == pytest.approx(-k * P.steer_max)
    np.testing.assert_allclose(gl.steer_return_rate(P, np.array([0.1, -0.1])), [-0.2, 0.2])


STATE = np.array([0.0, 0.0, 0.1, 0.4, 0.2, 0.05, 0.02, -0.03, 0.3])


def test_predict_orbit_state_is_a_first_order_step_of_the_plant():
    u_w = 0.7
    roll, rate, pivot = gl.predict_orbit_state(P, STATE, u_w, 0.0)
    assert (roll, rate, pivot) == (STATE[6], STATE[7], STATE[8])
    h = 0.004
    roll, rate, pivot = gl.predict_orbit_state(P, STATE, u_w, h)
    # the plant's own derivative at zero steering rate and this pivot rate
    xdot = eq.plant_dynamics(P, STATE, np.array([0.0, 0.0, u_w]))
    assert roll == pytest.approx(STATE[6] + h * xdot[6], rel=1e-12)
    assert rate == pytest.approx(STATE[7] + h * xdot[7], rel=1e-12)
    assert pivot == pytest.approx(STATE[8] + h * xdot[8], rel=1e-12)
    assert xdot[7] != 0 and xdot[8] == pytest.approx(u_w)


def test_stationary_command_is_the_orbital_law_on_the_predicted_state():
    orbit = gl.OrbitGains(b=1.0, amplitude=math.radians(1.0))
    ref = np.zeros(8)
    for h in (0.0, 0.005):
        jerk, u_w = gl.stationary_command(P, EicGains(), orbit, STATE, ref, 0.4, h)
        roll, rate, pivot = gl.predict_orbit_state(P, STATE, 0.4, h)
        assert u_w == pytest.approx(gl.orbital_law(P, orbit, roll, rate, pivot)[0], rel=1e-12)
        # the along-track part does not depend on the gyro's horizon or previous rate
        jerk0, _ = gl.stationary_command(P, EicGains(), orbit, STATE, ref, 0.0, 0.0)
        assert jerk == pytest.approx(jerk0, rel=1e-12)
    # at rest on a reference at rest the along-track law asks for nothing
    rest = np.zeros(9)
    jerk, _ = gl.stationary_command(P, EicGains(), orbit, rest, ref, 0.0, 0.0)
    assert jerk == pytest.approx(0.0, abs=1e-12)
    # moving forward past a reference at rest: it brakes
    ahead = rest.copy()
    ahead[3] = 0.5
    jerk, _ = gl.stationary_command(P, EicGains(), orbit, ahead, ref, 0.0, 0.0)
    assert jerk < 0


def _orbit_in_time(p, g, A, n=200001):
    """Independent of orbit_requirements: integrate the orbit's pendulum
    xi_1'' = -w sin(xi_1) from xi_1 = A at rest over one period, put the pivot
    on Lemma 2's set sin(phi_w) = -L xi_2 and differentiate it numerically."""
    from scipy.integrate import solve_ivp

    L, _ = gl.orbit_constants(p, g)
    w = g.b * p.m_b * p.h_b / gl.orbit_inertia(p, g)
    T = 2 * math.pi / math.sqrt(w) * 1.2  # more than a period at this amplitude
    t = np.linspace(0.0, T, n)
    sol = solve_ivp(
        lambda _, y: [y[1], -w * math.sin(y[0])], (0, T), [A, 0.0], t_eval=t, rtol=1e-11, atol=1e-13
    )
    rate = sol.y[1]
    pivot = np.arcsin(-L * rate)
    pivot_rate = np.gradient(pivot, t)
    pivot_accel = np.gradient(pivot_rate, t)
    return np.abs(rate).max(), np.abs(pivot).max(), np.abs(pivot_rate).max(), np.abs(pivot_accel[5:-5]).max()


@pytest.mark.parametrize("amplitude_deg", [0.5, 1.0])
@pytest.mark.parametrize("inertia", ["plant", "paper"])
def test_orbit_requirements_agree_with_the_orbit_integrated_in_time(amplitude_deg, inertia):
    g = gl.OrbitGains(b=1.0, amplitude=math.radians(amplitude_deg), inertia=inertia)
    A = g.amplitude
    req = gl.orbit_requirements(P, g)  # the default amplitude is the gains'
    assert req.amplitude == A
    rate, pivot, pivot_rate, pivot_accel = _orbit_in_time(P, g, A)
    w = g.b * P.m_b * P.h_b / gl.orbit_inertia(P, g)
    # the largest roll rate is the pendulum's at upright, sampled exactly (an odd n)
    assert req.roll_rate_max == pytest.approx(math.sqrt(2 * w * (1 - math.cos(A))), rel=1e-12)
    assert req.roll_rate_max == pytest.approx(rate, rel=1e-6)
    L, _ = gl.orbit_constants(P, g)
    assert req.sin_pivot_max == pytest.approx(L * req.roll_rate_max, rel=1e-12)
    assert req.pivot_max == pytest.approx(pivot, rel=1e-6)
    assert req.pivot_rate_max == pytest.approx(pivot_rate, rel=1e-4)
    assert req.pivot_accel_max == pytest.approx(pivot_accel, rel=1e-3)
    limits = (
        req.pivot_max <= P.phi_w_max,
        req.pivot_rate_max <= P.u_w_max,
        req.pivot_accel_max <= P.gamma_w_max,
    )
    assert req.feasible == all(limits)


def test_orbit_feasibility_is_decided_by_each_limit_of_eq21():
    g = gl.OrbitGains(b=1.0, amplitude=math.radians(0.8))
    req = gl.orbit_requirements(P, g)
    assert req.feasible
    for name, value in (
        ("phi_w_max", 0.99 * req.pivot_max),
        ("u_w_max", 0.99 * req.pivot_rate_max),
        ("gamma_w_max", 0.99 * req.pivot_accel_max),
    ):
        assert not gl.orbit_requirements(P.replace(**{name: value}), g).feasible, name
    # beyond what the flywheel can swing: nan angle, infinite rates, not feasible
    far = gl.orbit_requirements(P, g, math.radians(3.0))
    assert math.isnan(far.pivot_max) and far.pivot_rate_max == far.pivot_accel_max == math.inf
    assert far.sin_pivot_max >= 1 and not far.feasible
    assert far.roll_rate_max > req.roll_rate_max > 0
    # upright: nothing needed
    zero = gl.orbit_requirements(P, g, 0.0)
    assert zero.feasible and zero.roll_rate_max == 0.0 and zero.pivot_max == 0.0


def test_momentum_and_amplitude_bisections_are_tight_and_use_their_defaults():
    g = gl.OrbitGains(b=1.0, amplitude=math.radians(2.0))
    H = gl.momentum_for_orbit(P, g)  # the default amplitude is the gains'
    assert H == gl.momentum_for_orbit(P, g, math.radians(2.0))
    feasible = lambda h: gl.orbit_requirements(P.replace(omega_s=h / P.I_z), g).feasible  # noqa: E731
    assert feasible(H) and not feasible(H * (1 - 1e-9))
    assert gl.momentum_for_orbit(P, g, 0.0) == 0.0
    A = gl.max_orbit_amplitude(P, g)
    assert gl.orbit_requirements(P, g, A).feasible and not gl.orbit_requirements(P, g, A + 2e-6).feasible
    # a flywheel that holds every orbit up to 45 deg returns the bracket's top
    huge = P.replace(omega_s=1e4, u_w_max=1e3, gamma_w_max=1e4)
    assert gl.max_orbit_amplitude(huge, g) == pytest.approx(math.radians(45.0))
    with pytest.raises(
        ValueError, match=r"no flywheel momentum below 1e5 N m s holds an orbit of 20\.00 deg"
    ):
        gl.momentum_for_orbit(P.replace(u_w_max=1e-9), g, math.radians(20.0))


J_T = P.m_b * P.h_b**2 + P.J_b + P.I_z / 2  # J_t at zero pivot, Table 1 typed in (docs/linearization.md)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(b=None), r"OrbitGains\.b must be a finite number > 0, got None"),
        (dict(energy_rate=None), r"OrbitGains\.energy_rate must be a finite number > 0, got None"),
        (dict(amplitude=math.pi / 2), r"OrbitGains\.amplitude must lie in \[0, pi/2\) rad"),
        (dict(amplitude=-0.01), r"OrbitGains\.amplitude must lie in \[0, pi/2\) rad"),
        (dict(inertia="J_t"), r"OrbitGains\.inertia must be 'plant' or 'paper', got 'J_t'"),
    ],
)
def test_bad_orbit_gains_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        gl.OrbitGains(**kwargs)


def test_orbit_gains_accept_upright_and_large_amplitudes():
    assert gl.OrbitGains(amplitude=0.0).amplitude == 0.0
    assert gl.OrbitGains(amplitude=1.2).amplitude == 1.2  # below pi/2, above pi/3


def test_the_default_centering_rate_depends_on_the_kind_of_orbit():
    assert gl.centering_rate(gl.OrbitGains(amplitude=0.0)) == 3.0  # upright regulation
    assert gl.centering_rate(gl.OrbitGains(amplitude=0.01)) == 0.3  # an orbit
    assert gl.centering_rate(gl.OrbitGains(amplitude=0.0, centering_rate=0.7)) == 0.7


def test_orbit_inertia_frequency_and_constants_from_table_1():
    plant, paper = gl.OrbitGains(), gl.OrbitGains(inertia="paper")
    assert gl.orbit_inertia(P, plant) == pytest.approx(J_T, rel=1e-12)
    assert gl.orbit_inertia(P, paper) == pytest.approx(P.m_b * P.h_b**2, rel=1e-12)
    # docs/gyro.md: sqrt(b m_b h_b / J) = 1.18 rad/s at b = 1
    assert gl.orbit_frequency(P, plant) == pytest.approx(math.sqrt(P.m_b * P.h_b / J_T), rel=1e-12)
    assert round(gl.orbit_frequency(P, plant), 2) == 1.18
    assert gl.orbit_frequency(P, gl.OrbitGains(b=4.0)) == pytest.approx(2 * gl.orbit_frequency(P, plant))
    L, gamma = gl.orbit_constants(P, plant)
    H = P.I_z * P.omega_s
    assert L == pytest.approx((P.g + 1.0) * J_T / H, rel=1e-12)
    assert gamma == pytest.approx(P.g / H, rel=1e-12)
    small = P.replace(omega_s=0.5 / P.I_z)  # 0.5 N m s: small but spinning
    assert gl.orbit_constants(small, plant)[0] > 0
    for bad in (P.replace(omega_s=0.0), P.replace(I_z=0.0)):
        with pytest.raises(
            ValueError, match=r"needs a spinning flywheel: BikebotParams\.I_z \* omega_s must be > 0"
        ):
            gl.orbit_constants(bad, plant)
        with pytest.raises(ValueError, match=r"needs a spinning flywheel"):
            gl.orbit_kappas(bad, gl.OrbitGains(kappa_2=1.0))


def test_the_derived_kappas_give_the_requested_rates_and_given_kappas_scale_them():
    for g in (
        gl.OrbitGains(),
        gl.OrbitGains(amplitude=0.0),
        gl.OrbitGains(energy_rate=0.2, centering_rate=0.05),
    ):
        r = gl.orbit_rates(P, g)
        assert r["energy_rate"] == pytest.approx(g.energy_rate, rel=1e-12)
        assert r["centering_rate"] == pytest.approx(gl.centering_rate(g), rel=1e-12)
        assert (r["kappa_1"], r["kappa_2"]) == gl.orbit_kappas(P, g)
        assert r["orbit_frequency"] == gl.orbit_frequency(P, g)
    one = gl.orbit_rates(P, gl.OrbitGains(kappa_1=1.0, kappa_2=1.0))
    two = gl.orbit_rates(P, gl.OrbitGains(kappa_1=2.0, kappa_2=3.0))
    assert two["energy_rate"] == pytest.approx(3 * one["energy_rate"])
    assert two["centering_rate"] == pytest.approx(6 * one["centering_rate"])
    # docs/gyro.md: kappa_1 = kappa_2 = 1 centre at about 270 1/s at twice Table 1's momentum
    two_x = gl.orbit_rates(P.replace(omega_s=2 * P.omega_s), gl.OrbitGains(kappa_1=1.0, kappa_2=1.0))
    assert 250 < two_x["centering_rate"] < 290
    assert two_x["centering_rate"] == pytest.approx(one["centering_rate"] / 4)  # 1 / momentum^2


def test_orbit_design_problems_flag_each_cause_at_its_threshold():
    P2 = P.replace(omega_s=2 * P.omega_s)  # the 2 deg orbit is feasible there
    f = gl.orbit_frequency(P2, gl.OrbitGains())
    assert gl.orbit_design_problems(P2, gl.OrbitGains(), 0.01) == []
    slow = gl.orbit_design_problems(P2, gl.OrbitGains(centering_rate=0.45 * f), None)
    fast = gl.orbit_design_problems(P2, gl.OrbitGains(centering_rate=0.55 * f), None)
    assert slow == [] and len(fast) == 1 and "not below half the orbit frequency" in fast[0]
    # the upright regulation has no orbit to choke
    assert gl.orbit_design_problems(P2, gl.OrbitGains(amplitude=0.0, centering_rate=5 * f), None) == []
    # sampling: rate x period above 0.5
    ok = gl.orbit_design_problems(P2, gl.OrbitGains(energy_rate=40.0), 0.01)
    bad = gl.orbit_design_problems(P2, gl.OrbitGains(energy_rate=60.0), 0.01)
    assert ok == []
    assert bad == [
        "the orbital law's energy rate 60 1/s is too fast for a 0.01 s controller period "
        "(rate x period = 0.6 > 0.5)"
    ]
    beyond = gl.orbit_design_problems(P, gl.OrbitGains(), None)  # Table 1's flywheel, 2 deg
    assert len(beyond) == 1 and "(5.65 N m s)" in beyond[0] and "at most 1.06 deg" in beyond[0]


def test_orbital_law_divides_by_cos_pivot_with_a_floor_near_the_stop():
    g = gl.OrbitGains()
    for pivot, c in (
        (0.3, math.cos(0.3)),
        (math.acos(0.06), 0.06),
        (math.acos(0.02), 0.05),
        (math.acos(-0.02), 0.05),
    ):
        u_w, u_g, _ = gl.orbital_law(P, g, 0.02, -0.01, pivot)
        assert u_g != 0
        assert u_w == pytest.approx(u_g / c, rel=1e-9), pivot
    # E at a turning point of the orbit is E_d
    E, E_d = gl.orbital_energy(P, gl.OrbitGains(b=2.0), gl.OrbitGains().amplitude, 0.0)
    assert E == pytest.approx(E_d, rel=1e-12) and E_d == pytest.approx(
        P.m_b * P.h_b * 2.0 * (1 - math.cos(math.radians(2)))
    )


def _cbar(d0, u_ext=0.7, pivot=0.2):
    state = np.array([0.0, 0.0, 0.0, 2.1, 0.0, 0.05, 0.03, 0.01, pivot])
    return state, gl.gyro_enhanced_tracking(P, state, u_ext + d0, u_ext)


def test_cbar_gyro_law_follows_eq_22_23():
    state, (u0, ubar, d_0, dbar) = _cbar(0.5 * P.eps_d)
    assert d_0 == pytest.approx(0.5 * P.eps_d) and u0 == 0.0 and ubar == pytest.approx(0.7 + d_0)  # dead band
    # just past the dead band: |k| (|d_0| - eps_d), with the sign of k d_0
    s = gl.BikebotState(state)
    w = eq.yaw_rate(P, s.speed, s.steer, s.roll)
    k = eq.yaw_accel_gain(P, s.roll) / eq.gyro_gain(P, s.roll, s.roll_rate, w, s.pivot)
    lo, hi = gl.pivot_rate_bounds(P, s.pivot)
    for sign in (1.0, -1.0):
        d = sign * (P.eps_d + 0.01)
        _, (u0, ubar, d_0, dbar) = _cbar(d)
        assert d_0 == pytest.approx(d)
        assert u0 == pytest.approx(np.sign(k * d) * abs(k) * 0.01, rel=1e-9)
        # the pivot rate replaces part of the needed yaw acceleration: d-bar_0 = d_0 - u_w / k
        assert dbar == pytest.approx(d_0 - u0 / k, rel=1e-9)
        assert ubar == pytest.approx(0.7 + d_0 - u0 / k, rel=1e-9)
        # far past it: the bound of Eq. (21) on that side
        _, (u_far, *_rest) = _cbar(sign * 1e3)
        assert u_far == pytest.approx(hi if np.sign(k * sign) > 0 else lo, rel=1e-12)


def test_the_second_round_of_gyro_law_survivors():
    # C-bar: d_0 = 0 exactly is inside the dead band: no pivot rate, not nan
    _, (u0, *_rest) = _cbar(0.0)
    assert u0 == 0.0
    # the predictor at upright roll stays finite
    upright = STATE.copy()
    upright[6] = 0.0
    assert np.all(np.isfinite(gl.predict_orbit_state(P, upright, 0.3, 0.005)))
    # the stationary command's jerk feedforward is the reference's jerk along the heading (+X here)
    orbit = gl.OrbitGains()
    rest = np.zeros(9)
    base = gl.stationary_command(P, EicGains(), orbit, rest, np.zeros(8), 0.0, 0.0)[0]
    x_jerk, y_jerk = np.zeros(8), np.zeros(8)
    x_jerk[6], y_jerk[7] = 1.0, 1.0
    assert gl.stationary_command(P, EicGains(), orbit, rest, x_jerk, 0.0, 0.0)[0] == pytest.approx(base + 1.0)
    assert gl.stationary_command(P, EicGains(), orbit, rest, y_jerk, 0.0, 0.0)[0] == pytest.approx(base)
    # the flywheel check names BikebotParams in full, wherever it fires; 0.5 N m s is spinning
    msg = r"^the orbital law needs a spinning flywheel: BikebotParams\.I_z \* omega_s must be > 0$"
    with pytest.raises(ValueError, match=msg):
        gl.orbit_kappas(P.replace(omega_s=0.0), gl.OrbitGains(kappa_2=1.0))
    with pytest.raises(ValueError, match=msg):
        gl.orbit_constants(P.replace(omega_s=0.0), gl.OrbitGains())
    assert gl.orbit_kappas(P.replace(omega_s=0.5 / P.I_z), gl.OrbitGains())[0] > 0
    # the momentum is that of the amplitude asked for, not the gains' default
    g2 = gl.OrbitGains(amplitude=math.radians(2.0))
    h1 = gl.momentum_for_orbit(P, g2, math.radians(1.0))
    assert h1 < gl.momentum_for_orbit(P, g2)
    assert gl.orbit_requirements(P.replace(omega_s=h1 / P.I_z), g2, math.radians(1.0)).feasible
    # a flywheel that holds the gains' 2 deg but not 45 deg: the bisection decides
    P2 = P.replace(omega_s=2 * P.omega_s)
    a2 = gl.max_orbit_amplitude(P2, g2)
    assert math.radians(2.0) < a2 < math.radians(3.0)
    # between |sin phi_w| = 1 and 2: still beyond the flywheel
    mid = gl.orbit_requirements(P, g2, math.radians(1.5))
    assert 1 < mid.sin_pivot_max < 2
    assert math.isnan(mid.pivot_max) and mid.pivot_rate_max == math.inf
    assert mid.feasible is False and mid.amplitude == math.radians(1.5)

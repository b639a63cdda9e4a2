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

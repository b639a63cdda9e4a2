"""The switching-speed criteria's sample sets and checks
(analysis/switching_speeds.py) against their docstrings: the stationary
set is the filled orbit of Eq. (30) on J_t(0), the switch set the box, the
options' errors one line each (docs/testing.md, scores)."""

import math

import numpy as np
import pytest

from bikebot_drake.analysis.switching_speeds import (
    SwitchCriteria,
    capacity_crossing_speed,
    stationary_states,
    steering_torque_curve,
    switch_states,
)
from bikebot_drake.params import BikebotParams

P = BikebotParams()
J_T = P.m_b * P.h_b**2 + P.J_b + P.I_z / 2  # Table 1 typed in


def test_stationary_states_fill_the_orbit_of_amplitude_plus_margin():
    crit = SwitchCriteria(orbit_amplitude=math.radians(1.0), margin_roll=math.radians(0.5), orbit_b=2.0)
    S = stationary_states(P, crit, n=24)
    A = math.radians(1.5)
    w = 2.0 * P.m_b * P.h_b / J_T
    assert S.shape == (2, 1 + 8 * 24)
    roll, rate = S
    assert (roll[0], rate[0]) == (0.0, 0.0)  # upright is in the set
    # every sample lies in the filled orbit: its pendulum energy is at most the outer orbit's
    energy = 0.5 * rate**2 + w * (1 - np.cos(roll))
    assert energy.max() == pytest.approx(w * (1 - math.cos(A)), rel=1e-9)
    assert np.abs(roll).max() == pytest.approx(A, rel=1e-12)
    assert np.abs(rate).max() == pytest.approx(math.sqrt(2 * w * (1 - math.cos(A))), rel=1e-6)
    # the outer orbit is sampled at n angles, with both signs of the rate
    outer = np.isclose(energy, energy.max(), rtol=1e-9)
    assert outer.sum() == 24 and (rate[outer] > 0).any() and (rate[outer] < 0).any()
    # nested orbits: n // 3 amplitudes up to A
    amplitudes = np.unique(np.round(np.arccos(1 - energy[1:] / w), 12))
    np.testing.assert_allclose(amplitudes, np.linspace(0, A, 9)[1:], rtol=1e-6)
    # the upper half (sin th > 0) has the positive rates
    assert np.all(np.sign(rate[1:25][1:12]) > 0) and np.all(np.sign(rate[1:25][13:]) < 0)


def test_switch_states_are_the_box():
    crit = SwitchCriteria(switch_roll=0.01, switch_rate=0.03)
    S = switch_states(crit, n=5)
    assert S.shape == (2, 25)
    np.testing.assert_allclose(np.unique(S[0]), np.linspace(-0.01, 0.01, 5))
    np.testing.assert_allclose(np.unique(S[1]), np.linspace(-0.03, 0.03, 5))
    assert len({(a, b) for a, b in S.T}) == 25


def test_the_steering_torque_curve_is_tau_s_at_zero_roll_over_speeds():
    from bikebot_drake.plant import equations as eq

    v = np.array([0.5, 1.0, 2.0])
    tau = steering_torque_curve(P, v, math.radians(20.0))
    assert tau.shape == (3,)
    for vi, ti in zip(v, tau, strict=True):
        assert ti == pytest.approx(float(eq.steering_torque(P, vi, math.radians(20.0), 0.0)), rel=1e-12)
    assert steering_torque_curve(P, [1.0], 0.0)[0] == pytest.approx(0.0, abs=1e-12)


def test_the_capacity_crossing_is_where_tau_s_meets_r_times_the_capacity():
    from bikebot_drake.plant import equations as eq

    cap = float(eq.gyro_torque_capacity(P))
    for steer_deg, ratio in ((20.0, 1.0), (10.0, 0.5), (30.0, 2.0)):
        v = capacity_crossing_speed(P, math.radians(steer_deg), ratio)
        tau = float(steering_torque_curve(P, v, math.radians(steer_deg)))
        assert tau == pytest.approx(ratio * cap, rel=1e-9)
        assert float(steering_torque_curve(P, 0.98 * v, math.radians(steer_deg))) < ratio * cap
    assert math.isnan(capacity_crossing_speed(P, math.radians(5.0), 4.0))  # beyond v_max
    assert capacity_crossing_speed(P, math.radians(20.0)) == capacity_crossing_speed(
        P, math.radians(20.0), 1.0
    )


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (
            dict(orbit_amplitude=-0.01),
            r"^SwitchCriteria\.orbit_amplitude must be a finite number >= 0, got -0\.01$",
        ),
        (dict(margin_roll=math.nan), r"^SwitchCriteria\.margin_roll must be a finite number >= 0, got nan$"),
        (dict(switch_roll="0.1"), r"^SwitchCriteria\.switch_roll must be a finite number >= 0, got '0\.1'$"),
        (dict(switch_rate=-1.0), r"^SwitchCriteria\.switch_rate must be a finite number >= 0"),
        (dict(orbit_b=math.inf), r"^SwitchCriteria\.orbit_b must be a finite number >= 0"),
        (dict(torque_ratio=0.0), r"^SwitchCriteria\.torque_ratio must be a finite number > 0, got 0\.0$"),
        (dict(torque_ratio=math.inf), r"^SwitchCriteria\.torque_ratio must be a finite number > 0"),
        (dict(steer_limit=0.0), r"^SwitchCriteria\.steer_limit must lie in \(0, pi/2\) rad, got 0\.0$"),
        (dict(steer_limit=math.pi / 2), r"^SwitchCriteria\.steer_limit must lie in \(0, pi/2\) rad"),
    ],
)
def test_bad_criteria_raise_one_line(kwargs, match):
    with pytest.raises(ValueError, match=match):
        SwitchCriteria(**kwargs)


def test_the_edges_of_the_criteria_are_allowed():
    SwitchCriteria(orbit_amplitude=0.0, margin_roll=0.0, switch_roll=0.0, switch_rate=0.0, orbit_b=0.0)
    SwitchCriteria(torque_ratio=1e-6, steer_limit=1.5)

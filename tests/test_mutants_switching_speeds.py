"""The switching-speed criteria's sample sets and checks
(analysis/switching_speeds.py) against their docstrings: the stationary
set is the filled orbit of Eq. (30) on J_t(0), the switch set the box, the
options' errors one line each (docs/testing.md, scores)."""

import dataclasses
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


def _tau_s(v, steer):
    """tau_s of Sec. 3.4 at zero roll typed in (docs of eq.steering_torque, l_t kept)."""
    return P.m_b * math.tan(steer) / P.l * (P.h_b * math.cos(P.eps) * v**2 - P.g * P.l_t * P.l_b)


CAP = P.I_z * P.omega_s * P.u_w_max  # I_z omega_s u_w^max, Sec. 3.4


def test_the_steering_torque_curve_holds_at_zero_speed():
    tau = steering_torque_curve(P, np.array([0.0, 1.5]), math.radians(20.0))
    np.testing.assert_allclose(
        tau, [_tau_s(0.0, math.radians(20.0)), _tau_s(1.5, math.radians(20.0))], rtol=1e-12
    )


def test_a_crossing_just_below_v_max_is_found():
    """tau_s(v_max) exceeds the target by 0.5 N m: the crossing exists, just below v_max."""
    steer = math.radians(20.0)
    ratio = (_tau_s(P.v_max, steer) - 0.5) / CAP
    v = capacity_crossing_speed(P, steer, ratio)
    assert v < P.v_max
    assert _tau_s(v, steer) == pytest.approx(ratio * CAP, rel=1e-9)
    # and one 0.5 N m beyond what v_max reaches is none
    assert math.isnan(capacity_crossing_speed(P, steer, (_tau_s(P.v_max, steer) + 0.5) / CAP))


class _Box:
    """A region of attraction that is the box |roll| <= r, |rate| <= w (RoaResult.contains' contract)."""

    def __init__(self, r, w):
        self.r, self.w = r, w

    def contains(self, roll, rate):
        return (np.abs(np.asarray(roll)) <= self.r) & (np.abs(np.asarray(rate)) <= self.w)


def _orbit_extent(crit):
    """Largest |roll| and |rate| of the stationary set: the outer orbit of Eq. (30) on J_t(0)."""
    A = crit.orbit_amplitude + crit.margin_roll
    w = crit.orbit_b * P.m_b * P.h_b / J_T
    return A, math.sqrt(2 * w * (1 - math.cos(A)))


def test_choose_switch_speeds_reports_every_field_by_its_criterion():
    from bikebot_drake.analysis.switching_speeds import choose_switch_speeds

    crit = SwitchCriteria(
        orbit_amplitude=math.radians(1.0),
        margin_roll=math.radians(0.5),
        switch_roll=math.radians(0.4),
        switch_rate=math.radians(0.8),
        steer_limit=math.radians(25.0),
        torque_ratio=0.8,
    )
    A, rate = _orbit_extent(crit)
    big, small = _Box(1.1 * A, 1.1 * rate), _Box(0.9 * A, 1.1 * rate)
    # 0.5: no EIC; 0.9: inside; 1.3: too small; 1.7, 2.1: inside -> v1* = 1.7
    regions = {2.1: big, 0.5: None, 1.7: big, 0.9: big, 1.3: small}
    gyro = _Box(crit.switch_roll, crit.switch_rate)  # the switch box exactly, edges included
    out = choose_switch_speeds(P, regions, gyro, crit)
    assert out["v1_star_mps"] == 1.7
    assert out["stationary_set_inside_eic_region"] == {
        "0.5": False,
        "0.9": True,
        "1.3": False,
        "1.7": True,
        "2.1": True,
    }
    assert list(out["stationary_set_inside_eic_region"]) == ["0.5", "0.9", "1.3", "1.7", "2.1"]
    assert _tau_s(out["v2_star_mps"], crit.steer_limit) == pytest.approx(0.8 * CAP, rel=1e-9)
    assert out["capacity_crossing_mps"] == out["v2_star_mps"]
    assert out["gyro_capacity_Nm"] == pytest.approx(CAP, rel=1e-12)
    assert out["switch_state_inside_gyro_region"] is True
    assert out["v1_criterion"] == pytest.approx(
        {"stationary_set_amplitude_deg": 1.5, "orbit_amplitude_deg": 1.0, "margin_deg": 0.5}, rel=1e-12
    )
    assert out["v2_criterion"] == pytest.approx(
        {
            "torque_ratio": 0.8,
            "steer_limit_deg": 25.0,
            "steering_torque_at_v2_Nm": 0.8 * CAP,
            "switch_roll_deg": 0.4,
            "switch_rate_deg_s": 0.8,
        },
        rel=1e-12,
    )
    # every grid speed inside: v1* is the lowest one
    assert choose_switch_speeds(P, {0.9: big, 1.3: big}, gyro, crit)["v1_star_mps"] == 0.9
    # the highest speed outside: no v1*
    assert choose_switch_speeds(P, {0.9: big, 1.3: small}, gyro, crit)["v1_star_mps"] is None


@pytest.mark.parametrize(
    "gyro",
    [
        None,
        _Box(0.5 * math.radians(0.4), math.radians(0.8)),  # part of the switch box's roll outside
        _Box(math.radians(0.4), 0.5 * math.radians(0.8)),  # part of its rate outside
    ],
)
def test_no_v2_when_the_switch_box_leaves_the_gyro_region(gyro):
    from bikebot_drake.analysis.switching_speeds import choose_switch_speeds

    crit = SwitchCriteria(switch_roll=math.radians(0.4), switch_rate=math.radians(0.8))
    out = choose_switch_speeds(P, {1.0: _Box(1.0, 1.0)}, gyro, crit)
    assert out["switch_state_inside_gyro_region"] is False
    assert out["v2_star_mps"] is None
    # the crossing itself is still reported
    assert _tau_s(out["capacity_crossing_mps"], crit.steer_limit) == pytest.approx(CAP, rel=1e-9)


def test_no_crossing_is_reported_as_none_even_inside_the_gyro_region():
    from bikebot_drake.analysis.switching_speeds import choose_switch_speeds

    steer = math.radians(5.0)
    crit = SwitchCriteria(steer_limit=steer, torque_ratio=(_tau_s(P.v_max, steer) + 1.0) / CAP)
    out = choose_switch_speeds(P, {1.0: _Box(1.0, 1.0)}, _Box(1.0, 1.0), crit)
    assert out["switch_state_inside_gyro_region"] is True
    assert out["capacity_crossing_mps"] is None and out["v2_star_mps"] is None


def test_v1_against_margin_reports_its_margins_in_degrees():
    from bikebot_drake.analysis.switching_speeds import v1_against_margin

    crit = SwitchCriteria(orbit_amplitude=math.radians(1.0))
    margins = np.radians([0.0, 0.25, 2.0])
    A_big, rate_big = _orbit_extent(dataclasses.replace(crit, margin_roll=margins[1]))
    rows = v1_against_margin(P, {1.0: _Box(1.01 * A_big, 1.01 * rate_big)}, crit, margins)
    assert [r["margin_deg"] for r in rows] == pytest.approx([0.0, 0.25, 2.0], abs=1e-9)
    assert [r["stationary_set_amplitude_deg"] for r in rows] == pytest.approx([1.0, 1.25, 3.0], abs=1e-9)
    assert [r["v1_star_mps"] for r in rows] == [1.0, 1.0, None]


def test_a_crossing_just_above_the_trail_sign_change_on_a_tall_bike():
    """tau_s = m_b tan(phi) / l (h_b cos(eps) v^2 - g l_t l_b) solved for v by
    hand, on a bike with h_b cos(eps) > 1 m and a tiny ratio: the crossing
    lies just above the speed where tau_s changes sign, the bisection's
    lower end."""
    p = P.replace(h_b=1.6, eps=0.0)
    steer, ratio = math.radians(20.0), 0.01
    cap = ratio * p.I_z * p.omega_s * p.u_w_max
    want = math.sqrt((cap * p.l / (p.m_b * math.tan(steer)) + p.g * p.l_t * p.l_b) / p.h_b)
    assert capacity_crossing_speed(p, steer, ratio) == pytest.approx(want, rel=1e-9)

"""GyroLaw (controllers/gyro.py) against its docstring, one mode at a time,
without a simulation (issue 16: its mutants had only closed-loop tests).

The references are the specification of each mode written out here: in the
moving mode the steering must realise u-bar_psi = u_psi^int - g_w u_w /
g_psi (Eq. 23), checked through the yaw acceleration of Eq. (1)
differentiated and typed in here, with g_w and g_psi of Eq. (12) typed in
too; the stationary steering is -k_steer phi; the transition ramp is
-phi / (time left); the pivot limits are Eq. (21)'s bounds and gamma_w^max
applied by hand.
"""

import math

import numpy as np
import pytest

from bikebot_drake.controllers.eic_laws import DIAGNOSTIC_NAMES
from bikebot_drake.controllers.gyro import GYRO_DIAGNOSTIC_NAMES, GyroLaw
from bikebot_drake.controllers.gyro_laws import (
    OrbitGains,
    gyro_enhanced_tracking,
    orbital_energy,
    pivot_rate_bounds,
    stationary_command,
)
from bikebot_drake.controllers.supervisor import MOVING, STATIONARY, TRANSITION, SwitchConfig
from bikebot_drake.params import BikebotParams

P = BikebotParams()
STATE = ("x", "y", "yaw", "speed", "accel", "steer", "roll", "roll_rate", "pivot")
D = {n: i for i, n in enumerate(GYRO_DIAGNOSTIC_NAMES)}


def _state(**kw):
    x = np.zeros(9)
    for k, v in kw.items():
        x[STATE.index(k)] = v
    return x


def _eic_diag(u_psi_int, u_psi_ext):
    d = dict.fromkeys(DIAGNOSTIC_NAMES, 0.0)
    d["u_psi_int"], d["u_psi_ext"] = u_psi_int, u_psi_ext
    return np.array([d[k] for k in DIAGNOSTIC_NAMES])


def _moving_inputs() -> dict:
    """The law's input ports in moving mode, at MOVING_X with EIC_U applied."""
    return {
        "state": MOVING_X,
        "reference": np.zeros(10),
        "eic_actuation": EIC_U,
        "eic_diagnostics": _eic_diag(0, 0),
        "mode": np.array([MOVING, 0.0, 0.0]),
    }


def _yaw_accel_by_hand(p, v, a, phi, dphi, roll, droll):
    """psi'' of Eq. (1) differentiated (READING-NOTES, "Kinematics")."""
    return (
        math.cos(p.eps)
        / (p.l * math.cos(roll))
        * (a * math.tan(phi) + v * dphi / math.cos(phi) ** 2 + v * math.tan(phi) * math.tan(roll) * droll)
    )


def _g_w_over_g_psi(p, v, phi, roll, droll, pivot):
    w = v * math.tan(phi) * math.cos(p.eps) / (p.l * math.cos(roll))
    g_w = (
        -p.I_z
        * math.cos(pivot)
        * (p.omega_s - 0.5 * droll * math.sin(pivot) - 0.5 * w * math.cos(roll) * math.cos(pivot))
    )
    return g_w / (-p.m_b * p.h_b * p.l_b * math.cos(roll))


MOVING_X = _state(speed=2.5, accel=0.1, steer=0.05, roll=0.03, roll_rate=0.02, pivot=0.2)
EIC_U = np.array([0.7, 0.0, 0.0])


@pytest.mark.parametrize("k_center", [1.0, 3.0])
def test_moving_c_centres_the_pivot_and_steers_for_eq_23(k_center):
    """ "C": u_w = -k_center phi_w (within the limits), jerk = u_r^ext, and the
    steering rate gives psi'' = u_psi^int - g_w u_w / g_psi."""
    law = GyroLaw(P, moving_law="C", k_center=k_center)
    u_prev = -k_center * 0.2  # the command itself: no acceleration limit acts
    u, d = law.control(MOVING_X, np.zeros(10), EIC_U, _eic_diag(0.4, 0.1), MOVING, 0.0, 3.0, u_prev)
    s = dict(zip(STATE, MOVING_X, strict=True))
    assert d[D["u_w_cmd"]] == pytest.approx(-k_center * 0.2, rel=1e-12)
    assert u[2] == pytest.approx(-k_center * 0.2, rel=1e-12) and d[D["u_w"]] == u[2]
    assert u[0] == 0.7
    ratio = _g_w_over_g_psi(P, s["speed"], s["steer"], s["roll"], s["roll_rate"], s["pivot"])
    u_bar = 0.4 - ratio * u[2]
    got = _yaw_accel_by_hand(P, s["speed"], s["accel"], s["steer"], u[1], s["roll"], s["roll_rate"])
    assert got == pytest.approx(u_bar, rel=1e-9)
    assert d[D["d_0"]] == pytest.approx(0.4 - 0.1, rel=1e-12)
    assert d[D["d_bar_0"]] == pytest.approx(u_bar - 0.1, rel=1e-9)
    assert d[D["u_psi_bar"]] == pytest.approx(u_bar, rel=1e-9)
    E, E_d = orbital_energy(P, OrbitGains(), s["roll"], s["roll_rate"])
    assert d[D["energy"]] == pytest.approx(E) and d[D["energy_target"]] == pytest.approx(E_d)
    assert d[D["mode"]] == MOVING


def test_moving_cbar_commands_eq_22():
    law = GyroLaw(P, moving_law="Cbar")
    u_int, u_ext = 9.0, 1.0
    want = gyro_enhanced_tracking(P, MOVING_X, u_int, u_ext)[0]
    assert abs(want) > 0.1  # the law asks the pivot for something
    _, d = law.control(MOVING_X, np.zeros(10), EIC_U, _eic_diag(u_int, u_ext), MOVING, 0.0, 3.0, 0.0)
    assert d[D["u_w_cmd"]] == pytest.approx(want, rel=1e-12)


def test_sampled_pivot_rate_is_clipped_to_eq_21_then_to_gamma_w_max():
    law = GyroLaw(P, moving_law="C", k_center=50.0)  # asks for -10 rad/s at phi_w = 0.2
    step = P.gamma_w_max * law.period
    _, d = law.control(MOVING_X, np.zeros(10), EIC_U, _eic_diag(0, 0), MOVING, 0.0, 3.0, 0.0)
    lo, hi = pivot_rate_bounds(P, 0.2)
    assert d[D["u_w_cmd"]] == pytest.approx(-10.0)
    assert d[D["u_w"]] == pytest.approx(max(-step, lo), rel=1e-12)
    _, d = law.control(MOVING_X, np.zeros(10), EIC_U, _eic_diag(0, 0), MOVING, 0.0, 3.0, lo + 0.5 * step)
    assert d[D["u_w"]] == pytest.approx(lo, rel=1e-12)  # the Eq. (21) bound, reached within a step


def test_continuous_ideal_pivot_is_the_command_within_eq_21():
    law = GyroLaw(P, moving_law="C", period=None, pivot_servo=False, k_center=50.0)
    assert law.continuous_memory is False and law.lag_horizon == 0.0
    for pivot in (0.2, -0.2, 0.01):
        x = MOVING_X.copy()
        x[8] = pivot
        lo, hi = pivot_rate_bounds(P, pivot)
        _, d = law.control(x, np.zeros(10), EIC_U, _eic_diag(0, 0), MOVING, 0.0, 3.0, 0.0)
        assert d[D["u_w"]] == pytest.approx(min(max(-50.0 * pivot, lo), hi), rel=1e-12)


def test_continuous_servo_applies_its_state_and_its_rate_is_clipped():
    law = GyroLaw(P, moving_law="C", period=None, k_center=50.0, pivot_time_constant=0.01)
    assert law.continuous_memory is True and law.lag_horizon == 0.01
    inputs = _moving_inputs()
    out, memory = law(3.0, inputs, np.array([0.3]))
    assert out["actuation"][2] == 0.3 and memory[0] == 0.3  # the state, unchanged by the call
    lo, hi = pivot_rate_bounds(P, 0.2)
    rate = law.memory_rate(3.0, inputs, np.array([0.3]), out)[0]
    assert rate == pytest.approx(-P.gamma_w_max)  # (lo - 0.3) / 0.01 is far beyond it
    small = GyroLaw(P, moving_law="C", period=None, k_center=1.0, pivot_time_constant=0.01)
    out, _ = small(3.0, inputs, np.array([-0.19]))
    rate = small.memory_rate(3.0, inputs, np.array([-0.19]), out)[0]
    assert rate == pytest.approx((-0.2 - -0.19) / 0.01, rel=1e-9)  # inside both limits
    high = dict(inputs, state=_state(speed=2.5, pivot=-0.2))
    big = GyroLaw(P, moving_law="C", period=None, k_center=50.0, pivot_time_constant=100.0)
    out, _ = big(3.0, high, np.array([0.0]))
    lo, hi = pivot_rate_bounds(P, -0.2)
    assert big.memory_rate(3.0, high, np.array([0.0]), out)[0] == pytest.approx(hi / 100.0, rel=1e-12)


def test_stationary_mode_orbits_and_returns_the_steering():
    law = GyroLaw(P, k_steer=3.0)
    x = _state(speed=0.2, accel=0.0, steer=0.1, roll=0.02, roll_rate=-0.05, pivot=0.1)
    ref = np.zeros(10)
    jerk, cmd = stationary_command(P, law.gains, law.orbit, x, ref, 0.0, law.lag_horizon)
    u, d = law.control(x, ref, EIC_U, _eic_diag(5.0, 1.0), STATIONARY, 0.0, 3.0, 0.0)
    assert u[0] == pytest.approx(jerk) and d[D["u_w_cmd"]] == pytest.approx(cmd)
    assert u[1] == pytest.approx(-3.0 * 0.1)
    assert d[D["d_0"]] == d[D["d_bar_0"]] == d[D["u_psi_bar"]] == 0.0
    assert d[D["mode"]] == STATIONARY


@pytest.mark.parametrize("elapsed", [0.0, 1.2, 2.4])
def test_transition_ramp_brings_the_steering_to_zero_at_the_end(elapsed):
    switch = SwitchConfig(transition=2.5)
    law = GyroLaw(P, switch=switch)
    x = _state(speed=1.5, steer=0.1, roll=0.01, pivot=0.05)
    u, d = law.control(x, np.zeros(10), EIC_U, _eic_diag(0, 0), TRANSITION, 10.0, 10.0 + elapsed, 0.0)
    assert u[1] == pytest.approx(-0.1 / (2.5 - elapsed), rel=1e-12)
    assert d[D["mode"]] == TRANSITION
    # past its end the ramp's time left is held at one period, not zero
    u, _ = law.control(x, np.zeros(10), EIC_U, _eic_diag(0, 0), TRANSITION, 10.0, 20.0, 0.0)
    assert u[1] == pytest.approx(-P.steer_rate_max)  # -0.1 / 0.01 = -10, clipped


def test_transition_return_is_the_stationary_steering():
    law = GyroLaw(P, switch=SwitchConfig(transition_steer="return"), k_steer=2.0)
    x = _state(speed=1.5, steer=0.1)
    u, _ = law.control(x, np.zeros(10), EIC_U, _eic_diag(0, 0), TRANSITION, 0.0, 0.5, 0.0)
    assert u[1] == pytest.approx(-0.2)


def test_steering_rate_is_clipped_and_stopped():
    law = GyroLaw(P)
    x = MOVING_X.copy()
    u, _ = law.control(x, np.zeros(10), EIC_U, _eic_diag(80.0, 0.0), MOVING, 0.0, 3.0, -0.2)
    assert u[1] == pytest.approx(P.steer_rate_max)
    x[5] = P.steer_max  # at the stop, the outward rate is cut
    u, _ = law.control(x, np.zeros(10), EIC_U, _eic_diag(80.0, 0.0), MOVING, 0.0, 3.0, -0.2)
    assert u[1] == 0.0


def test_call_starts_from_a_pivot_at_rest_and_remembers_the_applied_rate():
    law = GyroLaw(P, moving_law="C", k_center=50.0)
    step = P.gamma_w_max * law.period
    inputs = _moving_inputs()
    prev = np.array([-3 * step])
    out, memory = law(0.0049, inputs, prev)  # within the first half period: from rest
    assert out["actuation"][2] == pytest.approx(-step) and memory[0] == out["actuation"][2]
    out, memory = law(0.0051, inputs, prev)  # later: from the remembered rate
    assert out["actuation"][2] == pytest.approx(-4 * step) and memory[0] == out["actuation"][2]


def test_batch_of_mixed_modes_equals_one_sample_at_a_time():
    law = GyroLaw(P, moving_law="Cbar")
    xs = [MOVING_X, _state(speed=0.3, steer=0.1, roll=0.02, pivot=0.1), _state(speed=1.5, steer=-0.1)]
    modes, since, t = [MOVING, STATIONARY, TRANSITION], [0.0, 0.0, 2.0], 3.0
    diags = [_eic_diag(9.0, 1.0), _eic_diag(0, 0), _eic_diag(0, 0)]
    prevs = [0.1, -0.2, 0.0]
    one = [
        law.control(x, np.zeros(10), EIC_U, dg, m, s, t, pr)
        for x, dg, m, s, pr in zip(xs, diags, modes, since, prevs, strict=True)
    ]
    u, d = law.control(
        np.array(xs).T, np.zeros((10, 3)), np.tile(EIC_U, (3, 1)).T, np.array(diags).T,
        np.array(modes, float), np.array(since), t, np.array(prevs),
    )  # fmt: skip
    np.testing.assert_allclose(u, np.array([o[0] for o in one]).T, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(d, np.array([o[1] for o in one]).T, rtol=1e-12, atol=1e-15)


def test_lag_horizon_is_half_a_period_or_the_servo_constant():
    assert GyroLaw(P, period=0.02).lag_horizon == pytest.approx(0.01)
    assert GyroLaw(P, period=0.02, predict_lag=False).lag_horizon == 0.0
    assert GyroLaw(P, period=None, pivot_time_constant=0.003).lag_horizon == 0.003
    assert GyroLaw(P, period=None).continuous_memory is True


@pytest.mark.parametrize(
    "kwargs,match",
    [
        ({"moving_law": "D"}, r"moving_law must be one of \('C', 'Cbar'\), got 'D'"),
        ({"k_center": 0.0}, r"k_center must be > 0, got 0\.0"),
        ({"k_steer": -1.0}, r"k_steer must be > 0, got -1\.0"),
        ({"pivot_time_constant": math.inf}, r"pivot_time_constant must be > 0, got inf"),
        ({"k_center": "1"}, r"k_center must be > 0, got '1'"),
        ({"period": 0.0}, r"period"),
    ],
)
def test_bad_arguments_name_the_option_and_value(kwargs, match):
    with pytest.raises(ValueError, match=r"GyroBalancerController\." + match):
        GyroLaw(P, **kwargs)


@pytest.mark.parametrize("mode", [STATIONARY, TRANSITION])
@pytest.mark.parametrize("steer,u_psi_int", [(0.0, 0.5), (0.1, 0.5), (0.0, 0.0)])
def test_upright_at_standstill_every_output_is_finite_and_nothing_warns(mode, steer, u_psi_int):
    """At v = 0 the moving branch divides by zero (x / 0, and 0 / 0 when
    nothing asks for yaw); where() drops it, and the law says nothing about
    it. Upright (roll = 0) too."""
    import warnings

    law = GyroLaw(P, moving_law="Cbar")
    x = _state(steer=steer)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        u, d = law.control(x, np.zeros(10), EIC_U, _eic_diag(u_psi_int, 0.0), mode, 0.0, 1.0, 0.0)
    assert np.all(np.isfinite(u)) and np.all(np.isfinite(d))
    assert d[D["d_0"]] == d[D["d_bar_0"]] == d[D["u_psi_bar"]] == 0.0


def test_continuous_transition_ramp_floors_the_time_left_at_10_ms():
    """With period=None the ramp's time left is floored at 0.01 s, not more."""
    law = GyroLaw(P, switch=SwitchConfig(transition=2.5), period=None)
    x = _state(speed=1.5, steer=0.01)
    u, _ = law.control(x, np.zeros(10), EIC_U, _eic_diag(0, 0), TRANSITION, 0.0, 2.0, 0.0)
    assert u[1] == pytest.approx(-0.01 / 0.5, rel=1e-12)
    u, _ = law.control(x, np.zeros(10), EIC_U, _eic_diag(0, 0), TRANSITION, 0.0, 2.495, 0.0)
    assert u[1] == pytest.approx(-0.01 / 0.01, rel=1e-9)


def test_the_first_sample_from_a_pivot_at_rest_is_finite():
    law = GyroLaw(P, moving_law="C")
    inputs = _moving_inputs()
    out, memory = law(1e-6, inputs, np.zeros(1))
    assert np.all(np.isfinite(out["actuation"])) and np.isfinite(memory[0])
    assert out["actuation"][2] == pytest.approx(-P.gamma_w_max * law.period)  # one step toward -0.2


def test_the_ideal_continuous_pivot_keeps_no_memory():
    law = GyroLaw(P, moving_law="C", period=None, pivot_servo=False)
    inputs = _moving_inputs()
    out, memory = law(3.0, inputs, np.zeros(1))
    assert out["actuation"][2] == pytest.approx(-0.2) and memory[0] == 0.0


@pytest.mark.parametrize("period,offset", [(0.02, 1e-6), (None, 0.0)])
def test_drake_system_samples_the_law_after_the_others(period, offset):
    from bikebot_drake.controllers.gyro import GYRO_OFFSET, GyroBalancerController

    params = P.replace(m_b=40.0)
    system = GyroBalancerController(params, moving_law="Cbar", period=period, k_steer=3.0)
    assert isinstance(system.law, GyroLaw) and system.law.moving_law == "Cbar"
    assert system.law.params is params  # positional arguments reach the law too
    assert system.law.k_steer == 3.0 and system.period == period
    assert system.offset == offset and GYRO_OFFSET == 1e-6
    names = [system.get_input_port(i).get_name() for i in range(system.num_input_ports())]
    assert names == ["state", "reference", "eic_actuation", "eic_diagnostics", "mode"]


def test_the_law_keeps_its_settings_and_checks_the_orbit_against_its_period():
    from bikebot_drake.controllers.eic_laws import EicGains

    assert GyroLaw().params == BikebotParams()
    params, gains = P.replace(m_b=40.0), EicGains(a0=150.0)
    orbit = OrbitGains(energy_rate=30.0)  # too fast for a 0.1 s period: rate x period = 3
    law = GyroLaw(params, gains, orbit, period=0.1)
    assert law.params is params and law.gains is gains and law.orbit is orbit
    assert any("too fast for a 0.1 s controller period" in s for s in law.orbit_problems)
    assert not any("period" in s for s in GyroLaw(params, gains, orbit, period=None).orbit_problems)


def test_the_continuous_servo_time_constant_is_5_ms_by_default():
    """docs/gyro.md: "the servo's time constant ahead (tau = 5 ms by default)"."""
    assert GyroLaw(P, period=None).lag_horizon == 0.005

"""The bikebot-rider EIC: the 2-D BEM of Eq. (9), the internal law of Eq. (10),
the directional derivatives, and a short closed loop on the "8"."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bikebot_drake.controllers.eic_laws import EicGains
from bikebot_drake.loop.run import run
from bikebot_drake.params import BikebotParams
from bikebot_drake.plant import equations as eq
from bikebot_drake.rider import equations as req
from bikebot_drake.rider.eic import (
    BEM_RELATIVE_TOLERANCE,
    RiderBemInfeasibleError,
    RiderEicController,
    bem_derivatives,
    bem_residual,
    internal_law,
    rider_eic_control,
    solve_bem,
)
from bikebot_drake.rider.scenarios import RiderConfig
from bikebot_drake.rider.trunk import TrunkTorqueSeries

P = BikebotParams()
TOL = BEM_RELATIVE_TOLERANCE * P.m_b * P.g * P.h_b


def _inputs_with_root(roll, trunk, speed, yaw_rate_, pivot):
    """(u_psi, tau_h) for which q* = (roll, trunk) solves Eq. (9): row 1 fixes
    u_psi, row 2 then fixes tau_h (B_tau is invertible)."""
    F0 = bem_residual(P, roll, trunk, speed, yaw_rate_, 0.0, 0.0, pivot)
    B = req.input_matrix(P, roll, trunk)
    u_psi = -F0[0] / B[0, 1]
    return u_psi, -(F0[1] + B[1, 1] * u_psi)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    roll=st.floats(-0.6, 0.6),
    trunk=st.floats(-0.4, 0.4),
    speed=st.floats(0.6, 5.0),
    yaw_rate_=st.floats(-1.0, 1.0),
    pivot=st.floats(-1.2, 1.2),
)
def test_bem_roots_satisfy_eq_9(roll, trunk, speed, yaw_rate_, pivot):
    u_psi, tau = _inputs_with_root(roll, trunk, speed, yaw_rate_, pivot)
    q = solve_bem(P, speed, yaw_rate_, u_psi, tau, pivot)
    F = bem_residual(P, q[0], q[1], speed, yaw_rate_, u_psi, tau, pivot)
    assert np.all(np.abs(F) < TOL), F
    assert abs(q[0]) < np.pi / 2 and abs(q[0] + q[1]) < np.pi / 2
    # started at the known root's neighbourhood, Newton returns that root
    q2 = solve_bem(P, speed, yaw_rate_, u_psi, tau, pivot, guess=(roll + 0.01, trunk - 0.01))
    np.testing.assert_allclose(q2, [roll, trunk], atol=1e-9)


def test_bem_matches_riderless_bem_when_the_trunk_vanishes():
    from bikebot_drake.controllers.eic_laws import solve_bem as solve_bem_1d

    p = P.replace(m_h=1e-9)
    for speed, w, u in [(2.1, 0.35, 0.0), (3.0, -0.5, 0.4), (1.2, 0.2, -0.3)]:
        q = solve_bem(p, speed, w, u, 0.0, 0.3)
        assert q[0] == pytest.approx(float(solve_bem_1d(p, speed, w, u, 0.3)), abs=1e-7)


def test_relaxed_trunk_in_a_steady_turn_leans_with_the_apparent_gravity():
    # u_psi = 0, tau_h = 0: the trunk's own equation is that of a pendulum pinned
    # at S in the turning frame; both angles lean into the turn.
    q = solve_bem(P, 2.1, 0.35, 0.0, 0.0, 0.0)
    lean = np.arctan(2.1 * 0.35 / P.g)
    assert 0.5 * lean < q[0] < 1.5 * lean
    assert abs(q[1]) < 0.2 * lean  # nearly in line with the bike


@pytest.mark.parametrize(
    "args",
    [
        (2.0, 0.3, 0.0, -900.0, 0.0),  # more trunk torque than gravity can hold, either way
        (2.0, 0.0, 0.0, 900.0, 0.0),  # a trunk torque beyond what gravity can hold
    ],
)
def test_infeasible_bem_raises_a_clear_error(args):
    with pytest.raises(RiderBemInfeasibleError, match="no bikebot-rider balance equilibrium"):
        solve_bem(P, *args)


def test_bem_rejects_nan():
    with pytest.raises(ValueError, match="trunk_torque must be finite"):
        solve_bem(P, 2.0, 0.3, 0.0, float("nan"), 0.0)


def _state(seed):
    rng = np.random.default_rng(seed)
    x = np.zeros(11)
    x[3], x[4], x[5] = rng.uniform(1, 3), rng.uniform(-0.5, 0.5), rng.uniform(-0.3, 0.3)
    x[6], x[7], x[8] = rng.uniform(-0.3, 0.3), rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5)
    x[9], x[10] = rng.uniform(-0.3, 0.3), rng.uniform(-0.5, 0.5)
    return x, rng


@pytest.mark.parametrize("seed", range(5))
def test_internal_law_makes_q_accel_equal_v_int(seed):
    x, rng = _state(seed)
    q_e, dq_e, ddq_e = rng.uniform(-0.2, 0.2, 2), rng.uniform(-0.1, 0.1, 2), rng.uniform(-0.5, 0.5, 2)
    g = EicGains()
    # Eq. (10): both components
    u_psi, tau_h, v = internal_law(P, g, x, q_e, dq_e, ddq_e)
    rate = eq.steer_rate_for_yaw_accel(P, x[3], x[4], x[5], u_psi, x[6], x[7])
    np.testing.assert_allclose(
        req.roll_accels(P, x, np.array([0, rate, 0]), tau_h), v, rtol=1e-10, atol=1e-10
    )
    # measured trunk torque: the roll component only
    tau = rng.uniform(-30, 30)
    u_psi, tau_h, v = internal_law(P, g, x, q_e, dq_e, ddq_e, trunk_torque=tau)
    assert tau_h == tau
    rate = eq.steer_rate_for_yaw_accel(P, x[3], x[4], x[5], u_psi, x[6], x[7])
    assert req.roll_accels(P, x, np.array([0, rate, 0]), tau)[0] == pytest.approx(v[0], abs=1e-10)


def test_directional_derivatives_vanish_on_a_steady_turn_and_not_off_it():
    c = RiderConfig(radius=6.0, speed=2.1, start_offset=0.0)
    ref = c.trajectory().reference_vector(1.0)
    traj = c.trajectory()
    x = c.initial_state()
    # on the reference at t = 1 s, in the steady turn: q_e constant along N_ext
    s = traj.initial_state(1.0)
    x[0], x[1], x[2] = s["x"], s["y"], s["yaw"]
    q, dq, ddq, _, _ = bem_derivatives(P, EicGains(), x, ref, 0.0)
    assert np.all(np.abs(dq) < 1e-9) and np.all(np.abs(ddq) < 1e-8)
    # off the reference, q_e moves (tests/test_bem_derivatives.py checks the
    # values against extrapolated central differences along the flow)
    x[1] += 0.3
    x[2] += 0.05
    _, dq, ddq, _, _ = bem_derivatives(P, EicGains(), x, ref, 0.0)
    assert np.max(np.abs(dq)) > 1e-3 and np.max(np.abs(ddq)) > 1e-3


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(trunk="sideways"), "trunk must be one of"),
        (dict(trunk="eic", trunk_torque=float("nan")), "non-finite controller input: trunk_torque"),
    ],
)
def test_controller_law_bad_input(kwargs, match):
    c = RiderConfig(radius=6.0, speed=2.1)
    with pytest.raises(ValueError if "one of" in match else Exception, match=match):
        rider_eic_control(P, EicGains(), c.initial_state(), c.trajectory().reference_vector(0.0), **kwargs)


def test_controller_refuses_a_heavy_rider_and_a_bad_mode():
    with pytest.raises(ValueError, match="m_h = 200.0 kg"):
        RiderEicController(P.replace(m_h=200.0))
    with pytest.raises(ValueError, match="trunk must be one of"):
        RiderEicController(P, trunk="limp")


@pytest.mark.parametrize("trunk", ["passive", "eic", "replay"])
def test_closed_loop_on_the_eight_keeps_both_angles_near_their_bem(trunk, tmp_path):
    # The first 3 s of the R = 6 m "8" at 2.1 m/s from 0.1 m off the path: after 1.5 s
    # both angles stay near their BEM (the paper's Fig. 5c-d claim). The replay adds a
    # measured-like torque (2 N m at 1.3 Hz) to the trunk's PD law.
    csv = None
    if trunk == "replay":
        t = np.arange(0.0, 3.5, 0.01)
        TrunkTorqueSeries(t, 2.0 * np.sin(2 * np.pi * 1.3 * t)).save_csv(tmp_path / "tau.csv")
        csv = str(tmp_path / "tau.csv")
    c = RiderConfig(
        radius=6.0, speed=2.1, duration=3.0, trunk=trunk, series_csv=csv, start_offset=0.1, transient=1.5
    )
    r = run(config=c)
    m = r.metrics
    assert m["completed"], m["end_cause"]
    # A replayed torque moves the BEM, whose flow derivatives hold tau_h fixed, so the
    # angles lag it a little more (0.36 deg measured).
    bound = 0.5 if trunk == "replay" else 0.2
    assert m["roll_error_max_deg"] < bound, m
    assert m["trunk_error_max_deg"] < bound, m
    assert m["roll_max_deg"] > 2.0  # it is leaning into the turn, not trivially upright
    if trunk == "replay":
        assert m["trunk_torque_max_Nm"] > 1.0  # the replayed torque reached the trunk

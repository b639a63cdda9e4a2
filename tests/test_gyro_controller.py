"""GyroBalancerController and SwitchSupervisor in closed loop: the
supervisor's switch sequence, the pivot limits, Lemma 1 per step, and what
Table 1's flywheel does in the gyro scenarios."""

import math

import numpy as np
import pytest

from bikebot_drake.controllers.gyro import limit_pivot_rate
from bikebot_drake.controllers.gyro_laws import OrbitGains
from bikebot_drake.controllers.supervisor import MOVING, STATIONARY, TRANSITION, SwitchConfig, next_mode
from bikebot_drake.loop.run import run
from bikebot_drake.params import BikebotParams
from bikebot_drake.simulation import SimulationConfig
from bikebot_drake.trajectories import SpeedProfileLine

P = BikebotParams()
P2 = P.replace(omega_s=2 * P.omega_s)  # 11.3 N m s: holds a 2 deg orbit within Eq. (21)


def test_switch_sequence_on_a_speed_profile():
    cfg = SwitchConfig(v1=1.2, v2=1.9, transition=5.0)
    prof = SpeedProfileLine(speed=2.0, t_rest=2.0, t_accel=6.0, t_cruise=5.0, t_decel=6.0, t_rest_end=8.0)
    dt = 0.001
    t = np.arange(0, prof.duration, dt)
    v = prof.arc(t)[1]
    mode, since, armed, events = STATIONARY, 0.0, False, []
    for ti, vi in zip(t, v, strict=True):
        new, armed = next_mode(mode, vi, ti - since, armed, cfg)
        if new != mode:
            events.append((new, ti))
            mode, since = new, ti
    up = t[np.argmax(v > 1.2)]
    down = t[np.nonzero(v > 1.9)[0][-1] + 1]
    assert [e[0] for e in events] == [MOVING, TRANSITION, STATIONARY]
    assert events[0][1] == pytest.approx(up, abs=dt) and events[1][1] == pytest.approx(down, abs=dt)
    assert events[2][1] == pytest.approx(down + 5.0, abs=2 * dt)


def test_plain_threshold_would_chatter_and_the_armed_switch_does_not():
    cfg = SwitchConfig(v1=1.2, v2=1.9)
    # at 1.5 m/s, accelerating: moving, not yet armed, so no switch back
    assert next_mode(MOVING, 1.5, 0.1, False, cfg) == (MOVING, False)
    assert next_mode(MOVING, 1.96, 0.1, False, cfg) == (MOVING, True)  # above v2* + band
    assert next_mode(MOVING, 1.85, 0.1, True, cfg) == (TRANSITION, False)


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(v1=0.0), r"SwitchConfig\.v1 must be"),
        (dict(v2=-1.0), r"SwitchConfig\.v2 must be"),
        (dict(transition=-1.0), r"SwitchConfig\.transition must be a finite number >= 0"),
    ],
)
def test_bad_switch_config_raises(kwargs, match):
    with pytest.raises(ValueError, match=match):
        SwitchConfig(**kwargs)


def test_limit_pivot_rate():
    assert limit_pivot_rate(P, 0.0, 5.0, 0.0, 0.01) == pytest.approx(P.gamma_w_max * 0.01)
    # u_w^max is reachable only within 8 deg of the far stop (phi_w <= phi_w1 = -1.43 rad)
    assert limit_pivot_rate(P, -1.5, 100.0, 5.99, 0.01) == P.u_w_max
    assert limit_pivot_rate(P, 0.0, 100.0, 5.99, 0.01) == pytest.approx(5.99 - 0.06)  # braking toward f_wc
    assert limit_pivot_rate(P, P.phi_w_max, 1.0, 0.0, 0.01) == 0.0


#: s, the transition time of the switching fixture: 250.5 supervisor periods,
#: so that a timer one period early or late shows as a 10 ms shift instead of
#: hiding in the rounding of t - since >= T at a multiple of the period.
TRANSITION_S = 2.505
SUPERVISOR_PERIOD = 0.01


@pytest.fixture(scope="module")
def switching_feasible():
    return run(
        config=SimulationConfig(
            scenario="switching", speed=2.0, params=P2, switch=SwitchConfig(transition=TRANSITION_S)
        )
    )


def test_switching_goes_stationary_moving_stationary_within_limits(switching_feasible):
    r = switching_feasible
    m = r.metrics
    assert m["completed"] and not m["fell"]
    assert [(s["from"], s["to"]) for s in m["switches"]] == [
        ("stationary", "moving"),
        ("moving", "transition"),
        ("transition", "stationary"),
    ]
    assert m["switches"][0]["speed_mps"] == pytest.approx(1.2, abs=0.05)
    assert m["switches"][1]["speed_mps"] == pytest.approx(1.9, abs=0.05)
    moving = r.get("mode").round() == MOVING
    assert r.position_error()[moving].max() < 0.4  # Fig. 11's figure
    assert m["pivot_limits_respected"]
    assert np.abs(r.get("steer"))[r.get("mode").round() == STATIONARY][-100:].max() < math.radians(0.1)


def test_transition_lasts_its_configured_time_in_closed_loop(switching_feasible):
    # SwitchConfig: transition -> stationary once t - since >= transition, with
    # since the sample the transition was entered; sampled every 10 ms that is
    # the first sample at or after since + 2.505 s, i.e. 2.51 s later.
    sw = switching_feasible.metrics["switches"]
    assert [s["to"] for s in sw[1:]] == ["transition", "stationary"]
    dwell = sw[2]["time_s"] - sw[1]["time_s"]
    expected = math.ceil(TRANSITION_S / SUPERVISOR_PERIOD - 1e-9) * SUPERVISOR_PERIOD
    assert dwell == pytest.approx(expected, abs=0.25 * SUPERVISOR_PERIOD)


def test_transition_steering_ramps_linearly_to_zero_in_closed_loop(switching_feasible):
    # GyroLaw, transition: steer rate = -steer / (time remaining), i.e. the
    # steering goes to zero along a straight line in the transition time.
    r = switching_feasible
    sw = r.metrics["switches"]
    t0, t1 = sw[1]["time_s"], sw[2]["time_s"]
    inside = (r.t >= t0) & (r.t < t1)
    steer0 = r.get("steer")[np.argmax(r.t >= t0) - 1]
    assert abs(steer0) > 1e-6  # a ramp to follow: the bike leaves the moving mode steering
    frac = r.get("steer")[inside] / steer0
    line = 1.0 - (r.t[inside] - t0) / TRANSITION_S
    # within one sample's travel of the line (the law's first sample may lie
    # one log period before the logged switch)
    assert np.abs(frac - line).max() < 2 * SUPERVISOR_PERIOD / TRANSITION_S
    assert abs(r.get("steer")[np.argmax(r.t >= t1)]) < 1e-3 * abs(steer0)


@pytest.mark.parametrize(
    "params,amplitude_deg,roll0_deg,period",
    [
        (P2, 2.0, -1.2, 0.01),  # Fig. 10's orbit at 2x momentum
        (P2, 2.0, -1.2, None),  # the same, continuous, pivot rate through the servo
        (P, 0.8, -0.6, 0.01),  # a smaller orbit that Table 1's flywheel can hold
    ],
)
def test_stationary_loop_reaches_a_feasible_orbit(params, amplitude_deg, roll0_deg, period):
    # Settling time (docs/gyro.md): |E - E_d| / E_d below 10 % after 10 s, with the
    # default energy rate 1 1/s and centering rate 0.3 1/s; measured over 10-25 s.
    cfg = SimulationConfig(
        scenario="stationary",
        duration=25.0,
        params=params,
        roll0=math.radians(roll0_deg),
        orbit=OrbitGains(amplitude=math.radians(amplitude_deg)),
        period=period,
    )
    r = run(config=cfg)
    m = r.metrics
    assert m["completed"] and m["pivot_limits_respected"] and m["orbit_problems"] == []
    late = r.t >= 10.0
    E, E_d = r.get("energy")[late], r.get("energy_target")[late]
    assert np.max(np.abs(E - E_d) / E_d) < 0.10
    roll = np.degrees(r.get("roll")[late])
    assert 0.5 * (roll.max() - roll.min()) == pytest.approx(amplitude_deg, rel=0.10)


def test_predicting_the_hold_lag_removes_the_energy_offset(monkeypatch):
    # A held (lagging) gyro torque pumps energy into the roll: evaluated at the sampled
    # state, the orbit settles a few percent high; predicted half a period ahead, not.
    import bikebot_drake.controllers.gyro as gyro_module

    errors = {}
    for predict in (False, True):
        init = gyro_module.GyroLaw.__init__

        def patched(self, *a, _predict=predict, _init=init, **k):
            _init(self, *a, predict_lag=_predict, **k)

        monkeypatch.setattr(gyro_module.GyroLaw, "__init__", patched)
        r = run(config=SimulationConfig(scenario="stationary", duration=25.0, params=P2))
        monkeypatch.undo()
        late = r.t >= 10.0
        E, E_d = r.get("energy")[late], r.get("energy_target")[late]
        errors[predict] = float(np.mean((E - E_d) / E_d))  # signed: an excess is > 0
    assert errors[False] > 0.02  # lag pumps energy in
    assert abs(errors[True]) < 0.01


def test_unit_gains_do_not_reach_the_orbit_and_the_run_says_why():
    # kappa_1 = kappa_2 = 1: the centering is hundreds of 1/s, which holds v_g at zero.
    cfg = SimulationConfig(
        scenario="stationary", duration=20.0, params=P2, orbit=OrbitGains(kappa_1=1.0, kappa_2=1.0)
    )
    with pytest.warns(UserWarning, match="centering rate"):
        r = run(config=cfg)
    assert r.metrics["orbit_energy_error"] > 0.3
    assert any("centering rate" in p for p in r.metrics["orbit_problems"])


def test_table_1_flywheel_cannot_hold_the_release_at_minus_1_2_deg():
    # -1.2 deg is beyond the 1.06 deg orbit Table 1's flywheel can hold (docs/gyro.md).
    with pytest.warns(UserWarning, match="beyond what this flywheel"):
        r = run(config=SimulationConfig(scenario="stationary", duration=10.0))
    assert r.metrics["fell"] and r.metrics["sim_time_s"] < 5.0
    assert r.metrics["pivot_limits_respected"]


def test_cbar_tracks_like_c_and_keeps_lemma_1_where_the_pivot_follows_its_command():
    base = SimulationConfig(scenario="circle", radius=4.0, speed=2.6, duration=20.0)
    c, cbar = run(config=base), run(config=base.replace(controller="Cbar"))
    assert c.metrics["completed"] and cbar.metrics["completed"]
    assert cbar.metrics["pivot_limits_respected"] and np.abs(cbar.get("pivot")).max() > 0  # the gyro acts
    d0, db = cbar.get("d_0"), cbar.get("d_bar_0")
    follows = np.abs(cbar.get("u_w") - cbar.get("u_w_cmd")) < 1e-9
    assert np.all(np.abs(db[follows]) <= np.abs(d0[follows]) + 1e-9)  # Lemma 1
    # where gamma_w^max holds the pivot back, the applied u_w is not u_w^0 and the
    # lemma's premise fails; that share is small
    assert np.mean(np.abs(db) > np.abs(d0) + 1e-9) < 0.05


def test_cbar_keeps_lemma_1_at_every_step_where_any_admissible_pivot_rate_can():
    # Lemma 1 assumes u_w = u_w^0. The pivot's rate can change by at most
    # gamma_w^max dt per step; where that stops it, the applied rate must still be
    # the best one: if |d-bar_0| > |d_0|, then no rate in the admissible interval
    # (Eq. 21 bounds and the acceleration limit) satisfies the lemma either.
    from bikebot_drake.controllers.eic_laws import DIAGNOSTIC_NAMES
    from bikebot_drake.controllers.gyro import GyroLaw
    from bikebot_drake.controllers.gyro_laws import gyro_yaw_accel_equivalent, pivot_rate_bounds

    ctl = GyroLaw(P, moving_law="Cbar")
    rng = np.random.default_rng(11)
    step = P.gamma_w_max * ctl.period
    violations = 0
    for _ in range(3000):
        x = np.zeros(9)
        x[3], x[5] = rng.uniform(1.5, 4.0), rng.uniform(-0.4, 0.4)  # speed, steer
        x[6], x[7], x[8] = rng.uniform(-0.3, 0.3), rng.uniform(-1, 1), rng.uniform(-1.5, 1.5)
        d = dict.fromkeys(DIAGNOSTIC_NAMES, 0.0)
        d["u_psi_ext"], d["u_psi_int"] = rng.normal(0, 3), rng.normal(0, 6)
        u_prev = rng.uniform(-P.u_w_max, P.u_w_max)
        _, diag = ctl.control(
            x, np.zeros(10), np.zeros(3), [d[k] for k in DIAGNOSTIC_NAMES], MOVING, 0, 0, u_prev
        )
        _, u_w, d_0, d_bar = diag[:4]
        if abs(d_bar) <= abs(d_0) + 1e-9:
            continue
        violations += 1
        lo, hi = pivot_rate_bounds(P, x[8])
        a, b = max(lo, u_prev - step), min(hi, u_prev + step)
        G = gyro_yaw_accel_equivalent(P, x, 1.0)
        # rates with |d_0 - G u| <= |d_0|: G u between 0 and 2 d_0
        lemma_lo, lemma_hi = sorted((0.0, 2 * d_0 / G))
        assert a > b or b < lemma_lo - 1e-9 or a > lemma_hi + 1e-9, (u_w, a, b, lemma_lo, lemma_hi)
    assert violations > 0  # the case exists, so the check above ran


def test_switching_config_must_cruise_above_both_thresholds():
    with pytest.raises(ValueError, match=r"switching scenario must cruise above v1\* = 1\.2 and v2\* = 1\.9"):
        SimulationConfig(scenario="switching", speed=1.6)


def test_below_v1_the_moving_mode_hands_back_even_unarmed():
    assert next_mode(MOVING, 1.0, 3.0, False, SwitchConfig()) == (TRANSITION, False)


def test_cbar_tracking_logs_no_phantom_switch_and_keeps_low_speed_an_error():
    r = run(config=SimulationConfig(scenario="line", controller="Cbar", duration=2.0, transient=0.5))
    assert r.metrics["switches"] == [] and np.all(r.get("mode") == MOVING)
    from bikebot_drake.loop.build import build_diagram

    _, h = build_diagram(SimulationConfig(scenario="line", controller="Cbar"))
    assert h["controller"].law.on_low_speed == "raise"


def test_compare_marks_runs_that_did_not_finish_as_not_comparable():
    from bikebot_drake.scenarios.compare import markdown_table

    done = {
        "integrated_error_m_s": 1.0,
        "peak_error_m": 0.1,
        "end_cause": "duration reached",
        "pivot_max_deg": 0.0,
        "gyro_active_fraction": 0.0,
    }
    fell = dict(done, integrated_error_m_s=None, peak_error_m=None, end_cause="fell")
    row = {
        "scenario": "line",
        "radius_m": None,
        "speed_mps": 2.6,
        "C": done,
        "Cbar": fell,
        "cbar_smaller_integrated": None,
        "cbar_smaller_peak": None,
    }
    assert "not comparable (C: duration reached; C-bar: fell)" in markdown_table([row])


def test_compare_writes_side_by_side_figures_of_the_same_start(tmp_path):
    from bikebot_drake.scenarios.compare import compare_c_cbar

    base = SimulationConfig(transient=2.0)
    # its two runs in this process: the rows and the figure do not depend on the engine, and
    # `bikebot compare` completing on a local cluster of its own is test_cli_exit_status.py's
    rows = compare_c_cbar(
        speed=2.6,
        duration=6.0,
        sensors="ideal",
        base=base,
        figure_dir=tmp_path,
        cases=(("circle", 4.0),),
        scheduler="in-process",
    )
    (row,) = rows
    assert row["C"]["pivot_max_deg"] == 0.0  # C keeps the pivot centred
    assert row["Cbar"]["gyro_active_fraction"] > 0  # C-bar uses it
    stem = tmp_path / "compare_circle_R4"
    assert all(stem.with_suffix(ext).stat().st_size > 1000 for ext in (".png", ".pdf", ".svg"))
    assert row["figure"] == str(stem.with_suffix(".png"))


def test_the_pivot_takes_one_acceleration_limited_step_at_the_start():
    # Initialisation and the first periodic update (1 us later) both run the law;
    # within the first period the applied rate may still differ from the pivot at
    # rest by at most gamma_w^max * period.
    from pydrake.systems.analysis import Simulator

    from bikebot_drake.loop.build import build_diagram

    cfg = SimulationConfig(scenario="stationary", duration=1.0, params=P2)
    diagram, h = build_diagram(cfg)
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    h["plant"].GetMyMutableContextFromRoot(ctx).SetContinuousState(cfg.initial_state())
    sim.AdvanceTo(0.005)
    gyro = h["gyro"]
    u_w = gyro.GetOutputPort("actuation").Eval(gyro.GetMyContextFromRoot(ctx))[2]
    assert 0 < abs(u_w) <= P2.gamma_w_max * cfg.period + 1e-12

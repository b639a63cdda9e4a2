"""v1* and v2* as functions of their stated criteria (issue 13.3)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bikebot_drake.analysis import roa
from bikebot_drake.analysis.switching_speeds import (
    SwitchCriteria,
    capacity_crossing_speed,
    choose_switch_speeds,
    steering_torque_curve,
    v1_against_margin,
    v2_against_ratio,
)
from bikebot_drake.params import BikebotParams
from bikebot_drake.plant import equations as eq

P = BikebotParams()


@pytest.mark.parametrize("ratio", [0.5, 1.0, 2.0])
@pytest.mark.parametrize("steer_deg", [10.0, 20.0])
def test_v2_is_where_tau_s_is_the_ratio_times_the_gyro_by_hand(ratio, steer_deg):
    """tau_s(v, phi) = ratio I_z omega_s u_w^max solved for v by hand (Table 1)."""
    cap = ratio * 0.036 * 1500 * 2 * math.pi / 60 * 6.0
    d = math.radians(steer_deg)
    v = math.sqrt((cap * 1.1 / (51 * math.tan(d)) + 9.8 * 0.06 * 0.27) / (0.64 * math.cos(math.radians(20))))
    assert capacity_crossing_speed(P, d, ratio) == pytest.approx(v, rel=1e-9)


def test_v2_rises_with_the_ratio_and_falls_with_the_steering_angle():
    rows = v2_against_ratio(P, [0.5, 1.0, 2.0], np.radians([10.0, 20.0, 30.0]))
    by_steer = {}
    for r in rows:
        by_steer.setdefault(r["steer_limit_deg"], []).append(r["v2_mps"])
    for vs in by_steer.values():
        assert np.all(np.diff(vs) > 0)
    assert np.all(np.diff([by_steer[s][1] for s in sorted(by_steer)]) < 0)
    # a ratio no speed up to v_max reaches is None, not a number
    assert v2_against_ratio(P, [1e4], [math.radians(5)])[0]["v2_mps"] is None


def _region(speed, half_roll_deg):
    cfg = roa.RoaConfig(speed=speed, grid=41, roll_max=math.radians(10), roll_rate_max=math.radians(30))
    rolls, rates = cfg.axes()
    R, W = np.meshgrid(rolls, rates)
    mask = (np.abs(R) < math.radians(half_roll_deg)) & (np.abs(W) < math.radians(25))
    return roa.RoaResult(cfg, rolls, rates, mask, 0.0, 0.0, 0.0)


def test_v1_against_margin_is_choose_switch_speeds_at_each_margin_and_grows():
    regions = {v: _region(v, 2.0 * v) for v in (0.6, 0.8, 1.0, 1.2, 1.6, 2.0, 2.4)}
    gyro = _region(0.6, 10.0)
    crit = SwitchCriteria()
    margins = np.radians([0.0, 0.5, 1.0, 2.0, 3.0, 5.0])
    rows = v1_against_margin(P, regions, crit, margins)
    for m, row in zip(margins, rows, strict=True):
        c = SwitchCriteria(margin_roll=float(m))
        assert row["v1_star_mps"] == choose_switch_speeds(P, regions, gyro, c)["v1_star_mps"]
        assert row["stationary_set_amplitude_deg"] == pytest.approx(1.0 + math.degrees(m))
    v1 = [r["v1_star_mps"] for r in rows if r["v1_star_mps"] is not None]
    assert np.all(np.diff(v1) >= 0) and v1[-1] > v1[0]
    assert rows[-1]["v1_star_mps"] is None  # a 6 deg set fits no region here (the largest holds 4.8 deg)


def test_the_summary_states_the_criteria_it_used():
    regions = {v: _region(v, 3.0 * v) for v in (0.8, 1.2, 1.6, 2.0)}
    crit = SwitchCriteria(torque_ratio=1.5, steer_limit=math.radians(30))
    out = choose_switch_speeds(P, regions, _region(0.6, 10.0), crit)
    c2 = out["v2_criterion"]
    assert c2["torque_ratio"] == 1.5 and c2["steer_limit_deg"] == pytest.approx(30.0)
    tau = float(steering_torque_curve(P, out["v2_star_mps"], crit.steer_limit))
    assert tau == pytest.approx(1.5 * float(eq.gyro_torque_capacity(P)), rel=1e-9)
    assert c2["steering_torque_at_v2_Nm"] == pytest.approx(tau, rel=1e-9)
    assert out["v1_criterion"]["stationary_set_amplitude_deg"] == pytest.approx(2.0)


@pytest.mark.parametrize("value", [0.0, -1.0, math.inf])
def test_bad_torque_ratio_names_the_field(value):
    with pytest.raises(ValueError, match="SwitchCriteria.torque_ratio"):
        SwitchCriteria(torque_ratio=value)


def test_figure_draws_the_summary_values():
    pytest.importorskip("matplotlib")
    import matplotlib

    matplotlib.use("Agg")
    from bikebot_drake.viz.switching_speeds import plot_switching_criteria

    regions = {v: _region(v, 2.0 * v) for v in (0.8, 1.2, 1.6, 2.0)}
    crit = SwitchCriteria()
    summary = {
        **choose_switch_speeds(P, regions, _region(0.6, 10.0), crit),
        "paper_v1_star_mps": 1.2,
        "paper_v2_star_mps": 1.9,
        "v1_star_vs_margin": v1_against_margin(P, regions, crit, np.radians([0.0, 1.0, 2.0])),
        "v2_star_vs_ratio": v2_against_ratio(P, [0.5, 1.0, 2.0], np.radians([10.0, 20.0])),
    }
    fig = plot_switching_criteria(summary)
    a, b = fig.axes
    first = a.get_lines()[0]
    want = [r["v1_star_mps"] for r in summary["v1_star_vs_margin"] if r["v1_star_mps"] is not None]
    np.testing.assert_allclose(first.get_ydata(), want)
    curve20 = [ln for ln in b.get_lines() if "20 deg" in ln.get_label()][0]
    want20 = [r["v2_mps"] for r in summary["v2_star_vs_ratio"] if r["steer_limit_deg"] == pytest.approx(20)]
    np.testing.assert_allclose(curve20.get_ydata(), want20)


def test_roa_json_keeps_the_speeds_and_adds_the_criteria_used():
    """summarize (the `bikebot roa --json` document) on synthetic regions."""
    import json

    from bikebot_drake.analysis import roa_study

    speeds = [0.8, 1.2, 1.6, 2.0]
    records = {f"eic_v{v:.3f}": {"roa": _region(v, 3.0 * v).to_dict()} for v in speeds}
    records["gyro_v0.000"] = {"roa": _region(0.6, 10.0).to_dict()}
    crit = SwitchCriteria(torque_ratio=0.5, margin_roll=math.radians(2.0))
    items = [roa.RoaConfig(speed=v, grid=41) for v in speeds]
    s = json.loads(json.dumps(roa_study.summarize(speeds, items, records, crit, P)))
    want = choose_switch_speeds(P, {v: _region(v, 3.0 * v) for v in speeds}, _region(0.6, 10.0), crit)
    assert s["v1_star_mps"] == want["v1_star_mps"] and s["v2_star_mps"] == pytest.approx(want["v2_star_mps"])
    assert s["v2_criterion"]["torque_ratio"] == 0.5 and s["criteria"]["torque_ratio"] == 0.5
    assert s["v1_criterion"]["margin_deg"] == pytest.approx(2.0)
    at_margin = [r for r in s["v1_star_vs_margin"] if r["margin_deg"] == pytest.approx(2.0)]
    assert at_margin[0]["v1_star_mps"] == s["v1_star_mps"]
    at_ratio = [
        r
        for r in s["v2_star_vs_ratio"]
        if r["torque_ratio"] == 0.5 and r["steer_limit_deg"] == pytest.approx(20.0)
    ]
    assert at_ratio[0]["v2_mps"] == pytest.approx(s["v2_star_mps"])

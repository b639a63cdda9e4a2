"""analysis/handover.py beyond tests/test_handover.py: the region's area and
axes from its map, the limits of a release state at their exact values, a
batch against the same states one at a time, every field of a hand-over
state, and every field of the study's JSON against the functions it is
made of (small grids, short horizons, a logged run instead of a simulation)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import bikebot_drake.loop.run as loop_run
from bikebot_drake.analysis import handover as ho
from bikebot_drake.analysis import roa
from bikebot_drake.params import BikebotParams
from bikebot_drake.simulation import SimulationConfig

P2 = BikebotParams().replace(omega_s=314.16)
CFG = roa.RoaConfig(speed=0.0, controller="gyro", grid=5, horizon=1.0, params=P2)


def test_region_area_fraction_and_axes_follow_from_its_map():
    r = ho.gyro_region(CFG, math.radians(20.0), 0.5)
    n = CFG.grid
    assert r.recovered.shape == (n, n) and r.recovered.dtype == bool
    assert r.recovered.any() and not r.recovered.all()
    np.testing.assert_allclose(r.rolls, np.linspace(-CFG.roll_max, CFG.roll_max, n), rtol=1e-12)
    np.testing.assert_allclose(
        r.roll_rates, np.linspace(-CFG.roll_rate_max, CFG.roll_rate_max, n), rtol=1e-12
    )
    cell = (2 * math.degrees(CFG.roll_max) / (n - 1)) * (2 * math.degrees(CFG.roll_rate_max) / (n - 1))
    assert r.area_deg2_per_s == pytest.approx(r.recovered.sum() * cell, rel=1e-12)
    assert r.fraction == pytest.approx(r.recovered.sum() / n**2, rel=1e-12)
    assert r.config is CFG and r.wall_s >= 0
    # at (0, 0) the same area as sampled_roa's, computed there
    a, b = roa.sampled_roa(CFG), ho.gyro_region(CFG)
    assert b.area_deg2_per_s == pytest.approx(a.area_deg2_per_s, rel=1e-12)
    assert b.fraction == pytest.approx(a.fraction, rel=1e-12)


def test_a_batch_of_release_states_is_each_state_run_alone():
    cfg = CFG.replace(horizon=0.3)
    rolls = np.radians([1.0, -0.5, 2.0])
    pivots = np.radians([10.0, -30.0, 0.0])
    rates = np.array([0.5, -1.0, 0.0])
    batch = ho.handover_outcome(cfg, rolls, 0.02, pivots, rates)
    assert batch.final_state.shape[1] == 3
    for i in range(3):
        one = ho.handover_outcome(cfg, rolls[i], 0.02, pivots[i], rates[i])
        np.testing.assert_allclose(batch.final_state[:, i], one.final_state[:, 0], rtol=1e-12, atol=1e-15)
        assert batch.recovered[i] == one.recovered[0]
    # the release state: roll, roll rate and pivot as given, at rest otherwise
    start = ho.handover_outcome(cfg.replace(horizon=cfg.period), rolls, 0.02, pivots, 0.0)
    np.testing.assert_allclose(start.final_state[6], rolls, atol=0.02 * cfg.period * 1.5)
    np.testing.assert_allclose(start.final_state[8], pivots, atol=P2.gamma_w_max * cfg.period**2)


def test_the_limits_of_a_release_state_are_inclusive_and_two_sided():
    p = P2
    ho.handover_outcome(CFG.replace(horizon=CFG.period), 0.0, 0.0, [p.phi_w_max, -p.phi_w_max], 0.0)
    ho.handover_outcome(CFG.replace(horizon=CFG.period), 0.0, 0.0, 0.0, [p.u_w_max, -p.u_w_max])
    over = math.nextafter(p.phi_w_max, 2.0)
    for pivot in (over, -over):
        with pytest.raises(ValueError) as e:
            ho.handover_outcome(CFG, 0.0, 0.0, [0.0, pivot], 0.0)
        assert str(e.value) == f"pivot: |phi_w| must be <= phi_w^max = {p.phi_w_max:g} rad"
    over = math.nextafter(p.u_w_max, 10.0)
    for rate in (over, -over):
        with pytest.raises(ValueError) as e:
            ho.handover_outcome(CFG, 0.0, 0.0, 0.0, [0.0, rate])
        assert str(e.value) == f"pivot_rate: |u_w| must be <= u_w^max = {p.u_w_max:g} rad/s"
    eic = roa.RoaConfig(speed=2.0, grid=3)
    msg = "the hand-over region is the gyro's: RoaConfig.controller must be 'gyro', got 'eic'"
    for call in (lambda: ho.handover_outcome(eic, 0.0, 0.0, 0.0, 0.0), lambda: ho.handover_study(eic, {})):
        with pytest.raises(ValueError) as e:
            call()
        assert str(e.value) == msg


class _Run:
    """A logged switching run: stationary -> moving -> transition -> stationary,
    the mode logged as floats a little off the integers."""

    def __init__(self):
        n = 8
        self.t = 0.5 + np.arange(n) * 0.01
        self.metrics = {"end_cause": "fell"}
        self.s = {
            "mode": np.array([0, 1e-9, 1 - 1e-9, 1, 2 + 1e-9, 2, -1e-9, 0]),
            "speed": 0.1 + np.arange(n) * 0.2,
            "steer": np.radians(np.arange(n) * -2.0),
            "roll": np.radians(np.arange(n) * 0.5),
            "roll_rate": np.radians(np.arange(n) * -1.0),
            "pivot": np.radians(np.arange(n) * 3.0),
            "pivot_rate": np.arange(n) * 0.1 - 0.3,
        }

    def get(self, name):
        return self.s[name]


def test_each_field_of_a_handover_state_is_the_sample_after_the_switch():
    r = _Run()
    states = ho.handover_states(r)
    assert [(s["from"], s["to"]) for s in states] == [
        ("stationary", "moving"), ("moving", "transition"), ("transition", "stationary")]  # fmt: skip
    for s, i in zip(states, (2, 4, 6), strict=True):
        assert s == {
            "time_s": pytest.approx(r.t[i]),
            "from": s["from"],
            "to": s["to"],
            "speed_mps": pytest.approx(r.s["speed"][i]),
            "steer_deg": pytest.approx(-2.0 * i),
            "roll_deg": pytest.approx(0.5 * i),
            "roll_rate_deg_s": pytest.approx(-1.0 * i),
            "pivot_deg": pytest.approx(3.0 * i),
            "pivot_rate_rad_s": pytest.approx(0.1 * (i - 1) - 0.3),
        }
        assert all(type(v) in (float, str) for v in s.values())
    assert ho.handover_states(_steady()) == []


def _steady():
    r = _Run()
    r.s["mode"] = np.ones(8)
    return r


def test_the_study_is_its_regions_and_its_runs_handovers(monkeypatch):
    sim = SimulationConfig(scenario="switching", speed=2.1, controller="Cbar", sensors="paper", params=P2,
                           seed=7)  # fmt: skip
    asked = []
    monkeypatch.setattr(loop_run, "run", lambda config: asked.append(config) or _Run())
    cfg = CFG.replace(roll_tol=math.radians(1.5), rate_tol=math.radians(2.5), period=0.02)
    pivots, rates = (-20.0, 20.0), (-0.5, 0.5)
    study = ho.handover_study(cfg, {"a": sim}, pivots_deg=pivots, pivot_rates=rates)
    # the regions: pivot rate outer, pivot angle inner, each gyro_region's
    order = [(pr, pd) for pr in rates for pd in pivots]
    assert [(g["pivot_rate_rad_s"], g["pivot_deg"]) for g in study["regions"]] == order
    for g in study["regions"]:
        r = ho.gyro_region(cfg, math.radians(g["pivot_deg"]), g["pivot_rate_rad_s"])
        assert g["recovered"] == r.recovered.astype(int).tolist()
        assert g["area_deg2_per_s"] == pytest.approx(r.area_deg2_per_s)
        assert g["fraction"] == pytest.approx(r.fraction)
    # point symmetry (tests/test_handover.py) seen through the study's maps
    first, last = (np.array(study["regions"][k]["recovered"]) for k in (0, 3))
    np.testing.assert_array_equal(first, last[::-1, ::-1])
    assert study["omega_s_rad_s"] == 314.16
    assert study["momentum_N_m_s"] == pytest.approx(P2.I_z * 314.16)
    assert (study["grid"], study["horizon_s"], study["period_s"]) == (5, 1.0, 0.02)
    assert study["criterion"] == {"roll_tol_deg": pytest.approx(1.5), "rate_tol_deg_s": pytest.approx(2.5)}
    np.testing.assert_allclose(study["rolls_deg"], np.linspace(-3.0, 3.0, 5), rtol=1e-12)
    np.testing.assert_allclose(study["roll_rates_deg_s"], np.linspace(-10.0, 10.0, 5), rtol=1e-12)
    assert asked == [sim]
    rec = study["runs"]["a"]
    assert {k: v for k, v in rec.items() if k != "handovers"} == {
        "controller": "Cbar", "sensors": "paper", "seed": 7, "omega_s_rad_s": 314.16,
        "end_cause": "fell"}  # fmt: skip
    hs = rec["handovers"]
    assert "recovers" not in hs[0]  # stationary -> moving: the EIC takes over
    for h in hs[1:]:
        one = ho.handover_outcome(cfg, math.radians(h["roll_deg"]), math.radians(h["roll_rate_deg_s"]),
                                  math.radians(h["pivot_deg"]), h["pivot_rate_rad_s"])  # fmt: skip
        assert h["recovers"] is bool(one.recovered[0])
    assert {k: v for k, v in hs[1].items() if k != "recovers"} == ho.handover_states(_Run())[1]


def test_consecutive_switches_each_name_the_mode_just_before():
    r = _Run()
    r.s["mode"] = np.array([0, 0, 1, 2, 0, 1, 1, 1], float)
    states = ho.handover_states(r)
    want = [("stationary", "moving"), ("moving", "transition"), ("transition", "stationary")]
    assert [(s["from"], s["to"]) for s in states] == [*want, ("stationary", "moving")]
    # the rate held at the sample before each switch: 0.1 i - 0.3 at i = 1, 2, 3, 4
    np.testing.assert_allclose([s["pivot_rate_rad_s"] for s in states], [-0.2, -0.1, 0.0, 0.1], atol=1e-12)

"""analysis/roa_study.py without its regions' simulations: the parsing and
checks of its options (each error naming the option and the value), the
items and their keys, the certificate's fields from a stand-in set (its
area against the boundary polygon's), one item computed from its payload,
the study's bookkeeping through a stand-in engine (the store, the order of
the tasks, the interrupted study's partial JSON, the report lines) and the
summary's rows. The regions themselves are tests/test_roa.py's."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from bikebot_drake.analysis import roa_study as rs
from bikebot_drake.analysis import sos, sos_gyro
from bikebot_drake.analysis.roa import RoaConfig, RoaResult
from bikebot_drake.analysis.switching_speeds import SwitchCriteria
from bikebot_drake.controllers.eic_laws import V_MIN
from bikebot_drake.params import BikebotParams

P = BikebotParams()

# -- parse_speeds ------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "want"),
    [
        ("0.1:0.3:0.1", [0.1, 0.2, 0.3]),  # 0.30000000000000004 rounded; the stop included
        ("1:1:0.5", [1.0]),
        ("1:2.2:0.5", [1.0, 1.5, 2.0]),
        ("2, 1.5,,3", [2.0, 1.5, 3.0]),
        ("0.7", [0.7]),
    ],
)
def test_parse_speeds_values(text, want):
    got = rs.parse_speeds(text)
    assert got.tolist() == want


@pytest.mark.parametrize(
    ("text", "why"),
    [
        ("2:1:0.5", "empty or reversed range (need STOP >= START, STEP > 0)"),
        ("1:2:0", "empty or reversed range (need STOP >= START, STEP > 0)"),
        ("1:2:-1", "empty or reversed range (need STOP >= START, STEP > 0)"),
        ("fast", "expected START:STOP:STEP or a comma list of m/s"),
        ("1:2", "expected START:STOP:STEP or a comma list of m/s"),
        (",", "no speeds"),
        ("0,1", "speeds must be finite and > 0 m/s"),
        ("-1:1:0.5", "speeds must be finite and > 0 m/s"),
        ("1,inf", "speeds must be finite and > 0 m/s"),
        ("1,2,1.0000000001", "1 m/s is given more than once"),
        ("1,3,2,3", "3 m/s is given more than once"),
    ],
)
def test_parse_speeds_errors_name_the_option_and_the_text(text, why):
    with pytest.raises(ValueError) as e:
        rs.parse_speeds(text)
    assert str(e.value) == f"--speeds {text!r}: {why}"


# -- the items ---------------------------------------------------------------------


def test_study_items_are_the_runnable_eic_speeds_then_the_gyro():
    speeds = [0.3, V_MIN, 1.25, P.v_max]
    items = rs.study_items(speeds, grid=5, horizon=2.5, params=P, period=0.02)
    assert [(c.controller, c.speed) for c in items] == [
        ("eic", V_MIN), ("eic", 1.25), ("eic", P.v_max), ("gyro", 0.0)]  # fmt: skip
    assert all((c.grid, c.horizon, c.period, c.params) == (5, 2.5, 0.02, P) for c in items)
    assert [rs.item_key(c) for c in items][1:] == ["eic_v1.250", f"eic_v{P.v_max:.3f}", "gyro_v0.000"]
    with pytest.raises(ValueError) as e:
        rs.study_items([1.0, P.v_max + 0.5], grid=3, horizon=1.0, params=P)
    assert str(e.value) == f"--speeds: {P.v_max + 0.5:g} m/s is above the bike's v_max = {P.v_max:g} m/s"
    # the default bike is Table 1's
    assert rs.study_items([1.0], grid=3, horizon=1.0)[0].params == BikebotParams()


# -- SosSettings ---------------------------------------------------------------------


@pytest.mark.parametrize(
    ("fields", "option", "why"),
    [
        ({"model": "exact"}, "model", "must be one of taylor, fitted"),
        ({"samples": 0}, "samples", "must be an integer >= 1 (states)"),
        ({"samples": 2.0}, "samples", "must be an integer >= 1 (states)"),
        ({"iterations": -1}, "iterations", "must be an integer >= 0 (V steps)"),
        ({"iterations": 1.0}, "iterations", "must be an integer >= 0 (V steps)"),
        ({"remainder_form": "cubic"}, "remainder-form", "must be one of quartic, quadratic, V"),
        ({"extra_orders": 7}, "extra-orders", "must be an integer from 0 to 6 (Taylor orders)"),
        ({"extra_orders": -1}, "extra-orders", "must be an integer from 0 to 6 (Taylor orders)"),
        ({"extra_orders": 1.0}, "extra-orders", "must be an integer from 0 to 6 (Taylor orders)"),
        ({"level_max": 0.0}, "level-max", "must be a finite number > 0 (level of V)"),
        ({"level_max": math.inf}, "level-max", "must be a finite number > 0 (level of V)"),
        ({"level_max": "1"}, "level-max", "must be a finite number > 0 (level of V)"),
        ({"scenario": -1}, "scenario", "must be an integer >= 0 (states)"),
        ({"scenario": 1.0, "model": "fitted"}, "scenario", "must be an integer >= 0 (states)"),
        ({"scenario": 5}, "scenario", "applies to --sos-model fitted only"),
        ({"weights": "yes"}, "weights", "must be one of auto, on, off"),
        ({"weights": "on", "remainder_form": "V"}, "weights",
         "applies to --sos-remainder-form quartic with --sos-extra-orders >= 1"),
        ({"weights": "on", "extra_orders": 0}, "weights",
         "applies to --sos-remainder-form quartic with --sos-extra-orders >= 1"),
    ],
)  # fmt: skip
def test_sos_settings_errors_name_the_option_and_the_value(fields, option, why):
    with pytest.raises(ValueError) as e:
        rs.SosSettings(**fields)
    value = fields["weights" if option == "weights" else option.replace("-", "_")]
    assert str(e.value) == f"--sos-{option} {value!r}: {why}"


def test_sos_settings_accept_their_limits_and_derive_weights_split_and_steps():
    for ok in ({"samples": 1}, {"iterations": 0}, {"extra_orders": 0}, {"extra_orders": 6},
               {"level_max": 1e-9}, {"level_max": 2}, {"scenario": 3, "model": "fitted"},
               {"weights": "on"}):  # fmt: skip
        rs.SosSettings(**ok)
    assert rs.SosSettings().use_weights is True  # auto: quartic with extra orders
    assert rs.SosSettings(extra_orders=0).use_weights is False
    assert rs.SosSettings(remainder_form="quadratic").use_weights is False
    assert rs.SosSettings(weights="off").use_weights is False
    assert rs.SosSettings(weights="on").use_weights is True
    assert rs.SosSettings().direction_split == ((2, 3, 4, 5), 1)
    assert rs.SosSettings(split=" cross , roll_rate:4 ").direction_split == ((1, 7), 4)
    assert rs.SosSettings(split=" none ").direction_split is None
    assert [rs.SosSettings(model=m).v_steps for m in rs.SOS_MODELS] == [0, 1]
    assert rs.SosSettings(model="fitted", iterations=0).v_steps == 0
    assert rs.SosSettings(iterations=3).v_steps == 3
    s = rs.SosSettings(samples=7, split="none")
    assert s.to_dict() == {f.name: getattr(s, f.name) for f in dataclasses.fields(s)}
    assert rs.SosSettings(**s.to_dict()) == s


@pytest.mark.parametrize(
    "split", ["pitch:1", "steer", "steer:0", "steer:5", "steer,steer:1", "steer:x", ":1", 3]
)
def test_a_bad_split_is_refused_naming_it(split):
    with pytest.raises(ValueError) as e:
        rs.SosSettings(split=split)
    assert str(e.value).startswith(f"--sos-split {split!r}: must be NAMES:N, NAMES a comma list of along, ")
    assert str(e.value).endswith("and N an integer 1 to 4, or none")


def test_sos_settings_from_what_the_command_gives():
    assert rs.sos_settings(False) is None and rs.sos_settings(None) is None
    assert rs.sos_settings(True) == rs.SosSettings()
    s = rs.SosSettings(samples=3)
    assert rs.sos_settings(s) is s
    assert rs.sos_settings({"samples": 3}) == s


# -- the certificate of an item ------------------------------------------------------


def _region(cfg, cells=4):
    n = cfg.grid
    rec = np.zeros((n, n), bool)
    rec.flat[:cells] = True
    rolls = np.linspace(-cfg.roll_max, cfg.roll_max, n)
    rates = np.linspace(-cfg.roll_rate_max, cfg.roll_rate_max, n)
    cell = math.degrees(rolls[1] - rolls[0]) * math.degrees(rates[1] - rates[0])
    return RoaResult(cfg, rolls, rates, rec, float(cells * cell), cells / n**2, 0.0)


def _stand_in(calls, *, certified=True, failures=0):
    """rigorous_eic_certificate's shape, with a P whose roll/roll-rate block is known."""

    def fake(cfg, **kw):
        calls.append(kw)
        assert isinstance(cfg, RoaConfig) and cfg.controller == "eic"
        P = np.eye(8)
        P[6:, 6:] = [[4.0, 1.0], [1.0, 2.0]]
        return {"certified": certified, "level": 0.5, "P": P.tolist(), "scale": [1.0] * 6 + [0.02, 0.1],
                "validation_failures": failures, "validation_samples": 10}  # fmt: skip

    return fake


def test_the_certified_slice_area_is_its_boundary_polygons(monkeypatch):
    calls = []
    monkeypatch.setattr(sos, "rigorous_eic_certificate", _stand_in(calls))
    cfg = RoaConfig(speed=2.0, grid=5)
    region = _region(cfg)
    settings = rs.SosSettings(samples=9, seed=4, iterations=2, level_max=0.7, remainder_form="quartic",
                              extra_orders=3, split="roll:2")  # fmt: skip
    out = rs.certify_study_item(cfg, settings, region)
    assert calls == [{"iterations": 2, "samples": 9, "seed": 4, "region": region, "level_max": 0.7,
                      "form": "quartic", "extra_orders": 3, "weights": True,
                      "direction_split": ((6,), 2)}]  # fmt: skip
    assert out["model_kind"] == "taylor+remainder" and out["is_certificate"] is True
    assert (out["remainder_form"], out["remainder_extra_orders"], out["level_max"], out["v_steps"]) == (
        "quartic", 3, 0.7, 2)  # fmt: skip
    assert out["rho"] == 0.5
    # {z' S z <= 0.5} in (roll / 0.02, rate / 0.1): an ellipse of area pi 0.5 / sqrt(det S) in z
    b = np.array(out["boundary_deg"])
    assert b.shape == (2, 73) and np.allclose(b[:, 0], b[:, -1])
    z = np.radians(b) / np.array([[0.02], [0.1]])
    S = np.array([[4.0, 1.0], [1.0, 2.0]])
    np.testing.assert_allclose(np.einsum("im,ij,jm->m", z, S, z), 0.5, rtol=1e-12)
    shoelace = 0.5 * abs(np.dot(b[0, :-1], b[1, 1:]) - np.dot(b[1, :-1], b[0, 1:]))
    area = math.pi * 0.5 / math.sqrt(7.0) * math.degrees(0.02) * math.degrees(0.1)
    assert out["certified_area_deg2_per_s"] == pytest.approx(area, rel=1e-12)
    assert shoelace == pytest.approx(area, rel=5e-3)
    assert out["certified_area_fraction"] == pytest.approx(area / region.area_deg2_per_s, rel=1e-12)
    empty = rs.certify_study_item(cfg, settings, _region(cfg, cells=0))
    assert empty["certified_area_fraction"] is None


def test_an_uncertified_or_failed_item_has_no_rho(monkeypatch):
    cfg = RoaConfig(speed=2.0, grid=5)
    monkeypatch.setattr(sos, "rigorous_eic_certificate", _stand_in([], failures=1))
    failed = rs.certify_study_item(cfg, rs.SosSettings(), _region(cfg))
    assert failed["rho"] is None and failed["certified_area_deg2_per_s"] > 0
    monkeypatch.setattr(sos, "rigorous_eic_certificate", _stand_in([], certified=False))
    none = rs.certify_study_item(cfg, rs.SosSettings(), _region(cfg))
    assert none["rho"] is None and "boundary_deg" not in none
    for k in ("certified_roll_halfwidth_deg", "certified_area_fraction"):
        assert none[k] is None
    assert none["validation_failures"] == 0 and none["validation_samples"] == 10  # kept, not overwritten


def test_the_gyro_and_the_fitted_model_go_to_their_own_certificates(monkeypatch):
    got = {}
    monkeypatch.setattr(
        sos_gyro, "gyro_study_certificate", lambda cfg, **kw: got.setdefault("gyro", (cfg, kw))
    )
    monkeypatch.setattr(
        sos, "certify_item", lambda cfg, **kw: {"cfg": got.setdefault("fitted", (cfg, kw))[0]}
    )
    gyro = RoaConfig(speed=0.0, controller="gyro", grid=3)
    region = _region(gyro)
    rs.certify_study_item(gyro, rs.SosSettings(samples=5, seed=2), region)
    assert got["gyro"] == (gyro, {"samples": 5, "seed": 2, "region": region})
    out = rs.certify_study_item(gyro, rs.SosSettings(model="fitted", samples=6, seed=1, scenario=4), region)
    assert got["fitted"] == (
        gyro,
        {"samples": 6, "seed": 1, "iterations": 1, "region": region, "scenario": 4},
    )
    assert out["model_kind"] == "fitted" and out["is_certificate"] is False and out["cfg"] is gyro
    assert out["note"] == ("NOT A CERTIFICATE: a least-squares fit of the loop with no error bound; "
                           "the default --sos-model taylor certifies the loop itself")  # fmt: skip


# -- one item -----------------------------------------------------------------------


def test_run_item_is_the_region_its_agreement_and_its_certificate(monkeypatch):
    asked = []
    monkeypatch.setattr(rs, "agreement", lambda cfg, n, seed: asked.append((cfg, n, seed)) or {"n": n})
    monkeypatch.setattr(
        rs, "certify_study_item", lambda cfg, s, region: {"settings": s, "area": region.area_deg2_per_s}
    )
    cfg = RoaConfig(speed=1.25, grid=3, horizon=0.2)
    out = rs.run_item({"config": cfg.to_dict(), "check": 2, "certify": {"samples": 3}})
    from bikebot_drake.analysis.roa import sampled_roa

    want = sampled_roa(cfg).to_dict()
    assert {k: v for k, v in out["roa"].items() if k != "wall_s"} == {
        k: v for k, v in want.items() if k != "wall_s"
    }
    assert asked == [(cfg, 2, 1250)] and out["agreement"] == {"n": 2}
    assert out["certificate"] == {"settings": rs.SosSettings(samples=3), "area": want["area_deg2_per_s"]}
    bare = rs.run_item({"config": cfg.to_dict(), "check": 0, "certify": False})
    assert bare["agreement"] is None and bare["certificate"] is None and len(asked) == 1


def test_a_stored_result_is_checked_before_it_is_reused():
    cfg = RoaConfig(speed=2.0, grid=3)
    good = {
        "roa": _region(cfg).to_dict(),
        "agreement": {"n": 2, "agree": 2, "fraction": 1.0},
        "certificate": None,
    }
    rs._check_result(3)(good)
    with pytest.raises(ValueError) as e:
        rs._check_result(4)(good)
    assert str(e.value) == "a 4x4 map expected, got shape (3, 3)"
    with pytest.raises(KeyError):
        rs._check_result(3)({**good, "agreement": {"n": 2, "agree": 2}})
    with pytest.raises(TypeError):
        rs._check_result(3)({**good, "certificate": [1]})
    assert rs._item_config(cfg, 2, None) == {"roa": cfg.to_dict(), "check": 2, "certify": False}
    s = rs.SosSettings()
    assert rs._item_config(cfg, 0, s)["certify"] == s.to_dict()


# -- the study through a stand-in engine -------------------------------------------------


def _fake_engine(monkeypatch, seen, *, stop_after=None):
    """run_tasks without Dask: computes nothing, returns each item's stand-in
    result (its area is 10 x its speed), or raises Ctrl-C after ``stop_after``."""

    def run_tasks(task, todo, *, on_result, **kw):
        todo = list(todo)
        seen.append({"task": task, "todo": todo, **kw})
        for i, (key, payload) in enumerate(todo):
            if stop_after is not None and i == stop_after:
                raise KeyboardInterrupt
            cfg = RoaConfig.from_dict(payload["config"])
            region = _region(cfg, cells=1 + int(10 * cfg.speed))
            on_result(key, {"roa": region.to_dict(), "agreement": {"n": 2, "agree": 1, "fraction": 0.5},
                            "certificate": None})  # fmt: skip

    monkeypatch.setattr(rs, "run_tasks", run_tasks)


def _study(tmp_path, **kw):
    args = {"speeds": [0.2, 1.0, 2.0], "grid": 3, "horizon": 0.5, "jobs": 1, "check": 2, "progress": False,
            "figures": False, "announce": None} | kw  # fmt: skip
    return rs.run_roa_study(tmp_path, **args)


def test_the_study_sends_the_eic_items_first_and_stores_each(monkeypatch, tmp_path):
    seen, lines = [], []
    _fake_engine(monkeypatch, seen)
    s = _study(tmp_path, report=lines.append, scheduler="in-process", jobs=3, progress=True)
    (call,) = seen
    assert call["task"] is rs.run_item
    assert [RoaConfig.from_dict(p["config"]).controller for _, p in call["todo"]] == ["eic", "eic", "gyro"]
    assert all(p["check"] == 2 and p["certify"] is False for _, p in call["todo"])
    engine = tuple(call[k] for k in ("workers", "scheduler", "total", "desc", "unit", "progress"))
    assert engine == (3, "in-process", 3, "roa", "item", True)
    assert call["announce"] is None
    areas = {(c, v): _region(RoaConfig(speed=v, controller=c, grid=3), 1 + int(10 * v)).area_deg2_per_s
             for c, v in (("eic", 1.0), ("eic", 2.0), ("gyro", 0.0))}  # fmt: skip
    assert sorted(lines) == sorted(
        f"roa: {'EIC' if c == 'eic' else 'gyro'} at {v:g} m/s: sampled area {a:.4g} deg x deg/s"
        for (c, v), a in areas.items()
    )
    assert len(list((tmp_path / "items").glob("*.json"))) == 3
    # the rerun finds every item stored: no task, the same summary, the lines marked
    seen.clear()
    lines.clear()
    again = _study(tmp_path, report=lines.append)
    assert seen[0]["todo"] == [] and again == s
    assert len(lines) == 3 and all(ln.endswith(" (stored)") for ln in lines)
    # a fresh study recomputes all; another check count is another item
    seen.clear()
    _study(tmp_path, fresh=True)
    assert len(seen[0]["todo"]) == 3
    seen.clear()
    _study(tmp_path, check=1)
    assert len(seen[0]["todo"]) == 3


def test_an_interrupted_study_writes_the_finished_items_only(monkeypatch, tmp_path):
    seen = []
    _fake_engine(monkeypatch, seen, stop_after=1)
    with pytest.raises(KeyboardInterrupt):
        _study(tmp_path)
    partial = json.loads((tmp_path / "roa.partial.json").read_text())
    assert (partial["finished"], partial["items"]) == (1, 3)
    (done,) = partial["done"]
    assert done["item"] == "eic_v1.000" and done["speed_mps"] == 1.0
    assert done["area_deg2_per_s"] == _region(RoaConfig(speed=1.0, grid=3), 11).area_deg2_per_s
    assert done["agreement"] == {"n": 2, "agree": 1, "fraction": 0.5}
    assert not (tmp_path / "roa.json").exists()
    # resumed: only the two left are sent
    seen.clear()
    _fake_engine(monkeypatch, seen)
    _study(tmp_path)
    assert [rs.item_key(RoaConfig.from_dict(p["config"])) for _, p in seen[0]["todo"]] == [
        "eic_v2.000", "gyro_v0.000"]  # fmt: skip


def test_the_study_summary_rows(monkeypatch, tmp_path):
    _fake_engine(monkeypatch, [])
    crit = SwitchCriteria(torque_ratio=0.5, orbit_b=2.0, margin_roll=math.radians(2.0))
    s = _study(tmp_path, criteria=crit)
    below, one, two = s["speeds"]
    why = f"below the EIC minimum speed {V_MIN:g} m/s: the gyro balances here"
    assert below == {"speed_mps": 0.2, "eic_runnable": False, "reason": why}
    area = _region(RoaConfig(speed=1.0, grid=3), 11).area_deg2_per_s
    assert one == {"speed_mps": 1.0, "eic_runnable": True, "area_deg2_per_s": area,
                   "fraction_of_grid": 11 / 9, "certified_rho": None, "certificate": None,
                   "agreement": {"n": 2, "agree": 1, "fraction": 0.5}}  # fmt: skip
    assert two["eic_runnable"] is True
    assert s["agreement"] == {"n": 6, "agree": 3, "fraction": 0.5}
    assert s["gyro_standstill"]["area_deg2_per_s"] == _region(
        RoaConfig(speed=0.0, controller="gyro", grid=3), 1).area_deg2_per_s  # fmt: skip
    assert (s["grid"], s["horizon_s"], s["paper_v1_star_mps"], s["paper_v2_star_mps"]) == (3, 0.5, 1.2, 1.9)
    assert s["criteria"]["torque_ratio"] == 0.5 and s["criteria"]["orbit_b"] == 2.0
    assert s["criteria"]["margin_roll"] == pytest.approx(2.0) and s["criteria"][
        "steer_limit"
    ] == pytest.approx(20)
    assert s["criteria_units"] == "deg, deg/s (switch_rate), m/s^2 (orbit_b), 1 (torque_ratio)"
    assert [r["margin_deg"] for r in s["v1_star_vs_margin"]] == pytest.approx(list(rs.V1_MARGINS_DEG))
    assert {r["torque_ratio"] for r in s["v2_star_vs_ratio"]} == set(rs.V2_RATIOS)
    assert "figures" not in s
    # no agreement checked: no fraction
    gyro = RoaConfig(speed=0.0, controller="gyro", grid=3)
    rec = {"eic_v1.000": {"roa": _region(RoaConfig(speed=1.0, grid=3)).to_dict(), "agreement": None},
           "gyro_v0.000": {"roa": _region(gyro).to_dict()}}  # fmt: skip
    items = rs.study_items([1.0], grid=3, horizon=0.5)
    assert rs.summarize([1.0], items, rec, SwitchCriteria(), P)["agreement"] == {
        "n": 0,
        "agree": 0,
        "fraction": None,
    }


def test_the_study_writes_its_figures_with_paths_relative_to_its_folder(monkeypatch, tmp_path):
    import bikebot_drake.viz.roa as viz

    _fake_engine(monkeypatch, [])
    got = {}

    def save(folder, summary, records, p):
        got.update(folder=folder, keys=sorted(records), p=p)
        return [folder / "a.png", folder / "b.png"]

    monkeypatch.setattr(viz, "save_study_figures", save)
    s = _study(tmp_path, figures=True)
    assert s["figures"] == ["figures/a.png", "figures/b.png"]
    assert got == {
        "folder": tmp_path / "figures",
        "keys": ["eic_v1.000", "eic_v2.000", "gyro_v0.000"],
        "p": P,
    }


@pytest.mark.parametrize(
    ("kw", "message"),
    [
        ({"grid": 2}, "--grid must be an integer >= 3, got 2"),
        ({"grid": 3.0}, "--grid must be an integer >= 3, got 3.0"),
        ({"horizon": 0.0}, "--horizon must be > 0 s, got 0.0"),
        ({"horizon": math.nan}, "--horizon must be > 0 s, got nan"),
        ({"jobs": 0}, "--jobs must be an integer >= 1, got 0"),
        ({"jobs": 1.5}, "--jobs must be an integer >= 1, got 1.5"),
        ({"check": -1}, "--check must be >= 0, got -1"),
    ],
)
def test_bad_study_options_are_refused_before_any_work(kw, message, tmp_path, monkeypatch):
    _fake_engine(monkeypatch, seen := [])
    with pytest.raises(ValueError) as e:
        _study(tmp_path, **kw)
    assert str(e.value) == message and seen == [] and not (tmp_path / "items").exists()
    _study(tmp_path / "ok", grid=3, jobs=1, check=0)  # the limits themselves are accepted


# -- the lines and rows of an item ----------------------------------------------------


def test_item_line_and_row_of_each_kind_of_certificate():
    eic, gyro = RoaConfig(speed=2.0, grid=3), RoaConfig(speed=0.0, controller="gyro", grid=3)
    roa = {"area_deg2_per_s": 12.345678, "fraction": 0.25}
    head = "roa: EIC at 2 m/s: sampled area 12.35 deg x deg/s"
    assert rs.item_line(eic, {"roa": roa}) == head
    assert rs.item_line(gyro, {"roa": roa, "certificate": {}}).startswith("roa: gyro at 0 m/s: ")
    none = {"model_kind": "taylor+remainder", "is_certificate": True, "certified_roll_halfwidth_deg": None,
            "certificate_seconds": 12.4}  # fmt: skip
    assert rs.item_line(eic, {"roa": roa, "certificate": none}) == (
        f"{head}; SOS [taylor+remainder]: none (no certified level), 12 s"
    )
    assert rs.item_line(eic, {"roa": roa, "certificate": {**none, "note": "why"}}).endswith(
        "none (why), 12 s"
    )
    full = {**none, "certified_roll_halfwidth_deg": 0.41234, "certified_area_fraction": 0.0312,
            "validation_failures": 0, "validation_samples": 50, "rho": 0.01}  # fmt: skip
    assert rs.item_line(eic, {"roa": roa, "certificate": full}) == (
        f"{head}; SOS [taylor+remainder]: roll half-width 0.412 deg, area fraction 0.031, "
        "validation failures 0/50, certificate 12 s")  # fmt: skip
    fitted = {"model_kind": "fitted", "certified_roll_halfwidth_deg": 0.4, "rho": 2.0}
    assert rs.item_line(eic, {"roa": roa, "certificate": fitted}) == (
        f"{head}; SOS [fitted] (NOT A CERTIFICATE: fitted model): roll half-width 0.4 deg, "
        "area fraction n/a, validation failures None/None, certificate 0 s")  # fmt: skip
    assert rs.item_line(eic, {"roa": roa, "certificate": {"certified_roll_halfwidth_deg": None}}).endswith(
        "SOS [?] (NOT A CERTIFICATE: fitted model): none (no certified level), 0 s"
    )
    row = rs._item_row(
        {"roa": roa, "certificate": full, "agreement": {"n": 3, "agree": 2, "fraction": 0.6, "x": 1}}
    )
    assert row == {"area_deg2_per_s": 12.345678, "fraction_of_grid": 0.25, "certified_rho": 0.01,
                   "certificate": {k: v for k, v in full.items() if k != "rho"},
                   "agreement": {"n": 3, "agree": 2, "fraction": 0.6}}  # fmt: skip
    frow = rs._item_row({"roa": roa, "certificate": fitted})
    assert frow["certified_rho"] is None and frow["fitted_rho_not_a_certificate"] == 2.0
    bare = rs._item_row({"roa": roa})
    assert bare == {"area_deg2_per_s": 12.345678, "fraction_of_grid": 0.25, "certified_rho": None,
                    "certificate": None, "agreement": None}  # fmt: skip

"""The kinematic-against-Whipple comparison: items, resume, table, figure
(the runs themselves are tested in test_whipple_control.py)."""

from __future__ import annotations

import json

import pytest

from bikebot_drake import config as config_io
from bikebot_drake.scenarios import whipple_compare as wc
from bikebot_drake.simulation import SimulationConfig
from bikebot_drake.whipple_simulation import WhippleConfig


def test_items_are_valid_configs_of_both_plants():
    items = wc.paper_items() + wc.bandwidth_items() + wc.speed_items()
    assert len({wc._key(it) for it in items}) == len(items)  # one row file each
    for it in items:
        config_io.from_data(SimulationConfig, it["config"])
        config_io.from_data(WhippleConfig, it["config"])
    scenarios = {config_io.from_data(SimulationConfig, it["config"]).scenario for it in wc.paper_items()}
    assert scenarios == {"line", "circle", "figure8", "stationary", "switching"}
    eight = next(it for it in wc.paper_items() if it["label"] == "figure8 C")
    # both lobes of the 8: two circles of R at the speed
    cfg = config_io.from_data(SimulationConfig, eight["config"])
    assert cfg.duration >= 2 * 2 * 3.14159 * cfg.radius / cfg.speed


def test_compare_writes_rows_resumes_and_draws(tmp_path, monkeypatch):
    calls = []

    def fake(item):
        calls.append(item["label"])
        fell = item["label"] == "line C"
        m = {k: None for k in wc.KEPT} | {
            "fell": fell,
            "position_error_mean_m": 0.1,
            "steer_torque_max_Nm": 1.0,
        }
        row = {"group": item["group"], "label": item["label"], "config": item["config"], "whipple": m}
        row["servo"] = {"bandwidth": item.get("servo", {}).get("bandwidth", 40.0)}
        if item.get("kinematic", True):
            row["kinematic"] = m
        return row

    monkeypatch.setattr(wc, "_run_item", fake)
    items = wc.paper_items() + wc.bandwidth_items()[:2] + wc.speed_items()[:1]
    run = dict(out_dir=tmp_path, items=items, scheduler="in-process")
    table = wc.compare_whipple(**run)
    assert [r["label"] for r in table["rows"]] == [it["label"] for it in items]
    assert json.loads((tmp_path / "whipple_compare.json").read_text()) == table
    n = len(calls)
    wc.compare_whipple(**run)
    assert len(calls) == n  # every row reused
    (stored,) = (tmp_path / "rows").glob(f"{wc._key(items[0])}-*.json")
    stored.unlink()
    wc.compare_whipple(**run)
    assert calls[n:] == [items[0]["label"]]

    pytest.importorskip("matplotlib")
    from bikebot_drake.viz.whipple import plot_whipple_compare

    fig = plot_whipple_compare(table)
    # three panels (the bandwidth panel's torque axis is a twin of the same panel)
    assert len({round(a.get_position().x0, 4) for a in fig.axes}) == 3
    # a cross marks the fallen run in the first panel, on each plant's bar
    crosses = [ln for ln in fig.axes[0].lines if ln.get_marker() == "x"]
    assert len(crosses) == 2

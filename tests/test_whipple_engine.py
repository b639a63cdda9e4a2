"""The Whipple sweeps on the one engine and store (issue 18): the Whipple
regions of attraction (``bikebot roa --model whipple``), the kinematic-
against-Whipple comparison and the batch-against-Drake agreement run on a
real Dask LocalCluster of 2 workers; an unchanged setting reuses the stored
items, a changed one recomputes them; and no hand-made process pool is left
in the package."""

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from bikebot_drake.analysis import roa
from bikebot_drake.analysis import whipple_roa as wr
from bikebot_drake.analysis.roa import RoaConfig
from bikebot_drake.scenarios import whipple_compare as wc
from bikebot_drake.sweeps.engine import dask_client

ROOT = Path(__file__).resolve().parents[1]
#: an address no test may contact: a sweep given it must find everything stored
UNREACHABLE = "no-such-scheduler-is-contacted"


@pytest.fixture(scope="module")
def address():
    with dask_client(workers=2, announce=lambda line: None) as client:
        yield client.scheduler.address


def _region(horizon):
    return RoaConfig(
        speed=0.8, grid=3, horizon=horizon, roll_max=math.radians(4.0), roll_rate_max=math.radians(10.0)
    )


def _stamps(folder):
    return {p: p.stat().st_mtime_ns for p in folder.glob("*.json")}


def test_whipple_regions_on_the_cluster_reuse_unchanged_rows_and_recompute_changed_ones(address, tmp_path):
    cfg = _region(0.6)
    (there,) = wr.whipple_regions([cfg], scheduler=address, store_dir=tmp_path)
    assert there.recovered.shape == (3, 3)
    # each stored row is the Drake run of its points, one by one, here
    roll, rate = cfg.grid_states()
    x0 = roa.initial_states(cfg, roll, rate)
    direct = [roa.simulate_drake(cfg, x0[:, j], model="whipple")["recovered"] for j in range(9)]
    np.testing.assert_array_equal(there.recovered.ravel(), direct)
    stamps = _stamps(tmp_path)
    assert len(stamps) == 3  # one item per grid row
    (again,) = wr.whipple_regions([cfg], scheduler=UNREACHABLE, store_dir=tmp_path)
    np.testing.assert_array_equal(again.recovered, there.recovered)
    assert _stamps(tmp_path) == stamps
    # a changed horizon: three new rows, the old ones untouched
    wr.whipple_regions([cfg.replace(horizon=0.7)], scheduler=address, store_dir=tmp_path)
    now = _stamps(tmp_path)
    assert len(now) == 6 and {p: now[p] for p in stamps} == stamps
    # a misshapen row is recomputed with a note naming its file
    bad = sorted(stamps)[0]
    rec = json.loads(bad.read_text())
    bad.write_text(json.dumps({**rec, "result": [1, 2]}))
    notes = []
    (fixed,) = wr.whipple_regions([cfg], scheduler=address, store_dir=tmp_path, note=notes.append)
    assert len(notes) == 1 and str(bad) in notes[0], notes
    (fixed,) = wr.whipple_regions([cfg], scheduler=address, store_dir=tmp_path)
    np.testing.assert_array_equal(fixed.recovered, there.recovered)


def test_whipple_compare_on_the_cluster_recomputes_a_changed_duration(address, tmp_path):
    def items(duration):
        return [it for it in wc.paper_items(duration=duration, transient=0.2) if it["label"] == "line C"]

    short = wc.compare_whipple(out_dir=tmp_path, items=items(0.4), scheduler=address)
    assert short["rows"][0]["whipple"]["sim_time_s"] == pytest.approx(0.4)
    stamps = _stamps(tmp_path / "rows")
    assert wc.compare_whipple(out_dir=tmp_path, items=items(0.4), scheduler=UNREACHABLE) == short
    assert _stamps(tmp_path / "rows") == stamps
    longer = wc.compare_whipple(out_dir=tmp_path, items=items(0.6), scheduler=address)
    assert longer["rows"][0]["whipple"]["sim_time_s"] == pytest.approx(0.6)
    assert longer["rows"][0]["kinematic"]["sim_time_s"] == pytest.approx(0.6)
    # --fresh recomputes a matching row
    wc.compare_whipple(out_dir=tmp_path, items=items(0.4), scheduler=address, fresh=True)
    assert _stamps(tmp_path / "rows")[next(iter(stamps))] != stamps[next(iter(stamps))]


def test_agreement_on_the_engine_equals_the_one_process_run(address):
    # on this module's cluster of 2 workers, not one more started for 9 points
    cfg = RoaConfig(
        speed=1.0, grid=3, horizon=0.5, roll_max=math.radians(8.0), roll_rate_max=math.radians(20.0)
    )
    here, there = roa.agreement(cfg, 9, jobs=1), roa.agreement(cfg, 9, jobs=2, scheduler=address)
    for k in ("n", "agree", "recovered", "saturated", "disagreements"):
        assert here[k] == there[k], k


def test_no_hand_made_process_pool_remains_in_the_package():
    pool = re.compile(r"ProcessPoolExecutor|multiprocessing\.(get_context\([^)]*\)\.)?Pool\b|\bPool\(")
    found = [
        f"{p.relative_to(ROOT)}:{i}"
        for p in (ROOT / "bikebot_drake").rglob("*.py")
        for i, line in enumerate(p.read_text().splitlines(), 1)
        if pool.search(line)
    ]
    assert not found, found


@pytest.mark.parametrize(
    "args, match",
    [
        (["--speeds", "0.2:1.0:0.2"], "0.2 m/s is outside the EIC's range [0.5,"),
        (["--speeds", "1.0", "--jobs", "0"], "--jobs: must be >= 1"),
        (["--speeds", "1.0", "--scheduler", " "], "--scheduler: empty address"),
        (["--speeds", "1.0", "--grid", "2"], "--grid must be an integer >= 3"),
    ],
)
def test_whipple_roa_bad_input_exits_2_with_one_line(args, match, tmp_path, capsys):
    from bikebot_drake.cli import main

    assert main(["roa", "--model", "whipple", *args, "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and match in err, err


def test_sigint_ends_a_whipple_roa_within_2_s_with_130_keeping_the_finished_rows(tmp_path):
    import _interrupt as interrupting

    rows = tmp_path / "rows"
    proc = interrupting.start(
        [
            "roa",
            "--model",
            "whipple",
            "--speeds",
            "1.5,2.0",
            "--grid",
            "7",
            "--jobs",
            "2",
            "--out",
            str(tmp_path),
        ]
    )
    # a poll: it costs nothing on an idle machine; at load 23 the first row took > 120 s
    interrupting.wait_until(proc, lambda: rows.is_dir() and any(rows.glob("*.json")), timeout=300)
    kept = set(rows.glob("*.json"))
    interrupting.interrupt(proc)  # asserts exit 130 within 2 s, one line, no traceback
    assert kept and kept <= set(rows.glob("*.json"))
    assert not (tmp_path / "roa_whipple.json").exists()
    for p in rows.glob("*.json"):  # every stored row is whole
        assert len(json.loads(p.read_text())["result"]) == 7

"""analysis/whipple_roa.py without a cluster (issue 16's mutation score):
the grid rows, the store and the study's assembly, checked with the Drake
run replaced by a known classification of the released state (one real
Drake row checks the row task itself), all on the in-process engine."""

from __future__ import annotations

import json
import math
import time

import numpy as np
import pytest

from bikebot_drake.analysis import roa
from bikebot_drake.analysis import whipple_roa as wr
from bikebot_drake.analysis.roa import RoaConfig
from bikebot_drake.analysis.switching_speeds import SwitchCriteria, capacity_crossing_speed
from bikebot_drake.params import BikebotParams
from bikebot_drake.sweeps import engine

IN = "in-process"


def _known(cfg, x0):
    """A classification no Drake run gives, asymmetric in roll and rate, so
    a point put in the wrong cell, row or region shows: recovered when the
    roll (deg) is at least the roll rate (deg/s) / 4 - twice the speed (m/s)."""
    roll, rate = math.degrees(x0[6]), math.degrees(x0[7])
    return roll >= rate / 4 - 2 * cfg.speed


class FakeDrake:
    def __init__(self, known=_known):
        self.calls = []
        self.known = known

    def __call__(self, cfg, x0, model="bikebot"):
        self.calls.append((cfg, np.array(x0), model))
        assert x0.shape == (9,)
        return {"recovered": bool(self.known(cfg, x0))}


@pytest.fixture
def fake(monkeypatch):
    f = FakeDrake()
    monkeypatch.setattr(wr, "simulate_drake", f)
    return f


def _cfg(speed=0.8, grid=3, **kw):
    kw.setdefault("roll_max", math.radians(4.0))
    kw.setdefault("roll_rate_max", math.radians(10.0))
    return RoaConfig(speed=speed, grid=grid, horizon=kw.pop("horizon", 0.3), **kw)


def _expected(cfg):
    """[i_rate, i_roll] of the grid, written out here: rolls and rates
    evenly spaced over +-roll_max, +-roll_rate_max."""
    n = cfg.grid
    out = np.zeros((n, n), bool)
    for i in range(n):
        for j in range(n):
            x = np.zeros(9)
            x[3] = cfg.speed
            x[6] = -cfg.roll_max + 2 * cfg.roll_max * j / (n - 1)
            x[7] = -cfg.roll_rate_max + 2 * cfg.roll_rate_max * i / (n - 1)
            out[i, j] = _known(cfg, x)
    return out


def test_every_point_lands_in_its_own_cell_of_its_own_region(fake, capsys):
    a = _cfg(speed=0.8, grid=3)
    b = _cfg(speed=2.0, grid=4, roll_max=math.radians(6.0), controller="eic")
    t0 = time.perf_counter()
    ra, rb = wr.whipple_regions([a, b], scheduler=IN)
    elapsed = time.perf_counter() - t0
    assert capsys.readouterr().err == ""  # no progress bar unless asked
    assert len(fake.calls) == 9 + 16
    assert {m for _, _, m in fake.calls} == {"whipple"}
    for cfg, res in ((a, ra), (b, rb)):
        want = _expected(cfg)
        assert want.any() and not want.all()
        np.testing.assert_array_equal(res.recovered, want)
        assert res.config == cfg
        np.testing.assert_allclose(res.rolls, np.linspace(-cfg.roll_max, cfg.roll_max, cfg.grid))
        np.testing.assert_allclose(
            res.roll_rates, np.linspace(-cfg.roll_rate_max, cfg.roll_rate_max, cfg.grid)
        )
        # every call ran the config it came from, at its speed, from rest in steer and pivot
        cell = (2 * math.degrees(cfg.roll_max) / (cfg.grid - 1)) * (
            2 * math.degrees(cfg.roll_rate_max) / (cfg.grid - 1)
        )
        assert res.area_deg2_per_s == pytest.approx(want.sum() * cell, rel=1e-12)
        assert res.fraction == pytest.approx(want.sum() / cfg.grid**2, rel=1e-12)
        assert 0 <= res.wall_s <= elapsed
    for cfg, x0, _ in fake.calls:
        assert x0[3] == cfg.speed
        assert np.all(x0[[0, 1, 2, 4, 5, 8]] == 0)


def test_a_row_of_the_task_is_the_drake_runs_of_its_points():
    """One real row (the middle one: roll rate 0) through the Whipple
    diagram: the same verdicts as simulate_drake point by point, and the
    upright at rest (the middle point, an equilibrium) recovers."""
    cfg = _cfg(grid=3, horizon=0.1)
    got = wr.row_task({"roa": cfg.to_dict(), "row": 1})
    rolls = np.linspace(-cfg.roll_max, cfg.roll_max, 3)
    x0 = roa.initial_states(cfg, rolls, np.zeros(3))
    direct = [bool(roa.simulate_drake(cfg, x0[:, j], model="whipple")["recovered"]) for j in range(3)]
    assert got == direct and all(type(b) is bool for b in got)
    assert got[1] is True


def test_stored_rows_are_reused_recomputed_when_changed_or_fresh(fake, tmp_path):
    cfg = _cfg(speed=0.8, grid=3)
    (first,) = wr.whipple_regions([cfg], scheduler=IN, store_dir=tmp_path)
    files = sorted(tmp_path.glob("*.json"))
    assert len(files) == 3  # one per grid row
    assert all(f.name.startswith(f"whipple_eic_v0.800_row0{r}-") for r, f in enumerate(files))
    for r, f in enumerate(files):
        rec = json.loads(f.read_text())
        assert rec["config"]["row"] == r and rec["config"]["model"] == "whipple"
        assert rec["result"] == first.recovered[r].tolist()
    n = len(fake.calls)
    (again,) = wr.whipple_regions([cfg], scheduler=IN, store_dir=tmp_path)
    assert len(fake.calls) == n  # nothing rerun
    np.testing.assert_array_equal(again.recovered, first.recovered)
    assert again.area_deg2_per_s == first.area_deg2_per_s
    wr.whipple_regions([cfg], scheduler=IN, store_dir=tmp_path, fresh=True)
    assert len(fake.calls) == n + 9
    # a changed config (another horizon) gets rows of its own; the old ones stay
    wr.whipple_regions([cfg.replace(horizon=0.4)], scheduler=IN, store_dir=tmp_path)
    assert len(fake.calls) == n + 18 and len(list(tmp_path.glob("*.json"))) == 6
    # a stored row of ints, not booleans, is refused with a note and recomputed
    rec = json.loads(files[0].read_text())
    files[0].write_text(json.dumps({**rec, "result": [int(b) for b in rec["result"]]}))
    notes = []
    (fixed,) = wr.whipple_regions([cfg], scheduler=IN, store_dir=tmp_path, note=notes.append)
    assert len(notes) == 1 and str(files[0]) in notes[0] and "a row of 3 booleans expected" in notes[0]
    assert len(fake.calls) == n + 18 + 3  # that row alone
    np.testing.assert_array_equal(fixed.recovered, first.recovered)


def test_two_regions_at_different_speeds_keep_separate_rows(fake, tmp_path):
    a, b = _cfg(speed=0.8), _cfg(speed=1.2)
    wr.whipple_regions([a, b], scheduler=IN, store_dir=tmp_path)
    names = sorted(f.name for f in tmp_path.glob("*.json"))
    assert len(names) == 6
    assert sum(n.startswith("whipple_eic_v1.200_") for n in names) == 3
    n = len(fake.calls)
    ra, rb = wr.whipple_regions([a, b], scheduler=IN, store_dir=tmp_path)
    assert len(fake.calls) == n
    np.testing.assert_array_equal(ra.recovered, _expected(a))
    np.testing.assert_array_equal(rb.recovered, _expected(b))


@pytest.mark.parametrize(
    "row", [[True, False], [True, False, True, True], [1, 0, 1], "abc", None, (True, True, True)]
)
def test_a_misshapen_row_is_refused(row):
    with pytest.raises(ValueError, match=r"^a row of 3 booleans expected$"):
        wr._check_row(3)(row)


def test_a_row_of_booleans_is_accepted():
    assert wr._check_row(3)([True, False, True]) is None


def test_whipple_region_runs_here_for_one_job_and_on_a_cluster_for_more(fake, monkeypatch):
    seen = []
    real = engine.run_tasks

    def spy(task, todo, **kw):
        seen.append((kw["workers"], kw["scheduler"], kw["total"], kw["unit"]))
        real(task, todo, **{**kw, "scheduler": IN, "workers": 1})

    monkeypatch.setattr(engine, "run_tasks", spy)
    cfg = _cfg()
    np.testing.assert_array_equal(wr.whipple_region(cfg).recovered, _expected(cfg))
    wr.whipple_region(cfg, jobs=3)
    wr.whipple_region(cfg, jobs=3, scheduler="tcp://here:1")
    assert seen == [(1, IN, 3, "row"), (3, None, 3, "row"), (3, "tcp://here:1", 3, "row")]


def _kinematic(cfg):
    """A stand-in for the batch's region: every point recovers for the EIC,
    none for the gyro (so that the two plants' v2* differ)."""
    n = cfg.grid
    rec = np.full((n, n), cfg.controller == "eic")
    rolls, rates = cfg.axes()
    return roa.RoaResult(cfg, rolls, rates, rec, 0.0, float(rec.mean()), 0.0)


def test_the_study_joins_each_plants_regions_in_speed_order(monkeypatch, tmp_path):
    p = BikebotParams(m_b=52.0)
    crit = SwitchCriteria(torque_ratio=0.5)
    seen = []

    def known(cfg, x0):
        seen.append(cfg)
        return True if cfg.controller == "gyro" else _known(cfg, x0)

    monkeypatch.setattr(wr, "simulate_drake", FakeDrake(known))
    kin = []
    monkeypatch.setattr(wr, "sampled_roa", lambda cfg: kin.append(cfg) or _kinematic(cfg))
    out = wr.whipple_roa_study(
        speeds=[2.0, 0.8], grid=3, horizon=0.5, roll_max=math.radians(3.0),
        roll_rate_max=math.radians(12.0), params=p, criteria=crit, scheduler=IN, store_dir=tmp_path,
    )  # fmt: skip
    assert out["grid"] == 3 and out["horizon_s"] == 0.5
    assert out["roll_max_deg"] == pytest.approx(3.0) and out["roll_rate_max_deg_s"] == pytest.approx(12.0)
    assert out["speeds_mps"] == [0.8, 2.0]
    for cfg in seen + kin:
        assert (cfg.grid, cfg.horizon, cfg.params) == (3, 0.5, p)
        assert (cfg.roll_max, cfg.roll_rate_max) == (math.radians(3.0), math.radians(12.0))
        assert (cfg.controller == "gyro") == (cfg.speed == 0.0)
    assert sorted({c.speed for c in seen}) == [0.0, 0.8, 2.0]
    assert sorted(c.speed for c in kin) == [0.0, 0.8, 2.0]
    w, k = out["whipple"], out["kinematic"]
    for i, v in enumerate((0.8, 2.0)):
        want = _expected(_cfg(speed=v, grid=3, roll_max=math.radians(3.0), roll_rate_max=math.radians(12.0)))
        assert w["fraction"][i] == pytest.approx(want.mean())
        assert w["recovered"][f"{v:g}"] == want.astype(int).tolist()
        assert k["fraction"][i] == 1.0 and k["recovered"][f"{v:g}"] == [[1] * 3] * 3
    assert w["fraction"][0] != w["fraction"][1]
    assert w["gyro_fraction"] == 1.0 and w["gyro_recovered"] == [[1] * 3] * 3
    assert k["gyro_fraction"] == 0.0 and k["gyro_recovered"] == [[0] * 3] * 3
    # v2*: the capacity crossing of these parameters and criteria where the switch box is in the
    # gyro's region (all of the Whipple one), none where it is not (the kinematic stand-in)
    assert w["v2_star_mps"] == pytest.approx(capacity_crossing_speed(p, crit.steer_limit, 0.5))
    assert k["v2_star_mps"] is None
    assert w["v2_criterion"]["torque_ratio"] == 0.5
    cells = [c for m in (w, k) for c in [*sum(m["recovered"].values(), []), *m["gyro_recovered"]]]
    assert all(type(b) is int for row in cells for b in row)  # 0 and 1 in the JSON, not 0.0 and 1.0
    assert len(list(tmp_path.glob("*.json"))) == 3 * 3  # two EIC regions and the gyro's, 3 rows each


def test_the_study_passes_its_engine_options_and_defaults_to_table_1(monkeypatch, tmp_path, capsys):
    """jobs, fresh and progress reach the engine; without params and
    criteria the study runs Table 1's bike and the default criteria."""
    fake = FakeDrake()
    monkeypatch.setattr(wr, "simulate_drake", fake)
    monkeypatch.setattr(wr, "sampled_roa", _kinematic)
    seen = []
    real = engine.run_tasks

    def spy(task, todo, **kw):
        seen.append(kw["workers"])
        real(task, todo, **{**kw, "scheduler": IN})

    monkeypatch.setattr(engine, "run_tasks", spy)
    kw = dict(speeds=[1.0], grid=3, horizon=0.3, jobs=3, store_dir=tmp_path)
    out = wr.whipple_roa_study(**kw)
    assert seen == [3] and len(fake.calls) == 18
    assert capsys.readouterr().err == ""
    for c, _, _ in fake.calls:
        assert c.params == BikebotParams()
    crossing = capacity_crossing_speed(
        BikebotParams(), SwitchCriteria().steer_limit, SwitchCriteria().torque_ratio
    )
    assert out["kinematic"]["capacity_crossing_mps"] == pytest.approx(crossing)
    wr.whipple_roa_study(**kw)
    assert len(fake.calls) == 18  # stored: nothing rerun
    wr.whipple_roa_study(**kw, fresh=True, progress=True)
    assert len(fake.calls) == 36
    bar = capsys.readouterr().err
    assert "whipple roa" in bar and "row" in bar  # the bar names the sweep and counts rows

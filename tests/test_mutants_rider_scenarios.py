"""rider/scenarios.py without a simulation: the config's refusals, its start on
the rider's balance equilibrium, its metrics from a made-up run, and the two
runs of ``run_rider_scenario`` with ``run`` and the figure stubbed.

The closed-loop runs themselves are test_rider_eic.py's (a few seconds of
simulated "8" each); these check what the module adds around them."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from bikebot_drake import config as config_io
from bikebot_drake.controllers.eic_laws import EicGains
from bikebot_drake.loop.run import Result
from bikebot_drake.plant import equations as eq
from bikebot_drake.rider import equations as req
from bikebot_drake.rider import scenarios as rs
from bikebot_drake.rider.eic import bem_residual
from bikebot_drake.rider.scenarios import SERIES, RiderConfig
from bikebot_drake.rider.trunk import TrunkLaw
from bikebot_drake.trajectories import FigureEight

BASE = RiderConfig(radius=4.0, speed=1.8, duration=2.0)


@pytest.mark.parametrize(
    "change, match",
    [
        (dict(trunk="limp"), r"RiderConfig\.trunk must be one of \('passive', 'eic', 'replay'\), got 'limp'"),
        (
            dict(trunk="replay"),
            r"^RiderConfig\.series_csv: trunk 'replay' needs a trunk torque series \(CSV\)$",
        ),
        (dict(trunk="replay", series_csv=""), r"RiderConfig\.series_csv: trunk 'replay' needs"),
        (  # a series no trunk but replay reads: refused, not silently unused
            dict(trunk="eic", series_csv="tau.csv"),
            r"^RiderConfig\.series_csv = 'tau\.csv' is replayed by trunk 'replay' only, got trunk 'eic'$",
        ),
        (dict(series_csv="tau.csv"), r"RiderConfig\.series_csv = 'tau\.csv' .* got trunk 'passive'$"),
        (dict(period=0.0), r"RiderConfig\.period must be > 0 s, got 0\.0"),
        (dict(period=-0.01), r"RiderConfig\.period must be > 0 s, got -0\.01"),
        (dict(period=math.nan), r"RiderConfig\.period must be > 0 s, got nan"),
        (dict(period=math.inf), r"RiderConfig\.period must be > 0 s, got inf"),
        (dict(log_period=0.0), r"RiderConfig\.log_period must be > 0 s, got 0\.0"),
        (dict(log_period=math.nan), r"RiderConfig\.log_period must be > 0 s, got nan"),
        (dict(radius=-1.0), r"FigureEight.*radius"),
        (dict(speed=0.0), r"FigureEight.*speed"),
        (dict(duration=-2.0), r"FigureEight.*duration"),
    ],
)
def test_a_bad_config_is_refused_naming_the_field_and_value(change, match):
    with pytest.raises(ValueError, match=match):
        dataclasses.replace(BASE, **change)


def test_the_eight_is_checked_against_the_configs_bike():
    # 1.8 m/s is within the default bike's v_max, not within this one's
    with pytest.raises(
        ValueError, match=r"FigureEight\.speed = 1\.8 m/s exceeds BikebotParams\.v_max = 1\.5"
    ):
        dataclasses.replace(BASE, params=BASE.params.replace(v_max=1.5))


def test_a_rider_the_model_cannot_hold_is_refused():
    with pytest.raises(ValueError, match=r"m_h = 200\.0 kg"):
        dataclasses.replace(BASE, params=BASE.params.replace(m_h=200.0))


def test_every_trunk_drive_is_accepted():
    for trunk in rs.TRUNK_DRIVES:
        c = dataclasses.replace(BASE, trunk=trunk, series_csv="tau.csv" if trunk == "replay" else None)
        assert c.trunk == trunk


def test_the_trajectory_is_the_configs_eight():
    p = BASE.params.replace(m_b=30.0)
    c = dataclasses.replace(BASE, params=p)
    want = FigureEight(radius=4.0, speed=1.8, duration=2.0, params=p)
    assert c.trajectory() == want
    assert c.run_duration == 2.0
    # duration None: one full "8" (two laps), as FigureEight's default
    full = dataclasses.replace(BASE, duration=None)
    assert full.run_duration == pytest.approx(2 * 2 * math.pi * 4.0 / 1.8)
    for t in (0.0, 0.7, 1.9):
        np.testing.assert_array_equal(c.trajectory().reference_vector(t), want.reference_vector(t))


def test_the_trunk_law_is_the_given_one_or_the_params_default():
    p = BASE.params.replace(m_h=40.0)
    c = dataclasses.replace(BASE, params=p)
    assert c.trunk_law() == TrunkLaw.for_params(p)
    mine = TrunkLaw(k_p=500.0, k_d=60.0)
    assert dataclasses.replace(c, law=mine).trunk_law() is mine


@pytest.mark.parametrize("offset", [0.0, 0.3, -0.5])
def test_the_start_is_offset_sideways_at_the_rider_bem_of_the_turn(offset):
    c = dataclasses.replace(BASE, start_offset=offset)
    p = c.params
    s = c.trajectory().initial_state()
    x = c.initial_state()
    assert x.shape == (len(req.STATE_NAMES),)
    # |offset| from the reference, perpendicular to its heading, to its left (y up, z down)
    d = np.array([x[0] - s["x"], x[1] - s["y"]])
    heading = np.array([math.cos(s["yaw"]), math.sin(s["yaw"])])
    assert np.hypot(*d) == pytest.approx(abs(offset), abs=1e-12)
    assert d @ heading == pytest.approx(0.0, abs=1e-12)
    assert heading[0] * d[1] - heading[1] * d[0] == pytest.approx(offset, abs=1e-12)
    assert (x[2], x[3], x[4]) == (s["yaw"], s["speed"], s["accel"])
    # the steering that turns at the reference's yaw rate at this lean (Eq. 1)
    assert float(eq.yaw_rate(p, x[3], x[5], x[6])) == pytest.approx(s["yaw_rate"], rel=1e-12)
    # (roll, trunk) solve Eq. (9) with no yaw acceleration and a relaxed trunk
    F = bem_residual(p, x[6], x[9], s["speed"], s["yaw_rate"], 0.0, 0.0, 0.0)
    assert np.all(np.abs(F) < 1e-9 * p.m_b * p.g * p.h_b)
    assert abs(x[6]) > 0.05  # the "8" starts in a turn: the bike leans
    assert x[7] == x[8] == x[10] == 0.0


def test_series_names_are_a_copy_of_the_logged_groups():
    names = BASE.series_names()
    assert names == SERIES
    names["extra"] = ("a",)
    assert "extra" not in BASE.series_names()
    assert BASE.warnings() == []


def test_to_dict_fills_in_the_default_trunk_law_and_round_trips():
    c = dataclasses.replace(BASE, params=BASE.params.replace(m_h=40.0), trunk="eic")
    d = c.to_dict()
    assert d["law"] == config_io.to_data(TrunkLaw.for_params(c.params))
    assert {k: v for k, v in d.items() if k != "law"} == {
        k: v for k, v in config_io.to_data(c).items() if k != "law"
    }
    assert RiderConfig.from_dict(d) == dataclasses.replace(c, law=TrunkLaw.for_params(c.params))
    mine = TrunkLaw(k_p=500.0, k_d=60.0)
    assert dataclasses.replace(c, law=mine).to_dict()["law"] == {"k_p": 500.0, "k_d": 60.0}


def _result(config, t, **signals):
    """A Result whose series hold the given signals (others zero)."""
    series = {g: np.zeros((len(n), t.size)) for g, n in SERIES.items()}
    for name, values in signals.items():
        group = next(g for g, n in SERIES.items() if name in n)
        series[group][SERIES[group].index(name)] = values
    return Result(config=config, t=t, series=series, names=dict(SERIES), metrics={})


def test_metrics_are_the_statistics_after_the_transient():
    c = dataclasses.replace(BASE, transient=1.0)
    t = np.linspace(0.0, 2.0, 21)
    late = t >= 1.0
    rng = np.random.default_rng(3)
    sig = {n: rng.uniform(-0.5, 0.5, t.size) for n in ("roll", "roll_e", "trunk", "trunk_e", "steer")}
    sig["trunk_torque"] = rng.uniform(-20, 20, t.size)
    sig["saturated"] = (rng.uniform(size=t.size) > 0.6).astype(float)
    sig["x"], sig["y"] = rng.uniform(-1, 1, t.size), rng.uniform(-1, 1, t.size)
    sig["x_d"], sig["y_d"] = rng.uniform(-1, 1, t.size), rng.uniform(-1, 1, t.size)
    for n in sig:
        sig[n][~late] = 1e3  # the transient: must not count
    r = _result(c, t, **sig)
    m = c.metrics(r, "duration reached", 2.0, 0.25)
    e = np.hypot(sig["x"] - sig["x_d"], sig["y"] - sig["y_d"])[late]
    deg = {n: np.degrees(sig[n][late]) for n in ("roll", "roll_e", "trunk", "trunk_e", "steer")}
    want = {
        "position_error_mean_m": e.mean(),
        "position_error_max_m": e.max(),
        "roll_error_max_deg": np.abs(deg["roll"] - deg["roll_e"]).max(),
        "roll_error_mean_deg": np.abs(deg["roll"] - deg["roll_e"]).mean(),
        "trunk_error_max_deg": np.abs(deg["trunk"] - deg["trunk_e"]).max(),
        "trunk_error_mean_deg": np.abs(deg["trunk"] - deg["trunk_e"]).mean(),
        "roll_max_deg": np.abs(deg["roll"]).max(),
        "trunk_max_deg": np.abs(deg["trunk"]).max(),
        "steer_max_deg": np.abs(deg["steer"]).max(),
        "trunk_torque_max_Nm": np.abs(sig["trunk_torque"][late]).max(),
        "saturated_fraction": sig["saturated"][late].mean(),
    }
    assert set(m) == set(want) | {"completed", "end_cause", "sim_time_s", "wall_time_s"}
    for k, v in want.items():
        assert type(m[k]) is float and m[k] == pytest.approx(v, rel=1e-12), k
    assert (m["completed"], m["end_cause"], m["sim_time_s"], m["wall_time_s"]) == (
        True,
        "duration reached",
        2.0,
        0.25,
    )
    json.dumps(m)  # plain values
    # a run that ends before its transient has no statistics, and one that fell is not completed
    short = _result(c, t[~late], **{n: v[~late] for n, v in sig.items()})
    m = c.metrics(short, "fell: |roll| > 60 deg", 0.9, 0.1)
    assert all(m[k] is None for k in want)
    assert (m["completed"], m["end_cause"], m["sim_time_s"]) == (False, "fell: |roll| > 60 deg", 0.9)


def _stub_runs(monkeypatch, seen):
    """loop.run.run and the figure replaced by recorders (no simulation)."""
    import bikebot_drake.loop.run as run_module
    import bikebot_drake.viz.common as common
    import bikebot_drake.viz.rider as viz_rider

    def fake_run(config):
        seen.setdefault("configs", []).append(config)
        t = np.linspace(0.0, 1.0, 6)
        if isinstance(config, RiderConfig):
            r = _result(config, t, roll=0.1 * t, trunk=-0.2 * t)
            r.metrics = {"who": "rider"}
        else:
            r = Result(config=config, t=t, series={}, names={}, metrics={"who": "bike"})
        return r

    def fake_plot(rider, bike):
        seen["plotted"] = (rider, bike)
        return "figure"

    def fake_save(fig, stem):
        seen["saved"] = (fig, stem)
        return [stem.with_suffix(".png")]

    monkeypatch.setattr(run_module, "run", fake_run)
    monkeypatch.setattr(viz_rider, "plot_rider_comparison", fake_plot)
    monkeypatch.setattr(common, "save_figure", fake_save)


def test_the_riderless_run_is_controller_c_on_the_same_eight(monkeypatch):
    seen = {}
    _stub_runs(monkeypatch, seen)
    g = EicGains(a0=150.0, a1=25.0)
    c = RiderConfig(
        radius=5.0,
        speed=2.3,
        duration=None,
        gains=g,
        period=0.02,
        params=BASE.params.replace(m_b=30.0),
        start_offset=0.2,
        transient=3.0,
        log_period=0.05,
    )
    assert rs.riderless_on_same_eight(c).metrics == {"who": "bike"}
    (s,) = seen["configs"]
    assert (s.scenario, s.radius, s.speed, s.duration) == ("figure8", 5.0, 2.3, c.run_duration)
    assert (s.gains, s.period, s.params, s.start_offset) == (g, 0.02, c.params, 0.2)
    assert (s.perturbation, s.transient, s.log_period) == (0.0, 3.0, 0.05)


@pytest.mark.parametrize("compare", [True, False])
def test_run_rider_scenario_writes_the_series_and_the_summary(compare, monkeypatch, tmp_path):
    # compare is True by default: the riderless run of C on the same "8" too
    seen = {}
    _stub_runs(monkeypatch, seen)
    out = tmp_path / "a" / "b"  # made, parents too
    c = dataclasses.replace(BASE, trunk="eic")
    got = rs.run_rider_scenario(c, str(out), **({} if compare else {"compare": False}))
    kinds = [type(x).__name__ for x in seen["configs"]]
    assert kinds == (["RiderConfig", "SimulationConfig"] if compare else ["RiderConfig"])
    assert seen["configs"][0] is c
    rider, bike = seen["plotted"]
    assert rider.config is c and (bike is None) == (not compare)
    assert seen["saved"] == ("figure", out / "rider_eight")
    summary = json.loads((out / "rider_result.json").read_text())
    want = {
        "config": c.to_dict(),
        "rider": {"who": "rider"},
        "riderless": {"who": "bike"} if compare else None,
    }
    assert summary == json.loads(json.dumps(want))
    assert {k: got[k] for k in want} == want
    assert got["paths"] == [out / "rider_eight.png", out / "rider_result.json"]
    with np.load(out / "rider_series.npz") as z:
        assert set(z.files) == {"t", *SERIES}
        np.testing.assert_array_equal(z["t"], rider.t)
        for g in SERIES:
            np.testing.assert_array_equal(z[g], rider.series[g])
    # a second run into the same folder replaces the files
    rs.run_rider_scenario(dataclasses.replace(c, radius=5.0), out, compare=False)
    assert json.loads((out / "rider_result.json").read_text())["config"]["radius"] == 5.0

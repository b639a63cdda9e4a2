"""Behaviour of the lines the coverage run found untested (docs/testing.md,
Scores): the campaign's bad inputs, its Wilson interval, its boundary and
its Ctrl-C path; the compare study's and the handover figure's branches.
No closed-loop run here: the campaign's engine is replaced where a test
needs runs, so each test takes well under a second or two."""

import json
import math

import pytest

from bikebot_drake.scenarios import campaign as cp
from bikebot_drake.simulation import SimulationConfig

# -- the campaign -------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"runs": 0}, r"--runs must be an integer >= 1, got 0"),
        ({"runs": 2.0}, r"--runs must be an integer >= 1, got 2\.0"),
        ({"values": []}, r"--values: no values"),
        ({"fault": "noise"}, r"--fault noise scales the paper sensors' noise: use --sensors paper"),
        ({"fault": "wind"}, r"--fault 'wind': expected one of delay, "),
        ({"fault": "mismatch:g"}, r"--fault 'mismatch:g': expected one of"),
        ({"fault": "steer_rate_limit", "values": [1.5]}, r"--fault steer_rate_limit --values 1\.5: Faults\."),
        ({"fault": "delay", "values": [0.01234]}, r"not a multiple of the period"),
    ],
)
def test_a_bad_campaign_is_refused_before_any_run(kwargs, match, tmp_path, monkeypatch):
    def no_runs(*a, **k):
        raise AssertionError("a run was started")

    monkeypatch.setattr(cp, "run_tasks", no_runs)
    args = {"fault": "gust", "values": [5.0], "runs": 1, "base": SimulationConfig(sensors="ideal"), **kwargs}
    with pytest.raises(ValueError, match=match) as exc:
        cp.run_campaign(tmp_path, **args)
    assert "\n" not in str(exc.value)


@pytest.mark.parametrize("k, n", [(0, 1), (1, 1), (0, 8), (7, 8), (8, 8), (3, 10), (50, 100)])
def test_the_wilson_interval_solves_its_defining_quadratic(k, n):
    """The interval's ends are the p with |k/n - p| = z sqrt(p (1 - p) / n)
    (the score test at 95 %), solved here as the quadratic in p."""
    z = 1.959963984540054
    ph = k / n
    a, b, c = 1 + z * z / n, -(2 * ph + z * z / n), ph * ph
    disc = math.sqrt(max(b * b - 4 * a * c, 0.0))
    lo, hi = (-b - disc) / (2 * a), (-b + disc) / (2 * a)
    got = cp.wilson_interval(k, n)
    assert got == pytest.approx((max(lo, 0.0), min(hi, 1.0)), abs=1e-12)
    assert got[0] <= ph <= got[1]
    assert cp.wilson_interval(0, 0) == (0.0, 1.0)  # no runs: nothing known


def _metrics(ok: bool, err=0.1):
    return {"completed": ok, "fell": not ok, "samples": 10, "end_cause": "duration reached" if ok else "fell",
            "position_error_mean_m": err, "position_error_max_m": 2 * err}  # fmt: skip


def _items(values, runs):
    return {f"k{v}_{s}": (v, s, None, None, None) for v in values for s in range(runs)}


def test_survives_up_to_stops_at_the_first_value_with_a_fall():
    """In the order given: a later value that survives again does not move
    the boundary; a first value with a fall gives None."""
    base = SimulationConfig()
    items = _items([1.0, 2.0, 3.0], 2)
    fell = {"k2.0_1"}
    metrics = {k: _metrics(k not in fell, err=0.1 * v) for k, (v, *_) in items.items()}
    s = cp.summarize("gust", [1.0, 2.0, 3.0], items, metrics, base)
    assert s["survives_up_to"] == 1.0
    r2 = s["results"][1]
    assert (r2["runs"], r2["successes"], r2["success_rate"]) == (2, 1, 0.5)
    assert r2["position_error_mean_m"] == pytest.approx(0.2)  # the survivor's only
    assert r2["end_causes"] == ["duration reached", "fell"]
    metrics["k1.0_0"] = _metrics(False)
    assert cp.summarize("gust", [1.0, 2.0, 3.0], items, metrics, base)["survives_up_to"] is None


def test_a_value_without_finished_runs_has_no_rate_and_no_errors():
    s = cp.summarize("delay", [0.0], _items([0.0], 2), {}, SimulationConfig())
    r = s["results"][0]
    assert r["runs"] == 0 and r["success_rate"] is None and r["ci95"] == [0.0, 1.0]
    assert r["position_error_mean_m"] is None and r["position_error_max_m"] is None
    assert s["survives_up_to"] is None


def test_the_scenario_record_leaves_out_what_the_scenario_ignores():
    s = cp.summarize("spindown", [], {}, {}, SimulationConfig(scenario="stationary", sensors="ideal"))
    assert s["scenario"]["speed_mps"] is None and s["scenario"]["radius_m"] is None
    assert s["fault_settings"]["law"].startswith("omega_s exp(")
    line = cp.summarize("gps_dropout", [], {}, {}, SimulationConfig(scenario="line"))
    assert line["scenario"]["radius_m"] is None and line["fault_settings"] == {"onset_s": 5.0}


def test_ctrl_c_writes_the_finished_runs_and_a_rerun_computes_only_the_rest(tmp_path, monkeypatch):
    calls = []

    def interrupted(task, todo, *, on_result, **kw):
        todo = list(todo)
        calls.append([k for k, _ in todo])
        on_result(todo[0][0], _metrics(True))  # one run finishes, then Ctrl-C
        raise KeyboardInterrupt

    monkeypatch.setattr(cp, "run_tasks", interrupted)
    kw = dict(fault="gust", values=[5.0, 10.0], runs=2, base=SimulationConfig(sensors="ideal"))
    with pytest.raises(KeyboardInterrupt):
        cp.run_campaign(tmp_path, **kw)
    partial = json.loads((tmp_path / "campaign.partial.json").read_text())
    assert [r["runs"] for r in partial["results"]] == [1, 0]
    assert partial["results"][0]["successes"] == 1

    def finish(task, todo, *, on_result, **kw):
        todo = list(todo)
        calls.append([k for k, _ in todo])
        for k, _ in todo:
            on_result(k, _metrics(True))

    monkeypatch.setattr(cp, "run_tasks", finish)
    s = cp.run_campaign(tmp_path, **kw)
    assert len(calls[0]) == 4 and len(calls[1]) == 3  # the stored run is read back
    assert calls[0][0] not in calls[1]
    assert [r["runs"] for r in s["results"]] == [2, 2] and s["survives_up_to"] == 10.0


# -- the figures of the switching speeds and the hand-over --------------------


def _switching_summary(v2_star):
    return {
        "v1_star_vs_margin": [{"margin_deg": m, "v1_star_mps": v}
                              for m, v in ((0.0, 0.8), (1.0, 1.2), (2.0, None), (3.0, None))],
        "v1_criterion": {"margin_deg": 1.0, "orbit_amplitude_deg": 2.0},
        "paper_v1_star_mps": 1.2,
        "v2_criterion": {"torque_ratio": 1.0},
        "paper_v2_star_mps": 1.9,
        "v2_star_mps": v2_star,
        "v2_star_vs_ratio": [{"steer_limit_deg": 20.0, "torque_ratio": r, "v2_mps": v}
                             for r, v in ((0.5, 1.39), (1.0, 1.9), (2.0, None))],
    }  # fmt: skip


def test_the_switching_figure_marks_margins_without_v1_and_a_missing_v2():
    import matplotlib

    matplotlib.use("Agg")
    from bikebot_drake.viz.switching_speeds import plot_switching_criteria

    a, b = plot_switching_criteria(_switching_summary(None)).axes
    none = [ln for ln in a.get_lines() if ln.get_label() == "no grid speed qualifies"]
    assert len(none) == 1
    assert list(none[0].get_xdata()) == [2.0, 3.0] and list(none[0].get_ydata()) == [0.0, 0.0]
    assert list(a.get_lines()[0].get_ydata()) == [0.8, 1.2]  # the step: the speeds that exist
    curve = next(ln for ln in b.get_lines() if "20 deg" in ln.get_label())
    assert list(curve.get_xdata()) == [0.5, 1.0]  # the ratio without a crossing is left out
    assert not [ln for ln in b.get_lines() if ln.get_label().startswith("v2* =")]
    assert any("v2* = none" in t.get_text() for t in b.texts)
    assert [t.get_text() for t in b.get_xticklabels()] == ["0.5", "1", "2"]

    a, b = plot_switching_criteria(_switching_summary(1.9)).axes
    star = [ln for ln in b.get_lines() if ln.get_label() == "v2* = 1.90 m/s"]
    assert len(star) == 1 and list(star[0].get_xydata()[0]) == [1.0, 1.9]
    assert not any("v2* = none" in t.get_text() for t in b.texts)


def test_the_handover_figure_puts_each_state_on_its_nearest_panel():
    """A panel per (held pivot rate, pivot angle); a hand-over state on the
    panel nearest its own pivot angle and rate, a dot or square when it
    recovers and a cross when not; mode changes the gyro does not take over
    are not drawn."""
    import matplotlib

    matplotlib.use("Agg")
    import numpy as np

    from bikebot_drake.viz.switching_speeds import plot_handover_regions

    grid = np.zeros((3, 3), int)
    grid[1, 1] = 1
    regions = [{"pivot_deg": pd, "pivot_rate_rad_s": pr, "area_deg2_per_s": 30.0 + pd + pr,
                "fraction": 0.1, "recovered": grid.tolist()}
               for pr in (0.0, 0.5) for pd in (-20.0, 0.0)]  # fmt: skip

    def state(kind, roll, pivot, rate, recovers=None):
        a, b = kind.split("->")
        s = {"from": a, "to": b, "roll_deg": roll, "roll_rate_deg_s": -roll, "pivot_deg": pivot,
             "pivot_rate_rad_s": rate}  # fmt: skip
        return s if recovers is None else {**s, "recovers": recovers}

    study = {
        "regions": regions, "rolls_deg": [-1.0, 0.0, 1.0], "roll_rates_deg_s": [-1.0, 0.0, 1.0],
        "momentum_N_m_s": 11.31, "horizon_s": 10.0,
        "runs": {"C": {"handovers": [state("stationary->moving", 0.1, 0.0, 0.0),
                                     state("moving->transition", 0.2, 15.0, 0.4, True),
                                     state("transition->stationary", 0.3, -18.0, 0.1, False)]}},
    }  # fmt: skip
    fig = plot_handover_regions(study)
    panels = [ax for ax in fig.axes if ax.get_title()]
    assert len(panels) == 4
    by_title = {ax.get_title().split("\n")[0]: ax for ax in panels}
    assert set(by_title) == {f"pivot {pd:+g} deg, {pr:+g} rad/s" for pd in (-20, 0) for pr in (0, 0.5)}
    assert "area 10.5 deg x deg/s" in by_title["pivot -20 deg, +0.5 rad/s"].get_title()

    def drawn(ax):
        return [(ln.get_xdata()[0], ln.get_marker()) for ln in ax.get_lines() if len(ln.get_xdata()) == 1]

    assert drawn(by_title["pivot +0 deg, +0.5 rad/s"]) == [(0.2, "o")]  # 15 deg, 0.4 rad/s: nearest
    assert drawn(by_title["pivot -20 deg, +0 rad/s"]) == [(0.3, "x")]  # does not recover
    assert drawn(by_title["pivot +0 deg, +0 rad/s"]) == []  # stationary->moving: not the gyro's
    assert len(fig.legends) == 1 and len(fig.legends[0].get_texts()) == 2


# -- the C against C-bar comparison -------------------------------------------


@pytest.mark.parametrize(
    "ci, said",
    [
        ([-0.2, -0.01], "C-bar smaller"),
        ([0.01, 0.2], "C-bar larger"),
        ([-0.1, 0.1], "no difference resolved"),
        ([-0.1, 0.0], "no difference resolved"),  # 0 inside the closed interval
        ([math.nan, math.nan], "not resolved (fewer than 2 pairs)"),
        ([None, 0.1], "not resolved (fewer than 2 pairs)"),
        (None, "not resolved (fewer than 2 pairs)"),
    ],
)
def test_the_verdict_follows_the_interval(ci, said):
    from bikebot_drake.scenarios.compare import verdict

    assert verdict({"ci95": ci}) == said


def test_an_unknown_factor_is_refused_before_any_run(monkeypatch):
    from bikebot_drake.scenarios import compare as cmp

    monkeypatch.setattr(cmp, "compare_c_cbar", lambda **k: pytest.fail("a run was started"))
    with pytest.raises(ValueError, match=r"factor 'wind=2': expected one of paper, gamma_w_max=100"):
        cmp.factor_sweep(factors=("paper", "wind=2"))


def test_each_factor_changes_only_its_setting():
    from bikebot_drake.scenarios import compare as cmp

    base = SimulationConfig(sensors="paper")
    for name, (_, change) in cmp.FACTORS.items():
        cfg, sensors = cmp._apply_factor(base, "paper", change)
        diff = {
            f
            for f in ("omega_s", "eps_d", "gamma_w_max")
            if getattr(cfg.params, f) != getattr(base.params, f)
        }
        want = {"paper": set(), "gamma_w_max=100": {"gamma_w_max"}, "eps_d=0": {"eps_d"},
                "sensors=ideal": set(), "omega_s=2x": {"omega_s"}}[name]  # fmt: skip
        assert diff == want, name
        assert sensors == ("ideal" if name == "sensors=ideal" else "paper")
    doubled, _ = cmp._apply_factor(base, "paper", cmp.FACTORS["omega_s=2x"][1])
    assert doubled.params.omega_s == 2 * base.params.omega_s  # a factor on the flywheel's spin, not a value
    assert cmp._apply_factor(base, "paper", cmp.FACTORS["gamma_w_max=100"][1])[0].params.gamma_w_max == 100.0


def test_a_stored_run_whose_series_and_times_differ_is_rejected():
    from bikebot_drake.scenarios.compare import _check

    good = {"numbers": {"end_cause": "fell"}, "metrics": {"end_cause": "fell"}, "t": [0.0, 0.01],
            "series": {"state": [[0.0, 0.1]] * 9}}  # fmt: skip
    _check(good)
    _check({**good, "t": [], "series": {}})  # kept without series (keep_series=False)
    with pytest.raises(ValueError, match="the series and the times differ in length"):
        _check({**good, "t": [0.0]})
    with pytest.raises(KeyError):
        _check({"numbers": {}, "metrics": {"end_cause": "fell"}, "t": [], "series": {}})


def _side(cause, ie=None, peak=None):
    return {"integrated_error_m_s": ie, "peak_error_m": peak, "end_cause": cause,
            "gyro_active_fraction": 0.25, "pivot_max_deg": 12.0}  # fmt: skip


def test_the_table_says_why_a_case_is_not_compared():
    from bikebot_drake.scenarios.compare import markdown_table

    every_seed_fell = {
        "scenario": "figure8", "radius_m": 4.0, "speed_mps": 2.6, "C": _side("fell"), "Cbar": _side("fell"),
        "n_pairs": 0, "seeds": [0, 1], "integrated_error_C": None, "integrated_error_Cbar": None,
        "peak_error_C": None, "peak_error_Cbar": None, "ci95": None, "relative_change": None,
        "not_compared": [{"seed": 0, "C": "fell", "Cbar": "duration reached"}], "gyro_active_fraction": None,
    }  # fmt: skip
    one_seed = {
        "scenario": "line", "radius_m": None, "speed_mps": 2.1, "C": _side("fell"),
        "Cbar": _side("duration reached", 1.0, 0.2), "cbar_smaller_integrated": None,
        "cbar_smaller_peak": None,
    }  # fmt: skip
    compared = {**one_seed, "C": _side("duration reached", 2.0, 0.3), "cbar_smaller_integrated": True,
                "cbar_smaller_peak": False}  # fmt: skip
    lines = markdown_table([every_seed_fell, one_seed, compared]).splitlines()[2:]
    cells = [[c.strip() for c in line.strip("|").split("|")] for line in lines]
    assert cells[0][3] == "0/2" and cells[0][6] == "-" and cells[0][10] == "-"
    assert cells[0][9] == "not comparable (every seed: C fell, C-bar duration reached)"
    assert cells[1][1] == "-" and cells[1][9] == "not comparable (C: fell; C-bar: duration reached)"
    assert cells[1][4] == "-" and cells[1][5] == "1.0000" and cells[1][10] == "25 %"
    assert cells[2][9] == "integrated yes, peak no" and cells[2][11] == "12.0"


def test_a_mismatch_value_is_the_controllers_scale_of_that_parameter():
    f = cp.faults_of("mismatch:l", 0.8)
    assert (f.mismatch_param, f.mismatch_scale) == ("l", 0.8)
    assert f.controller_params(SimulationConfig().params).l == pytest.approx(
        0.8 * SimulationConfig().params.l
    )


def test_a_comparison_without_seeds_is_refused():
    from bikebot_drake.scenarios.compare import compare_c_cbar

    with pytest.raises(ValueError, match="seeds: no seeds"):
        compare_c_cbar(seeds=[], cases=(("line", 6.0),))


# -- the hand-over study ------------------------------------------------------


class _SwitchingRun:
    """A logged switching run (stationary -> moving -> transition ->
    stationary): upright and at rest at the first gyro hand-over, 25 deg
    over at the second, far outside the gyro's region."""

    def __init__(self):
        import numpy as np

        self.t = np.arange(8) * 0.01
        self.metrics = {"end_cause": "duration reached"}
        self.s = {
            "mode": np.array([0, 0, 1, 1, 2, 2, 0, 0], float),
            "speed": np.zeros(8), "steer": np.zeros(8),
            "roll": np.radians([0, 0, 0, 0, 0, 0, 25, 25]), "roll_rate": np.zeros(8),
            "pivot": np.zeros(8), "pivot_rate": np.zeros(8),
        }  # fmt: skip

    def get(self, name):
        return self.s[name]


def test_the_study_runs_each_gyro_handover_through_the_region_criterion(monkeypatch):
    import bikebot_drake.loop.run as loop_run
    from bikebot_drake.analysis import handover as ho
    from bikebot_drake.analysis import roa

    params = SimulationConfig().params.replace(omega_s=314.16)
    cfg = roa.RoaConfig(speed=0.0, controller="gyro", grid=3, horizon=1.0, params=params)
    sim = SimulationConfig(scenario="switching", speed=2.1, controller="Cbar", params=params, seed=3)
    monkeypatch.setattr(loop_run, "run", lambda config: _SwitchingRun())
    study = ho.handover_study(cfg, {"run": sim}, pivots_deg=(0.0,), pivot_rates=(0.0,))
    rec = study["runs"]["run"]
    assert (rec["controller"], rec["seed"], rec["omega_s_rad_s"], rec["end_cause"]) == (
        "Cbar", 3, 314.16, "duration reached")  # fmt: skip
    kinds = [(h["from"], h["to"], h.get("recovers")) for h in rec["handovers"]]
    # the gyro takes over at the last two; upright at rest recovers, 25 deg over does not
    assert kinds == [("stationary", "moving", None), ("moving", "transition", True),
                     ("transition", "stationary", False)]  # fmt: skip
    assert len(study["regions"]) == 1 and study["momentum_N_m_s"] == pytest.approx(params.I_z * 314.16)

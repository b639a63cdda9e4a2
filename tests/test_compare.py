"""C against C-bar paired by seed (scenarios/compare.py): the interval, the
runs C shares across gyro-only settings, the case names."""

import numpy as np
import pytest

from bikebot_drake.scenarios import compare as cmp


def test_t_interval_covers_the_mean_95_percent_of_the_time():
    rng = np.random.default_rng(5)
    hits = 0
    trials = 4000
    for _ in range(trials):
        lo, hi = cmp.t_interval(rng.normal(0.3, 2.0, 10))
        hits += lo <= 0.3 <= hi
    assert abs(hits / trials - 0.95) < 0.012  # binomial sd 0.0034
    assert all(np.isnan(cmp.t_interval([1.0])))


def test_c_ignores_the_gyro_only_parameters():
    """C's run does not read gamma_w^max or eps_d, so one run serves all
    their values (C_IGNORES): the runs with other values are bit-identical."""
    from bikebot_drake.loop.run import run
    from bikebot_drake.simulation import SimulationConfig

    cfg = SimulationConfig(scenario="circle", radius=4.0, duration=1.5, transient=0.5, sensors="paper")
    other = cfg.replace(params=cfg.params.replace(gamma_w_max=100.0, eps_d=0.0))
    a, b = run(config=cfg), run(config=other)
    np.testing.assert_array_equal(a.series["state"], b.series["state"])
    assert cmp._c_config(other.replace(controller="Cbar")).params == cfg.params


def test_case_names_and_bad_names():
    assert cmp.parse_cases(["all"]) == cmp.PAPER_CASES == cmp.parse_cases(None)
    assert cmp.parse_cases(["figure8-R6", "line", "line"]) == (("figure8", 6.0), ("line", 6.0))
    with pytest.raises(ValueError, match=r"--scenario 'circle-R5': expected one of line, circle-R4"):
        cmp.parse_cases(["circle-R5"])


def test_paired_rows_leave_out_seeds_that_fell_and_state_the_verdict():
    def numbers(ie, cause="duration reached"):
        return {"integrated_error_m_s": ie, "peak_error_m": 0.1 if ie else None, "end_cause": cause,
                "gyro_active_fraction": 0.1, "pivot_rate_rms_rad_s": 0.0, "pivot_command_rms_rad_s": 0.0,
                "theorem1_bound_m": 1.0, "theorem1_k0_m_s3": 0.1}  # fmt: skip

    stored = {}
    for sd, (c, cb) in enumerate([(1.0, 0.9), (2.0, 1.78), (1.0, 0.91), (1.0, None)]):
        stored[("line", 6.0, "C", sd)] = {"numbers": numbers(c)}
        stored[("line", 6.0, "Cbar", sd)] = {
            "numbers": numbers(cb, "fell" if cb is None else "duration reached")
        }
    row = cmp._paired("line", 6.0, range(4), stored)
    rel = [-0.1, -0.11, -0.09]
    assert row["n_pairs"] == 3 and row["not_compared"] == [
        {"seed": 3, "C": "duration reached", "Cbar": "fell"}
    ]
    assert row["relative_change"] == pytest.approx(np.mean(rel))
    lo, hi = row["ci95"]
    assert lo < np.mean(rel) < hi < 0
    assert cmp.verdict(row) == "C-bar smaller"
    assert cmp.verdict({"ci95": [-0.1, 0.2]}) == "no difference resolved"
    assert cmp.verdict({"ci95": None}).startswith("not resolved")


def test_factor_figure_has_a_panel_per_scenario_and_an_interval_per_setting():
    """Each scenario's panel carries one interval per setting, centred on
    the row's mean change in per cent, and one mark per seed."""
    import matplotlib

    matplotlib.use("Agg")
    from bikebot_drake.viz.claims import plot_factor_sweep

    def row(name, mean):
        per = [mean - 0.01, mean, mean + 0.01]
        return {"name": name, "relative_change": mean, "ci95": [mean - 0.02, mean + 0.02], "n_pairs": 3,
                "per_seed": [{"relative_change": v} for v in per], "seeds": [0, 1, 2]}  # fmt: skip

    names = ["line", "circle-R4", "circle-R6", "figure8-R4"]
    settings = {"paper": "the paper's", "eps_d=0": "eps_d = 0"}
    sweep = {"settings": settings,
             "rows": {f: [row(n, 0.01 * (i + 1) * (k + 1)) for i, n in enumerate(names)]
                      for k, f in enumerate(settings)}}  # fmt: skip
    fig = plot_factor_sweep(sweep)
    panels = [ax for ax in fig.axes if ax.get_title()]
    assert [ax.get_title() for ax in panels] == names
    for i, ax in enumerate(panels):
        centres = sorted(line.get_xdata()[0] for line in ax.lines if line.get_marker() == "o")
        assert centres == pytest.approx([100 * 0.01 * (i + 1) * (k + 1) for k in range(len(settings))])
        seeds = [line for line in ax.lines if line.get_gid() == "seed"]
        assert sum(len(line.get_xdata()) for line in seeds) == 3 * len(settings)

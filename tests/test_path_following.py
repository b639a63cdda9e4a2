"""Path following with time suspension (bikebot_drake/trajectories/progress.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bikebot_drake.controllers.eic_laws import DIAGNOSTIC_NAMES
from bikebot_drake.loop.build import build_diagram
from bikebot_drake.loop.run import run
from bikebot_drake.simulation import SimulationConfig
from bikebot_drake.trajectories import Circle, FigureEight
from bikebot_drake.trajectories.progress import (
    PathFollowing,
    PathFollowingSource,
    cross_track_error,
    progress_derivatives,
    progress_rates,
    progress_target,
    time_scaled,
)

PF = PathFollowing(enabled=True)


def test_time_scaled_is_the_chain_rule_of_a_circle_on_a_warped_clock():
    """r(t) = p(tau(t)) for a circle and tau = t + 0.3 sin(t), differentiated
    symbolically by sympy (an independent derivation of Faa di Bruno)."""
    sp = pytest.importorskip("sympy")
    R, v = 4.0, 2.6
    w = v / R
    ts = sp.symbols("t")
    tau = ts + sp.Rational(3, 10) * sp.sin(ts)
    px, py = R * sp.sin(w * tau), R - R * sp.cos(w * tau)
    circle = Circle(radius=R, speed=v)
    for t in (0.0, 0.7, 2.9):
        taus = [float(sp.diff(tau, ts, k).subs(ts, t)) for k in range(5)]
        got = time_scaled(circle.derivatives(np.asarray(taus[0])), taus[1:])
        want = [[float(sp.diff(c, ts, k).subs(ts, t)) for c in (px, py)] for k in range(5)]
        np.testing.assert_allclose(np.asarray(got, float), want, rtol=1e-12, atol=1e-12)


def test_cascade_derivatives_are_the_derivatives_of_its_flow():
    """tau'' .. tau'''' of progress_derivatives equal the rates of the lags
    differentiated along progress_rates (held sigma)."""
    rng = np.random.default_rng(3)
    for _ in range(5):
        rho, sigma = rng.uniform(0, 1, 3), rng.uniform(0, 1)
        d = progress_derivatives(PF, rho, sigma)
        r1 = progress_rates(PF, rho, sigma)  # rho'
        a = PF.filter_rate_per_s
        r2 = np.array([-a * r1[0], a * (r1[0] - r1[1]), a * (r1[1] - r1[2])])  # rho''
        r3 = np.array([-a * r2[0], a * (r2[0] - r2[1]), a * (r2[1] - r2[2])])  # rho'''
        np.testing.assert_allclose(d, [rho[2], r1[2], r2[2], r3[2]], rtol=1e-12, atol=1e-12)


def test_target_is_below_one_exactly_when_the_criterion_fires():
    rng = np.random.default_rng(0)
    cross = rng.uniform(-2.5, 2.5, 4000)
    sat = (rng.uniform(size=cross.size) < 0.3).astype(float)
    sigma = progress_target(PF, cross, sat)
    fires = (np.abs(cross) > PF.error_start_m) | (sat > 0)
    assert np.all((sigma < 1) == fires)
    assert np.all(sigma[~fires] == 1.0)
    assert sigma.min() >= PF.min_rate and sigma.max() <= 1.0
    # the error branch falls linearly to min_rate at error_stop_m and stays there
    assert progress_target(PF, PF.error_stop_m + 1.0, 0.0) == PF.min_rate
    mid = 0.5 * (PF.error_start_m + PF.error_stop_m)
    assert progress_target(PF, mid, 0.0) == pytest.approx(0.5 * (1 + PF.min_rate))


def test_cross_track_error_ignores_the_along_track_part():
    v = np.array([math.cos(0.4), math.sin(0.4)])
    n = np.array([-v[1], v[0]])  # to the right of travel (frame N: Y right of X)
    assert cross_track_error(0.7 * v, v * 2.6) == pytest.approx(0.0, abs=1e-15)
    assert cross_track_error(0.3 * n + 5 * v, v) == pytest.approx(0.3)


@pytest.mark.parametrize(
    "field,value",
    [
        ("error_start_m", -0.1),
        ("error_stop_m", 0.2),  # below error_start_m
        ("feasibility_rate", 1.5),
        ("min_rate", -0.1),
        ("filter_rate_per_s", 0.0),
        ("period", math.nan),
    ],
)
def test_bad_settings_name_the_field(field, value):
    with pytest.raises(ValueError, match=f"PathFollowing.{field}"):
        PathFollowing(**{field: value})


def test_off_builds_the_plain_source_and_ignores_the_settings():
    """Off, the diagram is today's (TrajectorySource, no progress) and the
    settings of the disabled law change nothing, bit for bit."""
    base = SimulationConfig(scenario="figure8", radius=4.0, speed=2.6, duration=2.0)
    other = base.replace(path_following=PathFollowing(feasibility_rate=0.0, error_start_m=0.0, min_rate=0.1))
    diagram, h = build_diagram(base)
    assert not isinstance(h["trajectory"], PathFollowingSource)
    assert "progress" not in h["loggers"]
    a, b = run(config=base), run(config=other)
    assert "progress" not in a.series and "time_lost_s" not in a.metrics
    for k in a.series:
        np.testing.assert_array_equal(a.series[k], b.series[k])


def test_on_the_4m_eight_at_2_6_slows_by_the_criterion_and_does_not_fall():
    """The R = 4 m "8" at 2.6 m/s, which falls at the curvature step on the
    nominal schedule, is run through the step (nominal 9.67 s) and 4 s on."""
    cfg = SimulationConfig(scenario="figure8", radius=4.0, speed=2.6, duration=14.0)
    nominal = run(config=cfg)
    assert nominal.metrics["fell"]  # the problem this solves
    res = run(config=cfg.replace(path_following=PF))
    m = res.metrics
    assert m["completed"], m["end_cause"]
    rho, sigma = res.get("progress_rate"), res.get("progress_target")
    assert np.all((rho >= 0) & (rho <= 1)) and np.all((sigma >= 0) & (sigma <= 1))
    assert m["progress_rate_min"] < 1 and m["time_lost_s"] > 0
    np.testing.assert_allclose(res.get("time_lost"), res.t - res.get("tau"), atol=1e-9)
    # the logs are published before the samples at their time: sigma logged
    # at k is the criterion on what the log shows at k - 1 (errors and tau)
    d = res.series["diagnostics"]
    ex, ey, sat = (d[DIAGNOSTIC_NAMES.index(n)] for n in ("e_x", "e_y", "saturated"))
    traj = FigureEight(radius=4.0, speed=2.6, duration=14.0)
    vel = traj.derivatives(res.get("tau"))[1]
    want = progress_target(PF, cross_track_error((ex[:-1], ey[:-1]), vel[:, :-1]), sat[:-1])
    np.testing.assert_allclose(sigma[1:], want, atol=1e-12)
    # it slows only once the criterion has fired: rho is exactly 1 until the
    # first sigma < 1 takes effect (logged at the end of its interval), and
    # falls in that interval
    first = int(np.argmax(sigma < 1))
    assert np.all(rho[:first] == 1.0) and rho[first] < 1.0


def test_on_but_never_fired_keeps_the_nominal_schedule():
    """Where the criterion never fires (a circle started on its reference),
    the progress rate stays exactly 1 and the reference is the nominal one."""
    cfg = SimulationConfig(
        scenario="circle", radius=6.0, speed=2.1, duration=3.0, start_offset=0.0, perturbation=0.0
    )
    res = run(config=cfg.replace(path_following=PF))
    assert np.all(res.get("progress_target") == 1.0) and np.all(res.get("progress_rate") == 1.0)
    np.testing.assert_allclose(res.get("tau"), res.t, atol=1e-9)
    nominal = run(config=cfg)
    np.testing.assert_allclose(res.series["reference"], nominal.series["reference"], atol=1e-8)
    np.testing.assert_allclose(res.series["state"], nominal.series["state"], atol=1e-6)


def test_cli_flag_sets_path_following_and_the_rider_refuses_it():
    from bikebot_drake.cli import CliError, parser
    from bikebot_drake.cli.simulate import rider_config, simulation_config

    args = parser().parse_args(
        ["simulate", "--scenario", "figure8", "--path-following", "--set", "path_following.min_rate=0.6"]
    )
    cfg = simulation_config(args)
    assert cfg.path_following.enabled and cfg.path_following.min_rate == 0.6
    assert not simulation_config(parser().parse_args(["simulate"])).path_following.enabled
    with pytest.raises(CliError, match="--path-following"):
        rider_config(parser().parse_args(["simulate", "--model", "rider", "--path-following"]))
    with pytest.raises(ValueError, match="path_following"):
        SimulationConfig(scenario="stationary", path_following=PF)


@pytest.mark.parametrize(
    "argv,match",
    [
        (["--scenario", "figure8", "--path-following", "--set", "path_following.min_rate=2"], "min_rate"),
        (["--scenario", "figure8", "--set", "path_following.error_stop_m=0.1"], "error_stop_m"),
        (["--scenario", "stationary", "--path-following"], "path_following"),
    ],
)
def test_bad_path_following_input_exits_2_with_one_line(argv, match, capsys, tmp_path):
    from bikebot_drake.cli import main

    assert main(["simulate", *argv, "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and match in err

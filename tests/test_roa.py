"""Regions of attraction (sampled and SOS), v1*/v2*, Fig. 4 and `bikebot roa`."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from bikebot_drake import cli
from bikebot_drake.analysis import roa, sos
from bikebot_drake.analysis.roa_study import parse_speeds
from bikebot_drake.analysis.switching_speeds import (
    SwitchCriteria,
    capacity_crossing_speed,
    choose_switch_speeds,
    stationary_states,
    steering_torque_curve,
)
from bikebot_drake.controllers.gyro import limit_pivot_rate
from bikebot_drake.params import BikebotParams

ROOT = Path(__file__).resolve().parents[1]


# --- SOS machinery ----------------------------------------------------------


def test_known_case_gives_unit_interval():
    """x' = -x + x^3 with V = x^2: the region is |x| < 1."""
    rho = sos.known_case_rho()
    assert abs(math.sqrt(rho) - 1.0) < 1e-3


def test_drake_region_of_attraction_agrees_on_known_case():
    from pydrake.symbolic import Variable
    from pydrake.systems.analysis import RegionOfAttraction, RegionOfAttractionOptions
    from pydrake.systems.primitives import SymbolicVectorSystem

    x = Variable("x")
    system = SymbolicVectorSystem(state=[x], dynamics=[-x + x**3])
    context = system.CreateDefaultContext()
    context.SetContinuousState([0.0])
    V = RegionOfAttraction(system, context, RegionOfAttractionOptions())
    # {V <= 1} = {|x| <= x_edge}; V is quadratic, so x_edge = 1 / sqrt(V(1))
    edge = 1.0 / math.sqrt(V.Evaluate({list(V.GetVariables())[0]: 1.0}))
    assert abs(edge - 1.0) < 1e-3


def test_certificate_of_reversed_van_der_pol_passes_sampling():
    """A certified {V <= rho} of x' = -y, y' = x + (x^2 - 1) y: no sampled
    state inside may fail to converge (RK4 on the true system)."""
    from pydrake.solvers import MathematicalProgram
    from pydrake.symbolic import Polynomial, Variables

    prog = MathematicalProgram()
    x, y = prog.NewIndeterminates(2, "z")
    zs = Variables([x, y])
    f = [Polynomial(-y, zs), Polynomial(x + (x * x - 1) * y, zs)]
    A = np.array([[0.0, -1.0], [1.0, -1.0]])
    P = sos.quadratic_lyapunov(A)
    V = Polynomial(P[0, 0] * x * x + 2 * P[0, 1] * x * y + P[1, 1] * y * y, zs)
    rho = sos.certify_region(f, [x, y], V, rho_max=10.0, tol=1e-3)
    assert rho is not None and rho > 0.5
    rng = np.random.default_rng(3)
    L = np.linalg.cholesky(np.linalg.inv(P) * rho)
    d = rng.standard_normal((2, 400))
    z = L @ (d / np.linalg.norm(d, axis=0) * np.sqrt(rng.uniform(0, 1, 400)))

    def F(z):
        return np.array([-z[1], z[0] + (z[0] ** 2 - 1) * z[1]])

    h = 0.01
    for _ in range(3000):
        k1 = F(z)
        k2 = F(z + h / 2 * k1)
        k3 = F(z + h / 2 * k2)
        k4 = F(z + h * k3)
        z = z + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    assert np.all(np.isfinite(z)) and np.abs(z).max() < 1e-3
    # and the estimate is an inner one: the true region's edge (the
    # unstable limit cycle crosses x = 0 near |y| = 2.17) lies outside
    assert rho < P[1, 1] * 2.2**2


# --- the batched sweep ------------------------------------------------------


def test_batched_pivot_limiter_matches_the_scalar_one():
    # One function serves the controller (floats) and the sweep (batches).
    p = BikebotParams()
    rng = np.random.default_rng(0)
    pivot = rng.uniform(-1.7, 1.7, 500)
    cmd = rng.uniform(-10, 10, 500)
    prev = rng.uniform(-6, 6, 500)
    batch = limit_pivot_rate(p, pivot, cmd, prev, 0.01)
    scalar = [float(limit_pivot_rate(p, a, b, c, 0.01)) for a, b, c in zip(pivot, cmd, prev, strict=True)]
    np.testing.assert_allclose(batch, scalar, rtol=0, atol=1e-12)


@pytest.mark.parametrize("cfg", [roa.RoaConfig(speed=1.2), roa.RoaConfig(speed=0.0, controller="gyro")])
def test_sweep_calls_the_diagrams_law(cfg):
    """The batch runs the very law the Drake diagram of the same run holds:
    same class, same settings (gains, orbit, period, lag horizon, ...)."""
    from bikebot_drake.loop.build import build_diagram

    _, h = build_diagram(roa.drake_config(cfg))
    ours = roa.loop_laws(cfg)
    theirs = (h["controller"] if cfg.controller == "eic" else h["gyro"]).law
    assert type(ours) is type(theirs) and vars(ours) == vars(theirs)


@pytest.mark.parametrize(
    ("angle", "rate", "stop"),
    [(5, 1, "steer_max"), (5, 0, "steer_max"), (8, 2, "phi_w_max")],
    ids=["steer", "steer-negative", "pivot"],
)
def test_batch_step_splits_at_the_stop_as_the_plant_moves(angle, rate, stop):
    """A held rate that drives an angle onto its stop within a sample: the
    batch lands on the stop exactly and matches an event-located reference
    (solve_ivp to the hit, then on with the plant's stopped rate)."""
    from scipy.integrate import solve_ivp

    from bikebot_drake.plant import equations as eq

    p = BikebotParams()
    limit = getattr(p, stop)
    sign = -1.0 if rate == 0 else 1.0
    x0 = np.zeros(9)
    x0[3], x0[6], x0[7] = 2.0, math.radians(5), math.radians(-10)
    x0[angle] = sign * (limit - 0.004)
    u = np.array([0.3, 0.0, 0.0])
    u[1 if angle == 5 else 2] = sign * 1.0  # reaches the stop 4 ms into the 10 ms sample
    if angle == 5:
        u[2] = 0.5
    x, down, reached = roa._hold_sample(p, x0[:, None].copy(), u[:, None], 0.01, 2)
    assert reached[0] and not down[0]
    assert x[angle, 0] == sign * limit  # on the stop, not past it

    def f(t, y):
        return eq.plant_dynamics(p, y, u)

    def hit(t, y):
        return abs(y[angle]) - limit

    hit.terminal = True
    a = solve_ivp(f, (0, 0.01), x0, events=hit, rtol=1e-12, atol=1e-13)
    y = a.y[:, -1].copy()
    y[angle] = sign * limit
    b = solve_ivp(f, (a.t[-1], 0.01), y, rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(x[:, 0], b.y[:, -1], rtol=0, atol=1e-9)


def test_eic_region_is_mirror_symmetric_and_holds_the_origin():
    """On a straight line the bike is symmetric: (roll, rate) recovers iff
    (-roll, -rate) does."""
    res = roa.sampled_roa(roa.RoaConfig(speed=2.0, grid=11, horizon=3.0))
    assert res.recovered[5, 5]
    assert np.array_equal(res.recovered, res.recovered[::-1, ::-1])
    assert 0 < res.fraction < 1  # the grid reaches past the region


#: Grid and horizon (s) of the batch-against-Drake test (see its docstring).
AGREEMENT_GRID, AGREEMENT_HORIZON = 15, 2.0


@pytest.mark.slow
@pytest.mark.parametrize(
    "cfg",
    [
        roa.RoaConfig(speed=0.6, grid=AGREEMENT_GRID, horizon=AGREEMENT_HORIZON),
        roa.RoaConfig(speed=1.2, grid=AGREEMENT_GRID, horizon=AGREEMENT_HORIZON),
        roa.RoaConfig(speed=2.4, grid=AGREEMENT_GRID, horizon=AGREEMENT_HORIZON),
        roa.RoaConfig(speed=0.0, controller="gyro", grid=AGREEMENT_GRID, horizon=AGREEMENT_HORIZON),
    ],
    ids=["eic-0.6mps", "eic-1.2mps", "eic-2.4mps", "gyro-standstill"],
)
def test_batch_and_drake_classify_alike(cfg):
    """Every point of the grid through the batch and through the Drake
    Simulator on the real diagram (loop.build.build_diagram, Drake's
    error-controlled RK3): all classified alike, saturating points (steering
    or pivot onto a stop) included.

    The full 21 x 21 grids with a 3 s horizon were measured once (docs/roa.md:
    1764/1764 alike, 1291 of them saturating), but their Drake runs take about
    10 min on this shared 2-core machine. To stay within about 3 min the test
    keeps the largest grid that fits, 15 x 15, with a 2 s horizon.

    The Drake runs stay in this process (jobs=1): a local cluster of 2
    workers made the 1.2 m/s case cost 16.0 s CPU instead of 3.9 s (the
    workers' start and imports), and the suite already runs on every core.
    That agreement() gives the same answer on the engine is
    test_whipple_engine.py's test_agreement_on_the_engine_equals_the_one_process_run."""
    a = roa.agreement(cfg, cfg.grid**2, jobs=1)
    assert a["fraction"] == 1.0, a["disagreements"]
    assert a["saturated"] > 0  # the stops are part of what is compared
    assert 0 < a["recovered"] < a["n"]  # both outcomes, or it tests little


# --- v1*, v2* and Fig. 4 ------------------------------------------------------


@pytest.mark.parametrize(
    ("v", "steer_deg"),
    [(1.0, 5.0), (2.0, 10.0), (3.0, 20.0)],
)
def test_fig4_matches_the_formula_of_sec_3_4_by_hand(v, steer_deg):
    # Table 1: m_b 51 kg, h_b 0.64 m, l_b 0.27 m, l 1.1 m, l_t 0.06 m, eps 20 deg
    d = math.radians(steer_deg)
    hand = 51.0 * math.tan(d) / 1.1 * (0.64 * math.cos(math.radians(20)) * v**2 - 9.8 * 0.06 * 0.27)
    assert float(steering_torque_curve(BikebotParams(), v, d)) == pytest.approx(hand, rel=1e-12)


def test_capacity_crossing_by_hand():
    """tau_s(v, 20 deg) = I_z omega_s u_w^max solved for v by hand."""
    cap = 0.036 * 1500 * 2 * math.pi / 60 * 6.0
    d = math.radians(20)
    v = math.sqrt((cap * 1.1 / (51 * math.tan(d)) + 9.8 * 0.06 * 0.27) / (0.64 * math.cos(math.radians(20))))
    assert capacity_crossing_speed(BikebotParams(), d) == pytest.approx(v, rel=1e-9)


def _region(mask_fn, grid=21, half=math.radians(5)):
    cfg = roa.RoaConfig(speed=1.0, grid=grid, roll_max=half, roll_rate_max=half)
    rolls, rates = cfg.axes()
    R, W = np.meshgrid(rolls, rates)
    return roa.RoaResult(cfg, rolls, rates, mask_fn(R, W), 0.0, 0.0, 0.0)


def test_v1_is_the_lowest_speed_from_which_the_orbit_fits():
    p = BikebotParams()
    crit = SwitchCriteria(orbit_amplitude=math.radians(1), margin_roll=math.radians(1))
    big = _region(lambda R, W: (np.abs(R) < math.radians(3)) & (np.abs(W) < math.radians(5)))
    small = _region(lambda R, W: np.abs(R) < math.radians(1))
    regions = {0.6: big, 0.8: small, 1.0: big, 1.2: big}
    gyro = _region(lambda R, W: np.ones_like(R, bool))
    out = choose_switch_speeds(p, regions, gyro, crit)
    assert out["v1_star_mps"] == 1.0  # 0.6 fits, but 0.8 does not: not from 0.6 on
    assert out["v2_star_mps"] == pytest.approx(capacity_crossing_speed(p, crit.steer_limit))
    no_gyro = _region(lambda R, W: np.zeros_like(R, bool))
    assert choose_switch_speeds(p, regions, no_gyro, crit)["v2_star_mps"] is None
    # the stationary set reaches the orbit amplitude plus the margin
    S = stationary_states(p, crit)
    assert np.abs(S[0]).max() == pytest.approx(math.radians(2))


# --- the CLI: resume and bad input ------------------------------------------


def _run_cli(args, **kw):
    env = dict(os.environ, PYTHONPATH=str(ROOT), MPLBACKEND="Agg")
    return subprocess.Popen(
        [sys.executable, "-m", "bikebot_drake.cli", "roa", *args],
        cwd=ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        **kw,
    )


@pytest.mark.slow
def test_interrupted_roa_resumes_to_the_same_json(tmp_path):
    # in-process: what is kept and redone is the store's doing, whatever the
    # engine; a local cluster per run (three of them) cost most of the time
    args = [
        "--speeds",
        "1.0:2.0:0.5",
        "--grid",
        "5",
        "--horizon",
        "3",
        "--scheduler",
        "in-process",
        "--check",
        "0",
    ]
    # the whole run and the resumed one in this process (only the killed run
    # needs a process of its own): one interpreter's start instead of three
    assert cli.main(["roa", *args, "--out", str(tmp_path / "a"), "--json", str(tmp_path / "a.json")]) == 0
    # the kill lands when the first item is stored; the items are short, so
    # on a quiet machine the others may all be stored before it does: then
    # the attempt is not a mid-sweep kill, and a new one starts (at most 4)
    for attempt in range(4):
        out_b = tmp_path / f"b{attempt}"
        first = _run_cli([*args, "--out", str(out_b), "--json", str(tmp_path / "b.json")])
        items = out_b / "items"
        deadline = time.time() + 120
        while time.time() < deadline and len(list(items.glob("*.json"))) < 1:
            time.sleep(0.005)
        first.send_signal(signal.SIGKILL)
        first.wait()
        done = {p.name: p.stat().st_mtime_ns for p in items.glob("*.json")}
        if len(done) < 4:
            break
        (tmp_path / "b.json").unlink(missing_ok=True)
    assert 1 <= len(done) < 4, f"the kill must land mid-sweep ({attempt + 1} attempts)"
    assert not (tmp_path / "b.json").exists()
    assert cli.main(["roa", *args, "--out", str(out_b), "--json", str(tmp_path / "b.json")]) == 0
    # what was finished before the kill was kept, not recomputed
    assert all((items / n).stat().st_mtime_ns == t for n, t in done.items())
    assert json.loads((tmp_path / "a.json").read_text()) == json.loads((tmp_path / "b.json").read_text())


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (["--speeds", "2:1:0.2"], "reversed"),
        (["--speeds", "1:2:0"], "reversed"),
        (["--speeds", ","], "no speeds"),
        (["--speeds", "fast"], "START:STOP:STEP"),
        (["--speeds=-1:1:0.5"], "> 0"),
        (["--speeds", "1:7:1"], "v_max"),
        (["--grid", "2"], "grid"),
        (["--horizon", "0"], "horizon"),
        (["--horizon", "-3"], "horizon"),
        (["--jobs", "0"], "jobs"),
    ],
)
def test_bad_input_exits_nonzero_with_one_line(args, match, capsys, tmp_path):
    rc = cli.main(["roa", *args, "--out", str(tmp_path)])
    err = capsys.readouterr().err.strip()
    assert rc != 0
    assert len(err.splitlines()) == 1 and match in err


def test_parse_speeds_includes_the_stop():
    np.testing.assert_allclose(parse_speeds("0.2:3.2:0.2"), np.arange(1, 17) * 0.2)

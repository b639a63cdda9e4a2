"""The open-loop fall (make demo's job) and the command line."""

import json
import math
import re
import subprocess
import sys
from pathlib import Path

import pytest

from bikebot_drake.cli import main
from bikebot_drake.loop.run import run
from bikebot_drake.params import BikebotParams
from bikebot_drake.scenarios.open_loop import OpenLoopConfig, roll_eigenvalue


@pytest.mark.parametrize("roll0_deg", [1.0, -2.0, 0.5])
def test_released_bike_falls_like_an_inverted_pendulum(roll0_deg):
    r = run(config=OpenLoopConfig(roll0=math.radians(roll0_deg)))
    m = r.metrics
    assert m["fell"]
    # sin(phi) < phi: the nonlinear bike falls a little later than its linearization,
    # within a few percent for a 30 deg fall angle.
    assert m["predicted_fall_time_s"] <= m["fall_time_s"] <= 1.03 * m["predicted_fall_time_s"]
    assert math.copysign(1, r.get("roll")[-1]) == math.copysign(1, roll0_deg)
    assert abs(r.get("roll")).max() < BikebotParams().roll_fall + 0.01


def test_upright_release_does_not_fall():
    r = run(config=OpenLoopConfig(roll0=0.0, duration=2.0))
    assert not r.metrics["fell"] and r.metrics["sim_time_s"] == pytest.approx(2.0)
    assert abs(r.get("roll")).max() == 0.0


def test_roll_eigenvalue_follows_parameters():
    p = BikebotParams(h_b=1.0)
    assert roll_eigenvalue(p) == pytest.approx(math.sqrt(51 * 9.8 / (51 + 2.5 + 0.018)))


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(duration=0.0), r"OpenLoopConfig\.duration must be > 0 s"),
        (dict(roll0=math.nan), r"OpenLoopConfig\.roll0 must be a finite number"),
        (dict(roll0=1.0), r"OpenLoopConfig\.roll0 = 57\.3 deg is already beyond roll_fall"),
        (dict(speed0=-1.0), r"OpenLoopConfig\.speed0 must be >= 0"),
        (dict(actuation=(0.0, math.inf, 0.0)), r"OpenLoopConfig\.actuation must be 3 finite numbers"),
    ],
)
def test_open_loop_config_errors(kwargs, match):
    with pytest.raises(ValueError, match=match):
        OpenLoopConfig(**kwargs)


def test_demo_writes_every_file_it_lists(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path), "--quick"]) == 0
    for ext in ("png", "pdf", "svg", "npz", "json"):
        assert (tmp_path / f"open_loop_fall.{ext}").stat().st_size > 0
    data = json.loads((tmp_path / "open_loop_fall.json").read_text())
    assert data["metrics"]["fell"] is True
    assert data["config"]["params"]["m_b"] == 51.0
    text = capsys.readouterr().out
    assert "fell at t =" in text
    listed = text.split("== summary", 1)[1].splitlines()[3:]
    paths = [line.split()[-1] for line in listed if line.startswith("  ")]
    assert len(paths) >= 8 and all(Path(path).is_file() and Path(path).stat().st_size > 0 for path in paths)
    unlisted = {str(p) for p in tmp_path.rglob("*.png")} - set(paths)
    assert not unlisted, f"the demo wrote figures it does not list: {sorted(unlisted)}"
    switching = json.loads((tmp_path / "switching" / "result.json").read_text())["metrics"]
    assert [s["to"] for s in switching["switches"]] == ["moving", "transition", "stationary"]
    assert not switching["fell"]


def test_set_and_params_file_reach_the_run(tmp_path):
    pfile = tmp_path / "p.json"
    assert main(["params", "--set", "h_b=1.0", "--json", str(pfile)]) == 0
    out = tmp_path / "run"
    assert main(["open-loop", "--params", str(pfile), "--set", "J_b=3.0", "--out", str(out)]) == 0
    data = json.loads((out / "open_loop_fall.json").read_text())
    assert data["config"]["params"]["h_b"] == 1.0 and data["config"]["params"]["J_b"] == 3.0
    assert data["metrics"]["roll_eigenvalue_per_s"] == pytest.approx(
        roll_eigenvalue(BikebotParams(h_b=1.0, J_b=3.0))
    )


@pytest.mark.parametrize(
    "argv,message",
    [
        (["open-loop", "--set", "m_b=-3"], "BikebotParams.m_b must be > 0, got -3.0"),
        (["open-loop", "--set", "mass=3"], "--set mass: unknown key 'mass'"),
        (["open-loop", "--set", "m_b"], "--set expects NAME=VALUE"),
        (["open-loop", "--set", "m_b=heavy"], "--set m_b: 'heavy' is not a number"),
        (["open-loop", "--duration", "-1"], "OpenLoopConfig.duration must be > 0 s"),
        (["open-loop", "--params", "/nonexistent.json"], "--params: no such file"),
        (["simulate", "--radius", "-3"], "SimulationConfig.radius must be a finite number > 0"),
        (["simulate", "--set", "a1=0"], "EicGains.a1 must be a finite number > 0"),
        (["simulate", "--period", "fast"], "--period: 'fast' is neither a number"),
        (["simulate", "--radius", "1", "--scenario", "circle"], "needs a steering angle"),
        (["study", "--seeds", "0"], "argument --seeds: must be >= 1, got '0'"),
    ],
)
def test_bad_options_exit_2_with_one_line(argv, message, tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "bikebot_drake.cli", *argv, "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0] and "Traceback" not in proc.stderr


def test_simulate_cli_writes_results_and_routes_gains_and_params(tmp_path):
    out = tmp_path / "sim"
    rc = main(
        [
            "simulate",
            "--scenario",
            "line",
            "--speed",
            "1.7",
            "--duration",
            "3",
            "--transient",
            "1",
            "--set",
            "a0=150",
            "--set",
            "m_b=50",
            "--out",
            str(out),
            "--json",
            str(tmp_path / "r.json"),
        ]
    )
    assert rc == 0
    data = json.loads((tmp_path / "r.json").read_text())
    assert data["config"]["gains"]["a0"] == 150.0 and data["config"]["params"]["m_b"] == 50.0
    assert data["metrics"]["completed"] and data["metrics"]["position_error_mean_m"] < 0.5
    for name in ("tracking.png", "tracking.pdf", "tracking.svg", "series.npz"):
        assert (out / name).stat().st_size > 0


def test_study_resumes_without_rerunning_finished_runs(tmp_path):
    from bikebot_drake.scenarios import tracking_study as ts
    from bikebot_drake.simulation import SimulationConfig
    from bikebot_drake.sweeps.engine import IN_PROCESS

    # in-process: resuming is the store's doing, whatever the engine (the
    # cluster's own tests are test_distributed.py); a local cluster for each
    # of the three studies cost most of this test's time
    configs = [
        SimulationConfig(scenario="line", speed=2.1, duration=2.0, transient=0.5, seed=s) for s in (0, 1)
    ]
    first = ts.run_study(tmp_path, configs=configs[:1], scheduler=IN_PROCESS, progress=False)
    marker = tmp_path / "runs" / f"{ts.run_key(configs[0])}.json"
    stamp = marker.stat().st_mtime_ns
    both = ts.run_study(tmp_path, configs=configs, scheduler=IN_PROCESS, progress=False)
    assert marker.stat().st_mtime_ns == stamp  # the finished run was not redone
    assert both[0] == first[0] and len(both) == 2
    rows = ts.summarize(both)
    assert rows[0]["runs"] == 2 and rows[0]["position_error_mean_m"] > 0
    assert "| line | - | 2.1 |" in ts.markdown_table(rows)
    # a run file left half-written (killed mid-write by an older version) is redone
    marker.write_text(marker.read_text()[:40])
    again = ts.run_study(tmp_path, configs=configs, scheduler=IN_PROCESS, progress=False)

    def timeless(rec):
        return {k: v for k, v in rec["metrics"].items() if k not in ("wall_time_s", "real_time_factor")}

    assert marker.stat().st_mtime_ns != stamp and timeless(again[0]) == timeless(first[0])
    assert not list((tmp_path / "runs").glob(".*.tmp"))  # no temporary file left behind


def test_orbit_feasibility_cli(tmp_path, capsys):
    assert main(["orbit-feasibility", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "orbit of 2 deg: NOT feasible" in out  # Table 1 cannot hold Fig. 10's orbit
    assert (tmp_path / "orbit_feasibility.png").stat().st_size > 0
    assert main(["orbit-feasibility", "--set", "omega_s=400", "--out", str(tmp_path)]) == 0
    assert "orbit of 2 deg: feasible" in capsys.readouterr().out


@pytest.mark.parametrize(
    "argv,match",
    [
        (["simulate", "--scenario", "line", "--speed", "0.3"], "below the EIC controller's minimum 0.5 m/s"),
        (["simulate", "--scenario", "stationary", "--roll0-deg", "45"], "within the fall angle"),
        (["simulate", "--scenario", "stationary", "--set", "energy_rate=-1"], r"OrbitGains\.energy_rate"),
        (["simulate", "--scenario", "switching", "--set", "v2=0"], r"SwitchConfig\.v2"),
    ],
)
def test_simulate_rejects_bad_input_with_one_line(argv, match, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and re.search(match, err[0])

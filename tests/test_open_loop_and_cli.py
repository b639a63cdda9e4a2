"""The open-loop fall (make demo's job) and the command line."""

import json
import math
import subprocess
import sys

import pytest

from bikebot_drake.cli import main
from bikebot_drake.params import BikebotParams
from bikebot_drake.scenarios.open_loop import OpenLoopConfig, roll_eigenvalue, simulate_open_loop


@pytest.mark.parametrize("roll0_deg", [1.0, -2.0, 0.5])
def test_released_bike_falls_like_an_inverted_pendulum(roll0_deg):
    r = simulate_open_loop(OpenLoopConfig(roll0=math.radians(roll0_deg)))
    m = r.metrics
    assert m["fell"]
    # sin(phi) < phi: the nonlinear bike falls a little later than its linearization,
    # within a few percent for a 30 deg fall angle.
    assert m["predicted_fall_time_s"] <= m["fall_time_s"] <= 1.03 * m["predicted_fall_time_s"]
    assert math.copysign(1, r.series("roll")[-1]) == math.copysign(1, roll0_deg)
    assert abs(r.series("roll")).max() < BikebotParams().roll_fall + 0.01


def test_upright_release_does_not_fall():
    r = simulate_open_loop(OpenLoopConfig(roll0=0.0, duration=2.0))
    assert not r.metrics["fell"] and r.metrics["sim_time_s"] == pytest.approx(2.0)
    assert abs(r.series("roll")).max() == 0.0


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


def test_demo_writes_figure_series_and_metrics(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path)]) == 0
    for ext in ("png", "pdf", "svg", "npz", "json"):
        assert (tmp_path / f"open_loop_fall.{ext}").stat().st_size > 0
    data = json.loads((tmp_path / "open_loop_fall.json").read_text())
    assert data["metrics"]["fell"] is True
    assert data["config"]["params"]["m_b"] == 51.0
    assert "fell at t =" in capsys.readouterr().out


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
        (["open-loop", "--set", "mass=3"], "BikebotParams has no field 'mass'"),
        (["open-loop", "--set", "m_b"], "--set expects NAME=VALUE"),
        (["open-loop", "--set", "m_b=heavy"], "--set m_b: 'heavy' is not a number"),
        (["open-loop", "--duration", "-1"], "OpenLoopConfig.duration must be > 0 s"),
        (["open-loop", "--params", "/nonexistent.json"], "--params: no such file"),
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

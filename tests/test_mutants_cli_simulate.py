"""``bikebot simulate``, ``open-loop`` and ``animate`` (cli/simulate.py)
run in-process on short runs with the figures stubbed out (the plots are
viz/'s, tested there): the exit status follows the run (0 completed, 1
fell), the printed summary says what result.json holds, each option reaches
its config field in its unit, and each misplaced option is one line naming
it. Fast, so that mutation testing of the module can select them
(tools/mutation.py); tests/test_cli_exit_status.py runs the commands with
their figures."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from bikebot_drake import config
from bikebot_drake.cli import main, parser
from bikebot_drake.cli import simulate as sim
from bikebot_drake.scenarios.open_loop import OpenLoopConfig
from bikebot_drake.simulation import SimulationConfig
from bikebot_drake.whipple_simulation import WhippleConfig


@pytest.fixture
def no_figures(monkeypatch):
    """Every figure the three commands draw: not drawn, its paths named."""
    import bikebot_drake.viz.animation as va
    import bikebot_drake.viz.common as vc
    import bikebot_drake.viz.gyro as vg
    import bikebot_drake.viz.open_loop as vo
    import bikebot_drake.viz.rider as vr
    import bikebot_drake.viz.tracking as vt

    def save_figure(fig, stem):
        assert fig == "figure"
        return [Path(f"{stem}.{ext}") for ext in ("png", "pdf", "svg")]

    monkeypatch.setattr(vc, "save_figure", save_figure)
    for module, name in ((vt, "plot_tracking"), (vg, "plot_gyro_run"), (vo, "plot_open_loop")):
        monkeypatch.setattr(module, name, lambda result: "figure" if hasattr(result, "metrics") else None)
    monkeypatch.setattr(vr, "plot_rider_comparison", lambda rider, bike: "figure")

    def write_html(result, path, fps=30.0):
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(f'<html><script src="https://cdn.example/x.js"></script>{fps} {len(result.t)}</html>')
        return path

    monkeypatch.setattr(va, "write_html", write_html)


def _args(*argv):
    return parser().parse_args(list(argv))


def _metrics(out):
    return json.loads((Path(out) / "result.json").read_text())["metrics"]


RUNS = {
    "line": ["--scenario", "line", "--duration", "1", "--transient", "0.5"],
    "circle": [
        "--scenario",
        "circle",
        "--radius",
        "5",
        "--speed",
        "1.8",
        "--duration",
        "1",
        "--transient",
        "0.4",
    ],
    "fall": ["--scenario", "line", "--duration", "3", "--transient", "0", "--set", "a0=5"],
    "stationary": ["--scenario", "stationary", "--duration", "1", "--transient", "0"],
    "whipple": ["--model", "whipple", "--scenario", "line", "--duration", "1", "--transient", "0.5"],
}


@pytest.mark.parametrize("name", RUNS)
def test_simulate_exits_with_the_run_and_prints_what_it_saved(name, no_figures, tmp_path, capsys):
    out, js = tmp_path / "run", tmp_path / "j" / "r.json"
    status = main(["simulate", *RUNS[name], "--out", str(out), "--json", str(js)])
    m = _metrics(out)
    assert status == (0 if m["completed"] else 1) and m["completed"] == (name != "fall")
    assert json.loads(js.read_text()) == json.loads((out / "result.json").read_text())
    cfg = config.load(SimulationConfig if name != "whipple" else WhippleConfig, out / "config.yaml")
    lines = capsys.readouterr().out.splitlines()
    shape = {"circle": "circle R=5 m v=1.8 m/s", "stationary": "stationary"}.get(name, "line v=2.1 m/s")
    assert re.fullmatch(
        rf"{shape}: {m['end_cause']} at t = {m['sim_time_s']:.2f} s \(real-time factor \d+\.\d\)", lines[0]
    ), lines[0]
    assert float(lines[0].split("factor ")[1][:-1]) == pytest.approx(m["real_time_factor"], abs=0.051)
    text = "\n".join(lines)
    if name == "stationary":
        assert "position error" not in text
    else:
        after = next(ln for ln in lines if "position error" in ln)
        numbers = [float(v) for v in re.findall(r"-?\d+\.\d+", after.split(": ", 1)[1])]
        keys = ["position_error_mean_m", "position_error_std_m", "position_error_max_m", "roll_error_max_deg"]
        want = [m[k] for k in keys] + [m["steer_max_deg"]]
        digits = [4, 4, 4, 3, 1]
        assert after.startswith(f"after {cfg.transient:g} s: position error mean ")
        assert numbers == [round(w, d) for w, d in zip(want, digits, strict=True)]
        assert "m, std" in after and "m; roll error max" in after and "deg; steering max" in after
    if name == "whipple":
        peak = next(ln for ln in lines if ln.startswith("Whipple (bikebot): steer torque peak "))
        assert f"{m['steer_torque_peak_Nm']:.2f} N m (demand {m['steer_torque_demand_peak_Nm']:.2f})" in peak
        sat = next(ln for ln in lines if "saturated" in ln)
        assert sat.startswith(
            f"after {cfg.transient:g} s: steer torque max {m['steer_torque_max_Nm']:.2f} N m"
        )
        assert f"{100 * m['steer_torque_saturated_fraction']:.1f} % of samples" in sat
        assert f"servo error max {m['steer_servo_error_max_deg']:.2f} deg" in sat
        assert sat.endswith(f"rear torque max {m['rear_torque_max_Nm']:.2f} N m")
    else:
        assert "Whipple" not in text and "steer torque" not in text
    first = "gyro" if cfg.uses_gyro else "tracking"
    assert lines[-1] == f"wrote {out / first}.png (also .pdf, .svg), {out}/series.npz, {out}/result.json"
    if cfg.uses_gyro:
        gyro = next(ln for ln in lines if ln.startswith("switches: "))
        amp = m["orbit_amplitude_deg"]
        assert gyro.startswith("switches: none; " if not m["switches"] else "switches: ")
        assert f"; pivot max {m['pivot_max_deg']:.1f} deg; orbit amplitude " in gyro
        assert gyro.endswith(
            ("-" if amp is None else f"{amp:.2f} deg") if m["orbit_energy_error"] is None else ""
        )
        notes = [ln for ln in lines if ln.startswith("note: ")]
        assert [f"note: {p}" for p in m["orbit_problems"]] == notes[: len(m["orbit_problems"])]
        assert len(set(notes)) == len(notes)  # each once
    else:
        assert not any(ln.startswith(("switches", "note")) for ln in lines)
    assert "path following" not in text


def test_path_following_prints_its_time_lost(no_figures, tmp_path, capsys):
    out = tmp_path / "pf"
    argv = ["simulate", "--scenario", "circle", "--duration", "1", "--transient", "0.5", "--path-following"]
    assert main([*argv, "--out", str(out)]) == 0
    m = _metrics(out)
    line = next(ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("path following: "))
    assert line == (
        f"path following: time lost {m['time_lost_s']:.2f} s against the nominal schedule (nominal time "
        f"reached {m['nominal_time_reached_s']:.2f} s); slowest progress rate {m['progress_rate_min']:.3f}"
    )


def test_each_option_reaches_its_field_in_its_unit():
    cfg = sim.simulation_config(
        _args("simulate", "--scenario", "figure8", "--radius", "7", "--speed", "1.6", "--duration", "9",
              "--controller", "Cbar", "--sensors", "paper", "--seed", "4", "--period", "0.025",
              "--transient", "2", "--roll0-deg", "3", "--path-following")
    )  # fmt: skip
    assert (cfg.scenario, cfg.radius, cfg.speed, cfg.duration) == ("figure8", 7.0, 1.6, 9.0)
    assert (cfg.controller, cfg.sensors, cfg.seed, cfg.period, cfg.transient) == (
        "Cbar",
        "paper",
        4,
        0.025,
        2.0,
    )
    assert cfg.roll0 == pytest.approx(math.radians(3)) and cfg.path_following.enabled
    default = sim.simulation_config(_args("simulate"))
    assert default == SimulationConfig()  # unset options keep the defaults
    assert sim.simulation_config(_args("simulate", "--period", "none")).period is None
    w = sim.simulation_config(
        _args("simulate", "--model", "whipple", "--bicycle", "benchmark", "--speed", "4")
    )
    assert isinstance(w, WhippleConfig) and (w.bicycle, w.speed) == ("benchmark", 4.0)
    w = sim.simulation_config(_args("simulate", "--model", "whipple", "--set", "a0=150", "--set", "I_z=0.05"))
    assert (w.gains.a0, w.params.I_z) == (150.0, 0.05)  # --set reaches the Whipple run too
    r = sim.rider_config(_args("simulate", "--model", "rider"))
    assert (r.radius, r.speed, r.duration) == (6.0, 2.1, 60.0)
    r = sim.rider_config(_args("simulate", "--model", "rider", "--scenario", "figure8", "--radius", "4",
                               "--speed", "1.9", "--duration", "5", "--trunk", "eic", "--period", "0.02",
                               "--transient", "1"))  # fmt: skip
    got = (r.radius, r.speed, r.duration, r.trunk, r.period, r.transient)
    assert got == (4.0, 1.9, 5.0, "eic", 0.02, 1.0)


def test_a_rider_config_file_is_the_base_not_the_cli_defaults(tmp_path):
    from bikebot_drake.rider.scenarios import RiderConfig

    path = tmp_path / "r.yaml"
    config.save(RiderConfig(radius=3.5, duration=12.0), path)
    r = sim.rider_config(_args("simulate", "--model", "rider", "--config", str(path), "--speed", "1.7"))
    assert (r.radius, r.duration, r.speed) == (3.5, 12.0, 1.7)


@pytest.mark.parametrize(
    "argv, line",
    [
        (["simulate", "--trunk", "eic"], "--trunk applies to --model rider only"),
        (["simulate", "--trunk-series", "t.csv"], "--trunk-series applies to --model rider only"),
        (
            ["simulate", "--bicycle", "benchmark"],
            "--bicycle applies to --model whipple only, got --bicycle benchmark",
        ),
        (
            ["simulate", "--model", "rider", "--scenario", "line"],
            "--model rider runs the '8' only (--scenario figure8), got --scenario line",
        ),
        (["simulate", "--model", "rider", "--bicycle", "bikebot"], "--bicycle applies to --model bike only"),
        (["simulate", "--model", "rider", "--controller", "C"], "--controller applies to --model bike only"),
        (["simulate", "--model", "rider", "--sensors", "ideal"], "--sensors applies to --model bike only"),
        (["simulate", "--model", "rider", "--seed", "0"], "--seed applies to --model bike only"),
        (["simulate", "--model", "rider", "--roll0-deg", "1"], "--roll0-deg applies to --model bike only"),
        (
            ["simulate", "--model", "rider", "--path-following"],
            "--path-following applies to --model bike only",
        ),
        (
            ["simulate", "--model", "rider", "--meshcat"],
            "--meshcat shows the riderless bike only (--model bike)",
        ),
        (
            ["simulate", "--model", "whipple", "--meshcat"],
            "--meshcat shows the kinematic bike (--model bike), not --model whipple",
        ),
        (
            ["simulate", "--duration", "5"],
            "--transient 10 s (the default; set it with --transient) must be "
            "shorter than --duration 5 s: the metrics are taken after the transient",
        ),
        (
            ["simulate", "--duration", "5", "--transient", "5"],
            "--transient 5 s must be shorter than --duration 5 s",
        ),
        (
            ["simulate", "--model", "rider", "--duration", "5"],
            "--transient 10 s (the default; set it with --transient) must be shorter than --duration 5 s",
        ),
        (
            ["simulate", "--model", "rider", "--duration", "5", "--transient", "6"],
            "--transient 6 s must be shorter than --duration 5 s",
        ),
        (
            ["simulate", "--model", "rider", "--trunk", "replay", "--trunk-series", "MISSING"],
            "--trunk-series: no such file",
        ),
        (
            ["simulate", "--model", "rider", "--trunk", "replay", "--trunk-series", "BINARY"],
            "--trunk-series: BINARY: not UTF-8 text (byte 0xff at offset 0)",
        ),
        (
            ["simulate", "--model", "rider", "--trunk", "replay", "--trunk-series", "BACKWARDS"],
            "--trunk-series: BACKWARDS: ",
        ),
        (
            ["simulate", "--model", "rider", "--trunk", "replay", "--trunk-series", "BAD"],
            "--trunk-series: BAD line 3, column 1 (t_s): 'zero' is not a number",
        ),
        (
            ["simulate", "--model", "rider", "--period", "none"],
            "--period: the rider model runs sampled only (a number of seconds), got 'none'",
        ),
        (  # the file would never be read: refused, even a bad one, before any run
            ["simulate", "--model", "rider", "--trunk", "eic", "--trunk-series", "BAD"],
            "--trunk-series is replayed with --trunk replay only, got --trunk eic",
        ),
        (
            ["simulate", "--model", "rider", "--trunk-series", "BAD"],
            "--trunk-series is replayed with --trunk replay only, got --trunk passive",
        ),
        (["animate", "--fps", "0"], "--fps must be between 1 and 240 frames/s, got 0"),
        (["animate", "--model", "rider"], "animate shows the riderless bike only (--model bike)"),
        (
            ["animate", "--result", "NODIR"],
            "--result: no saved run in 'NODIR' (expected result.json, series.npz)",
        ),
        (["animate", "--trunk", "eic"], "--trunk applies to --model rider only"),
        (  # the series by --set, where --trunk-series' own check does not look
            ["simulate", "--model", "rider", "--trunk", "eic", "--set", "series_csv=t.csv"],
            "RiderConfig.series_csv = 't.csv' is replayed by trunk 'replay' only, got trunk 'eic'",
        ),
    ],
)
def test_a_misplaced_option_exits_2_naming_it(argv, line, tmp_path, capsys):
    files = {"MISSING": tmp_path / "missing.csv", "BINARY": tmp_path / "b.csv", "BAD": tmp_path / "bad.csv"}
    files["BINARY"].write_bytes(b"\xff\xfe\x00")
    files["BAD"].write_text("t_s,tau_h_Nm\n0,1\nzero,2\n")
    files["NODIR"] = tmp_path / "nothing"
    files["BACKWARDS"] = tmp_path / "backwards.csv"
    files["BACKWARDS"].write_text("t_s,tau_h_Nm\n0,1\n2,2\n1,3\n")
    argv = [str(files[a]) if a in files else a for a in argv]
    line = "".join(
        str(files[p]) if p in files else p for p in re.split(r"(MISSING|BINARY|BACKWARDS|BAD|NODIR)", line)
    )
    assert main([*argv, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith(f"bikebot {argv[0]}: error: {line}"), err
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").rglob("series.npz"))


def test_a_trunk_series_loads_from_its_csv(tmp_path):
    path = tmp_path / "t.csv"
    path.write_text("t_s,tau_h_Nm\n0,1.5\n1,-0.5\n")
    series = sim.trunk_series(str(path))
    assert np.allclose(series.t, [0.0, 1.0]) and np.allclose(series.tau, [1.5, -0.5])


@pytest.mark.parametrize("rider_completed", [True, False])
def test_the_rider_command_exits_with_the_rider_run(
    rider_completed, no_figures, tmp_path, capsys, monkeypatch
):
    """The status follows the rider's run, not the riderless comparison's."""
    import bikebot_drake.rider.scenarios as rs

    def metrics(completed, cause):
        return {
            "end_cause": cause,
            "sim_time_s": 2.345,
            "completed": completed,
            "position_error_mean_m": 0.1234,
            "position_error_max_m": 0.5678,
            "roll_error_max_deg": 1.234,
            "roll_error_mean_deg": 0.567,
            "trunk_error_max_deg": 2.345,
            "trunk_error_mean_deg": 0.789,
        }

    seen = {}

    def scenario(cfg, out, compare=True):
        seen.update(cfg=cfg, out=Path(out), compare=compare)
        (Path(out) / "rider_result.json").write_text('{"rider": 1}')
        rider = metrics(rider_completed, "duration reached" if rider_completed else "fell")
        return {"rider": rider, "riderless": metrics(not rider_completed, "x") if compare else None,
                "paths": [Path(out) / f"rider_eight.{e}" for e in ("png", "pdf", "svg")]
                + [Path(out) / "rider_result.json"]}  # fmt: skip

    monkeypatch.setattr(rs, "run_rider_scenario", scenario)
    out, js = tmp_path / "rider", tmp_path / "r.json"
    argv = ["simulate", "--model", "rider", "--duration", "3", "--transient", "1", "--out", str(out)]
    assert main([*argv, "--json", str(js)]) == (0 if rider_completed else 1)
    assert seen["compare"] and seen["out"] == out and seen["cfg"].duration == 3.0
    assert json.loads(js.read_text()) == {"rider": 1}
    assert config.load(rs.RiderConfig, out / "config.yaml") == seen["cfg"]
    lines = capsys.readouterr().out.splitlines()
    cause = "duration reached" if rider_completed else "fell"
    assert lines[0] == (
        f"rider: {cause} at t = 2.35 s; position error mean 0.123 m, max 0.568 m; roll - BEM max 1.23 deg, "
        "mean 0.57 deg; trunk - BEM max 2.35 deg, mean 0.79 deg"
    )
    assert lines[1].startswith("riderless: ") and "trunk" not in lines[1]
    assert lines[-1] == f"wrote {out}/rider_eight.png (also .pdf, .svg), {out}/rider_result.json"
    seen.clear()
    assert main([*argv, "--json", "/proc/no-such-dir/r.json"]) == 2 and seen == {}  # refused before the run
    assert "--json: cannot write '/proc/no-such-dir/r.json'" in capsys.readouterr().err
    assert main([*argv, "--no-compare"]) == (0 if rider_completed else 1)
    assert not seen["compare"]
    assert not any(ln.startswith("riderless") for ln in capsys.readouterr().out.splitlines())


def test_open_loop_maps_its_options_and_prints_the_fall(no_figures, tmp_path, capsys):
    out, js = tmp_path / "ol", tmp_path / "ol.json"
    argv = ["open-loop", "--roll0-deg", "2", "--speed", "0.5", "--steer-deg", "4", "--duration", "2"]
    assert main([*argv, "--out", str(out), "--json", str(js)]) == 0
    saved = json.loads((out / "open_loop_fall.json").read_text())
    assert json.loads(js.read_text()) == saved
    cfg = config.load(OpenLoopConfig, out / "open_loop_fall.config.yaml")
    assert cfg.roll0 == pytest.approx(math.radians(2)) and cfg.steer0 == pytest.approx(math.radians(4))
    assert (cfg.speed0, cfg.duration) == (0.5, 2.0)
    m = saved["metrics"]
    lines = capsys.readouterr().out.splitlines()
    assert m["fell"]
    pred = m["predicted_fall_time_s"]
    extra = f" (linearised prediction {pred:.3f} s)" if pred is not None else ""
    assert lines[0] == f"open loop: released at 2 deg, fell at t = {m['fall_time_s']:.3f} s{extra}"
    assert lines[1] == f"roll eigenvalues at upright standstill: +-{m['roll_eigenvalue_per_s']:.3f} 1/s"
    assert lines[2].startswith(f"wrote {out}/open_loop_fall.png (also .pdf, .svg), {out}/open_loop_fall.npz")
    # released at standstill: the linearised fall time is printed beside the simulated one
    argv = ["open-loop", "--roll0-deg", "2", "--duration", "2", "--set", "params.J_b=3", "--out", str(out)]
    assert main(argv) == 0
    saved = json.loads((out / "open_loop_fall.json").read_text())
    m = saved["metrics"]
    assert saved["config"]["params"]["J_b"] == 3.0 and m["predicted_fall_time_s"] is not None
    assert capsys.readouterr().out.splitlines()[0] == (
        f"open loop: released at 2 deg, fell at t = {m['fall_time_s']:.3f} s "
        f"(linearised prediction {m['predicted_fall_time_s']:.3f} s)"
    )
    # an unwritable --json is refused before the run
    bad = tmp_path / "never"
    assert main(["open-loop", "--json", "/proc/no-such-dir/o.json", "--out", str(bad)]) == 2
    assert not bad.exists() and "--json: cannot write" in capsys.readouterr().err
    # upright at release: it does not fall within the duration
    assert main(["open-loop", "--roll0-deg", "0", "--duration", "0.5", "--out", str(out)]) == 0
    first = capsys.readouterr().out.splitlines()[0]
    assert first.startswith("open loop: did not fall within 0.5 s (")


def test_animate_runs_as_simulate_does_and_exits_with_the_run(no_figures, tmp_path, capsys):
    page = tmp_path / "anim.html"
    argv = ["animate", "--scenario", "line", "--duration", "3", "--transient", "0", "--set", "a0=5"]
    assert main([*argv, "--fps", "12", "--out", str(page)]) == 1  # it fell, and the page is written
    data = tmp_path / "anim_data"
    m = _metrics(data)
    assert m["fell"]
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("line v=2.1 m/s: fell at t = ")
    size = page.stat().st_size / 1e6
    from bikebot_drake.loop.run import Result

    result = Result.load(data)
    assert out[-2] == f"wrote {page} ({size:.1f} MB, {result.t[-1]:.1f} s of motion)"
    assert out[-1] == "note: the page loads https://cdn.example/x.js from the network"
    assert page.read_text().endswith(f"12.0 {len(result.t)}</html>")
    # a saved run: animated as it is, no simulation, status 0
    again = tmp_path / "again.html"
    assert main(["animate", "--result", str(data), "--out", str(again)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 2 and lines[0].startswith(f"wrote {again} (")
    assert again.read_text().endswith(f"30.0 {len(result.t)}</html>")


# -- the parsers, the progress bar, the dispatch and the Meshcat run, without a simulation


def _sub(name):
    return next(a for a in parser()._actions if a.dest == "command").choices[name]


def _options(name):
    return {a.option_strings[-1]: a for a in _sub(name)._actions if a.option_strings and a.dest != "help"}


def test_the_run_options_offer_what_the_configs_accept():
    from bikebot_drake.rider.scenarios import TRUNK_DRIVES
    from bikebot_drake.simulation import CONTROLLERS, SCENARIOS, SENSOR_MODES
    from bikebot_drake.whipple_simulation import BICYCLES

    for cmd in ("simulate", "animate"):
        opts = _options(cmd)
        choices = {k: sorted(a.choices) for k, a in opts.items() if a.choices is not None}
        assert choices == {
            "--scenario": sorted(SCENARIOS),
            "--controller": sorted(CONTROLLERS),
            "--sensors": sorted(SENSOR_MODES),
            "--model": ["bike", "rider", "whipple"],
            "--bicycle": sorted(BICYCLES),
            "--trunk": sorted(TRUNK_DRIVES),
        }
        ns = _args(cmd, "--radius", "7", "--speed", "1.5", "--duration", "9", "--seed", "3",
                   "--transient", "2", "--roll0-deg", "1.5", "--period", "0.02", "--no-compare",
                   "--path-following", "--json", "j.json", "--config", "c.yaml", "--trunk-series", "t.csv",
                   "--set", "a0=1", "--set", "b=2", "--params", "p.yaml")  # fmt: skip
        got = (ns.radius, ns.speed, ns.duration, ns.seed, ns.transient, ns.roll0_deg)
        assert got == (7.0, 1.5, 9.0, 3, 2.0, 1.5) and isinstance(ns.radius, float) and type(ns.seed) is int
        assert (ns.period, ns.no_compare, ns.path_following, ns.json, ns.config) == (
            "0.02",  # read by period_arg: a number or 'none'
            True,
            True,
            "j.json",
            "c.yaml",
        )
        assert (ns.trunk_series, ns.set, ns.params) == ("t.csv", ["a0=1", "b=2"], "p.yaml")


def test_unset_run_options_are_none_so_the_config_decides():
    run = ["config", "scenario", "radius", "speed", "duration", "controller", "sensors", "seed", "period"]
    run += ["transient", "roll0_deg", "bicycle", "trunk", "trunk_series", "path_following", "json"]
    run += ["set", "params"]
    for cmd, own in (
        ("simulate", {"out": "out/simulate", "meshcat": False}),
        ("animate", {"out": "out/run.html", "result": None, "fps": 30.0}),
    ):
        ns = vars(_args(cmd))
        assert {k: ns[k] for k in run} == dict.fromkeys(run)
        assert (ns["model"], ns["no_compare"], ns["command"]) == ("bike", False, cmd)
        assert {k: ns[k] for k in own} == own
    assert _args("simulate", "--meshcat").meshcat is True
    ns = vars(_args("open-loop"))
    assert ns == {"command": "open-loop", "config": None, "roll0_deg": None, "speed": None,
                  "steer_deg": None, "duration": None, "out": "out", "json": None, "set": None,
                  "params": None}  # fmt: skip
    ns = _args("open-loop", "--roll0-deg", "2", "--speed", "0.5", "--steer-deg", "-4", "--duration", "2.5")
    assert (ns.roll0_deg, ns.speed, ns.steer_deg, ns.duration) == (2.0, 0.5, -4.0, 2.5)
    assert isinstance(ns.steer_deg, float) and _args("animate", "--fps", "12").fps == 12.0


def test_the_defaults_the_help_states_are_the_ones_used():
    """Each "(default X)" of a help text against the config default it
    describes (SimulationConfig, OpenLoopConfig, the rider's CLI defaults,
    argparse's own)."""
    s, o = SimulationConfig(), OpenLoopConfig()
    want = {
        "simulate": {
            "--scenario": s.scenario,
            "--radius": s.radius,
            "--speed": s.speed,
            "--duration": s.duration,
            "--sensors": s.sensors,
            "--seed": s.seed,
            "--period": s.period,
            "--transient": s.transient,
            "--roll0-deg": math.degrees(s.roll0),
            "--out": "out/simulate",
        },
        "open-loop": {
            "--roll0-deg": math.degrees(o.roll0),
            "--speed": o.speed0,
            "--steer-deg": math.degrees(o.steer0),
            "--duration": o.duration,
            "--out": "out/",
        },
    }
    want["animate"] = {**want["simulate"], "--out": "out/run.html", "--fps": 30.0}
    assert sim.RIDER_CLI_DEFAULTS == {"radius": s.radius, "speed": s.speed, "duration": s.duration}
    for cmd, expected in want.items():
        stated = {}
        for opt, action in _options(cmd).items():
            assert action.help, f"{cmd} {opt} has no help"
            found = re.search(r"(?:^|\(|; )default (-?[\w./]+)", action.help)
            if found:
                stated[opt] = found.group(1)
        for opt, value in expected.items():
            text = stated.pop(opt)
            assert (float(text) == pytest.approx(value)) if isinstance(value, float) else text == str(value)
        assert stated == {}, stated  # no stated default left unchecked
    assert "C (Eq. 15, the default)" in _options("simulate")["--controller"].help and s.controller == "C"


@pytest.mark.parametrize(
    "argv, option",
    [
        (["simulate", "--radius", "six"], "--radius"),
        (["simulate", "--seed", "1.5"], "--seed"),
        (["simulate", "--scenario", "oval"], "--scenario"),
        (["simulate", "--model", "car"], "--model"),
        (["animate", "--fps", "fast"], "--fps"),
        (["open-loop", "--steer-deg", "x"], "--steer-deg"),
        (["simulate", "--meshcat", "yes"], "unrecognized arguments: yes"),
    ],
)
def test_a_bad_option_value_is_a_usage_error_naming_it(argv, option, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert option in err.splitlines()[-1]


def test_each_add_function_returns_the_parser_it_added():
    import argparse

    for name, add in (
        ("open-loop", sim.add_open_loop),
        ("simulate", sim.add_simulate),
        ("animate", sim.add_animate),
    ):
        sub = argparse.ArgumentParser().add_subparsers()
        assert add(sub) is sub.choices[name]
        assert sub._choices_actions[0].help  # its line in `bikebot --help`


#: The SI unit each quantity's help names (the project's rule: units on every quantity)
UNITS = {
    "--radius": "m",
    "--speed": "m/s",
    "--duration": "s",
    "--transient": "s",
    "--period": "s",
    "--roll0-deg": "deg",
    "--steer-deg": "deg",
    "--fps": "s",
}


def test_the_help_of_each_quantity_names_its_unit():
    for cmd in ("open-loop", "simulate", "animate"):
        for opt, action in _options(cmd).items():
            if opt in UNITS:
                unit = re.escape(UNITS[opt])
                assert re.search(rf"(^|[ ,(]){unit}([ ,;)]|$)", action.help), (cmd, opt, action.help)
            elif action.type is float:
                pytest.fail(f"{cmd} {opt}: a quantity without a unit in UNITS")


class _Run:
    run_duration = 12.3456


def test_the_progress_bar_counts_simulated_seconds_in_whole_steps(tqdm_bars):
    from tqdm.std import tqdm as real  # the class itself, not the patched name

    bar, update = sim._progress_bar(_Run(), "circle")
    assert (bar.total, bar.desc, bar.unit, bar.leave) == (12.346, "circle", "sim s", False)
    for t, n in ((0.4, 0), (0.99, 0), (1.0, 1.0), (1.5, 1.0), (2.2, 2.2), (12.0, 12.0), (12.346, 12.346)):
        update(t)
        assert bar.n == pytest.approx(n), t
    # what the bar shows, through tqdm's own formatter
    shown = real.format_meter(n=5.4, total=12.346, elapsed=3, prefix="circle", bar_format=bar.bar_format)
    assert shown == "circle: 5/12 s simulated [00:03<00:03]"


@pytest.fixture
def stand_ins(monkeypatch):
    """simulate's targets replaced: records which ran with what."""
    calls = []
    monkeypatch.setattr(
        sim, "run_simulation", lambda c, o, j=None, **kw: calls.append(("run", c, o, j, kw)) or 5
    )
    monkeypatch.setattr(
        sim, "simulate_in_meshcat", lambda c, o, j=None: calls.append(("meshcat", c, o, j)) or 6
    )
    monkeypatch.setattr(
        sim, "run_rider", lambda c, o, j=None, **kw: calls.append(("rider", c, o, j, kw)) or 7
    )
    return calls


def test_simulate_dispatches_on_model_and_meshcat(stand_ins, tmp_path):
    assert sim.simulate(_args("simulate", "--speed", "1.7", "--out", "o", "--json", "j")) == 5
    (call,) = stand_ins
    assert call[0] == "run" and call[1].speed == 1.7 and call[2:] == ("o", "j", {})
    stand_ins.clear()
    assert sim.simulate(_args("simulate", "--meshcat", "--speed", "1.6", "--out", "m", "--json", "j")) == 6
    assert (
        stand_ins[0][0] == "meshcat" and stand_ins[0][1].speed == 1.6 and stand_ins[0][2:] == (Path("m"), "j")
    )
    stand_ins.clear()
    args = _args("simulate", "--model", "rider", "--duration", "4", "--transient", "1", "--out", "r")
    assert sim.simulate(args) == 7
    assert stand_ins[0][0] == "rider" and stand_ins[0][1].duration == 4.0
    assert stand_ins[0][2:] == ("r", None, {"compare": True})
    stand_ins.clear()
    assert (
        sim.simulate(_args("simulate", "--model", "rider", "--no-compare", "--set", "log_period=0.05")) == 7
    )
    assert stand_ins[0][4] == {"compare": False} and stand_ins[0][1].log_period == 0.05  # --set reaches it
    stand_ins.clear()
    assert sim.simulate(_args("simulate", "--model", "whipple", "--out", "w"))
    assert stand_ins[0][0] == "run" and isinstance(stand_ins[0][1], WhippleConfig)


class _Meshcat:
    made = []

    def __init__(self, connections=0):
        self.connections = connections
        _Meshcat.made.append(self)

    def web_url(self):
        return "http://localhost:7000"

    def GetNumActiveConnections(self):
        return self.connections

    def StaticHtml(self):
        return "<html>recorded</html>"


@pytest.mark.parametrize("interactive, connected", [(False, False), (True, False), (True, True)])
def test_the_meshcat_run_shows_records_and_frees_its_server(
    interactive, connected, monkeypatch, tmp_path, capsys
):
    import builtins
    import gc
    import sys
    import time

    import pydrake.geometry

    import bikebot_drake.loop.run as lr
    import bikebot_drake.viz.animation as va

    _Meshcat.made = []
    monkeypatch.setattr(pydrake.geometry, "Meshcat", lambda: _Meshcat(1 if connected else 0))
    monkeypatch.setattr(sys, "stdin", type("Tty", (), {"isatty": lambda self: interactive})())
    sleeps, asked, seen = [], [], {}
    clock = iter(range(0, 100000, 1))
    monkeypatch.setattr(time, "monotonic", lambda: next(clock) * 0.1)
    monkeypatch.setattr(time, "sleep", sleeps.append)
    monkeypatch.setattr(builtins, "input", lambda prompt: asked.append(prompt) or "")
    monkeypatch.setattr(va, "LiveView", lambda meshcat, config: ("view", meshcat, config))
    monkeypatch.setattr(lr.Result, "load", staticmethod(lambda out: ("result", out)))
    monkeypatch.setattr(va, "animate", lambda result, meshcat: seen.update(animated=(result, meshcat)))
    collected = []
    monkeypatch.setattr(gc, "collect", lambda: collected.append(len(seen)))

    def run_simulation(config, out, json_path=None, *, observe=None):
        seen.update(run=(config, out, json_path, observe))
        return 1

    monkeypatch.setattr(sim, "run_simulation", run_simulation)
    cfg = SimulationConfig()
    assert sim.simulate_in_meshcat(cfg, tmp_path, "j.json", wait_s=2.0) == 1  # run_simulation's status
    (meshcat,) = _Meshcat.made
    # non-interactive: no wait; interactive: up to wait_s for a browser, in 0.1 s sleeps
    assert sleeps == ([0.1] * 19 if interactive and not connected else [])
    view = ("view", meshcat, cfg) if connected else None
    assert seen["run"] == (cfg, tmp_path, "j.json", view)
    assert seen["animated"] == (("result", tmp_path), meshcat)  # the saved run, recorded in that server
    assert (tmp_path / "meshcat.html").read_text() == "<html>recorded</html>"
    out = capsys.readouterr().out.splitlines()
    assert out[0] == "Meshcat at http://localhost:7000: open it to watch the run"
    assert out[-1] == f"wrote {tmp_path / 'meshcat.html'} (the recorded run, plays offline)"
    assert asked == (["Meshcat server running; press Enter to stop it "] if interactive else [])
    assert collected == [2]  # the cycle collected here, after the run, before returning


def test_the_meshcat_server_is_collected_also_when_the_run_fails(monkeypatch, tmp_path):
    import gc

    collected = []
    monkeypatch.setattr(gc, "collect", lambda: collected.append(1))

    def fails(config, out, json_path, wait_s):
        raise KeyboardInterrupt

    monkeypatch.setattr(sim, "_simulate_in_meshcat", fails)
    with pytest.raises(KeyboardInterrupt):
        sim.simulate_in_meshcat(SimulationConfig(), tmp_path)
    assert collected == [1]


class _Result:
    """What run() returns, as far as run_simulation reads it."""

    def __init__(self, metrics, t=(0.0, 2.5)):
        self.metrics, self.t = metrics, np.asarray(t)

    def save(self, out):
        out = Path(out)
        (out / "result.json").write_text(json.dumps({"metrics": self.metrics}))
        return {"json": out / "result.json", "series": out / "series.npz"}


BASE = {
    "end_cause": "duration reached",
    "sim_time_s": 3.456,
    "real_time_factor": 12.34,
    "completed": True,
    "position_error_mean_m": 0.01234,
    "position_error_std_m": 0.005,
    "position_error_max_m": 0.03,
    "roll_error_max_deg": 0.5,
    "steer_max_deg": 12.34,
}
GYRO = {
    "switches": [
        {"from": "stationary", "to": "moving", "time_s": 1.234, "speed_mps": 0.456},
        {"from": "moving", "to": "stationary", "time_s": 2.5, "speed_mps": 0.1},
    ],
    "pivot_max_deg": 12.34,
    "orbit_amplitude_deg": 1.234,
    "orbit_energy_error": 0.0123,
    "orbit_problems": ["the orbit is too wide"],
}


@pytest.fixture
def fake_run(monkeypatch):
    """run() replaced: returns _Result(metrics) after the warnings asked for."""
    import warnings

    import bikebot_drake.loop.run as lr

    calls = []
    fake_run = type("FakeRun", (), {})()
    fake_run.calls, fake_run.metrics, fake_run.warn = calls, dict(BASE), []

    def run_with_warnings(config, progress=None, observe=None):
        calls.append({"config": config, "progress": progress, "observe": observe})
        for text in fake_run.warn:
            warnings.warn(text, stacklevel=1)
        if progress is not None:
            progress(config.run_duration)
        return _Result(fake_run.metrics)

    monkeypatch.setattr(lr, "run", run_with_warnings)
    return fake_run


def test_a_tracking_summary_says_what_the_metrics_hold(fake_run, no_figures, tmp_path, capsys):
    cfg = SimulationConfig(scenario="circle", radius=5.0, speed=1.8, duration=1.0, transient=0.4)
    out, js = tmp_path / "o", tmp_path / "j" / "r.json"
    observe = object()
    assert sim.run_simulation(cfg, out, js, observe=observe) == 0
    (call,) = fake_run.calls
    assert call == {"config": cfg, "progress": None, "observe": observe}
    assert config.load(SimulationConfig, out / "config.yaml") == cfg
    assert js.read_text() == (out / "result.json").read_text()
    assert capsys.readouterr().out.splitlines() == [
        "circle R=5 m v=1.8 m/s: duration reached at t = 3.46 s (real-time factor 12.3)",
        "after 0.4 s: position error mean 0.0123 m, std 0.0050 m, max 0.0300 m; roll error max 0.500 deg; "
        "steering max 12.3 deg",
        f"wrote {out}/tracking.png (also .pdf, .svg), {out}/series.npz, {out}/result.json",
    ]
    for scenario in ("figure8", "figure8-smooth"):  # the curved references give their radius
        eight = SimulationConfig(scenario=scenario, radius=6.5, speed=1.8, duration=1.0, transient=0.4)
        assert sim.run_simulation(eight, out) == 0
        assert capsys.readouterr().out.startswith(f"{scenario} R=6.5 m v=1.8 m/s: duration reached at t = ")
    # a run that did not complete exits 1; a line has no radius; no position error, no line for it
    fake_run.metrics = {**BASE, "completed": False, "end_cause": "fell", "position_error_mean_m": None}
    assert sim.run_simulation(SimulationConfig(scenario="line", duration=1.0, transient=0.4), out) == 1
    assert capsys.readouterr().out.splitlines()[:-1] == [
        "line v=2.1 m/s: fell at t = 3.46 s (real-time factor 12.3)"
    ]


def test_an_unwritable_json_is_refused_before_the_run(fake_run, no_figures, tmp_path):
    from bikebot_drake.cli import CliError

    with pytest.raises(CliError, match="--json"):
        sim.run_simulation(SimulationConfig(), tmp_path / "o", "/proc/no-such-dir/r.json")
    assert fake_run.calls == [] and not (tmp_path / "o").exists()


def test_a_gyro_summary_lists_switches_orbit_and_each_note_once(
    fake_run, tqdm_bars, no_figures, tmp_path, capsys
):
    cfg = SimulationConfig(scenario="stationary", duration=1.0, transient=0.0)
    fake_run.metrics = {**BASE, **GYRO}
    fake_run.warn = ["orbit check: the orbit is too wide (2 deg)", "the period is coarse"]
    out = tmp_path / "g"
    observe = object()
    assert sim.run_simulation(cfg, out, progress="stationary", observe=observe) == 0
    (call,) = fake_run.calls
    assert callable(call["progress"]) and call["observe"] is observe  # the bar and the live view
    assert [(b.desc, b.n, b.closed) for b in tqdm_bars] == [("stationary", cfg.run_duration, True)]
    assert capsys.readouterr().out.splitlines() == [
        "stationary: duration reached at t = 3.46 s (real-time factor 12.3)",  # no speed, no errors
        "switches: stationary->moving at 1.23 s (0.46 m/s), moving->stationary at 2.50 s (0.10 m/s); "
        "pivot max 12.3 deg; orbit amplitude 1.23 deg, |E - E_d| / E_d 0.012",
        "note: the orbit is too wide",
        "note: the period is coarse",  # the warning already given as an orbit problem is not repeated
        f"wrote {out}/gyro.png (also .pdf, .svg), {out}/series.npz, {out}/result.json",
    ]
    fake_run.metrics = {
        **BASE,
        **GYRO,
        "switches": [],
        "orbit_amplitude_deg": None,
        "orbit_energy_error": None,
        "orbit_problems": [],
    }
    fake_run.warn = []
    assert sim.run_simulation(cfg, out) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[1] == "switches: none; pivot max 12.3 deg; orbit amplitude -" and len(lines) == 3
    # controller Cbar on a tracking scenario: both figures, the gyro's first
    cbar = SimulationConfig(scenario="line", controller="Cbar", duration=1.0, transient=0.4)
    assert sim.run_simulation(cbar, out) == 0
    assert capsys.readouterr().out.splitlines()[-1].startswith(f"wrote {out}/gyro.png ")


def test_a_whipple_summary_adds_its_torques(fake_run, no_figures, tmp_path, capsys):
    cfg = WhippleConfig(scenario="line", duration=1.0, transient=0.4)
    torques = {
        "model": "whipple",
        "bicycle": "bikebot",
        "steer_torque_peak_Nm": 1.234,
        "steer_torque_demand_peak_Nm": 2.345,
        "steer_torque_max_Nm": 1.111,
        "steer_torque_saturated_fraction": 0.123,
        "steer_servo_error_max_deg": 0.567,
        "rear_torque_max_Nm": 3.456,
    }
    fake_run.metrics = {**BASE, **torques}
    assert sim.run_simulation(cfg, tmp_path) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[1:3] == [
        "Whipple (bikebot): steer torque peak 1.23 N m (demand 2.35)",
        "after 0.4 s: steer torque max 1.11 N m, saturated 12.3 % of samples; servo error max 0.57 deg; "
        "rear torque max 3.46 N m",
    ]
    fake_run.metrics = {**BASE, **torques, "steer_torque_max_Nm": None}  # no samples after the transient
    assert sim.run_simulation(cfg, tmp_path) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[1].startswith("Whipple (bikebot)") and not any("saturated" in ln for ln in lines)


def test_a_path_following_summary_gives_the_time_lost(fake_run, no_figures, tmp_path, capsys):
    import dataclasses

    cfg = SimulationConfig(scenario="circle", duration=1.0, transient=0.4)
    cfg = dataclasses.replace(cfg, path_following=dataclasses.replace(cfg.path_following, enabled=True))
    fake_run.metrics = {
        **BASE,
        "time_lost_s": 0.123,
        "nominal_time_reached_s": 0.877,
        "progress_rate_min": 0.4567,
    }
    assert sim.run_simulation(cfg, tmp_path) == 0
    assert capsys.readouterr().out.splitlines()[2] == (
        "path following: time lost 0.12 s against the nominal schedule (nominal time reached 0.88 s); "
        "slowest progress rate 0.457"
    )


def test_animate_simulates_beside_the_page_or_reads_a_saved_run(no_figures, monkeypatch, tmp_path, capsys):
    import bikebot_drake.loop.run as lr
    import bikebot_drake.viz.animation as va

    runs, loads = [], []
    monkeypatch.setattr(sim, "run_simulation", lambda c, o, j=None: runs.append((c, o, j)) or 1)
    monkeypatch.setattr(
        lr.Result, "load", staticmethod(lambda d: loads.append(Path(d)) or _Result({}, (0, 1.0, 4.25)))
    )
    page = tmp_path / "a" / "page.html"
    argv = ["animate", "--scenario", "line", "--duration", "2", "--transient", "1", "--json", "j.json"]
    assert main([*argv, "--out", str(page)]) == 1  # the run's status
    ((cfg, data, js),) = runs
    assert (cfg.scenario, cfg.duration, data, js) == ("line", 2.0, tmp_path / "a" / "page_data", "j.json")
    assert loads == [data]
    out = capsys.readouterr().out.splitlines()
    assert out == [
        f"wrote {page} ({page.stat().st_size / 1e6:.1f} MB, 4.2 s of motion)",
        "note: the page loads https://cdn.example/x.js from the network",
    ]
    assert page.read_text().endswith("30.0 3</html>")  # the default fps, the run's samples
    # a saved run: no simulation, status 0
    saved = tmp_path / "saved"
    saved.mkdir()
    (saved / "result.json").write_text("{}")

    def big_page(result, path, fps):  # 1.05e6 bytes: 1.1 MB, as a MB is 1e6 bytes
        text = '<script src="http://a.example/1.js"></script><img src="https://b.example/2.png">'
        Path(path).write_text(text + " " * (1_050_000 - len(text)))
        return Path(path)

    monkeypatch.setattr(va, "write_html", big_page)
    runs.clear()
    assert main(["animate", "--result", str(saved), "--out", str(tmp_path / "b.html")]) == 0
    assert runs == [] and loads[-1] == saved
    assert capsys.readouterr().out.splitlines() == [
        f"wrote {tmp_path / 'b.html'} (1.1 MB, 4.2 s of motion)",
        "note: the page loads http://a.example/1.js, https://b.example/2.png from the network",
    ]
    # a folder without result.json, a bad fps, another model: refused before anything runs
    assert main(["animate", "--result", str(tmp_path / "a"), "--out", str(tmp_path / "c.html")]) == 2
    assert main(["animate", "--fps", "500", "--out", str(tmp_path / "c.html")]) == 2
    assert main(["animate", "--model", "whipple", "--out", str(tmp_path / "c.html")]) == 2
    err = capsys.readouterr().err.splitlines()
    assert err[0] == (
        f"bikebot animate: error: --result: no saved run in {str(tmp_path / 'a')!r} "
        "(expected result.json, series.npz)"
    )
    assert err[1].startswith("bikebot animate: error: --fps must be between 1 and 240")
    assert err[2] == "bikebot animate: error: animate shows the riderless bike only (--model bike)"
    assert runs == [] and not (tmp_path / "c.html").exists()

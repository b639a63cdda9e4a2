"""The ``bikebot`` command's exit status, for every command (cli/__init__.py):
0 completed, 1 the bike fell (the commands that simulate one run), 2 bad
input (one line on stderr naming what is wrong), 130 interrupted. Tiny
settings throughout; run in-process through ``main``."""

import re

import pytest

from bikebot_drake import cli
from bikebot_drake.cli import COMMANDS, EXIT_INTERRUPTED, main

# Each command, run to the end with tiny settings.
COMPLETED = {
    "params": ["params", "--json", "o/params.json"],
    "gains": ["gains", "--n", "3", "--out", "o/gains"],
    "linearize": ["linearize", "--speed", "2.0"],
    "orbit-feasibility": ["orbit-feasibility", "--out", "o/of"],
    "roa": ["roa", "--speeds", "2.0", "--grid", "3", "--horizon", "0.5", "--check", "0", "--jobs", "1",
            "--out", "o/roa"],
    "study": ["study", "--duration", "2", "--seeds", "1", "--workers", "1", "--out", "o/study"],
    "compare": ["compare", "--scenario", "line", "--seeds", "1", "--duration", "1.5",
                "--set", "transient=0.5", "--workers", "1", "--out", "o/compare"],
    "diagram": ["diagram", "--format", "svg", "--out", "o/diagram"],
    "simulate": ["simulate", "--scenario", "line", "--duration", "2", "--transient", "0", "--out", "o/sim"],
    "simulate --model rider": ["simulate", "--model", "rider", "--duration", "2", "--transient", "0",
                               "--out", "o/rider"],
    "open-loop": ["open-loop", "--duration", "0.5", "--out", "o/ol"],
    "animate": ["animate", "--duration", "1", "--transient", "0", "--out", "o/anim"],
    "handover": ["handover", "--grid", "3", "--horizon", "0.5", "--seeds", "0", "--pivots-deg", "0",
                 "--pivot-rates", "0", "--out", "o/handover"],
}  # fmt: skip
# roa, study and compare complete on a local cluster of their own, of one
# worker process (the one test where roa and compare do; the engine's own
# behaviour is test_distributed.py's and test_whipple_engine.py's).
# Completed elsewhere, and slow: demo --quick (a 15 s "8" and every figure,
# test_open_loop_and_cli.py), eigs (test_linearize.py) and campaign (on a
# real LocalCluster, test_distributed.py).
ELSEWHERE = {"demo", "eigs", "campaign"}

# A roll gain a0 = 5 1/s^2 cannot hold the bike up: it falls within 3 s.
FALLS = {
    "simulate": ["simulate", "--scenario", "line", "--duration", "3", "--transient", "0", "--set", "a0=5",
                 "--out", "o/fall"],
    "simulate --model rider": ["simulate", "--model", "rider", "--duration", "3", "--transient", "0",
                               "--set", "a0=5", "--no-compare", "--out", "o/rider_fall"],
    "animate": ["animate", "--scenario", "line", "--duration", "3", "--transient", "0", "--set", "a0=5",
                "--out", "o/anim_fall"],
}  # fmt: skip

# Bad input of each command -> exit 2 and this on stderr.
BAD = {
    # an OSError: the folder cannot be made
    "params": (["params", "--json", "/proc/no-such-dir/p.json"],
               r"--json: cannot write '/proc/no-such-dir/p\.json': No such file or directory"),
    "gains": (["gains", "--speed", "-1"], r"speed must lie in \[0, v_max = 5\] m/s, got -1"),
    "linearize": (["linearize", "--speed", "2", "--period", "abc"], r"--period: 'abc' is not seconds"),
    "eigs": (["eigs", "--speeds", "abc", "--quiet"], r"speed range 'abc' is not start:stop:step"),
    "orbit-feasibility": (["orbit-feasibility", "--b", "-1"], r"OrbitGains\.b must be a finite number > 0"),
    "roa": (["roa", "--grid", "2"], r"--grid must be an integer >= 3, got 2"),
    "study": (["study", "--seeds", "0"], r"argument --seeds: must be >= 1, got '0'"),
    "compare": (["compare", "--speed", "-1"], r"SimulationConfig\.speed must be a finite number > 0"),
    "diagram": (["diagram", "--format", "bmp"], r"unknown diagram format 'bmp'"),
    "simulate": (["simulate", "--params", "bad.json"], r"--params: bad\.json: BikebotParams: not valid JSON"),
    "simulate --model rider": (["simulate", "--model", "rider", "--set", "m_h=-1"],
                               r"BikebotParams\.m_h must be >= 0, got -1"),
    "open-loop": (["open-loop", "--duration", "-1"], r"OpenLoopConfig\.duration must be > 0 s"),
    "animate": (["animate", "--fps", "1e6"], r"--fps must be between 1 and 240 frames/s, got 1e\+06"),
    "demo": (["demo", "--quick", "--out", "/proc/no-such-dir"], r"No such file or directory: /proc/no-such"),
    "campaign": (["campaign", "--fault", "delay", "--values", "fast"], r"comma list of numbers"),
    "handover": (["handover", "--pivots-deg", "abc"], r"--pivots-deg 'abc': expected a comma list"),
}  # fmt: skip


def test_every_command_is_in_the_tables():
    commands = {k.split()[0] for k in BAD}
    assert commands == set(COMMANDS)
    assert {k.split()[0] for k in COMPLETED} == set(COMMANDS) - ELSEWHERE


@pytest.mark.parametrize("argv", COMPLETED.values(), ids=COMPLETED.keys())
def test_a_completed_command_exits_0(argv, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 0, capsys.readouterr().err


@pytest.mark.parametrize("argv", FALLS.values(), ids=FALLS.keys())
def test_a_run_in_which_the_bike_falls_exits_1(argv, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 1, capsys.readouterr().err


@pytest.mark.parametrize(("argv", "match"), BAD.values(), ids=BAD.keys())
def test_bad_input_exits_2_with_one_line(argv, match, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "bad.json").write_text("{not json")
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith(f"bikebot {argv[0]}: error: ")
    assert re.search(match, err), err


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_ctrl_c_in_any_command_exits_130_with_one_line(command, monkeypatch, capsys):
    # the command's work raises KeyboardInterrupt, as Ctrl-C does in it
    # (test_cli.py sends a real SIGINT to `bikebot roa`)
    def interrupted(args):
        raise KeyboardInterrupt

    add, _ = COMMANDS[command]
    monkeypatch.setitem(cli.COMMANDS, command, (add, interrupted))
    required = {"linearize": ["--speed", "2"], "campaign": ["--fault", "delay", "--values", "0"]}
    argv = [command] + required.get(command, [])
    assert main(argv) == EXIT_INTERRUPTED == 130
    err = capsys.readouterr().err.strip()
    assert err == f"bikebot {command}: interrupted; finished results are kept"


@pytest.mark.parametrize(("argv", "match"), BAD.values(), ids=BAD.keys())
def test_bad_input_is_refused_before_matplotlib_is_imported(argv, match, tmp_path, monkeypatch, capsys):
    # matplotlib.pyplot and every module of viz/ that draws with it made
    # unimportable (None in sys.modules; the diagram's Graphviz and the
    # Meshcat animation need no matplotlib): a command that imported them
    # before checking its options fails with an ImportError instead of its
    # one line. So a refused option costs no 0.45 s of matplotlib in a fresh
    # `bikebot` (docs/performance.md, `make test`).
    import pkgutil
    import sys

    import bikebot_drake.viz

    names = ["matplotlib.pyplot"] + [
        f"bikebot_drake.viz.{m.name}"
        for m in pkgutil.iter_modules(bikebot_drake.viz.__path__)
        if m.name not in ("diagrams", "animation")
    ]
    assert "bikebot_drake.viz.common" in names and len(names) >= 10
    for name in names:
        monkeypatch.setitem(sys.modules, name, None)
    monkeypatch.chdir(tmp_path)
    (tmp_path / "bad.json").write_text("{not json")
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and re.search(match, err), err

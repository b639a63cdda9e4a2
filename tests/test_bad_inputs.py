"""Issue 15's bad inputs, and every documented option of the commands given
a bad value: exit status 2, one line on stderr naming the option (or file)
and the value, no traceback, and nothing run. In-process through ``main``;
no case reaches a simulation (test_cli_exit_status.py has one bad input per
command and the completed runs)."""

import re

import pytest

from bikebot_drake.cli import main

# argv -> what the one line must say. FILES are written by the fixture below.
BAD = [
    # the run's options
    (["simulate", "--transient", "100", "--duration", "5"],
     r"--transient 100 s must be shorter than --duration 5 s"),
    (["simulate", "--duration", "1"], r"--transient 10 s \(the default.*--duration 1 s"),
    (["simulate", "--model", "rider", "--transient", "3", "--duration", "2"],
     r"--transient 3 s must be shorter"),
    (["simulate", "--scenario", "bogus"], r"argument --scenario: invalid choice: 'bogus'"),
    (["simulate", "--radius", "wide"], r"argument --radius: invalid float value: 'wide'"),
    (["simulate", "--seed", "1.5"], r"argument --seed: invalid int value: '1\.5'"),
    (["simulate", "--period", "-1"], r"--period must be > 0, got '-1'"),
    (["simulate", "--json", "/proc/x.json", "--duration", "1", "--transient", "0"],
     r"--json: cannot write '/proc/x\.json'"),
    (["simulate", "--json", "DIR", "--duration", "1", "--transient", "0"], r"--json: '.*' is a directory"),
    (["simulate", "--model", "whipple", "--meshcat"], r"--meshcat shows the kinematic bike \(--model bike\)"),
    # files
    (["simulate", "--params", "GARBAGE"], r"--params: .*garbage\.bin: not UTF-8 text \(byte 0xff"),
    (["simulate", "--params", "NOVALUES"], r"--params: .*novalues\.json: .*'units' table but no 'values'"),
    (["simulate", "--params", "DIR"], r"--params: '.*' is a directory"),
    (["simulate", "--params", "MISSING"], r"--params: no such file '.*missing\.json'"),
    (["simulate", "--config", "DIR"], r"--config: '.*' is a directory"),
    (["simulate", "--config", "GARBAGE"], r"--config: .*garbage\.bin: not UTF-8 text"),
    (["simulate", "--model", "rider", "--trunk", "replay", "--trunk-series", "GARBAGE", "--transient", "0",
      "--duration", "1"], r"--trunk-series: .*garbage\.bin: not UTF-8 text"),
    (["simulate", "--model", "rider", "--trunk", "replay", "--trunk-series", "ABC", "--transient", "0",
      "--duration", "1"], r"--trunk-series: .*abc\.csv line 3, column 2 \(tau_h_Nm\): 'abc' is not a number"),
    (["simulate", "--model", "rider", "--trunk", "replay", "--trunk-series", "DIR", "--transient", "0",
      "--duration", "1"], r"--trunk-series: '.*' is a directory"),
    (["open-loop", "--json", "/proc/x.json"], r"--json: cannot write '/proc/x\.json'"),
    (["open-loop", "--roll0-deg", "x"], r"argument --roll0-deg: invalid float value: 'x'"),
    # the analyses
    (["linearize", "--speed", "2", "--gains", "a0"], r"--gains 'a0': expected NAME=VALUE"),
    (["linearize", "--speed", "2", "--gains", "a0=fast"], r"--gains 'a0=fast': a0: 'fast' is not a number"),
    (["linearize", "--speed", "2", "--gains", "z9=1"], r"--gains: unknown gain 'z9'"),
    (["linearize", "--speed", "2", "--json", "/proc/x.json"], r"--json: cannot write '/proc/x\.json'"),
    (["linearize"], r"the following arguments are required: --speed"),
    (["gains", "--n", "0"], r"argument --n: must be >= 2, got '0'"),
    (["gains", "--n", "many"], r"argument --n: 'many' is not a whole number"),
    (["gains", "--period", "0"], r"--period must be > 0, got 0"),
    (["eigs", "--speeds", "1:0:1", "--quiet"], r"speed range '1:0:1' is empty or reversed"),
    (["eigs", "--period", "none", "--quiet"], r"--period: eigs compares continuous and sampled loops"),
    (["roa", "--speeds", "1,1,1"], r"--speeds '1,1,1': 1 m/s is given more than once"),
    (["roa", "--jobs", "0"], r"argument --jobs: must be >= 1 worker process, got '0'"),
    (["roa", "--jobs", "lots"], r"argument --jobs: 'lots' is not a whole number"),
    (["roa", "--json", "/proc/x.json"], r"--json: cannot write '/proc/x\.json'"),
    (["study", "--seeds", "0"], r"argument --seeds: must be >= 1, got '0'"),
    (["study", "--workers", "-3"], r"argument --workers: must be >= 1 worker process, got '-3'"),
    (["compare", "--workers", "0"], r"argument --workers: must be >= 1"),
    (["compare", "--duration", "5"], r"--transient 10 s \(the default; set it with --set transient=S\)"),
    (["campaign", "--fault", "delay", "--values", "0,0"], r"--values '0,0': 0 is given more than once"),
    (["campaign", "--fault", "delay", "--values", ","], r"--values ',': no values"),
    (["campaign", "--fault", "delay", "--values", "0", "--runs", "0"], r"argument --runs: must be >= 1"),
    (["campaign", "--fault", "delay", "--values", "0", "--json", "/proc/x.json"], r"--json: cannot write"),
    (["params", "--params", "DIR"], r"--params: '.*' is a directory"),
    (["campaign", "--fault", "delay", "--values", "0", "--duration", "5"],
     r"--transient 10 s \(the default; set it with --set transient=S\) must be shorter than --duration 5 s"),
]  # fmt: skip


@pytest.fixture
def files(tmp_path):
    (tmp_path / "garbage.bin").write_bytes(b"\xff\xfe\x00garbage")
    (tmp_path / "novalues.json").write_text('{"units": {"m_b": "kg"}}')
    (tmp_path / "abc.csv").write_text("t_s,tau_h_Nm\n0,1\n1,abc\n")
    (tmp_path / "dir").mkdir()
    return {
        "GARBAGE": tmp_path / "garbage.bin",
        "NOVALUES": tmp_path / "novalues.json",
        "ABC": tmp_path / "abc.csv",
        "DIR": tmp_path / "dir",
        "MISSING": tmp_path / "missing.json",
    }


@pytest.mark.parametrize(("argv", "match"), BAD, ids=[" ".join(a) for a, _ in BAD])
def test_bad_input_exits_2_with_one_line_naming_the_option_and_value(argv, match, files, tmp_path, capsys):
    argv = [str(files.get(a, a)) for a in argv]
    out = tmp_path / "out"
    writes_out = argv[0] not in ("linearize", "params")  # the two without --out
    assert main([*argv, "--out", str(out)] if writes_out else argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert err.startswith(f"bikebot {argv[0]}: error: ") and "Traceback" not in err
    assert re.search(match, err), err
    assert not (out / "series.npz").exists() and not (out / "result.json").exists()


def test_jobs_beyond_the_cpus_are_capped_with_a_note(capsys):
    import os

    from bikebot_drake.cli import parser

    args = parser().parse_args(["roa", "--jobs", "1000"])
    assert args.workers == (os.cpu_count() or 1) < 1000
    assert f"note: --jobs 1000 capped at {args.workers}" in capsys.readouterr().err


def test_a_stationary_run_prints_no_speed_or_position_error_and_its_orbit_warning_once(tmp_path, capsys):
    # Table 1's flywheel cannot hold the 2 deg orbit: the config warns about it
    argv = ["simulate", "--scenario", "stationary", "--duration", "0.5", "--transient", "0"]
    main([*argv, "--out", str(tmp_path)])
    cap = capsys.readouterr()
    assert cap.out.startswith("stationary: "), cap.out
    assert "v=" not in cap.out and "position error" not in cap.out
    assert cap.out.count("beyond what this flywheel") == 1 and "Warning" not in cap.err, (cap.out, cap.err)

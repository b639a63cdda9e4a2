"""The ``bikebot`` command's configs (bikebot_drake.config) and its
behaviour as a program: --version, help, default outputs, --json, Ctrl-C."""

import json
import math
import time
from pathlib import Path

import _interrupt as interrupting
import pytest

from bikebot_drake import __version__, config
from bikebot_drake.analysis.roa import RoaConfig
from bikebot_drake.cli import main, parser
from bikebot_drake.controllers import EicGains
from bikebot_drake.params import BikebotParams
from bikebot_drake.rider.scenarios import RiderConfig
from bikebot_drake.scenarios.open_loop import OpenLoopConfig
from bikebot_drake.simulation import SimulationConfig

ROOT = Path(__file__).resolve().parents[1]


# --- dotted overrides and their aliases -------------------------------------


@pytest.mark.parametrize(
    "dotted, alias, get, value",
    [
        ("gains.a0=170", "a0=170", lambda c: c.gains.a0, 170.0),
        ("params.I_z=0.2", "I_z=0.2", lambda c: c.params.I_z, 0.2),
        ("switch.v1=1.3", "v1=1.3", lambda c: c.switch.v1, 1.3),
        ("orbit.amplitude=0.01", "orbit_amplitude_deg=0.5729577951308232", lambda c: c.orbit.amplitude, 0.01),
    ],
)
def test_dotted_override_reaches_the_nested_field_and_the_alias_does_the_same(dotted, alias, get, value):
    base = SimulationConfig()
    by_path = config.apply_overrides(base, [dotted])
    by_alias = config.apply_overrides(base, [alias])
    assert get(by_path) == pytest.approx(value) and get(base) != pytest.approx(value)
    assert get(by_alias) == pytest.approx(get(by_path))
    # only the nested group changed
    changed = [k for k, v in config.to_data(by_path).items() if v != config.to_data(base)[k]]
    assert changed == [dotted.split(".")[0]]
    assert changed == [k for k, v in config.to_data(by_alias).items() if v != config.to_data(base)[k]]


def test_overrides_apply_together_and_period_none_is_continuous():
    cfg = config.apply_overrides(
        SimulationConfig(), ["scenario=switching", "speed=1.5", "v1=1.0", "v2=1.4", "period=none"]
    )
    # speed 1.5 alone is below the default v2 = 1.9: the changes are validated at once
    assert (cfg.speed, cfg.switch.v2, cfg.period) == (1.5, 1.4, None)


def test_params_prefix_stands_for_the_root():
    p = config.apply_overrides(BikebotParams(), ["params.I_z=0.2", "m_b=40"], prefix="params")
    assert (p.I_z, p.m_b) == (0.2, 40.0)


# --- round trips ------------------------------------------------------------


@pytest.mark.parametrize(
    "cfg",
    [
        SimulationConfig(),
        SimulationConfig(
            scenario="figure8",
            controller="Cbar",
            period=None,
            sensors="paper",
            seed=3,
            gains=EicGains(a0=150.0),
            params=BikebotParams(omega_s=300.0),
        ),  # fmt: skip
        RiderConfig(radius=6.0, speed=2.1, duration=30.0, trunk="eic"),
        OpenLoopConfig(roll0=0.05, actuation=(0.1, 0.0, 0.0)),
        RoaConfig(speed=1.5, grid=11),
        RoaConfig(speed=0.0, controller="gyro", roll_max=0.02),
        BikebotParams(I_z=0.2),
    ],
    ids=lambda c: type(c).__name__,
)
@pytest.mark.parametrize("suffix", [".yaml", ".json"])
def test_a_saved_config_loads_back_equal(cfg, suffix, tmp_path):
    path = config.save(cfg, tmp_path / f"c{suffix}")
    back = config.load(type(cfg), path)
    assert back == cfg and type(back) is type(cfg)


def test_a_partial_file_keeps_the_defaults(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text("scenario: line\ngains:\n  a0: 150\n")
    cfg = config.load(SimulationConfig, path)
    assert (cfg.scenario, cfg.gains.a0, cfg.gains.a1) == ("line", 150.0, EicGains().a1)
    assert cfg.period == SimulationConfig().period


# --- errors -----------------------------------------------------------------


@pytest.mark.parametrize(
    "items, match",
    [
        (["gains.colour=1"], r"unknown key 'gains\.colour': EicGains has no field 'colour'"),
        (["colour=1"], r"--set colour: unknown key 'colour'"),
        (["a0=-1"], r"EicGains\.a0 must be a finite number > 0, got -1\.0"),
        (["params.m_b=-3"], r"BikebotParams\.m_b must be > 0, got -3\.0"),
        (["v2=0"], r"SwitchConfig\.v2 must be a finite number > 0 m/s, got 0\.0"),
        (["a0=heavy"], r"--set a0: 'heavy' is not a number"),
        (["seed=1.5"], r"--set seed: '1\.5' is not an integer"),
        (["gains=3"], r"--set gains: gains is a mapping of EicGains fields"),
        (["a0"], r"--set expects NAME=VALUE"),
    ],
)
def test_bad_overrides_raise_one_line_naming_the_key(items, match):
    with pytest.raises(ValueError, match=match) as info:
        config.apply_overrides(SimulationConfig(), items)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(
    "text, match",
    [
        ("colour: red\n", r"unknown key 'colour'"),
        ("gains: {a9: 1}\n", r"unknown key 'gains\.a9'"),
        ("gains: {a0: fast}\n", r"gains\.a0: expected a number, got 'fast'"),
        ("seed: 1.5\n", r"seed: expected an integer, got 1\.5"),
        ("gains: 3\n", r"gains: expected a mapping of EicGains fields"),
        ("radius: -1\n", r"SimulationConfig\.radius must be a finite number > 0"),
        ("[1, 2]\n", r"expected a mapping of SimulationConfig fields"),
    ],
)
def test_bad_files_raise_one_line_naming_the_key(text, match, tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ValueError, match=match):
        config.load(SimulationConfig, path)


@pytest.mark.parametrize(
    "argv, match",
    [
        (["simulate", "--set", "gains.colour=1"], "unknown key 'gains.colour'"),
        (["simulate", "--set", "switch.v1=-1"], "SwitchConfig.v1 must be a finite number > 0"),
        (["simulate", "--config", "CONFIG"], "unknown key 'colour'"),
        (["simulate", "--config", "/nonexistent.yaml"], "no such config file"),
    ],
)
def test_main_exits_2_with_one_line_naming_the_key(argv, match, tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("colour: red\n")
    argv = [str(bad) if a == "CONFIG" else a for a in argv]
    assert main([*argv, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and match in err[0], err
    assert not (tmp_path / "out" / "series.npz").exists()


# --- the program ------------------------------------------------------------


def test_version(capsys):
    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0 and capsys.readouterr().out.strip() == f"bikebot {__version__}"


def test_simulate_help_lists_out_and_no_positional(capsys):
    with pytest.raises(SystemExit):
        main(["simulate", "--help"])
    text = capsys.readouterr().out
    assert "--out OUT" in text and "positional arguments" not in text
    # the parser itself: no positional argument on simulate or animate
    sub = next(a for a in parser()._actions if a.dest == "command")
    for name in ("simulate", "animate"):
        assert [a.dest for a in sub.choices[name]._actions if not a.option_strings] == []


@pytest.mark.parametrize("command", ["gains", "orbit-feasibility"])
def test_figure_commands_write_outside_docs_by_default(command):
    sub = next(a for a in parser()._actions if a.dest == "command")
    args = sub.choices[command].parse_args([])
    assert not Path(args.out).resolve().is_relative_to((ROOT / "docs").resolve())
    assert Path(args.out).parts[0] == "out"


def test_simulate_writes_config_yaml_that_reruns_the_same_config(tmp_path):
    out = tmp_path / "run"
    argv = ["simulate", "--scenario", "line", "--speed", "1.7", "--duration", "1", "--transient", "0.5"]
    assert (
        main([*argv, "--set", "gains.a0=150", "--set", "I_z=0.2", "--period", "none", "--out", str(out)]) == 0
    )
    saved = config.load(SimulationConfig, out / "config.yaml")
    assert (saved.gains.a0, saved.params.I_z, saved.period, saved.speed) == (150.0, 0.2, None, 1.7)
    recorded = json.loads((out / "result.json").read_text())["config"]
    assert recorded == config.to_data(saved)
    # --config FILE, with an option on top
    again = tmp_path / "again"
    assert main(["simulate", "--config", str(out / "config.yaml"), "--seed", "2", "--out", str(again)]) == 0
    rerun = config.load(SimulationConfig, again / "config.yaml")
    assert rerun == saved.replace(seed=2)


def test_rider_json_is_written(tmp_path):
    path = tmp_path / "r.json"
    argv = ["simulate", "--model", "rider", "--scenario", "figure8", "--duration", "0.3", "--transient", "0"]
    main([*argv, "--no-compare", "--out", str(tmp_path / "rider"), "--json", str(path)])
    data = json.loads(path.read_text())
    assert data["config"]["duration"] == 0.3 and data["rider"]["sim_time_s"] > 0
    assert data == json.loads((tmp_path / "rider" / "rider_result.json").read_text())
    assert config.load(RiderConfig, tmp_path / "rider" / "config.yaml").duration == 0.3


def test_open_loop_writes_its_config(tmp_path):
    assert main(["open-loop", "--roll0-deg", "2", "--set", "params.J_b=3", "--out", str(tmp_path)]) == 0
    cfg = config.load(OpenLoopConfig, tmp_path / "open_loop_fall.config.yaml")
    assert cfg.roll0 == pytest.approx(math.radians(2)) and cfg.params.J_b == 3.0


@pytest.mark.parametrize("delay_s", [0.3, 3.0], ids=["while-the-cluster-starts", "while-it-runs"])
def test_sigint_ends_roa_with_130_and_one_line(tmp_path, delay_s):
    """Ctrl-C early (the local cluster's nannies are typically still
    spawning their workers: once a traceback from distributed's exit hook)
    and during the sweep."""
    out = tmp_path / "roa"
    argv = [
        "roa",
        "--speeds",
        "0.6:3.0:0.2",
        "--grid",
        "31",
        "--horizon",
        "10",
        "--jobs",
        "2",
        "--check",
        "0",
    ]
    proc = interrupting.start([*argv, "--out", str(out)])
    interrupting.wait_until(proc, (out / "config.yaml").exists, timeout=120)
    time.sleep(delay_s)
    interrupting.interrupt(proc)
    assert not (out / "roa.json").exists()  # it did not pretend to finish
    assert not list((out / "items").glob(".*.tmp"))


def test_the_command_modules_load_after_the_ctrl_c_handler_is_in_place():
    """A Ctrl-C before main() installs its handler ends in Python's own
    traceback; so importing the CLI (what the console script does before
    calling main) must load no command module, numpy, yaml or Drake: those
    imports happen inside main, where a Ctrl-C gives the one line."""
    import subprocess
    import sys

    probe = (
        "import sys, bikebot_drake.cli as cli; "
        "top = ('numpy', 'yaml', 'pydrake', 'matplotlib', 'dask'); "
        "heavy = sorted(m for m in sys.modules if m.split('.')[0] in top"
        " or m.startswith('bikebot_drake.') and m != 'bikebot_drake.cli'); "
        "assert not heavy, heavy; "
        "cli.parser(); "
        "assert 'bikebot_drake.cli.analysis' in sys.modules and 'numpy' in sys.modules"
    )
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr

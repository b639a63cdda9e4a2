"""Three user-facing defects of issue 16 (third round), each tested against
what a user sees: the RK2 integrator's missing error control is said, a
controller period the paper sensors cannot follow is refused naming the
option and the values that work, and the gyro law's k_center is documented
with its unit and value."""

import inspect
import math
import re
import warnings
from pathlib import Path

import pytest
from pydrake.systems.analysis import ApplySimulatorConfig, ExtractSimulatorConfig, Simulator
from pydrake.systems.primitives import ConstantVectorSource, Integrator

from bikebot_drake.loop.integrator import FIXED_STEP_SCHEMES, SCHEMES, IntegratorConfig
from bikebot_drake.simulation import SimulationConfig

ROOT = Path(__file__).resolve().parents[1]

# -- (a) runge_kutta2 has no error control in Drake --------------------------


def _drake_keeps_error_control(scheme: str) -> bool:
    """Whether Drake's simulator, configured for error control with this
    scheme, still has it (read back with ExtractSimulatorConfig)."""
    from pydrake.systems.framework import DiagramBuilder

    b = DiagramBuilder()
    x = b.AddSystem(Integrator(1))
    one = b.AddSystem(ConstantVectorSource([1.0]))
    b.Connect(one.get_output_port(), x.get_input_port())
    sim = Simulator(b.Build())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ApplySimulatorConfig(IntegratorConfig(scheme=scheme, accuracy=1e-5).simulator_config(0.01), sim)
    return ExtractSimulatorConfig(sim).use_error_control


@pytest.mark.parametrize("scheme", SCHEMES)
def test_a_warning_exactly_where_drake_drops_the_error_control(scheme):
    """The warning is given for the schemes whose error control Drake drops
    (found from Drake itself, not from the list in integrator.py), and for
    no other."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        IntegratorConfig(scheme=scheme, accuracy=1e-5).simulator_config(0.01)
    ours = [w for w in caught if "IntegratorConfig.scheme" in str(w.message)]
    assert bool(ours) == (not _drake_keeps_error_control(scheme)), scheme
    assert (scheme in FIXED_STEP_SCHEMES) == bool(ours)
    for w in ours:
        text = str(w.message)
        assert "\n" not in text  # one line
        assert repr(scheme) in text and "accuracy = 1e-05" in text and "0.01 s" in text
        assert "use_error_control=False" in text and "runge_kutta3" in text


def test_no_warning_when_rk2_is_asked_for_fixed_steps():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sc = IntegratorConfig(scheme="runge_kutta2", use_error_control=False).simulator_config(0.01)
    assert sc.use_error_control is False


def test_the_simulate_command_prints_the_warning_as_one_note(tmp_path, capsys):
    from bikebot_drake.cli import main

    code = main(
        ["simulate", "--scenario", "line", "--duration", "0.3", "--transient", "0",
         "--set", "integrator.scheme=runge_kutta2", "--out", str(tmp_path)]
    )  # fmt: skip
    out = capsys.readouterr().out.splitlines()
    assert code == 0
    notes = [line for line in out if line.startswith("note:") and "runge_kutta2" in line]
    assert len(notes) == 1 and "not honoured" in notes[0]


# -- (b) a period the paper sensors' GPS cannot follow -----------------------


def _period_error(period, **kwargs):
    with pytest.raises(ValueError) as exc:
        SimulationConfig(scenario="line", sensors="paper", period=period, **kwargs)
    return str(exc.value)


@pytest.mark.parametrize("period", [0.03, 0.015, 0.02, 0.04, 0.011])
def test_a_period_that_does_not_divide_the_gps_period_names_period_and_what_works(period):
    msg = _period_error(period)
    assert "\n" not in msg
    assert msg.startswith(f"SimulationConfig.period = {period:g} s (--period)")
    assert "gps_period = 0.05 s" in msg
    # every value it proposes is accepted, with the same sensors
    proposed = re.search(r"e\.g\. ([\d., or]+) s", msg).group(1).replace(" or ", ", ").split(", ")
    assert len(proposed) >= 3
    for text in proposed:
        cfg = SimulationConfig(scenario="line", sensors="paper", period=float(text))
        assert cfg.sensor_config.at_period(cfg.period).gps_period >= cfg.period
    assert "any period >= 0.05 s" in msg
    SimulationConfig(scenario="line", sensors="paper", period=0.07)  # longer than the GPS period: fine


def test_the_rule_follows_the_configured_gps_period_and_ideal_sensors_do_not_care():
    from bikebot_drake.sensors import SensorConfig

    # a 0.03 s period works with a GPS every 0.09 s (3 periods), and 0.04 s does not
    sensors = SensorConfig(period=0.03, gps_period=0.09)
    SimulationConfig(scenario="line", sensors="paper", period=0.03, sensor_config=sensors)
    assert "gps_period = 0.09 s" in _period_error(0.04, sensor_config=sensors)
    SimulationConfig(scenario="line", sensors="ideal", period=0.03)  # no GPS to sample
    SimulationConfig(scenario="line", sensors="paper", period=None)  # continuous laws


def test_the_accepted_periods_are_the_ones_the_diagram_builds():
    """The config's check and build_diagram's sensors agree: a period the
    config accepts builds, with the GPS a whole number of periods."""
    from bikebot_drake.loop.build import build_diagram

    for period in (0.025, 0.05, 0.1):
        cfg = SimulationConfig(scenario="line", sensors="paper", period=period, duration=1.0, transient=0.0)
        _, handles = build_diagram(cfg)
        sc = handles["sensors"].config
        assert sc.period == period
        ratio = sc.gps_period / sc.period
        assert ratio >= 1 and math.isclose(ratio, round(ratio), abs_tol=1e-9)


def test_the_cli_exits_2_with_the_period_named(tmp_path, capsys):
    from bikebot_drake.cli import main

    code = main(["simulate", "--scenario", "line", "--duration", "1", "--transient", "0",
                 "--sensors", "paper", "--period", "0.03", "--out", str(tmp_path)])  # fmt: skip
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and "--period" in err[0] and "0.03 s" in err[0] and "0.025" in err[0]


# -- (c) the gyro law's rates documented -------------------------------------


@pytest.mark.parametrize("name", ["k_center", "k_steer"])
def test_the_gyro_laws_rates_are_documented_with_unit_and_default(name):
    from bikebot_drake.controllers.gyro import GyroLaw

    default = inspect.signature(GyroLaw.__init__).parameters[name].default
    text = re.sub(r"\s+", " ", (ROOT / "docs" / "gyro.md").read_text())
    found = re.search(rf"`{name}`, default ([\d.]+) 1/s", text)
    assert found, f"docs/gyro.md does not give {name}'s default in 1/s"
    assert float(found.group(1)) == default
    # and where the value comes from
    item = text[found.start() : found.start() + 700]
    assert "choice" in item or "paper" in item

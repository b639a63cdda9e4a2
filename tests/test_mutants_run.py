"""run() and Result (loop/run.py) against their docstrings, on short runs:
the end causes (the fall at the first fallen state, the duration, each
error type raised inside AdvanceTo and its one-line cause), the callbacks,
the integrator's step, the config's warnings, the series trimmed to one
length, save/load and a hand-built Result's lookups (docs/testing.md,
scores)."""

import json
import math
import time
import warnings

import numpy as np
import pytest

from bikebot_drake.controllers.eic_laws import EicError
from bikebot_drake.controllers.law import NonFiniteOutputError
from bikebot_drake.loop.integrator import IntegratorConfig
from bikebot_drake.loop.run import Result, run
from bikebot_drake.plant.model import NonFiniteError
from bikebot_drake.scenarios.open_loop import OpenLoopConfig, roll_eigenvalue
from bikebot_drake.simulation import SimulationConfig


def test_a_release_ends_at_the_first_fallen_state():
    cfg = OpenLoopConfig(roll0=math.radians(5.0), duration=3.0)
    seen = []
    r = run(config=cfg, observe=lambda t, x: seen.append((t, x.copy())))
    model = cfg.params
    fallen = [abs(x[r.names["state"].index("roll")]) > model.roll_fall for _, x in seen]
    assert r.metrics["end_cause"] == "fell" and r.metrics["fell"]
    assert fallen[-1] and not any(fallen[:-1])  # stopped at the first fallen state
    assert r.metrics["sim_time_s"] == seen[-1][0]
    # the small-angle fall time acosh(roll_fall / roll0) / lambda, a little early
    predicted = math.acosh(model.roll_fall / cfg.roll0) / roll_eigenvalue(model)
    assert predicted < r.metrics["sim_time_s"] < 1.2 * predicted
    assert r.t[-1] <= r.metrics["sim_time_s"] and r.t[-1] > r.metrics["sim_time_s"] - 2 * cfg.log_period
    assert r.series["state"].shape == (len(r.names["state"]), len(r.t))


def test_an_upright_release_runs_its_duration_and_reports_time_in_order():
    cfg = OpenLoopConfig(roll0=0.0, duration=0.4, log_period=0.1)
    times = []
    before = time.perf_counter()
    r = run(config=cfg, progress=times.append)
    elapsed = time.perf_counter() - before
    assert r.metrics["end_cause"] == "duration reached" and not r.metrics["fell"]
    assert r.metrics["sim_time_s"] == pytest.approx(0.4, abs=1e-12)
    assert times[-1] == pytest.approx(0.4, abs=1e-12) and np.all(np.diff(times) >= 0)
    assert 0 < r.metrics["wall_time_s"] <= elapsed
    assert r.t[0] == 0.0 and r.t[-1] == pytest.approx(0.4)
    assert np.all(r.series["state"] == 0.0)  # upright at rest stays so


def test_the_integrator_step_is_the_config_or_the_controller_period():
    fixed = IntegratorConfig(use_error_control=False, max_step_size=0.02)
    times = []
    run(config=OpenLoopConfig(duration=0.2, log_period=1.0, integrator=fixed), progress=times.append)
    assert max(np.diff(times)) == pytest.approx(0.02)
    times = []  # no step given: the controller's period, 0.01 s
    cfg = SimulationConfig(duration=0.1, log_period=0.05)
    run(config=cfg, progress=times.append)
    steps = np.diff(times)
    assert steps.max() <= cfg.period + 1e-12 and steps.max() > 0.5 * cfg.period


@pytest.mark.parametrize(
    "error, cause",
    [
        (EicError("bad guess\nsecond line", time=0.05), "controller: t = 0.050 s: bad guess\nsecond line"),
        (NonFiniteOutputError("EicLaw", ["steer_rate"], 0.05), "controller: t = 0.050 s: non-finite output"),
        (NonFiniteError(0.05, ["roll"]), "non-finite state: t = 0.050 s: non-finite BikebotPlant"),
        (RuntimeError("step size too small\nmore detail"), "integrator: step size too small"),
    ],
)
def test_errors_inside_the_run_end_it_with_their_cause(error, cause):
    def observe(t, x):
        if t >= 0.05:
            raise error

    r = run(config=OpenLoopConfig(roll0=0.0, duration=1.0, log_period=0.01), observe=observe)
    end = r.metrics["end_cause"]
    assert end.startswith(cause)
    if isinstance(error, RuntimeError) and not isinstance(error, (EicError, NonFiniteOutputError)):
        assert end == cause  # the first line only
    assert 0.05 <= r.metrics["sim_time_s"] < 0.07
    assert len(r.t) == r.series["state"].shape[1] and r.t[-1] <= r.metrics["sim_time_s"]


def test_other_errors_are_not_swallowed():
    def observe(t, x):
        raise ZeroDivisionError("not a run's end")

    with pytest.raises(ZeroDivisionError):
        run(config=OpenLoopConfig(duration=0.1), observe=observe)


def test_a_configs_warnings_are_raised_at_the_caller():
    cfg = SimulationConfig(scenario="stationary", duration=0.02)
    assert cfg.warnings()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        run(config=cfg)
    mine = [w for w in caught if "stationary orbital balance" in str(w.message)]
    assert len(mine) == len(cfg.warnings())
    # (where the warning points, stacklevel=2, is not checked: mutmut's
    # trampoline adds a frame)
    assert all(issubclass(w.category, UserWarning) for w in mine)


def test_the_same_config_gives_identical_series():
    cfg = SimulationConfig(duration=0.1, sensors="paper", seed=3)
    a, b = run(config=cfg), run(config=cfg)
    assert a.series.keys() == b.series.keys() == cfg.series_names().keys()
    for k in a.series:
        np.testing.assert_array_equal(a.series[k], b.series[k])
        assert a.series[k].shape[1] == len(a.t)
    np.testing.assert_array_equal(a.t, b.t)


def test_save_and_load_give_back_the_result(tmp_path):
    r = run(config=SimulationConfig(duration=0.05))
    paths = r.save(tmp_path / "a" / "b")
    assert set(paths) == {"series", "json"} and all(p.exists() for p in paths.values())
    back = Result.load(tmp_path / "a" / "b")
    assert back.config == r.config and back.metrics == r.metrics and back.names == r.names
    np.testing.assert_array_equal(back.t, r.t)
    assert back.series.keys() == r.series.keys()
    for k in r.series:
        np.testing.assert_array_equal(back.series[k], r.series[k])
    record = json.loads(paths["json"].read_text())
    assert record["kind"] == "SimulationConfig" and record["metrics"] == r.metrics
    r.save(tmp_path / "a" / "b")  # into an existing directory: overwritten
    assert Result.load(tmp_path / "a" / "b").metrics == r.metrics
    o = run(config=OpenLoopConfig(duration=0.05))
    o.save(tmp_path / "o")
    assert Result.load(tmp_path / "o").config == o.config
    # a record without "kind" is a SimulationConfig's (the files before the kinds)
    del record["kind"]
    paths["json"].write_text(json.dumps(record))
    assert Result.load(tmp_path / "a" / "b").config == r.config


def _hand_built():
    t = np.array([0.0, 1.0])
    series = {
        "state": np.array([[3.0, 0.0], [4.0, 1.0], [7.0, 8.0]]),
        "reference": np.array([[-1.0, 1.0], [1.0, 1.0], [9.0, 9.0]]),
    }
    names = {"state": ["x", "y", "roll"], "reference": ["x_d", "y_d", "roll"], "gyro": ["pivot"]}
    return Result(None, t, series, names, {})


def test_get_reads_the_first_group_that_names_the_signal():
    r = _hand_built()
    np.testing.assert_array_equal(r.get("roll"), [7.0, 8.0])  # state first
    np.testing.assert_array_equal(r.get("y_d"), [1.0, 1.0])
    with pytest.raises(KeyError) as info:
        r.get("pivot")  # named, but its group was not logged
    assert "'pivot'" in str(info.value) and "x_d" in str(info.value)
    with pytest.raises(KeyError, match="no series 'speed'"):
        r.get("speed")


def test_position_error_is_the_planar_distance():
    # (3, 4) - (-1, 1) = (4, 3): a 3-4-5 triangle; then (0, 1) - (1, 1)
    np.testing.assert_allclose(_hand_built().position_error(), [5.0, 1.0])


def test_the_faults_reach_the_diagram():
    """An actuation delay: the logged actuation (after the faults) starts at
    zero and holds the undelayed run's first sample later."""
    from bikebot_drake.loop.faults import Faults

    cfg = SimulationConfig(duration=0.05)
    plain, late = run(config=cfg), run(config=cfg, faults=Faults(delay=0.02))
    u, v = plain.series["actuation"], late.series["actuation"]
    assert np.any(u[:, 0] != 0) and np.all(v[:, 0] == 0)
    first = np.flatnonzero(np.any(v != 0, axis=0))[0]
    assert 0.02 <= late.t[first] <= 0.03 + 1e-12
    np.testing.assert_array_equal(v[:, first], u[:, 0])

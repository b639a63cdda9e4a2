"""The paper's laws on the Whipple bicycle: the steer servo and rear drive,
the measurement map, the scenario config and the closed loop (issue 17)."""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, VectorLogSink

from bikebot_drake.analysis import whipple_eigs as we
from bikebot_drake.controllers.steer_servo import (
    SERVO_DIAGNOSTIC_NAMES,
    ServoConfig,
    WhippleServo,
    steer_inertia,
)
from bikebot_drake.loop.run import Result, run
from bikebot_drake.params import BikebotParams
from bikebot_drake.plant import equations as eq
from bikebot_drake.plant.bikebot import STATE_NAMES as KIN_NAMES
from bikebot_drake.plant.whipple import STATE_NAMES, WhippleModel, WhipplePlant, benchmark, bikebot
from bikebot_drake.simulation import SimulationConfig
from bikebot_drake.whipple_simulation import WhippleConfig

P = BikebotParams()


@pytest.fixture(scope="module")
def model():
    return WhippleModel(bikebot(P))


def test_steer_inertia_is_meijaards_M_deltadelta():
    # Independent: the benchmark's published M[1, 1] and the Jacobian path.
    m = WhippleModel(benchmark())
    assert steer_inertia(m) == pytest.approx(0.29784188199686, abs=1e-12)
    bm = we.benchmark_matrices(WhippleModel(bikebot(P)))
    assert steer_inertia(WhippleModel(bikebot(P))) == pytest.approx(bm.M[1, 1], rel=1e-12)


@pytest.mark.parametrize("speed", [0.5, 2.1, 4.0])
def test_drive_mass_turns_torque_into_the_commanded_acceleration(model, speed):
    # Upright straight running: rear_torque = m_d r_R a must give speed' = a
    # (the energy balance tau omega = m_d v a, checked through Kane's equations).
    a = 0.7
    x = model.upright_state(speed)
    tau = model.drive_mass() * model.params.rR * a
    xdot = model.dynamics(x, {"actuation": np.array([tau, 0.0, 0.0])})
    h = 1e-6
    speed_next = model.derived(x + h * xdot)[0]
    assert (speed_next - model.derived(x)[0]) / h == pytest.approx(a, rel=1e-4)


@pytest.mark.parametrize(("roll", "steer"), [(0.0, 0.05), (0.15, 0.1), (-0.2, -0.2)])
def test_measured_steer_is_the_papers_phi(roll, steer):
    # Zero trail, no steer rate: the Whipple's own yaw rate against Eq. (1)
    # evaluated on the measured state. Eq. (1) holds to second order in the
    # angles with steer = delta; a ground-angle mapping would be off by
    # cos(eps) (6 %).
    m = WhippleModel(bikebot(P).replace(c=0.0))
    x = m.upright_state(2.0, roll=roll, steer=steer)
    y = m.measured(x, accel=0.3)
    s = dict(zip(KIN_NAMES, y, strict=True))
    for name in ("x", "y", "yaw", "roll", "steer", "roll_rate", "pivot"):
        assert s[name] == x[STATE_NAMES.index(name)]
    assert s["accel"] == 0.3 and s["speed"] == pytest.approx(2.0, rel=1e-9)
    w_whipple = m.derived(x)[1]
    w_eq1 = eq.yaw_rate(P, s["speed"], s["steer"], s["roll"])
    assert w_whipple == pytest.approx(w_eq1, rel=5 * max(roll**2, steer**2) + 1e-6)


def _servo_run(bandwidth, torque_max=50.0, rate=1.0, t_ramp=0.2, t_end=0.4):
    """Plant + servo at 3 m/s: steer rate ``rate`` for t_ramp s, then held."""
    model = WhippleModel(bikebot(P))
    builder = DiagramBuilder()
    plant = builder.AddSystem(WhipplePlant(model.params, model.upright_state(3.0)))
    servo = builder.AddSystem(
        WhippleServo(model, ServoConfig(bandwidth=bandwidth, torque_max=torque_max), P.steer_max, [0, 3.0, 0])
    )
    cmd = builder.AddSystem(ConstantVectorSource(np.array([0.0, rate, 0.0])))
    builder.Connect(cmd.get_output_port(), servo.GetInputPort("command"))
    builder.Connect(plant.GetOutputPort("state"), servo.GetInputPort("state"))
    builder.Connect(servo.GetOutputPort("actuation"), plant.GetInputPort("actuation"))
    log = builder.AddSystem(VectorLogSink(len(SERVO_DIAGNOSTIC_NAMES), 0.002))
    builder.Connect(servo.GetOutputPort("diagnostics"), log.get_input_port())
    tlog = builder.AddSystem(VectorLogSink(3, 0.002))
    builder.Connect(servo.GetOutputPort("actuation"), tlog.get_input_port())
    diagram = builder.Build()
    sim = Simulator(diagram)
    sim.AdvanceTo(t_ramp)
    ctx = sim.get_mutable_context()
    cmd.get_mutable_source_value(cmd.GetMyContextFromRoot(ctx)).set_value(np.zeros(3))
    sim.AdvanceTo(t_end)
    d = log.FindLog(ctx).data()
    t = log.FindLog(ctx).sample_times()
    return t, dict(zip(SERVO_DIAGNOSTIC_NAMES, d, strict=True)), tlog.FindLog(ctx).data()


def test_steer_servo_tracks_and_stiffens_with_bandwidth():
    t20, d20, _ = _servo_run(20.0)
    t80, d80, _ = _servo_run(80.0)
    # The command is the integrated rate, stopped nowhere here: 0.2 rad.
    assert d80["steer_cmd"][-1] == pytest.approx(0.2, abs=1e-9)
    e20, e80 = np.abs(d20["steer_servo_error"]).max(), np.abs(d80["steer_servo_error"]).max()
    # Disturbances (the roll coupling, trail and gyroscopic torques) are
    # rejected as 1/omega_b^2: four times the bandwidth, about 16 times less
    # error; at least 4 asserted.
    assert e80 < e20 / 4
    assert e80 < 0.01  # rad
    # Settled at the end: the error has decayed from its peak.
    assert abs(d80["steer_servo_error"][-1]) < 0.3 * e80


def test_steer_torque_never_exceeds_its_limit():
    _, d, act = _servo_run(80.0, torque_max=2.0, rate=4.0)
    assert np.abs(act[1]).max() <= 2.0 + 1e-12
    assert np.abs(d["steer_torque_demand"]).max() > 2.0  # the limit was reached
    assert d["steer_torque_saturated"].max() == 1.0


def test_config_validation_and_round_trip():
    c = WhippleConfig(scenario="line", servo=ServoConfig(bandwidth=30.0))
    assert WhippleConfig.from_json(c.to_json()) == c
    with pytest.raises(ValueError, match=r"WhippleConfig.bicycle must be one of .* got 'bmx'"):
        WhippleConfig(bicycle="bmx")
    with pytest.raises(ValueError, match="has no flywheel"):
        WhippleConfig(bicycle="benchmark", controller="Cbar")
    with pytest.raises(ValueError, match=r"ServoConfig.torque_max must be a finite number > 0, got 0"):
        ServoConfig(torque_max=0)
    # The plant starts where the laws think it does.
    m = c.model()
    assert np.allclose(m.measured(c.initial_state(), c.servo_initial_memory()[2]), c.measured_initial_state())


@pytest.mark.slow
def test_closed_loop_follows_the_kinematic_plant_on_the_line(tmp_path):
    # Two models of one bike under one law: on the straight line at 2.1 m/s
    # a stiff steer servo makes the Whipple bicycle move as the kinematic
    # plant predicts (the trail and fork terms are small there).
    kw = {"scenario": "line", "duration": 2.0, "transient": 1.0}
    kin = run(config=SimulationConfig(**kw))
    whi = run(config=WhippleConfig(**kw))
    assert whi.metrics["completed"] and not whi.metrics["fell"]
    n = min(len(kin.t), len(whi.t))
    for name, tol in (("x", 0.02), ("y", 0.02), ("roll", math.radians(0.3))):
        assert np.abs(kin.get(name)[:n] - whi.get(name)[:n]).max() < tol, name
    assert whi.metrics["position_error_mean_m"] == pytest.approx(
        kin.metrics["position_error_mean_m"], abs=0.01
    )
    assert whi.metrics["front_contact_height_max_m"] < 1e-6
    assert 0 < whi.metrics["steer_torque_peak_Nm"] <= ServoConfig().torque_max
    whi.save(tmp_path)
    back = Result.load(tmp_path)
    assert isinstance(back.config, WhippleConfig) and back.config == whi.config
    assert json.loads((tmp_path / "result.json").read_text())["metrics"]["model"] == "whipple"


@pytest.mark.parametrize(
    ("argv", "match"),
    [
        (["--bicycle", "bikebot"], r"--bicycle applies to --model whipple only, got --bicycle bikebot"),
        (["--model", "whipple", "--set", "servo.torque_max=0"], r"ServoConfig\.torque_max must be a finite"),
        (["--model", "whipple", "--bicycle", "benchmark", "--scenario", "stationary"], "has no flywheel"),
        (["--model", "rider", "--bicycle", "bikebot"], r"--bicycle applies to --model bike only"),
    ],
)
def test_cli_bad_whipple_input_exits_2_with_one_line(argv, match, capsys):
    from bikebot_drake.cli import main

    assert main(["simulate", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and re.search(match, err), err


def test_cli_simulate_whipple_writes_the_kinematic_metrics_and_more(tmp_path):
    from bikebot_drake.cli import main

    common = ["--scenario", "circle", "--duration", "0.3", "--transient", "0.1"]
    assert main(["simulate", *common, "--out", str(tmp_path / "k"), "--json", str(tmp_path / "k.json")]) == 0
    argv = ["simulate", "--model", "whipple", "--bicycle", "bikebot", *common, "--set", "servo.bandwidth=30"]
    assert main([*argv, "--out", str(tmp_path / "w"), "--json", str(tmp_path / "w.json")]) == 0
    kin = json.loads((tmp_path / "k.json").read_text())
    whi = json.loads((tmp_path / "w.json").read_text())
    assert set(kin["metrics"]) < set(whi["metrics"])
    assert whi["kind"] == "WhippleConfig" and whi["config"]["servo"]["bandwidth"] == 30.0
    assert whi["metrics"]["fell"] is False and whi["metrics"]["position_error_max_m"] > 0


@pytest.mark.slow
def test_roa_point_on_the_whipple_classifies_as_the_kinematic_batch():
    # One release the EIC recovers from and one it cannot, at 2 m/s: the
    # Whipple bicycle through Drake and the kinematic batch agree on both.
    from bikebot_drake.analysis.roa import RoaConfig, initial_states, simulate_batch, simulate_drake

    cfg = RoaConfig(speed=2.0, controller="eic", grid=3, horizon=1.0)
    x0 = initial_states(cfg, np.radians([3.0, 25.0]), np.radians([5.0, 120.0]))
    batch = simulate_batch(cfg, x0).recovered
    whipple = [simulate_drake(cfg, x0[:, i], model="whipple") for i in range(2)]
    assert list(batch) == [True, False]
    assert [w["recovered"] for w in whipple] == [True, False]
    assert whipple[1]["fell"] or whipple[1]["failed"]
    with pytest.raises(ValueError, match="roa model must be one of"):
        simulate_drake(cfg, x0[:, 0], model="bmx")


@pytest.mark.parametrize(
    "scenario", ["line", "circle", "figure8", "figure8-smooth", "stationary"]
)  # switching: tests/test_whipple_switching.py
def test_every_scenario_runs_on_the_whipple_with_the_kinematic_metrics(scenario):
    # Same config on both plants: the Whipple's metrics are a superset of
    # the kinematic plant's, scenario by scenario (the gyro scenarios' orbit
    # and switch metrics included).
    kw = {"scenario": scenario, "duration": 0.3, "transient": 0.1, "params": P.replace(omega_s=314.16)}
    kin = run(config=SimulationConfig(**kw)).metrics
    whi = run(config=WhippleConfig(**kw)).metrics
    assert set(kin) < set(whi), set(kin) - set(whi)
    assert whi["completed"] and not whi["fell"] and whi["model"] == "whipple"

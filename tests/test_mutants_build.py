"""build_diagram (loop/build.py) against its docstring: which systems each
scenario and fault adds, what feeds each input (Drake's connection map),
the systems' settings read back from them, the initial state in the
default context and one logger per named signal (docs/testing.md,
scores). No simulation beyond a diagram's evaluation at t = 0."""

import dataclasses
import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.primitives import DiscreteTimeDelay

from bikebot_drake.controllers.supervisor import MOVING, STATIONARY
from bikebot_drake.loop.build import DIAGRAM_NAMES, build_diagram
from bikebot_drake.loop.faults import Faults
from bikebot_drake.plant.bikebot import ACTUATION_NAMES, STATE_NAMES
from bikebot_drake.rider.scenarios import RiderConfig
from bikebot_drake.scenarios.open_loop import OpenLoopConfig
from bikebot_drake.simulation import SUPERVISOR_PERIOD, SimulationConfig
from bikebot_drake.trajectories.progress import PathFollowing
from bikebot_drake.whipple_simulation import WhippleConfig


def _wiring(diagram) -> dict:
    """{(system name, input name): (system name, output name)}."""
    return {
        (s.get_name(), s.get_input_port(i).get_name()): (u.get_name(), u.get_output_port(o).get_name())
        for (s, i), (u, o) in diagram.connection_map().items()
    }


def _names(diagram) -> set:
    return {s.get_name() for s in diagram.GetSystems()}


def _check_loggers(diagram, handles, config):
    names = config.series_names()
    assert set(handles["loggers"]) == set(names)
    wiring = _wiring(diagram)
    for group, logger in handles["loggers"].items():
        assert logger.get_name() == f"{group}_log"
        assert logger.get_input_port().size() == len(names[group])
        assert (f"{group}_log", "data") in wiring


def test_a_tracking_run_is_eic_alone_on_the_measured_state():
    cfg = SimulationConfig(scenario="circle", duration=1.0)
    d, h = build_diagram(cfg)
    assert d.get_name() == DIAGRAM_NAMES[SimulationConfig] == "bikebot_closed_loop"
    assert h["gyro"] is h["supervisor"] is h["sensors"] is None
    assert h["controller"].law.on_low_speed == "raise"  # no supervisor to hand a slow bike to
    assert h["controller"].law.params is cfg.params and h["controller"].period == cfg.period
    w = _wiring(d)
    assert w[("eic_controller", "state")] == ("plant", "state")
    assert w[("eic_controller", "reference")] == ("trajectory", "reference")
    assert w[("plant", "actuation")] == ("eic_controller", "actuation")
    assert w[("actuation_log", "data")] == ("eic_controller", "actuation")
    assert "progress" not in h["loggers"] and "gyro_diagnostics" not in h["loggers"]
    _check_loggers(d, h, cfg)
    ctx = d.CreateDefaultContext()
    x = h["plant"].GetMyContextFromRoot(ctx).get_continuous_state_vector().CopyToVector()
    np.testing.assert_array_equal(x, cfg.initial_state())


def test_a_gyro_scenario_has_the_supervisor_and_the_gyro_after_eic():
    cfg = SimulationConfig(scenario="switching", duration=1.0, sensors="paper", seed=4)
    d, h = build_diagram(cfg)
    w = _wiring(d)
    assert h["controller"].law.on_low_speed == "idle"
    assert h["supervisor"].law.initial_mode == STATIONARY and h["supervisor"].period == cfg.period
    for system in ("eic_controller", "gyro_controller", "supervisor"):
        assert w[(system, "state")] == ("sensors", "measured_state")
    assert w[("sensors", "state")] == ("plant", "state")
    assert w[("gyro_controller", "reference")] == ("trajectory", "reference")
    assert w[("gyro_controller", "eic_actuation")] == ("eic_controller", "actuation")
    assert w[("gyro_controller", "eic_diagnostics")] == ("eic_controller", "diagnostics")
    assert w[("gyro_controller", "mode")] == ("supervisor", "mode")
    assert w[("plant", "actuation")] == ("gyro_controller", "actuation")
    assert w[("gyro_diagnostics_log", "data")] == ("gyro_controller", "diagnostics")
    g = h["gyro"].law
    assert (g.params, g.gains, g.orbit, g.switch, h["gyro"].period) == (
        cfg.params,
        cfg.gains,
        cfg.orbit,
        cfg.switch,
        cfg.period,
    )
    assert h["sensors"].seed == 4 and h["sensors"].config == cfg.sensor_config
    _check_loggers(d, h, cfg)


def test_continuous_laws_sample_the_supervisor_and_the_gps_at_their_own_periods():
    sensors = dataclasses.replace(SimulationConfig().sensor_config, gps_period=0.02)
    cfg = SimulationConfig(
        scenario="stationary", duration=1.0, period=None, sensors="paper", sensor_config=sensors
    )
    _, h = build_diagram(cfg)
    assert h["supervisor"].period == SUPERVISOR_PERIOD
    assert h["controller"].period is None and h["gyro"].period is None
    assert h["sensors"].config == sensors  # no controller period to impose
    slow = SimulationConfig(scenario="circle", duration=1.0, period=0.025, sensors="paper")
    _, h = build_diagram(slow)
    assert h["sensors"].config.period == 0.025
    assert h["sensors"].config.gps_period == max(slow.sensor_config.gps_period, 0.025) == 0.05
    slower = slow.replace(period=0.1)
    assert build_diagram(slower)[1]["sensors"].config.gps_period == 0.1


def test_cbar_off_the_gyro_scenarios_runs_the_gyro_always_moving():
    cfg = SimulationConfig(scenario="circle", radius=4.0, speed=2.6, duration=1.0, controller="Cbar")
    d, h = build_diagram(cfg)
    assert h["supervisor"] is None and h["gyro"] is not None
    w = _wiring(d)
    assert w[("gyro_controller", "mode")] == ("mode_moving", "y0")
    mode = d.GetSubsystemByName("mode_moving")
    ctx = mode.CreateDefaultContext()
    np.testing.assert_array_equal(mode.get_output_port().Eval(ctx), [float(MOVING), 0.0, 1.0])
    _check_loggers(d, h, cfg)


def test_path_following_closes_the_clock_loop_at_the_controller_period():
    cfg = SimulationConfig(
        scenario="circle",
        duration=1.0,
        period=0.02,
        path_following=PathFollowing(enabled=True, period=0.05),
    )
    d, h = build_diagram(cfg)
    w = _wiring(d)
    assert w[("trajectory", "diagnostics")] == ("eic_controller", "diagnostics")
    assert w[("progress_log", "data")] == ("trajectory", "progress")
    assert h["trajectory"].cfg.period == 0.02
    _check_loggers(d, h, cfg)
    d, h = build_diagram(cfg.replace(period=None))
    assert h["trajectory"].cfg.period == 0.05


def test_measurement_faults_are_systems_in_the_feedback_path():
    cfg = SimulationConfig(scenario="circle", duration=1.0)
    faults = Faults(roll_bias=0.01, gps_dropout=1.0, gps_dropout_start=0.5)
    d, h = build_diagram(cfg, faults)
    w = _wiring(d)
    assert w[("biased_measurement", "u0")] == ("plant", "state")
    assert w[("biased_measurement", "u1")] == ("roll_bias", "y0")
    assert w[("gps_dropout", "measured_state")] == ("biased_measurement", "sum")
    assert w[("eic_controller", "state")] == ("gps_dropout", "measured_state")
    assert w[("state_log", "data")] == ("plant", "state")  # the log keeps the true state
    ctx = d.CreateDefaultContext()
    biased = d.GetSubsystemByName("biased_measurement")
    y = biased.get_output_port().Eval(biased.GetMyContextFromRoot(ctx))
    expected = cfg.initial_state().copy()
    expected[STATE_NAMES.index("roll")] += 0.01
    np.testing.assert_allclose(y, expected, rtol=0, atol=1e-15)
    gps = d.GetSubsystemByName("gps_dropout")
    assert (gps.start, gps.end) == (0.5, 1.5)
    only_gps = build_diagram(cfg, Faults(gps_dropout=1.0))[0]
    assert _wiring(only_gps)[("gps_dropout", "measured_state")] == ("plant", "state")
    assert "roll_bias" not in _names(only_gps) and "gps_dropout" not in _names(build_diagram(cfg)[0])


def test_actuator_faults_delay_limit_and_stick_in_that_order():
    cfg = SimulationConfig(scenario="circle", duration=1.0, period=0.01)
    faults = Faults(delay=0.03, steer_rate_scale=0.5, pivot_stuck_at=2.0)
    d, h = build_diagram(cfg, faults)
    w = _wiring(d)
    assert w[("actuation_delay", "u")] == ("eic_controller", "actuation")
    assert w[("steer_rate_limit", "u0")] == ("actuation_delay", "delayed_u")
    assert w[("stuck_pivot", "actuation")] == ("steer_rate_limit", "y0")
    assert w[("plant", "actuation")] == ("stuck_pivot", "actuation")
    assert w[("actuation_log", "data")] == ("stuck_pivot", "actuation")
    delay = d.GetSubsystemByName("actuation_delay")
    assert isinstance(delay, DiscreteTimeDelay)
    # three periods of delay for the held actuation = a line of 2 steps of 0.01 s
    # (Faults.delay_line; the held signal's exact 0.03 s shift in closed loop is
    # test_mutants_faults.py's): alone, a fixed input appears after 2 steps, not before
    assert faults.delay_line(cfg.period) == (0.01, 2)
    sim = Simulator(delay)
    delay.get_input_port().FixValue(sim.get_mutable_context(), [1.0, 2.0, 3.0])
    sim.AdvanceTo(0.015)
    np.testing.assert_array_equal(delay.get_output_port().Eval(sim.get_context()), 0.0)
    sim.AdvanceTo(0.025)
    np.testing.assert_array_equal(delay.get_output_port().Eval(sim.get_context()), [1.0, 2.0, 3.0])
    sat = d.GetSubsystemByName("steer_rate_limit")
    ctx = sat.CreateDefaultContext()
    sat.get_input_port().FixValue(ctx, np.full(len(ACTUATION_NAMES), 1e9))
    limit = np.full(len(ACTUATION_NAMES), 1e9)
    limit[ACTUATION_NAMES.index("steer_rate")] = 0.5 * cfg.params.steer_rate_max
    np.testing.assert_array_equal(sat.get_output_port().Eval(ctx), limit)
    assert d.GetSubsystemByName("stuck_pivot").at == 2.0
    plain = _names(build_diagram(cfg, Faults(delay=0.0, steer_rate_scale=1.0))[0])
    assert not {"actuation_delay", "steer_rate_limit", "stuck_pivot"} & plain


def test_a_mismatch_reaches_the_controllers_not_the_plant():
    cfg = SimulationConfig(scenario="circle", duration=1.0, controller="Cbar", radius=4.0, speed=2.6)
    faults = Faults(mismatch_param="m_b", mismatch_scale=1.2)
    _, h = build_diagram(cfg, faults)
    assert h["plant"].params == cfg.params and h["plant"].model.params.m_b == cfg.params.m_b
    assert h["controller"].law.params.m_b == pytest.approx(1.2 * cfg.params.m_b)
    assert h["gyro"].law.params.m_b == pytest.approx(1.2 * cfg.params.m_b)


def test_plant_disturbances_feed_the_disturbed_plant():
    cfg = SimulationConfig(scenario="stationary", duration=1.0)
    faults = Faults(gust_impulse=0.5, spindown_tau=3.0, spindown_start=0.2)
    d, h = build_diagram(cfg, faults)
    w = _wiring(d)
    assert w[("plant", "disturbance")] == ("disturbance", "disturbance")
    assert w[("disturbance_log", "data")] == ("disturbance", "disturbance")
    assert h["disturbance"].omega_s == cfg.params.omega_s and h["disturbance"].faults == faults
    assert "disturbance" in h["loggers"]
    ctx = d.CreateDefaultContext()
    x = h["plant"].GetMyContextFromRoot(ctx).get_continuous_state_vector().CopyToVector()
    np.testing.assert_array_equal(x, cfg.initial_state())


@pytest.mark.parametrize("scale", [2.0, 3.0])
def test_noise_scale_scales_every_paper_sigma_and_needs_paper_sensors(scale):
    cfg = SimulationConfig(scenario="circle", duration=1.0, sensors="paper")
    _, h = build_diagram(cfg, Faults(noise_scale=scale))
    base = cfg.sensor_config
    for f in dataclasses.fields(base):
        got = getattr(h["sensors"].config, f.name)
        want = getattr(base, f.name) * (scale if f.name.endswith("_sigma") else 1.0)
        assert got == pytest.approx(want), f.name
    with pytest.raises(ValueError, match="noise_scale.*ideal sensors"):
        build_diagram(cfg.replace(sensors="ideal"), Faults(noise_scale=3.0))


def test_the_whipple_loop_measures_through_its_servo():
    cfg = WhippleConfig(scenario="circle", duration=1.0)
    d, h = build_diagram(cfg)
    assert d.get_name() == "whipple_closed_loop"
    w = _wiring(d)
    assert w[("servo", "state")] == ("plant", "state")
    assert w[("plant", "actuation")] == ("servo", "actuation")
    assert w[("eic_controller", "state")] == ("servo", "measured_state")
    assert w[("servo", "command")] == ("eic_controller", "actuation")
    assert w[("derived_log", "data")] == ("plant", "derived")
    assert h["servo"] is d.GetSubsystemByName("servo")
    _check_loggers(d, h, cfg)


@pytest.mark.parametrize("trunk", ["eic", "passive"])
def test_the_rider_loop_drives_the_trunk(trunk):
    cfg = RiderConfig(radius=3.0, speed=2.0, trunk=trunk, duration=1.0)
    d, h = build_diagram(cfg)
    assert d.get_name() == "bikebot_rider_closed_loop"
    w = _wiring(d)
    assert w[("rider_eic_controller", "state")] == ("plant", "state")
    assert w[("plant", "actuation")] == ("rider_eic_controller", "actuation")
    if trunk == "eic":
        assert h["trunk_driver"] is None
        assert w[("rider_eic_controller", "trunk_torque")] == ("no_measured_torque", "y0")
        assert w[("plant", "trunk_torque")] == ("rider_eic_controller", "trunk_torque")
    else:
        assert w[("trunk_driver", "state")] == ("plant", "state")
        assert w[("rider_eic_controller", "trunk_torque")] == ("trunk_driver", "trunk_torque")
        assert w[("plant", "trunk_torque")] == ("trunk_driver", "trunk_torque")
    assert w[("trunk_torque_log", "data")] == w[("plant", "trunk_torque")]
    _check_loggers(d, h, cfg)


def test_the_open_loop_holds_its_actuation():
    cfg = OpenLoopConfig(roll0=math.radians(2.0), actuation=(0.1, -0.2, 0.3), duration=1.0)
    d, h = build_diagram(cfg)
    assert d.get_name() == "bikebot_open_loop" and set(h) == {"plant", "actuation", "loggers"}
    ctx = d.CreateDefaultContext()
    u = h["plant"].GetInputPort("actuation").Eval(h["plant"].GetMyContextFromRoot(ctx))
    np.testing.assert_array_equal(u, [0.1, -0.2, 0.3])
    x = h["plant"].GetMyContextFromRoot(ctx).get_continuous_state_vector().CopyToVector()
    np.testing.assert_array_equal(x, cfg.initial_state())
    _check_loggers(d, h, cfg)


def test_wrong_configs_and_faults_are_type_errors():
    with pytest.raises(TypeError, match=r"needs one of SimulationConfig, WhippleConfig, .*got dict"):
        build_diagram({"scenario": "circle"})
    with pytest.raises(TypeError, match="riderless closed loop.*not OpenLoopConfig"):
        build_diagram(OpenLoopConfig(), Faults(roll_bias=0.01))
    with pytest.raises(TypeError, match="not WhippleConfig"):
        build_diagram(WhippleConfig(scenario="circle"), Faults(delay=0.01))
    build_diagram(OpenLoopConfig(), Faults())  # no fault is no fault, for any kind


def _changed(params):
    return dataclasses.replace(params, m_b=1.1 * params.m_b, h_b=0.9 * params.h_b)


def test_the_configs_params_gains_and_start_reach_every_system():
    from bikebot_drake.sensors import Sensors

    base = SimulationConfig()
    gains = dataclasses.replace(
        base.gains, **{f.name: 1.5 * getattr(base.gains, f.name) for f in dataclasses.fields(base.gains)[:2]}
    )
    cfg = SimulationConfig(
        scenario="circle", duration=1.0, sensors="paper", seed=2, params=_changed(base.params), gains=gains
    )
    for faults in (Faults(gps_dropout=1.0), Faults(gust_impulse=0.5)):
        d, h = build_diagram(cfg, faults)
        assert h["plant"].params == cfg.params != base.params
        assert h["controller"].law.params == cfg.params and h["controller"].law.gains == gains != base.gains
        ctx = d.CreateDefaultContext()
        x0 = cfg.initial_state()
        # the sensors start from the scenario's state: as one built on it alone
        alone = Sensors(h["sensors"].config, 2, x0)
        got = h["sensors"].GetOutputPort("measured_state").Eval(h["sensors"].GetMyContextFromRoot(ctx))
        want = alone.GetOutputPort("measured_state").Eval(alone.CreateDefaultContext())
        np.testing.assert_array_equal(got, want)
        if faults.gps_dropout:  # the fix held when lost starts at the scenario's x, y
            gps = d.GetSubsystemByName("gps_dropout")
            held = gps.GetMyContextFromRoot(ctx).get_discrete_state_vector().CopyToVector()
            np.testing.assert_array_equal(held, x0[[STATE_NAMES.index("x"), STATE_NAMES.index("y")]])


def test_the_whipple_and_rider_systems_get_the_configs_settings():
    base = WhippleConfig(scenario="circle", duration=1.0)
    w = base.replace(
        params=dataclasses.replace(base.params, steer_max=math.radians(35.0)),
        servo=dataclasses.replace(base.servo, bandwidth=30.0),
    )
    d, h = build_diagram(w)
    model = w.model()
    assert h["plant"].params == model.params
    servo = h["servo"].law
    assert servo.servo == w.servo != base.servo
    assert servo.steer_max == pytest.approx(math.radians(35.0))
    np.testing.assert_array_equal(servo.initial_memory(), w.servo_initial_memory())
    assert np.any(w.servo_initial_memory() != 0)
    ctx = d.CreateDefaultContext()
    x = h["plant"].GetMyContextFromRoot(ctx).get_continuous_state_vector().CopyToVector()
    np.testing.assert_array_equal(x, w.initial_state())
    for trunk, law_trunk in (("eic", "eic"), ("passive", "measured")):
        base = RiderConfig()
        r = RiderConfig(
            radius=3.0,
            speed=2.0,
            trunk=trunk,
            duration=1.0,
            period=0.02,
            params=_changed(base.params),
            gains=dataclasses.replace(base.gains, a0=1.3 * base.gains.a0),
        )
        d, h = build_diagram(r)
        assert {"trajectory", "controller", "plant", "trunk_driver", "loggers"} == set(h)
        assert h["trajectory"] is d.GetSubsystemByName("trajectory")
        assert h["plant"] is d.GetSubsystemByName("plant")
        assert h["controller"] is d.GetSubsystemByName("rider_eic_controller")
        law = h["controller"].law
        assert h["plant"].params == r.params != base.params and r.gains != base.gains
        assert (law.params, law.gains, law.trunk, h["controller"].period) == (
            r.params,
            r.gains,
            law_trunk,
            r.period,
        )
        ctx = d.CreateDefaultContext()
        x = h["plant"].GetMyContextFromRoot(ctx).get_continuous_state_vector().CopyToVector()
        np.testing.assert_array_equal(x, r.initial_state())
        assert np.any(x != 0)


def test_the_open_loop_systems_are_named():
    d, h = build_diagram(OpenLoopConfig(actuation=(0.0, 1.0, 0.0), params=_changed(OpenLoopConfig().params)))
    assert h["plant"] is d.GetSubsystemByName("plant") and h["actuation"] is d.GetSubsystemByName("actuation")
    assert h["plant"].params == _changed(OpenLoopConfig().params)


def _update_period(system) -> float:
    return system.GetUniquePeriodicDiscreteUpdateAttribute().period_sec()


def test_the_gyro_loop_gets_the_configs_gains_orbit_switch_and_period():
    base = SimulationConfig()
    orbit = dataclasses.replace(base.orbit, kappa_1=1.0, kappa_2=1.0)
    switch = dataclasses.replace(base.switch, v1=1.05 * base.switch.v1)
    gains = dataclasses.replace(base.gains, a0=1.3 * base.gains.a0)
    cfg = SimulationConfig(scenario="switching", duration=1.0, period=0.02, orbit=orbit, switch=switch)
    d, h = build_diagram(cfg.replace(gains=gains), Faults(gps_dropout=1.0))
    g = h["gyro"].law
    assert (g.orbit, g.switch, g.gains) == (orbit, switch, gains)
    assert h["supervisor"].law.config == switch and h["supervisor"].period == 0.02
    assert h["supervisor"].law.initial_mode == STATIONARY
    assert _update_period(d.GetSubsystemByName("gps_dropout")) == 0.02


def test_the_loggers_sample_at_the_log_period():
    from pydrake.systems.analysis import Simulator

    cfg = OpenLoopConfig(roll0=0.0, duration=1.0, log_period=0.02)
    d, h = build_diagram(cfg)
    sim = Simulator(d)
    sim.AdvanceTo(0.1)
    times = h["loggers"]["state"].FindLog(sim.get_context()).sample_times()
    np.testing.assert_allclose(times, np.arange(6) * 0.02, atol=1e-12)


def test_noise_scale_without_paper_sensors_names_the_option():
    with pytest.raises(
        ValueError, match=r"^Faults\.noise_scale scales the paper sensors' noise; the run has"
    ):
        build_diagram(SimulationConfig(scenario="circle", duration=1.0), Faults(noise_scale=2.0))


def test_a_replayed_trunk_torque_adds_the_series_to_the_law(tmp_path):
    csv = tmp_path / "tau.csv"
    csv.write_text("t,tau_h\n0.0,1.5\n2.0,1.5\n")
    passive = RiderConfig(radius=3.0, speed=2.0, trunk="passive", duration=1.0)
    taus = {}
    for cfg in (passive, dataclasses.replace(passive, trunk="replay", series_csv=str(csv))):
        d, h = build_diagram(cfg)
        ctx = d.CreateDefaultContext()
        driver = h["trunk_driver"]
        taus[cfg.trunk] = driver.GetOutputPort("trunk_torque").Eval(driver.GetMyContextFromRoot(ctx))[0]
        assert (driver.series is None) == (cfg.trunk == "passive")
        assert h["controller"].law.trunk == "measured"
    assert taus["replay"] - taus["passive"] == pytest.approx(1.5, abs=1e-12)

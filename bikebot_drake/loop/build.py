"""build_diagram(config): the Diagram of any scenario config, composed once.

Closed loops (riderless and rider): TrajectorySource -> [Sensors] ->
controllers -> plant, the plant's state fed back; open loop: a constant
actuation -> plant. Loggers on every named signal. The plant is built with
the scenario's initial state (and the sensors with its measurement), so
``Simulator(diagram).AdvanceTo(t)`` runs the scenario as configured.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    Adder,
    ConstantVectorSource,
    DiscreteTimeDelay,
    Saturation,
    VectorLogSink,
)

from bikebot_drake.controllers.eic import EicController
from bikebot_drake.controllers.eic_laws import DIAGNOSTIC_NAMES
from bikebot_drake.controllers.gyro import GyroBalancerController
from bikebot_drake.controllers.steer_servo import WhippleServo
from bikebot_drake.controllers.supervisor import MOVING, STATIONARY, SwitchSupervisor
from bikebot_drake.loop.faults import Disturbance, Faults, GpsDropout, StuckPivot
from bikebot_drake.plant import BikebotPlant
from bikebot_drake.plant.bikebot import ACTUATION_NAMES, STATE_NAMES, DisturbedBikebotPlant
from bikebot_drake.plant.whipple import WhipplePlant
from bikebot_drake.rider.eic import RiderEicController
from bikebot_drake.rider.plant import BikebotRiderPlant
from bikebot_drake.rider.scenarios import RiderConfig
from bikebot_drake.rider.trunk import TrunkTorqueDriver, TrunkTorqueSeries
from bikebot_drake.scenarios.open_loop import OpenLoopConfig
from bikebot_drake.sensors import Sensors
from bikebot_drake.simulation import GYRO_SCENARIOS, SUPERVISOR_PERIOD, SimulationConfig
from bikebot_drake.trajectories import TrajectorySource
from bikebot_drake.trajectories.progress import PathFollowingSource
from bikebot_drake.whipple_simulation import WhippleConfig


def _log(builder, ports: dict, period: float) -> dict:
    loggers = {}
    for name, port in ports.items():
        loggers[name] = builder.AddNamedSystem(f"{name}_log", VectorLogSink(port.size(), period))
        builder.Connect(port, loggers[name].get_input_port())
    return loggers


def _measurement_faults(builder, feedback, faults: Faults, period: float, x0):
    """The measured state after a roll bias and a GPS dropout (systems in the diagram)."""
    if faults.roll_bias:
        bias = np.zeros(feedback.size())
        bias[STATE_NAMES.index("roll")] = faults.roll_bias
        source = builder.AddNamedSystem("roll_bias", ConstantVectorSource(bias))
        adder = builder.AddNamedSystem("biased_measurement", Adder(2, feedback.size()))
        builder.Connect(feedback, adder.get_input_port(0))
        builder.Connect(source.get_output_port(), adder.get_input_port(1))
        feedback = adder.get_output_port()
    if faults.gps_dropout:
        lost = builder.AddNamedSystem(
            "gps_dropout", GpsDropout(faults.gps_dropout_start, faults.gps_dropout, period, x0)
        )
        builder.Connect(feedback, lost.GetInputPort("measured_state"))
        feedback = lost.GetOutputPort("measured_state")
    return feedback


def _actuator_faults(builder, actuation, faults: Faults, p):
    """The actuation after a lower steering-rate limit and a stuck pivot motor."""
    if faults.steer_rate_scale != 1.0:
        limit = np.full(actuation.size(), np.inf)
        limit[ACTUATION_NAMES.index("steer_rate")] = faults.steer_rate_scale * p.steer_rate_max
        sat = builder.AddNamedSystem("steer_rate_limit", Saturation(-limit, limit))
        builder.Connect(actuation, sat.get_input_port())
        actuation = sat.get_output_port()
    if faults.pivot_stuck_at is not None:
        stuck = builder.AddNamedSystem("stuck_pivot", StuckPivot(faults.pivot_stuck_at))
        builder.Connect(actuation, stuck.GetInputPort("actuation"))
        actuation = stuck.GetOutputPort("actuation")
    return actuation


def _reference_source(config: SimulationConfig):
    """TrajectorySource, or with path following its suspended clock
    (:class:`PathFollowingSource`, sampled at the controller's period)."""
    pf = config.path_following
    if not pf.enabled:
        return TrajectorySource(config.trajectory())
    pf = dataclasses.replace(pf, period=config.period or pf.period)
    return PathFollowingSource(config.trajectory(), pf, DIAGNOSTIC_NAMES)


def _kinematic_plant(builder, config: SimulationConfig):
    """The riderless plant: its state is what the laws measure, the laws'
    actuation its input."""
    plant = builder.AddNamedSystem("plant", BikebotPlant(config.params, config.initial_state()))
    return plant, plant.GetOutputPort("state"), plant.GetInputPort("actuation"), {}, {}


def _disturbed_plant(builder, config: SimulationConfig, faults: Faults):
    """The riderless plant with its "disturbance" input fed by a
    :class:`Disturbance` source (gusts, a flywheel spinning down)."""
    plant = builder.AddNamedSystem("plant", DisturbedBikebotPlant(config.params, config.initial_state()))
    source = builder.AddNamedSystem("disturbance", Disturbance(faults, config.params.omega_s))
    builder.Connect(source.get_output_port(), plant.GetInputPort("disturbance"))
    ports = {"disturbance": source.get_output_port()}
    return (
        plant,
        plant.GetOutputPort("state"),
        plant.GetInputPort("actuation"),
        {"disturbance": source},
        ports,
    )


def _whipple_plant(builder, config: WhippleConfig):
    """The Whipple bicycle behind its servo loops (steer servo, rear drive):
    the laws read the servo's "measured_state" and command its "command"."""
    model = config.model()
    plant = builder.AddNamedSystem("plant", WhipplePlant(model.params, config.initial_state()))
    servo = builder.AddNamedSystem(
        "servo", WhippleServo(model, config.servo, config.params.steer_max, config.servo_initial_memory())
    )
    builder.Connect(plant.GetOutputPort("state"), servo.GetInputPort("state"))
    builder.Connect(servo.GetOutputPort("actuation"), plant.GetInputPort("actuation"))
    ports = {
        "measured": servo.GetOutputPort("measured_state"),
        "plant_actuation": servo.GetOutputPort("actuation"),
        "servo_diagnostics": servo.GetOutputPort("diagnostics"),
        "derived": plant.GetOutputPort("derived"),
    }
    return (
        plant,
        servo.GetOutputPort("measured_state"),
        servo.GetInputPort("command"),
        {"servo": servo},
        ports,
    )


_PLANTS = {SimulationConfig: _kinematic_plant, WhippleConfig: _whipple_plant}


def _riderless(builder, config: SimulationConfig, faults: Faults) -> tuple[dict, dict]:
    p = config.params
    pc = faults.controller_params(p)  # model mismatch: the controllers' view of the bike
    x0 = SimulationConfig.initial_state(config)  # the start as the laws measure it
    traj = builder.AddNamedSystem("trajectory", _reference_source(config))
    if faults.disturbs_plant():  # build_diagram admits faults on SimulationConfig only
        plant_parts = _disturbed_plant(builder, config, faults)
    else:
        plant_parts = _PLANTS[type(config)](builder, config)
    plant, measured, actuation_input, plant_handles, plant_ports = plant_parts
    gyro = supervisor = sensors = None
    # Only a supervisor hands low speeds to the gyro; elsewhere a slow bike is
    # an error of the run, as under controller C.
    low_speed = "idle" if config.scenario in GYRO_SCENARIOS else "raise"
    ctl = builder.AddNamedSystem(
        "eic_controller", EicController(pc, config.gains, config.period, on_low_speed=low_speed)
    )
    feedback = measured
    if config.sensors == "paper":
        sensor_cfg = config.sensor_config
        if config.period is not None:
            sensor_cfg = sensor_cfg.at_period(config.period)  # checked by SimulationConfig
        if faults.noise_scale != 1.0:
            sensor_cfg = dataclasses.replace(
                sensor_cfg,
                **{
                    f.name: getattr(sensor_cfg, f.name) * faults.noise_scale
                    for f in dataclasses.fields(sensor_cfg)
                    if f.name.endswith("_sigma")
                },
            )
        sensors = builder.AddNamedSystem("sensors", Sensors(sensor_cfg, config.seed, x0))
        builder.Connect(measured, sensors.GetInputPort("state"))
        feedback = sensors.GetOutputPort("measured_state")
    elif faults.noise_scale != 1.0:
        raise ValueError("Faults.noise_scale scales the paper sensors' noise; the run has ideal sensors")
    feedback = _measurement_faults(builder, feedback, faults, config.period or SUPERVISOR_PERIOD, x0)
    builder.Connect(feedback, ctl.GetInputPort("state"))
    builder.Connect(traj.GetOutputPort("reference"), ctl.GetInputPort("reference"))
    if config.path_following.enabled:  # the time suspension reads the controller's errors
        builder.Connect(ctl.GetOutputPort("diagnostics"), traj.GetInputPort("diagnostics"))
    actuation = ctl.GetOutputPort("actuation")
    if config.uses_gyro:
        gyro = builder.AddNamedSystem(
            "gyro_controller",
            GyroBalancerController(
                pc, config.gains, config.orbit, config.switch, config.controller, config.period
            ),
        )
        if config.scenario in GYRO_SCENARIOS:
            supervisor = builder.AddNamedSystem(
                "supervisor",
                SwitchSupervisor(config.switch, config.period or SUPERVISOR_PERIOD, initial_mode=STATIONARY),
            )
            builder.Connect(feedback, supervisor.GetInputPort("state"))
            mode_port = supervisor.GetOutputPort("mode")
        else:
            mode_port = builder.AddNamedSystem(
                "mode_moving", ConstantVectorSource(np.array([float(MOVING), 0.0, 1.0]))
            ).get_output_port()
        builder.Connect(feedback, gyro.GetInputPort("state"))
        builder.Connect(traj.GetOutputPort("reference"), gyro.GetInputPort("reference"))
        builder.Connect(ctl.GetOutputPort("actuation"), gyro.GetInputPort("eic_actuation"))
        builder.Connect(ctl.GetOutputPort("diagnostics"), gyro.GetInputPort("eic_diagnostics"))
        builder.Connect(mode_port, gyro.GetInputPort("mode"))
        actuation = gyro.GetOutputPort("actuation")
    step, steps = faults.delay_line(config.period)
    if step:
        delay = builder.AddNamedSystem("actuation_delay", DiscreteTimeDelay(step, steps, actuation.size()))
        builder.Connect(actuation, delay.get_input_port())
        actuation = delay.get_output_port()
    actuation = _actuator_faults(builder, actuation, faults, p)
    builder.Connect(actuation, actuation_input)
    ports = {
        "state": plant.GetOutputPort("state"),
        "reference": traj.GetOutputPort("reference"),
        "actuation": actuation,
        "diagnostics": ctl.GetOutputPort("diagnostics"),
        **plant_ports,
    }
    if gyro is not None:
        ports["gyro_diagnostics"] = gyro.GetOutputPort("diagnostics")
    if config.path_following.enabled:
        ports["progress"] = traj.GetOutputPort("progress")
    handles = {
        "trajectory": traj,
        "sensors": sensors,
        "controller": ctl,
        "plant": plant,
        "gyro": gyro,
        "supervisor": supervisor,
        **plant_handles,
    }
    return handles, ports


def _rider(builder, config: RiderConfig, faults: Faults) -> tuple[dict, dict]:
    p = config.params
    traj = builder.AddNamedSystem("trajectory", TrajectorySource(config.trajectory()))
    plant = builder.AddNamedSystem("plant", BikebotRiderPlant(p, config.initial_state()))
    trunk = "eic" if config.trunk == "eic" else "measured"
    ctl = builder.AddNamedSystem(
        "rider_eic_controller", RiderEicController(p, config.gains, trunk, config.period)
    )
    builder.Connect(plant.GetOutputPort("state"), ctl.GetInputPort("state"))
    builder.Connect(traj.GetOutputPort("reference"), ctl.GetInputPort("reference"))
    builder.Connect(ctl.GetOutputPort("actuation"), plant.GetInputPort("actuation"))
    driver = None
    if config.trunk == "eic":
        zero = builder.AddNamedSystem("no_measured_torque", ConstantVectorSource(np.zeros(1)))
        builder.Connect(zero.get_output_port(), ctl.GetInputPort("trunk_torque"))
        tau_port = ctl.GetOutputPort("trunk_torque")
    else:
        series = TrunkTorqueSeries.load_csv(config.series_csv) if config.trunk == "replay" else None
        driver = builder.AddNamedSystem("trunk_driver", TrunkTorqueDriver(p, config.trunk_law(), series))
        builder.Connect(plant.GetOutputPort("state"), driver.GetInputPort("state"))
        tau_port = driver.GetOutputPort("trunk_torque")
        builder.Connect(tau_port, ctl.GetInputPort("trunk_torque"))
    builder.Connect(tau_port, plant.GetInputPort("trunk_torque"))
    ports = {
        "state": plant.GetOutputPort("state"),
        "reference": traj.GetOutputPort("reference"),
        "actuation": ctl.GetOutputPort("actuation"),
        "trunk_torque": tau_port,
        "diagnostics": ctl.GetOutputPort("diagnostics"),
    }
    return {"trajectory": traj, "controller": ctl, "plant": plant, "trunk_driver": driver}, ports


def _open_loop(builder, config: OpenLoopConfig, faults: Faults) -> tuple[dict, dict]:
    plant = builder.AddNamedSystem("plant", BikebotPlant(config.params, config.initial_state()))
    source = builder.AddNamedSystem("actuation", ConstantVectorSource(np.array(config.actuation, float)))
    builder.Connect(source.get_output_port(), plant.GetInputPort("actuation"))
    return {"plant": plant, "actuation": source}, {"state": plant.GetOutputPort("state")}


_BUILDERS = {
    SimulationConfig: _riderless,
    WhippleConfig: _riderless,
    RiderConfig: _rider,
    OpenLoopConfig: _open_loop,
}
#: Diagram names by config type.
DIAGRAM_NAMES = {
    SimulationConfig: "bikebot_closed_loop",
    WhippleConfig: "whipple_closed_loop",
    RiderConfig: "bikebot_rider_closed_loop",
    OpenLoopConfig: "bikebot_open_loop",
}


def build_diagram(config, faults: Faults | None = None):
    """The Diagram of ``config`` (SimulationConfig, RiderConfig or
    OpenLoopConfig) with loggers, its default context holding the initial
    state; ``faults`` (:class:`bikebot_drake.loop.faults.Faults`, riderless
    closed loops only) adds an actuation delay or a model mismatch.

    Returns:
        (diagram, handles): handles maps "plant", "trajectory",
        "controller", "gyro", "supervisor", "sensors" (those the scenario
        has) to the systems, and "loggers" to {signal group: VectorLogSink}.

    Raises:
        TypeError: ``config`` is not a scenario config.
    """
    kind = type(config)
    if kind not in _BUILDERS:
        names = ", ".join(k.__name__ for k in _BUILDERS)
        raise TypeError(f"build_diagram(config) needs one of {names}, got {kind.__name__}")
    faults = Faults() if faults is None else faults
    if faults != Faults() and kind is not SimulationConfig:
        raise TypeError(f"faults apply to the riderless closed loop (SimulationConfig), not {kind.__name__}")
    builder = DiagramBuilder()
    handles, ports = _BUILDERS[kind](builder, config, faults)
    handles["loggers"] = _log(builder, ports, config.log_period)
    diagram = builder.Build()
    diagram.set_name(DIAGRAM_NAMES[kind])
    return diagram, handles

"""WhippleServoLaw (controllers/steer_servo.py) against the formulas of its
module docstring, typed in here (issue 16: its mutants met only the
closed-loop servo runs and the compiled-against-generic comparison).

    tau_s = J_s (omega_b^2 (delta_c - delta) + 2 zeta omega_b (delta_c' - delta')),
    tau_r = m_d r_R (a_c + omega_v (v_c - v)),

each clipped at its limit, delta_c' the commanded rate stopped at
+-steer_max, the pivot rate passed through; the memory integrates (delta_c',
a_c, jerk). The compiled path is compiled afresh (the module's cache
emptied, python backend): a compilation made earlier in the process, as
mutmut's stats run makes before forking each mutant's run, would otherwise
stand in for the code under test.
"""

import math
import pickle

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd

from bikebot_drake.controllers import steer_servo as servo_module
from bikebot_drake.controllers.steer_servo import (
    SERVO_DIAGNOSTIC_NAMES,
    ServoConfig,
    WhippleServo,
    WhippleServoLaw,
    drive_torque,
    steer_servo_torque,
)
from bikebot_drake.params import BikebotParams
from bikebot_drake.plant.bikebot import STATE_NAMES as KIN_NAMES
from bikebot_drake.plant.whipple import STATE_NAMES, WhippleModel, bikebot

MODEL = WhippleModel(bikebot(BikebotParams()))
CFG = ServoConfig(bandwidth=17.0, damping=0.8, torque_max=9.0, drive_bandwidth=3.0, rear_torque_max=25.0)
D = {n: i for i, n in enumerate(SERVO_DIAGNOSTIC_NAMES)}


def _state(speed=2.0, steer=0.1, steer_rate=0.3, roll=0.05):
    x = MODEL.upright_state(speed, roll=roll, steer=steer)
    x[STATE_NAMES.index("steer_rate")] = steer_rate
    return x


def _by_hand(law, cfg, command, x, memory, steer_max):
    """(actuation, measured, diagnostics, memory rate) from the docstring."""
    delta_c, v_c, a_c = memory
    rate_c = command[1]
    if (delta_c >= steer_max and rate_c > 0) or (delta_c <= -steer_max and rate_c < 0):
        rate_c = 0.0
    delta, delta_dot = x[STATE_NAMES.index("steer")], x[STATE_NAMES.index("steer_rate")]
    w = cfg.bandwidth
    tau_s = law.steer_inertia * (w**2 * (delta_c - delta) + 2 * cfg.damping * w * (rate_c - delta_dot))
    speed = MODEL.derived(x)[0]
    tau_r = MODEL.drive_mass() * MODEL.params.rR * (a_c + cfg.drive_bandwidth * (v_c - speed))
    clip = lambda v, m: min(max(v, -m), m)  # noqa: E731
    actuation = [clip(tau_r, cfg.rear_torque_max), clip(tau_s, cfg.torque_max), command[2]]
    diag = [delta_c, delta_c - delta, tau_s, float(abs(tau_s) >= cfg.torque_max), v_c, tau_r]
    return actuation, MODEL.measured(x, a_c), diag, [rate_c, a_c, command[0]]


CASES = [
    # command (jerk, steer_rate, pivot_rate), memory (delta_c, v_c, a_c)
    ([0.4, 0.5, 1.5], [0.12, 2.2, 0.3]),  # inside every limit
    ([0.0, 2.0, -0.7], [0.6, 2.0, 0.0]),  # at the +stop, pushing out: rate cut
    ([0.0, -2.0, 0.0], [0.6, 2.0, 0.0]),  # at the +stop, pulling back: passes
    ([0.0, -2.0, 0.0], [-0.6, 2.0, 0.0]),  # at the -stop, pushing out
    ([0.0, 0.3, 0.0], [0.5, 4.0, 0.9]),  # both torques saturate
    ([0.0, -0.3, 0.0], [-0.5, 0.0, -0.9]),  # both saturate the other way
    ([0.0, 0.3, 0.7], [0.1, 2.0, 0.0]),  # on its command at its rate: tau_s = 0 exactly, all finite
]


@pytest.mark.parametrize("path", ["generic", "compiled"])
@pytest.mark.parametrize("command,memory", CASES)
def test_servo_law_is_the_docstrings_pd_and_drive_loops(command, memory, path, monkeypatch):
    monkeypatch.setenv("BIKEBOT_COMPILE", "python")
    monkeypatch.setattr(servo_module, "_COMPILED", {})
    law = WhippleServoLaw(MODEL, CFG, steer_max=0.6)
    x = _state()
    command, memory = np.array(command, float), np.array(memory, float)
    inputs = {"command": command, "state": x}
    if path == "generic":
        out, mem = law._call_generic(0.0, inputs, memory)
        rate = law._memory_rate_generic(0.0, inputs, memory, out)
    else:
        out, mem = law(0.0, inputs, memory)
        assert law._fast  # the compiled path ran
        rate = law.memory_rate(0.0, inputs, memory, out)
    actuation, measured, diag, want_rate = _by_hand(law, CFG, command, x, memory, 0.6)
    assert mem is memory  # continuous memory: the call leaves it to memory_rate
    np.testing.assert_allclose(out["actuation"], actuation, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(out["measured_state"], measured, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(out["diagnostics"], diag, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(rate, want_rate, rtol=1e-12, atol=1e-15)
    assert len(out["measured_state"]) == len(KIN_NAMES)


def test_the_cases_reach_both_limits_and_the_stop():
    law = WhippleServoLaw(MODEL, CFG, steer_max=0.6)
    x = _state()
    hits = [_by_hand(law, CFG, np.array(c, float), x, np.array(m, float), 0.6) for c, m in CASES]
    assert any(h[2][3] == 1.0 for h in hits) and any(h[2][3] == 0.0 for h in hits)
    assert any(abs(h[0][0]) == CFG.rear_torque_max for h in hits)
    assert any(h[3][0] == 0.0 for h in hits)
    assert any(h[2][2] == 0.0 for h in hits)  # tau_s exactly zero (0 / tau_s would be NaN)


def test_a_non_float_call_takes_the_generic_path_on_autodiff():
    law = WhippleServoLaw(MODEL, CFG, steer_max=0.6)
    x = _state()
    memory = np.array([0.12, 2.2, 0.3])
    ad_x = np.array([AutoDiffXd(v, np.ones(1)) for v in x], dtype=object)
    inputs = {"command": np.array([0.4, 0.5, 1.5]), "state": ad_x}
    out, _ = law(0.0, inputs, memory)
    want, _ = law._call_generic(0.0, {"command": inputs["command"], "state": x}, memory)
    got = [v.value() for v in out["actuation"]]
    np.testing.assert_allclose(got, want["actuation"], rtol=1e-12)
    rate = law.memory_rate(0.0, inputs, memory, out)
    np.testing.assert_allclose([float(getattr(v, "value", lambda: v)()) for v in rate], [0.5, 0.3, 0.4])


def test_servo_helpers_are_the_pd_and_drive_formulas():
    assert steer_servo_torque(2.0, 10.0, 0.5, 0.3, 1.0, 0.1, 0.4) == pytest.approx(
        2.0 * (100.0 * 0.2 + 2 * 0.5 * 10.0 * 0.6)
    )
    assert drive_torque(50.0, 0.3, 4.0, 0.5, 3.0, 2.5) == pytest.approx(50.0 * 0.3 * (0.5 + 4.0 * 0.5))


def test_defaults_memory_and_pickling(monkeypatch):
    monkeypatch.setenv("BIKEBOT_COMPILE", "python")
    law = WhippleServoLaw(MODEL)
    assert law.servo == ServoConfig() and law.steer_max == pytest.approx(math.radians(40.0))
    m0 = law.initial_memory()
    np.testing.assert_array_equal(m0, np.zeros(3))
    m0[0] = 5.0
    np.testing.assert_array_equal(law.initial_memory(), np.zeros(3))  # a copy
    law = WhippleServoLaw(MODEL, initial_memory=[[0.1], [2.0], [0.5]])
    np.testing.assert_array_equal(law.initial_memory(), [0.1, 2.0, 0.5])
    assert law.drive_mass == MODEL.drive_mass()
    law(0.0, {"command": np.zeros(3), "state": _state()}, np.zeros(3))
    state = law.__getstate__()
    assert state["_fast"] is None and state["servo"] is law.servo
    copy = pickle.loads(pickle.dumps(law))
    assert copy._fast is None and copy.steer_max == law.steer_max


def test_drake_system_has_the_laws_ports_and_starts_from_its_memory():
    system = WhippleServo(MODEL, CFG, 0.6, [0.2, 1.5, 0.1])
    names = [system.get_input_port(i).get_name() for i in range(system.num_input_ports())]
    assert names == ["command", "state"]
    outs = [system.get_output_port(i).get_name() for i in range(system.num_output_ports())]
    assert outs == ["actuation", "measured_state", "diagnostics"]
    context = system.CreateDefaultContext()
    np.testing.assert_array_equal(context.get_continuous_state_vector().CopyToVector(), [0.2, 1.5, 0.1])


@pytest.mark.parametrize(
    "kwargs,error,match",
    [
        ({"model": "bike"}, TypeError, r"^WhippleServo\(model\) needs a WhippleModel, got str$"),
        ({"servo": {"bandwidth": 1.0}}, TypeError, r"^WhippleServo\(servo\) needs a ServoConfig, got dict$"),
        ({"steer_max": 0.0}, ValueError, r"^WhippleServo\.steer_max must lie in \(0, pi/2\) rad, got 0\.0$"),
        ({"steer_max": math.pi / 2}, ValueError, r"steer_max must lie in \(0, pi/2\) rad"),
        ({"steer_max": math.nan}, ValueError, r"steer_max must lie in \(0, pi/2\) rad, got nan"),
        (
            {"initial_memory": [0.0, 1.0]},
            ValueError,
            r"^WhippleServo\.initial_memory must be 3 finite numbers",
        ),
        ({"initial_memory": [0.0, 1.0, math.inf]}, ValueError, r"initial_memory must be 3 finite numbers"),
    ],
)
def test_bad_arguments_name_the_option_and_value(kwargs, error, match):
    args = {"model": MODEL, "servo": None, "steer_max": None, "initial_memory": None} | kwargs
    with pytest.raises(error, match=match):
        WhippleServoLaw(**args)


def test_steer_max_just_inside_its_range_is_accepted():
    assert WhippleServoLaw(MODEL, steer_max=1e-3).steer_max == 1e-3
    assert WhippleServoLaw(MODEL, steer_max=1.57).steer_max == 1.57


@pytest.mark.parametrize(
    "field", ["bandwidth", "damping", "torque_max", "drive_bandwidth", "rear_torque_max"]
)
def test_each_servo_setting_must_be_positive(field):
    with pytest.raises(ValueError, match=rf"^ServoConfig\.{field} must be a finite number > 0, got -1\.0$"):
        ServoConfig(**{field: -1.0})


def test_on_floats_both_calls_run_compiled_and_off_both_run_generic(monkeypatch):
    """The float path is the compiled one (its reason to exist); with
    BIKEBOT_COMPILE=off the same numbers come from the generic methods."""
    command, memory = np.array([0.4, 0.5, 1.5]), np.array([0.12, 2.2, 0.3])
    inputs = {"command": command, "state": _state()}
    monkeypatch.setenv("BIKEBOT_COMPILE", "off")
    law = WhippleServoLaw(MODEL, CFG, steer_max=0.6)
    slow, _ = law(0.0, inputs, memory)
    slow_rate = law.memory_rate(0.0, inputs, memory, slow)
    assert law._fast is False
    monkeypatch.setenv("BIKEBOT_COMPILE", "python")
    monkeypatch.setattr(servo_module, "_COMPILED", {})
    law = WhippleServoLaw(MODEL, CFG, steer_max=0.6)

    def refuse(*args):
        raise AssertionError("the generic path ran on floats")

    monkeypatch.setattr(law, "_call_generic", refuse)
    monkeypatch.setattr(law, "_memory_rate_generic", refuse)
    fast, _ = law(0.0, inputs, memory)
    fast_rate = law.memory_rate(0.0, inputs, memory, fast)
    for name in slow:
        np.testing.assert_allclose(fast[name], slow[name], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(fast_rate, slow_rate, rtol=1e-12, atol=1e-15)


def test_drake_system_passes_its_settings_to_the_law():
    system = WhippleServo(MODEL, CFG, 0.6)
    assert system.law.servo is CFG and system.law.steer_max == 0.6 and system.period is None

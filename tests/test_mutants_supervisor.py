"""The switching rule of Sec. 3.4 (controllers/supervisor.py) case by case
against its specification, without a simulation: the closed-loop tests of
test_gyro_controller.py take minutes per mutant, so mutation testing of the
supervisor selects these (docs/testing.md, scores)."""

import math

import numpy as np
import pytest

from bikebot_drake.controllers.supervisor import (
    MODE_NAMES,
    MOVING,
    STATIONARY,
    TRANSITION,
    SupervisorLaw,
    SwitchConfig,
    next_mode,
)
from bikebot_drake.plant.bikebot import STATE_NAMES

# band = 0: the thresholds themselves; the band's shift of them is tabled below.
CFG = SwitchConfig(v1=1.2, v2=1.9, transition=2.5, band=0.0)
BANDED = SwitchConfig(v1=1.2, v2=1.9, transition=2.5, band=0.05)


@pytest.mark.parametrize(
    "mode, speed, t_in, armed, expected",
    [
        # stationary: starts strictly above v1*, armed only if already above v2*
        (STATIONARY, 1.2, 0.0, False, (STATIONARY, False)),
        (STATIONARY, 1.21, 0.0, False, (MOVING, False)),
        (STATIONARY, 1.9, 0.0, False, (MOVING, False)),
        (STATIONARY, 2.0, 0.0, False, (MOVING, True)),
        (STATIONARY, 0.5, 0.0, True, (STATIONARY, False)),  # arming does not survive standstill
        # moving, not armed: stays between v1* and v2*, arms above v2*
        (MOVING, 1.5, 0.0, False, (MOVING, False)),
        (MOVING, 1.2, 0.0, False, (MOVING, False)),  # v1* itself is not below v1*
        (MOVING, 1.9, 0.0, False, (MOVING, False)),
        (MOVING, 1.95, 0.0, False, (MOVING, True)),
        (MOVING, 1.19, 0.0, False, (TRANSITION, False)),  # below v1*: back, armed or not
        # moving, armed: back below v2*, and the arming is spent
        (MOVING, 1.89, 0.0, True, (TRANSITION, False)),
        (MOVING, 1.9, 0.0, True, (MOVING, True)),
        (MOVING, 2.5, 0.0, True, (MOVING, True)),
        (MOVING, 1.0, 0.0, True, (TRANSITION, False)),
        # transition: stationary after the configured time, moving again above both
        (TRANSITION, 1.0, 2.49, False, (TRANSITION, False)),
        (TRANSITION, 1.0, 2.5, False, (STATIONARY, False)),
        (TRANSITION, 1.0, 3.0, True, (STATIONARY, False)),
        (TRANSITION, 1.9, 0.1, False, (TRANSITION, False)),
        (TRANSITION, 1.91, 0.1, False, (MOVING, True)),
        (TRANSITION, 1.91, 9.0, False, (MOVING, True)),  # resuming wins over the timer
    ],
)
def test_next_mode_follows_the_specification(mode, speed, t_in, armed, expected):
    new, new_armed = next_mode(mode, speed, t_in, armed, CFG)
    assert (int(new), bool(new_armed)) == expected


@pytest.mark.parametrize(
    "mode, speed, t_in, armed, expected",
    [
        # arming and resuming need v2* + band; the start stays at v1*
        (STATIONARY, 1.21, 0.0, False, (MOVING, False)),
        (STATIONARY, 1.95, 0.0, False, (MOVING, False)),
        (STATIONARY, 1.96, 0.0, False, (MOVING, True)),
        (MOVING, 1.95, 0.0, False, (MOVING, False)),
        (MOVING, 1.96, 0.0, False, (MOVING, True)),
        (TRANSITION, 1.95, 0.1, False, (TRANSITION, False)),
        (TRANSITION, 1.96, 0.1, False, (MOVING, True)),
        # the armed switch-back stays at v2*; the unarmed fallback moves to v1* - band
        (MOVING, 1.89, 0.0, True, (TRANSITION, False)),
        (MOVING, 1.9, 0.0, True, (MOVING, True)),
        (MOVING, 1.16, 0.0, False, (MOVING, False)),
        (MOVING, 1.14, 0.0, False, (TRANSITION, False)),
    ],
)
def test_the_band_shifts_arming_resume_and_the_fallback_only(mode, speed, t_in, armed, expected):
    new, new_armed = next_mode(mode, speed, t_in, armed, BANDED)
    assert (int(new), bool(new_armed)) == expected


def test_resume_takes_the_larger_threshold_when_v1_is_above_v2():
    cfg = SwitchConfig(v1=2.0, v2=1.5, transition=1.0, band=0.0)
    assert int(next_mode(TRANSITION, 1.8, 0.0, False, cfg)[0]) == TRANSITION
    assert int(next_mode(TRANSITION, 2.01, 0.0, False, cfg)[0]) == MOVING


def test_next_mode_is_elementwise_over_a_batch():
    cases = [(STATIONARY, 1.5, 0.0, False), (MOVING, 1.8, 0.0, True), (TRANSITION, 0.5, 2.6, False)]
    mode, speed, t_in, armed = (np.array(c) for c in zip(*cases, strict=True))
    new, new_armed = next_mode(mode, speed, t_in, armed, CFG)
    one = [next_mode(*c, CFG) for c in cases]
    np.testing.assert_array_equal(new, [int(m) for m, _ in one])
    np.testing.assert_array_equal(new_armed, [bool(a) for _, a in one])
    np.testing.assert_array_equal(new, [MOVING, TRANSITION, STATIONARY])


def _state(speed):
    x = np.zeros(len(STATE_NAMES))
    x[STATE_NAMES.index("speed")] = speed
    return x


def test_the_law_stamps_the_time_of_each_switch_and_keeps_it_otherwise():
    law = SupervisorLaw(CFG)
    memory = law.initial_memory()
    np.testing.assert_array_equal(memory, [STATIONARY, 0.0, 0.0])
    trace = []
    for t, v in ((0.5, 1.0), (1.0, 1.5), (1.5, 2.0), (2.0, 2.0), (3.0, 1.5), (4.0, 1.0), (6.0, 1.0)):
        out, memory = law(t, {"state": _state(v)}, memory)
        np.testing.assert_array_equal(out["mode"], memory)  # the output is the new memory
        trace.append(tuple(float(m) for m in memory))
    assert trace == [
        (STATIONARY, 0.0, 0.0),
        (MOVING, 1.0, 0.0),  # switched at t = 1
        (MOVING, 1.0, 1.0),  # armed above v2*, since kept
        (MOVING, 1.0, 1.0),
        (TRANSITION, 3.0, 0.0),  # back below v2*
        (TRANSITION, 3.0, 0.0),  # 1 s into the 2.5 s transition
        (STATIONARY, 6.0, 0.0),  # 3 s >= 2.5 s
    ]


def test_the_law_starts_in_its_initial_mode_and_rejects_an_unknown_one():
    for mode in MODE_NAMES:
        assert SupervisorLaw(CFG, initial_mode=mode).initial_memory()[0] == mode
    with pytest.raises(ValueError, match=r"SwitchSupervisor\.initial_mode must be one of \[0, 1, 2\], got 3"):
        SupervisorLaw(CFG, initial_mode=3)


def test_default_config_is_the_papers():
    cfg = SupervisorLaw().config
    assert (cfg.v1, cfg.v2, cfg.transition) == (1.2, 1.9, 5.0)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(v1=0.0), r"SwitchConfig\.v1 must be a finite number > 0 m/s, got 0\.0"),
        (dict(v2=-1.0), r"SwitchConfig\.v2 must be a finite number > 0 m/s, got -1\.0"),
        (dict(v1=math.inf), r"SwitchConfig\.v1 must be a finite number > 0 m/s"),
        (dict(v2="1.9"), r"SwitchConfig\.v2 must be a finite number > 0 m/s"),
        (dict(transition=-0.1), r"SwitchConfig\.transition must be a finite number >= 0 s, got -0\.1"),
        (dict(transition=math.nan), r"SwitchConfig\.transition must be a finite number >= 0 s"),
        (dict(transition="5"), r"SwitchConfig\.transition must be a finite number >= 0 s"),
    ],
)
def test_bad_switch_config_raises(kwargs, match):
    with pytest.raises(ValueError, match=match):
        SwitchConfig(**kwargs)


def test_a_zero_transition_is_allowed_and_ends_at_once():
    cfg = SwitchConfig(transition=0.0)
    assert int(next_mode(TRANSITION, 1.0, 0.0, False, cfg)[0]) == STATIONARY


def _switch_time(supervisor, t_cross=0.105):
    """Run the supervisor on a speed ramp through v1* = 1.2 m/s at t_cross; the mode's 'since'."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import TrajectorySource
    from pydrake.trajectories import PiecewisePolynomial

    i = STATE_NAMES.index("speed")
    x0, x1 = np.zeros((len(STATE_NAMES), 1)), np.zeros((len(STATE_NAMES), 1))
    x0[i], x1[i] = 1.2 - t_cross, 1.2 + (1.0 - t_cross)  # 1 m/s^2 through v1* at t_cross
    b = DiagramBuilder()
    src = b.AddSystem(TrajectorySource(PiecewisePolynomial.FirstOrderHold([0.0, 1.0], np.hstack([x0, x1]))))
    sup = b.AddSystem(supervisor)
    b.Connect(src.get_output_port(), sup.get_input_port())
    sim = Simulator(b.Build())
    sim.AdvanceTo(0.3)
    mode = sup.get_output_port().Eval(sup.GetMyContextFromRoot(sim.get_context()))
    assert int(mode[0]) == MOVING
    return float(mode[1])


def test_the_drake_supervisor_switches_at_its_first_sample_past_v1():
    from bikebot_drake.controllers.supervisor import SwitchSupervisor

    assert _switch_time(SwitchSupervisor(CFG)) == pytest.approx(0.11)  # default period 0.01 s
    assert _switch_time(SwitchSupervisor(CFG, period=0.04)) == pytest.approx(0.12)
    s = SwitchSupervisor(CFG)
    assert (s.get_input_port().get_name(), s.get_output_port().get_name()) == ("state", "mode")
    for bad in (None, 0.0, -0.01):
        with pytest.raises(ValueError, match=r"SwitchSupervisor\.period must be > 0 s, got"):
            SwitchSupervisor(CFG, period=bad)


def test_speeds_below_1_m_s_are_valid_thresholds():
    cfg = SwitchConfig(v1=0.5, v2=0.8)
    assert int(next_mode(STATIONARY, 0.6, 0.0, False, cfg)[0]) == MOVING


def test_at_standstill_the_memory_stays_finite():
    law = SupervisorLaw(CFG)
    memory = law.initial_memory()
    for t in (0.01, 0.02):
        _, memory = law(t, {"state": _state(0.0)}, memory)
    assert np.all(np.isfinite(memory)) and tuple(memory) == (STATIONARY, 0.0, 0.0)


def test_the_drake_supervisor_uses_its_config_and_initial_mode():
    from bikebot_drake.controllers.supervisor import SwitchSupervisor

    # v1* = 1.0 m/s: the ramp (1 m/s^2, 1.2 m/s at 0.105 s) is past it before the first sample
    assert _switch_time(SwitchSupervisor(SwitchConfig(v1=1.0, v2=1.9, transition=2.5))) == pytest.approx(0.0)
    # started moving at 0.5 m/s (below v1*): the first sample sends it to the transition
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    for initial, expected in ((MOVING, TRANSITION), (STATIONARY, STATIONARY)):
        b = DiagramBuilder()
        src = b.AddSystem(ConstantVectorSource(_state(0.5)))
        sup = b.AddSystem(SwitchSupervisor(CFG, initial_mode=initial))
        b.Connect(src.get_output_port(), sup.get_input_port())
        sim = Simulator(b.Build())
        sim.AdvanceTo(0.005)
        assert sup.get_output_port().Eval(sup.GetMyContextFromRoot(sim.get_context()))[0] == expected


def test_switch_config_takes_both_transition_steerings_and_refuses_others_by_name():
    assert SwitchConfig(transition_steer="return").transition_steer == "return"
    assert SwitchConfig(transition_steer="ramp").transition_steer == "ramp"
    with pytest.raises(
        ValueError, match=r"^SwitchConfig\.transition_steer must be 'return' or 'ramp', got 'RETURN'$"
    ):
        SwitchConfig(transition_steer="RETURN")


@pytest.mark.parametrize("band", [-0.01, math.nan, math.inf, "0.05", None])
def test_switch_config_refuses_a_band_that_is_not_a_finite_speed_above_zero(band):
    with pytest.raises(
        ValueError, match=rf"^SwitchConfig\.band must be a finite number >= 0 m/s, got {band!r}$"
    ):
        SwitchConfig(band=band)


def test_switch_config_takes_a_zero_band():
    assert SwitchConfig(band=0).band == 0


def test_a_batch_at_standstill_keeps_finite_memory_through_the_generic_path():
    """Batches take the generic path of SupervisorLaw.__call__ (floats run
    compiled): at standstill the mode and the time of the last switch stay
    what they were, finite, in every column."""
    law = SupervisorLaw(SwitchConfig(), STATIONARY)
    out, memory = law(1.0, {"state": np.zeros((len(STATE_NAMES), 3))}, np.zeros((3, 3)))
    np.testing.assert_array_equal(memory, np.zeros((3, 3)))
    np.testing.assert_array_equal(out["mode"], memory)

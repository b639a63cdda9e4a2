"""IntegratorConfig (loop/integrator.py) against its docstring and Drake:
every scheme read back from the Simulator it configures, the step taken
from the config, the period or 0.1 s, fixed steps equal to the Runge-Kutta
update typed in, and each bad value named in one error (docs/testing.md,
scores)."""

import math

import pytest
from pydrake.systems.analysis import ApplySimulatorConfig, ExtractSimulatorConfig, Simulator
from pydrake.systems.framework import LeafSystem

from bikebot_drake.loop.integrator import SCHEMES, IntegratorConfig


class _Decay(LeafSystem):
    """x' = -x, x(0) = 1: the exact solution is exp(-t)."""

    def __init__(self):
        super().__init__()
        self.DeclareContinuousState(1)

    def DoCalcTimeDerivatives(self, context, derivatives):
        x = context.get_continuous_state_vector().GetAtIndex(0)
        derivatives.get_mutable_vector().SetFromVector([-x])


def _simulator(cfg: IntegratorConfig, period=None) -> Simulator:
    sim = Simulator(_Decay())
    sim.get_mutable_context().SetContinuousState([1.0])
    ApplySimulatorConfig(cfg.simulator_config(period), sim)
    return sim


@pytest.mark.parametrize("scheme", SCHEMES)
def test_every_scheme_reaches_the_simulator_as_configured(scheme, recwarn):
    cfg = IntegratorConfig(scheme=scheme, accuracy=1e-4, max_step_size=0.03)
    back = ExtractSimulatorConfig(_simulator(cfg, period=0.01))
    # error control asked of a fixed-step scheme is said in one warning
    warned = [str(w.message) for w in recwarn if "no error estimate" in str(w.message)]
    assert len(warned) == (1 if scheme == "runge_kutta2" else 0)
    assert back.integration_scheme == scheme
    assert back.max_step_size == 0.03  # the explicit step wins over the period
    assert back.target_realtime_rate == 0.0  # as fast as possible
    assert back.publish_every_time_step is False
    assert cfg.simulator_config(0.01).use_error_control is True
    if scheme == "runge_kutta2":  # Drake's RK2 has no error estimate: fixed steps
        assert back.use_error_control is False
    else:
        assert back.use_error_control is True
        assert back.accuracy == 1e-4


def test_the_defaults_are_error_controlled_runge_kutta3():
    back = ExtractSimulatorConfig(_simulator(IntegratorConfig()))
    assert back.integration_scheme == "runge_kutta3"
    assert back.use_error_control is True
    assert 0 < back.accuracy < 1


def test_the_step_is_the_period_or_a_tenth_of_a_second():
    assert IntegratorConfig().simulator_config(0.02).max_step_size == 0.02
    assert IntegratorConfig().simulator_config(None).max_step_size == 0.1
    assert IntegratorConfig().simulator_config().max_step_size == 0.1
    assert IntegratorConfig(max_step_size=0.5).simulator_config(0.02).max_step_size == 0.5
    assert IntegratorConfig(max_step_size=1).simulator_config().max_step_size == 1


def test_fixed_steps_are_the_runge_kutta3_update():
    """Without error control, ten steps of h = 0.1 on x' = -x multiply x by
    RK3's stability polynomial 1 - h + h^2/2 - h^3/6 each step."""
    h = 0.1
    cfg = IntegratorConfig(use_error_control=False, max_step_size=h)
    sim = _simulator(cfg)
    assert sim.get_integrator().get_fixed_step_mode()
    sim.AdvanceTo(1.0)
    x = sim.get_context().get_continuous_state_vector().GetAtIndex(0)
    assert x == pytest.approx((1 - h + h**2 / 2 - h**3 / 6) ** 10, rel=1e-12)
    assert abs(x - math.exp(-1)) > 1e-6  # distinguishable from the exact solution


def test_error_control_reaches_the_accuracy():
    sim = _simulator(IntegratorConfig(accuracy=1e-9, max_step_size=0.5))
    assert not sim.get_integrator().get_fixed_step_mode()
    sim.AdvanceTo(1.0)
    x = sim.get_context().get_continuous_state_vector().GetAtIndex(0)
    assert x == pytest.approx(math.exp(-1), abs=1e-7)
    fixed = _simulator(IntegratorConfig(use_error_control=False, max_step_size=0.5))
    fixed.AdvanceTo(1.0)
    y = fixed.get_context().get_continuous_state_vector().GetAtIndex(0)
    assert abs(y - math.exp(-1)) > 1e-4  # the same step without control is coarser


def test_good_edge_values_are_accepted():
    for a in (1e-12, 0.5, 0.999):
        assert IntegratorConfig(accuracy=a).accuracy == a
    for h in (1e-6, 0.5, 1, 2.0):
        assert IntegratorConfig(max_step_size=h).max_step_size == h
    assert IntegratorConfig(max_step_size=None).max_step_size is None


@pytest.mark.parametrize(
    "kwargs, option",
    [
        ({"scheme": "euler"}, "scheme"),
        ({"scheme": "RUNGE_KUTTA3"}, "scheme"),
        ({"accuracy": 0}, "accuracy"),
        ({"accuracy": 0.0}, "accuracy"),
        ({"accuracy": -1e-6}, "accuracy"),
        ({"accuracy": 1}, "accuracy"),
        ({"accuracy": 1.0}, "accuracy"),
        ({"accuracy": 1.5}, "accuracy"),
        ({"accuracy": math.nan}, "accuracy"),
        ({"accuracy": math.inf}, "accuracy"),
        ({"accuracy": "1e-3"}, "accuracy"),
        ({"accuracy": None}, "accuracy"),
        ({"max_step_size": 0}, "max_step_size"),
        ({"max_step_size": 0.0}, "max_step_size"),
        ({"max_step_size": -0.1}, "max_step_size"),
        ({"max_step_size": math.nan}, "max_step_size"),
        ({"max_step_size": math.inf}, "max_step_size"),
        ({"max_step_size": "0.1"}, "max_step_size"),
    ],
)
def test_bad_values_are_named_in_one_error(kwargs, option):
    with pytest.raises(ValueError) as info:
        IntegratorConfig(**kwargs)
    msg = str(info.value)
    assert "\n" not in msg
    assert msg.startswith(f"IntegratorConfig.{option} must be ")
    assert msg.endswith(f"got {next(iter(kwargs.values()))!r}")
    if option == "scheme":
        assert all(s in msg for s in SCHEMES)
    elif option == "accuracy":
        assert "(0, 1)" in msg
    else:
        assert "None or > 0 s" in msg

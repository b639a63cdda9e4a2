"""IntegratorConfig: every bad setting is refused with the field and the
value named, and the SimulatorConfig it gives takes the step the docstring
promises (the one set, else the controller period, else 0.1 s)."""

import contextlib
import math

import pytest

from bikebot_drake.loop.integrator import SCHEMES, IntegratorConfig


@pytest.mark.parametrize(
    "field, value",
    [
        ("scheme", "euler"),
        ("scheme", "RUNGE_KUTTA3"),
        ("accuracy", 0.0),
        ("accuracy", 1.0),
        ("accuracy", -1e-6),
        ("accuracy", math.nan),
        ("accuracy", "1e-6"),
        ("max_step_size", 0.0),
        ("max_step_size", -0.01),
        ("max_step_size", math.inf),
        ("max_step_size", "0.01"),
    ],
)
def test_a_bad_setting_names_the_field_and_the_value(field, value):
    with pytest.raises(ValueError) as exc:
        IntegratorConfig(**{field: value})
    message = str(exc.value)
    assert f"IntegratorConfig.{field}" in message and repr(value) in message
    assert "\n" not in message


@pytest.mark.parametrize("scheme", SCHEMES)
def test_every_listed_scheme_is_one_drake_knows(scheme):
    from pydrake.systems.analysis import GetIntegrationSchemes

    assert scheme in GetIntegrationSchemes()
    fixed_step = scheme == "runge_kutta2"  # the default error control cannot be honoured: one warning
    with pytest.warns(UserWarning, match="no error estimate") if fixed_step else contextlib.nullcontext():
        assert IntegratorConfig(scheme=scheme).simulator_config().integration_scheme == scheme


def test_the_step_is_the_one_set_else_the_period_else_a_tenth_of_a_second():
    assert IntegratorConfig().simulator_config(0.01).max_step_size == 0.01
    assert IntegratorConfig().simulator_config(None).max_step_size == 0.1
    assert IntegratorConfig(max_step_size=0.002).simulator_config(0.01).max_step_size == 0.002


def test_the_other_settings_reach_drake_and_the_run_is_not_paced():
    sc = IntegratorConfig(scheme="radau3", accuracy=1e-8, use_error_control=False).simulator_config(0.01)
    assert (sc.integration_scheme, sc.accuracy, sc.use_error_control) == ("radau3", 1e-8, False)
    assert sc.target_realtime_rate == 0.0 and sc.publish_every_time_step is False

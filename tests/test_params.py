"""BikebotParams: Table 1 defaults, validation naming the field, JSON records."""

import dataclasses
import json
import math

import pytest

from bikebot_drake.params import BikebotParams, describe, units


def test_defaults_are_table_1_in_si_units():
    p = BikebotParams()
    # Table 1 and Sec. 4.1, converted: eps 20 deg, omega_s 1500 rpm.
    assert math.isclose(math.degrees(p.eps), 20.0)
    assert math.isclose(p.omega_s * 60 / (2 * math.pi), 1500.0)
    assert (p.m_b, p.m_h, p.J_b, p.I_z) == (51.0, 35.0, 2.5, 0.036)
    assert (p.h_h, p.h_b, p.l_b, p.h_s, p.l_s, p.l, p.l_t) == (0.30, 0.64, 0.27, 0.85, 0.32, 1.1, 0.06)
    assert (p.phi_w_max, p.u_w_max, p.gamma_w_max, p.eps_d) == (math.pi / 2, 6.0, 6.0, 2.0)


def test_every_field_has_a_unit_and_a_description():
    names = {f.name for f in dataclasses.fields(BikebotParams)}
    assert set(units()) == names
    assert all(unit and doc for _, unit, doc, _ in describe())


POSITIVE = [
    "m_b",
    "J_b",
    "h_b",
    "l_b",
    "l",
    "g",
    "h_h",
    "h_s",
    "l_s",
    "u_w_max",
    "gamma_w_max",
    "steer_rate_max",
    "v_max",
]
NONNEGATIVE = ["m_h", "I_z", "omega_s", "l_t", "eps_d"]


@pytest.mark.parametrize("name", POSITIVE)
@pytest.mark.parametrize("value", [0.0, -1.0])
def test_non_positive_values_raise_naming_the_field(name, value):
    with pytest.raises(ValueError, match=rf"BikebotParams\.{name} must be > 0, got {value!r}"):
        BikebotParams(**{name: value})


@pytest.mark.parametrize("name", NONNEGATIVE)
def test_negative_values_raise_and_zero_is_a_physical_limit(name):
    with pytest.raises(ValueError, match=rf"BikebotParams\.{name} must be >= 0"):
        BikebotParams(**{name: -0.1})
    assert getattr(BikebotParams(**{name: 0.0}), name) == 0.0


@pytest.mark.parametrize("name", POSITIVE + NONNEGATIVE + ["eps", "phi_w_max", "steer_max", "roll_fall"])
@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_non_finite_values_raise(name, value):
    with pytest.raises(ValueError, match=rf"BikebotParams\.{name} must be finite"):
        BikebotParams(**{name: value})


@pytest.mark.parametrize("deg", [90.0, -90.0, 120.0])
def test_caster_angle_outside_open_interval_raises(deg):
    with pytest.raises(ValueError, match=r"BikebotParams\.eps must lie in \(-pi/2, pi/2\)"):
        BikebotParams(eps=math.radians(deg))
    assert BikebotParams(eps=math.radians(-89.0)).eps < 0


@pytest.mark.parametrize("name", ["phi_w_max", "steer_max", "roll_fall"])
def test_angle_limits_must_be_positive(name):
    with pytest.raises(ValueError, match=rf"BikebotParams\.{name} must lie in"):
        BikebotParams(**{name: 0.0})


def test_non_numbers_raise():
    with pytest.raises(ValueError, match=r"BikebotParams\.m_b must be a real number, got '51'"):
        BikebotParams(m_b="51")
    with pytest.raises(ValueError, match=r"BikebotParams\.I_z must be a real number"):
        BikebotParams(I_z=True)


def test_replace_validates_and_rejects_unknown_names():
    p = BikebotParams().replace(omega_s=300.0)
    assert p.omega_s == 300.0 and p.m_b == 51.0
    with pytest.raises(ValueError, match="BikebotParams has no field 'omega'"):
        BikebotParams().replace(omega=1.0)
    with pytest.raises(ValueError, match=r"BikebotParams\.I_z must be >= 0"):
        BikebotParams().replace(I_z=-1.0)


def test_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        BikebotParams().m_b = 1.0


def test_json_round_trip_and_file(tmp_path):
    p = BikebotParams(omega_s=300.0, u_w_max=4.0)
    data = json.loads(p.to_json())
    assert data["units"]["omega_s"] == "rad/s"
    assert BikebotParams.from_json(p.to_json()) == p
    path = tmp_path / "p.json"
    p.save(path)
    assert BikebotParams.load(path) == p
    assert BikebotParams.from_json('{"m_b": 40}').m_b == 40.0  # bare object, defaults kept
    with pytest.raises(ValueError, match="no field 'mass'"):
        BikebotParams.from_json('{"values": {"mass": 40}}')
    with pytest.raises(ValueError, match=r"BikebotParams\.m_b must be > 0, got -40"):
        BikebotParams.from_json('{"m_b": -40}')
    with pytest.raises(ValueError, match="must be an object"):
        BikebotParams.from_json("[1, 2]")

"""plant/model.py's interface and Drake shell against their documentation
(issue 16: its mutants met only the plants' own tests).

The compiled dynamics are checked after emptying the module's cache
(``model._COMPILED``): a compilation made earlier in the same process (by
another test, or by mutmut's stats run, which forks every mutant's run from
a process that has compiled already) would otherwise answer in place of the
code under test. The python backend keeps that compilation to well under a
second.
"""

import math

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd

from bikebot_drake.params import BikebotParams
from bikebot_drake.plant import equations as eq
from bikebot_drake.plant import model as model_module
from bikebot_drake.plant.bikebot import (
    BikebotPlant,
    BikebotPlant_,
    DisturbedBikebotPlant,
    DisturbedRiderlessModel,
    RiderlessModel,
)
from bikebot_drake.plant.model import Model, NonFiniteError, PlantSystem, model_system

P = BikebotParams()


def _samples(n, seed=16):
    rng = np.random.default_rng(seed)
    x = rng.uniform(-0.5, 0.5, (9, n))
    x[3] += 2.0
    return x, rng.uniform(-1.0, 1.0, (3, n))


@pytest.fixture
def fresh_python_compile(monkeypatch):
    monkeypatch.setenv("BIKEBOT_COMPILE", "python")
    monkeypatch.setattr(model_module, "_COMPILED", {})


def test_compiled_dynamics_compiled_afresh_agree_with_the_equations(fresh_python_compile):
    params = P.replace(m_b=47.0, omega_s=0.5 * P.omega_s)  # parameters as arguments
    x, u = _samples(8)
    fn, values = RiderlessModel(params).compiled_dynamics()
    out = np.empty(9)
    for j in range(x.shape[1]):
        assert fn(x[:, j], u[:, j], values, out) == 1.0
        np.testing.assert_allclose(out, eq.plant_dynamics(params, x[:, j], u[:, j]), rtol=1e-12, atol=1e-12)
    # the same compiled function serves another parameter set of the class
    fn2, values2 = RiderlessModel(P).compiled_dynamics()
    assert fn2 is fn
    fn2(x[:, 0], u[:, 0], values2, out)
    np.testing.assert_allclose(out, eq.plant_dynamics(P, x[:, 0], u[:, 0]), rtol=1e-12, atol=1e-12)
    # a non-finite state or input reports 0.0
    bad = x[:, 0].copy()
    bad[7] = math.nan
    assert fn(bad, u[:, 0], values, out) == 0.0
    assert fn(x[:, 0], np.array([0.0, math.inf, 0.0]), values, out) == 0.0


def test_compiled_disturbed_dynamics_take_both_inputs_in_order(fresh_python_compile):
    x, u = _samples(4, seed=3)
    d = np.array([[5.0, -2.0, 0.0, 1.0], [P.omega_s, 0.4 * P.omega_s, 0.0, 2 * P.omega_s]])
    fn, values = DisturbedRiderlessModel(P).compiled_dynamics()
    out = np.empty(9)
    for j in range(4):
        assert fn(x[:, j], u[:, j], d[:, j], values, out) == 1.0
        np.testing.assert_allclose(out, eq.plant_dynamics(P, x[:, j], u[:, j], d[:, j]), rtol=1e-12)
    bad = d[:, 0].copy()
    bad[1] = math.nan
    assert fn(x[:, 0], u[:, 0], bad, values, out) == 0.0


def test_compiled_dynamics_is_none_when_off_or_not_compiling(monkeypatch):
    monkeypatch.setenv("BIKEBOT_COMPILE", "off")
    assert RiderlessModel(P).compiled_dynamics() is None
    monkeypatch.setenv("BIKEBOT_COMPILE", "python")

    class Plain(RiderlessModel):
        compiles = False

    assert Plain(P).compiled_dynamics() is None


def test_model_takes_default_params_and_rejects_others():
    assert RiderlessModel().params == BikebotParams()
    assert RiderlessModel(P.replace(m_b=40.0)).params.m_b == 40.0
    with pytest.raises(TypeError, match=r"^BikebotPlant\(params\) needs a BikebotParams, got dict$"):
        RiderlessModel({"m_b": 40.0})

    class Checked(RiderlessModel):
        def check(self, params):
            if params.m_b > 45.0:
                raise ValueError(f"Checked.m_b must be <= 45 kg, got {params.m_b}")

    with pytest.raises(ValueError, match="Checked.m_b must be <= 45 kg"):
        Checked()
    assert Checked(P.replace(m_b=40.0)).params.m_b == 40.0


def test_fallen_is_roll_beyond_roll_fall_either_way():
    m = RiderlessModel(P)
    x = np.zeros((9, 5))
    x[6] = [0.0, P.roll_fall, P.roll_fall + 1e-9, -P.roll_fall - 1e-9, -0.5 * P.roll_fall]
    x[2] = 1.0  # yaw (index 2) large: another entry must not count
    np.testing.assert_array_equal(m.fallen(x), [False, False, True, True, False])


def test_measured_is_the_state_and_describe_names_every_entry_with_its_unit():
    m = DisturbedRiderlessModel(P)
    x = np.arange(9.0)
    assert m.measured(x) is x
    lines = m.describe().splitlines()
    assert lines[0] == "DisturbedBikebotPlant: state"
    assert lines[1:10] == [f"  {n} [{u}]" for n, u in zip(m.state_names, m.state_units, strict=True)]
    assert lines[1] == "  x [m]" and lines[9] == "  pivot [rad]"
    assert lines[10] == "input actuation: jerk [m/s^3], steer_rate [rad/s], pivot_rate [rad/s]"
    assert lines[11] == "input disturbance: roll_torque [N m], spin [rad/s]"
    assert len(lines) == 12


def test_describe_without_units_leaves_them_empty():
    class Bare(Model):
        state_names, state_units = ("q",), ("m",)
        inputs = {"u": ("a", "b")}

    assert Bare(P).describe().splitlines() == ["plant: state", "  q [m]", "input u: a [], b []"]


def test_interface_defaults_raise_or_say_nothing():
    m = Model(P)
    assert m.check(P) is None
    with pytest.raises(NotImplementedError):
        m.dynamics(np.zeros(1), {})
    with pytest.raises(NotImplementedError):
        m.derived(np.zeros(1))


def _derivatives(plant, x, u, d=None):
    context = plant.CreateDefaultContext()
    context.SetContinuousState(x)
    plant.GetInputPort("actuation").FixValue(context, u)
    if d is not None:
        plant.GetInputPort("disturbance").FixValue(context, d)
    return context, plant.EvalTimeDerivatives(context).CopyToVector()


@pytest.mark.parametrize("backend", ["python", "off"])
def test_plant_system_derivatives_and_derived_output_are_the_models(backend, monkeypatch):
    monkeypatch.setenv("BIKEBOT_COMPILE", backend)
    x, u = _samples(3, seed=9)
    plant = BikebotPlant(P)
    disturbed = DisturbedBikebotPlant(P)
    for j in range(3):
        context, xdot = _derivatives(plant, x[:, j], u[:, j])
        np.testing.assert_allclose(xdot, eq.plant_dynamics(P, x[:, j], u[:, j]), rtol=1e-12, atol=1e-12)
        derived = plant.GetOutputPort("derived").Eval(context)
        np.testing.assert_allclose(derived, RiderlessModel(P).derived(x[:, j]), rtol=1e-12)
        np.testing.assert_array_equal(plant.GetOutputPort("state").Eval(context), x[:, j])
        d = np.array([3.0, 0.5 * P.omega_s])
        _, xdot = _derivatives(disturbed, x[:, j], u[:, j], d)
        np.testing.assert_allclose(xdot, eq.plant_dynamics(P, x[:, j], u[:, j], d), rtol=1e-12)


def test_plant_system_ports_default_state_and_scalar_conversion():
    x0 = np.linspace(0.1, 0.9, 9)
    plant = BikebotPlant(P.replace(m_b=44.0), x0)
    assert [plant.get_input_port(i).get_name() for i in range(plant.num_input_ports())] == ["actuation"]
    assert [plant.get_output_port(i).get_name() for i in range(plant.num_output_ports())] == [
        "state",
        "derived",
    ]
    assert plant.get_output_port(1).size() == 5 and plant.get_input_port(0).size() == 3
    context = plant.CreateDefaultContext()
    np.testing.assert_array_equal(context.get_continuous_state_vector().CopyToVector(), x0)
    assert not plant.HasAnyDirectFeedthrough()
    ad = plant.ToAutoDiffXd()
    assert isinstance(ad, BikebotPlant_[AutoDiffXd])
    assert ad.params.m_b == 44.0 and np.array_equal(ad.initial_state, x0)
    ad_context = ad.CreateDefaultContext()
    np.testing.assert_array_equal(
        [v.value() for v in ad_context.get_continuous_state_vector().CopyToVector()], x0
    )
    assert BikebotPlant().params == BikebotParams()
    np.testing.assert_array_equal(BikebotPlant().initial_state, np.zeros(9))


def test_a_model_without_derived_names_has_only_the_state_output():
    class Bare(Model):
        state_names = ("q",)
        inputs = {"u": ("a",)}

        def dynamics(self, x, inputs):
            return np.array([2.0 * inputs["u"][0] + 0 * x[0]])

    plant = PlantSystem(Bare(P))
    assert plant.num_output_ports() == 1 and plant.get_output_port(0).get_name() == "state"
    context = plant.CreateDefaultContext()
    plant.get_input_port(0).FixValue(context, [1.5])
    assert plant.EvalTimeDerivatives(context).CopyToVector()[0] == 3.0


@pytest.mark.parametrize(
    "initial_state,match",
    [
        (np.zeros(8), r"BikebotPlant\.initial_state must be 9 finite numbers, got array\("),
        (np.full(9, np.nan), r"BikebotPlant\.initial_state must be 9 finite numbers"),
        (np.zeros((3, 3)) + [[0, 0, np.inf]], r"BikebotPlant\.initial_state must be 9 finite numbers"),
    ],
)
def test_a_bad_initial_state_names_the_option(initial_state, match):
    with pytest.raises(ValueError, match=match):
        BikebotPlant(P, initial_state)


def test_plant_system_needs_a_model():
    with pytest.raises(TypeError, match=r"^PlantSystem\(model\) needs a Model, got BikebotParams$"):
        PlantSystem(P)


@pytest.mark.parametrize("backend", ["python", "off"])
def test_non_finite_error_names_the_time_plant_and_entries(backend, monkeypatch):
    monkeypatch.setenv("BIKEBOT_COMPILE", backend)
    plant = DisturbedBikebotPlant(P)
    context = plant.CreateDefaultContext()
    context.SetTime(1.25)
    x = np.zeros(9)
    x[3], x[6] = 1.0, np.inf
    context.SetContinuousState(x)
    plant.GetInputPort("actuation").FixValue(context, [0.0, 0.0, 0.0])
    plant.GetInputPort("disturbance").FixValue(context, [np.nan, P.omega_s])
    with pytest.raises(NonFiniteError) as err:
        plant.EvalTimeDerivatives(context)
    assert str(err.value) == "t = 1.250 s: non-finite DisturbedBikebotPlant input or state: roll, roll_torque"
    assert err.value.time == 1.25 and err.value.names == ["roll", "roll_torque"]
    assert isinstance(err.value, FloatingPointError)


def test_non_finite_error_defaults_to_the_bikebot_plant():
    e = NonFiniteError(0.5, ["x"])
    assert str(e) == "t = 0.500 s: non-finite BikebotPlant input or state: x"


def test_model_system_names_the_template_and_builds_the_model():
    class Tiny(RiderlessModel):
        """A tiny model."""

        system_name = "TinyPlant"

    template = model_system("TinyPlant_", Tiny)
    plant = template[None](P.replace(m_b=41.0), np.ones(9))
    assert type(plant.model) is Tiny and plant.params.m_b == 41.0
    assert np.array_equal(plant.initial_state, np.ones(9))
    assert type(plant).__doc__ == "A tiny model."
    assert model_system("TinyDoc_", Tiny, "Other doc.")[None]().__doc__ == "Other doc."
    ad = plant.ToAutoDiffXd()
    assert isinstance(ad, template[AutoDiffXd]) and ad.model is plant.model


@pytest.mark.parametrize(
    "names,units",
    [
        ({"state_names": ("q", "r"), "state_units": ("m",)}, {}),
        (
            {"state_names": ("q",), "state_units": ("m",)},
            {"inputs": {"u": ("a", "b")}, "input_units": {"u": ("N",)}},
        ),
    ],
)
def test_describe_refuses_a_model_whose_units_do_not_match_its_names(names, units):
    """A unit list shorter than its names is a mistake of the model's
    declaration; describe() says so rather than dropping a name."""
    bad = type("Bad", (Model,), {**names, **units})
    with pytest.raises(ValueError, match="zip"):
        bad(P).describe()

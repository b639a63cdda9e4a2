"""The Law interface and its one Drake shell (controllers/law.py) on a toy
law whose every output is known in closed form: sampling and holding, the
offset, the initialization sample, the non-finite check, the continuous
mode with and without continuous memory, scalar conversion and the
argument checks (docs/testing.md, mutation scores). The controllers' own
closed-loop tests take minutes per mutant; these take a second."""

import math
import re

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from bikebot_drake.controllers.law import (
    Law,
    NonFiniteOutputError,
    SampledLaw,
    SampledLaw_,
    _camel,
    check_period,
    law_system,
)


class Toy(Law):
    """y = a + b + count; z = (a b, t); memory: count + 1, a (a sample
    counter and the last a). In continuous time the memory's rate is
    (a, -b) when ``continuous_memory``."""

    name = "toy"
    inputs = {"u": ("a", "b")}
    outputs = {"y": ("s",), "z_out": ("p", "q")}
    memory_names = ("count", "last")

    def __init__(self, continuous=False, initial=(0.0, 0.0)):
        self.continuous_memory = continuous
        self._initial = np.array(initial, float)

    def initial_memory(self):
        return self._initial.copy()

    def __call__(self, time, inputs, memory):
        a, b = inputs["u"]
        with np.errstate(invalid="ignore"):
            y = np.array([a + b + memory[0]])
            z = np.array([a * b, time + 0 * a])
        return {"y": y, "z_out": z}, np.array([memory[0] + 1.0, a])

    def memory_rate(self, time, inputs, memory, outputs):
        a, b = inputs["u"]
        return np.array([a, -b])


class Memoryless(Law):
    name = "memoryless"
    inputs = {"u": ("a",)}
    outputs = {"y": ("v1", "v2", "v3", "v4", "v5")}

    def __call__(self, time, inputs, memory):
        (a,) = inputs["u"]
        with np.errstate(divide="ignore"):
            return {"y": np.array([a, 1.0 / a, a, 1.0 / a, 1.0 / a])}, np.zeros(0)


def _loop(system, u):
    builder = DiagramBuilder()
    src = builder.AddSystem(ConstantVectorSource(np.asarray(u, float)))
    sys_ = builder.AddSystem(system)
    builder.Connect(src.get_output_port(), sys_.get_input_port(0))
    diagram = builder.Build()
    return diagram, sys_


def _outputs(diagram, sys_, context):
    c = sys_.GetMyContextFromRoot(context)
    return sys_.GetOutputPort("y").Eval(c), sys_.GetOutputPort("z_out").Eval(c)


# ----------------------------------------------------------- interface


def test_the_base_law_has_no_call_and_no_continuous_memory():
    law = Law()
    assert law.name == "law" and law.inputs == {} and law.outputs == {} and law.memory_names == ()
    assert law.continuous_memory is False
    assert law.initial_memory().shape == (0,)
    with pytest.raises(NotImplementedError):
        law(0.0, {}, np.zeros(0))
    with pytest.raises(NotImplementedError, match=r"^Toy has no continuous memory$"):
        Law.memory_rate(Toy(), 0.0, {}, np.zeros(2), {})
    assert Law.initial_memory(Toy()).tolist() == [0.0, 0.0]


def test_views_name_the_entries_of_every_port_and_the_memory():
    views = Toy().views()
    assert set(views) == {"u", "y", "z_out", "memory"}
    assert views["z_out"].__name__ == "ZOut"
    assert tuple(views["z_out"].get_fields()) == ("p", "q")
    assert tuple(views["memory"].get_fields()) == ("count", "last")
    assert views["memory"].__name__ == "Memory"
    assert views["u"](np.array([3.0, 4.0])).b == 4.0
    assert "memory" not in Memoryless().views()
    assert _camel("pivot_rate_cmd") == "PivotRateCmd" and _camel("state") == "State"


@pytest.mark.parametrize("period", [0.01, 1, 2.5])
def test_check_period_accepts_positive_numbers(period):
    check_period("X", period)
    check_period("X", period, allow_none=False)


def test_check_period_accepts_none_only_where_allowed():
    check_period("X", None)
    with pytest.raises(ValueError, match=r"^X\.period must be > 0 s, got None$"):
        check_period("X", None, allow_none=False)


@pytest.mark.parametrize("period", [0, 0.0, -0.01, math.inf, math.nan, True, "0.01", [0.01]])
def test_check_period_rejects_with_the_owner_and_value(period):
    with pytest.raises(
        ValueError, match=rf"^Owner\.period must be None or > 0 s, got {re.escape(repr(period))}$"
    ):
        check_period("Owner", period)
    with pytest.raises(ValueError, match=r"^Owner\.period must be > 0 s, got "):
        check_period("Owner", period, allow_none=False)


def test_non_finite_output_error_names_at_most_four_outputs():
    e = NonFiniteOutputError("eic", ["a", "b", "c", "d", "e"], 1.23456)
    assert (e.law, e.names, e.time) == ("eic", ["a", "b", "c", "d", "e"], 1.23456)
    assert str(e) == "t = 1.235 s: non-finite output of eic: a, b, c, d ..."
    assert (
        str(NonFiniteOutputError("g", ("x", "y", "z", "w"), 0.0))
        == "t = 0.000 s: non-finite output of g: x, y, z, w"
    )
    assert isinstance(e, RuntimeError)


# ------------------------------------------------------------ sampled


def test_the_sampled_law_holds_memory_then_outputs_in_one_discrete_state():
    sys_ = SampledLaw(Toy(initial=(5.0, -1.0)), period=0.1)
    assert sys_.num_input_ports() == 1 and sys_.get_input_port(0).size() == 2
    assert sys_.get_input_port(0).get_name() == "u"
    assert [sys_.get_output_port(i).get_name() for i in range(2)] == ["y", "z_out"]
    assert sys_.GetOutputPort("y").size() == 1 and sys_.GetOutputPort("z_out").size() == 2
    ctx = sys_.CreateDefaultContext()
    assert ctx.num_discrete_state_groups() == 1
    np.testing.assert_array_equal(ctx.get_discrete_state_vector().CopyToVector(), [5.0, -1.0, 0, 0, 0])
    assert not sys_.HasDirectFeedthrough(0, 0)
    assert (sys_.period, sys_.offset) == (0.1, 0.0)


def test_samples_at_initialization_and_every_period_from_the_offset_and_holds_between():
    a, b = 2.0, 3.0
    diagram, sys_ = _loop(SampledLaw(Toy(initial=(10.0, 0.0)), period=0.1, offset=0.05), [a, b])
    sim = Simulator(diagram)
    sim.Initialize()  # the initialization sample: count 10 -> 11, the outputs of t = 0
    ctx = sim.get_context()
    y, z = _outputs(diagram, sys_, ctx)
    assert y[0] == a + b + 10.0 and list(z) == [a * b, 0.0]
    xd = sys_.GetMyContextFromRoot(ctx).get_discrete_state_vector().CopyToVector()
    np.testing.assert_array_equal(xd, [11.0, a, a + b + 10.0, a * b, 0.0])
    sim.AdvanceTo(0.04)  # before the first periodic sample at the offset: held
    y, z = _outputs(diagram, sys_, ctx)
    assert y[0] == a + b + 10.0 and z[1] == 0.0
    sim.AdvanceTo(0.051)
    y, z = _outputs(diagram, sys_, ctx)
    assert y[0] == a + b + 11.0 and z[1] == pytest.approx(0.05)
    sim.AdvanceTo(0.3)  # samples at 0.05, 0.15, 0.25
    y, z = _outputs(diagram, sys_, ctx)
    assert y[0] == a + b + 13.0 and z[1] == pytest.approx(0.25)


def _initialize_error(diagram):
    """(law, names, time) of the NonFiniteOutputError that initializing a
    simulation of ``diagram`` raises. The exception's traceback holds the
    Simulator's Context (frames of the update callback), so it is dropped
    here while the Simulator is alive: a traceback that outlives it crashed
    a later test (a segfault, seen in the mutation run's copy)."""
    sim = Simulator(diagram)
    try:
        sim.Initialize()
    except NonFiniteOutputError as e:
        found = (e.law, e.names, e.time)
        e.__traceback__ = None
    else:
        pytest.fail("no NonFiniteOutputError")
    del sim
    return found


def test_a_non_finite_output_stops_the_run_with_the_names():
    diagram, sys_ = _loop(SampledLaw(Memoryless(), period=0.1), [0.0])
    assert _initialize_error(diagram) == ("memoryless", ["y.v2", "y.v4", "y.v5"], 0.0)


def test_a_non_finite_memory_alone_is_named_memory():
    diagram, sys_ = _loop(SampledLaw(Toy(initial=(0.0, 0.0)), period=0.1), [math.inf, 0.0])
    # a = inf: the output y is infinite, and so is the memory's last a
    assert _initialize_error(diagram)[1][0] == "y.s"

    class MemoryOnly(Toy):
        def __call__(self, time, inputs, memory):
            out, _ = super().__call__(time, inputs, memory)
            return out, np.array([math.nan, 0.0])

    diagram, sys_ = _loop(SampledLaw(MemoryOnly(), period=0.1), [1.0, 1.0])
    assert _initialize_error(diagram)[1] == ["memory"]


def test_the_shell_rejects_what_is_not_a_law_a_bad_period_and_an_unsupported_scalar():
    with pytest.raises(TypeError, match=r"^SampledLaw\(law\) needs a Law, got function$"):
        SampledLaw(lambda t, i, m: None)
    with pytest.raises(ValueError, match=r"^Toy\.period must be None or > 0 s, got -1$"):
        SampledLaw(Toy(), period=-1)

    class FloatOnly(Toy):
        scalar_types = (float,)

    SampledLaw(FloatOnly(), 0.1)
    with pytest.raises(TypeError, match=r"^FloatOnly does not support scalar type AutoDiffXd$"):
        SampledLaw_[AutoDiffXd](FloatOnly(), 0.1)


def test_scalar_conversion_keeps_the_law_period_and_offset_and_the_values():
    law = Toy(initial=(1.0, 2.0))
    sys_ = SampledLaw(law, period=0.2, offset=0.03)
    ad = sys_.ToAutoDiffXd()
    assert ad.law is law and (ad.period, ad.offset) == (0.2, 0.03)
    ctx = ad.CreateDefaultContext()
    ad.get_input_port(0).FixValue(ctx, [AutoDiffXd(2.0, [1.0]), AutoDiffXd(3.0, [0.0])])
    x = ctx.get_discrete_state_vector().CopyToVector()
    assert [v.value() for v in x] == [1.0, 2.0, 0, 0, 0]
    values = ad.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector().CopyToVector()
    # [count + 1, a, a + b + count, a b, t]; d/da of each
    assert [v.value() for v in values] == [2.0, 2.0, 6.0, 6.0, 0.0]
    assert [v.derivatives()[0] if v.derivatives().size else 0.0 for v in values] == [0.0, 1.0, 1.0, 3.0, 0.0]
    ctx.get_mutable_discrete_state_vector().SetFromVector(values)
    assert ad.GetOutputPort("z_out").Eval(ctx)[0].value() == 6.0


# ---------------------------------------------------------- continuous


def test_continuous_without_continuous_memory_uses_the_initial_memory_and_feeds_through():
    sys_ = SampledLaw(Toy(initial=(4.0, 0.0)), period=None)
    assert sys_.HasDirectFeedthrough(0, 0) and sys_.HasDirectFeedthrough(0, 1)
    ctx = sys_.CreateDefaultContext()
    assert ctx.num_continuous_states() == 0 and ctx.num_discrete_state_groups() == 0
    sys_.get_input_port(0).FixValue(ctx, [2.0, 3.0])
    ctx.SetTime(0.7)
    assert sys_.GetOutputPort("y").Eval(ctx)[0] == 2.0 + 3.0 + 4.0
    np.testing.assert_allclose(sys_.GetOutputPort("z_out").Eval(ctx), [6.0, 0.7])
    sys_.get_input_port(0).FixValue(ctx, [1.0, 1.0])  # the cache follows the input
    assert sys_.GetOutputPort("y").Eval(ctx)[0] == 6.0
    ctx.SetTime(0.9)  # ... and the time
    assert sys_.GetOutputPort("z_out").Eval(ctx)[1] == pytest.approx(0.9)
    deriv = sys_.AllocateTimeDerivatives()
    sys_.CalcTimeDerivatives(ctx, deriv)
    assert deriv.size() == 0


def test_continuous_memory_integrates_its_rate():
    a, b = 2.0, 0.5
    diagram, sys_ = _loop(SampledLaw(Toy(continuous=True, initial=(1.0, 3.0)), period=None), [a, b])
    ctx = diagram.CreateDefaultContext()
    sc = sys_.GetMyContextFromRoot(ctx)
    np.testing.assert_array_equal(sc.get_continuous_state_vector().CopyToVector(), [1.0, 3.0])
    d = sys_.EvalTimeDerivatives(sc).CopyToVector()
    np.testing.assert_array_equal(d, [a, -b])
    sim = Simulator(diagram, ctx)
    sim.AdvanceTo(0.5)
    np.testing.assert_allclose(
        sc.get_continuous_state_vector().CopyToVector(), [1.0 + a * 0.5, 3.0 - b * 0.5]
    )
    # the output reads the memory from the state: count = 1 + a t
    assert sys_.GetOutputPort("y").Eval(sc)[0] == pytest.approx(a + b + 1.0 + a * 0.5)
    # with period None but no memory a continuous-memory law has no state
    sys2 = SampledLaw(Memoryless(), period=None)
    assert sys2.CreateDefaultContext().num_continuous_states() == 0


def test_only_a_law_with_continuous_memory_has_a_python_derivative_and_it_survives_conversion():
    """Drake calls every subsystem's DoCalcTimeDerivatives at each derivative
    of a diagram, so only the systems with a memory rate define one in Python
    (the others' type has none to call). The rate still integrates after a
    scalar conversion and in a law_system subclass."""
    sampled = SampledLaw(Toy(continuous=True), period=0.1)
    memoryless = SampledLaw(Memoryless(), period=None)
    flowing = SampledLaw(Toy(continuous=True, initial=(1.0, 3.0)), period=None)
    for s in (sampled, memoryless):
        assert "DoCalcTimeDerivatives" not in vars(type(s)) and type(s) is SampledLaw_[float]
    assert "DoCalcTimeDerivatives" in vars(type(flowing))
    assert isinstance(flowing, SampledLaw_[float]) and type(flowing).__name__ == SampledLaw_[float].__name__
    ad = flowing.ToAutoDiffXd()
    assert isinstance(ad, SampledLaw_[AutoDiffXd]) and "DoCalcTimeDerivatives" in vars(type(ad))
    ctx = ad.CreateDefaultContext()
    ad.get_input_port(0).FixValue(ctx, [AutoDiffXd(2.0, [1.0]), AutoDiffXd(0.5, [0.0])])
    d = ad.EvalTimeDerivatives(ctx).CopyToVector()
    assert [v.value() for v in d] == [2.0, -0.5] and d[0].derivatives()[0] == 1.0
    back = ad.ToScalarType[float]()
    assert type(back) is type(flowing)  # one class per instantiation, cached
    assert type(ToySystem_[None](None)) is ToySystem_[float]  # its law has no continuous memory
    for s in (sampled, memoryless):
        c = s.CreateDefaultContext()
        deriv = s.AllocateTimeDerivatives()
        s.CalcTimeDerivatives(c, deriv)  # LeafSystem's: no state, nothing to compute
        assert deriv.size() == 0


class HeldToy(Toy):
    """Toy with a flat float sample: ``flat(memory)`` decides what it gives."""

    def __init__(self, flat):
        super().__init__()
        self.flat, self.seen = flat, []

    def held_sample(self, time, inputs, memory):
        self.seen.append((time, inputs["u"].tolist(), memory.tolist()))
        return self.flat(self, time, inputs, memory)


def _toy_flat(law, time, inputs, memory):
    out, new = Toy.__call__(law, time, inputs, memory)
    return (*new, *out["y"], *out["z_out"])


def test_the_base_law_has_no_flat_sample():
    assert Toy().held_sample(0.0, {"u": np.array([1.0, 2.0])}, np.zeros(2)) is None


@pytest.mark.parametrize(
    "flat, want",
    [
        (_toy_flat, "call"),  # the same floats as __call__
        (lambda law, t, i, m: (7.0, 8.0, 9.0, 10.0, 11.0), "flat"),  # what the shell holds is the flat sample
        (lambda law, t, i, m: None, "call"),  # None: __call__ runs
        (lambda law, t, i, m: (math.nan, 8.0, 9.0, 10.0, 11.0), "call"),  # not finite: __call__ runs
    ],
)
def test_a_float_update_holds_the_laws_flat_sample_or_its_call(flat, want):
    law = HeldToy(flat)
    sys_ = SampledLaw(law, period=0.1)
    ctx = sys_.CreateDefaultContext()
    sys_.get_input_port(0).FixValue(ctx, [2.0, 3.0])
    ctx.SetTime(0.3)
    ctx.get_mutable_discrete_state_vector().SetFromVector([4.0, 1.0, 0, 0, 0])
    held = sys_.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector().CopyToVector()
    assert law.seen == [(0.3, [2.0, 3.0], [4.0, 1.0])]
    expected = [7.0, 8.0, 9.0, 10.0, 11.0] if want == "flat" else [5.0, 2.0, 9.0, 6.0, 0.3]
    assert held.tolist() == expected


def test_a_non_finite_flat_sample_leaves_the_non_finite_check_to_call():
    law = HeldToy(lambda law, t, i, m: (math.inf,) * 5)
    diagram, sys_ = _loop(SampledLaw(law, period=0.1), [math.nan, 1.0])
    with pytest.raises(NonFiniteOutputError, match="y.s"):
        Simulator(diagram).Initialize()


def test_an_autodiff_update_never_asks_for_a_flat_sample():
    law = HeldToy(lambda law, t, i, m: pytest.fail("flat sample asked in AutoDiffXd"))
    ad = SampledLaw(law, period=0.1).ToAutoDiffXd()
    ctx = ad.CreateDefaultContext()
    ad.get_input_port(0).FixValue(ctx, [AutoDiffXd(2.0, [1.0]), AutoDiffXd(3.0, [0.0])])
    values = ad.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector().CopyToVector()
    assert [v.value() for v in values] == [1.0, 2.0, 5.0, 6.0, 0.0] and law.seen == []


# ------------------------------------------------------------ law_system


def _toy_system(period=0.1, offset=0.0):
    """The toy law as a Drake system."""
    return Toy(initial=(7.0, 0.0)), period, offset


ToySystem_ = law_system("ToySystem_", _toy_system)


def test_law_system_names_a_convertible_template_of_the_shell():
    sys_ = ToySystem_[None](0.25, 0.01)
    assert isinstance(sys_, SampledLaw_[float])
    assert type(sys_).__name__.startswith("ToySystem_")
    assert (sys_.period, sys_.offset) == (0.25, 0.01)
    ad = sys_.ToAutoDiffXd()
    assert isinstance(ad, ToySystem_[AutoDiffXd]) and (ad.period, ad.offset) == (0.25, 0.01)
    assert ad.law is sys_.law
    assert type(sys_).__module__ == __name__ and type(ad).__module__ == __name__
    assert type(sys_).__doc__ == _toy_system.__doc__
    ctx = sys_.CreateDefaultContext()
    np.testing.assert_array_equal(ctx.get_discrete_state_vector().CopyToVector()[:2], [7.0, 0.0])

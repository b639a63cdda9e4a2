"""The one Drake shell of every law (controllers/law.py): what it refuses,
and that a non-finite output stops the run at that sample, naming it."""

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from bikebot_drake.controllers.law import Law, NonFiniteOutputError, SampledLaw, SampledLaw_


class Sqrt(Law):
    """y = sqrt(u): NaN for u < 0; float only."""

    name = "sqrt law"
    inputs = {"u": ("a", "b")}
    outputs = {"y": ("root_a", "root_b")}
    memory_names = ("count",)
    scalar_types = (float,)

    def __call__(self, time, inputs, memory):
        u = np.asarray(inputs["u"], float)
        with np.errstate(invalid="ignore"):
            return {"y": np.sqrt(u)}, np.asarray(memory) + 1


def _run(u, until=0.05):
    builder = DiagramBuilder()
    source = builder.AddSystem(ConstantVectorSource(np.asarray(u, float)))
    law = builder.AddSystem(SampledLaw(Sqrt(), period=0.01))
    builder.Connect(source.get_output_port(), law.get_input_port(0))
    sim = Simulator(builder.Build())
    sim.AdvanceTo(until)
    return sim


def test_a_law_is_required():
    with pytest.raises(TypeError, match="needs a Law, got dict"):
        SampledLaw({})


def test_a_scalar_type_the_law_does_not_support_is_refused():
    with pytest.raises(TypeError, match="Sqrt does not support scalar type AutoDiffXd"):
        SampledLaw_[AutoDiffXd](Sqrt())


def test_a_bad_period_is_refused_with_its_value():
    with pytest.raises(ValueError, match="Sqrt.period") as exc:
        SampledLaw(Sqrt(), period=-0.01)
    assert "-0.01" in str(exc.value)


def test_finite_outputs_run_and_a_nan_stops_the_run_naming_the_entry():
    _run([4.0, 9.0])
    with pytest.raises(NonFiniteOutputError) as exc:
        _run([4.0, -1.0])
    assert exc.value.names == ["y.root_b"] and exc.value.law == "sqrt law"
    assert exc.value.time == pytest.approx(0.0)  # the first sample, not later


def test_views_name_the_ports_and_the_memory():
    views = Sqrt().views()
    assert set(views) == {"u", "y", "memory"}
    assert views["y"](np.array([1.0, 2.0])).root_b == 2.0
    assert views["memory"](np.array([3.0])).count == 3.0


def test_a_law_without_continuous_memory_says_so():
    with pytest.raises(NotImplementedError, match="Sqrt has no continuous memory"):
        Sqrt().memory_rate(0.0, {}, np.zeros(1), {})

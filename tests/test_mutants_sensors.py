"""Sensors' behaviour that mutation testing found unchecked (docs/testing.md,
scores): the named ports of the docstring, the initial measurement held by
the default context, and each sample being exactly truth + noise(k)."""

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from bikebot_drake.sensors import SensorConfig, Sensors

TRUTH = np.array([1.0, -2.0, 0.3, 1.5, 0.2, 0.1, 0.02, -0.05, 0.4])


def test_ports_are_named_as_documented():
    s = Sensors(SensorConfig())
    assert s.get_input_port().get_name() == "state"
    assert s.get_output_port().get_name() == "measured_state"
    assert s.GetInputPort("state").size() == s.GetOutputPort("measured_state").size() == 9


def test_default_context_holds_the_measured_initial_state_or_zeros():
    s = Sensors(SensorConfig(), seed=4, initial_state=TRUTH)
    held = s.get_output_port().Eval(s.CreateDefaultContext())
    np.testing.assert_array_equal(held, TRUTH + s.noise(0))
    # the noise is of the configured size, so the held value is not the truth itself
    assert 0 < np.abs(held - TRUTH).max() < 5 * SensorConfig().sigmas().max()
    bare = Sensors(SensorConfig(), seed=4)
    np.testing.assert_array_equal(bare.get_output_port().Eval(bare.CreateDefaultContext()), np.zeros(9))


def test_each_sample_is_the_truth_plus_that_samples_noise():
    cfg = SensorConfig(gps_period=0.01)  # a fix at every sample
    b = DiagramBuilder()
    src = b.AddSystem(ConstantVectorSource(TRUTH))
    s = b.AddSystem(Sensors(cfg, seed=9))
    b.Connect(src.get_output_port(), s.get_input_port())
    sim = Simulator(b.Build())
    ctx = s.GetMyContextFromRoot(sim.get_mutable_context())
    for k in range(5):
        sim.AdvanceTo((k + 0.5) * cfg.period)
        np.testing.assert_array_equal(s.get_output_port().Eval(ctx), TRUTH + s.noise(k))

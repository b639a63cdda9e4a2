"""The Whipple bicycle's compiled float path runs the same equations.

The plant's dynamics, its derived output and the servo law are traced from
their generic functions (bikebot_drake._compile) and compiled; here each is
checked against the generic function at random states, with numba and
with the generated Python, for two bicycles (the parameters are arguments
of the compiled functions, not constants), and the Drake systems give the
same results with the compiled path on and off.
"""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest
from _drake_plant import drake_derivatives

from bikebot_drake.controllers.steer_servo import ServoConfig, WhippleServoLaw
from bikebot_drake.params import BikebotParams
from bikebot_drake.plant.model import NonFiniteError
from bikebot_drake.plant.whipple import STATE_NAMES, WhippleModel, WhipplePlant, benchmark, bikebot, pitch_for

BACKENDS = ["auto", "python"]
BICYCLES = {
    "bikebot": bikebot(BikebotParams().replace(omega_s=314.16)),
    "benchmark": benchmark().replace(I_z=0.036, omega_s=157.08),
}


def _random_states(params, n, seed=0):
    """Whipple states near the contact constraint (rad, rad/s), and actuations."""
    rng = np.random.default_rng(seed)
    x = np.zeros((len(STATE_NAMES), n))
    x[0:2] = rng.uniform(-20.0, 20.0, (2, n))
    x[2] = rng.uniform(-math.pi, math.pi, n)
    x[3] = rng.uniform(-0.6, 0.6, n)  # roll
    x[5] = rng.uniform(-0.7, 0.7, n)  # steer
    x[4] = pitch_for(params, x[3], x[5]) + rng.uniform(-1e-3, 1e-3, n)  # off the constraint a little
    x[6] = rng.uniform(-1.2, 1.2, n)  # pivot
    x[7:9] = rng.uniform(-3.0, 3.0, (2, n))
    x[9] = rng.uniform(0.0, 15.0, n)  # wheel rate
    u = np.vstack([rng.uniform(-60, 60, n), rng.uniform(-20, 20, n), rng.uniform(-6, 6, n)])
    return x, u


def _close(a, b):
    """Largest |a - b| / (1 + |b|)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    return np.max(np.abs(a - b) / (1.0 + np.abs(b)))


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("bicycle", list(BICYCLES))
def test_compiled_dynamics_and_derived_agree_with_the_generic_model(backend, bicycle, monkeypatch):
    monkeypatch.setenv("BIKEBOT_COMPILE", backend)
    model = WhippleModel(BICYCLES[bicycle])
    fn, k = model.compiled_dynamics()
    x, u = _random_states(model.params, 60, seed=len(bicycle))
    generic = model.dynamics(x, {"actuation": u})  # the batch path: generic numpy
    out = np.empty(len(STATE_NAMES))
    compiled = np.array([[fn(x[:, j], u[:, j], k, out), *out] for j in range(x.shape[1])]).T
    assert np.all(compiled[0] == 1.0)  # the finite flag
    assert _close(compiled[1:], generic) < 1e-10
    derived = np.array([model.derived(x[:, j]) for j in range(x.shape[1])]).T  # float: compiled
    assert model._fast_derived  # the compiled path ran
    assert _close(derived, model.derived(x)) < 1e-10


@pytest.mark.parametrize("backend", BACKENDS)
def test_compiled_servo_law_agrees_with_the_generic_law(backend, monkeypatch):
    monkeypatch.setenv("BIKEBOT_COMPILE", backend)
    model = WhippleModel(BICYCLES["bikebot"])
    servo = ServoConfig(bandwidth=17.0, torque_max=9.0)  # parameters are arguments
    law = WhippleServoLaw(model, servo, steer_max=0.6)
    x, _ = _random_states(model.params, 40, seed=5)
    rng = np.random.default_rng(6)
    saturated = 0
    for j in range(x.shape[1]):
        inputs = {"command": rng.uniform(-6, 6, 3), "state": x[:, j]}
        memory = np.array(
            [rng.uniform(-0.7, 0.7), rng.uniform(0, 5), rng.uniform(-2, 2)]
        )  # some past the stop
        fast, _ = law(0.0, inputs, memory)
        slow, _ = law._call_generic(0.0, inputs, memory)
        for name in slow:
            assert _close(fast[name], slow[name]) < 1e-10, name
        saturated += slow["diagnostics"][3] > 0
        rate = law.memory_rate(0.0, inputs, memory, fast)
        assert _close(rate, law._memory_rate_generic(0.0, inputs, memory, slow)) < 1e-10
    assert law._fast  # the compiled path ran
    assert 0 < saturated < x.shape[1]  # both sides of the torque limit were compared
    copy = pickle.loads(pickle.dumps(law))  # a used law still pickles (worker processes)
    assert copy._fast is None and np.array_equal(copy(0.0, inputs, memory)[0]["actuation"], fast["actuation"])


@pytest.mark.parametrize("backend", BACKENDS)
def test_plant_system_gives_the_same_derivatives_compiled_or_not(backend, monkeypatch):
    params = BICYCLES["bikebot"]
    x, u = _random_states(params, 10, seed=3)

    fast, plant = drake_derivatives(lambda: WhipplePlant(params), x, u, backend, monkeypatch)
    assert plant._fast  # the compiled path ran
    slow, plant = drake_derivatives(lambda: WhipplePlant(params), x, u, "off", monkeypatch)
    assert plant._fast is False
    assert _close(fast, slow) < 1e-10
    # a non-finite input is still named, on the compiled path too
    monkeypatch.setenv("BIKEBOT_COMPILE", backend)
    plant = WhipplePlant(params)
    context = plant.CreateDefaultContext()
    context.SetContinuousState(x[:, 0])
    plant.get_input_port(0).FixValue(context, [0.0, math.nan, 0.0])
    with pytest.raises(NonFiniteError, match="steer_torque"):
        plant.EvalTimeDerivatives(context)
    assert plant._fast

"""The compiled float path (bikebot_drake._compile) runs the same equations.

Each compiled function is checked against the generic function it was
traced from, at random states, with numba and with the generated Python
(the fallback where numba is missing), and the Drake systems give the same
results with the compiled path on and off.
"""

from __future__ import annotations

import builtins
import math

import numpy as np
import pytest
from pydrake.symbolic import Variable, atan2, if_then_else, sin

from bikebot_drake import _compile
from bikebot_drake.params import BikebotParams
from bikebot_drake.plant import equations as eq
from bikebot_drake.plant.bikebot import BikebotPlant, RiderlessModel
from bikebot_drake.plant.model import NonFiniteError

P = BikebotParams()
BACKENDS = ["auto", "python"]


def _random_states(n, seed=0):
    rng = np.random.default_rng(seed)
    x = rng.uniform(-1.0, 1.0, (9, n))
    x[0:2] *= 20.0
    x[2] *= math.pi
    x[3] = rng.uniform(0.3, 4.0, n)
    x[5] = rng.uniform(-1.2, 1.2, n) * P.steer_max  # some beyond the stops
    x[8] = rng.uniform(-1.2, 1.2, n) * P.phi_w_max
    u = rng.uniform(-6.0, 6.0, (3, n))
    return x, u


def _close(a, b):
    """Largest |a - b| / (1 + |b|)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    return np.max(np.abs(a - b) / (1.0 + np.abs(b)))


def test_backend_is_chosen_by_the_environment(monkeypatch):
    monkeypatch.setenv("BIKEBOT_COMPILE", "off")
    assert _compile.backend() == "off" and not _compile.enabled()
    assert RiderlessModel(P).compiled_dynamics() is None
    monkeypatch.setenv("BIKEBOT_COMPILE", "python")
    assert _compile.backend() == "python"
    monkeypatch.setenv("BIKEBOT_COMPILE", "fast")
    with pytest.raises(ValueError, match="BIKEBOT_COMPILE must be one of .* got 'fast'"):
        _compile.backend()


def test_without_numba_the_generated_python_runs(monkeypatch):
    real_import = builtins.__import__

    def no_numba(name, *args, **kwargs):
        if name == "numba" or name.startswith("numba."):
            raise ImportError("numba hidden by the test")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_numba)
    monkeypatch.setenv("BIKEBOT_COMPILE", "auto")
    assert _compile.backend() == "python"
    fn, p = RiderlessModel(P).compiled_dynamics()
    assert fn.backend == "python"
    x, u = _random_states(5)
    for j in range(5):
        assert _close(fn(x[:, j], u[:, j], p)[1:], eq.plant_dynamics(P, x[:, j], u[:, j])) < 1e-10


def test_emitter_shares_subexpressions_and_keeps_branches():
    a, b = Variable("a"), Variable("b")
    s = sin(a * b)
    outputs = [s + s * s, if_then_else(a > b, s, atan2(b, a)), 3.0]
    source = _compile.emit_source("f", [[a, b]], outputs)
    assert source.count("math.sin(") == 1  # sin(a b) computed once
    fn = _compile.CompiledFunction("f", source, 3, use_numba=False)
    for av, bv in [(0.3, -0.7), (-1.2, 0.4)]:
        sv = math.sin(av * bv)
        want = (sv + sv * sv, sv if av > bv else math.atan2(bv, av), 3.0)
        assert np.allclose(fn(np.array([av, bv])), want, rtol=1e-15, atol=0)


@pytest.mark.parametrize("backend", BACKENDS)
def test_compiled_plant_dynamics_agree_with_the_equations(backend, monkeypatch):
    monkeypatch.setenv("BIKEBOT_COMPILE", backend)
    params = P.replace(m_b=47.0, omega_s=2 * P.omega_s)  # parameters are arguments, not constants
    fn, p = RiderlessModel(params).compiled_dynamics()
    x, u = _random_states(200)
    generic = eq.plant_dynamics(params, x, u)
    compiled = np.array([fn(x[:, j], u[:, j], p) for j in range(x.shape[1])]).T
    assert np.all(compiled[0] == 1.0)  # the finite flag
    assert _close(compiled[1:], generic) < 1e-10
    # the stops: some states sit beyond them, and their cut rates agree exactly
    assert np.array_equal(compiled[[6, 9]] == 0.0, generic[[5, 8]] == 0.0)


@pytest.mark.parametrize("backend", BACKENDS)
def test_plant_system_gives_the_same_derivatives_compiled_or_not(backend, monkeypatch):
    x, u = _random_states(20, seed=3)

    def derivatives(setting):
        monkeypatch.setenv("BIKEBOT_COMPILE", setting)
        plant = BikebotPlant(P)
        context = plant.CreateDefaultContext()
        out = []
        for j in range(x.shape[1]):
            context.SetContinuousState(x[:, j])
            plant.get_input_port(0).FixValue(context, u[:, j])
            out.append(plant.EvalTimeDerivatives(context).CopyToVector())
        return np.array(out), plant

    fast, plant = derivatives(backend)
    assert plant._fast  # the compiled path ran
    slow, plant = derivatives("off")
    assert plant._fast is False
    assert _close(fast, slow) < 1e-10


@pytest.mark.parametrize("backend", ["auto", "off"])
def test_non_finite_state_or_input_raises_on_either_path(backend, monkeypatch):
    monkeypatch.setenv("BIKEBOT_COMPILE", backend)
    plant = BikebotPlant(P)
    context = plant.CreateDefaultContext()
    x = np.zeros(9)
    x[3], x[0] = 1.0, np.nan  # a position: Eq. (1) never reads it
    context.SetContinuousState(x)
    plant.get_input_port(0).FixValue(context, [0.0, np.inf, 0.0])
    with pytest.raises(NonFiniteError, match="non-finite BikebotPlant input or state: x, steer_rate"):
        plant.EvalTimeDerivatives(context)

"""The compiled RoA batch (analysis/roa_compiled.py) runs the loop of the
generic batch (analysis/roa.py): the same outcomes and states from random
initial conditions, for the EIC at several speeds and for the gyro; the
pieces it is built from (the Newton loop rewritten for numba, the ops, the
traced np.maximum/np.minimum) agree with their sources; the generic batch
still runs with BIKEBOT_COMPILE=off.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from bikebot_drake import _compile
from bikebot_drake._math import FLOAT_OPS
from bikebot_drake.analysis import roa, roa_compiled
from bikebot_drake.controllers import eic_laws
from bikebot_drake.params import BikebotParams

P = BikebotParams()
needs_numba = pytest.mark.skipif(not roa_compiled.available(), reason="the compiled batch needs numba")


def _random_initial_states(cfg, n, seed):
    """n releases drawn over 1.5 times the grid's box (many fall, some recover),
    with the steering and the pivot displaced so that some run onto a stop."""
    rng = np.random.default_rng(seed)
    x0 = roa.initial_states(
        cfg,
        rng.uniform(-1.5, 1.5, n) * cfg.roll_max,
        rng.uniform(-1.5, 1.5, n) * cfg.roll_rate_max,
    )
    x0[5] = rng.uniform(-0.5, 0.5, n) * P.steer_max
    x0[8] = rng.uniform(-1.0, 1.0, n) * P.phi_w_max
    return x0


def _assert_same(a: roa.BatchOutcome, b: roa.BatchOutcome):
    for name in ("recovered", "fell", "failed", "saturated"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert np.allclose(a.final_state, b.final_state, rtol=0, atol=1e-9, equal_nan=True)
    assert np.allclose(a.target, b.target, rtol=0, atol=1e-9)


@needs_numba
@pytest.mark.parametrize(
    "controller, speed, seed",
    [("eic", 1.0, 1), ("eic", 2.0, 2), ("eic", 3.0, 3), ("gyro", 0.0, 4)],
)
def test_compiled_batch_matches_the_generic_batch(controller, speed, seed):
    cfg = roa.RoaConfig(speed=speed, controller=controller, horizon=1.5)
    x0 = _random_initial_states(cfg, 40, seed)
    compiled = roa.simulate_batch(cfg, x0, compiled=True)
    generic = roa.simulate_batch(cfg, x0, compiled=False)
    _assert_same(compiled, generic)
    # the comparison covers the branches of the loop: falls, survivors, stops
    assert compiled.fell.any() and (~compiled.fell).any()
    assert compiled.saturated.any()


@needs_numba
def test_compiled_batch_matches_on_a_grid_over_4_s():
    cfg = roa.RoaConfig(speed=2.0, grid=7, horizon=4.0)
    x0 = roa.initial_states(cfg, *cfg.grid_states())
    compiled = roa.simulate_batch(cfg, x0, compiled=True)
    _assert_same(compiled, roa.simulate_batch(cfg, x0, compiled=False))
    assert compiled.recovered.any() and (~compiled.recovered).any()


@needs_numba
def test_deferred_elements_are_run_by_the_generic_batch(monkeypatch):
    """An element the kernel hands back (Newton did not converge) gets the
    generic batch's outcome, the others keep the kernel's."""
    cfg = roa.RoaConfig(speed=2.0, horizon=1.0)
    x0 = _random_initial_states(cfg, 12, 5)
    real = roa_compiled.simulate_compiled

    def defer_some(cfg_, x0_):
        final, status, target, saturated, samples = real(cfg_, x0_)
        status[::3] = roa_compiled.DEFERRED
        final[:, ::3] = np.nan  # must be replaced
        return final, status, target, saturated, samples

    monkeypatch.setattr(roa_compiled, "simulate_compiled", defer_some)
    _assert_same(roa.simulate_batch(cfg, x0, compiled=True), roa.simulate_batch(cfg, x0, compiled=False))


@needs_numba
def test_kernel_reports_the_samples_each_element_ran():
    cfg = roa.RoaConfig(speed=2.0, horizon=0.5)
    x0 = _random_initial_states(cfg, 20, 6)
    final, status, target, saturated, samples = roa_compiled.simulate_compiled(cfg, x0)
    steps = int(round(cfg.horizon / cfg.period))
    assert np.all(samples[status == roa_compiled.ALIVE] == steps)
    assert np.all(
        (samples[status != roa_compiled.ALIVE] >= 1) & (samples[status != roa_compiled.ALIVE] <= steps)
    )
    # an element that fell ran until the sample in which |roll| passed 30 deg
    assert np.all(np.abs(final[6, status == roa_compiled.FELL]) > P.roll_fall)


def test_off_runs_the_generic_batch_and_refuses_the_kernel(monkeypatch):
    cfg = roa.RoaConfig(speed=2.0, horizon=0.5)
    x0 = _random_initial_states(cfg, 10, 7)
    expected = roa.simulate_batch(cfg, x0, compiled=False)
    monkeypatch.setenv("BIKEBOT_COMPILE", "off")
    assert not roa_compiled.available()
    assert roa_compiled.simulate_compiled(cfg, x0) is None
    _assert_same(roa.simulate_batch(cfg, x0), expected)
    with pytest.raises(ValueError, match="compiled=True"):
        roa.simulate_batch(cfg, x0, compiled=True)


@needs_numba
def test_default_batch_is_the_compiled_one_where_numba_is(monkeypatch):
    cfg = roa.RoaConfig(speed=2.0, horizon=0.3)
    x0 = _random_initial_states(cfg, 6, 8)
    calls = []
    real = roa_compiled.simulate_compiled
    monkeypatch.setattr(roa_compiled, "simulate_compiled", lambda *a: calls.append(1) or real(*a))
    roa.simulate_batch(cfg, x0)
    assert calls


def test_float_ops_source_agrees_with_float_ops():
    scope = {}
    exec(_compile.FLOAT_OPS_SOURCE, scope)
    values = [-2.5, -0.0, 0.0, 1.0, 3.5, math.inf, -math.inf]
    for a in values:
        assert scope["_ops_abs"](a) == FLOAT_OPS.abs(a)
        assert scope["_ops_all"](a > 0) == FLOAT_OPS.all(a > 0)
        for lo, hi in ((-1.0, 1.0), (0.0, 2.0)):
            assert scope["_ops_clip"](a, lo, hi) == FLOAT_OPS.clip(a, lo, hi)
        for b in values:
            assert scope["_ops_where"](a > b, a, b) == FLOAT_OPS.where(a > b, a, b)


def test_rewritten_newton_loop_is_newtons_loop():
    """_newton's text rewritten by ops_loop_source (plain Python here, no
    numba) gives the iterates _newton gives on floats."""
    names = [n for n in P.__dataclass_fields__ if isinstance(getattr(P, n), float)]
    source = _compile.ops_loop_source(eic_laws._newton, "loop", names, {"residual": "res"})
    assert "ops." not in source and "residual" not in source
    pv = _compile.record_values(P, names)
    scope = {}
    exec(_compile.FLOAT_OPS_SOURCE + "\n" + source, scope)
    scope["res"] = lambda r, v, w, u, pw, p_: eic_laws.bem_residual(P, r, v, w, u, pw)
    rng = np.random.default_rng(9)
    for _ in range(20):
        v, w, u, pw = rng.uniform(0.5, 4), rng.uniform(-1, 1), rng.uniform(-3, 3), rng.uniform(-1, 1)
        guess = float(rng.uniform(-1.4, 1.4))
        expected = eic_laws._newton(
            lambda r, *a: float(eic_laws.bem_residual(P, r, *a)), guess, (v, w, u, pw), P, FLOAT_OPS
        )
        got = scope["loop"](guess, (v, w, u, pw, pv), pv)
        assert got == pytest.approx(expected, rel=0, abs=1e-15)


def test_traced_maximum_and_minimum_are_numpys():
    tape = _compile.Tape()
    a, b = tape.inputs("v", 2)
    f = _compile.compile_traced(
        "maxmin", tape, ["v"], [np.maximum(a, b), np.minimum(a, 0.5), np.maximum(2.0, b)]
    )
    values = [-1.0, 0.0, 0.5, 2.0, 3.0, math.nan]
    for x in values:
        for y in values:
            got = f(np.array([x, y]))
            want = (np.maximum(x, y), np.minimum(x, 0.5), np.maximum(2.0, y))
            np.testing.assert_array_equal(np.array(got), np.array(want))

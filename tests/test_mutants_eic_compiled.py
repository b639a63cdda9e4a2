"""Controller C's compiled float path (controllers/eic_compiled.py) built
from a cold cache, against the generic ``eic_control``.

mutmut forks each mutant's run from a process whose ``_CACHE`` already holds
the compiled pieces (docs/testing.md, Scores), so a mutant of the code that
builds them is only run when a test empties the cache first; these do, for
the generated Python and for numba. The parameters and gains are arguments
of the compiled pieces: one build serves two parameter sets here."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bikebot_drake.controllers import eic_compiled
from bikebot_drake.controllers.eic_laws import (
    DIAGNOSTIC_NAMES,
    EicGains,
    bem_residual,
    eic_control,
)
from bikebot_drake.params import BikebotParams

P = BikebotParams()
SETS = [(P, EicGains()), (P.replace(J_b=2.2, h_b=0.3, m_b=30.0), EicGains(a0=150.0, a1=25.0, b1=7.0))]


def _samples(n, seed):
    """States near a reference moving on a circle of 6 m at about 2 m/s
    (the BEM feasible), each entry perturbed."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        x = np.zeros(9)
        x[2] = rng.uniform(-math.pi, math.pi)
        x[3] = rng.uniform(1.5, 3.0)
        x[0:2] = rng.normal(0, 2.0, 2)
        x[4], x[5] = rng.normal(0, 0.2), rng.normal(0, 0.1)
        x[6], x[7], x[8] = rng.normal(0, 0.1), rng.normal(0, 0.3), rng.normal(0, 0.3)
        ref = np.zeros(10)
        ref[0:2] = x[0:2] + rng.normal(0, 0.3, 2)
        ref[2:4] = x[3] * np.array([math.cos(x[2]), math.sin(x[2])]) + rng.normal(0, 0.2, 2)
        ref[4:] = rng.normal(0, 0.3, 6)
        out.append((x, ref, rng.uniform(0.0, 30.0)))
    return out


@pytest.mark.parametrize("backend", ["python", "auto"])
def test_a_cold_cache_builds_the_pieces_once_and_they_equal_eic_control(backend, monkeypatch):
    monkeypatch.setenv("BIKEBOT_COMPILE", backend)
    monkeypatch.setattr(eic_compiled, "_CACHE", {})
    laws = [eic_compiled.compiled_eic(p, g) for p, g in SETS]
    assert len(eic_compiled._CACHE) == 1  # one build for both parameter sets
    assert laws[0].at_root is laws[1].at_root
    want = "python" if backend == "python" else "numba"
    assert {laws[0].root_args.backend, laws[0].at_root.backend} == {want}
    rng = np.random.default_rng(2)
    for (p, g), law in zip(SETS, laws, strict=True):
        for x, ref, t in _samples(8, seed=len(p.__dict__) + int(g.a0)):
            for guess in (None, float(x[6])):
                u, d = eic_control(p, g, x, ref, guess=guess, time=t)
                cu, cd = law(x, ref, guess, t)
                np.testing.assert_allclose(cu, u, rtol=1e-10, atol=1e-10)
                np.testing.assert_allclose(cd, [d[k] for k in DIAGNOSTIC_NAMES], rtol=1e-10, atol=1e-10)
        for _ in range(10):  # the residual of Eq. (13), with this law's parameters
            args = (rng.uniform(-1.2, 1.2), rng.uniform(0.5, 4.0), *rng.normal(0, 0.5, 3))
            F = bem_residual(p, *args)
            assert abs(law.residual(*args) - F) <= 1e-10 * (1.0 + abs(F))


def test_non_finite_inputs_give_none(monkeypatch):
    monkeypatch.setenv("BIKEBOT_COMPILE", "python")
    monkeypatch.setattr(eic_compiled, "_CACHE", {})
    p, g = SETS[1]
    law = eic_compiled.compiled_eic(p, g)
    x, ref, t = _samples(1, seed=7)[0]
    for which, k in (("state", 6), ("reference", 9)):
        bad_x, bad_ref = x.copy(), ref.copy()
        (bad_x if which == "state" else bad_ref)[k] = math.nan
        assert law(bad_x, bad_ref, None, t) is None, which


def test_compiling_off_gives_no_compiled_law(monkeypatch):
    monkeypatch.setenv("BIKEBOT_COMPILE", "off")
    monkeypatch.setattr(eic_compiled, "_CACHE", {})
    assert eic_compiled.compiled_eic(P, EicGains()) is None
    assert eic_compiled._CACHE == {}


def test_the_newton_loop_runs_on_the_compiled_residual(monkeypatch):
    """On floats the BEM solve calls the compiled residual, never numpy's
    ``bem_residual`` (the point of the compiled path: no array operations
    per Newton step), and it gives the same root."""
    from bikebot_drake.controllers import eic_laws

    monkeypatch.setenv("BIKEBOT_COMPILE", "python")
    monkeypatch.setattr(eic_compiled, "_CACHE", {})
    p, g = SETS[1]
    law = eic_compiled.compiled_eic(p, g)
    samples = _samples(5, seed=11)
    want = [eic_control(p, g, x, ref, time=t)[0] for x, ref, t in samples]
    calls = []
    generic = eic_laws.bem_residual
    monkeypatch.setattr(eic_laws, "bem_residual", lambda *a: calls.append(a) or generic(*a))
    for (x, ref, t), u in zip(samples, want, strict=True):
        np.testing.assert_allclose(law(x, ref, None, t)[0], u, rtol=1e-10, atol=1e-10)
    assert calls == []

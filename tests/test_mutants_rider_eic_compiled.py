"""The rider's compiled EIC path (rider/eic_compiled.py) built from a cold
cache, against the generic ``rider_eic_control``, for both trunk modes.

mutmut forks each mutant's run from a process whose ``_CACHE`` already holds
the compiled pieces (docs/testing.md, Scores), so a mutant of the code that
builds them is only run when a test empties the cache first; these do."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bikebot_drake.controllers.eic_laws import EicGains
from bikebot_drake.rider import eic as reic
from bikebot_drake.rider import eic_compiled
from bikebot_drake.rider.eic import DIAGNOSTIC_NAMES, RiderBemInfeasibleError, RiderEicLaw, rider_eic_control

P = RiderEicLaw().params
SETS = [(P, EicGains()), (P.replace(m_h=40.0, J_b=2.0), EicGains(a0=150.0, a1=25.0, b1=7.0))]


def _samples(n, seed):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        x = np.zeros(11)
        x[0:2] = rng.uniform(-5.0, 5.0, 2)
        x[2] = rng.uniform(-math.pi, math.pi)
        x[3] = rng.uniform(1.0, 3.5)
        x[4], x[5] = rng.uniform(-0.5, 0.5), rng.uniform(-0.2, 0.2)
        x[6], x[7] = rng.uniform(-0.1, 0.1), rng.uniform(-0.3, 0.3)
        x[8] = rng.uniform(-0.5, 0.5)
        x[9], x[10] = rng.uniform(-0.1, 0.1), rng.uniform(-0.3, 0.3)
        ref = np.zeros(10)
        ref[0:2] = x[0:2] + rng.normal(scale=0.3, size=2)
        ref[2:4] = x[3] * np.array([math.cos(x[2]), math.sin(x[2])]) + rng.normal(scale=0.2, size=2)
        ref[4:] = rng.normal(scale=0.3, size=6)
        out.append((x, ref, rng.uniform(-5.0, 5.0), rng.uniform(0.0, 20.0)))
    return out


@pytest.mark.parametrize("backend", ["python", "auto"])
def test_a_cold_cache_builds_each_trunk_mode_once_equal_to_the_generic_law(backend, monkeypatch):
    monkeypatch.setenv("BIKEBOT_COMPILE", backend)
    monkeypatch.setattr(eic_compiled, "_CACHE", {})
    want = "python" if backend == "python" else "numba"
    for trunk in ("eic", "measured"):
        laws = [eic_compiled.compiled_rider_eic(p, g, trunk) for p, g in SETS]
        assert laws[0].at_root is laws[1].at_root and laws[0].root_args.backend == want
        for (p, g), law in zip(SETS, laws, strict=True):
            compared = 0
            for x, ref, tau, t in _samples(6, seed=int(g.a0) + len(trunk)):
                for guess in (None, np.array([x[6], x[9]])):
                    try:
                        u, tau_h, d = rider_eic_control(
                            p, g, x, ref, trunk=trunk, trunk_torque=tau, guess=guess, time=t
                        )
                    except RiderBemInfeasibleError:
                        continue
                    fu, ftau, fd = law(x, ref, tau, guess, t)
                    np.testing.assert_allclose(fu, u, rtol=1e-9, atol=1e-9)
                    assert ftau == pytest.approx(tau_h, rel=1e-9, abs=1e-9)
                    np.testing.assert_allclose(fd, [d[k] for k in DIAGNOSTIC_NAMES], rtol=1e-9, atol=1e-9)
                    compared += 1
            assert compared >= 6
            rng = np.random.default_rng(1)
            for _ in range(5):
                args = (*rng.normal(0, 0.3, 2), rng.uniform(0.5, 4.0), *rng.normal(0, 0.5, 4))
                np.testing.assert_allclose(
                    law.residual(*args), reic.bem_residual(p, *args), rtol=1e-10, atol=1e-10
                )
    assert sorted(k[1] for k in eic_compiled._CACHE) == ["eic", "measured"]
    assert (
        eic_compiled._CACHE[(eic_compiled._compile.backend(), "eic")]
        is not eic_compiled._CACHE[(eic_compiled._compile.backend(), "measured")]
    )


def test_the_trunk_torque_reaches_the_measured_mode(monkeypatch):
    """With the trunk measured, the rider's torque enters Eq. (9): another
    torque, another equilibrium and steering."""
    monkeypatch.setenv("BIKEBOT_COMPILE", "python")
    monkeypatch.setattr(eic_compiled, "_CACHE", {})
    law = eic_compiled.compiled_rider_eic(*SETS[0], "measured")
    x, ref, _, t = _samples(1, seed=4)[0]
    a, b = law(x, ref, 0.0, None, t), law(x, ref, 3.0, None, t)
    assert not np.allclose(a[2], b[2])
    for tau, out in ((0.0, a), (3.0, b)):
        u, tau_h, d = rider_eic_control(*SETS[0], x, ref, trunk="measured", trunk_torque=tau, time=t)
        np.testing.assert_allclose(out[0], u, rtol=1e-9, atol=1e-9)


def test_non_finite_inputs_give_none_and_the_newton_loop_is_the_compiled_one(monkeypatch):
    monkeypatch.setenv("BIKEBOT_COMPILE", "python")
    monkeypatch.setattr(eic_compiled, "_CACHE", {})
    p, g = SETS[1]
    law = eic_compiled.compiled_rider_eic(p, g, "measured")
    x, ref, tau, t = _samples(1, seed=9)[0]
    for which in ("state", "reference", "tau"):
        bx, br, bt = x.copy(), ref.copy(), tau
        if which == "state":
            bx[9] = math.nan
        elif which == "reference":
            br[8] = math.nan
        else:
            bt = math.nan
        assert law(bx, br, bt, None, t) is None, which
    calls = []
    generic = reic.bem_residual
    monkeypatch.setattr(reic, "bem_residual", lambda *a: calls.append(a) or generic(*a))
    law(x, ref, tau, None, t)
    assert calls == []


def test_an_infeasible_equilibrium_raises_with_its_time_on_both_paths(monkeypatch):
    monkeypatch.setenv("BIKEBOT_COMPILE", "python")
    monkeypatch.setattr(eic_compiled, "_CACHE", {})
    p, g = SETS[0]
    law = eic_compiled.compiled_rider_eic(p, g, "measured")
    x, ref, _, _ = _samples(1, seed=2)[0]
    tau = 400.0  # a trunk torque no lean of the trunk within 90 deg can balance
    with pytest.raises(RiderBemInfeasibleError) as generic:
        rider_eic_control(p, g, x, ref, trunk="measured", trunk_torque=tau, time=7.25)
    with pytest.raises(RiderBemInfeasibleError) as compiled:
        law(x, ref, tau, None, 7.25)
    assert compiled.value.time == generic.value.time == 7.25


def test_compiling_off_gives_no_compiled_law(monkeypatch):
    monkeypatch.setenv("BIKEBOT_COMPILE", "off")
    monkeypatch.setattr(eic_compiled, "_CACHE", {})
    assert eic_compiled.compiled_rider_eic(*SETS[0], "eic") is None and eic_compiled._CACHE == {}

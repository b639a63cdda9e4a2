"""The gyro law's compiled float path (controllers/gyro_compiled.py) built
from a cold cache, against the generic ``GyroLaw.control``.

mutmut forks each mutant's run from a process whose ``_CACHE`` already holds
the generated function (docs/testing.md, Scores), so a mutant of the code
that builds it is only run when a test empties the cache first; these do,
for the generated Python and for numba."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bikebot_drake._compile import CompiledDomainError
from bikebot_drake.controllers import gyro_compiled
from bikebot_drake.controllers.eic_laws import DIAGNOSTIC_NAMES
from bikebot_drake.controllers.gyro import GyroLaw
from bikebot_drake.controllers.gyro_laws import OrbitGains
from bikebot_drake.params import BikebotParams

P = BikebotParams()


def _args(rng, mode):
    """One sample in ``mode``: a state at speed with the pivot inside its
    stops, a reference, the EIC law's actuation and diagnostics, the mode's
    entry time and the previous pivot rate (each scalar input its own value,
    so that a swapped or dropped one changes the result)."""
    x = rng.uniform(-1.0, 1.0, 9)
    x[3] = rng.uniform(0.5, 3.0)
    x[4] *= 0.1
    x[5] *= 0.5 * P.steer_max
    x[8] *= 0.5 * P.phi_w_max
    ref = rng.normal(size=10)
    eic_u, eic_d = rng.normal(size=3), rng.normal(size=len(DIAGNOSTIC_NAMES))
    t = rng.uniform(5.0, 20.0)
    return x, ref, eic_u, eic_d, float(mode), t - rng.uniform(0.1, 4.0), t, rng.normal()


def _laws():
    return [
        GyroLaw(moving_law="Cbar", period=0.01, orbit=OrbitGains(amplitude=math.radians(1.5))),
        GyroLaw(moving_law="C", period=None, pivot_servo=False),
    ]


@pytest.mark.parametrize("backend", ["python", "auto"])
def test_a_cold_cache_builds_control_once_and_it_equals_the_generic_control(backend, monkeypatch):
    monkeypatch.setenv("BIKEBOT_COMPILE", backend)
    monkeypatch.setattr(gyro_compiled, "_CACHE", {})
    rng = np.random.default_rng(13)
    fns = []
    for law in _laws():
        fast = gyro_compiled.compiled_gyro(law)
        assert fast.fn.backend == ("python" if backend == "python" else "numba")
        fns.append(fast.fn)
        for mode in (0, 1, 2) * 4:
            args = _args(rng, mode)
            with np.errstate(all="ignore"):
                u, d = law.control(*args)
            fu, fd = fast(*args)
            assert fu.shape == (3,) and fd.shape == (len(d),)
            np.testing.assert_allclose(fu, np.asarray(u, float), rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(fd, np.asarray(d, float), rtol=1e-12, atol=1e-12)
        # the same configuration again: the same generated function
        assert gyro_compiled.compiled_gyro(law).fn is fast.fn
    assert fns[0] is not fns[1] and len(gyro_compiled._CACHE) == 2


def test_a_non_finite_input_gives_none_from_a_cold_cache(monkeypatch):
    monkeypatch.setenv("BIKEBOT_COMPILE", "python")
    monkeypatch.setattr(gyro_compiled, "_CACHE", {})
    law = _laws()[0]
    fast = gyro_compiled.compiled_gyro(law)
    args = _args(np.random.default_rng(3), 1)
    assert fast(*args) is not None
    for k in range(8):  # each input, arrays and scalars
        bad = [a.copy() if isinstance(a, np.ndarray) else a for a in args]
        if isinstance(bad[k], np.ndarray):
            bad[k][-1] = math.nan
        else:
            bad[k] = math.nan
        if k == 4:  # the generated Python rounds the mode before its finite check
            with pytest.raises(CompiledDomainError):  # which GyroLaw._float_control takes as None
                fast(*bad)
            continue
        assert fast(*bad) is None, k


def test_compiling_off_gives_no_compiled_control(monkeypatch):
    monkeypatch.setenv("BIKEBOT_COMPILE", "off")
    monkeypatch.setattr(gyro_compiled, "_CACHE", {})
    assert gyro_compiled.compiled_gyro(_laws()[0]) is None
    assert gyro_compiled._CACHE == {}

"""The supervisor's compiled float path (controllers/supervisor_compiled.py)
built from a cold cache, against the generic ``SupervisorLaw.step``.

mutmut forks each mutant's run from a process whose ``_CACHE`` already holds
the generated function (docs/testing.md, Scores), so a mutant of the code
that builds it is only run when a test empties the cache first; these do,
for the generated Python and for numba."""

from __future__ import annotations

import numpy as np
import pytest

from bikebot_drake.controllers import supervisor_compiled
from bikebot_drake.controllers.supervisor import MOVING, STATIONARY, TRANSITION, SupervisorLaw, SwitchConfig

CFG = SwitchConfig(v1=1.2, v2=1.9, transition=2.5, band=0.05)


def _samples():
    """(t, memory, state) reaching every switch: the speeds on either side
    of each threshold of the band, each mode armed and not, timers before
    and after the transition time."""
    rng = np.random.default_rng(5)
    out = []
    for mode in (STATIONARY, MOVING, TRANSITION):
        for speed in (0.0, 0.5, 1.1, 1.3, 1.93, 2.0, 3.0):
            for armed in (0.0, 1.0):
                for waited in (1.0, 3.0):
                    x = rng.normal(size=9)
                    x[3] = speed
                    t = 10.0 + rng.uniform()
                    out.append((t, np.array([float(mode), t - waited, armed]), x))
    return out


@pytest.mark.parametrize("backend", ["python", "auto"])
def test_a_cold_cache_builds_the_step_once_and_it_equals_the_generic_step(backend, monkeypatch):
    monkeypatch.setenv("BIKEBOT_COMPILE", backend)
    monkeypatch.setattr(supervisor_compiled, "_CACHE", {})
    law = SupervisorLaw(CFG)
    fast = supervisor_compiled.compiled_supervisor(law)
    assert fast.fn.backend == ("python" if backend == "python" else "numba")
    changed = set()
    for t, memory, x in _samples():
        new, since, armed = law.step(t, memory, x)
        out = fast(t, memory, x)
        assert out.tolist() == [float(new), float(since), float(armed)]
        changed.add((int(memory[0]), int(new)))
    assert {(0, 1), (1, 2), (2, 0), (2, 1)} <= changed  # the samples do switch
    # a second law of the same configuration reuses the generated function
    again = supervisor_compiled.compiled_supervisor(SupervisorLaw(CFG))
    assert again.fn is fast.fn and len(supervisor_compiled._CACHE) == 1
    # another configuration is another function, with its own thresholds
    other = SupervisorLaw(SwitchConfig(v1=0.4, v2=0.6, transition=0.5, band=0.0))
    assert supervisor_compiled.compiled_supervisor(other).fn is not fast.fn
    t, memory, x = next(s for s in _samples() if s[1][0] == STATIONARY and s[2][3] == 1.1)
    assert law.step(t, memory, x)[0] == STATIONARY  # below v1* = 1.2 m/s, above 0.4 m/s
    assert supervisor_compiled.compiled_supervisor(other)(t, memory, x)[0] == MOVING


def test_a_non_finite_input_gives_none_from_a_cold_cache(monkeypatch):
    monkeypatch.setenv("BIKEBOT_COMPILE", "python")
    monkeypatch.setattr(supervisor_compiled, "_CACHE", {})
    fast = supervisor_compiled.compiled_supervisor(SupervisorLaw(CFG))
    t, memory, x = _samples()[0]
    for where in ("t", "memory", "x"):
        args = {"t": t, "memory": memory.copy(), "x": x.copy()}
        if where == "t":
            args["t"] = np.nan
        else:
            args[where][1] = np.inf
        assert fast(args["t"], args["memory"], args["x"]) is None, where


def test_compiling_off_gives_no_compiled_step(monkeypatch):
    monkeypatch.setenv("BIKEBOT_COMPILE", "off")
    monkeypatch.setattr(supervisor_compiled, "_CACHE", {})
    assert supervisor_compiled.compiled_supervisor(SupervisorLaw(CFG)) is None
    assert supervisor_compiled._CACHE == {}

"""The supervisor's compiled float path (issue 12): the same function, traced.

One float sample of :class:`~bikebot_drake.controllers.supervisor.SupervisorLaw`
is :meth:`SupervisorLaw.step
<bikebot_drake.controllers.supervisor.SupervisorLaw.step>` (the rounded
mode, :func:`~bikebot_drake.controllers.supervisor.switch_rule` and the
time stamp of a switch, all selections by ``where``). Here ``step`` is
called once on :class:`~bikebot_drake._compile.Traced` inputs (the time,
the memory and the state) and compiled as one scalar function that writes
the new memory; nothing is restated.

The switch's thresholds (:class:`~bikebot_drake.controllers.supervisor.SwitchConfig`)
are constants of the trace, as the gyro law's gains are
(:mod:`.gyro_compiled`): one configuration is one generated function,
whose numba machine code is cached on disk by the source's hash.
"""

from __future__ import annotations

import numpy as np

from bikebot_drake import _compile

#: Generated functions by source text (one per configuration and backend).
_CACHE: dict = {}


def _trace(law):
    from bikebot_drake.controllers.supervisor import MODE_VECTOR_NAMES
    from bikebot_drake.plant.bikebot import STATE_NAMES

    tape = _compile.Tape()
    (t,) = tape.inputs("t", 1)
    memory, x = tape.inputs("m", len(MODE_VECTOR_NAMES)), tape.inputs("x", len(STATE_NAMES))
    return tape, list(law.step(t, memory, x))


class CompiledSupervisor:
    """``self(time, memory, state)`` -> the new memory (3,) as a float
    array, or None when an input is not finite (the caller then runs the
    generic path). Build with :func:`compiled_supervisor`."""

    def __init__(self, fn):
        self.fn = fn

    def __call__(self, time, memory, state):
        out = np.empty(self.fn.n_out)
        if self.fn(np.array((time,)), memory, state, out) != 1.0:
            return None
        return out


def compiled_supervisor(law) -> CompiledSupervisor | None:
    """The compiled ``law.step`` on floats, or None with
    BIKEBOT_COMPILE=off. Traced once per law object; the generated
    function is compiled once per process and configuration."""
    if not _compile.enabled():
        return None
    backend = _compile.backend()
    tape, outputs = _trace(law)
    source = _compile.emit_source(
        "SupervisorLaw_step", tape, ["t", "m", "x"], outputs, checked=range(3), into=True
    )
    key = (backend, source)
    if key not in _CACHE:
        _CACHE[key] = _compile.CompiledFunction(
            "SupervisorLaw_step", source, len(outputs), backend == "numba", True
        )
    return CompiledSupervisor(_CACHE[key])

"""The gyro law's compiled float path (issue 12): the same function, traced.

One float sample of :class:`~bikebot_drake.controllers.gyro.GyroLaw` is
:meth:`GyroLaw.control <bikebot_drake.controllers.gyro.GyroLaw.control>`
(the moving law C or C-bar, the stationary orbital law, the transition's
steering, the pivot-rate limiter and the diagnostics, all chosen by
``where`` on the mode). Here ``control`` is called once on
:class:`~bikebot_drake._compile.Traced` inputs (the state, the reference,
the EIC law's actuation and diagnostics, and the mode, the time it was
entered, the time and the previous pivot rate) and compiled as one scalar
function; nothing is restated.

The law's parameters and gains are constants of the trace, not inputs:
its design quantities (the orbital gains kappa_1, kappa_2 from the orbit's
design, :func:`~bikebot_drake.controllers.gyro_laws.orbit_inertia`) are
computed from them with Python floats and branches, so one law
configuration is one generated function (numba's machine code is cached on
disk by the source's hash, as for every compiled function; the analysis
batch of :mod:`bikebot_drake.analysis.roa_compiled` traces ``control`` the
same way, at its fixed inputs).
"""

from __future__ import annotations

import numpy as np

from bikebot_drake import _compile

#: Generated functions by source text (one per law configuration and backend).
_CACHE: dict = {}
_SCALARS = 4  # mode, since (s), t (s), the previous pivot rate (rad/s)


def _trace(law):
    from bikebot_drake.controllers.eic_laws import DIAGNOSTIC_NAMES

    tape = _compile.Tape()
    x, ref = tape.inputs("x", 9), tape.inputs("ref", 10)
    eic_u, eic_d = tape.inputs("eic_u", 3), tape.inputs("eic_d", len(DIAGNOSTIC_NAMES))
    mode, since, t, prev = tape.inputs("s", _SCALARS)
    u, d = law.control(x, ref, eic_u, eic_d, mode, since, t, prev)
    return tape, [*u, *d]


class CompiledGyro:
    """``self(x, ref, eic_u, eic_d, mode, since, t, prev)`` -> (actuation
    (3,), diagnostics (8,)) as float arrays, or None when an input is not
    finite (the caller then runs the generic path, which has numpy's NaN
    semantics). Build with :func:`compiled_gyro`."""

    def __init__(self, fn):
        self.fn = fn

    def __call__(self, x, ref, eic_u, eic_d, mode, since, t, prev):
        out = np.empty(self.fn.n_out)
        if self.fn(x, ref, eic_u, eic_d, np.array((mode, since, t, prev)), out) != 1.0:
            return None
        return out[:3], out[3:]


def compiled_gyro(law) -> CompiledGyro | None:
    """The compiled ``law.control`` on floats, or None with
    BIKEBOT_COMPILE=off. Traced once per law object (about 0.1 s); the
    generated function is compiled once per process and configuration."""
    if not _compile.enabled():
        return None
    backend = _compile.backend()
    tape, outputs = _trace(law)
    args = ["x", "ref", "eic_u", "eic_d", "s"]
    source = _compile.emit_source("GyroLaw_control", tape, args, outputs, checked=range(5), into=True)
    key = (backend, source)
    if key not in _CACHE:
        _CACHE[key] = _compile.CompiledFunction(
            "GyroLaw_control", source, len(outputs), backend == "numba", True
        )
    return CompiledGyro(_CACHE[key])

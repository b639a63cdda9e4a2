"""The EIC law's compiled float path (issue 12): the same functions, traced.

One float evaluation of controller C (:func:`~.eic_laws.eic_control` with
the riderless subsystem) is three compiled pieces and the one Newton loop:

1. ``root_args(state, reference)``: the arguments of Eq. (13) at tau = 0,
   (v, psi', u_psi^ext, phi_w), and a finite flag for the inputs;
2. :func:`~.eic_laws.solve_bem` on floats, its Newton loop calling
   ``residual``, :func:`~.eic_laws.bem_residual` compiled;
3. ``at_root(state, reference, phi_0)``: the actuation and the diagnostics
   of :func:`~.eic_laws.eic_output` given the root.

Pieces 1 and 3 come from one trace of :meth:`RiderlessInternal.law
<.eic_laws.RiderlessInternal.law>` and :func:`~.eic_laws.eic_output` on
:class:`~bikebot_drake._compile.Traced` inputs, with ``solve`` recording
its arguments (piece 1) and returning a traced input phi_0 (piece 3):
nothing is restated. Parameters and
gains are arguments of the compiled functions, so one compilation per
process serves every parameter set.
"""

from __future__ import annotations

from bikebot_drake import _compile
from bikebot_drake.controllers.eic_laws import (
    DIAGNOSTIC_NAMES,
    RIDERLESS,
    EicGains,
    bem_residual,
    eic_output,
    solve_bem,
)
from bikebot_drake.params import BikebotParams

_CACHE: dict = {}


def _build(backend: str):
    tape = _compile.Tape()
    P, p_names = _compile.symbolic_record(tape, BikebotParams(), "p")
    G, g_names = _compile.symbolic_record(tape, EicGains(), "g")
    x, r = tape.inputs("x", 9), tape.inputs("ref", 10)
    (phi_0,) = tape.inputs("phi_0", 1)
    recorded = []

    def solve(*args):
        recorded.extend(args)
        return phi_0

    u_r, u_psi_ext, u_psi, diag = RIDERLESS.law(P, G, x, r, None, None, solve=solve)
    actuation, diagnostics = eic_output(P, x, r, u_r, u_psi_ext, u_psi, diag)
    F = bem_residual(P, *tape.inputs("bem", 5))
    compile_ = _compile.compile_traced
    root_args = compile_("eic_root_args", tape, ["x", "ref", "g", "p"], recorded, checked=(0, 1))
    outputs = [*actuation, *(diagnostics[k] for k in DIAGNOSTIC_NAMES)]
    at_root = compile_("eic_at_root", tape, ["x", "ref", "phi_0", "g", "p"], outputs)
    residual = compile_("bem_residual", tape, ["bem", "p"], [F])
    return root_args, at_root, residual, p_names, g_names


class CompiledEic:
    """Controller C on floats, compiled: ``self(state, reference, guess,
    time)`` -> (actuation tuple, diagnostics tuple in DIAGNOSTIC_NAMES
    order), or None when the inputs are not finite (the caller's generic
    path then raises its typed error). Build with :func:`compiled_eic`."""

    def __init__(self, p: BikebotParams, gains: EicGains, pieces):
        self.root_args, self.at_root, residual, p_names, g_names = pieces
        self.p = p
        self.p_values = _compile.record_values(p, p_names)
        self.g_values = _compile.record_values(gains, g_names)
        pv = self.p_values
        self.residual = lambda roll, v, w, u, pw: residual((roll, v, w, u, pw), pv)[0]

    def __call__(self, state, reference, guess, time):
        finite, v, w, u, pw = self.root_args(state, reference, self.g_values, self.p_values)
        if finite != 1.0:
            return None
        phi_0 = solve_bem(self.p, v, w, u, pw, guess=guess, time=time, residual=self.residual)
        out = self.at_root(state, reference, (phi_0,), self.g_values, self.p_values)
        return out[:3], out[3:]


def compiled_eic(p: BikebotParams, gains: EicGains) -> CompiledEic | None:
    """The compiled riderless controller C for ``p`` and ``gains``, or None
    with BIKEBOT_COMPILE=off. Traced and compiled once per process and
    backend."""
    if not _compile.enabled():
        return None
    which = _compile.backend()
    if which not in _CACHE:
        _CACHE[which] = _build(which)
    return CompiledEic(p, gains, _CACHE[which])

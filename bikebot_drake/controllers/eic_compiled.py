"""The EIC law's compiled float path (issue 12): the same functions, traced.

One float evaluation of controller C (:func:`~.eic_laws.eic_control` with
the riderless subsystem) is three compiled pieces and the one Newton loop:

1. ``root_args(state, reference)``: the arguments of Eq. (13) at tau = 0,
   (v, psi', u_psi^ext, phi_w), and a finite flag for the inputs;
2. :func:`~.eic_laws.solve_bem` on floats, its Newton loop calling
   ``residual``, :func:`~.eic_laws.bem_residual` compiled; with numba the
   loop itself is compiled too (``newton``: :func:`~.eic_laws._newton`'s
   own text rewritten by :func:`bikebot_drake._compile.ops_loop_source`,
   one call a sample instead of seven residual calls from Python);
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
    _newton,
    bem_residual,
    eic_output,
    solve_bem,
)
from bikebot_drake.params import BikebotParams

_CACHE: dict = {}
_NEWTON: dict = {}  # the compiled Newton loop's module (numba)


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


def _newton_source(residual, p_names) -> str:
    """The module that runs :func:`~.eic_laws._newton` compiled on floats:
    the compiled residual's source, :data:`~bikebot_drake._compile.FLOAT_OPS_SOURCE`,
    the loop's own text (:func:`~bikebot_drake._compile.ops_loop_source`)
    calling the residual, and ``bem_newton(x0, v, w, u, pw, p)``, which
    calls the loop with solve_bem's arguments (one float each)."""
    return "\n\n".join(
        [
            "import math\n",
            residual.source,
            _compile.FLOAT_OPS_SOURCE,
            _compile.ops_loop_source(_newton, "bem_newton_loop", p_names, {"residual": "_bem_res"}),
            "def _bem_res(r, v, w, u, pw, p):\n    return bem_residual((r, v, w, u, pw), p)[0]\n",
            "def bem_newton(x0, v, w, u, pw, p):\n    return bem_newton_loop(x0, (v, w, u, pw, p), p)\n",
        ]
    )


def _newton_module(pieces):
    """The compiled Newton loop's module (numba only), once per process."""
    if not _NEWTON:
        residual, p_names = pieces[2], pieces[3]
        source = _newton_source(residual, p_names)
        entries = [line[4:].split("(")[0] for line in source.splitlines() if line.startswith("def ")]
        _NEWTON["module"] = _compile.compile_module("eic_newton", source, entries)
    return _NEWTON["module"]


class CompiledEic:
    """Controller C on floats, compiled: ``self(state, reference, guess,
    time)`` -> (actuation tuple, diagnostics tuple in DIAGNOSTIC_NAMES
    order), or None when the inputs are not finite (the caller's generic
    path then raises its typed error). Build with :func:`compiled_eic`."""

    def __init__(self, p: BikebotParams, gains: EicGains, pieces):
        self.root_args, self.at_root, residual, p_names, g_names = pieces
        # their own callables (numba's dispatchers): no wrapper frame, 100 samples a simulated second
        self._root_args, self._at_root = self.root_args.call, self.at_root.call
        self.p = p
        self.p_values = _compile.record_values(p, p_names)
        self.g_values = _compile.record_values(gains, g_names)
        pv = self.p_values
        self.residual = lambda roll, v, w, u, pw: residual((roll, v, w, u, pw), pv)[0]
        self.newton = None
        if residual.backend == "numba":
            loop = _newton_module(pieces).bem_newton
            self.newton = lambda x0, v, w, u, pw: loop(x0, v, w, u, pw, pv)

    def __call__(self, state, reference, guess, time):
        finite, v, w, u, pw = self._root_args(state, reference, self.g_values, self.p_values)
        if finite != 1.0:
            return None
        phi_0 = solve_bem(
            self.p, v, w, u, pw, guess=guess, time=time, residual=self.residual, newton=self.newton
        )
        out = self._at_root(state, reference, (phi_0,), self.g_values, self.p_values)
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

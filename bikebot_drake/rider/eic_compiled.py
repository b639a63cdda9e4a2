"""The rider's EIC law on the compiled float path (issue 12): the same
functions, traced, as :mod:`bikebot_drake.controllers.eic_compiled` does
for the riderless law.

One float evaluation of :func:`~bikebot_drake.rider.eic.rider_eic_control`
is three compiled pieces and the rider's Newton loop:

1. ``root_args(state, reference, trunk_torque)``: the arguments of Eq. (9)
   at tau = 0, (v, psi', u_psi^ext, tau_h of the BEM, phi_w), and a finite
   flag for the inputs;
2. :func:`~bikebot_drake.rider.eic.solve_bem` on floats, its Newton loop
   (the 2x2 system, every start) calling ``residual``,
   :func:`~bikebot_drake.rider.eic.bem_residual` compiled;
3. ``at_root(state, reference, trunk_torque, q_0)``: the actuation, tau_h
   and the diagnostics (:data:`~bikebot_drake.rider.eic.DIAGNOSTIC_NAMES`)
   of :func:`~bikebot_drake.controllers.eic_laws.eic_output` given the
   root.

Pieces 1 and 3 come from one trace of :meth:`RiderInternal.law
<bikebot_drake.rider.eic.RiderInternal.law>` and ``eic_output`` with
``solve`` recording its arguments and returning a traced q_0; the
parameters, gains and the measured trunk torque are traced inputs, so one
compilation per trunk mode serves every parameter set.
"""

from __future__ import annotations

import numpy as np

from bikebot_drake import _compile
from bikebot_drake.controllers.eic_laws import EicGains, eic_output
from bikebot_drake.params import BikebotParams
from bikebot_drake.rider.eic import DIAGNOSTIC_NAMES, RiderInternal, bem_residual, solve_bem
from bikebot_drake.rider.equations import STATE_NAMES

_CACHE: dict = {}


def _build(trunk: str):
    tape = _compile.Tape()
    P, p_names = _compile.symbolic_record(tape, BikebotParams(), "p")
    G, g_names = _compile.symbolic_record(tape, EicGains(), "g")
    x, r = tape.inputs("x", len(STATE_NAMES)), tape.inputs("ref", 10)
    (tau,) = tape.inputs("tau", 1)
    q_0 = tape.inputs("q_0", 2)
    recorded = []

    def solve(*args):
        recorded.extend(args)
        return q_0

    u_r, u_psi_ext, u_psi, diag = RiderInternal(trunk, tau).law(P, G, x, r, None, None, solve=solve)
    actuation, diagnostics = eic_output(P, x, r, u_r, u_psi_ext, u_psi, diag)
    F = bem_residual(P, *tape.inputs("bem", 7))
    compile_ = _compile.compile_traced
    root_args = compile_("rider_root_args", tape, ["x", "ref", "tau", "g", "p"], recorded, checked=(0, 1, 2))
    outputs = [*actuation, diagnostics["trunk_torque"], *(diagnostics[k] for k in DIAGNOSTIC_NAMES)]
    at_root = compile_(f"rider_at_root_{trunk}", tape, ["x", "ref", "tau", "q_0", "g", "p"], outputs)
    residual = compile_("rider_bem_residual", tape, ["bem", "p"], list(F))
    return root_args, at_root, residual, p_names, g_names


class CompiledRiderEic:
    """The rider's EIC law on floats, compiled: ``self(state, reference,
    trunk_torque, guess, time)`` -> (actuation (3,), tau_h, diagnostics
    (DIAGNOSTIC_NAMES)), or None when an input is not finite (the caller's
    generic path then raises its typed error). Build with
    :func:`compiled_rider_eic`."""

    def __init__(self, p: BikebotParams, gains: EicGains, pieces):
        self.root_args, self.at_root, residual, p_names, g_names = pieces
        self.p = p
        self.p_values = pv = _compile.record_values(p, p_names)
        self.g_values = _compile.record_values(gains, g_names)
        self.residual = lambda *a: np.array(residual(a, pv))

    def __call__(self, state, reference, trunk_torque, guess, time):
        tau = np.array([trunk_torque], float)
        finite, v, w, u, tau_bem, pw = self.root_args(state, reference, tau, self.g_values, self.p_values)
        if finite != 1.0:
            return None
        q_0 = solve_bem(self.p, v, w, u, tau_bem, pw, guess=guess, time=time, residual=self.residual)
        out = self.at_root(state, reference, tau, q_0, self.g_values, self.p_values)
        return np.array(out[:3]), out[3], np.array(out[4:])


def compiled_rider_eic(p: BikebotParams, gains: EicGains, trunk: str) -> CompiledRiderEic | None:
    """The compiled rider EIC law for ``p``, ``gains`` and the trunk mode,
    or None with BIKEBOT_COMPILE=off. Traced and compiled once per process,
    backend and trunk mode."""
    if not _compile.enabled():
        return None
    key = (_compile.backend(), trunk)
    if key not in _CACHE:
        _CACHE[key] = _build(trunk)
    return CompiledRiderEic(p, gains, _CACHE[key])

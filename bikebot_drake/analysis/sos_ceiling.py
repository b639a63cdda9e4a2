"""What the polynomial model alone allows (issue 14): the largest set of a
quadratic V shaped to the roll/roll-rate slice on the EIC loop's Taylor
polynomial of a given degree, with no remainder. A rigorous certificate of
that V class adds the remainder to the same conditions, so it can certify
no more than this: the figure is an upper bound of such certificates, an
estimate of the model, not a certificate of the loop.
"""

from __future__ import annotations

import math
import time

from pydrake.solvers import MathematicalProgram

from bikebot_drake.analysis import sos


def taylor_ceiling(cfg, *, degree: int = 3, iterations: int = 2, taylor=None, log=None) -> dict:
    """The bilinear alternation of :func:`sos.optimise_quadratic_V` (from
    the Lyapunov P of the exact linear part, ``iterations`` V steps) on the
    Taylor polynomial of degree ``degree`` of :func:`sos.eic_line_field` at
    ``cfg.speed``, no remainder, slice (roll, roll rate). The steering-rate
    limit is not imposed in the search (its bound on the final set is
    reported: the SOS bound of the command's polynomial, multiplier of
    degree ``degree`` - 1 rounded up to even).

    Args:
        degree: of the Taylor model: 3 (the alternation's degree-2 multipliers
            cannot take the degree-6 dV/dt of a quintic; :func:`margins_on_model`).
        iterations: V steps (>= 0).
        taylor: (exps, coef, residual) of :func:`sos.taylor_polynomials` of
            that degree, if already computed.

    Returns:
        a dict: per step (history) eps and the slice's roll (deg) and roll-rate
        (deg/s) half-widths; the best's, its steering-rate command bound
        (rad/s), P, the Taylor model's seconds and the search's (wall, CPU).
    """
    if degree != 3:
        # on T5, dV/dt has degree 6 and the alternation's degree-2 multiplier cannot balance its
        # top part: Drake refuses the program as trivially infeasible (measured); see margins_on_model
        raise ValueError(
            f"degree {degree!r}: the alternation runs on the Taylor cubic only (3); "
            "margins_on_model takes higher degrees"
        )
    if not (isinstance(iterations, int) and iterations >= 0):
        raise ValueError(f"iterations {iterations!r}: must be an integer >= 0 (V steps)")
    wall, cpu = time.perf_counter(), time.process_time()
    field, scale = sos.eic_line_field(cfg)
    exps, coef, resid = sos.taylor_polynomials(field, 8, degree) if taylor is None else taylor
    taylor_wall, taylor_cpu = time.perf_counter() - wall, time.process_time() - cpu
    prog = MathematicalProgram()
    z = list(prog.NewIndeterminates(8, "z"))
    f = [sos.to_polynomial(exps, coef[i], z) for i in range(8)]
    cmd = sos.to_polynomial(exps, coef[8], z)
    P0 = sos.quadratic_lyapunov(coef[:8, :8])
    deg = lambda w: (math.degrees(w[0] * scale[6]), math.degrees(w[1] * scale[7]))  # noqa: E731
    P, history = sos.optimise_quadratic_V(f, z, P0, (6, 7), iterations=iterations, log=log)
    out = {"degree": degree, "iterations": iterations, "taylor_solve_residual": resid,
           "history": [{**h, "roll_halfwidth_deg": deg(h["halfwidths"])[0],
                        "roll_rate_halfwidth_deg_s": deg(h["halfwidths"])[1]} for h in history],
           "taylor_seconds": taylor_wall, "taylor_cpu_seconds": taylor_cpu}  # fmt: skip
    if P is not None:
        w = sos.slice_halfwidths(P, 1.0, (6, 7))
        sig = 2 * math.ceil((degree - 1) / 2)
        hi, _ = sos.bound_on_set(cmd, z, P, 1.0, sigma_degree=sig)
        lo, _ = sos.bound_on_set(-cmd, z, P, 1.0, sigma_degree=sig)
        out.update(P=P.tolist(), roll_halfwidth_deg=deg(w)[0], roll_rate_halfwidth_deg_s=deg(w)[1],
                   steer_rate_command_bound=max(hi, lo))  # fmt: skip
    out["seconds"] = time.perf_counter() - wall - taylor_wall
    out["cpu_seconds"] = time.process_time() - cpu - taylor_cpu
    return out


def margins_on_model(cfg, P, levels, *, degree: int = 5, lam_degree: int = 4, taylor=None, log=None) -> list:
    """The margin eps of the multiplier step (:func:`sos.multiplier_step`,
    multiplier of degree ``lam_degree``) for V = z'Pz at each of ``levels``
    on the Taylor polynomial of degree ``degree`` of the EIC loop, no
    remainder: eps > 0 says dV/dt <= -eps z'z on {z'Pz <= level} for that
    polynomial model (not for the loop).

    Returns:
        per level a dict: level, eps, roll and roll-rate half-widths of its
        slice (deg, deg/s), seconds (wall) and cpu_seconds.
    """
    if not (isinstance(lam_degree, int) and lam_degree >= 0 and lam_degree % 2 == 0):
        raise ValueError(f"lam_degree {lam_degree!r}: must be an even integer >= 0 (an SOS multiplier)")
    field, scale = sos.eic_line_field(cfg)
    exps, coef, _ = sos.taylor_polynomials(field, 8, degree) if taylor is None else taylor
    prog = MathematicalProgram()
    z = list(prog.NewIndeterminates(8, "z"))
    f = [sos.to_polynomial(exps, coef[i], z) for i in range(8)]
    out = []
    for s in levels:
        wall, cpu = time.perf_counter(), time.process_time()
        try:
            eps, _ = sos.multiplier_step(f, z, P / s, lam_degree=lam_degree)
        except RuntimeError as e:  # a program Drake refuses before solving
            eps = f"refused: {e}"
        w = sos.slice_halfwidths(P, s, (6, 7))
        out.append({"level": float(s), "eps": eps, "roll_halfwidth_deg": math.degrees(w[0] * scale[6]),
                    "roll_rate_halfwidth_deg_s": math.degrees(w[1] * scale[7]),
                    "seconds": time.perf_counter() - wall,
                    "cpu_seconds": time.process_time() - cpu})  # fmt: skip
        if log:
            log(out[-1])
    return out

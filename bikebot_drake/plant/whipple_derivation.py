"""Kane's-method derivation of the Whipple-Carvallo bicycle with a gimballed
flywheel and a rear hub drive; writes :mod:`bikebot_drake.plant.whipple_generated`.

Needs sympy (a dev dependency); the package never imports this module at
run time. Regenerate with::

    python -m bikebot_drake.plant.whipple_derivation  # rewrites whipple_generated.py

The bicycle is the one of sympy's own benchmark test
(sympy/physics/mechanics/tests/test_kane3.py, ported from Autolev and
validated there against Meijaard et al. 2007): four rigid bodies (rear
frame with rider, fork and handlebar, two knife-edge wheels), rolling
without slip, coordinates q = (yaw q1, lean q2, pitch q4, steer q5) and
speeds u1..u6 (yaw, lean, rear wheel spin relative to the frame, pitch,
steer, front wheel spin). The independent speeds are (lean u2, rear wheel
u3, steer u5); yaw, pitch and front-wheel rates follow from the three
nonholonomic constraints (front contact velocity zero). Its parameters are
the geometric ones of that port (wheel radii, steer-axis frame lengths,
mass centres along and normal to the steer axis);
:func:`bikebot_drake.plant.whipple.geometric_parameters` maps the
benchmark's Table 1 onto them.

Additions, and the conventions that make them match this project:

- Yaw is about the downward vertical (the port's N.z is up, so the yaw axis
  is -N.z): positive yaw turns right, as in the riderless plant. Lean and
  steer are positive to the right, as in Meijaard 2007.
- A flywheel on a gimbal fixed to the rear frame: pivot axis the rear
  frame's lateral (right, -Frame.y) axis, spin axis the rear frame's
  downward vertical at pivot 0, spin ``omega_s`` constant relative to the
  gimbal (the spin motor holds it), pivot rate ``pivot_rate`` prescribed
  (the pivot servo of Remark 1). The flywheel is a thin disc: spin inertia
  I_z, transverse I_z / 2 (as Eq. 12's J_t). Its mass is part of the rear
  frame's, so only its rotational inertia is added. As in Eq. (11), the
  pivot's angular acceleration is left out (the transverse inertia times
  phi_w'' about the pivot axis is at most I_z/2 gamma_w^max = 0.11 N m).
  With these signs a positive pivot rate gives the roll torque -I_z omega_s
  cos(phi_w) phi_w', the leading term of Eq. (11).
- A rear hub torque ``T_r`` between rear frame and rear wheel (positive
  drives forward) and a steer torque ``T_s`` between rear frame and fork
  (positive steers right).

Output: for the six speeds ordered (u2, u3, u5 | u1, u4, u6), the 6 x 6
mass matrix M(q) and forcing F(q, u) of M u' = F (top three rows Kane's
equations, bottom three the differentiated velocity constraints B(q) u = 0,
so M's bottom rows are B), and the holonomic contact constraint. The rear
contact moves at r_R (u3 + u4) along the heading.
"""

from __future__ import annotations

import functools
from pathlib import Path

import sympy as sp
from sympy.physics.mechanics import (
    KanesMethod,
    Point,
    ReferenceFrame,
    RigidBody,
    dot,
    dynamicsymbols,
    inertia,
)

#: Geometric parameters of the Autolev port, in the order the generated
#: functions read them from their ``k`` argument (a mapping).
GEOMETRIC_NAMES = (
    "rF", "rR", "htangle", "forkoffset", "forklength", "framelength",
    "forkcg1", "forkcg3", "framecg1", "framecg3",
    "Iwr11", "Iwr22", "Iwf11", "Iwf22",
    "Iframe11", "Iframe22", "Iframe33", "Iframe31",
    "Ifork11", "Ifork22", "Ifork33", "Ifork31",
    "mframe", "mfork", "mwf", "mwr", "g", "I_z", "omega_s",
)  # fmt: skip
#: State symbols the generated code reads, and the names it prints them as.
COORDINATE_NAMES = ("roll", "pitch", "steer", "pivot")
SPEED_NAMES = ("roll_rate", "wheel_rate", "steer_rate", "yaw_rate", "pitch_rate", "front_wheel_rate")
INPUT_NAMES = ("rear_torque", "steer_torque", "pivot_rate")

GENERATED = Path(__file__).with_name("whipple_generated.py")


@functools.cache
def derive():
    """Kane's equations; returns a dict of sympy matrices and the symbol maps."""
    q1, q2, q4, q5 = dynamicsymbols("q1 q2 q4 q5")
    q1d, q2d, q4d, q5d = dynamicsymbols("q1 q2 q4 q5", 1)
    u1, u2, u3, u4, u5, u6 = dynamicsymbols("u1 u2 u3 u4 u5 u6")
    phi_w, u_w = dynamicsymbols("phi_w u_w")
    k = {n: sp.Symbol(n) for n in GEOMETRIC_NAMES}
    T_r, T_s = sp.symbols("T_r T_s")

    N = ReferenceFrame("N")
    Yf = N.orientnew("Y", "Axis", [q1, -N.z])
    R = Yf.orientnew("R", "Axis", [q2, Yf.x])
    Frame = R.orientnew("Frame", "Axis", [q4 + k["htangle"], R.y])
    WR = ReferenceFrame("WR")
    TempFrame = Frame.orientnew("TempFrame", "Axis", [-k["htangle"], Frame.y])
    Fork = Frame.orientnew("Fork", "Axis", [q5, Frame.x])
    TempFork = Fork.orientnew("TempFork", "Axis", [-k["htangle"], Fork.y])
    WF = ReferenceFrame("WF")
    Gimbal = TempFrame.orientnew("Gimbal", "Axis", [phi_w, -TempFrame.y])
    Wheel = ReferenceFrame("Flywheel")

    WR_cont = Point("WR_cont")
    WR_mc = WR_cont.locatenew("WR_mc", k["rR"] * R.z)
    Steer = WR_mc.locatenew("Steer", k["framelength"] * Frame.z)
    Frame_mc = WR_mc.locatenew("Frame_mc", -k["framecg1"] * Frame.x + k["framecg3"] * Frame.z)
    Fork_mc = Steer.locatenew("Fork_mc", -k["forkcg1"] * Fork.x + k["forkcg3"] * Fork.z)
    WF_mc = Steer.locatenew("WF_mc", k["forklength"] * Fork.x + k["forkoffset"] * Fork.z)
    WF_cont = WF_mc.locatenew("WF_cont", k["rF"] * (dot(Fork.y, Yf.z) * Fork.y - Yf.z).normalize())

    Yf.set_ang_vel(N, -u1 * N.z)
    R.set_ang_vel(Yf, u2 * R.x)
    WR.set_ang_vel(Frame, u3 * Frame.y)
    Frame.set_ang_vel(R, u4 * Frame.y)
    Fork.set_ang_vel(Frame, u5 * Fork.x)
    WF.set_ang_vel(Fork, u6 * Fork.y)
    Gimbal.set_ang_vel(TempFrame, -u_w * TempFrame.y)
    Wheel.set_ang_vel(Gimbal, -k["omega_s"] * Gimbal.z)

    WR_cont.set_vel(N, 0)
    WR_mc.v2pt_theory(WR_cont, N, WR)
    Steer.v2pt_theory(WR_mc, N, Frame)
    Frame_mc.v2pt_theory(WR_mc, N, Frame)
    Fork_mc.v2pt_theory(Steer, N, Fork)
    WF_mc.v2pt_theory(Steer, N, Fork)
    WF_cont.v2pt_theory(WF_mc, N, WF)

    bodies = [
        RigidBody(
            "BodyFrame", Frame_mc, Frame, k["mframe"],
            (inertia(TempFrame, k["Iframe11"], k["Iframe22"], k["Iframe33"], 0, 0, k["Iframe31"]), Frame_mc),
        ),
        RigidBody(
            "BodyFork", Fork_mc, Fork, k["mfork"],
            (inertia(TempFork, k["Ifork11"], k["Ifork22"], k["Ifork33"], 0, 0, k["Ifork31"]), Fork_mc),
        ),
        RigidBody("BodyWR", WR_mc, WR, k["mwr"], (inertia(Frame, k["Iwr11"], k["Iwr22"], k["Iwr11"]), WR_mc)),
        RigidBody("BodyWF", WF_mc, WF, k["mwf"], (inertia(Fork, k["Iwf11"], k["Iwf22"], k["Iwf11"]), WF_mc)),
        RigidBody(
            "Flywheel", Frame_mc, Wheel, 0,
            (inertia(Gimbal, k["I_z"] / 2, k["I_z"] / 2, k["I_z"]), Frame_mc),
        ),
    ]  # fmt: skip
    g = k["g"]
    loads = [
        (Frame_mc, -k["mframe"] * g * Yf.z),
        (Fork_mc, -k["mfork"] * g * Yf.z),
        (WF_mc, -k["mwf"] * g * Yf.z),
        (WR_mc, -k["mwr"] * g * Yf.z),
        (WR, T_r * Frame.y),
        (Frame, -T_r * Frame.y + -T_s * Frame.x),
        (Fork, T_s * Frame.x),
    ]
    kd = [q1d - u1, q2d - u2, q4d - u4, q5d - u5]
    vel_con = [WF_cont.vel(N) & Yf.x, WF_cont.vel(N) & Yf.y, WF_cont.vel(N) & Yf.z]
    coord_con = [WF_cont.pos_from(WR_cont) & Yf.z]
    km = KanesMethod(
        N,
        q_ind=[q1, q2, q5],
        q_dependent=[q4],
        configuration_constraints=coord_con,
        u_ind=[u2, u3, u5],
        u_dependent=[u1, u4, u6],
        velocity_constraints=vel_con,
        kd_eqs=kd,
        constraint_solver="CRAMER",
    )
    km.kanes_equations(bodies, loads)
    speeds = [u2, u3, u5, u1, u4, u6]
    # The pivot's angular acceleration is left out (module docstring).
    drop = {u_w.diff(): 0}
    # xreplace, not subs: the same trees here (tests/test_whipple.py's
    # regeneration compares the text), without subs's search of every sub-tree.
    M = km.mass_matrix.xreplace(drop)
    F = km.forcing.xreplace(drop)
    # Coordinates and speeds become plain symbols for printing.
    plain = {x: sp.Symbol(n) for x, n in zip((q2, q4, q5, phi_w), COORDINATE_NAMES, strict=True)}
    plain.update({x: sp.Symbol(n) for x, n in zip(speeds, SPEED_NAMES, strict=True)})
    plain[u_w] = sp.Symbol("pivot_rate")
    plain[T_r], plain[T_s] = sp.Symbol("rear_torque"), sp.Symbol("steer_torque")
    yaw = sp.Symbol("yaw")
    # Plain symbols for q' and u' never remain (kd eliminated them); q1 is ignorable.
    out = {
        "M": M.xreplace(plain).xreplace({q1: yaw}),
        "F": F.xreplace(plain).xreplace({q1: yaw}),
        "holonomic": sp.Matrix(coord_con).xreplace(plain).xreplace({q1: yaw}),
    }
    for name, expr in out.items():
        if yaw in expr.free_symbols:
            raise RuntimeError(f"{name} depends on the yaw; it should be ignorable")
    return out


def _printer():
    from sympy.printing.numpy import NumPyPrinter

    return NumPyPrinter({"allow_unknown_functions": False})


def _factor_terms_memo():
    """sympy's ``factor_terms`` (default flags), as ``sp.cse(..., optimizations="basic")``
    applies it before eliminating, with every sub-expression's result kept.

    The same recursion as sympy 1.12-1.14's (``exprtools.factor_terms``'s
    ``do``), which is a pure function of its sub-expression: Kane's M and F
    repeat their 1568 distinct sub-expressions 283123 times, and sympy
    factors each occurrence again (about 20 s of the generation's 28 s of
    CPU). Anything but a Pow, a Function, an Add or a Mul goes to sympy's own
    ``factor_terms``. The output is sympy's: tests/test_whipple.py's
    regeneration compares the text with whipple_generated.py.
    """
    from sympy.core.exprtools import _keep_coeff, gcd_terms

    memo: dict = {}

    def do(expr):
        if not isinstance(expr, sp.Basic) or expr.is_Atom:
            return sp.factor_terms(expr)
        hit = memo.get(expr)
        if hit is not None:
            return hit
        if expr.is_Pow or expr.is_Function:
            args = expr.args
            new = tuple(do(a) for a in args)
            out = expr if new == args else expr.func(*new)
        elif isinstance(expr, (sp.Add, sp.Mul)):
            cont, p = expr.as_content_primitive(radical=False, clear=False)
            if p.is_Add:
                terms = [do(a) for a in sp.Add.make_args(p)]
                if not any(a.as_coeff_Mul()[0].extract_multiplicatively(-1) is None for a in terms):
                    cont = -cont
                    terms = [-a for a in terms]
                special = {}
                for i, a in enumerate(terms):
                    _, e = a.as_base_exp()
                    if e.is_Mul and e != sp.Mul(*e.args):
                        terms[i] = sp.Dummy()
                        special[terms[i]] = a
                p = gcd_terms(sp.Add._from_args(terms), isprimitive=True, clear=False, fraction=False)
                p = p.xreplace(special)
            elif p.args:
                p = p.func(*[do(a) for a in p.args])
            out = _keep_coeff(cont, p, clear=False, sign=True)
        else:
            out = sp.factor_terms(expr)
        memo[expr] = out
        return out

    return do


def _cse(exprs: list):
    """``sp.cse(exprs, optimizations="basic")``, its factor_terms memoized."""
    from sympy.simplify import cse_opts

    basic = [(cse_opts.sub_pre, cse_opts.sub_post), (_factor_terms_memo(), None)]
    return sp.cse(exprs, symbols=sp.numbered_symbols("x"), optimizations=basic)


def _function(name: str, doc: str, args: str, exprs: dict[str, sp.Matrix]) -> list[str]:
    """One generated function: unpack ``k`` and the state, cse, return arrays."""
    flat = [e for m in exprs.values() for e in m]
    used = set().union(*(e.free_symbols for e in flat))
    replacements, reduced = _cse(flat)
    pr = _printer()
    lines = [f"def {name}({args}):", f'    """{doc}"""']
    for n in GEOMETRIC_NAMES:
        if sp.Symbol(n) in used:
            lines.append(f'    {n} = k["{n}"]')
    for group, names in (("q", COORDINATE_NAMES), ("u", SPEED_NAMES), ("inputs", INPUT_NAMES)):
        if f"{group}" in args:
            for n in names:
                if sp.Symbol(n) in used:
                    lines.append(f'    {n} = {group}["{n}"]')
    for sym, e in replacements:
        lines.append(f"    {sym} = {_code(pr, e)}")
    i = 0
    results = []
    for key, m in exprs.items():
        rows = []
        for r in range(m.rows):
            rows.append("[" + ", ".join(_code(pr, reduced[i + r * m.cols + c]) for c in range(m.cols)) + "]")
        i += m.rows * m.cols
        results.append(f"_matrix([{', '.join(rows)}])")
        del key
    lines.append(f"    return {', '.join(results)}")
    return lines


def _code(pr, e) -> str:
    text = pr.doprint(e)
    return text.replace("numpy.", "np.")


def generate() -> str:
    """The text of whipple_generated.py."""
    d = derive()
    header = [
        '"""Generated by bikebot_drake.plant.whipple_derivation: do not edit.',
        "",
        "The Whipple-Carvallo bicycle with gimballed flywheel and rear hub drive",
        "(Kane's method, see the derivation's docstring). Every function is numpy",
        "arithmetic and np.sin/np.cos/np.sqrt only: it runs on floats, batched",
        "arrays, and object arrays of AutoDiffXd or symbolic Expression.",
        "",
        "Arguments: ``k`` maps GEOMETRIC_NAMES to values; ``q`` maps roll, pitch,",
        "steer, pivot (rad); ``u`` maps the six speeds (rad/s); ``inputs`` maps",
        "rear_torque, steer_torque (N m) and pivot_rate (rad/s).",
        '"""',
        "",
        "# ruff: noqa",
        "# fmt: off",
        "import numpy as np",
        "",
        "",
        "def _matrix(rows):",
        "    rows = [[np.asarray(e) for e in row] for row in rows]",
        "    shape = np.broadcast_shapes(*(e.shape for row in rows for e in row))",
        "    dtype = object if any(e.dtype == object for row in rows for e in row) else float",
        "    out = np.empty((len(rows), len(rows[0])) + shape, dtype=dtype)",
        "    for i, row in enumerate(rows):",
        "        for j, e in enumerate(row):",
        "            out[i, j, ...] = e",
        "    return out",
        "",
        "",
    ]
    body = _function(
        "mass_forcing",
        "M (6 x 6) and F (6 x 1) of M u' = F, speeds ordered (roll_rate, wheel_rate, "
        "steer_rate | yaw_rate, pitch_rate, front_wheel_rate).",
        "k, q, u, inputs",
        {"M": d["M"], "F": d["F"]},
    )
    body += ["", ""]
    body += _function(
        "velocity_constraints",
        "B (3 x 6) of the velocity constraints B u = 0 (M's bottom rows, functions of q only): "
        "the dependent speeds without the forcing.",
        "k, q",
        {"B": d["M"][3:, :]},
    )
    body += ["", ""]
    body += _function(
        "holonomic",
        "Height of the front contact above the ground (m), shape (1, 1): zero on a valid pitch.",
        "k, q",
        {"h": d["holonomic"]},
    )
    return "\n".join(header + body) + "\n"


def main():
    GENERATED.write_text(generate())
    print(f"wrote {GENERATED}")


if __name__ == "__main__":
    main()

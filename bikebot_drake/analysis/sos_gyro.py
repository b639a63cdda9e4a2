"""The gyro's upright regulation at standstill, certified on its own law
code (issue 14): what can be proved about a loop whose linearization is a
center.

The loop (:func:`~bikebot_drake.analysis.sos.gyro_standstill_field`: the
diagram's GyroLaw, stationary mode, continuous, and plant_dynamics) has the
linear part 0 +- 1.18j and -3.00 rad/s at Table 1's momentum. There is no
zero eigenvalue, so there is no neutral direction to remove: no conserved
quantity and no invariant coordinate of the linearization. The neutral part
is the 2-D center subspace {s = 0}, s = pivot + L roll_rate (the pivot
error of the orbital law, Eq. 31), which the linear part leaves invariant
and rotates. Any decay there comes from the cubic terms, so it is
algebraic, and on the law's own model (J xi_2' = m_b g h_b sin xi_1 -
I_z omega_s u_g) the orbital Lyapunov function V1 has dV1/dt =
-(g + b) m_b h_b kappa_2 v_g^2 exactly: zero on the surface v_g = 0, a
LaSalle argument, not a strict decrease.

What :func:`gyro_certificate` proves instead, in the coordinates
w = (roll / r, roll_rate / (omega_0 r), s / s_max) on the box |w_i| <= 1:

1. V(w) is a polynomial (quartic, found by an SOS search on the Taylor
   cubic of the field, a search only), and V > c on the box's faces
   (an SOS lower bound of V on each face);
2. on the annulus {c_0 <= V <= c} inside the box, dV/dt <= -eps < 0 for the
   continuous loop itself: the field is its Taylor cubic T plus a remainder
   |f_i - T_i| <= M_i bounded on the whole box by interval jets of the law
   (:func:`~bikebot_drake.analysis.sos.higher_order_remainder_bound`), and
   the term sum_i |dV/dw_i| M_i enters the SOS condition once for each of
   the 2^3 sign patterns of the gradient, so it holds for every w.

So Omega = {V <= c} inside the box is forward invariant, and every
trajectory from Omega enters the small set {V <= c_0} within (c - c_0) /
eps seconds and stays there (that set is invariant too: V decreases on its
boundary). Convergence to the upright inside {V <= c_0} is not proved: the
SOS solver's tolerance (1e-8) is larger there than the decay terms, whose
order is 6 in the state (measured: an SOS "strict" V on the whole box had
dV/dt > 0 near 0 on sampling). The guards of the law (the pivot-rate
bounds, the cos floor) are decided on the box by the interval evaluation,
which refuses a box where a guard switches, so they are inactive on it.
Not covered: the 100 Hz hold (the validation on the true sampled loop is
the evidence), the rounding of the Taylor coefficients (taken as exact) and
the SDP solver's tolerance (its answer is taken as it stands), as in
docs/roa.md.
"""

from __future__ import annotations

import itertools
import math
import time

import numpy as np
from pydrake.solvers import ClarabelSolver, MathematicalProgram
from pydrake.symbolic import Polynomial, Variables

from bikebot_drake.analysis import sos

#: Defaults of the box: roll half-width (deg) and |s| (rad) of the pivot error.
ROLL_HALFWIDTH_DEG = 0.1
PIVOT_ERROR_MAX = 0.01
#: c_0 / c tried, in order, for the annulus: the smallest that holds is kept.
INNER_FRACTIONS = (0.1, 0.05, 0.02, 0.01)


def gyro_box_field(cfg, *, roll_halfwidth: float, pivot_error_max: float):
    """The gyro standstill loop (:func:`sos.gyro_standstill_field`) in the
    coordinates w of the box: w_1 = roll / r, w_2 = roll_rate / (omega_0 r),
    w_3 = (pivot + L roll_rate) / s_max, with r = ``roll_halfwidth`` (rad),
    s_max = ``pivot_error_max`` (rad), omega_0 the orbit frequency and L of
    Eq. (31). Linear in the field's own coordinates, so it runs on floats,
    batches and jets alike.

    Returns:
        (field(w) -> dw/dt (3 components), to_state(W) -> (roll, roll rate,
        pivot) (3, m) in rad, rad/s, rad).
    """
    from bikebot_drake.controllers import gyro_laws as gl

    p, g = cfg.params, cfg.orbit
    f, scale = sos.gyro_standstill_field(cfg)
    L, _ = gl.orbit_constants(p, g)
    w0 = gl.orbit_frequency(p, g)
    # x = (roll, roll rate, pivot) = B w
    B = np.array(
        [
            [roll_halfwidth, 0.0, 0.0],
            [0.0, w0 * roll_halfwidth, 0.0],
            [0.0, -L * w0 * roll_halfwidth, pivot_error_max],
        ]
    )
    Zw = B / scale[:, None]  # z = Zw w, the field's scaled state
    Wz = np.linalg.inv(Zw)

    def field(w):
        z = [sum(Zw[i, j] * w[j] for j in range(3) if Zw[i, j] != 0.0) for i in range(3)]
        F = f(z)
        return [sum(Wz[i, j] * F[j] for j in range(3) if Wz[i, j] != 0.0) for i in range(3)]

    def to_state(W):
        return B @ np.asarray(W, float)

    def to_w(X):
        return np.linalg.solve(B, np.asarray(X, float))

    field.to_state, field.to_w = to_state, to_w
    return field


def gyro_box_field_source(cfg, *, roll_halfwidth: float, pivot_error_max: float, name: str) -> str:
    """:func:`gyro_box_field` traced for the compiled path
    (:mod:`bikebot_drake._compile`): the source of one scalar function
    ``name(w)`` -> the 3 components of dw/dt, w a float array (3,), for a
    module of :func:`bikebot_drake._compile.compile_module` (a loop that
    integrates it, as tests/test_sos_gyro.py's RK4 does). The law and the
    plant are :func:`sos.gyro_standstill_field`'s (at one point of traced
    scalars), the box's linear
    map is gyro_box_field's own (read from its ``to_state``)."""
    from bikebot_drake import _compile

    f, scale = sos.gyro_standstill_field(cfg)
    box = gyro_box_field(cfg, roll_halfwidth=roll_halfwidth, pivot_error_max=pivot_error_max)
    Zw = box.to_state(np.eye(3)) / scale[:, None]  # z = Zw w, the field's scaled state
    Wz = np.linalg.inv(Zw)
    tape = _compile.Tape()
    w = tape.inputs("w", 3)
    z = [sum(Zw[i, j] * w[j] for j in range(3) if Zw[i, j] != 0.0) for i in range(3)]
    F = f(z)
    out = [sum(Wz[i, j] * F[j] for j in range(3) if Wz[i, j] != 0.0) for i in range(3)]
    return _compile.emit_source(name, tape, ["w"], out)


def _poly(coef, mons, w, ws):
    out = Polynomial()
    for c, m in zip(coef, mons, strict=True):
        out += Polynomial(c * w[0] ** m[0] * w[1] ** m[1] * w[2] ** m[2], ws)
    return out


def _even_monomials(degree: int):
    return [m for d in range(2, degree + 1, 2) for m in sos._homogeneous_exponents(3, d)]


def search_V(T, *, degree: int = 4, solver=None):
    """An even polynomial V(w) of ``degree`` with V - (w1^4 + w2^4 + w3^2)
    SOS and -dV/dt along the polynomial field T (3 Drake Polynomials in w)
    minus box multipliers minus eps (|w_12|^6 + w3^2) SOS, eps maximised
    (T = (exponents, coefficients) of :func:`sos.taylor_polynomials`): a
    search for a Lyapunov candidate on the Taylor model only (it proves
    nothing about the loop; :func:`annulus_certificate` does).

    Returns:
        (coefficients, monomials), or None if the program fails.
    """
    prog = MathematicalProgram()
    w = list(prog.NewIndeterminates(3, "w"))
    ws = Variables(w)
    F = [sos.to_polynomial(T[0], c, w) for c in T[1]]
    mons = _even_monomials(degree)
    cV = prog.NewContinuousVariables(len(mons), "c")
    V = _poly(cV, mons, w, ws)
    prog.AddSosConstraint(V - Polynomial(w[0] ** 4 + w[1] ** 4 + w[2] ** 2, ws))
    expr = -sum(V.Differentiate(w[i]) * F[i] for i in range(3))
    top = max(degree - 1 + max(f.TotalDegree() for f in F), 6)
    top += top % 2
    for wi in w:
        lam, _ = prog.NewSosPolynomial(ws, top - 2)
        expr = expr - lam * Polynomial(1 - wi**2, ws)
    r2 = Polynomial(w[0] ** 2 + w[1] ** 2, ws)
    eps = prog.NewContinuousVariables(1, "eps")[0]
    prog.AddSosConstraint(expr - Polynomial(eps, ws) * (r2 * r2 * r2 + Polynomial(w[2] ** 2, ws)))
    prog.AddBoundingBoxConstraint(-1e3, 1e3, eps)
    prog.AddBoundingBoxConstraint(-1e4, 1e4, cV)
    prog.AddLinearCost(-eps)
    result = (solver or ClarabelSolver()).Solve(prog)
    if not result.is_success():
        return None
    return np.asarray(result.GetSolution(cV), float), mons


def face_minimum(coef, mons, *, solver=None) -> float:
    """A lower bound of V(w) on the faces of the box |w_i| <= 1 (one SOS
    program per face: gamma maximal with V - gamma - sum_j nu_j (1 - w_j^2)
    SOS on the face, nu_j SOS)."""
    best = math.inf
    for i, sign in itertools.product(range(3), (-1.0, 1.0)):
        prog = MathematicalProgram()
        w = list(prog.NewIndeterminates(3, "w"))
        ws = Variables(w)
        rest = [w[j] for j in range(3) if j != i]
        rs = Variables(rest)
        V = _poly(coef, mons, w, ws).EvaluatePartial({w[i]: sign})
        V = Polynomial(V.ToExpression(), rs)
        gamma = prog.NewContinuousVariables(1, "gamma")[0]
        expr = V - Polynomial(gamma, rs)
        for wj in rest:
            nu, _ = prog.NewSosPolynomial(rs, max(V.TotalDegree() - 2, 0))
            expr = expr - nu * Polynomial(1 - wj**2, rs)
        prog.AddSosConstraint(expr)
        prog.AddLinearCost(-gamma)
        result = (solver or ClarabelSolver()).Solve(prog)
        if not result.is_success():
            return -math.inf
        best = min(best, float(result.GetSolution(gamma)))
    return best


def _odd_field_even_V(T, coef, mons) -> bool:
    """True when every even-degree coefficient of T and every odd-degree one
    of V is exactly 0 (:func:`annulus_certificate`'s symmetry)."""
    exps, C = T
    C = np.asarray(C, float)
    odd_T = all(sum(e) % 2 == 1 or not np.any(C[:, k]) for k, e in enumerate(exps))
    return odd_T and all(sum(m) % 2 == 0 or c == 0.0 for c, m in zip(coef, mons, strict=True))


def annulus_certificate(T, M, coef, mons, *, level: float, inner: float, solver=None,
                        use_symmetry: bool = True):  # fmt: skip
    """The largest eps with dV/dt <= -eps on {inner <= V <= level} inside
    the box for every field f with |f_i - T_i| <= M_i ||w||_inf^4 on the
    box (T of degree 3, :func:`sos.taylor_remainder_bound`): with
    q = sum_i w_i^4 >= ||w||_inf^4, for each sign pattern sigma of the gradient,

        -grad V . T - q sum_i sigma_i M_i dV/dw_i - lam (V - inner) - mu (level - V)
            - sum_j nu_j (1 - w_j^2) - eps   SOS,   lam, mu, nu_j SOS

    (dV/dt = grad V . T + grad V . (f - T) <= grad V . T + q sum_i |dV/dw_i| M_i,
    which is one of the 8 left-hand sides at every w).

    When T has only odd-degree terms and V only even-degree ones (exact
    zeros; the gyro loop at standstill is odd in (roll, roll rate, pivot
    error)), w -> -w maps the program of sigma onto that of -sigma (grad V .
    T and q even, each dV/dw_i odd, V - inner, level - V, 1 - w_j^2 even,
    an SOS multiplier stays SOS), so both have the same optimum and only the
    4 with sigma_1 = +1 are solved; ``use_symmetry=False`` solves all 8.

    Returns:
        eps (-inf if a program fails).
    """
    patterns = list(itertools.product((-1.0, 1.0), repeat=3))
    if use_symmetry and _odd_field_even_V(T, coef, mons):
        patterns = [sigma for sigma in patterns if sigma[0] > 0]
    worst = math.inf
    for sigma in patterns:
        prog = MathematicalProgram()
        w = list(prog.NewIndeterminates(3, "w"))
        ws = Variables(w)
        F = [sos.to_polynomial(T[0], c, w) for c in T[1]]
        V = _poly(coef, mons, w, ws)
        grad = [V.Differentiate(wi) for wi in w]
        q = sum(Polynomial(wi**4, ws) for wi in w)  # >= ||w||_inf^4 >= ||w||_inf^(d+1) on the box
        expr = -sum(grad[i] * F[i] for i in range(3)) - q * sum(sigma[i] * M[i] * grad[i] for i in range(3))
        deg = expr.TotalDegree()
        deg += deg % 2
        lam, _ = prog.NewSosPolynomial(ws, max(deg - V.TotalDegree(), 0) // 2 * 2)
        mu, _ = prog.NewSosPolynomial(ws, max(deg - V.TotalDegree(), 0) // 2 * 2)
        expr = expr - lam * (V - Polynomial(inner, ws)) - mu * (Polynomial(level, ws) - V)
        for wi in w:
            nu, _ = prog.NewSosPolynomial(ws, deg - 2)
            expr = expr - nu * Polynomial(1 - wi**2, ws)
        eps = prog.NewContinuousVariables(1, "eps")[0]
        prog.AddSosConstraint(expr - Polynomial(eps, ws))
        prog.AddBoundingBoxConstraint(-1e6, 1e6, eps)
        prog.AddLinearCost(-eps)
        result = (solver or ClarabelSolver()).Solve(prog)
        if not result.is_success():
            return -math.inf
        worst = min(worst, float(result.GetSolution(eps)))
    return worst


def V_values(coef, mons, W: np.ndarray) -> np.ndarray:
    """V at the points W (3, m)."""
    return sos.evaluate_polynomials(mons, np.asarray(coef, float)[None, :], np.asarray(W, float))[0]


def sample_set(coef, mons, level: float, m: int, rng) -> np.ndarray:
    """m points (3, m) uniform in {V <= level} inside the box (rejection from the box).

    Raises ValueError when the first SAMPLE_ROUNDS draws of 4 m points each
    hold none of the set (it is empty, or too small a part of the box to
    sample by rejection), instead of drawing for ever."""
    out, got = [], 0
    for _ in range(SAMPLE_ROUNDS):
        W = rng.uniform(-1.0, 1.0, (3, 4 * m))
        out.append(W[:, V_values(coef, mons, W) <= level])
        got += out[-1].shape[1]
        if got >= m:
            return np.concatenate(out, axis=1)[:, :m]
    raise ValueError(
        f"sample_set: level = {level!r}: {got} of {SAMPLE_ROUNDS * 4 * m} points drawn in the box have "
        f"V <= level, fewer than the m = {m} asked: the set is empty or too small to sample by rejection"
    )


#: How many draws of 4 m box points :func:`sample_set` makes before it gives up.
SAMPLE_ROUNDS = 1000


def gyro_certificate(cfg, *, roll_halfwidth_deg: float = ROLL_HALFWIDTH_DEG,
                     pivot_error_max: float = PIVOT_ERROR_MAX, inner_fractions=INNER_FRACTIONS,
                     extra_orders: int = 2, samples: int = 10_000, seed: int = 0,
                     log=None) -> dict:  # fmt: skip
    """The certificate of the module's docstring for the gyro loop of ``cfg``
    (controller "gyro", speed 0), and its validation: ``samples`` states
    uniform in Omega run on the true 100 Hz loop (analysis.roa.simulate_batch)
    for the item's horizon; a failure is a state that does not recover or
    ends outside Omega.

    Args:
        roll_halfwidth_deg: r, the box's roll half-width (deg); its roll-rate
            half-width is omega_0 r.
        pivot_error_max: s_max (rad), the box's half-width in the pivot error
            s = pivot + L roll_rate.
        inner_fractions: the c_0 / c tried in order (each a set of 8 SDPs);
            the search stops at the first that fails and keeps the last that
            held.
        extra_orders: the remainder through the Taylor polynomial of degree 3 + k.

    Returns:
        a dict: certified, level c, inner c_0, eps, M, the face bound, V
        (coefficients, monomials), the box, certified_roll_halfwidth_deg and
        certified_roll_rate_halfwidth_deg_s (of Omega's slice at pivot 0),
        validation_samples and validation_failures, left_set (states outside
        Omega at the horizon), certificate_seconds and certificate_cpu_seconds.
    """
    wall, cpu = time.perf_counter(), time.process_time()
    r = math.radians(roll_halfwidth_deg)
    field = gyro_box_field(cfg, roll_halfwidth=r, pivot_error_max=pivot_error_max)
    exps, coef, resid = sos.taylor_polynomials(field, 3, 3, seed=seed)
    higher = sos.taylor_polynomials(field, 3, 3 + extra_orders, seed=seed)[:2] if extra_orders else None
    ones = np.ones(3)
    if higher is None:
        M = sos.taylor_remainder_bound(field, 3, ones, 3)
    else:
        M = sos.higher_order_remainder_bound(field, 3, ones, 3, higher)
    T = (exps, coef[:3])
    out = {"model_kind": "taylor+remainder", "is_certificate": True, "certified": False, "rho": None,
           "model": "gyro loop at standstill, 3 states (roll, roll rate, pivot error), Taylor degree 3 at 0, "
                    "interval remainder on the box (jets of GyroLaw)",
           "proved": "Omega = {V <= level} in the box is forward invariant and every trajectory of the "
                     "continuous loop from Omega enters {V <= inner} within (level - inner) / eps s; "
                     "convergence to the upright inside {V <= inner} is not proved",
           "box": {"roll_halfwidth_deg": roll_halfwidth_deg,
                   "roll_rate_halfwidth_deg_s": math.degrees(float(field.to_state([0, 1, 0])[1])),
                   "pivot_error_max_rad": pivot_error_max},
           "taylor_solve_residual": resid, "M": M.tolist(), "remainder_extra_orders": extra_orders,
           "linear_eigenvalues": [[float(e.real), float(e.imag)]
                                  for e in np.linalg.eigvals(coef[:, :3])]}  # fmt: skip
    found = search_V(T)
    if found is None:
        out["note"] = "the SOS search found no V on the Taylor model"
        return _done(out, wall, cpu)
    cV, mons = found
    face = face_minimum(cV, mons)
    level = 0.999 * face
    inner, eps, trials = None, -math.inf, []
    for frac in inner_fractions if face > 0 else ():
        e = annulus_certificate(T, M, cV, mons, level=level, inner=frac * level)
        trials.append({"inner_fraction": frac, "eps": e})
        if log:
            log(trials[-1])
        if not e > 0:
            break
        inner, eps = frac * level, e
    out.update(V_coefficients=cV.tolist(), V_monomials=[list(m) for m in mons], face_minimum=face,
               level=level, inner=inner, eps=eps, annulus_trials=trials)  # fmt: skip
    if inner is None:
        out["note"] = f"the annulus condition failed (eps = {trials[0]['eps'] if trials else -math.inf:.3g})"
        return _done(out, wall, cpu)
    out["certified"] = True
    out["convergence_time_bound_s"] = (level - inner) / eps
    # the slice at pivot 0: s = L roll_rate, so w_3 = L w0 r w_2 / s_max
    from bikebot_drake.controllers import gyro_laws as gl

    L, _ = gl.orbit_constants(cfg.params, cfg.orbit)
    w0 = gl.orbit_frequency(cfg.params, cfg.orbit)
    k3 = L * w0 * r / pivot_error_max
    th = np.linspace(0, 2 * np.pi, 361)
    rad = np.linspace(0, 1.5, 601)
    bnd = []
    for t in th:
        W = np.array([rad * np.cos(t), rad * np.sin(t), k3 * rad * np.sin(t)])
        inside = (V_values(cV, mons, W) <= level) & np.all(np.abs(W) <= 1, axis=0)
        k = np.argmin(inside) if not inside.all() else len(rad)
        bnd.append(field.to_state(W[:, max(k - 1, 0)]))
    b = np.degrees(np.array(bnd).T[:2])
    out["boundary_deg"] = b.tolist()
    out["certified_roll_halfwidth_deg"] = float(np.abs(b[0]).max())
    out["certified_roll_rate_halfwidth_deg_s"] = float(np.abs(b[1]).max())
    out["certified_area_deg2_per_s"] = float(
        0.5 * abs(np.dot(b[0, :-1], b[1, 1:]) - np.dot(b[1, :-1], b[0, 1:]))
    )
    out["certificate_seconds"] = time.perf_counter() - wall
    out["certificate_cpu_seconds"] = time.process_time() - cpu
    # validation on the true 100 Hz loop
    from bikebot_drake.analysis.roa import simulate_batch

    W = sample_set(cV, mons, level, samples, np.random.default_rng(seed + 1))
    X = field.to_state(W)
    x0 = sos._plant_states(cfg, X)
    res = simulate_batch(cfg, x0)
    Wend = field.to_w(res.final_state[[6, 7, 8]])
    left = ~((V_values(cV, mons, Wend) <= level) & np.all(np.abs(Wend) <= 1, axis=0))
    out.update(validation_samples=int(W.shape[1]), validation_failures=int((~res.recovered | left).sum()),
               validation_not_recovered=int((~res.recovered).sum()), left_set=int(left.sum()))  # fmt: skip
    out["rho"] = level if out["validation_failures"] == 0 else None
    return out


def _done(out, wall, cpu):
    out.update(certified_roll_halfwidth_deg=None, certified_area_fraction=None, validation_failures=None,
               validation_samples=None, certificate_seconds=time.perf_counter() - wall,
               certificate_cpu_seconds=time.process_time() - cpu)  # fmt: skip
    return out


def gyro_study_certificate(cfg, *, samples: int = 10_000, seed: int = 0, region=None, **kwargs) -> dict:
    """The gyro item's certificate for ``bikebot roa --sos``
    (:func:`gyro_certificate` with its defaults), with its area fraction of
    the sampled region ``region``; ``kwargs`` go to gyro_certificate."""
    out = gyro_certificate(cfg, samples=samples, seed=seed, **kwargs)
    a = None if region is None else region.area_deg2_per_s
    if out.get("certified_area_deg2_per_s") is not None and a:
        out["certified_area_fraction"] = out["certified_area_deg2_per_s"] / a
    else:
        out.setdefault("certified_area_fraction", None)
    return out

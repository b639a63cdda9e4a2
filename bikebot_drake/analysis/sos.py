"""Certified inner estimates of regions of attraction by sum of squares.

The certificate: a quadratic V(z) = z' P z and the largest rho found by
bisection for which these SOS programs are feasible (Drake's
MathematicalProgram, solved by CSDP, or Clarabel if CSDP is missing;
Mosek is not enabled here):

    -dV/dt(z) - lambda(z) (rho - V(z)) - eps z'z   is SOS,  lambda SOS,
    g_i(z) - sigma_i(z) (rho - V(z))               is SOS,  sigma_i SOS,

so on {V <= rho} V decreases (an invariant set that shrinks to the
equilibrium) and every limit g_i(z) >= 0 holds (the S-procedure): inside,
the continuous loop never saturates, so the polynomial model is the loop.

The models are polynomial in scaled states z = (x - x*) / scale: each
component of the continuous closed-loop vector field, and each limit, is
fitted in least squares (total degree 3, no constant term) to the
closed loop evaluated on a batch of points in the box |z_i| <= 1: the
diagram's control law (EicLaw, or GyroLaw continuous with the ideal pivot),
with the limited rate replaced by the law's own command, through the
plant's plant_dynamics. (Drake's
TaylorExpand cannot expand the laws: their guards are symbolic
if_then_else, whose derivatives substitute to NaN; a fit over the box is
also the better model for a region, while the Taylor polynomial is exact
only at the point.) Every certificate is then checked by sampling the
true nonlinear 100 Hz loop (analysis.roa.simulate_batch) from states
inside {V <= rho}: it is reported only if none of them fails.

Taylor models with a rigorous remainder (the last section) make a
certificate true for the field's own code instead of a fit:
:func:`taylor_polynomials` (jets along directions), :func:`taylor_remainder_bound`
(one jet of :class:`Interval` coefficients over the set's box; the laws'
guards run on :data:`BranchJet`), :func:`rigorous_margin_step` and
:func:`rigorous_level` (the remainder as a robustness term of the SOS
condition), :func:`rate_field` (a Lyapunov rate as a field). They cover the
gyro's standstill loop (:func:`gyro_standstill_field`) and the EIC loop on
the line (:func:`eic_line_field`: the law's own code on jets, the balance
equilibrium continued on the state jets by :func:`_jets.taylor_root` and
enclosed by :func:`interval_bem_root`); :func:`rigorous_eic_certificate` is
its certificate and validation; :func:`remainder_weights` (the remainder
per coordinate), the split direction box of :func:`taylor_remainder_bound`
and :func:`rigorous_optimise_V` (the V step with the remainder) tighten
it. :func:`certify_item` (``bikebot roa --sos --sos-model fitted``)
certifies the fitted model, not a certificate. :func:`scenario_level` is the
statistical estimate on the full state beside the certificate.
"""

from __future__ import annotations

import itertools
import math
import numbers

import numpy as np
from pydrake.solvers import ClarabelSolver, CsdpSolver, MathematicalProgram
from pydrake.symbolic import Polynomial, Variables

# ---------------------------------------------------------------------------
# The SOS machinery
# ---------------------------------------------------------------------------


def _feasible(f, z, V, constraints, rho, eps, lam_deg, solver) -> bool:
    prog = MathematicalProgram()
    prog.AddIndeterminates(z)
    zs = Variables(z)
    Vdot = sum(V.Differentiate(zi) * fi for zi, fi in zip(z, f, strict=True))
    lam, _ = prog.NewSosPolynomial(zs, lam_deg)
    zz = sum(Polynomial(zi * zi, zs) for zi in z)
    prog.AddSosConstraint(-Vdot - lam * (rho - V) - eps * zz)
    for g in constraints:
        deg = max(g.TotalDegree() - 2, 0)
        deg += deg % 2
        sigma, _ = prog.NewSosPolynomial(zs, max(deg, 2))
        prog.AddSosConstraint(g - sigma * (rho - V))
    result = solver.Solve(prog)
    return result.is_success()


def certify_region(f, z, V, constraints=(), *, rho_max: float, tol: float = 1e-4, eps: float = 1e-6,
                   lam_deg: int = 2) -> float | None:  # fmt: skip
    """Largest rho in (0, rho_max] (to ``tol``, relative) with the SOS
    conditions of this module feasible, by bisection; None if none is.

    Args:
        f: list of symbolic Polynomials in ``z`` (the vector field).
        z: list of symbolic Variables.
        V: Polynomial (the Lyapunov candidate).
        constraints: Polynomials g_i that must be >= 0 on {V <= rho}.
    """
    # CSDP is about 5x faster than Clarabel on the 8-state EIC program here (2 s against 10 s)
    solver = CsdpSolver() if CsdpSolver().available() else ClarabelSolver()
    lo, hi = 0.0, float(rho_max)
    if _feasible(f, z, V, constraints, hi, eps, lam_deg, solver):
        return hi
    tiny = hi * 1e-6
    if not _feasible(f, z, V, constraints, tiny, eps, lam_deg, solver):
        return None
    lo = tiny
    while hi - lo > tol * hi:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if _feasible(f, z, V, constraints, mid, eps, lam_deg, solver) else (lo, mid)
    return lo


def _solver():
    # CSDP is about 5x faster than Clarabel on the 8-state EIC program here (2 s against 10 s)
    return CsdpSolver() if CsdpSolver().available() else ClarabelSolver()


def _quadratic(P: np.ndarray, z, zs):
    n = len(z)
    return Polynomial(sum(P[i, j] * z[i] * z[j] for i in range(n) for j in range(n)), zs)


def _vdot(V, f, z):
    return sum(V.Differentiate(zi) * fi for zi, fi in zip(z, f, strict=True))


def _box_level(P: np.ndarray) -> float:
    """Largest level whose set {z'Pz <= level} lies in the box |z_i| <= 1."""
    return float(1.0 / np.max(np.diag(np.linalg.inv(P))))


def _quadratic_part(p: Polynomial, z) -> np.ndarray:
    """The symmetric matrix Q of p's degree-2 terms, z'Qz (p's coefficients
    constants)."""
    index = {zi.get_id(): i for i, zi in enumerate(z)}
    Q = np.zeros((len(z), len(z)))
    for m, c in p.monomial_to_coefficient_map().items():
        if m.total_degree() != 2:
            continue
        (a, b) = [index[v.get_id()] for v, k in m.get_powers().items() for _ in range(k)]
        value = float(c.Evaluate())
        Q[a, b] += value if a == b else value / 2
        if a != b:
            Q[b, a] += value / 2
    return Q


def level_of_V(f, z, P: np.ndarray, *, eps: float = 0.0, solver=None) -> tuple[float, float]:
    """The largest level rho (capped at the box |z_i| <= 1) for V = z'Pz, in
    one SDP (Drake's RegionOfAttraction formulation, no bisection):

        (z'z) (V - rho) - lambda (dV/dt + eps z'z)   is SOS,  lambda a constant,

    so dV/dt + eps z'z vanishes nowhere in {V < rho} but at 0. It is
    negative near 0 (the lowest-degree part of an SOS polynomial is
    nonnegative, so the quadratic part of dV/dt + eps z'z is at most
    -(rho / lambda) z'z), and the punctured ellipsoid is connected (n >= 2),
    so it is negative on all of it: dV/dt < -eps z'z there.

    So no rho > 0 exists unless that quadratic part is negative definite;
    where it is not (the loop's linear part unstable for this V), the answer
    is rho = 0 without a solve: the program would otherwise return a level
    of order 1e-12, within the solver's tolerance of 0.

    Returns:
        (rho, lambda); rho = 0.0 if the program fails.
    """
    zs = Variables(z)
    prog = MathematicalProgram()
    prog.AddIndeterminates(z)
    V = _quadratic(P, z, zs)
    zz = sum(Polynomial(zi * zi, zs) for zi in z)
    if np.linalg.eigvalsh(_quadratic_part(_vdot(V, f, z) + eps * zz, z)).max() >= 0.0:
        return 0.0, 0.0
    rho, lam = prog.NewContinuousVariables(2, "rl")
    prog.AddSosConstraint(zz * (V - Polynomial(rho, zs)) - Polynomial(lam, zs) * (_vdot(V, f, z) + eps * zz))
    prog.AddBoundingBoxConstraint(0.0, _box_level(P), rho)
    prog.AddBoundingBoxConstraint(0.0, 1e6, lam)
    prog.AddLinearCost(-rho)
    result = (solver or _solver()).Solve(prog)
    if not result.is_success():
        return 0.0, 0.0
    return float(result.GetSolution(rho)), float(result.GetSolution(lam))


def multiplier_step(f, z, P: np.ndarray, *, lam_degree: int = 2, solver=None):
    """The multiplier step of the alternation: for V = z'Pz certified at
    level 1, the SOS multiplier lambda(z) with the largest margin eps in

        -dV/dt - lambda (1 - V) - eps z'z   SOS,   lambda SOS,

    one SDP (linear in lambda and eps). eps > 0 certifies dV/dt <= -eps z'z
    on {V <= 1}.

    Returns:
        (eps, lambda Polynomial), or (-inf, None) if the program fails.
    """
    zs = Variables(z)
    prog = MathematicalProgram()
    prog.AddIndeterminates(z)
    V = _quadratic(P, z, zs)
    zz = sum(Polynomial(zi * zi, zs) for zi in z)
    lam, _ = prog.NewSosPolynomial(zs, lam_degree)
    eps = prog.NewContinuousVariables(1, "eps")[0]
    prog.AddSosConstraint(-_vdot(V, f, z) - lam * (1 - V) - Polynomial(eps, zs) * zz)
    prog.AddBoundingBoxConstraint(-1e3, 1e3, eps)
    prog.AddLinearCost(-eps)
    result = (solver or _solver()).Solve(prog)
    if not result.is_success():
        return -math.inf, None
    return float(result.GetSolution(eps)), result.GetSolution(lam)


def reshape_V(f, z, lam, slice_index, *, eps: float, limits=(), solver=None, robust=None, box=None,
              diag_max=None):  # fmt: skip
    """The V step of the alternation: with the multiplier ``lam`` of
    :func:`multiplier_step` fixed, the quadratic V = z'Pz whose set
    {V <= 1} is the largest in the slice ``slice_index`` (two state
    indices, the others zero) subject to

        -dV/dt - lam (1 - V) - eps z'z          SOS      (V decreases on the set),
        {V <= 1} inside the box |z_i| <= 1               ([[P, e_i], [e_i', 1]] PSD),
        b_k -+ c_k(z) - sigma_k (1 - V)         SOS      (each limit |c_k| <= b_k, sigma_k fixed),

    which is linear in P. The slice's block S of P is pushed down by
    minimising t with t I - S PSD: the slice then holds the disc of radius
    1 / sqrt(t) (in scaled units).

    Args:
        limits: (c_k Polynomial, b_k, (sigma_plus, sigma_minus) Polynomials).
        robust: a Polynomial subtracted in the first condition (the remainder
            term of :func:`rigorous_margin_step`, fixed: it must not depend
            on P, see ``box`` and ``diag_max``).
        box: halfwidths h_i of the box {V <= 1} must lie in ([[P, e_i],
            [e_i', h_i^2]] PSD; default 1, the model's box).
        diag_max: bounds P_ii <= diag_max_i (so a remainder term computed
            with sqrt(diag_max) for |d_i V| <= 2 sqrt(P_ii) stays valid).

    Returns:
        P (n, n), or None if the program fails.
    """
    n = len(z)
    zs = Variables(z)
    prog = MathematicalProgram()
    prog.AddIndeterminates(z)
    Pv = prog.NewSymmetricContinuousVariables(n, "P")
    # bounds: CSDP treats unbounded variables by a slow null-space elimination
    prog.AddBoundingBoxConstraint(-1e6, 1e6, Pv[np.triu_indices(n)])
    V = Polynomial(sum(Pv[i, j] * z[i] * z[j] for i in range(n) for j in range(n)), zs)
    zz = sum(Polynomial(zi * zi, zs) for zi in z)
    first = -_vdot(V, f, z) - lam * (1 - V) - eps * zz
    prog.AddSosConstraint(first if robust is None else first - robust)
    hb = np.ones(n) if box is None else np.asarray(box, float)
    for i in range(n):
        e = np.zeros((n, 1))
        e[i] = 1.0
        prog.AddPositiveSemidefiniteConstraint(np.block([[Pv, e], [e.T, np.full((1, 1), hb[i] ** 2)]]))
        if diag_max is not None:
            prog.AddLinearConstraint(Pv[i, i] <= float(diag_max[i]))
    for c, b, (sp, sm) in limits:
        prog.AddSosConstraint(b - c - sp * (1 - V))
        prog.AddSosConstraint(b + c - sm * (1 - V))
    t = prog.NewContinuousVariables(1, "t")[0]
    prog.AddBoundingBoxConstraint(0.0, 1e6, t)
    i, j = slice_index
    prog.AddPositiveSemidefiniteConstraint(
        np.array([[t - Pv[i, i], -Pv[i, j]], [-Pv[j, i], t - Pv[j, j]]], dtype=object)
    )
    prog.AddLinearCost(t)
    # Clarabel, not CSDP: on this program CSDP reports success for a P that
    # misses the SOS condition (the multiplier step then finds eps < 0)
    result = (solver or ClarabelSolver()).Solve(prog)
    if not result.is_success():
        return None
    P = result.GetSolution(Pv)
    return 0.5 * (P + P.T)


def bound_on_set(c, z, P: np.ndarray, level: float, *, sigma_degree: int = 2, solver=None):
    """An upper bound (SOS, one SDP) of max c(z) over {z'Pz <= level}:
    the least gamma with gamma - c - sigma (level - V) SOS, sigma SOS.

    Returns:
        (gamma, sigma Polynomial), or (inf, None) if the program fails.
    """
    zs = Variables(z)
    prog = MathematicalProgram()
    prog.AddIndeterminates(z)
    V = _quadratic(P, z, zs)
    sigma, _ = prog.NewSosPolynomial(zs, sigma_degree)
    gamma = prog.NewContinuousVariables(1, "gamma")[0]
    prog.AddSosConstraint(Polynomial(gamma, zs) - c - sigma * (level - V))
    prog.AddLinearCost(gamma)
    result = (solver or _solver()).Solve(prog)
    if not result.is_success():
        return math.inf, None
    return float(result.GetSolution(gamma)), result.GetSolution(sigma)


def slice_halfwidths(P: np.ndarray, level: float, slice_index) -> tuple[float, float]:
    """Extents (scaled units) of {z'Pz <= level} in the slice through the
    two states ``slice_index`` with the others zero: max |z_i| and max |z_j|."""
    i, j = slice_index
    S = P[np.ix_([i, j], [i, j])]
    Si = np.linalg.inv(S) * level
    return float(np.sqrt(Si[0, 0])), float(np.sqrt(Si[1, 1]))


def optimise_quadratic_V(f, z, P0: np.ndarray, slice_index, *, iterations: int = 6, rtol: float = 0.02,
                         eps_min: float = 1e-4, limits=(), log=None):  # fmt: skip
    """Bilinear alternation on V = z'Pz (the multiplier step and the V step
    of the underactuated notes' region-of-attraction chapter):

    0. the level rho of the Lyapunov P0 (:func:`level_of_V`); P <- P0 / (0.98 rho);
    1. multiplier step (:func:`multiplier_step`): lambda(z) and the margin
       eps of the certificate of {V <= 1}; limit multipliers sigma_k of
       :func:`bound_on_set`, with the bound of |c_k| on the set;
    2. V step (:func:`reshape_V`) with those multipliers and margin
       ``eps_min`` (times the largest eigenvalue of P, so the margin does
       not depend on V's scale): the largest slice.

    Stops when the slice's smaller extent grows by less than ``rtol``
    (relative) or after ``iterations`` V steps. Every P kept is certified:
    a V step keeps the old V feasible, so it never loses the certificate.

    Args:
        limits: (c_k Polynomial, b_k): |c_k(z)| <= b_k must hold on the set.

    Returns:
        (P, history): the best P (certified on {z'Pz <= 1}; None if even
        the first level fails or a limit does not hold on it), and per step
        a dict of the margin eps, the slice extents and the limit bounds.
    """
    rho0, _ = level_of_V(f, z, P0)
    history = []
    if rho0 <= 0:
        return None, history
    P = P0 / (0.98 * rho0)  # a little inside the tight level, so the margin eps is > 0
    best = None
    for k in range(iterations + 1):
        eps, lam = multiplier_step(f, z, P)
        w = slice_halfwidths(P, 1.0, slice_index)
        cmd = []
        for c, b in limits:
            hi, s_hi = bound_on_set(c, z, P, 1.0)
            lo, s_lo = bound_on_set(-c, z, P, 1.0)
            cmd.append((max(hi, lo), b, s_hi, s_lo))
        ok = eps > 0 and all(m <= b for m, b, *_ in cmd)
        history.append({"step": k, "eps": eps, "halfwidths": list(w), "limit_bounds": [m for m, *_ in cmd],
                        "certified": ok})  # fmt: skip
        if log:
            log(history[-1])
        if not ok:
            break
        grew = best is None or min(w) > (1 + rtol) * min(best[1])
        if best is None or min(w) > min(best[1]):
            best = (P.copy(), w)
        if not grew or k == iterations:
            break
        lim = [(c, b, (s_hi, s_lo)) for (c, b), (_, _, s_hi, s_lo) in zip(limits, cmd, strict=True)]
        Pn = reshape_V(f, z, lam, slice_index, eps=max(eps_min * np.linalg.eigvalsh(P)[-1], 0.5 * eps),
                       limits=lim)  # fmt: skip
        if Pn is None:
            break
        P = Pn
    return (None if best is None else best[0]), history


def known_case_rho() -> float:
    """x' = -x + x^3 with V = x^2: the region is |x| < 1, so rho -> 1."""
    prog = MathematicalProgram()
    x = prog.NewIndeterminates(1, "x")[0]
    xs = Variables([x])
    f = [Polynomial(-x + x**3, xs)]
    return certify_region(f, [x], Polynomial(x * x, xs), rho_max=2.0, tol=1e-5)


# ---------------------------------------------------------------------------
# Polynomial models of the continuous closed loops
# ---------------------------------------------------------------------------


def _exponents(n: int, degree: int):
    return [e for d in range(1, degree + 1) for e in _compositions(n, d)]


def _compositions(n, d):
    for c in itertools.combinations_with_replacement(range(n), d):
        e = [0] * n
        for i in c:
            e[i] += 1
        yield tuple(e)


def fit_polynomials(fun, n: int, degree: int = 3, samples: int | None = None, seed: int = 0):
    """Least-squares polynomial fits (no constant term) of the rows of
    ``fun(Z)`` (Z: (n, m) points in [-1, 1]^n, returning (k, m)).

    Returns:
        (exponents, coefficients (k, n_monomials), max abs residual per row).
    """
    exps = _exponents(n, degree)
    m = samples or 12 * len(exps)
    rng = np.random.default_rng(seed)
    Z = rng.uniform(-1, 1, (n, m))
    Y = np.atleast_2d(fun(Z))
    M = np.stack([np.prod(Z ** np.array(e)[:, None], axis=0) for e in exps], axis=1)
    coef, *_ = np.linalg.lstsq(M, Y.T, rcond=None)
    resid = np.abs(M @ coef - Y.T).max(axis=0)
    return exps, coef.T, resid


def to_polynomial(exps, coef, z):
    zs = Variables(z)
    expr = 0
    for e, c in zip(exps, coef, strict=True):
        if abs(c) < 1e-12:
            continue
        term = c
        for zi, k in zip(z, e, strict=True):
            if k:
                term = term * zi**k
        expr = expr + term
    return Polynomial(expr, zs)


def quadratic_lyapunov(A: np.ndarray) -> np.ndarray:
    """P of A'P + PA = -I (A Hurwitz)."""
    from scipy.linalg import solve_continuous_lyapunov

    return solve_continuous_lyapunov(A.T, -np.eye(A.shape[0]))


# ---------------------------------------------------------------------------
# The bikebot's loops
# ---------------------------------------------------------------------------


def _loop_field(cfg, law, X, ref, fixed, command: str):
    """The continuous closed-loop vector field at the states X (9, m): the
    law's actuation with the limited rate ``command`` replaced by the law's
    own unlimited command (the S-procedure keeps it within its limit, so
    inside the certificate the two agree), through plant_dynamics.

    Returns:
        (x' (9, m), the command (m,)).
    """
    from bikebot_drake.plant import equations as eq

    outputs, _ = law(0.0, {"state": X, "reference": ref, **fixed}, law.initial_memory())
    u = np.array(outputs["actuation"], float)
    names = {"steer_rate": ("steer_rate_cmd", 1), "pivot_rate": ("u_w_cmd", 2)}[command]
    diag_names = law.outputs["diagnostics"]
    cmd = np.asarray(outputs["diagnostics"], float)[diag_names.index(names[0])]
    u[names[1]] = cmd
    return eq.plant_dynamics(cfg.params, X, u), cmd


def _gyro_model(cfg):
    """State (roll, roll_rate, pivot) at standstill with the steering at
    zero, under the continuous GyroLaw in its stationary mode (ideal pivot:
    u_w = the orbital law at the state, amplitude 0)."""
    from bikebot_drake.analysis.roa import trajectory
    from bikebot_drake.controllers.eic_laws import DIAGNOSTIC_NAMES
    from bikebot_drake.controllers.gyro import GyroLaw
    from bikebot_drake.controllers.supervisor import STATIONARY

    p = cfg.params
    law = GyroLaw(p, cfg.gains, cfg.orbit, period=None, pivot_servo=False)
    ref = trajectory(cfg).reference_vector(0.0)[:, None]
    fixed = {  # what the idle EIC law and the supervisor give at standstill
        "eic_actuation": np.zeros((3, 1)),
        "eic_diagnostics": np.zeros((len(DIAGNOSTIC_NAMES), 1)),
        "mode": np.array([[float(STATIONARY)], [0.0], [0.0]]),
    }
    scale = np.array([math.radians(1.0), math.radians(2.0), math.radians(5.0)])
    rows = [6, 7, 8]  # roll, roll_rate, pivot of the plant's state

    def field(R):
        X = np.zeros((9, R.shape[1]))
        X[rows] = R
        dx, u_w = _loop_field(cfg, law, X, ref, fixed, "pivot_rate")
        return dx[rows], u_w

    def fun(Z):
        R = scale[:, None] * Z
        dx, u_w = field(R)
        # du_w/dt along the flow, by a central difference of the law
        h = 1e-6
        du = (field(R + h * dx)[1] - field(R - h * dx)[1]) / (2 * h)
        return np.vstack([dx / scale[:, None], u_w, du])

    p_lim = float(np.sqrt(2 * p.gamma_w_max * (p.phi_w_max - scale[2])))  # f_wc at |pivot| = scale
    limits = [
        ("pivot_rate", 3, min(p.u_w_max, p_lim)),
        ("pivot_accel", 4, p.gamma_w_max),
    ]
    return fun, 3, scale, limits


def gyro_standstill_field(cfg):
    """The continuous gyro loop at standstill as a function of the scaled
    state z = (roll, roll rate, pivot) / scale, for a Taylor model: the
    diagram's GyroLaw (stationary mode, continuous, no pivot servo, its rate
    bounds applied) and plant_dynamics, the steering and speed at zero. Runs
    on float arrays (one column per point) and at one point of other
    scalars: :data:`BranchJet` of floats or :class:`Interval` (the law's
    guards through ``where``), AutoDiffXd, and the compiled path's traced
    values (:class:`bikebot_drake._compile.Traced`, for
    :func:`~bikebot_drake.analysis.sos_gyro.gyro_box_field_source`).

    Returns:
        (field, scale): field(z) -> [roll', roll_rate', pivot'] / scale.
    """
    from bikebot_drake.analysis.roa import trajectory
    from bikebot_drake.controllers.eic_laws import DIAGNOSTIC_NAMES
    from bikebot_drake.controllers.gyro import GyroLaw
    from bikebot_drake.controllers.supervisor import STATIONARY
    from bikebot_drake.plant import equations as eq

    p = cfg.params
    law = GyroLaw(p, cfg.gains, cfg.orbit, period=None, pivot_servo=False)
    ref = trajectory(cfg).reference_vector(0.0)
    fixed = {"eic_actuation": np.zeros(3), "eic_diagnostics": np.zeros(len(DIAGNOSTIC_NAMES)),
             "mode": np.array([float(STATIONARY), 0.0, 0.0])}  # fmt: skip
    scale = np.array([math.radians(1.0), math.radians(2.0), math.radians(5.0)])
    rows = (6, 7, 8)

    def field(z):
        X = np.empty(9, object)
        X[:] = 0.0
        for k, r in enumerate(rows):
            X[r] = scale[k] * z[k]
        inputs = {"state": X, "reference": ref, **fixed}
        if isinstance(z[0], np.ndarray | numbers.Real):  # a batch: one column per point
            X = np.array([np.broadcast_to(x, np.shape(z[0])) for x in X], float)
            inputs = {"state": X, **{k: v[:, None] for k, v in inputs.items() if k != "state"}}
        with np.errstate(divide="ignore", invalid="ignore"):  # the moving branch, dropped, divides by 0
            outputs, _ = law(0.0, inputs, law.initial_memory())
            batch = X.dtype != object
            dx = eq.plant_dynamics(p, X, np.array(list(outputs["actuation"]), float if batch else object))
        return [dx[r] / scale[k] for k, r in enumerate(rows)]

    return field, scale


def _eic_model(cfg):
    """State error (x - v t, y, yaw, speed - v, accel, steer, roll,
    roll_rate) from the straight line at ``cfg.speed`` under the continuous
    EicLaw (pivot 0); limit: |steering rate command| <= steer_rate_max."""
    from bikebot_drake.analysis.roa import trajectory
    from bikebot_drake.controllers.eic import EicLaw

    p, v = cfg.params, cfg.speed
    law = EicLaw(p, cfg.gains)
    ref = trajectory(cfg).reference_vector(0.0)[:, None]
    scale = np.array(
        [0.3, 0.3, math.radians(10), 0.3 * v, 0.5, math.radians(10), math.radians(5), math.radians(20)]
    )

    def fun(Z):
        E = scale[:, None] * Z
        X = np.zeros((9, E.shape[1]))
        X[[0, 1, 2, 3, 4, 5, 6, 7]] = E
        X[3] += v
        dx, cmd = _loop_field(cfg, law, X, ref, {}, "steer_rate")
        dx = dx[:8]
        dx[0] -= v  # the reference moves at v along X
        return np.vstack([dx / scale[:, None], cmd])

    return fun, 8, scale, [("steer_rate", 8, p.steer_rate_max)]


def _sample_ellipsoid(P: np.ndarray, level: float, m: int, rng) -> np.ndarray:
    """m points uniform in {z'Pz <= level} (n, m)."""
    n = P.shape[0]
    L = np.linalg.cholesky(np.linalg.inv(P) * level)
    d = rng.standard_normal((n, m))
    d /= np.linalg.norm(d, axis=0)
    return L @ (d * rng.uniform(0, 1, m) ** (1 / n))


def _plant_states(cfg, Xs: np.ndarray) -> np.ndarray:
    """Plant states (9, m) at the model's (unscaled) states Xs: the gyro's
    (roll, roll rate, pivot) at standstill, the EIC's errors from the line."""
    from bikebot_drake.analysis.roa import initial_states

    if cfg.controller == "gyro":
        x0 = initial_states(cfg, Xs[0], Xs[1])
        x0[8] = Xs[2]
    else:
        x0 = initial_states(cfg, Xs[6], Xs[7])
        x0[[0, 1, 2, 4, 5]] = Xs[[0, 1, 2, 4, 5]]
        x0[3] += Xs[3]
    return x0


def scenario_level(cfg, P: np.ndarray, scale, *, level_max: float, samples: int = 2000, beta: float = 1e-3,
                   check: int = 0, seed: int = 0) -> dict:  # fmt: skip
    """A statistical estimate on the full state (all n model states, not the
    slice): the largest level s* <= level_max of V = z'Pz with no failed
    state among ``samples`` states uniform in {V <= level_max}, each run on
    the true 100 Hz loop (analysis.roa.simulate_batch).

    s* solves the scenario program max s s.t. s <= V(z_k) for every failed
    z_k (one decision variable, one support constraint), so by the scenario
    theorem (Campi and Garatti 2008) with confidence 1 - beta the states
    that fail and have V < s* carry at most eps = 1 - beta^(1 / samples) of
    the sampling distribution; of the set {V < s*} itself, at most
    eps (level_max / s*)^(n / 2) (its share of the volume). ``check`` > 0
    draws that many fresh states inside {V <= s*} and bounds the failed
    fraction of the set directly (Clopper-Pearson, confidence 1 - beta).

    Returns:
        a dict: level (s*), eps, eps_within_set, beta, samples, failures
        (in all of {V <= level_max}), with ``check`` check_failures and
        check_failure_upper, and the seconds taken.
    """
    import time

    from bikebot_drake.analysis.roa import simulate_batch

    wall = time.perf_counter()
    n = P.shape[0]
    Z = _sample_ellipsoid(P, level_max, samples, np.random.default_rng(seed))
    res = simulate_batch(cfg, _plant_states(cfg, np.asarray(scale)[:, None] * Z))
    v = np.einsum("im,ij,jm->m", Z, P, Z)
    fail = ~res.recovered
    s = float(v[fail].min()) if fail.any() else float(level_max)
    eps = 1.0 - beta ** (1.0 / samples)
    within = min(1.0, eps * (level_max / s) ** (n / 2))
    out = {"level": s, "level_max": float(level_max), "eps": eps, "beta": beta, "samples": samples,
           "failures": int(fail.sum()), "eps_within_set": within}  # fmt: skip
    if check:
        # fresh states inside {V <= s*}: the failed fraction's Clopper-Pearson upper bound
        from scipy.stats import beta as beta_dist

        Zc = _sample_ellipsoid(P, s, check, np.random.default_rng(seed + 1))
        k = int((~simulate_batch(cfg, _plant_states(cfg, np.asarray(scale)[:, None] * Zc)).recovered).sum())
        out.update(check_samples=check, check_failures=k,
                   check_failure_upper=float(beta_dist.ppf(1 - beta, k + 1, check - k)))  # fmt: skip
    out["seconds"] = time.perf_counter() - wall
    return out


def certify_item(cfg, *, samples: int = 10_000, seed: int = 0, iterations: int = 1, region=None,
                 scenario: int = 0, scenario_level_max: float = 400.0) -> dict:  # fmt: skip
    """The SOS certificate of one study item (RoaConfig) and its validation.

    The certificate: V = z'Pz optimised by bilinear alternation
    (:func:`optimise_quadratic_V`, from the Lyapunov P of the linear part)
    for the largest extent in the (roll, roll rate) slice, on the fitted
    model of the continuous loop, with |steering-rate command| <=
    steer_rate_max proven on the set (:func:`bound_on_set`). Validation:
    ``samples`` states uniform in {V <= rho} (all n dimensions) run on the
    true 100 Hz loop (analysis.roa.simulate_batch), and dV/dt of the true
    continuous loop (not the fit) evaluated at the same states.

    Args:
        region: the item's sampled RoaResult (computed here if None), for
            the certified area fraction.
        scenario: if > 0 and certified, the statistical estimate
            :func:`scenario_level` on the full state with that many samples
            (and as many to check) in {V <= scenario_level_max}, confidence
            1 - 1e-3, as "scenario" (with its slice extents in deg, deg/s,
            and its boundary for plotting).

    Returns:
        a dict: rho (None unless certified and no sampled state failed),
        rho_sos, certified_roll_halfwidth_deg and
        certified_roll_rate_halfwidth_deg_s (extents of the set in the
        slice, the other states zero), certified_area_fraction (the slice
        ellipse's area over the sampled region's), certificate_seconds,
        validation_failures and validation_samples, true_vdot_violations,
        the alternation's history, the fit's largest residuals, and the
        boundary in the slice (deg, deg/s) for plotting.
    """
    import time

    from bikebot_drake.analysis.roa import sampled_roa, simulate_batch

    wall = time.perf_counter()
    fun, n, scale, limits = (_gyro_model if cfg.controller == "gyro" else _eic_model)(cfg)
    exps, coef, resid = fit_polynomials(fun, n, 3, seed=seed)
    prog = MathematicalProgram()
    z = list(prog.NewIndeterminates(n, "z"))
    f = [to_polynomial(exps, coef[i], z) for i in range(n)]
    A = np.array(
        [[coef[i][exps.index(tuple(int(k == j) for k in range(n)))] for j in range(n)] for i in range(n)]
    )
    out = {"model": f"{cfg.controller} loop, {n} states, fitted degree 3 on |z| <= 1",
           "fit_residual_max": [float(r) for r in resid], "rho": None,
           "certified_roll_halfwidth_deg": None, "certified_area_fraction": None,
           "validation_failures": None}  # fmt: skip
    eig = np.linalg.eigvals(A)
    out["linear_eigenvalues"] = [[float(e.real), float(e.imag)] for e in eig]
    if not np.all(eig.real < 0):
        out["note"] = "linear part not Hurwitz: no quadratic certificate"
        out["certificate_seconds"] = time.perf_counter() - wall
        return out
    ij = (0, 1) if cfg.controller == "gyro" else (6, 7)
    lims = [(to_polynomial(exps, coef[row], z), bound) for _name, row, bound in limits]
    P, history = optimise_quadratic_V(f, z, quadratic_lyapunov(A), ij, iterations=iterations, limits=lims)
    rho = 0.0 if P is None else 1.0
    out["certificate_seconds"] = time.perf_counter() - wall
    out["history"] = [
        {**h, "halfwidths_deg": [math.degrees(h["halfwidths"][0] * scale[ij[0]]),
                                 math.degrees(h["halfwidths"][1] * scale[ij[1]])]}
        for h in history
    ]  # fmt: skip
    out["rho_sos"] = rho if rho > 0 else None
    if rho <= 0:
        return out
    rng = np.random.default_rng(seed + 1)
    Zs = _sample_ellipsoid(P, rho, samples, rng)
    # dV/dt of the true continuous loop at the samples (the fit's error shows here)
    F = fun(Zs)[:n]
    vdot = 2 * np.einsum("im,ij,jm->m", Zs, P, F)
    out["true_vdot_violations"] = int((vdot >= 0).sum())
    out["true_vdot_max_relative"] = float(np.max(vdot / np.einsum("im,im->m", Zs, Zs)))
    res = simulate_batch(cfg, _plant_states(cfg, scale[:, None] * Zs))
    failures = int((~res.recovered).sum())
    out.update(validation_samples=samples, validation_failures=failures, samples=samples, failures=failures)
    wr, ww = slice_halfwidths(P, rho, ij)
    out["certified_roll_halfwidth_deg"] = math.degrees(wr * scale[ij[0]])
    out["certified_roll_rate_halfwidth_deg_s"] = math.degrees(ww * scale[ij[1]])
    S = P[np.ix_(ij, ij)]
    area = (
        math.pi * rho / math.sqrt(np.linalg.det(S)) * math.degrees(scale[ij[0]]) * math.degrees(scale[ij[1]])
    )
    region = sampled_roa(cfg) if region is None else region
    out["certified_area_deg2_per_s"] = area
    out["certified_area_fraction"] = area / region.area_deg2_per_s if region.area_deg2_per_s > 0 else None
    th = np.linspace(0, 2 * np.pi, 73)
    c = np.array([np.cos(th), np.sin(th)])
    r = np.sqrt(rho / np.einsum("im,ij,jm->m", c, S, c))
    out["boundary_deg"] = np.degrees(np.array([scale[ij[0]] * r * c[0], scale[ij[1]] * r * c[1]])).tolist()
    if failures == 0:
        out["rho"] = float(rho)
        out["P"] = P.tolist()
        out["scale"] = scale.tolist()
        if scenario > 0:
            sc = scenario_level(cfg, P, scale, level_max=scenario_level_max, samples=scenario, check=scenario,
                                seed=seed + 2)  # fmt: skip
            wr, ww = slice_halfwidths(P, sc["level"], ij)
            rs = np.sqrt(sc["level"] / np.einsum("im,ij,jm->m", c, S, c))
            sc.update(roll_halfwidth_deg=math.degrees(wr * scale[ij[0]]),
                      roll_rate_halfwidth_deg_s=math.degrees(ww * scale[ij[1]]),
                      boundary_deg=np.degrees(np.array([scale[ij[0]] * rs * c[0],
                                                        scale[ij[1]] * rs * c[1]])).tolist())  # fmt: skip
            out["scenario"] = sc
    return out


# ---------------------------------------------------------------------------
# Taylor models with a rigorous remainder
# ---------------------------------------------------------------------------


class UndecidedGuardError(ValueError):
    """A comparison of intervals that holds for part of the box only: the
    field's branch is not fixed on the box, so no smooth Taylor model holds."""


def _down(x: float) -> float:
    return float(np.nextafter(x, -np.inf))


def _up(x: float) -> float:
    return float(np.nextafter(x, np.inf))


#: Relative widening of the libm functions' results (they are accurate to a
#: few ulps; this is 2^20 ulps)
_LIBM_SLACK = 2.0**-32


class Interval:
    """A closed interval [lo, hi] of reals, outward rounded (each result is
    widened by one ulp, the libm functions by :data:`_LIBM_SLACK`), so the
    true value of an expression lies in its interval evaluation.

    A scalar to numpy (np.sin etc. of an object call the methods of the same
    name), so :class:`bikebot_drake._jets.Jet` takes Intervals as
    coefficients: a jet of intervals encloses the Taylor coefficients of a
    function over a box. A comparison is a bool only if it holds for every
    pair of points of the two intervals (else :class:`UndecidedGuardError`).
    """

    __slots__ = ("lo", "hi")

    def __init__(self, lo, hi=None):
        hi = lo if hi is None else hi
        if not (lo <= hi):
            raise ValueError(f"Interval needs lo <= hi, got [{lo}, {hi}]")
        self.lo, self.hi = float(lo), float(hi)

    def __repr__(self):
        return f"Interval({self.lo!r}, {self.hi!r})"

    @property
    def mag(self) -> float:
        """max |x| over the interval."""
        return max(abs(self.lo), abs(self.hi))

    @staticmethod
    def _of(x) -> Interval:
        return x if isinstance(x, Interval) else Interval(float(x))

    @staticmethod
    def _foreign(x) -> bool:
        """A poison or a jet: it handles the operation (an Interval is a
        jet's constant coefficient)."""
        return not isinstance(x, (Interval, int, float, np.floating, np.integer))

    def __add__(self, other):
        if Interval._foreign(other):
            return NotImplemented
        o = Interval._of(other)
        return Interval(_down(self.lo + o.lo), _up(self.hi + o.hi))

    __radd__ = __add__

    def __neg__(self):
        return Interval(-self.hi, -self.lo)

    def __pos__(self):
        return self

    def __sub__(self, other):
        if Interval._foreign(other):
            return NotImplemented
        return self + (-Interval._of(other))

    def __rsub__(self, other):
        if Interval._foreign(other):
            return NotImplemented
        return Interval._of(other) + (-self)

    def __mul__(self, other):
        if Interval._foreign(other):
            return NotImplemented
        o = Interval._of(other)
        p = [self.lo * o.lo, self.lo * o.hi, self.hi * o.lo, self.hi * o.hi]
        return Interval(_down(min(p)), _up(max(p)))

    __rmul__ = __mul__

    def __truediv__(self, other):
        if Interval._foreign(other):
            return NotImplemented
        o = Interval._of(other)
        if o.lo <= 0.0 <= o.hi:
            return _POISON  # no enclosure: a result that depends on it is refused
        inv = Interval(_down(1.0 / o.hi), _up(1.0 / o.lo))
        return self * inv

    def __rtruediv__(self, other):
        if Interval._foreign(other):
            return NotImplemented
        return Interval._of(other) / self

    def __pow__(self, k):
        if not isinstance(k, (int, np.integer)) or k < 0:
            raise TypeError(f"Interval ** {k!r}: only nonnegative integer powers")
        if k % 2 == 0 and self.lo < 0 < self.hi:
            return Interval(0.0, _up(self.mag**k))
        a, b = sorted((self.lo**k, self.hi**k))
        return Interval(_down(a), _up(b))

    def _widen(self, lo, hi):
        s = _LIBM_SLACK * max(abs(lo), abs(hi), 1e-300)
        return Interval(lo - s, hi + s)

    def _periodic(self, fn, offset: float):
        """fn (sin or cos) over the interval: the endpoints' values and +-1
        at each extremum offset + k pi inside (pi is rounded, so a near
        miss counts too). Evaluated at the endpoints themselves, not at a
        shifted argument, so sin(0) is 0."""
        if self.hi - self.lo >= 2 * math.pi:
            return Interval(-1.0, 1.0)
        lo, hi = self.lo, self.hi
        vals = [fn(lo), fn(hi)]
        k0, k1 = math.floor((lo - offset) / math.pi) - 1, math.ceil((hi - offset) / math.pi) + 1
        for k in range(k0, k1 + 1):
            x = offset + k * math.pi
            if lo - 1e-9 <= x <= hi + 1e-9:
                vals.append(fn(x))
                vals.append(math.copysign(1.0, fn(x)))
        out = self._widen(min(vals), max(vals))
        return Interval(max(out.lo, -1.0), min(out.hi, 1.0))

    def sin(self):
        return self._periodic(math.sin, math.pi / 2)

    def cos(self):
        return self._periodic(math.cos, 0.0)

    def tan(self):
        return self.sin() / self.cos()

    def arctan(self):
        return self._widen(math.atan(self.lo), math.atan(self.hi))

    def arctan2(self, x):
        """arctan2(self, x) for x > 0 on the whole interval (arctan(self / x),
        the branch of a heading near 0); poison otherwise."""
        x = Interval._of(x)
        if x.lo <= 0.0:
            return _POISON
        return (self / x).arctan()

    def sqrt(self):
        if self.lo < 0:
            return _POISON
        return self._widen(math.sqrt(self.lo), math.sqrt(self.hi))

    def _cmp(self, other, strict: bool, less: bool):
        o = Interval._of(other)
        a, b = (self, o) if less else (o, self)
        # a < b everywhere, or a >= b everywhere (and the same for <=)
        if a.hi < b.lo or (not strict and a.hi <= b.lo):
            return True
        if a.lo > b.hi or (strict and a.lo >= b.hi):
            return False
        raise UndecidedGuardError(f"comparison {a!r} {'<' if strict else '<='} {b!r} undecided on the box")

    def __lt__(self, other):
        return self._cmp(other, True, True)

    def __le__(self, other):
        return self._cmp(other, False, True)

    def __gt__(self, other):
        return self._cmp(other, True, False)

    def __ge__(self, other):
        return self._cmp(other, False, False)

    def __abs__(self):
        if self.lo >= 0:
            return self
        if self.hi <= 0:
            return -self
        return Interval(0.0, self.mag)

    absolute = __abs__


class _Poison:
    """The value of a branch picked by an undecided guard: it absorbs every
    operation, so a result that depends on such a branch is known to be
    invalid (while a branch that a decided guard drops takes it away)."""

    traced = False

    def _self(self, *_):
        return self

    __add__ = __radd__ = __sub__ = __rsub__ = __mul__ = __rmul__ = _self
    __truediv__ = __rtruediv__ = __pow__ = __neg__ = __pos__ = __abs__ = _self
    sin = cos = tan = arctan = sqrt = absolute = _self

    def __repr__(self):
        return "POISON"


_POISON = _Poison()


def _separated(a, b):
    """+1 if a > b strictly everywhere, -1 if a < b strictly everywhere, 0 if
    neither (intervals, floats or arrays of floats; poison: 0)."""
    if isinstance(a, _Poison) or isinstance(b, _Poison):
        return 0
    if isinstance(a, Interval) or isinstance(b, Interval):
        A, B = Interval._of(a), Interval._of(b)
        return 1 if A.lo > B.hi else (-1 if A.hi < B.lo else 0)
    a, b = np.asarray(a, float), np.asarray(b, float)
    return 1 if np.all(a > b) else (-1 if np.all(a < b) else 0)


class _Guard:
    """The outcome of comparing jets by their values at t = 0 (over the box,
    for interval coefficients): ``where`` takes it through its selection
    hook (the protocol of bikebot_drake._compile's tracer), picking a branch
    when the comparison holds strictly on the whole box and poisoning the
    result when it does not (the function is not smooth there)."""

    traced = True

    def __init__(self, sign: int, want: tuple):
        self.value = None if sign == 0 else sign in want

    def select(self, a, b):
        if self.value is None:
            orders = [x.order for x in (a, b) if isinstance(x, BranchJet)]
            return BranchJet((_POISON,) * (max(orders) + 1)) if orders else _POISON
        return a if self.value else b


def _c0(x):
    return x.c[0] if isinstance(x, BranchJet) else x


def _branch_jet_class():
    from bikebot_drake._jets import Jet

    def cmp(want):
        return lambda self, other: _Guard(_separated(_c0(self), _c0(other)), want)

    def absolute(self):
        sign = _separated(_c0(self), 0.0)
        if sign == 0:
            return BranchJet((_POISON,) * len(self.c))
        return self if sign > 0 else -self

    def array_ufunc(self, ufunc, method, *inputs, **kwargs):
        if ufunc is np.absolute and method == "__call__":
            return absolute(self)
        return Jet.__array_ufunc__(self, ufunc, method, *inputs, **kwargs)

    body = {
        "__slots__": (),
        # nested under the jets the laws build themselves (the EIC's jets in
        # tau along N_ext): those take a BranchJet as a constant coefficient
        "level": 1,
        # eic_laws._value leaves it itself, as it does the compiled path's traced scalars
        "traced": True,
        "__lt__": cmp((-1,)), "__le__": cmp((-1,)), "__gt__": cmp((1,)), "__ge__": cmp((1,)),
        "__abs__": absolute, "absolute": absolute, "__array_ufunc__": array_ufunc,
        "__doc__": (
            "A Jet in the state's direction t (nesting level 1) that can be "
            "compared (by its value at t = 0, see _Guard) and take abs: the "
            "laws' guards and |x| run on it, so a Taylor model of a field with "
            "branches holds where the branches are fixed."
        ),
    }  # fmt: skip
    return type("BranchJet", (Jet,), body)


BranchJet = _branch_jet_class()


def _homogeneous_exponents(n: int, k: int):
    return list(_compositions(n, k))


class _Dual:
    """a + b e with e^2 = 0 (a, b: floats, arrays, jets, intervals): V at
    x + e f(x) is V(x) + e dV/dt, so a Lyapunov rate is a field of its own."""

    __slots__ = ("a", "b")

    def __init__(self, a, b):
        self.a, self.b = a, b

    def __add__(self, o):
        return _Dual(self.a + o.a, self.b + o.b) if isinstance(o, _Dual) else _Dual(self.a + o, self.b)

    __radd__ = __add__

    def __neg__(self):
        return _Dual(-self.a, -self.b)

    def __sub__(self, o):
        return self + (-o)

    def __rsub__(self, o):
        return (-self) + o

    def __mul__(self, o):
        if isinstance(o, _Dual):
            return _Dual(self.a * o.a, self.a * o.b + self.b * o.a)
        return _Dual(self.a * o, self.b * o)

    __rmul__ = __mul__

    def __truediv__(self, o):
        if isinstance(o, _Dual):
            return _Dual(self.a / o.a, (self.b * o.a - self.a * o.b) / (o.a * o.a))
        return _Dual(self.a / o, self.b / o)

    def __pow__(self, k):
        if not isinstance(k, (int, np.integer)) or k < 0:
            raise TypeError(f"_Dual ** {k!r}: only nonnegative integer powers")
        out = 1.0
        for _ in range(k):
            out = self * out
        return out

    def sin(self):
        return _Dual(np.sin(self.a), np.cos(self.a) * self.b)

    def cos(self):
        return _Dual(np.cos(self.a), -np.sin(self.a) * self.b)


def rate_field(field, V, scale=None):
    """dV/dt along ``field`` as a one-component field (for
    :func:`taylor_polynomials` and :func:`taylor_remainder_bound`): V called
    on dual numbers x + e x' (x = scale z, x' = scale field(z)), so V is
    any function written with + - * / ** sin cos (e.g.
    gyro_laws.orbital_lyapunov), not a polynomial of this module."""

    def g(z):
        F = field(z)
        s = np.ones(len(z)) if scale is None else np.asarray(scale, float)
        return [V(*[_Dual(s[k] * z[k], s[k] * F[k]) for k in range(len(z))]).b]

    return g


def taylor_polynomials(field, n: int, degree: int = 3, seed: int = 0):
    """The Taylor polynomial at z = 0 (to ``degree``, no constant term) of
    each component of ``field``, from jets of the field along directions:
    along z(t) = t u the t^k coefficient is the homogeneous part h_k(u), so
    h_k's coefficients solve a square-or-taller linear system in the values
    at random directions u (exact up to rounding; no step size).

    Args:
        field: field(z) -> list of n components, z a list of n scalars
            written with what :class:`~bikebot_drake._jets.Jet` supports.

    Returns:
        (exponents, coefficients (components, n_monomials) in the order of
        :func:`_exponents`, largest relative residual of the linear solves).
    """
    from bikebot_drake._jets import coefficient

    Jet = BranchJet
    rng = np.random.default_rng(seed)
    exps = _exponents(n, degree)
    worst = 0.0
    m = 3 * len(_homogeneous_exponents(n, degree)) + 4
    U = rng.standard_normal((n, m))
    zero = np.zeros(m)
    out = field([Jet((zero, U[i]) + (zero,) * (degree - 1)) for i in range(n)])
    coef = np.zeros((len(out), len(exps)))
    for k in range(1, degree + 1):
        ek = _homogeneous_exponents(n, k)
        M = np.stack([np.prod(U ** np.array(e)[:, None], axis=0) for e in ek], axis=1)
        for i in range(len(out)):
            if isinstance(coefficient(out[i], k, 1), _Poison):
                raise UndecidedGuardError(f"component {i}: a guard of the field is undecided at z = 0")
            y = np.broadcast_to(np.asarray(coefficient(out[i], k, 1), float), (m,))
            c, *_ = np.linalg.lstsq(M, y, rcond=None)
            worst = max(worst, float(np.abs(M @ c - y).max() / max(np.abs(y).max(), 1e-300)))
            for e, ci in zip(ek, c, strict=True):
                coef[i, exps.index(e)] = ci
    return exps, coef, worst


def taylor_remainder_bound(field, n: int, halfwidths, degree: int = 3, *, max_boxes: int = 1,
                           weights=None, stats: dict | None = None,
                           direction_split=None) -> np.ndarray:  # fmt: skip
    """M_i with |f_i(z) - T_i(z)| <= M_i max_j |z_j / h_j|^(degree + 1) for
    every z in the box |z_j| <= h_j, T the Taylor polynomial of
    :func:`taylor_polynomials`.

    Lagrange's remainder: f_i(z) - T_i(z) is the t^(d+1) coefficient of
    f_i along t -> xi + t z for some xi on the segment [0, z], a point of the
    box. One jet of order d + 1 with interval coefficients (base point the
    box, direction the box) encloses that coefficient for every xi and every
    direction in the box at once; with z = ||z/h||_inf w, w in the box, it
    scales as ||z/h||_inf^(d+1). Rigorous up to the enclosures' rounding
    (outward by an ulp per operation; :class:`Interval`).

    The base point's box may be split (``max_boxes`` > 1): xi lies in one
    of the pieces, so the largest bound over the pieces (each with the
    whole box as direction) is a bound. A piece is split in two, along the
    coordinate of the largest ``weights_j`` x (its width / h_j), when a
    guard of the field is undecided on it or its root has no enclosure:
    interval evaluation over-estimates the values a guard compares (the
    dependency problem), and it does so less on smaller pieces.

    The direction box may be split too (``direction_split``): the point xi
    of Lagrange's form is theta z, theta in [0, 1], so for the directions z
    in a piece W of the box the base point lies in hull(0, W), not in the
    whole box. Each piece W is evaluated with its own base box hull(0, W)
    (split further on undecided guards as above); by homogeneity of the
    coefficient in z (z = ||z/h||_inf w, w on the box's boundary, and
    theta ||z/h|| w in hull(0, W)) the largest bound over the pieces is M.
    On the EIC loop the dependency problem sits in the steering coordinate
    (docs/roa.md): splitting its direction at 0 halves that coordinate of
    the base box and cuts the order-6 bound 2.3-fold.

    Args:
        stats: if given, receives "boxes" (pieces evaluated).
        direction_split: (coordinates, N): each coordinate's direction
            interval [-h_j, h_j] cut into 2N equal pieces (N = 1: at 0),
            every combination evaluated ((2N)^len(coordinates) pieces).

    Raises:
        UndecidedGuardError: a branch of the field is not fixed on a piece
            and ``max_boxes`` pieces do not settle it.
    """
    h = np.array([float(x) for x in halfwidths])
    if direction_split is None:
        return _remainder_on_piece(field, n, h, [(-hi, hi) for hi in h], degree, max_boxes, weights, stats)
    coords, N = direction_split
    edges = [np.linspace(-h[j], h[j], 2 * int(N) + 1) for j in coords]
    M, total = None, 0
    for ks in itertools.product(range(2 * int(N)), repeat=len(coords)):
        d = [(-hi, hi) for hi in h]
        for j, k, e in zip(coords, ks, edges, strict=True):
            d[j] = (float(e[k]), float(e[k + 1]))
        st = {}
        Mk = _remainder_on_piece(field, n, h, d, degree, max_boxes, weights, st)
        total += st["boxes"]
        M = Mk if M is None else np.maximum(M, Mk)
    if stats is not None:
        stats["boxes"] = total
    return M


def _remainder_on_piece(field, n, h, direction, degree, max_boxes, weights, stats):
    """The bound of :func:`taylor_remainder_bound` for the directions in the
    box ``direction`` ((lo, hi) per coordinate, inside |z_j| <= h_j), base
    points in hull(0, direction), split on undecided guards."""
    from bikebot_drake._jets import coefficient

    w = np.ones(n) if weights is None else np.asarray(weights, float)
    full = [Interval(*d) for d in direction]
    zero = Interval(0.0)
    M = None
    pending, evaluated = [[(min(0.0, lo), max(0.0, hi)) for lo, hi in direction]], 0
    while pending:
        piece = pending.pop()
        evaluated += 1
        note = None
        try:
            out = field([BranchJet((Interval(*piece[i]), full[i]) + (zero,) * degree) for i in range(n)])
            r = [coefficient(out[i], degree + 1, 1) for i in range(len(out))]
            bad = [i for i, ri in enumerate(r) if isinstance(ri, _Poison)]
            if bad:
                note = f"component {bad[0]}: a guard of the field is undecided"
        except UndecidedGuardError as e:
            note = str(e)
        if note is None:
            mags = np.array([Interval._of(ri).mag for ri in r])
            M = mags if M is None else np.maximum(M, mags)
            continue
        if evaluated + len(pending) + 2 > max_boxes:
            raise UndecidedGuardError(f"{note} on the box {h.tolist()} ({evaluated} pieces evaluated)")
        k = int(np.argmax(w * np.array([hi - lo for lo, hi in piece]) / h))
        lo, hi = piece[k]
        mid = 0.5 * (lo + hi)
        pending.append(piece[:k] + [(lo, mid)] + piece[k + 1 :])
        pending.append(piece[:k] + [(mid, hi)] + piece[k + 1 :])
    if stats is not None:
        stats["boxes"] = evaluated
    return M


def _remainder_parts(field, n: int, halfwidths, degree: int, higher, **kwargs):
    """The two parts of f - T_d = (T_D - T_d) + (f - T_D) on the box |z_j| <= h_j
    (:func:`higher_order_remainder_bound`), with w = z / h:

    - per monomial a_alpha z^alpha of degree k in d+1..D, |w^alpha| <= sum_j
      (alpha_j / k) |w_j|^(d+1) on the box (|w_j| <= 1 lowers each exponent
      to (d+1) alpha_j / k, then the weighted AM-GM inequality), so
      |T_D - T_d| <= sum_j W_ij |w_j|^(d+1) with W_ij = sum_alpha |a_alpha| h^alpha alpha_j / k;
      sum_j W_ij is the sum |a_alpha| h^alpha of the max-norm bound;
    - |f - T_D| <= M_D ||w||_inf^(D+1), the interval jet of order D + 1.

    Returns:
        (W (components, n), M_D (components,)), both rounded outward.
    """
    exps, coef = higher
    D = max(sum(e) for e in exps)
    h = np.asarray(halfwidths, float)
    top = [k for k, e in enumerate(exps) if sum(e) > degree]
    hp = np.array([np.prod(h ** np.array(exps[k])) for k in top])
    share = np.array([np.array(exps[k], float) / sum(exps[k]) for k in top])  # (monomials, n)
    W = (np.abs(np.asarray(coef)[:, top]) * hp) @ share
    # outward for the float sums: a relative 1e-12 is far above their rounding
    return W * (1 + 1e-12), taylor_remainder_bound(field, n, h, D, **kwargs)


def higher_order_remainder_bound(field, n: int, halfwidths, degree: int, higher, **kwargs) -> np.ndarray:
    """M_i as :func:`taylor_remainder_bound` gives (|f_i - T_i| <= M_i
    ||z/h||_inf^(d+1) on the box, T of degree d = ``degree``), from a
    Taylor polynomial of higher degree D at 0 and the interval remainder of
    that one:

        f - T = (T_D - T) + (f - T_D),
        |T_D - T| <= sum over the monomials of degree d+1..D of |a_alpha| h^alpha ||z/h||^(d+1),
        |f - T_D| <= M_D ||z/h||^(D+1) <= M_D ||z/h||^(d+1)     (||z/h||_inf <= 1 on the box).

    The interval jet over-estimates its top coefficient by the dependency
    problem (on the EIC loop, 400 times the sampled maximum of the 4th
    coefficient); here that loss moves to the coefficient of order D + 1,
    which is smaller by the box's width to the power D - d, while the terms
    in between are the Taylor coefficients at 0 themselves (floats, like T's).

    Args:
        higher: (exponents, coefficients) of :func:`taylor_polynomials` of
            ``field`` to degree D > degree.
        kwargs: for the :func:`taylor_remainder_bound` of order D + 1.
    """
    W, M_D = _remainder_parts(field, n, halfwidths, degree, higher, **kwargs)
    return W.sum(axis=1) * (1 + 1e-12) + M_D


def remainder_weights(field, n: int, halfwidths, degree: int, higher, **kwargs) -> np.ndarray:
    """C (components, n) with |f_i(z) - T_i(z)| <= sum_j C_ij (z_j / h_j)^(d+1)
    for every z in the box |z_j| <= h_j (d = ``degree``, d + 1 even): the
    per-coordinate form of :func:`higher_order_remainder_bound`. Each
    monomial of T_D - T_d is charged to the coordinates it contains, in
    proportion to their exponents (:func:`_remainder_parts`), and the
    interval part M_D to every coordinate (||w||_inf^(d+1) <= sum_j w_j^(d+1)).
    So C_ij <= M_i (the max-norm bound) for every j, and a coordinate that
    the higher terms barely involve (a thin axis of the box) gets only its
    own share, instead of all of M_i over h_j^(d+1) in the SOS term.
    """
    W, M_D = _remainder_parts(field, n, halfwidths, degree, higher, **kwargs)
    return W + M_D[:, None]


def marginal_lyapunov(A: np.ndarray, solver=None) -> np.ndarray | None:
    """A P with P >= I and A'P + PA <= 0 (one SDP, least trace), for a
    linear part with eigenvalues on the imaginary axis, where A'P + PA = -I
    has no solution; None if there is none."""
    n = A.shape[0]
    prog = MathematicalProgram()
    P = prog.NewSymmetricContinuousVariables(n, "P")
    prog.AddPositiveSemidefiniteConstraint(P - np.eye(n))
    prog.AddPositiveSemidefiniteConstraint(-(A.T @ P + P @ A))
    prog.AddLinearCost(np.trace(P))
    result = (solver or ClarabelSolver()).Solve(prog)
    if not result.is_success():
        return None
    P = result.GetSolution(P)
    return 0.5 * (P + P.T)


def evaluate_polynomials(exps, coef, Z: np.ndarray) -> np.ndarray:
    """The polynomials (rows of ``coef`` over ``exps``) at the points Z (n, m).
    Each power Z_i ** d is taken once (numpy's power of a row by a column of
    exponents, as for one monomial's column, so the same numbers) and each
    monomial is their product in the order of the variables (as ``np.prod``
    over them): the same values as one power per monomial and variable,
    without its repeats (an RK4 loop that evaluates V at every step spent
    most of its time there)."""
    Z = np.asarray(Z)
    E = np.asarray(exps).reshape(len(exps), len(Z))
    powers = []
    for i in range(len(Z)):
        degrees = np.unique(E[:, i])
        table = Z[i][None, :] ** degrees[:, None]
        powers.append(dict(zip(degrees.tolist(), table, strict=True)))
    columns = []
    for e in E.tolist():
        m = powers[0][e[0]]
        for i in range(1, len(e)):
            m = m * powers[i][e[i]]
        columns.append(m)
    return coef @ np.stack(columns, axis=1).T


#: The remainder's SOS terms of :func:`rigorous_margin_step`
REMAINDER_FORMS = ("quadratic", "quartic", "V")


def _check_margin_options(form, power) -> None:
    """A ValueError naming ``form`` or ``power`` if the margin step does not
    know it (an unknown form would otherwise be taken as the quadratic one)."""
    if form not in REMAINDER_FORMS:
        raise ValueError(f"form: {form!r} is not one of {', '.join(REMAINDER_FORMS)}")
    if power not in (2, 4):
        raise ValueError(f"power: {power!r} is not 2 or 4")


def _at_unit_level(p: Polynomial, level: float) -> Polynomial:
    """p(sqrt(level) w) / level, in the same indeterminates (named z, read
    as w): each monomial of degree d scaled by level^(d/2 - 1)."""
    s = math.sqrt(level)
    return Polynomial(
        {m: c * (s ** m.total_degree() / level) for m, c in p.monomial_to_coefficient_map().items()}
    )


def rigorous_margin_step(f, z, P: np.ndarray, level: float, M: np.ndarray, *, power: int = 2,
                         form: str = "quadratic", solver=None, halfwidths=None,
                         return_multiplier: bool = False):  # fmt: skip
    """The multiplier step for the true field f + r, |r_i| <= M_i ||z/h||_inf^(d+1):
    h the halfwidths of the box around {z'Pz <= level}, and on the set

        dV/dt <= grad V . T + sum_i |d_i V| M_i ||z/h||_inf^(d+1)
              <= grad V . T + K z' H^-2 z,   K = 2 sqrt(level) sum_i sqrt(P_ii) M_i

    (|d_i V| = 2 |e_i'Pz| <= 2 sqrt(P_ii) sqrt(z'Pz) by Cauchy-Schwarz,
    ||z/h||_inf^(d+1) <= ||z/h||_inf^2 <= z'H^-2 z in the box). So

        -grad V . T - K z'H^-2 z - lambda (level - V) - eps z'z  SOS,  lambda SOS,

    with eps > 0 proves dV/dt <= -eps z'z on the set for the true field.
    ``power=4`` uses ||z/h||_inf^(d+1) <= (z'H^-2 z)^2 (d >= 3) and the
    margin eps (z'z)^2 instead: for a loop whose linear part is only
    marginally stable (a center), whose decay comes from cubic terms.
    ``form="quartic"`` (with power 2) bounds ||z/h||_inf^(d+1) by
    sum_i (z_i/h_i)^4 instead: near 0 it vanishes to 4th order, so the
    remainder no longer competes with the linear decay there, at the price
    of up to n times z'H^-2 z where one |z_i / h_i| is 1. ``form="V"``
    bounds it by (V / level)^2: |z_i| <= sqrt((P^-1)_ii z'Pz) = h_i sqrt(V /
    level) for every z (Cauchy-Schwarz), so ||z/h||_inf^4 <= (V / level)^2
    everywhere; quartic at 0 too, without the 1 / h_i^4 coefficients that a
    thin box axis puts into the quartic form.

    A 2-D ``M`` (components, n) is the per-coordinate bound of
    :func:`remainder_weights`, |r_i| <= sum_j M_ij (z_j/h_j)^4: with
    ``form="quartic"`` the term is sum_j K_j (z_j/h_j)^4, K_j = 2 sqrt(level)
    sum_i sqrt(P_ii) M_ij (each K_j <= the K of the max-norm M); other forms
    take its row sums (|r_i| <= (sum_j M_ij) ||w||_inf^4 on the box).

    Args:
        halfwidths: the box the remainder ``M`` was bounded on, if larger
            than the set's own bounding box (it must contain the set).
        return_multiplier: also return the multiplier lambda (a Polynomial;
            None if the program fails).

    Returns:
        (eps, K, halfwidths), and lambda if asked: eps = -inf if the program
        fails; K an array (one per coordinate) for a 2-D ``M``.

    Raises:
        ValueError: ``form`` or ``power`` not one of the above (named).
    """
    _check_margin_options(form, power)
    zs = Variables(z)
    h = np.sqrt(level * np.diag(np.linalg.inv(P)))
    if halfwidths is not None:
        hb = np.asarray(halfwidths, float)
        if np.any(hb < h * (1 - 1e-12)):
            raise ValueError(f"halfwidths {hb.tolist()} do not contain the set's box {h.tolist()}")
        h = hb
    M = np.asarray(M, float)
    per_coordinate = M.ndim == 2 and form == "quartic" and power == 2
    if M.ndim == 2 and not per_coordinate:
        M = M.sum(axis=1)
    if per_coordinate:
        K = 2.0 * math.sqrt(level) * (np.sqrt(np.diag(P)) @ M)
    else:
        K = 2.0 * math.sqrt(level) * float(np.sum(np.sqrt(np.diag(P)) * M))
    prog = MathematicalProgram()
    prog.AddIndeterminates(z)
    V = _quadratic(P, z, zs)
    zz = sum(Polynomial(zi * zi, zs) for zi in z)
    ww = sum(Polynomial(zi * zi / hi**2, zs) for zi, hi in zip(z, h, strict=True))
    if power == 4:
        robust, zz = K * ww * ww, zz * zz
    elif per_coordinate:
        robust = sum(Polynomial(Kj * zi**4 / hi**4, zs) for Kj, zi, hi in zip(K, z, h, strict=True))
    elif form == "quartic":
        robust = K * sum(Polynomial(zi**4 / hi**4, zs) for zi, hi in zip(z, h, strict=True))
    elif form == "V":
        robust = K * (V * V) * (1.0 / level**2)
    else:
        robust = K * ww
    lam, _ = prog.NewSosPolynomial(zs, 2)
    eps = prog.NewContinuousVariables(1, "eps")[0]
    condition = -_vdot(V, f, z) - robust - lam * (level - V) - Polynomial(eps, zs) * zz
    # posed at level 1: z = sqrt(level) w and the whole condition / level (an SOS polynomial stays
    # one under both, so the program is the same; only its scaling changes). In z, a small level
    # puts lambda's constant term into coefficients of order level, below the solver's tolerance:
    # an unstable loop (x' = -y, y' = 2x + 1.5y) was "certified" with eps at its bound at 1.2e-12
    prog.AddSosConstraint(_at_unit_level(condition, level))
    prog.AddBoundingBoxConstraint(-1e3, 1e3, eps)
    prog.AddLinearCost(-eps)
    result = (solver or _solver()).Solve(prog)
    eps_v = float(result.GetSolution(eps)) if result.is_success() else -math.inf
    if return_multiplier:
        return eps_v, K, h, (result.GetSolution(lam) if result.is_success() else None)
    return eps_v, K, h


def rigorous_level(field, n: int, P: np.ndarray, *, level_max: float, degree: int = 3, tol: float = 0.02,
                   remainder: bool = True, power: int = 2, form: str = "quadratic", max_boxes: int = 1,
                   extra_orders: int = 0, log=None, weights: bool = False, taylor=None, higher=None,
                   level_known: float | None = None, direction_split=None) -> dict:  # fmt: skip
    """The largest level s (to ``tol``, relative, by bisection) at which the
    Taylor model of ``field`` with its rigorous remainder certifies
    {z'Pz <= s} (:func:`rigorous_margin_step`), the remainder bounded on the
    set's bounding box at each trial level. ``remainder=False`` drops the
    remainder (M = 0): the certificate of the Taylor polynomial alone, not
    of the field, for comparison. ``extra_orders`` = k > 0 bounds the
    remainder through the Taylor polynomial of degree d + k
    (:func:`higher_order_remainder_bound`), a much tighter bound for a long
    chain of operations such as the EIC law; with ``weights`` (and
    ``form="quartic"``) in its per-coordinate form (:func:`remainder_weights`).

    Args:
        taylor: (exps, coef, residual) of :func:`taylor_polynomials` of degree
            ``degree``, if already computed (it is the same for every P).
        higher: (exps, coef) of degree ``degree + extra_orders``, likewise.
        level_known: a level already certified for this P (e.g. by the V
            step's program): the search goes up from it to ``level_max``
            instead of down from ``level_max``, and never returns less.
        direction_split: of :func:`taylor_remainder_bound` (the interval
            remainder's direction box split, each piece with its own base box).

    Returns:
        a dict: level (0.0 if none), eps and K at it, the remainder bounds M
        (max-norm form, per component) and with ``weights`` C (per
        coordinate), the Taylor model (exps, coef) and its solve residual,
        the trials.

    Raises:
        ValueError: an even ``degree`` (dV/dt of the model would have odd
            degree, which no SOS program certifies: the solver refuses the
            program outright), or a ``form`` or ``power`` the margin step
            does not know, each named.
    """
    if degree < 1 or degree % 2 == 0:
        raise ValueError(f"degree: {degree!r} is not an odd degree >= 1 (dV/dt would have odd degree)")
    _check_margin_options(form, power)
    exps, coef, resid = taylor if taylor is not None else taylor_polynomials(field, n, degree)
    if higher is None and extra_orders > 0:
        higher = taylor_polynomials(field, n, degree + extra_orders)[:2]
    if extra_orders <= 0:
        higher = None
    prog = MathematicalProgram()
    z = list(prog.NewIndeterminates(n, "z"))
    f = [to_polynomial(exps, coef[i], z) for i in range(n)]
    trials = []

    def bound(h):
        if not remainder:
            return np.zeros(len(coef)), None
        if higher is None:
            return taylor_remainder_bound(field, n, h, degree, max_boxes=max_boxes,
                                          direction_split=direction_split), None  # fmt: skip
        W, M_D = _remainder_parts(
            field, n, h, degree, higher, max_boxes=max_boxes, direction_split=direction_split
        )
        M = W.sum(axis=1) * (1 + 1e-12) + M_D
        return M, (W + M_D[:, None] if weights else None)

    def ok(s):
        h = np.sqrt(s * np.diag(np.linalg.inv(P)))
        try:
            M, C = bound(h)
        except UndecidedGuardError as e:
            trials.append({"level": s, "eps": -math.inf, "note": str(e)})
            return False, None
        eps, K, _ = rigorous_margin_step(f, z, P, s, (M if C is None else C)[:n], power=power, form=form)
        trials.append({"level": s, "eps": eps, "K": np.asarray(K).tolist(), "M": M.tolist()})
        if log:
            log(trials[-1])
        return eps > 0, (eps, K, M, C)

    lo, hi, best = 0.0, float(level_max), None
    if level_known is not None and level_known > 0:
        good, info = ok(float(level_known))
        if good:
            lo, best = float(level_known), info
    if best is None:
        good, info = ok(hi)
        if good:
            lo, best = hi, info
        else:
            s = hi
            for _ in range(40):  # find a certified level from above, by factors of 4
                s /= 4.0
                good, info = ok(s)
                if good:
                    lo, best = s, info
                    break
                hi = s
    while best is not None and hi - lo > tol * lo:
        mid = math.sqrt(lo * hi)
        good, info = ok(mid)
        lo, hi, best = (mid, hi, info) if good else (lo, mid, best)
    out = {"level": lo if best else 0.0, "taylor_exponents": exps, "taylor_coefficients": coef,
           "taylor_solve_residual": resid, "trials": trials}  # fmt: skip
    if best:
        out.update(eps=best[0], K=np.asarray(best[1]).tolist(), M=best[2].tolist())
        if best[3] is not None:
            out["C"] = best[3].tolist()
    return out


def rigorous_optimise_V(field, n: int, P: np.ndarray, slice_index, *, level: float, higher, taylor=None,
                        iterations: int = 1, inflate: float = 1.0, limit=None, degree: int = 3,
                        eps_fraction: float = 0.5, level_max_factor: float = 2.0, tol: float = 0.05,
                        rtol: float = 0.02, log=None, direction_split=None) -> dict:  # fmt: skip
    """The alternation of :func:`optimise_quadratic_V` with the remainder in
    both steps, so V is shaped to the set that survives the remainder (not
    to the Taylor cubic alone). From P certified at ``level`` (by
    :func:`rigorous_level` with ``weights``), each V step:

    1. normalises V = z'Pz / level (certified at 1) and fixes the box h =
       ``inflate`` x the set's bounding box; the per-coordinate remainder C
       on h (:func:`remainder_weights`), the multiplier lambda and the
       margin eps of :func:`rigorous_margin_step` on h;
    2. with lambda, h, C and the remainder term's K_j fixed, finds the P
       with the largest slice (:func:`reshape_V`): {V <= 1} inside h, P_ii
       at most its old value (so |d_i V| <= 2 sqrt(P_ii) and K_j hold),
       margin ``eps_fraction`` x eps, and, with ``limit`` = (component k,
       b), the command's cubic plus its remainder on h at most b on the
       set (its S-procedure multipliers fixed). The old P satisfies all of
       it, so the program is feasible;
    3. re-certifies the new P by :func:`rigorous_level` (weights, the
       remainder re-bounded on the new set's own box, from level 1 up to
       ``level_max_factor``) and the limit on that set; it is kept only if
       certified and its slice is larger.

    So no step loses a certified level: a new P that fails the re-check is
    dropped and the last certified one returned. Stops after
    ``iterations`` V steps or when the slice's smaller extent grows by less
    than ``rtol``.

    Args:
        higher: (exps, coef) of :func:`taylor_polynomials` of degree > ``degree``.
        taylor: (exps, coef, residual) of degree ``degree`` (computed if None).

    Returns:
        a dict: P (of the best, certified at ``level``), level, eps, K, M
        and C of its certificate, the limit's bound on the set, and per step
        the history (halfwidths, level, eps, certified, the reason a step
        stopped).
    """
    exps, coef, resid = taylor if taylor is not None else taylor_polynomials(field, n, degree)
    taylor = (exps, coef, resid)
    prog = MathematicalProgram()
    z = list(prog.NewIndeterminates(n, "z"))
    zs = Variables(z)
    f = [to_polynomial(exps, coef[i], z) for i in range(n)]
    cmd = to_polynomial(exps, coef[limit[0]], z) if limit is not None else None

    def limit_bound(Pn, M_k):
        if cmd is None:
            return None, None, None
        hi, s_hi = bound_on_set(cmd, z, Pn, 1.0)
        lo, s_lo = bound_on_set(-cmd, z, Pn, 1.0)
        return max(hi, lo) + float(M_k), s_hi, s_lo

    best = {"P": np.asarray(P, float) / level, "level": 1.0}
    w0 = slice_halfwidths(best["P"], 1.0, slice_index)
    history = [{"step": 0, "halfwidths": list(w0), "level_of_given_P": level, "certified": True}]
    if log:
        log(history[-1])
    for k in range(1, iterations + 1):
        Pn = best["P"]
        tight = np.sqrt(np.diag(np.linalg.inv(Pn)))
        step = {"step": k}
        for grow in [inflate, 1.0] if inflate > 1.0 else [1.0]:
            h = grow * tight
            C = remainder_weights(field, n, h, degree, higher, direction_split=direction_split)
            eps, K, _, lam = rigorous_margin_step(f, z, Pn, 1.0, C[:n], form="quartic", halfwidths=h,
                                                  return_multiplier=True)  # fmt: skip
            M_box = C.sum(axis=1)  # a max-norm bound on h
            b_cmd, s_hi, s_lo = limit_bound(Pn, M_box[limit[0]]) if limit is not None else (None, None, None)
            if eps > 0 and (limit is None or b_cmd <= limit[1]):
                break
        step.update(inflate=grow, eps_old_on_box=eps, limit_bound_old_on_box=b_cmd)
        if not (eps > 0 and (limit is None or b_cmd <= limit[1])):
            step.update(certified=False, stopped="the old P has no margin on the box")
            history.append(step)
            break
        robust = sum(Polynomial(Kj * zi**4 / hi**4, zs) for Kj, zi, hi in zip(K, z, h, strict=True))
        lim = []
        if limit is not None:
            lim = [(cmd, limit[1] - float(M_box[limit[0]]), (s_hi, s_lo))]
        Pnew = reshape_V(f, z, lam, slice_index, eps=eps_fraction * eps, limits=lim, robust=robust, box=h,
                         diag_max=np.diag(Pn))  # fmt: skip
        if Pnew is None:
            step.update(certified=False, stopped="V step failed")
            history.append(step)
            break
        extra = max(sum(e) for e in higher[0]) - degree
        rig = rigorous_level(field, n, Pnew, level_max=level_max_factor, degree=degree, tol=tol,
                             form="quartic", extra_orders=extra, weights=True, taylor=taylor, higher=higher,
                             level_known=1.0, log=log, direction_split=direction_split)  # fmt: skip
        s_new = rig["level"]
        step.update(level=s_new, trials=len(rig["trials"]))
        ok = s_new > 0
        if ok and limit is not None:
            b_new, _, _ = limit_bound(Pnew / s_new, rig["M"][limit[0]])
            step["limit_bound"] = b_new
            ok = b_new <= limit[1]
        w = slice_halfwidths(Pnew, s_new, slice_index) if s_new > 0 else (0.0, 0.0)
        step.update(halfwidths=list(w), certified=bool(ok), eps=rig.get("eps"))
        history.append(step)
        if log:
            log(step)
        if not ok:
            step["stopped"] = "the new P is not certified (dropped)"
            break
        grew = min(w) > (1 + rtol) * min(slice_halfwidths(Pn, 1.0, slice_index))
        if min(w) > min(slice_halfwidths(Pn, 1.0, slice_index)):
            best = {"P": Pnew / s_new, "level": 1.0, "eps": rig["eps"], "K": rig["K"], "M": rig["M"],
                    "C": rig.get("C"), "limit_bound": step.get("limit_bound")}  # fmt: skip
        if not grew:
            break
    best["history"] = history
    best["P"] = best["P"].tolist()
    return best


# ---------------------------------------------------------------------------
# The EIC loop as a Taylor model: the balance equilibrium on jets
# ---------------------------------------------------------------------------


def interval_bem_root(p, speed, yaw_rate_, yaw_accel_, pivot, *, steps: int = 8) -> Interval:
    """An interval enclosing, for every (v, psi', u_psi, phi_w) in the
    given intervals, the one root of Eq. (13) (:func:`eic_laws.bem_residual`)
    in it: the interval Newton operator N(X) = m - F(m, Theta) / F_phi(X,
    Theta), m the float root at the intervals' midpoints. N(X) inside X
    proves that each residual of the family has exactly one root in X (F_phi
    keeps its sign on X), and that it lies in N(X) (Moore; Neumaier,
    "Interval methods for systems of equations", Thm. 5.1.7).

    Raises:
        UndecidedGuardError: no enclosure found (F_phi not sign-definite on
            the trial intervals, or N(X) never inside X).
    """
    from bikebot_drake._jets import value_and_derivative
    from bikebot_drake.controllers.eic_laws import bem_residual, solve_bem

    theta = [Interval._of(a) for a in (speed, yaw_rate_, yaw_accel_, pivot)]
    mid = [0.5 * (t.lo + t.hi) for t in theta]
    m = float(solve_bem(p, *mid))
    M = Interval(m)
    F_m = bem_residual(p, M, *theta)
    if isinstance(F_m, _Poison):
        raise UndecidedGuardError("interval_bem_root: the residual has no enclosure at the midpoint root")

    def slope_on(X):
        return value_and_derivative(lambda x: bem_residual(p, x, *theta), X)[1]

    s_m = slope_on(M)
    if isinstance(s_m, _Poison) or s_m.lo <= 0.0 <= s_m.hi:
        raise UndecidedGuardError(f"interval_bem_root: dF/dphi {s_m!r} at the midpoint root")
    r = 2.0 * max(F_m.mag, 1e-300) / min(abs(s_m.lo), abs(s_m.hi))
    for _ in range(steps):  # widen X until N(X) lies inside it
        X = Interval(m - r, m + r)
        slope = slope_on(X)
        if isinstance(slope, _Poison) or slope.lo <= 0.0 <= slope.hi:
            raise UndecidedGuardError(f"interval_bem_root: dF/dphi {slope!r} not sign-definite on {X!r}")
        N = M - F_m / slope
        if X.lo < N.lo and N.hi < X.hi:
            return N
        r *= 2.0
    raise UndecidedGuardError("interval_bem_root: no interval Newton enclosure of the root")


def _bem_root_on_jets(p):
    """The ``solve`` hook of :func:`eic_laws.bem_derivatives` for states of
    :data:`BranchJet`: phi_0 as a jet in t, its value the float root
    (:func:`eic_laws.solve_bem`; an :func:`interval_bem_root` enclosure when
    the values are intervals) and its Taylor coefficients by the implicit
    function theorem order by order (:func:`_jets.taylor_root` at the state
    jets' level) on :func:`eic_laws.bem_residual` itself. On floats and
    arrays it is solve_bem."""
    from bikebot_drake._jets import taylor_root
    from bikebot_drake.controllers.eic_laws import bem_residual, solve_bem

    def solve(*args):
        jets = [a for a in args if isinstance(a, BranchJet)]
        if not jets:
            return solve_bem(p, *args)
        base = [_c0(a) for a in args]
        if any(isinstance(b, _Poison) for b in base):
            return BranchJet((_POISON,) * len(jets[0].c))
        if any(isinstance(b, Interval) for b in base):
            root = interval_bem_root(p, *base)
        else:
            root = solve_bem(p, *base)
        order = min(j.order for j in jets)
        (phi,) = taylor_root(lambda x, th: (bem_residual(p, x[0], *th),), (root,), args, order)
        return BranchJet(tuple(phi))

    return solve


def eic_line_field(cfg):
    """The continuous EIC loop on the straight line at ``cfg.speed`` as a
    function of the scaled error z = (x - v t, y, yaw, speed - v, accel,
    steer, roll, roll rate) / scale (pivot 0), for a Taylor model: the
    EIC law as EicLaw evaluates it (:meth:`RiderlessInternal.law
    <bikebot_drake.controllers.eic_laws.RiderlessInternal.law>` with the
    BEM root of :func:`_bem_root_on_jets`, then :func:`eic_laws.eic_output`,
    as the compiled path traces them) and plant_dynamics (the steering stop
    included). The steering rate is the law's own command, before its
    +-steer_rate_max limit (as in :func:`_loop_field`): the field is the
    loop's where |command| <= steer_rate_max, which a certificate must then
    show on its set (the command is the 9th component, for that). Runs on
    float arrays (one column per point) and on :data:`BranchJet` of floats
    or :class:`Interval`.

    Returns:
        (field, scale): field(z) -> the scaled error's rate (8 components)
        and the steering-rate command (rad/s).
    """
    from bikebot_drake.analysis.roa import trajectory
    from bikebot_drake.controllers.eic_laws import RIDERLESS, eic_output
    from bikebot_drake.plant import equations as eq

    p, v, gains = cfg.params, cfg.speed, cfg.gains
    ref = trajectory(cfg).reference_vector(0.0)
    scale = np.array(
        [0.3, 0.3, math.radians(10), 0.3 * v, 0.5, math.radians(10), math.radians(5), math.radians(20)]
    )
    solve = _bem_root_on_jets(p)

    def field(z):
        jets = isinstance(z[0], BranchJet)
        if jets:
            X = np.empty(9, object)
            X[:] = 0.0
            for k in range(8):
                X[k] = scale[k] * z[k]
            X[3] = X[3] + v
            r = ref
        else:
            Z = np.asarray(z, float)
            X = np.zeros((9,) + Z.shape[1:])
            X[:8] = scale.reshape((8,) + (1,) * (Z.ndim - 1)) * Z
            X[3] += v
            r = ref.reshape((10,) + (1,) * (Z.ndim - 1))
        with np.errstate(divide="ignore", invalid="ignore"):  # |e_p|'s sqrt at e = 0: a diagnostic only
            u_r, u_psi_ext, u_psi, diag = RIDERLESS.law(p, gains, X, r, None, None, solve=solve)
            actuation, diagnostics = eic_output(p, X, r, u_r, u_psi_ext, u_psi, diag)
            cmd = diagnostics["steer_rate_cmd"]
            u = [actuation[0], cmd, actuation[2]]
            dx = eq.plant_dynamics(p, X, np.array(u, object if jets else float))
        out = [dx[k] for k in range(8)]
        out[0] = out[0] - v  # the reference moves at v along X
        return [out[k] / scale[k] for k in range(8)] + [cmd]

    return field, scale


def rigorous_eic_certificate(cfg, *, iterations: int = 1, samples: int = 10_000, seed: int = 0, region=None,
                             P=None, level_max: float = 1.0, form: str = "quartic", extra_orders: int = 2,
                             log=None, weights: bool = False, rigorous_iterations: int = 0,
                             inflate: float = 1.0, taylor=None, higher=None,
                             direction_split=None) -> dict:  # fmt: skip
    """A certificate of the continuous EIC loop itself (not a fit) on the
    line at ``cfg.speed``, and its validation on the true 100 Hz loop.

    1. The Taylor model of :func:`eic_line_field` at 0 (degree 3, from jets
       through the law's own code, the BEM root by :func:`_bem_root_on_jets`).
    2. V = z'Pz shaped by the bilinear alternation (:func:`optimise_quadratic_V`,
       ``iterations`` V steps from the Lyapunov P of the exact linear part)
       on the Taylor cubic, with the steering-rate command's cubic bounded
       by steer_rate_max: a search, not yet a certificate.
    3. The certificate: :func:`rigorous_level` of that P, the remainder
       bounded on the set's bounding box (:func:`taylor_remainder_bound`), so
       dV/dt <= -eps z'z on {z'Pz <= s} for the continuous loop; and the
       command's bound on the set, the SOS bound of its cubic
       (:func:`bound_on_set`) plus its remainder bound, at most
       steer_rate_max, so the limit is inactive there and the field is the
       loop's.
    4. Validation: ``samples`` states uniform in the set run on the true
       100 Hz loop (analysis.roa.simulate_batch), and dV/dt of the field at
       the same states.

    Args:
        P: a given V = z'Pz to certify (step 2 skipped; e.g. the "P" of an
            earlier run), with ``level_max`` the largest level tried.
        form: the remainder term of :func:`rigorous_margin_step`.
        extra_orders: of :func:`rigorous_level` (the remainder through the
            Taylor polynomial of degree 3 + extra_orders).
        weights: the per-coordinate remainder (:func:`remainder_weights`;
            ``form="quartic"``, ``extra_orders`` > 0).
        rigorous_iterations: V steps with the remainder in both steps
            (:func:`rigorous_optimise_V`, box ``inflate`` x the set's) after
            step 3; each kept P is re-certified, so the level never drops.
        direction_split: of :func:`taylor_remainder_bound`, e.g. ((5,), 1):
            the steering coordinate's direction split at 0.
        taylor, higher: the Taylor models of degree 3 and 3 + extra_orders
            of :func:`taylor_polynomials`, if already computed for this cfg
            (the degree-5 one costs about 50 s of CPU).

    What is not covered: the 100 Hz hold (the validation is the evidence
    for it), the rounding of the Taylor coefficients (1e-15 relative) and
    the SDP solver's tolerance (its answer is taken as it stands).

    Returns:
        a dict with certified (bool), level, certified_roll_halfwidth_deg,
        certified_roll_rate_halfwidth_deg_s, the command bound,
        validation_failures and validation_samples, true_vdot_violations,
        certificate_seconds (wall) and certificate_cpu_seconds, the
        alternation's history and the rigorous level's trials, P and scale.
    """
    import time

    from bikebot_drake.analysis.roa import sampled_roa, simulate_batch

    wall, cpu = time.perf_counter(), time.process_time()
    p = cfg.params
    field, scale = eic_line_field(cfg)
    n, ij = 8, (6, 7)
    exps, coef, resid = taylor if taylor is not None else taylor_polynomials(field, n, 3, seed=seed)
    if higher is None and extra_orders > 0:
        higher = taylor_polynomials(field, n, 3 + extra_orders)[:2]
    prog = MathematicalProgram()
    z = list(prog.NewIndeterminates(n, "z"))
    f = [to_polynomial(exps, coef[i], z) for i in range(n)]
    cmd = to_polynomial(exps, coef[n], z)
    A = coef[:n, :n]
    P0 = quadratic_lyapunov(A)
    history = []
    if P is None:
        lim = [(cmd, p.steer_rate_max)]
        P, history = optimise_quadratic_V(f, z, P0, ij, iterations=iterations, limits=lim, log=log)
    if P is None:  # the Taylor cubic has no level for the Lyapunov P: try it from 1e-2 down
        P, level_max = P0, 1e-2
    P = np.asarray(P, float)
    rig = rigorous_level(field, n, P, level_max=level_max, form=form, extra_orders=extra_orders, log=log,
                         weights=weights, taylor=(exps, coef, resid), higher=higher,
                         direction_split=direction_split)  # fmt: skip
    s = rig["level"]
    rigorous_history = []
    if rigorous_iterations > 0 and s > 0 and extra_orders > 0:
        opt = rigorous_optimise_V(field, n, P, ij, level=s, higher=higher, taylor=(exps, coef, resid),
                                  iterations=rigorous_iterations, inflate=inflate,
                                  limit=(n, p.steer_rate_max), log=log,
                                  direction_split=direction_split)  # fmt: skip
        rigorous_history = opt["history"]
        if "eps" in opt:  # a V step was kept: its P, certified at level 1
            P, s = np.array(opt["P"]), 1.0
            rig = {"level": 1.0, "eps": opt["eps"], "K": opt["K"], "M": opt["M"],
                   "trials": rig["trials"]}  # fmt: skip
    out = {"model": "EIC loop, 8 states, Taylor degree 3 at 0, interval remainder bound (jets of the law)",
           "taylor_solve_residual": resid, "history": history,
           "rigorous_trials": rig["trials"], "level": s, "certified": False,
           "linear_eigenvalues": [[float(e.real), float(e.imag)] for e in np.linalg.eigvals(A)],
           "P": P.tolist(), "scale": scale.tolist(), "remainder_form": form,
           "remainder_extra_orders": extra_orders, "remainder_weights": weights,
           "remainder_direction_split": None if direction_split is None else [list(direction_split[0]),
                                                                               direction_split[1]],
           "rigorous_history": rigorous_history}  # fmt: skip
    if s > 0:
        M = np.array(rig["M"])
        hi, _ = bound_on_set(cmd, z, P, s)
        lo, _ = bound_on_set(-cmd, z, P, s)
        out["steer_rate_command_bound"] = max(hi, lo) + float(M[n])
        out["eps"], out["K"], out["M"] = rig["eps"], rig["K"], M.tolist()
        out["certified"] = bool(out["steer_rate_command_bound"] <= p.steer_rate_max)
    out["certificate_seconds"] = time.perf_counter() - wall
    out["certificate_cpu_seconds"] = time.process_time() - cpu
    if not out["certified"]:
        return out
    wr, ww = slice_halfwidths(P, s, ij)
    out["certified_roll_halfwidth_deg"] = math.degrees(wr * scale[ij[0]])
    out["certified_roll_rate_halfwidth_deg_s"] = math.degrees(ww * scale[ij[1]])
    Zs = _sample_ellipsoid(P, s, samples, np.random.default_rng(seed + 1))
    F = np.array(field(list(Zs)))[:n]
    vdot = 2 * np.einsum("im,ij,jm->m", Zs, P, F)
    out["true_vdot_violations"] = int((vdot >= 0).sum())
    out["true_vdot_max_relative"] = float(np.max(vdot / np.einsum("im,im->m", Zs, Zs)))
    res = simulate_batch(cfg, _plant_states(cfg, scale[:, None] * Zs))
    out.update(validation_samples=samples, validation_failures=int((~res.recovered).sum()))
    S = P[np.ix_(ij, ij)]
    area = math.pi * s / math.sqrt(np.linalg.det(S)) * math.degrees(scale[6]) * math.degrees(scale[7])
    region = sampled_roa(cfg) if region is None else region
    out["certified_area_fraction"] = area / region.area_deg2_per_s if region.area_deg2_per_s > 0 else None
    return out

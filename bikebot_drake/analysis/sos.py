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
"""

from __future__ import annotations

import itertools
import math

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


def certify_item(cfg, *, samples: int = 400, seed: int = 0) -> dict:
    """The SOS certificate of one study item (RoaConfig) and its sampling check.

    Returns a dict: rho (None unless certified and no sampled state
    inside failed), rho_sos (the SOS value before the check), failures and
    samples of the check, the fit's largest residuals, and the boundary of
    {V <= rho} in the (roll deg, roll rate deg/s) slice for plotting.
    """
    from bikebot_drake.analysis.roa import initial_states, simulate_batch

    fun, n, scale, limits = (_gyro_model if cfg.controller == "gyro" else _eic_model)(cfg)
    exps, coef, resid = fit_polynomials(fun, n, 3, seed=seed)
    prog = MathematicalProgram()
    z = list(prog.NewIndeterminates(n, "z"))
    f = [to_polynomial(exps, coef[i], z) for i in range(n)]
    A = np.array(
        [[coef[i][exps.index(tuple(int(k == j) for k in range(n)))] for j in range(n)] for i in range(n)]
    )
    out = {"model": f"{cfg.controller} loop, {n} states, fitted degree 3 on |z| <= 1",
           "fit_residual_max": [float(r) for r in resid], "rho": None}  # fmt: skip
    eig = np.linalg.eigvals(A)
    out["linear_eigenvalues"] = [[float(e.real), float(e.imag)] for e in eig]
    if not np.all(eig.real < 0):
        out["note"] = "linear part not Hurwitz: no quadratic certificate"
        return out
    P = quadratic_lyapunov(A)
    zs = Variables(z)
    V = Polynomial(sum(P[i, j] * z[i] * z[j] for i in range(n) for j in range(n)), zs)
    cons = []
    for _name, row, bound in limits:
        g = to_polynomial(exps, coef[row], z)
        cons += [bound - g, bound + g]
    # The fit holds on the box |z_i| <= 1: rho_max is the largest V-ellipse inside it.
    rho_max = 1.0 / np.max(np.diag(np.linalg.inv(P)))
    rho = certify_region(f, z, V, cons, rho_max=rho_max, tol=1e-2)
    out["rho_sos"] = rho
    if rho is None:
        return out
    # sampling check on the true 100 Hz loop: states inside {V <= rho}
    rng = np.random.default_rng(seed + 1)
    L = np.linalg.cholesky(np.linalg.inv(P) * rho)
    d = rng.standard_normal((n, samples))
    d /= np.linalg.norm(d, axis=0)
    Zs = L @ (d * rng.uniform(0, 1, samples) ** (1 / n))
    Xs = scale[:, None] * Zs
    if cfg.controller == "gyro":
        x0 = initial_states(cfg, Xs[0], Xs[1])
        x0[8] = Xs[2]
    else:
        x0 = initial_states(cfg, Xs[6], Xs[7])
        x0[[0, 1, 2, 4, 5]] = Xs[[0, 1, 2, 4, 5]]
        x0[3] += Xs[3]
    res = simulate_batch(cfg, x0)
    failures = int((~res.recovered).sum())
    out.update(samples=samples, failures=failures)
    if failures == 0:
        out["rho"] = float(rho)
        out["P"] = P.tolist()
        out["scale"] = scale.tolist()
        # slice through roll and roll rate (others zero)
        i, j = (0, 1) if cfg.controller == "gyro" else (6, 7)
        S = P[np.ix_([i, j], [i, j])]
        th = np.linspace(0, 2 * np.pi, 73)
        c = np.array([np.cos(th), np.sin(th)])
        r = np.sqrt(rho / np.einsum("im,ij,jm->m", c, S, c))
        out["boundary_deg"] = np.degrees(np.array([scale[i] * r * c[0], scale[j] * r * c[1]])).tolist()
    return out

"""What the polynomial model alone allows (issue 14): the largest set of a
quadratic V shaped to the roll/roll-rate slice on the EIC loop's Taylor
polynomial of a given degree, with no remainder. A rigorous certificate of
that V class adds the remainder to the same conditions, so it can certify
no more than this: the figure is an upper bound of such certificates, an
estimate of the model, not a certificate of the loop.

:func:`sampled_ceiling` (:func:`eic_sampled_ceiling` for the EIC loop, on
its true field or on T3) asks the same question by sampling: the largest
set of a quadratic or quartic V whose conditions (dV/dt <= -eps z'z, the
box, the steering-rate limit) hold at sampled points, on the field itself.
That is an estimate as well (a sampled point set is no proof), never a
certificate.
"""

from __future__ import annotations

import math
import time

import numpy as np
from pydrake.solvers import MathematicalProgram

from bikebot_drake.analysis import reach, sos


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


# ---------------------------------------------------------------------------
# The sampled ceiling (issue 14): the largest set a V class reaches on the
# field itself when its conditions are asked only at sampled points
# ---------------------------------------------------------------------------

#: V classes of :func:`sampled_ceiling`: V = m(z)' Q m(z), Q PSD, m the monomials of degree 1
#: (2: a quadratic z'Pz) or of degrees 1 and 2 (4: a quartic in Gram form)
V_DEGREES = (2, 4)
#: what :func:`sampled_ceiling` maximises in the slice: the roll (first slice index) extent
#: of its two sides' smaller one, or the radius of the largest disc about 0 (scaled units)
OBJECTIVES = ("roll", "disc")


class _GramV:
    """V(z) = m(z)' Q m(z) over the monomials m of degree 1 (``degree`` 2)
    or of degrees 1 and 2 (``degree`` 4), as rows linear in the upper
    triangle q of Q: V(z) = row_V(z) . q and, along a field F,
    dV/dt(z) = row_dV(z, F) . q (d(z_i z_j)/dt = F_i z_j + z_i F_j)."""

    def __init__(self, n: int, degree: int):
        self.n, self.degree = n, degree
        self.mono = [(i,) for i in range(n)]
        if degree == 4:
            self.mono += [(i, j) for i in range(n) for j in range(i, n)]
        self.k = len(self.mono)
        self.iu = np.triu_indices(self.k)
        self.w = np.where(self.iu[0] == self.iu[1], 1.0, 2.0)

    def m(self, Z):
        return np.stack([Z[t[0]] if len(t) == 1 else Z[t[0]] * Z[t[1]] for t in self.mono])

    def mdot(self, Z, F):
        return np.stack(
            [F[t[0]] if len(t) == 1 else F[t[0]] * Z[t[1]] + Z[t[0]] * F[t[1]] for t in self.mono]
        )

    def row_V(self, Z):
        m = self.m(Z)
        return (self.w[:, None] * m[self.iu[0]] * m[self.iu[1]]).T

    def row_dV(self, Z, F):
        m, md = self.m(Z), self.mdot(Z, F)
        a, b = self.iu
        return (self.w[:, None] * (md[a] * m[b] + m[a] * md[b])).T

    def value(self, Q, Z):
        m = self.m(Z)
        return np.einsum("ij,in,jn->n", Q, m, m)

    def rate(self, Q, Z, F):
        return 2.0 * np.einsum("ij,in,jn->n", Q, self.m(Z), self.mdot(Z, F))

    def crossing(self, Q, U, r_max: float = 1e3):
        """The first r > 0 with V(r u) = 1 along each column u of U (inf if none below r_max):
        V(r u) = a r^2 + 2 b r^3 + c r^4 with a, b, c from Q's blocks."""
        n = self.n
        m1 = U
        a = np.einsum("ij,in,jn->n", Q[:n, :n], m1, m1)
        if self.degree == 2:
            with np.errstate(divide="ignore"):
                return np.where(a > 0, 1.0 / np.sqrt(np.maximum(a, 1e-300)), np.inf)
        m2 = self.m(U)[n:]
        b = np.einsum("ij,in,jn->n", Q[:n, n:], m1, m2)
        c = np.einsum("ij,in,jn->n", Q[n:, n:], m2, m2)
        g = lambda r: a * r**2 + 2 * b * r**3 + c * r**4 - 1.0  # noqa: E731
        grid = np.geomspace(1e-4, r_max, 400)
        vals = g(grid[:, None])  # (grid, N)
        over = vals > 0
        first = np.where(over.any(axis=0), over.argmax(axis=0), -1)
        lo = np.where(first > 0, grid[np.maximum(first - 1, 0)], 0.0)
        hi = np.where(first >= 0, grid[np.maximum(first, 0)], np.inf)
        ok = np.isfinite(hi)
        lo, hi = lo[ok], hi[ok]
        aa, bb, cc = a[ok], b[ok], c[ok]
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            up = aa * mid**2 + 2 * bb * mid**3 + cc * mid**4 > 1.0
            hi = np.where(up, mid, hi)
            lo = np.where(up, lo, mid)
        out = np.full(U.shape[1], np.inf)
        out[ok] = lo
        return out


def _unit(U):
    return U / np.linalg.norm(U, axis=0)


def _directions(Vc: _GramV, Q, m: int, rng):
    """m unit directions: half isotropic, half shaped by Q's quadratic block
    (uniform on the ellipsoid z' Q11 z = 1 for a quadratic V)."""
    n = Vc.n
    G = rng.standard_normal((n, m))
    lam, W = np.linalg.eigh(0.5 * (Q[:n, :n] + Q[:n, :n].T))
    lam = np.maximum(lam, 1e-30 * max(lam[-1], 1e-300))  # Q11^(-1/2) by eigenvalues: a thin set keeps its tip
    half = m // 2
    G[:, :half] = W @ ((W.T @ G[:, :half]) / np.sqrt(lam)[:, None])
    return _unit(G)


def _slice_extents(Vc: _GramV, Q, slice_index, rays: int = 720):
    """The slice's roll half-width (the smaller of max z_i and -min z_i over
    the slice's set, found on ``rays`` rays), its two extreme points, and
    the radius of the largest disc about 0 in the slice."""
    i, j = slice_index
    th = np.linspace(0.0, 2 * np.pi, rays, endpoint=False)
    U = np.zeros((Vc.n, rays))
    U[i], U[j] = np.cos(th), np.sin(th)
    r = Vc.crossing(Q, U)
    Pts = U * r
    hi, lo = int(np.argmax(Pts[i])), int(np.argmin(Pts[i]))
    return min(Pts[i, hi], -Pts[i, lo]), (Pts[:, hi], Pts[:, lo]), float(r.min())


def _sample_set(Vc: _GramV, Q, m: int, interior: int, rng, slice_index=None):
    """m boundary points of the set (first crossings of V = 1 on rays) and
    ``interior`` times as many on the segments to them (uniform radius).
    With ``slice_index``, a quarter of the rays are about the directions of
    the slice's two extreme points (perturbed by 1e-3 to 0.3 of their
    length, log-uniform): a thin set's tip, which is what its half-width
    measures, is rarely hit by rays from all directions."""
    U = _directions(Vc, Q, m, rng)
    if slice_index is not None:
        _, ends, _ = _slice_extents(Vc, Q, slice_index)
        quarter = m // 4
        E = np.stack(ends, axis=1)[:, np.r_[0, 1, rng.integers(0, 2, quarter - 2)]]
        E = _unit(E)
        sig = 10.0 ** rng.uniform(-3.0, math.log10(0.3), quarter)
        sig[:2] = 0.0  # the extreme points' own rays
        U[:, :quarter] = _unit(E + sig * rng.standard_normal((Vc.n, quarter)))
    r = Vc.crossing(Q, U)
    U, r = U[:, np.isfinite(r)], r[np.isfinite(r)]
    B = U * r
    s = rng.uniform(0.0, 1.0, (interior, B.shape[1]))
    Inner = (B[:, None, :] * s[None]).reshape(Vc.n, -1)
    return B, Inner


def _worst_boundary(field, Vc, Q, B, eps, box, limit, *, starts: int = 200, steps: int = 25):
    """Boundary points that the sampling missed: from the ``starts`` boundary
    points of B where dV/dt + eps V (over V) is largest, a projected
    ascent of it over the ray directions (central differences, step halved
    when it does not rise), each point kept on V = 1. Returns the points (n, starts)."""
    rate, _, _ = _violations(field, Vc, Q, B, eps, box, limit)
    idx = np.argsort(np.where(np.isfinite(rate), rate, np.inf))[-starts:]
    U = _unit(B[:, idx])
    n, m = U.shape

    def g(U):
        r = Vc.crossing(Q, U)
        Z = U * np.where(np.isfinite(r), r, 0.0)
        v, _, _ = _violations(field, Vc, Q, Z, eps, box, limit)
        return np.where(np.isfinite(r) & np.isfinite(v), v, -np.inf), Z

    val, Z = g(U)
    step = np.full(m, 0.05)
    h = 1e-5
    for _ in range(steps):
        G = np.empty((n, m))
        for i in range(n):
            e = np.zeros((n, 1))
            e[i] = h
            G[i] = (g(_unit(U + e))[0] - g(_unit(U - e))[0]) / (2 * h)
        G = np.where(np.isfinite(G), G, 0.0)
        G = G - U * np.sum(G * U, axis=0)  # tangent to the sphere
        Un = _unit(U + step * G / np.maximum(np.linalg.norm(G, axis=0), 1e-300))
        vn, Zn = g(Un)
        up = vn > val
        U, val, Z = np.where(up, Un, U), np.where(up, vn, val), np.where(up, Zn, Z)
        step = np.where(up, step * 1.5, step * 0.5)
    return Z


def _violations(field, Vc, Q, Z, eps, box, limit):
    """Per point: the margin (dV/dt + eps V) / V (<= 0 holds), |cmd| / limit, max_i |z_i| / h_i
    (inf for a quartic V that does not grow along the ray there)."""
    F, cmd = field(Z)
    V = Vc.value(Q, Z)
    rate = (Vc.rate(Q, Z, F) + eps * V) / np.maximum(V, 1e-300)
    rate = np.where(np.isfinite(rate), rate, np.inf)  # a field that is not finite fails the point
    use = np.zeros(Z.shape[1]) if (limit is None or cmd is None) else np.abs(cmd) / limit
    inbox = np.max(np.abs(Z) / box[:, None], axis=0)
    if (
        Vc.degree == 4
    ):  # V must grow along each ray inside the set (z . grad V > 0): else it is not star-shaped
        inbox = np.where(Vc.rate(Q, Z, Z) > 0, inbox, np.inf)
    return rate, use, inbox


def _reduce_level(field, Vc, Q, eps, box, limit, samples, interior, rng, slice_index, passes: int = 12):
    """The largest level of Q at which every sampled point of the set holds
    (dV/dt <= -eps V, the command within the limit, inside the box): the
    least V over the failing points of {V <= 1}, resampled until none fails.
    Returns (Q normalised to that level, the level, the failing points found)."""
    total, failed = 1.0, []
    for _ in range(passes):
        B, Inner = _sample_set(Vc, Q, samples, interior, rng, slice_index)
        Z = np.concatenate([B, Inner, _worst_boundary(field, Vc, Q, B, eps, box, limit)], axis=1)
        rate, use, inbox = _violations(field, Vc, Q, Z, eps, box, limit)
        bad = (rate > 0) | (use > 1) | (inbox > 1)
        if not bad.any():
            break
        failed.append(Z[:, bad])
        level = min(0.99 * float(np.min(Vc.value(Q, Z[:, bad]))), 0.97)
        Q, total = Q / level, total * level
    return Q, total, (np.concatenate(failed, axis=1) if failed else np.zeros((Vc.n, 0)))


def _jacobian(field, n: int, h: float = 1e-6):
    """The field's Jacobian at 0, by central differences (the linear part the local condition needs)."""
    E = h * np.eye(n)
    return (field(E)[0] - field(-E)[0]) / (2 * h)


def _shape_step(field, Vc, Q, slice_index, *, eps, box, limit, delta, samples, interior, objective, rng,
                A=None, pool=None, solver=None):  # fmt: skip
    """One V step on sampled points: the Q whose set is largest in the slice (V pushed below
    gamma at the current set's extreme slice points grown by 1 + delta, gamma minimised) with
    dV/dt <= -eps V at the points of the current set (sampled, its worst boundary points by
    ascent, and the ``pool`` of points where earlier candidates failed that lie in it) and, near
    0, A'Q11 + Q11 A <= -eps Q11
    (A the field's Jacobian at 0, Q11 V's quadratic block), V >= 1 at the current set's boundary
    grown by 1 + 2 delta (a trust region), at sampled points of that grown shell where the command
    exceeds the limit, and where the rays leave the box (for the quartic; the quadratic's box is
    the LMI P - e_i e_i' / h_i^2 PSD). Returns the new Q or None."""
    from pydrake.solvers import ClarabelSolver

    n, k = Vc.n, Vc.k
    B, Inner = _sample_set(Vc, Q, samples, interior, rng, slice_index)
    Z = [B, Inner, _worst_boundary(field, Vc, Q, B, eps, box, limit)]
    if pool is not None and pool.shape[1]:  # points where earlier candidates failed, inside this set
        Z.append(pool[:, Vc.value(Q, pool) < 1.0])
    Z = np.concatenate(Z, axis=1)
    rate, use, inbox = _violations(field, Vc, Q, Z, eps, box, limit)
    bad = (rate > 0) | (use > 1) | (inbox > 1)
    if bad.any():  # fresh points the current Q fails: keep the part of its set below them (feasible for it)
        keep = Vc.value(Q, Z) < 0.99 * np.min(Vc.value(Q, Z[:, bad]))
        Z = Z[:, keep]  # (the trust region below keeps every boundary point)
    F, cmd = field(Z)
    zz = np.sum(Z * Z, axis=0)
    # the program in whitened coordinates z = T w (T' Q11 T = I: the current set's quadratic block
    # is the unit ball), V = m(w)' Qh m(w), Q = M^-T Qh M^-1 with m(T w) = M m(w); Clarabel fails
    # on the program in z (NumericalError: P's entries run to 1e4 and more)
    lam, Wv = np.linalg.eigh(0.5 * (Q[:n, :n] + Q[:n, :n].T))
    lam = np.maximum(lam, 1e-30 * lam[-1])
    T, Ti = Wv / np.sqrt(lam), (Wv * np.sqrt(lam)).T
    w = lambda X: Ti @ X  # noqa: E731
    prog = MathematicalProgram()
    Qv = prog.NewSymmetricContinuousVariables(k, "Q")
    q = Qv[Vc.iu]
    # the set shrinks at most by 1 + 4 delta in any direction per step (Qh <= (1 + 4 delta)^2 I):
    # with 100-fold (1e4 I) the EIC's V steps collapse the set to a sliver whose huge eigenvalues
    # turn the field's small nonlinear terms into dV/dt > 0 between the sampled points (found by
    # the level's fresh points, at a level 0.006), and with 2-fold at any delta the steps after the
    # second failed at levels 0.02 to 0.35; unbounded, Clarabel stops short (InsufficientProgress)
    prog.AddPositiveSemidefiniteConstraint((1.0 + 4 * delta) ** 2 * np.eye(k) - Qv)

    added = []

    def rows(R, lo, hi):  # lo <= R q <= hi, each row normalised
        s = np.linalg.norm(R, axis=1)
        s = np.where(s > 0, s, 1.0)
        added.append((R / s[:, None], lo / s, hi / s))
        prog.AddLinearConstraint(*added[-1], q)

    ok = np.all(np.isfinite(F), axis=0)
    Rd = Vc.row_dV(w(Z[:, ok]), w(F[:, ok]))
    Rd = Rd + eps * Vc.row_V(w(Z[:, ok]))
    rows(Rd, np.full(len(Rd), -np.inf), np.zeros(len(Rd)))
    _, ends, disc = _slice_extents(Vc, Q, slice_index)
    grown = np.concatenate([B, np.stack(ends, axis=1)], axis=1) * (
        1.0 + 2 * delta
    )  # beyond the target's 1 + delta
    outside = [grown]
    if limit is not None and cmd is not None:
        shell = B * rng.uniform(1.0, 1.0 + 2 * delta, B.shape[1])
        Zs = np.concatenate([Z, shell], axis=1)
        _, cs = field(Zs)
        outside.append(Zs[:, np.abs(cs) > limit])
    if Vc.degree == 4:  # z . grad V >= 1e-3 z'z at the set's points: the set stays star-shaped about 0
        Rr = Vc.row_dV(w(Z), w(Z))
        rows(Rr, 1e-3 * zz, np.full(len(Rr), np.inf))
    if A is not None:  # the local condition: V's quadratic block a Lyapunov matrix of the linear part,
        # A'Q11 + Q11 A <= -eps Q11 (in w: Aw = T^-1 A T), which sampled points near 0 would miss
        Aw = Ti @ A @ T
        Q11 = Qv[:n, :n]
        prog.AddPositiveSemidefiniteConstraint(-(Aw.T @ Q11 + Q11 @ Aw) - eps * Q11)
    if Vc.degree == 2:
        for i in range(n):
            e = T[i][:, None] / box[i]
            prog.AddPositiveSemidefiniteConstraint(Qv - e @ e.T)
    else:
        prog.AddPositiveSemidefiniteConstraint(Qv)
        U = _directions(Vc, Q, samples, rng)
        outside.append(U / np.max(np.abs(U) / box[:, None], axis=0))
    O = np.concatenate(outside, axis=1)
    R = Vc.row_V(w(O))
    rows(R, np.ones(len(R)), np.full(len(R), np.inf))
    if objective == "roll":
        Tg = np.stack(ends, axis=1) * (1.0 + delta)
    else:
        i, j = slice_index
        th = np.linspace(0.0, 2 * np.pi, 32, endpoint=False)
        Tg = np.zeros((n, 32))
        Tg[i], Tg[j] = disc * (1.0 + delta) * np.cos(th), disc * (1.0 + delta) * np.sin(th)
    gamma = prog.NewContinuousVariables(1, "gamma")[0]
    RT = Vc.row_V(w(Tg))
    prog.AddLinearConstraint(np.hstack([RT, -np.ones((len(RT), 1))]), np.full(len(RT), -np.inf),
                             np.zeros(len(RT)), np.concatenate([q, [gamma]]))  # fmt: skip
    prog.AddBoundingBoxConstraint(0.0, 1e6, gamma)
    prog.AddLinearCost(gamma)
    result = (solver or ClarabelSolver()).Solve(prog)
    # Clarabel's last iterate is kept when it stops short (NumericalError, InsufficientProgress, as
    # it does on some of the EIC's programs): every Q returned is checked and its level set on fresh
    # points by the caller, so the solver's status decides nothing; only a non-PSD or non-finite Q is refused
    Qh = result.GetSolution(Qv)
    Qh = 0.5 * (Qh + Qh.T)
    if not np.all(np.isfinite(Qh)) or np.linalg.eigvalsh(Qh)[0] <= 0:
        return None
    qh = Qh[Vc.iu]
    if any(np.any((R @ qh < lo - 1e-3) | (R @ qh > hi + 1e-3)) for R, lo, hi in added):
        return None  # an iterate that misses the sampled rows (normalised) by more than 1e-3
    if Vc.degree == 2:
        return Ti.T @ Qh @ Ti
    Wr = np.random.default_rng(0).standard_normal((n, 3 * k))
    M = np.linalg.lstsq(Vc.m(Wr).T, Vc.m(T @ Wr).T, rcond=None)[0].T  # m(T w) = M m(w)
    Mi = np.linalg.inv(M)
    return Mi.T @ Qh @ Mi


def sampled_ceiling(field, n: int, slice_index, *, degree: int = 2, Q0=None, box=None, limit=None,
                    eps: float = 0.05, objective: str = "roll", samples: int = 2000, interior: int = 2,
                    rounds: int = 30, trust: float = 0.3, delta_min: float = 0.01, rtol: float = 0.002,
                    check: int = 100_000, seed: int = 0, log=None) -> dict:  # fmt: skip
    """The sampled ceiling of a V class (an estimate, never a certificate):
    the largest set {V <= 1} in the slice such that, at sampled points,
    dV/dt <= -eps V on the set (its boundary and inside), the set lies in
    the box |z_i| <= box_i and |command| <= limit on it. For fixed points
    these conditions are linear in V's Gram matrix Q (the quadratic's box
    is an exact LMI); the points depend on V, so the V step
    (:func:`_shape_step`: the current set's points, a trust region 1 +
    delta) alternates with the level of the new Q on fresh samples (the
    least V over the failing points), and delta halves when a step does not
    grow the objective by ``rtol``; it stops at ``delta_min`` or after
    ``rounds``. The final Q is checked on ``check`` fresh boundary points
    and as many inside.

    Args:
        field: Z (n, m) -> (F (n, m), command (m) or None), the field in scaled units.
        slice_index: (i, j): the half-width is measured in z_i, the slice is (z_i, z_j).
        degree: 2 (quadratic V) or 4 (quartic, the Gram form over degrees 1 and 2).
        Q0: the start (k, k), any scale (normalised to its sampled level first); default the
            identity on the degree-1 block. A quadratic P is embedded for ``degree`` 4.

    Returns:
        a dict: Q, its roll half-width and disc radius (scaled units), per round the history,
        the final check (points, failures, the largest (dV/dt + eps V) / V, the command's and
        the box's largest use of their limits on the set; where a check point failed, the level
        is lowered below it (by 3 % at least) and checked afresh, at most 12 times, and each cut
        is listed; "failures" are the last check's, and after the 12th the level is cut below
        them unchecked), what binds (the conditions that fail at fresh points of the set grown to
        level 1.1), seconds and cpu_seconds.
    """
    if degree not in V_DEGREES:
        raise ValueError(f"degree {degree!r}: must be one of {V_DEGREES} (quadratic or quartic V)")
    if objective not in OBJECTIVES:
        raise ValueError(f"objective {objective!r}: must be one of {OBJECTIVES}")
    if not (isinstance(samples, int) and samples >= 10):
        raise ValueError(f"samples {samples!r}: must be an integer >= 10 (boundary points per step)")
    if not (eps >= 0 and math.isfinite(eps)):
        raise ValueError(f"eps {eps!r}: must be finite and >= 0 (the decay rate of V, 1/s)")
    if limit is not None and not limit > 0:
        raise ValueError(f"limit {limit!r}: must be > 0 (the command's limit) or None")
    wall, cpu = time.perf_counter(), time.process_time()
    rng = np.random.default_rng(seed)
    Vc = _GramV(n, degree)
    A = _jacobian(field, n)
    box = np.ones(n) if box is None else np.asarray(box, float)
    Q = np.zeros((Vc.k, Vc.k))
    if Q0 is None:
        Q[:n, :n] = np.eye(n)
    else:
        Q0 = np.asarray(Q0, float)
        Q[: len(Q0), : len(Q0)] = Q0
    if degree == 2:
        Q = Q / sos._box_level(Q)
    Q, _, pool = _reduce_level(field, Vc, Q, eps, box, limit, samples, interior, rng, slice_index)
    score = lambda Q: _slice_extents(Vc, Q, slice_index)[0 if objective == "roll" else 2]  # noqa: E731
    best, history, delta = score(Q), [], trust
    history.append({"round": 0, "objective": best, "delta": delta, "accepted": True})
    for k in range(1, rounds + 1):
        if delta < delta_min:
            break
        Qn = _shape_step(field, Vc, Q, slice_index, eps=eps, box=box, limit=limit, delta=delta,
                         samples=samples, interior=interior, objective=objective, rng=rng, A=A,
                         pool=pool)  # fmt: skip
        got, level = None, None
        if Qn is not None and np.all(np.isfinite(Qn)):
            Qn, level, failed = _reduce_level(
                field, Vc, Qn, eps, box, limit, samples, interior, rng, slice_index
            )
            pool = np.concatenate([pool, failed], axis=1)[:, -5000:]  # the cuts: kept for the next steps
            got = score(Qn)
        accepted = got is not None and got > best
        history.append({"round": k, "objective": got, "level": level, "delta": delta, "accepted": accepted,
                        "cpu_seconds": time.process_time() - cpu})  # fmt: skip
        if log:
            log(history[-1])
        if not (got is not None and got > (1 + rtol) * best):
            delta *= 0.5
        if accepted:
            Q, best = Qn, got
    crng = np.random.default_rng(seed + 1)
    reduced = []
    for _ in range(12):  # the check; where it finds a failing point, the level below it and a fresh check
        B, Inner = _sample_set(Vc, Q, check, 1, crng, slice_index)
        B = np.concatenate([B, _worst_boundary(field, Vc, Q, B, eps, box, limit, starts=1000)], axis=1)
        Zc = np.concatenate([B, Inner], axis=1)
        rate, use, inbox = _violations(field, Vc, Q, Zc, eps, box, limit)
        bad = (rate > 0) | (use > 1) | (inbox > 1)
        if not bad.any():
            break
        lev = min(0.99 * float(np.min(Vc.value(Q, Zc[:, bad]))), 0.97)
        reduced.append({"failures": int(bad.sum()), "level": lev})
        Q = Q / lev
    rate_b = rate[: B.shape[1]]
    roll, _, disc = _slice_extents(Vc, Q, slice_index)
    margin = float(rate_b.max())  # at the boundary: + eps V included, so 0 is the limit
    final = {"boundary_points": int(B.shape[1]), "inside_points": int(Inner.shape[1]),
             "failures": int(bad.sum()), "largest_rate_margin": float(rate.max()),
             "boundary_rate_margin": margin, "command_use": float(use.max()), "box_use": float(inbox.max()),
             "reduced_on_check": reduced, "roll_halfwidth_before_check": best}  # fmt: skip
    # what binds: the conditions that fail at fresh points of the set grown to level 1.1 (its
    # extents x 1.05 for a quadratic), counted per condition
    B, Inner = _sample_set(Vc, Q / 1.1, check, 1, crng, slice_index)
    rate, use, inbox = _violations(field, Vc, Q / 1.1, np.concatenate([B, Inner], axis=1), eps, box, limit)
    grown = {
        "dV/dt": int(np.sum(rate > 0)),
        "box": int(np.sum(inbox > 1)),
        "rate limit": int(np.sum(use > 1)),
    }
    final["failures_at_level_1.1"] = grown
    binds = [name for name, count in grown.items() if count > 0]
    return {"degree": degree, "objective": objective, "eps": eps, "Q": Q.tolist(),
            "roll_halfwidth": roll, "disc_radius": disc, "history": history, "check": final,
            "binds": binds, "seconds": time.perf_counter() - wall,
            "cpu_seconds": time.process_time() - cpu}  # fmt: skip


#: the fields :func:`eic_sampled_ceiling` measures on: the loop's own code, or its Taylor cubic
MODELS = ("true", "taylor3")


def eic_sampled_field(cfg, *, model: str = "true", taylor=None):
    """The EIC loop on the line at ``cfg.speed`` for :func:`sampled_ceiling`:
    Z (8, m) -> (scaled rate (8, m), steering-rate command (m), rad/s), of
    :func:`sos.eic_line_field` itself (``model`` "true": the laws and
    plant_dynamics, the field the validation uses) or of its Taylor cubic
    T3 (``model`` "taylor3", :func:`sos.taylor_polynomials`, no remainder).

    Returns:
        (field, scale, T3 as (exps, coef, residual)): T3 also gives the exact linear part.
    """
    if model not in MODELS:
        raise ValueError(f"model {model!r}: must be one of {MODELS}")
    f, scale = sos.eic_line_field(cfg)
    tay = sos.taylor_polynomials(f, 8, 3) if taylor is None else taylor
    if model == "true":

        def field(Z):
            out = f(Z)
            return np.array(out[:8], float), np.asarray(out[8], float)
    else:

        def field(Z):
            y = sos.evaluate_polynomials(tay[0], tay[1], Z)
            return y[:8], y[8]

    return field, scale, tay


def eic_sampled_ceiling(cfg, *, degree: int = 2, model: str = "true", objective: str = "roll", Q0=None,
                        taylor=None, **kwargs) -> dict:  # fmt: skip
    """:func:`sampled_ceiling` of the EIC loop at ``cfg.speed`` in the
    (roll, roll rate) slice, on the model's box |z_i| <= 1 (+-0.3 m,
    +-0.3 m, +-10 deg, +-0.3 v, +-0.5 m/s^2, +-10 deg, +-5 deg, +-20 deg/s)
    with |steering-rate command| <= steer_rate_max; from the Lyapunov P of
    the exact linear part (A'P + PA = -I) unless ``Q0`` is given (a
    quadratic's P starts a quartic). A sampled estimate, not a certificate.

    Returns:
        :func:`sampled_ceiling`'s dict with ``roll_halfwidth_deg`` and
        ``disc_roll_deg`` / ``disc_roll_rate_deg_s`` (the largest disc about 0
        of the scaled slice, in the slice's units), the model and the speed.
    """
    field, scale, tay = eic_sampled_field(cfg, model=model, taylor=taylor)
    if Q0 is None:
        Q0 = sos.quadratic_lyapunov(tay[1][:8, :8])
    out = sampled_ceiling(field, 8, (6, 7), degree=degree, Q0=Q0, limit=cfg.params.steer_rate_max,
                          objective=objective, **kwargs)  # fmt: skip
    out.update(model=model, speed=cfg.speed,
               roll_halfwidth_deg=math.degrees(out["roll_halfwidth"] * scale[6]),
               disc_roll_deg=math.degrees(out["disc_radius"] * scale[6]),
               disc_roll_rate_deg_s=math.degrees(out["disc_radius"] * scale[7]))  # fmt: skip
    return out


def box_ceiling(field, n: int, slice_index, rolls, rates, *, box=None, limit=None, horizon: float = 10.0,
                dt: float = 0.01) -> dict:  # fmt: skip
    """A bound above every certificate on the box, whatever its V: a set
    that a certificate shows invariant lies in the box and keeps the command
    within its limit, so it holds the whole trajectory of each of its
    points. From each slice point (roll r, roll rate w, the others 0) the
    field is integrated (RK4, step ``dt``, ``horizon`` s); a point whose
    trajectory leaves the box or exceeds the limit is in no such set. The
    largest r with some surviving w bounds the half-width of every
    certificate's slice (on the grid, and up to the integration's error;
    a survivor over ``horizon`` is not shown to stay).

    Returns:
        a dict: the roll grid, per roll the count of surviving rates, the
        largest surviving roll (scaled; nan if none) and per point why it left
        ("box", "limit", or "" for a survivor).
    """
    if not (horizon > 0 and dt > 0 and math.isfinite(horizon)):
        raise ValueError(f"horizon {horizon!r}, dt {dt!r}: must be positive and finite (s)")
    box = np.ones(n) if box is None else np.asarray(box, float)
    rolls, rates = np.asarray(rolls, float), np.asarray(rates, float)
    R, W = np.meshgrid(rolls, rates, indexing="ij")
    Z = np.zeros((n, R.size))
    i, j = slice_index
    Z[i], Z[j] = R.ravel(), W.ravel()
    alive = np.ones(R.size, bool)
    why = np.full(R.size, "", object)

    def check(Z):
        F, cmd = field(Z)
        out = np.any(np.abs(Z) > box[:, None], axis=0) | ~np.all(np.isfinite(F), axis=0)
        over = np.zeros(Z.shape[1], bool) if (limit is None or cmd is None) else np.abs(cmd) > limit
        return F, out, over

    def rates_of(rows):  # the field's rates, for reach.rk4_step
        return field(np.asarray(rows))[0]

    for _ in range(int(math.ceil(horizon / dt))):
        F, out, over = check(Z)
        for mask, name in ((out, "box"), (over & ~out, "limit")):
            hit = alive & mask
            why[hit] = name
            alive &= ~hit
        Z = np.where(alive, reach.rk4_step(rates_of, n, Z, dt, F), Z)
    surv = alive.reshape(R.shape).sum(axis=1)
    ok = rolls[surv > 0]
    return {"rolls": rolls.tolist(), "surviving_rates": surv.tolist(),
            "largest_roll": float(np.max(np.abs(ok))) if ok.size else math.nan,
            "why": why.reshape(R.shape).tolist()}  # fmt: skip

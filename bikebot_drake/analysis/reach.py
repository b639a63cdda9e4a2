"""Validated reachability into a certified invariant set (issue 14).

A Lyapunov certificate (analysis.sos) proves that the set {z'Pz <= s} is
invariant and attracted to the equilibrium. A state outside it is in the
region of attraction too if its solution is proved to enter the set: this
module proves that for every state of a small box (a *cell*) at once, by a
tube around one float trajectory.

For a cell with centre c and the field f (:func:`sos.eic_line_field`, the
law's own code, or any field written for the project's jets):

1. **Centre path.** RK4 of f from c, nodes y_k every D, and between nodes
   the cubic Hermite interpolant y(t) (values y_k, slopes f(y_k)). Its
   defect d(t) = y'(t) - f(y(t)) vanishes at both nodes (up to the float
   rounding of f(y_k), a stated margin), so on the interval
   |d_i| <= margin + D^2/8 max |d_i''|, d'' = y''' - H(y)[y', y'] - J(y) y''
   (:func:`hermite_defect_bound`).
2. **Global derivative bounds.** |J_ij| and |H_ijk| over a box G enclose
   every point of G: jets of order 2 with :class:`sos.Interval`
   coefficients, base point the box, directions e_j and e_j + e_k
   (:func:`interval_derivative_bounds`). A jet evaluation that meets an
   undecided guard raises, so G's guards are decided: f is the smooth
   branch there.
3. **Tube.** e = x - y obeys e' = Jbar e - d, Jbar the mean Jacobian on
   the segment [y, x]; in the norm ||e||_M = ||L e|| (M = L'L),
   D+ ||e||_M <= mu_M(Jbar) ||e||_M + ||d||_M with mu_M the logarithmic
   norm, and mu_M(Jbar) <= mu_M(J(y_k)) + ||H[y(t) - y_k]||_M
   + ||H[e]||_M / 2 (the H terms from the interval bound, entrywise).
   The scalar bound r' = a r + b is integrated exactly per interval
   (Gronwall), a and b evaluated with an a-priori radius R that the result
   must not exceed (the solution of a linear scalar ODE is monotone, so
   its maximum on the interval is at an end).
4. **Terminal test.** At a node, {||x - y_k||_M <= r_k} inside
   {z'Pz <= s}: ||y_k||_P + r_k ||L_P L^-1|| <= sqrt(s).
   Along the tube, the tube's box stays in G, and (``cmd``) the field's
   command component stays within +-cmd_max (the field is the loop's).

Rigorous for the continuous field up to float rounding: the RK4 path is
any path (its defect is what is bounded), the derivative bounds are
interval enclosures, but J(y_k), the log norm's eigenvalue and the scalar
recursion are computed in float with a relative margin
(:data:`FLOAT_MARGIN`), not outward rounded. A sampled-data loop (the
100 Hz hold) is not covered.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from dataclasses import field as dc_field

import numpy as np

from bikebot_drake.analysis import sos

#: Relative margin for the float parts (J(y_k), its log norm, f(y_k), the
#: scalar recursion): far above their rounding (1e-13 relative at most).
FLOAT_MARGIN = 1e-9


def _check_field(field, n: int, name: str = "field"):
    if not callable(field):
        raise ValueError(f"{name} {field!r}: must be callable field(z) -> list of >= n components")
    out = field([np.zeros(1) for _ in range(n)])
    if len(out) < n:
        raise ValueError(f"{name}: returns {len(out)} components, needs at least n = {n}")
    return len(out)


def interval_derivative_bounds(field, n: int, box) -> tuple[np.ndarray, np.ndarray]:
    """Upper bounds of |df_i/dz_j| and |d2f_i/dz_j dz_k| over ``box``.

    For a direction u, the jet of f along G + t u with G the box (interval
    coefficients) has c1 = J u and c2 = u'H u / 2 enclosed for every base
    point in G. u = e_j gives J's column j and H_jj = 2 c2; u = e_j + e_k
    gives H_jk = c2(e_j + e_k) - H_jj / 2 - H_kk / 2, in intervals
    (n (n + 1) / 2 jet evaluations).

    Args:
        box: (n, 2) lower and upper bounds of z.

    Returns:
        (Jbar (m, n), Hbar (m, n, n)), m the field's components (all of
        them: a command component is bounded too).

    Raises:
        sos.UndecidedGuardError: a guard of the field is undecided on the box.
    """
    from bikebot_drake._jets import coefficient

    I = sos.Interval
    box = np.asarray(box, float)
    if box.shape != (n, 2) or not np.all(box[:, 0] <= box[:, 1]):
        raise ValueError(f"box {box.tolist()}: must be (n = {n}, 2) with lower <= upper")
    base = [I(lo, hi) for lo, hi in box]

    def jet(u):
        out = field([sos.BranchJet((base[i], I(float(u[i])), I(0.0))) for i in range(n)])
        c = []
        for o in out:
            c1, c2 = coefficient(o, 1, 1), coefficient(o, 2, 1)
            if isinstance(c1, sos._Poison) or isinstance(c2, sos._Poison):
                raise sos.UndecidedGuardError(f"a guard of the field is undecided on the box {box.tolist()}")
            c.append((I._of(c1), I._of(c2)))
        return c

    eye = np.eye(n)
    diag = [jet(eye[j]) for j in range(n)]
    m = len(diag[0])
    Jbar, Hbar = np.zeros((m, n)), np.zeros((m, n, n))
    Hjj = [[I(2.0) * diag[j][i][1] for j in range(n)] for i in range(m)]
    for i in range(m):
        for j in range(n):
            Jbar[i, j] = diag[j][i][0].mag
            Hbar[i, j, j] = Hjj[i][j].mag
    for j, k in itertools.combinations(range(n), 2):
        c = jet(eye[j] + eye[k])
        for i in range(m):
            h = c[i][1] - I(0.5) * Hjj[i][j] - I(0.5) * Hjj[i][k]
            Hbar[i, j, k] = Hbar[i, k, j] = h.mag
    return Jbar, Hbar


def point_jacobians(field, n: int, Y: np.ndarray) -> np.ndarray:
    """J(y) (m, n) at each column of Y (n, N), from float jets of order 1
    (one field call with n N columns): shape (N, m, n)."""
    from bikebot_drake._jets import coefficient

    Y = np.asarray(Y, float)
    N = Y.shape[1]
    base = np.tile(Y, (1, n))  # block j: direction e_j
    dirs = np.repeat(np.eye(n), N, axis=1)
    out = field([sos.BranchJet((base[i], dirs[i])) for i in range(n)])
    J = np.empty((N, len(out), n))
    for i, o in enumerate(out):
        c = coefficient(o, 1, 1)
        # a guard decided differently at some of the points poisons the whole
        # batch: _Poison itself, or an object array of them
        if isinstance(c, sos._Poison) or any(
            isinstance(e, sos._Poison) for e in np.ravel(np.asarray(c, object))
        ):
            raise sos.UndecidedGuardError("a guard of the field differs between the points")
        J[:, i, :] = np.broadcast_to(np.asarray(c, float), (n * N,)).reshape(n, N).T
    return J


def hermite_defect_bound(y0, y1, f0, f1, D: float, Jbar, Hbar, margin=0.0):
    """|y'(t) - f(y(t))| per component on [t_k, t_k + D], y the cubic
    Hermite interpolant of (y0, f0), (y1, f1) (arrays (n, N)), with
    Jbar, Hbar bounds of |J|, |H| over a box containing y([t_k, t_k + D])
    and ``margin`` a bound of |f0 - f(y0)| and |f1 - f(y1)| (the float
    rounding of the slopes).

    The defect minus its linear interpolant vanishes at both ends, so it
    is at most D^2/8 max |d''| (Rolle / the linear interpolation error),
    d'' = y''' - H[y', y'] - J y'', with |y'| bounded by the Bernstein
    coefficients of the quadratic y' and |y''| by its ends.

    Returns:
        (bound (n, N), |y'| bound (n, N)).
    """
    y0, y1, f0, f1 = (np.asarray(a, float) for a in (y0, y1, f0, f1))
    c = (3.0 * (y1 - y0) / D - 2.0 * f0 - f1) / D
    e = (2.0 * (y0 - y1) / D + f0 + f1) / D**2
    d1 = np.maximum.reduce([np.abs(f0), np.abs(f0 + c * D), np.abs(f0 + 2 * c * D + 3 * e * D**2)])
    d2 = np.maximum(np.abs(2 * c), np.abs(2 * c + 6 * e * D))
    n = y0.shape[0]
    Jb, Hb = np.asarray(Jbar)[:n, :n], np.asarray(Hbar)[:n, :n, :n]
    dd = np.abs(6 * e) + np.einsum("ijk,j...,k...->i...", Hb, d1, d1) + np.einsum("ij,j...->i...", Jb, d2)
    return margin + D**2 / 8.0 * dd * (1.0 + FLOAT_MARGIN), d1


@dataclass
class TubeResult:
    """Per cell: proved (entered the set), the time it did (s of the
    field's time; nan if not), why it failed ("", "time", "box",
    "command", "growth"), the radius ||e||_M and the centre y at the end
    (where the cell stopped), and (``record``) the nodes' history
    [(t, centres (n, N), radii (N,))]: cells that stopped keep their last
    values."""

    proved: np.ndarray
    time: np.ndarray
    reason: np.ndarray
    radius: np.ndarray
    centre: np.ndarray
    history: list = dc_field(default_factory=list)
    stats: dict = dc_field(default_factory=dict)


def _sqrtm_factor(M):
    M = np.asarray(M, float)
    if M.ndim != 2 or M.shape[0] != M.shape[1] or not np.allclose(M, M.T):
        raise ValueError(f"metric M of shape {M.shape}: must be a symmetric positive definite matrix")
    try:
        return np.linalg.cholesky(M).T
    except np.linalg.LinAlgError:
        raise ValueError("metric M: must be symmetric positive definite") from None


def rk4_step(field, n, z, D, k1=None):
    """One classical RK4 step of length D of the first ``n`` components of
    ``field`` (called on the list of z's rows: a point or a batch of columns),
    from z, with k1 = field(z)[:n] if already known."""
    k1 = np.array(field(list(z)))[:n] if k1 is None else k1
    k2 = np.array(field(list(z + 0.5 * D * k1)))[:n]
    k3 = np.array(field(list(z + 0.5 * D * k2)))[:n]
    k4 = np.array(field(list(z + D * k3)))[:n]
    return z + D / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


def reach_tubes(field, n: int, centres, r0, M, *, P, level: float, boxes, D: float, T: float,
                cmd_index=None, cmd_max=None, record: bool = False) -> TubeResult:  # fmt: skip
    """Prove, for each cell (a centre column of ``centres`` (n, N) and the
    M-ball of radius r0[c] about it, which must contain the cell), that
    every solution from it enters {z'Pz <= level} by time T (the tube of
    the module's docstring).

    Args:
        boxes: list of (t_start, t_end, box (n, 2)): the box G that holds
            the tubes on [t_start, t_end] (the windows must cover [0, T]),
            with its bounds (Jbar, Hbar) from
            :func:`interval_derivative_bounds`: (t0, t1, box, Jbar, Hbar).
        cmd_index, cmd_max: a component of the field (e.g. the steering-rate
            command) whose |value| must stay <= cmd_max on the tube.
    """
    m = _check_field(field, n)
    if cmd_index is not None and not (0 <= cmd_index < m and cmd_max is not None and cmd_max > 0):
        raise ValueError(
            f"cmd_index {cmd_index}, cmd_max {cmd_max}: a component of the field and a bound > 0"
        )
    Y = np.array(centres, float)
    if Y.ndim != 2 or Y.shape[0] != n or not np.all(np.isfinite(Y)):
        raise ValueError(f"centres of shape {Y.shape}: must be finite, (n = {n}, cells)")
    N = Y.shape[1]
    r = np.broadcast_to(np.asarray(r0, float), (N,)).copy()
    if not np.all(np.isfinite(r)) or np.any(r < 0):
        raise ValueError("r0: must be finite and >= 0")
    if not (D > 0 and T > 0 and math.isfinite(D) and math.isfinite(T)):
        raise ValueError(f"D = {D}, T = {T}: must be finite and > 0 (s)")
    if not (level > 0 and math.isfinite(level)):
        raise ValueError(f"level {level}: must be finite and > 0")
    L = _sqrtm_factor(M)
    Li = np.linalg.inv(L)
    LP = _sqrtm_factor(P)
    c_PM = float(np.linalg.norm(LP @ Li, 2)) * (1 + FLOAT_MARGIN)
    sigma = np.sqrt(np.diag(np.linalg.inv(np.asarray(M, float))))  # max |e_j| on the unit M-ball
    absL, absLi = np.abs(L), np.abs(Li)
    root_s = math.sqrt(level)

    def hnorm(Hb, w):  # || |L| (sum_j Hb_ijk w_j) |L^-1| ||_F, w (n, N) or (n,)
        X = np.einsum("ijk,j...->...ik", Hb[:n, :n, :n], w)
        return np.linalg.norm(absL @ X @ absLi, axis=(-2, -1))

    proved = np.zeros(N, bool)
    reason = np.full(N, "", dtype=object)
    when = np.full(N, np.nan)
    stopped = np.full(N, np.nan)
    active = np.ones(N, bool)
    steps = int(math.ceil(T / D))
    win = sorted(boxes, key=lambda b: b[0])
    kappa_e = {id(b): float(hnorm(b[4], sigma)) for b in win if b[2] is not None}
    F = np.array(field(list(Y)))
    done = np.einsum("in,ij,jn->n", Y, P, Y) ** 0.5 + r * c_PM <= root_s * (1 - FLOAT_MARGIN)
    proved[done], when[done], active[done] = True, 0.0, False
    t = 0.0
    history = [(0.0, Y.copy(), r.copy())] if record else []
    k = -1
    for k in range(steps):
        if not active.any():
            break
        idx = np.nonzero(active)[0]
        w = [b for b in win if b[0] <= t + 1e-9 * D and t + D <= b[1] + 1e-9 * D]
        if not w:
            raise ValueError(f"boxes: no window covers [{t}, {t + D}] s")
        t0_, t1_, G, Jb, Hb = w[0]
        if G is None:  # no box with decided guards here
            reason[idx] = np.where(reason[idx] == "", "box", reason[idx])
            active[idx] = False
            break
        y0, f0 = Y[:, idx], F[:, idx]
        y1 = rk4_step(field, n, y0, D, f0[:n])
        F1 = np.array(field(list(y1)))
        f1 = F1[:n]
        margin = FLOAT_MARGIN * (1.0 + np.maximum(np.abs(f0[:n]), np.abs(f1)))
        dbar, d1 = hermite_defect_bound(y0, y1, f0[:n], f1, D, Jb, Hb, margin)
        delta = d1 * D  # |y(t) - y_k| on the interval
        J = point_jacobians(field, n, y0)[:, :n, :]
        B = np.einsum("ij,njk,kl->nil", L, J, Li)
        mu = np.linalg.eigvalsh(0.5 * (B + np.swapaxes(B, 1, 2)))[:, -1]
        mu = mu + FLOAT_MARGIN * (1.0 + np.linalg.norm(B, axis=(1, 2)))
        kd = hnorm(Hb, delta)
        b = np.linalg.norm(absL @ dbar, axis=0) * (1 + FLOAT_MARGIN)
        rk = r[idx]
        R = 1.05 * rk + 2.0 * b * D + 1e-300
        a = mu + kd + 0.5 * kappa_e[id(w[0])] * R
        aD = a * D
        phi = np.where(np.abs(aD) > 1e-12, np.expm1(aD) / np.where(aD == 0, 1, aD), 1.0)
        r1 = (rk * np.exp(aD) + b * D * phi) * (1 + FLOAT_MARGIN)
        bad_growth = r1 > R
        # the tube's box on the interval inside G; the command's bound
        lo = np.minimum(y0, y1) - delta - R * sigma[:, None]
        hi = np.maximum(y0, y1) + delta + R * sigma[:, None]
        bad_box = np.any(lo < G[:, :1], axis=0) | np.any(hi > G[:, 1:], axis=0)
        bad_cmd = np.zeros(len(idx), bool)
        if cmd_index is not None:
            g = Jb[cmd_index, :n]
            cb = np.abs(f0[cmd_index]) + g @ delta + R * float(g @ sigma)
            bad_cmd = cb > cmd_max
        bad = bad_growth | bad_box | bad_cmd
        for mask, why in ((bad_box, "box"), (bad_cmd, "command"), (bad_growth, "growth")):
            reason[idx[mask & (reason[idx] == "")]] = why
        stopped[idx[bad]] = t
        Y[:, idx], F[:, idx], r[idx] = y1, F1, r1
        t = (k + 1) * D
        done = ~bad & (np.einsum("in,ij,jn->n", y1, P, y1) ** 0.5 + r1 * c_PM <= root_s * (1 - FLOAT_MARGIN))
        proved[idx[done]], when[idx[done]] = True, t
        active[idx[bad | done]] = False
        if record:
            history.append((t, Y.copy(), r.copy()))
    reason[active] = "time"
    return TubeResult(proved=proved, time=when, reason=reason, radius=r, centre=Y, history=history,
                      stats={"steps": k + 1, "failed_at": stopped})  # fmt: skip


def window_boxes(field, n: int, centres, *, D: float, T: float, pad, window: float = 0.5,
                 min_window: float = 0.02, stats: dict | None = None) -> list:  # fmt: skip
    """The boxes G of :func:`reach_tubes`: a float RK4 run of the centres
    (the same steps as the tube's), the hull of the nodes in each time
    window padded by ``pad`` (n,) (the tube's room), and its interval
    bounds. A window whose box has an undecided guard is halved, down to
    ``min_window`` s (then the box is dropped: cells there fail "box").

    Returns:
        [(t0, t1, box, Jbar, Hbar), ...] covering [0, T].
    """
    _check_field(field, n)
    Y = np.array(centres, float)
    pad = np.broadcast_to(np.asarray(pad, float), (n,))
    steps = int(math.ceil(T / D))
    nodes = [Y.copy()]
    for _ in range(steps):
        Y = rk4_step(field, n, Y, D)
        nodes.append(Y.copy())
    # per step hull (n, steps + 1, 2) over the cells
    # per step hull over the cells, widened by twice the step (the
    # interpolant's excursion between nodes, |y(t) - y_k| <= |y'| D)
    step = [np.abs(b - a).max(axis=1) for a, b in zip(nodes[:-1], nodes[1:], strict=True)]
    step = np.array(step + [step[-1]])
    lo = np.array([y.min(axis=1) for y in nodes]) - 2.0 * step
    hi = np.array([y.max(axis=1) for y in nodes]) + 2.0 * step
    out, pending, evaluated, dropped = [], [(0, min(steps, max(1, int(round(window / D)))))], 0, 0
    while pending:
        a, b = pending.pop()
        if a >= steps:
            continue
        b = min(b, steps)
        box = np.stack([lo[a : b + 1].min(0) - pad, hi[a : b + 1].max(0) + pad], axis=1)
        evaluated += 1
        try:
            Jb, Hb = interval_derivative_bounds(field, n, box)
        except sos.UndecidedGuardError:
            if (b - a) * D / 2 < min_window:
                dropped += 1
                out.append((a * D, b * D, None, None, None))
                pending.append((b, b + (b - a)))
                continue
            m = (a + b) // 2
            pending.append((m, b))
            pending.append((a, m))
            continue
        out.append((a * D, b * D, box, Jb, Hb))
        if not any(p[0] == b for p in pending):
            pending.append((b, b + max(1, int(round(window / D)))))
        pending.sort(key=lambda p: -p[0])
    if stats is not None:
        stats.update(boxes_evaluated=evaluated, windows=len(out), windows_dropped=dropped)
    return sorted(out, key=lambda w: w[0])


def lognorm_growth(field, n: int, Z0, M, *, D: float = 5e-3, T: float = 15.0, every: int = 4) -> dict:
    """The feasibility figure of a log-norm tube: along the float RK4 paths
    from the columns of Z0 (n, N), g(t) = exp(int_0^t mu_M(J(y)) dt) (J
    every ``every`` steps), the factor by which a tiny tube about the path
    grows (the linear part alone; the H term adds to it).

    Returns:
        dict of arrays (N,): max_growth, final_growth (at T), t_max (s), and
        the path's nodes ``paths`` (steps // every + 1, n, N).
    """
    L = _sqrtm_factor(M)
    Li = np.linalg.inv(L)
    Y = np.array(Z0, float)
    nodes = [Y]
    for _ in range(int(math.ceil(T / D))):
        Y = rk4_step(field, n, Y, D)
        nodes.append(Y)
    sub = np.array(nodes[::every])
    K, _, N = sub.shape
    J = point_jacobians(field, n, np.concatenate([sub[k] for k in range(K)], axis=1))[:, :n, :]
    B = L @ J @ Li
    mu = np.linalg.eigvalsh(0.5 * (B + np.swapaxes(B, 1, 2)))[:, -1].reshape(K, N)
    # int_0^{t_k} mu dt by the left rule on the sub-sampled nodes (t_k = k every D)
    log_g = np.concatenate([np.zeros((1, N)), np.cumsum(mu[:-1], axis=0)]) * every * D
    return {"max_growth": np.exp(log_g.max(axis=0)), "final_growth": np.exp(log_g[-1]),
            "t_max": log_g.argmax(axis=0) * every * D, "paths": sub}  # fmt: skip


def hessian_kappa(Hb, M, n: int) -> float:
    """|| |L| (sum_j Hb_ijk sigma_j) |L^-1| ||_F, sigma_j = max |e_j| on the
    unit M-ball: the tube's rate a gains kappa r / 2 from the curvature
    (:func:`reach_tubes`), so a tube of radius r contracts only where
    mu_M(J) + kappa r / 2 < 0."""
    L = _sqrtm_factor(M)
    sigma = np.sqrt(np.diag(np.linalg.inv(np.asarray(M, float))))
    X = np.einsum("ijk,j->ik", np.asarray(Hb)[:n, :n, :n], sigma)
    return float(np.linalg.norm(np.abs(L) @ X @ np.abs(np.linalg.inv(L))))


def feasibility(field, n: int, P, level: float, Z0, *, D: float = 5e-3, T: float = 15.0, every: int = 4,
                fractions=(0.5, 0.8), point_halfwidths=(1e-6, 1e-3, 1e-2), window_starts=(0.0, 5.0),
                window_nodes: int = 6, window_pad: float = 1e-3) -> dict:  # fmt: skip
    """The figures of a log-norm tube's feasibility (docs/roa.md, "Reach
    into the certificate") for ``field`` (n states, equilibrium at z = 0,
    A = J(0) Hurwitz), the certificate's set {z'Pz <= level} and the paths
    from the columns of ``Z0`` (n, N).

    Metrics: P itself, and per fraction b of a = -max Re eig(A) the
    contraction metric M of (A + b a I)'M + M(A + b a I) = -I (so mu_M(A) <
    -b a). For each: cond M, mu_M(A) (1/s) and :func:`lognorm_growth` along
    the paths (D s steps to T s, J every ``every`` steps). Then the time
    each path enters the set (s, to every D; None: not by T), and the
    interval bounds' curvature (max Hbar over the field's n components and
    :func:`hessian_kappa` in P) on boxes of ``point_halfwidths`` about the
    first path's start and on windows of the first path (``window_nodes``
    of its sub-sampled nodes from each of ``window_starts`` s, padded by
    ``window_pad``; a window with an undecided guard is reported as such).

    Returns:
        dict: slowest_real (max Re eig(A), 1/s), level, metrics [{name,
        cond, mu_A, max_growth, t_max, final_growth} (lists over the
        paths)], entry_time, points [{halfwidth, max_H, kappa_P}],
        windows [{t0, t1, max_H, kappa_P} or {t0, t1, undecided}], cpu_seconds.
    """
    import time

    import scipy.linalg as sl

    cpu = time.process_time()
    P = np.asarray(P, float)
    _sqrtm_factor(P)
    if not (isinstance(level, (int, float)) and math.isfinite(level) and level > 0):
        raise ValueError(f"level {level!r}: must be a finite number > 0")
    Z0 = np.asarray(Z0, float)
    if Z0.ndim != 2 or Z0.shape[0] != n or Z0.shape[1] < 1 or not np.all(np.isfinite(Z0)):
        raise ValueError(f"Z0 of shape {Z0.shape}: must be finite, (n = {n}, paths >= 1)")
    A = point_jacobians(field, n, np.zeros((n, 1)))[0, :n]
    slowest = float(max(np.linalg.eigvals(A).real))
    if slowest >= 0:
        raise ValueError(
            f"the field's Jacobian at 0 has an eigenvalue of real part {slowest:.4g} >= 0: not Hurwitz"
        )
    metrics = {"P (the certificate's)": P}
    for frac in fractions:  # (A + beta I)'M + M(A + beta I) = -I: mu_M(A) < -beta
        metrics[f"contraction, beta = {frac} x {-slowest:.3f}"] = sl.solve_continuous_lyapunov(
            (A - frac * slowest * np.eye(n)).T, -np.eye(n)
        )
    rows = []
    for name, M in metrics.items():
        L = _sqrtm_factor(M)
        B = L @ A @ np.linalg.inv(L)
        g = lognorm_growth(field, n, Z0, M, D=D, T=T, every=every)
        rows.append({"name": name, "cond": float(np.linalg.cond(M)),
                     "mu_A": float(np.linalg.eigvalsh(0.5 * (B + B.T))[-1]),
                     **{k: g[k].tolist() for k in ("max_growth", "t_max", "final_growth")}})  # fmt: skip
    paths = g["paths"]
    V = np.einsum("kin,ij,kjn->kn", paths, P, paths)
    entry = []
    for k in range(Z0.shape[1]):
        hit = np.nonzero(V[:, k] <= level)[0]
        entry.append(float(hit[0] * every * D) if len(hit) else None)
    c = Z0[:, :1]
    points = []
    for w in point_halfwidths:
        Jb, Hb = interval_derivative_bounds(field, n, np.concatenate([c - w, c + w], axis=1))
        points.append({"halfwidth": w, "max_H": float(Hb[:n].max()), "kappa_P": hessian_kappa(Hb, P, n)})
    y = paths[:, :, 0]
    windows = []
    for t0 in window_starts:
        k0 = int(round(t0 / (every * D)))
        seg = y[k0 : k0 + window_nodes]
        row = {"t0": t0, "t1": t0 + (len(seg) - 1) * every * D}
        box = np.stack([seg.min(0) - window_pad, seg.max(0) + window_pad], axis=1)
        try:
            Jb, Hb = interval_derivative_bounds(field, n, box)
            row.update(max_H=float(Hb[:n].max()), kappa_P=hessian_kappa(Hb, P, n))
        except sos.UndecidedGuardError as e:
            row["undecided"] = str(e)
        windows.append(row)
    return {"slowest_real": slowest, "level": float(level), "metrics": rows, "entry_time": entry,
            "points": points, "windows": windows, "cpu_seconds": time.process_time() - cpu}  # fmt: skip


def _eic_feasibility(cert: dict | None, speed: float = 2.0) -> None:
    """Print the figures of docs/roa.md's "Reach into the certificate"
    (:func:`feasibility` of the EIC line field at ``speed``, paths from roll
    1, 2, 3 deg); ``cert`` None: the certificate is computed (minutes)."""
    from bikebot_drake.analysis.roa import RoaConfig

    cfg = RoaConfig(speed=speed)
    field, scale = sos.eic_line_field(cfg)
    n = 8
    if cert is None:
        cert = sos.rigorous_eic_certificate(cfg, samples=1)
    P, s = np.array(cert["P"]), float(cert["level"])
    rolls = np.array([1.0, 2.0, 3.0])
    Z0 = np.zeros((n, 3))
    Z0[6] = np.radians(rolls) / scale[6]
    rep = feasibility(field, n, P, s, Z0)
    print(
        f"EIC at {speed} m/s, level s = {s:.4g}; slowest eigenvalue real part {rep['slowest_real']:.4f} 1/s"
    )
    for row in rep["metrics"]:
        print(f"{row['name']}: cond {row['cond']:.3g}, mu_M(A) {row['mu_A']:.4f}")
        for k, roll in enumerate(rolls):
            g, t, end = row["max_growth"][k], row["t_max"][k], row["final_growth"][k]
            print(f"  roll {roll:.0f} deg: max growth {g:.3g} (t = {t:.2f} s), growth at 15 s {end:.3g}")
    for roll, when in zip(rolls, rep["entry_time"], strict=True):
        print(f"  roll {roll:.0f} deg: the centre enters z'Pz <= s at {when} s")
    for pt in rep["points"]:
        h, kp = pt["max_H"], pt["kappa_P"]
        print(f"box +-{pt['halfwidth']} about roll 1 deg: max Hbar {h:.3g}, kappa_P {kp:.3g}")
    for w in rep["windows"]:
        if "undecided" in w:
            print(f"window box {w['t0']}..{w['t1']:.3g} s: undecided ({w['undecided']})")
        else:
            h, kp = w["max_H"], w["kappa_P"]
            where = f"window box {w['t0']}..{w['t1']:.3g} s of the 1 deg path (+-1e-3)"
            print(f"{where}: max Hbar {h:.3g}, kappa_P {kp:.3g}")
    print(f"CPU {rep['cpu_seconds']:.1f} s")


def eic_axis_cells(cfg, P, level: float, *, roll_deg, halfwidth_deg: float, D: float = 5e-3, T: float = 6.0,
                   window: float = 0.25) -> tuple[TubeResult, dict]:  # fmt: skip
    """Cells on the roll axis of the EIC slice (roll rate 0, the other
    errors 0): square cells of roll half-width ``halfwidth_deg`` deg and
    roll-rate half-width ``halfwidth_deg`` deg/s centred at ``roll_deg``,
    each proved to enter {z'Pz <= level} by :func:`reach_tubes` in the
    metric P, the command bounded by steer_rate_max.

    Returns:
        (the tubes' result, stats of the window boxes and CPU seconds).
    """
    import time

    cpu = time.process_time()
    field, scale = sos.eic_line_field(cfg)
    n = 8
    P = np.asarray(P, float)
    rolls = np.atleast_1d(np.asarray(roll_deg, float))
    C = np.zeros((n, len(rolls)))
    C[6] = np.radians(rolls) / scale[6]
    h = np.radians(halfwidth_deg) / scale[6:8]
    r0 = math.sqrt(
        max(np.array([a, b]) @ P[6:, 6:] @ np.array([a, b]) for a in (-h[0], h[0]) for b in (-h[1], h[1]))
    )
    sigma = np.sqrt(np.diag(np.linalg.inv(P)))
    st = {"r0": r0}
    boxes = window_boxes(field, n, C, D=D, T=T, pad=2 * r0 * sigma, window=window, stats=st)
    res = reach_tubes(field, n, C, r0, P, P=P, level=level, boxes=boxes, D=D, T=T, cmd_index=n,
                      cmd_max=cfg.params.steer_rate_max)  # fmt: skip
    st["cpu_seconds"] = time.process_time() - cpu
    return res, st


def axis_cells_report(cert: dict, roll_from: float, roll_to: float, halfwidth: float, *, window: float = 0.25,
                      D: float = 5e-3, T: float = 6.0, validate: int = 10_000,
                      speed: float = 2.0) -> dict:  # fmt: skip
    """The ``cells`` report: cells of roll half-width ``halfwidth`` deg
    (and roll rate ``halfwidth`` deg/s) centred from ``roll_from`` +
    halfwidth in steps of 2 halfwidth below ``roll_to`` (deg), proved by
    :func:`eic_axis_cells` into ``cert``'s {z'Pz <= level}; then
    ``validate`` states uniform in the proved cells run on the true 100 Hz
    loop (:func:`~bikebot_drake.analysis.roa.simulate_batch`, seed 0).

    Returns:
        dict: rolls (the centres, deg), cells, proved (per cell), reasons
        ({reason: count}), first_failure (s; None if none failed), r0,
        windows, cpu_seconds, proved_cells [(from, to) deg], validated,
        validation_failed (None when nothing was validated).
    """
    from bikebot_drake.analysis.roa import RoaConfig

    cfg = RoaConfig(speed=speed)
    rolls = np.arange(roll_from + halfwidth, roll_to, 2 * halfwidth)
    res, st = eic_axis_cells(cfg, cert["P"], cert["level"], roll_deg=rolls, halfwidth_deg=halfwidth, D=D, T=T,
                             window=window)  # fmt: skip
    why, count = np.unique(res.reason.astype(str), return_counts=True)
    failed = res.stats["failed_at"]
    out = {
        "rolls": rolls.tolist(), "cells": len(res.proved), "proved": res.proved.tolist(),
        "reasons": dict(zip(why.tolist(), count.tolist(), strict=True)),
        "first_failure": float(np.nanmin(failed)) if np.any(np.isfinite(failed)) else None,
        "r0": st["r0"], "windows": st.get("windows"), "cpu_seconds": st["cpu_seconds"],
        "proved_cells": [(round(r - halfwidth, 5), round(r + halfwidth, 5)) for r in rolls[res.proved]],
        "validated": 0, "validation_failed": None,
    }  # fmt: skip
    if res.proved.any() and validate > 0:  # states uniform in the proved cells on the true 100 Hz loop
        from bikebot_drake.analysis.roa import simulate_batch

        rng = np.random.default_rng(0)
        k = rng.integers(0, int(res.proved.sum()), validate)
        X = np.zeros((8, validate))
        X[6] = np.radians(rolls[res.proved][k] + rng.uniform(-halfwidth, halfwidth, validate))
        X[7] = np.radians(rng.uniform(-halfwidth, halfwidth, validate))
        sim = simulate_batch(cfg, sos._plant_states(cfg, X))
        out.update(validated=validate, validation_failed=int((~sim.recovered).sum()))
    return out


USAGE = (
    "python -m bikebot_drake.analysis.reach [CERT.json [cells FROM TO HALFWIDTH [WINDOW D T]]] [--validate N]"
)


class _RefusedError(Exception):
    """A bad command line or certificate file: one line, exit 2."""


def _number(name: str, text: str, unit: str, positive: bool = False) -> float:
    try:
        v = float(text)
    except ValueError:
        v = math.nan
    if not math.isfinite(v) or (positive and v <= 0):
        raise _RefusedError(f"{name} {text!r}: must be a finite number{' > 0' if positive else ''} ({unit})")
    return v


def _read_certificate(path: str) -> dict:
    import json

    try:
        with open(path) as fh:
            cert = json.load(fh)
    except OSError as e:
        raise _RefusedError(f"CERT.json {path!r}: cannot be read ({e.strerror})") from None
    except ValueError as e:
        raise _RefusedError(f"CERT.json {path!r}: not JSON ({str(e).splitlines()[0]})") from None
    if not isinstance(cert, dict) or "P" not in cert or "level" not in cert:
        raise _RefusedError(f"CERT.json {path!r}: must be an object with the certificate's P and level")
    try:
        P = np.array(cert["P"], float)
        _sqrtm_factor(P)
    except (TypeError, ValueError):
        raise _RefusedError(
            f"CERT.json {path!r}: its P must be a symmetric positive definite matrix"
        ) from None
    if P.shape != (8, 8):
        raise _RefusedError(
            f"CERT.json {path!r}: its P is {P.shape[0]} x {P.shape[1]}, the EIC's set needs 8 x 8"
        )
    level = cert["level"]
    if (
        isinstance(level, bool)
        or not isinstance(level, (int, float))
        or not (math.isfinite(level) and level > 0)
    ):
        raise _RefusedError(f"CERT.json {path!r}: its level {level!r} must be a finite number > 0")
    return cert


def main(argv: list[str] | None = None) -> int:
    """``python -m bikebot_drake.analysis.reach``: the feasibility report
    (CERT.json, or none: the certificate computed, minutes) or the ``cells``
    report (:func:`axis_cells_report`); bad input: one line, exit 2."""
    import argparse
    import sys

    class Parser(argparse.ArgumentParser):
        def error(self, message):
            raise _RefusedError(f"{message} (usage: {USAGE})")

    ap = Parser(
        prog="python -m bikebot_drake.analysis.reach", usage=USAGE, description=__doc__.splitlines()[0]
    )
    ap.add_argument(
        "words", nargs="*", help="CERT.json, then optionally: cells FROM TO HALFWIDTH [WINDOW D T]"
    )
    ap.add_argument("--validate", default="10000", help="states run on the 100 Hz loop in the proved cells")
    try:
        args = ap.parse_args(argv)
        words = args.words
        v = args.validate
        if not (v.isdigit() and int(v) >= 0):
            raise _RefusedError(f"--validate {v!r}: must be an integer >= 0 (states)")
        if len(words) <= 1:
            cert = _read_certificate(words[0]) if words else None
            _eic_feasibility(cert)
            return 0
        if words[1] != "cells":
            raise _RefusedError(f"{words[1]!r}: the second word must be 'cells' (usage: {USAGE})")
        numbers = words[2:]
        if not 3 <= len(numbers) <= 6:
            raise _RefusedError(f"cells: needs FROM TO HALFWIDTH [WINDOW D T], got {len(numbers)} numbers")
        names = [("FROM", "deg", False), ("TO", "deg", False), ("HALFWIDTH", "deg", True),
                 ("WINDOW", "s", True), ("D", "s", True), ("T", "s", True)]  # fmt: skip
        a0, a1, hw, win, D, T = (
            _number(name, text, unit, pos)
            for (name, unit, pos), text in zip(
                names, numbers + ["0.25", "5e-3", "6"][len(numbers) - 3 :], strict=True
            )
        )
        if not a0 + hw < a1:
            raise _RefusedError(
                f"TO {numbers[1]!r}: must exceed FROM + HALFWIDTH = {a0 + hw:g} deg (no cell otherwise)"
            )
        if D > T:
            raise _RefusedError(f"D {numbers[4]!r}: must be at most T = {T:g} s")
        cert = _read_certificate(words[0])
    except _RefusedError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    rep = axis_cells_report(cert, a0, a1, hw, window=win, D=D, T=T, validate=int(v))
    first = "none" if rep["first_failure"] is None else f"{rep['first_failure']} s"
    print(f"cells {rep['cells']}, proved {sum(rep['proved'])}, reasons {rep['reasons']}, first failure at "
          f"{first}, r0 {rep['r0']:.4g}, windows {rep['windows']}, "
          f"CPU {rep['cpu_seconds']:.1f} s")  # fmt: skip
    print("proved cells (roll deg):", rep["proved_cells"])
    if rep["validation_failed"] is not None:
        print(f"validation: {rep['validation_failed']} of {rep['validated']} failed on the 100 Hz loop")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Theorem 1 (Eqs. 25-27, Appendix B): its bounds as functions, and their
check against a simulated run.

The tracking error obeys Eq. (17), e''' + b2 e'' + b1 e' + b0 e = d_p, that
is e_x' = A e_x + B d_p with e_x = [e_p, e_p', e_p''] (6-vector, m, m/s,
m/s^2), A = A_0 (x) I_2 and B = [0, 0, I_2]. Appendix B takes V = e_x^T P e_x
with A^T P + P A = -I_6, lambda_1, lambda_2 the extreme eigenvalues of P,
lambda_r = lambda_2 / lambda_1, assumes Eq. (26), ||d_p|| <= k0 + k1 ||e_x||
with k1 < lambda_1 / (2 lambda_2^2), and concludes (B3)

    ||e_x(t)|| <= lambda_r e^{-v t} ||e_x(0)|| + 2 lambda_r^2 k0 / v,
    v = (1/2) (1 / lambda_2 - 2 k1 lambda_2 / lambda_1)   (1/s).

Readings (docs/theorem1.md has the derivation):

- "derived" (the project's): from (B1) itself, W = sqrt(V) obeys
  W' <= -v W + lambda_2 k0 / sqrt(lambda_1) (the printed (B2) has a factor 2
  that (B1) does not give), and sqrt(lambda_1) ||e_x|| <= W <=
  sqrt(lambda_2) ||e_x||, so ||e_x(t)|| <= sqrt(lambda_r) e^{-v t}
  ||e_x(0)|| + lambda_r k0 / v. Smaller than (B3) by the factors
  sqrt(lambda_r) and 2 lambda_r, and still a bound.
- "paper": (B3) as printed, also a (looser) bound because lambda_r >= 1.

||e_x|| adds m, m/s and m/s^2 as the paper does (a norm in units of one
second), so k0 is in m/s^3 and k1 in 1/s^3 in that convention.

Eq. (27) as printed reads d'' + a1 d' + a0 d = d_phi; the left side is the
roll error e_phi = phi_b - phi_b^e, and from the law v^int of Eq. (14)

    e_phi'' + a1 e_phi' + a0 e_phi = d_phi,
    d_phi = (L^2 phi_e - phi_e'') + a1 (L phi_e - phi_e')   (rad/s^2),

the error of the directional derivatives L, L^2 along N_ext against the
true time derivatives (the printed "phi_e' - L^2 phi_e" lost a dot and the
sign).

A second, independent bound from the same assumption with k1 = 0: e_p(t) =
C e^{A t} e_x(0) + int h(tau) d_p(t - tau) dtau with the scalar impulse
response h of 1 / (s^3 + b2 s^2 + b1 s + b0), so ||e_p(t)|| <= ||C e^{A t}
e_x(0)|| + ||h||_1 sup ||d_p|| (:func:`impulse_l1_norm`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from bikebot_drake.controllers.eic_laws import EicGains, external_state, tracking_errors

READINGS = ("derived", "paper")

# -- Appendix B: A, P and the constants ----------------------------------------


def tracking_error_matrix(gains: EicGains) -> np.ndarray:
    """A_0 of Appendix B (3 x 3, 1/s): the companion matrix of s^3 + b2 s^2 + b1 s + b0."""
    return np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-gains.b0, -gains.b1, -gains.b2]])


def error_system(gains: EicGains) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of e_x' = A e_x + B d_p (Eq. 17): A = A_0 (x) I_2 (6 x 6), B = [0; 0; I_2]."""
    A = np.kron(tracking_error_matrix(gains), np.eye(2))
    B = np.kron(np.array([[0.0], [0.0], [1.0]]), np.eye(2))
    return A, B


def lyapunov_matrix(gains: EicGains) -> np.ndarray:
    """P = P^T > 0 with A^T P + P A = -I_6 (Appendix B; s, for A in 1/s)."""
    from scipy.linalg import solve_continuous_lyapunov  # here: 0.15 s to import

    A, _ = error_system(gains)
    P = solve_continuous_lyapunov(A.T, -np.eye(6))
    return 0.5 * (P + P.T)


@dataclass(frozen=True)
class Theorem1Constants:
    """lambda_1, lambda_2 (s): the extreme eigenvalues of P; lambda_r their
    ratio; k1_max = lambda_1 / (2 lambda_2^2) (1/s^3), the bound on k1."""

    lambda_1: float
    lambda_2: float

    @property
    def lambda_r(self) -> float:
        return self.lambda_2 / self.lambda_1

    @property
    def k1_max(self) -> float:
        return self.lambda_1 / (2 * self.lambda_2**2)


def constants(gains: EicGains) -> Theorem1Constants:
    """The constants of Appendix B for the tracking gains b0, b1, b2."""
    lam = np.linalg.eigvalsh(lyapunov_matrix(gains))
    return Theorem1Constants(float(lam[0]), float(lam[-1]))


def decay_rate(c: Theorem1Constants, k1):
    """v = (1/2)(1 / lambda_2 - 2 k1 lambda_2 / lambda_1) (1/s); > 0 iff k1 < k1_max."""
    return 0.5 * (1.0 / c.lambda_2 - 2.0 * k1 * c.lambda_2 / c.lambda_1)


def _factors(c: Theorem1Constants, reading: str):
    if reading == "derived":
        return math.sqrt(c.lambda_r), c.lambda_r
    if reading == "paper":
        return c.lambda_r, 2.0 * c.lambda_r**2
    raise ValueError(f"reading must be one of {READINGS}, got {reading!r}")


def ultimate_bound(c: Theorem1Constants, k0, k1, reading: str = "derived"):
    """The ultimate bound on ||e_x|| (m): lambda_r k0 / v ("derived") or
    2 lambda_r^2 k0 / v ("paper", B3). k0 in m/s^3, k1 in 1/s^3 (< k1_max)."""
    return _factors(c, reading)[1] * k0 / decay_rate(c, k1)


def error_bound(c: Theorem1Constants, t, e0, k0, k1, reading: str = "derived"):
    """e_p^b(t) of (B3): the bound on ||e_x(t)|| (hence on ||e_p(t)||), m,
    for ||e_x(0)|| = e0 (m). Floats, arrays or AutoDiffXd."""
    transient, _ = _factors(c, reading)
    return transient * np.exp(-decay_rate(c, k1) * t) * e0 + ultimate_bound(c, k0, k1, reading)


def k0_for(d_norm, ex_norm, k1) -> float:
    """The smallest k0 (m/s^3) with ||d|| <= k0 + k1 ||e_x|| at every sample."""
    return float(np.max(np.asarray(d_norm) - k1 * np.asarray(ex_norm)))


def fit_k(c: Theorem1Constants, d_norm, ex_norm, reading: str = "derived", n: int = 200):
    """(k0, k1) of Eq. (26) for sampled ||d|| and ||e_x||: the k1 on a grid of
    n points in [0, k1_max) whose smallest k0 gives the smallest ultimate bound."""
    best = None
    for k1 in np.linspace(0.0, c.k1_max, n + 1)[:-1]:
        k0 = max(k0_for(d_norm, ex_norm, k1), 0.0)
        b = ultimate_bound(c, k0, k1, reading)
        if best is None or b < best[0]:
            best = (b, k0, float(k1))
    return best[1], best[2]


# -- Impulse-response (L1) bounds: Eq. (17) and Eq. (27) -------------------------


def _companion(coefficients) -> np.ndarray:
    """Companion matrix of s^n + c_{n-1} s^{n-1} + ... + c_0, coefficients = (c_0, ..., c_{n-1})."""
    n = len(coefficients)
    A = np.zeros((n, n))
    A[:-1, 1:] = np.eye(n - 1)
    A[-1] = -np.asarray(coefficients, float)
    return A


def _expm(M: np.ndarray) -> np.ndarray:
    """e^M of a small square matrix: its Taylor series to order 18 after
    scaling M by 2^-s to a 1-norm <= 1/4 (the remainder is then below
    1e-28 relative), squared s times (Moler and Van Loan's scaling and
    squaring). numpy matrix products only: scipy.linalg.expm agrees to
    rounding (tests/test_theorem1.py), but each call wakes scipy's OpenBLAS
    worker threads, which then spin for tens of milliseconds of CPU on a
    loaded machine (docs/performance.md, 2026-12-15): a run's Theorem-1
    check made four such calls, more CPU than its own arithmetic."""
    M = np.asarray(M, float)
    norm = float(np.abs(M).sum(axis=0).max()) if M.size else 0.0
    squarings = max(0, math.ceil(math.log2(norm / 0.25))) if norm > 0.25 else 0
    X = M / 2.0**squarings
    term = E = np.eye(len(M))
    for k in range(1, 19):
        term = term @ X / k
        E = E + term
    for _ in range(squarings):
        E = E @ E
    return E


def _orbit(step: np.ndarray, x0: np.ndarray, n: int) -> np.ndarray:
    """The n columns x0, step x0, step^2 x0, ..., step^(n-1) x0, by doubling:
    the first m columns times step^m give the next m, so about log2(n)
    matrix products on blocks instead of n products of a matrix and a
    vector in a Python loop (each column is reached through about log2(k)
    products, not k, so its rounding error grows no faster)."""
    X = np.empty((len(x0), n))
    X[:, 0] = x0
    power, m = step, 1
    while m < n:
        k = min(m, n - m)
        X[:, m : m + k] = power @ X[:, :k]
        m += k
        if m < n:
            power = power @ power
    return X


def impulse_l1_norm(coefficients, *, horizon: float | None = None, n: int = 20001) -> float:
    """int_0^inf |h(t)| dt of the impulse response h of 1 / (s^n + c_{n-1}
    s^{n-1} + ... + c_0) (Hurwitz; in s^n / unit, e.g. s^3 for Eq. 17): the
    peak-to-peak gain from a disturbance to the error. Trapezoid on n points
    up to ``horizon`` (default 40 / the slowest decay rate); h at the points
    from the companion system's state, one matrix exponential of the grid's
    step (:func:`_expm`) propagated by :func:`_orbit`."""
    A = _companion(coefficients)
    slow = -np.max(np.linalg.eigvals(A).real)
    if slow <= 0:
        raise ValueError(f"impulse_l1_norm: s^n + ... with coefficients {coefficients} is not Hurwitz")
    T = 40.0 / slow if horizon is None else horizon
    t = np.linspace(0.0, T, n)
    x = np.zeros(len(A))
    x[-1] = 1.0
    h = _orbit(_expm(A * (t[1] - t[0])), x, n)[0]
    return float(np.trapezoid(np.abs(h), t))


def free_response_sup(A: np.ndarray, C: np.ndarray, x0, t) -> np.ndarray:
    """sup_{s >= t_i} ||C e^{A s} x0|| for the times t (increasing), by
    sampling at t and on a uniform grid of 4000 points from t[0] to
    t[-1] + 20 / the slowest decay rate (propagated from x(t[0]) = e^{A t[0]}
    x0 by one matrix exponential of the grid's step, :func:`_orbit`; at the
    other t_i by e^{A (t_i - t[0])}; :func:`_expm`)."""
    slow = -np.max(np.linalg.eigvals(A).real)
    t = np.asarray(t, float)
    grid = np.linspace(t[0], t[-1] + 20.0 / slow, 4000)
    start = _expm(A * t[0]) @ np.asarray(x0, float)
    X = _orbit(_expm(A * (grid[1] - grid[0])), start, len(grid))
    at_t = np.array([start, *(_expm(A * (s - t[0])) @ start for s in t[1:])]).T
    times = np.concatenate([grid, t])
    y = np.linalg.norm(C @ np.hstack([X, at_t]), axis=0)
    order = np.argsort(times, kind="stable")
    suffix = np.maximum.accumulate(y[order][::-1])[::-1]
    return suffix[np.searchsorted(times[order], t)]


def d_phi(a1, roll_e_lie_rate, roll_e_lie_accel, roll_e_rate, roll_e_accel):
    """d_phi of Eq. (27), READING: (L^2 phi_e - phi_e'') + a1 (L phi_e - phi_e')
    (rad/s^2), with L phi_e, L^2 phi_e the law's directional derivatives and
    phi_e', phi_e'' the true time derivatives of phi_b^e."""
    return (roll_e_lie_accel - roll_e_accel) + a1 * (roll_e_lie_rate - roll_e_rate)


# -- The check of a run -----------------------------------------------------------

#: Above this share of max ||d_p||, the disturbance that actually drives
#: Eq. (17) is not the d_p of Eq. (19): the assumption is listed as violated.
EQ17_TOLERANCE = 0.1


def _gyro_series(result, name: str) -> np.ndarray:
    """A gyro diagnostic by name (d_0 is also an EIC diagnostic, which get() finds first)."""
    return result.series["gyro_diagnostics"][result.names["gyro_diagnostics"].index(name)]


def run_errors(result) -> dict:
    """From a tracking run: t (s), e_x (6, N) of the true state (m, m/s,
    m/s^2), ||d_p|| of Eq. (19) (or Eq. 20 under C-bar) from the law's logged
    d_0 (d-bar_0) and the true speed, and the disturbance that drives
    Eq. (17) on the true trajectory, d = e''' + b2 e'' + b1 e' + b0 e
    (m/s^3, e''' by differencing the logged e''), and its norm."""
    cfg = result.config
    g = cfg.gains
    t = result.t
    e = tracking_errors(external_state(cfg.params, result.series["state"]), result.series["reference"])
    e3 = np.gradient(e[2], t, axis=-1) if len(t) > 1 else np.zeros_like(e[2])
    d_eff = e3 + g.b2 * e[2] + g.b1 * e[1] + g.b0 * e[0]
    gyro = "gyro_diagnostics" in result.series and cfg.controller == "Cbar"
    d0 = _gyro_series(result, "d_bar_0") if gyro else result.get("d_0")
    d_p = np.abs(result.get("speed") * d0)  # ||R_psi [0, d_0]|| = v |d_0|
    return {
        "t": t,
        "e_x": e.reshape(6, -1),
        "e_x_norm": np.sqrt(np.sum(e.reshape(6, -1) ** 2, axis=0)),
        "e_p_norm": np.hypot(e[0, 0], e[0, 1]),
        "d_p_norm": d_p,
        "d_eff": d_eff,
        "d_eff_norm": np.hypot(d_eff[0], d_eff[1]),
        "d_diff_norm": np.abs(np.hypot(d_eff[0], d_eff[1]) - d_p),
    }


def _bound_of(c, err, d_norm, mask, reading):
    k0, k1 = fit_k(c, d_norm[mask], err["e_x_norm"][mask], reading)
    e0 = err["e_x_norm"][mask][0]
    return float(error_bound(c, 0.0, e0, k0, k1, reading)), k0, k1


def check_run(result, cause: str = "duration reached") -> dict:
    """Theorem 1 held against a run (the metrics ``theorem1_*`` of
    ``bikebot simulate --json``). Eq. (17) is time-invariant in e_x, so the
    theorem holds from any start: it is applied from the end of the
    transient t0, with e_x(t0) as the initial error and k0, k1 fitted
    (:func:`fit_k`) to the samples t >= t0. Its bound decreases with time,
    so e_p^b at t0 bounds ||e_p|| on the whole rest of the run:

    - theorem1_bound_m: that bound, derived reading, for the d_p of
      Eq. (19) (Eq. 20 under C-bar);
    - theorem1_holds: max ||e_p|| over t >= t0 (true state) <= the bound;
    - theorem1_ultimate_bound_m: its ultimate part, lambda_r k0 / v;
    - theorem1_bound_paper_m: the bound with (B3) as printed;
    - theorem1_bound_effective_m: the derived bound with k0, k1 fitted to the
      disturbance that actually drives Eq. (17) (it must hold on every run:
      it is the theorem applied to the run's own residual);
    - theorem1_l1_bound_m: free response from e_x(t0) + ||h||_1 sup ||d|| of
      that disturbance (k1 = 0, no Lyapunov function);
    - theorem1_roll_bound_deg: the same L1 bound for Eq. (27)'s roll error;
    - theorem1_assumptions: the assumptions the run violates, one string each.
    """
    cfg = result.config
    c = constants(cfg.gains)
    out = {"theorem1_lambda_1_s": c.lambda_1, "theorem1_lambda_2_s": c.lambda_2, "theorem1_k1_max": c.k1_max}
    t = result.t
    t0 = cfg.transient
    mask = t >= t0
    if mask.sum() < 3:
        return {**out, "theorem1_bound_m": None, "theorem1_holds": None,
                "theorem1_assumptions": ["no samples after the transient"]}  # fmt: skip
    err = run_errors(result)
    sup = float(err["e_p_norm"][mask].max())
    bound, k0, k1 = _bound_of(c, err, err["d_p_norm"], mask, "derived")
    paper, _, _ = _bound_of(c, err, err["d_p_norm"], mask, "paper")
    effective, k0e, k1e = _bound_of(c, err, err["d_eff_norm"], mask, "derived")
    A, _ = error_system(cfg.gains)
    Cp = np.hstack([np.eye(2), np.zeros((2, 4))])
    i0 = int(np.argmax(mask))
    free = float(free_response_sup(A, Cp, err["e_x"][:, i0], [0.0])[0])
    g = cfg.gains
    h1 = impulse_l1_norm((g.b0, g.b1, g.b2))
    l1 = free + h1 * float(err["d_eff_norm"][mask].max())
    # Eq. (27): roll error and d_phi from the logged BEM and its directional derivatives
    roll_e = result.get("roll_e")
    rate = np.gradient(roll_e, t)
    dphi = d_phi(g.a1, result.get("roll_e_rate"), result.get("roll_e_accel"), rate, np.gradient(rate, t))
    e_roll = result.get("roll") - roll_e
    Ar = _companion((g.a0, g.a1))
    x0r = np.array([e_roll[i0], np.gradient(e_roll, t)[i0]])
    roll_free = float(free_response_sup(Ar, np.array([[1.0, 0.0]]), x0r, [0.0])[0])
    roll_bound = roll_free + impulse_l1_norm((g.a0, g.a1)) * float(np.abs(dphi[mask]).max())
    roll_sup = float(np.abs(e_roll[mask]).max())
    out.update(
        {
            "theorem1_bound_m": bound,
            "theorem1_holds": bool(sup <= bound),
            "theorem1_measured_sup_m": sup,
            "theorem1_ultimate_bound_m": float(ultimate_bound(c, k0, k1)),
            "theorem1_k0_m_s3": k0,
            "theorem1_k1_per_s3": k1,
            "theorem1_decay_rate_per_s": float(decay_rate(c, k1)),
            "theorem1_bound_paper_m": paper,
            "theorem1_bound_effective_m": effective,
            "theorem1_effective_holds": bool(sup <= effective),
            "theorem1_k0_effective_m_s3": k0e,
            "theorem1_k1_effective_per_s3": k1e,
            "theorem1_l1_bound_m": l1,
            "theorem1_l1_holds": bool(sup <= l1),
            "theorem1_d_phi_max_rad_s2": float(np.abs(dphi[mask]).max()),
            "theorem1_roll_bound_deg": math.degrees(roll_bound),
            "theorem1_roll_error_sup_deg": math.degrees(roll_sup),
            "theorem1_roll_holds": bool(roll_sup <= roll_bound),
            "theorem1_assumptions": violated_assumptions(result, err, cause, mask),
        }
    )
    return out


def violated_assumptions(result, err: dict, cause: str = "duration reached", mask=None) -> list[str]:
    """The assumptions of Theorem 1 (and of Lemma 1, which its comparison
    rests on) that the run violates over the samples ``mask`` (default all),
    each named with what was measured; ``cause`` is how the run ended."""
    cfg = result.config
    m = np.ones(len(result.t), bool) if mask is None else np.asarray(mask)
    err = {k: (v[..., m] if isinstance(v, np.ndarray) else v) for k, v in err.items()}
    out = []
    if cause != "duration reached":
        out.append(f"the run goes on for all t >= 0: it ended early ({cause})")
    if cfg.sensors != "ideal":
        out.append("e_x known exactly (full-state feedback): the law sees paper-like sensors")
    dp_max = float(err["d_p_norm"].max())
    diff = float(err["d_diff_norm"].max())
    if diff > EQ17_TOLERANCE * max(dp_max, 1e-12):
        # with no d_p logged (max ||d_p|| at the floor) a ratio to it means nothing
        ratio = f"{diff / dp_max:.2f} x max ||d_p||" if dp_max > 1e-12 else "while max ||d_p||"
        out.append(
            f"Eq. (17) driven by d_p of Eq. (19) alone: max | ||d|| - ||d_p|| | = {diff:.3g} m/s^3, "
            f"{ratio} = {dp_max:.3g} m/s^3"
        )
    sat = result.get("saturated")[m]
    if np.any(sat > 0.5):
        out.append(
            f"u_psi realised (Eq. 2): the steering command was limited on {100 * np.mean(sat > 0.5):.1f} % "
            "of samples"
        )
    if cfg.controller == "Cbar" and "gyro_diagnostics" in result.series:
        d0, db = _gyro_series(result, "d_0")[m], _gyro_series(result, "d_bar_0")[m]
        worse = np.abs(db) > np.abs(d0) + 1e-9
        if worse.any():
            out.append(
                f"Lemma 1 (|d-bar_0| <= |d_0|): fails on {100 * np.mean(worse):.1f} % of samples "
                "(gamma_w^max holds the pivot back)"
            )
    return out


# -- Lemma 1 is pointwise: the linearization of C-bar (eps_d = 0) against C --------

_E_P = (0, 1)  # e_x, e_y in ERROR_STATE_NAMES
_PIVOT = 8


def linear_disturbance_gains(params=None, gains=None, *, speed: float, frequencies=None) -> dict:
    """The straight-line loops of C and of C-bar with eps_d = 0 at ``speed``
    (m/s), linearized (:func:`bikebot_drake.analysis.linearization.linearize_line`),
    compared by their eigenvalues and by the gain from an additive actuation
    disturbance (jerk, m/s^3; steering rate, rad/s) to e_p (m): its steady
    state and its peak over ``frequencies`` (rad/s; the H-infinity norm on
    that grid). The pivot angle, neutral in both loops and absent from every
    other state's equation at first order, is dropped (the linear C-bar pivot
    integrates a constant disturbance without bound; the real one stops at
    phi_w^max). Also the gain from the state to d_0 and d-bar_0 (1/s^2 per
    unit of state), which shows Lemma 1's d-bar_0 vanishing to first order."""
    from bikebot_drake.analysis.linearization import linearize_line
    from bikebot_drake.params import BikebotParams

    p = BikebotParams() if params is None else params
    g = EicGains() if gains is None else gains
    w = np.logspace(-3, 3, 1201) if frequencies is None else np.asarray(frequencies, float)
    loops = {
        "C": linearize_line(p, g, speed=speed, controller="C"),
        "Cbar": linearize_line(p.replace(eps_d=0.0), g, speed=speed, controller="Cbar"),
    }
    keep = [i for i in range(9) if i != _PIVOT]
    out = {"speed_mps": speed, "frequencies_rad_s": w.tolist(), "loops": {}}
    for name, lin in loops.items():
        if np.abs(lin.A[keep, _PIVOT]).max() > 1e-9:
            raise RuntimeError(f"{name}: the pivot angle enters the linearized loop; it cannot be dropped")
        A, B = lin.A[np.ix_(keep, keep)], lin.B[keep]
        rec = {"eigenvalues": [[float(e.real), float(e.imag)] for e in np.sort_complex(lin.eigenvalues)]}
        for col, dist in ((0, "jerk"), (1, "steer_rate")):
            dc = -np.linalg.solve(A, B[:, col])[list(_E_P)]
            eye = np.eye(len(A))
            mag = np.array(
                [np.linalg.norm(np.linalg.solve(1j * x * eye - A, B[:, col])[list(_E_P)]) for x in w]
            )
            rec[dist] = {
                "steady_state_m": float(np.linalg.norm(dc)),
                "peak_m": float(mag.max()),
                "peak_frequency_rad_s": float(w[int(np.argmax(mag))]),
                "magnitude_m": mag.tolist(),
            }
        out["loops"][name] = rec
    return out


__all__ = [
    "READINGS",
    "Theorem1Constants",
    "check_run",
    "constants",
    "d_phi",
    "decay_rate",
    "error_bound",
    "error_system",
    "fit_k",
    "free_response_sup",
    "impulse_l1_norm",
    "k0_for",
    "linear_disturbance_gains",
    "lyapunov_matrix",
    "run_errors",
    "tracking_error_matrix",
    "ultimate_bound",
    "violated_assumptions",
]

"""Theorem 1's bound functions (analysis/theorem1.py) against independent
computations, and the check of a simulated run."""

import math

import numpy as np
import pytest
from scipy.integrate import quad, simpson, solve_ivp
from scipy.linalg import expm

from bikebot_drake.analysis import theorem1 as th
from bikebot_drake.controllers import EicGains

GAINS = [EicGains(), EicGains(b0=1.0, b1=3.0, b2=3.0), EicGains(b0=6.0, b1=11.0, b2=6.0)]


@pytest.mark.parametrize("gains", GAINS)
def test_lyapunov_matrix_against_the_kronecker_solve_and_the_integral(gains):
    A, _ = th.error_system(gains)
    P = th.lyapunov_matrix(gains)
    n = len(A)
    # vec(A^T P + P A) = (I (x) A^T + A^T (x) I) vec(P) = -vec(I)
    M = np.kron(np.eye(n), A.T) + np.kron(A.T, np.eye(n))
    P_vec = np.linalg.solve(M, -np.eye(n).ravel(order="F")).reshape((n, n), order="F")
    np.testing.assert_allclose(P, P_vec, rtol=1e-9, atol=1e-12)
    # P = int_0^inf e^{A^T t} e^{A t} dt, by Simpson on a fine grid
    slow = -np.max(np.linalg.eigvals(A).real)
    t = np.linspace(0, 60 / slow, 20001)
    step = expm(A * (t[1] - t[0]))
    E, vals = np.eye(n), []
    for _ in t:
        vals.append(E.T @ E)
        E = step @ E
    np.testing.assert_allclose(P, simpson(np.array(vals), x=t, axis=0), rtol=2e-5, atol=1e-9)
    # the Kronecker structure of Appendix B: P = P_0 (x) I_2
    P0 = P[::2, ::2]
    np.testing.assert_allclose(P, np.kron(P0, np.eye(2)), atol=1e-12)
    c = th.constants(gains)
    assert 0 < c.lambda_1 <= c.lambda_2 and c.k1_max == pytest.approx(c.lambda_1 / (2 * c.lambda_2**2))


def test_b1_inequality_holds_at_random_states():
    """V' = -|e|^2 + 2 e^T P B d <= -(1/l2 - 2 k1 l2/l1) V + 2 l2 k0 sqrt(V/l1) (B1)
    for every d with ||d|| <= k0 + k1 ||e_x||."""
    g = EicGains()
    A, B = th.error_system(g)
    P = th.lyapunov_matrix(g)
    c = th.constants(g)
    rng = np.random.default_rng(1)
    for _ in range(2000):
        e = rng.standard_normal(6) * rng.uniform(0.01, 10)
        k0, k1 = rng.uniform(0, 5), rng.uniform(0, c.k1_max)
        d = rng.standard_normal(2)
        d *= rng.uniform(0, 1) * (k0 + k1 * np.linalg.norm(e)) / np.linalg.norm(d)
        V = e @ P @ e
        Vdot = e @ (A.T @ P + P @ A) @ e + 2 * e @ P @ B @ d
        rhs = -(1 / c.lambda_2 - 2 * k1 * c.lambda_2 / c.lambda_1) * V + 2 * c.lambda_2 * k0 * math.sqrt(
            V / c.lambda_1
        )
        assert Vdot <= rhs + 1e-9 * (1 + abs(rhs))


@pytest.mark.parametrize("reading", th.READINGS)
def test_error_bound_holds_on_a_simulated_perturbed_system(reading):
    """Integrate e_x' = A e_x + B d with a d that saturates Eq. (26)
    (||d|| = k0 + k1 ||e_x||, turning); ||e_x(t)|| stays below e_p^b(t)."""
    g = EicGains()
    A, B = th.error_system(g)
    c = th.constants(g)
    k0, k1 = 0.5, 0.5 * c.k1_max
    e0 = np.array([0.3, -0.2, 0.1, 0.0, 0.05, 0.02])

    def f(t, e):
        direction = np.array([math.cos(1.3 * t), math.sin(0.7 * t + 1)])
        return A @ e + B @ (direction / np.linalg.norm(direction) * (k0 + k1 * np.linalg.norm(e)))

    t = np.linspace(0, 80, 801)
    sol = solve_ivp(f, (0, 80), e0, t_eval=t, rtol=1e-9, atol=1e-12)
    norm = np.linalg.norm(sol.y, axis=0)
    bound = th.error_bound(c, t, np.linalg.norm(e0), k0, k1, reading)
    assert np.all(norm <= bound)
    assert th.ultimate_bound(c, k0, k1, "paper") > th.ultimate_bound(c, k0, k1, "derived")
    with pytest.raises(ValueError, match="reading"):
        th.ultimate_bound(c, k0, k1, "printed")


def test_fit_k_covers_every_sample_and_beats_a_brute_force_grid():
    c = th.constants(EicGains())
    rng = np.random.default_rng(3)
    ex = rng.uniform(0, 3, 500)
    d = 0.2 + 1e-4 * ex + rng.uniform(0, 0.1, 500)
    k0, k1 = th.fit_k(c, d, ex)
    assert 0 <= k1 < c.k1_max and np.all(d <= k0 + k1 * ex + 1e-12)
    best = min(th.ultimate_bound(c, th.k0_for(d, ex, k), k) for k in np.linspace(0, c.k1_max, 57)[:-1])
    assert th.ultimate_bound(c, k0, k1) <= best * (1 + 1e-3)


def test_impulse_l1_norm_against_closed_forms():
    # (s + 1)^3: h = t^2 e^-t / 2 >= 0, so ||h||_1 = H(0) = 1
    assert th.impulse_l1_norm((1.0, 3.0, 3.0)) == pytest.approx(1.0, rel=1e-4)
    # (s + 2)(s + 5): h >= 0, ||h||_1 = 1 / 10
    assert th.impulse_l1_norm((10.0, 7.0)) == pytest.approx(0.1, rel=1e-4)
    # underdamped: h = e^{-z w t} sin(w_d t) / w_d changes sign; integrate |h| with quad
    a0, a1 = 180.0, 5.0
    zw, wd = a1 / 2, math.sqrt(a0 - a1**2 / 4)
    zeros = [k * math.pi / wd for k in range(0, 60)]
    ref = sum(quad(lambda s: abs(math.exp(-zw * s) * math.sin(wd * s) / wd), lo, hi)[0]
              for lo, hi in zip(zeros[:-1], zeros[1:], strict=True))  # fmt: skip
    assert th.impulse_l1_norm((a0, a1)) == pytest.approx(ref, rel=1e-4)
    assert ref > 1 / a0
    with pytest.raises(ValueError, match="Hurwitz"):
        th.impulse_l1_norm((1.0, -1.0))


def test_eq27_reading_by_integrating_the_roll_law():
    """phi'' = v_int = L^2 phi_e - a1 (phi' - L phi_e) - a0 (phi - phi_e) with
    arbitrary phi_e(t) and inexact L phi_e, L^2 phi_e: then e = phi - phi_e
    obeys e'' + a1 e' + a0 e = d_phi of the reading."""
    a0, a1 = 180.0, 25.0
    pe = lambda t: 0.1 * math.sin(0.8 * t)  # noqa: E731
    pe1 = lambda t: 0.08 * math.cos(0.8 * t)  # noqa: E731
    pe2 = lambda t: -0.064 * math.sin(0.8 * t)  # noqa: E731
    L1 = lambda t: pe1(t) + 0.02 * math.sin(3 * t)  # noqa: E731
    L2 = lambda t: pe2(t) + 0.05 * math.cos(2 * t)  # noqa: E731

    def f(t, x):
        phi, rate = x
        return [rate, L2(t) - a1 * (rate - L1(t)) - a0 * (phi - pe(t))]

    t = np.linspace(0, 5, 501)
    sol = solve_ivp(f, (0, 5), [0.05, 0.0], t_eval=t, rtol=1e-11, atol=1e-13, method="DOP853")
    e = sol.y[0] - np.array([pe(s) for s in t])
    e1 = sol.y[1] - np.array([pe1(s) for s in t])
    e2 = np.array([f(s, x)[1] - pe2(s) for s, x in zip(t, sol.y.T, strict=True)])
    dp = th.d_phi(a1, np.array([L1(s) for s in t]), np.array([L2(s) for s in t]),
                  np.array([pe1(s) for s in t]), np.array([pe2(s) for s in t]))  # fmt: skip
    np.testing.assert_allclose(e2 + a1 * e1 + a0 * e, dp, atol=1e-9)


def test_expm_by_scaling_and_squaring_agrees_with_scipy():
    """_expm against scipy.linalg.expm (Pade) on the checks' own matrices
    (the error systems of Eqs. 17 and 27 at the default and random gains)
    and random matrices, over steps from 1e-5 s to 40 s (0 to 14 squarings),
    and e^0 = I exactly."""
    rng = np.random.default_rng(11)
    mats = [th.error_system(EicGains())[0], th._companion((EicGains().a0, EicGains().a1))]
    mats += [th._companion(rng.uniform(0.5, 50.0, size=n)) for n in (2, 3, 4)]
    mats += [rng.normal(size=(n, n)) for n in (1, 3, 6)]
    for M in mats:
        for h in (1e-5, 3e-3, 0.1, 1.0, 7.3, 40.0):
            ref = expm(M * h)
            scale = max(1.0, float(np.abs(ref).max()))
            np.testing.assert_allclose(th._expm(M * h), ref, rtol=1e-11, atol=1e-12 * scale)
    assert np.array_equal(th._expm(np.zeros((3, 3))), np.eye(3))


def test_orbit_by_doubling_equals_repeated_products():
    """_orbit's columns against step^k x0 by k products in a loop (the
    computation it replaced), for lengths that are and are not powers of 2."""
    rng = np.random.default_rng(3)
    step = expm(th._companion((6.0, 11.0, 6.0)) * 0.05)
    x0 = rng.normal(size=3)
    for n in (1, 2, 3, 8, 13):
        X = th._orbit(step, x0, n)
        x, loop = x0.copy(), []
        for _ in range(n):
            loop.append(x)
            x = step @ x
        assert X.shape == (3, n)
        np.testing.assert_allclose(X, np.array(loop).T, rtol=1e-13, atol=1e-15)


def test_free_response_sup_at_later_times_than_the_grid_start():
    """free_response_sup at times off its grid (t_i > t[0]) for the roll
    error's system (Eq. 27, underdamped) against its free response from the
    eigendecomposition (x(s) = V e^{Lambda s} V^-1 x0), sampled densely: the
    sup over s >= t_i of the same function, so the two agree to the
    sampling's resolution and neither is below the response at t_i."""
    g = EicGains()
    A = th._companion((g.a0, g.a1))
    C = np.array([[1.0, 0.0]])
    x0 = np.array([0.05, -0.3])
    t = np.array([0.1, 0.37, 1.5])
    lam, V = np.linalg.eig(A)
    coef = np.linalg.solve(V, x0)
    s = np.linspace(0.1, 0.1 + 20.0 / -lam.real.max(), 200001)
    direct = np.abs((C @ V) @ (coef[:, None] * np.exp(lam[:, None] * s)))[0]
    ref = np.array([direct[s >= ti].max() for ti in t])
    sup = th.free_response_sup(A, C, x0, t)
    np.testing.assert_allclose(sup, ref, rtol=2e-3)
    at_t = np.abs((C @ V) @ (coef[:, None] * np.exp(lam[:, None] * t)))[0]
    assert np.all(sup >= at_t * (1 - 1e-12))


def test_free_response_sup_is_a_decreasing_envelope():
    g = EicGains()
    A, _ = th.error_system(g)
    C = np.hstack([np.eye(2), np.zeros((2, 4))])
    x0 = np.array([0.3, 0.0, 0.0, 0.1, 0.0, 0.0])
    t = np.linspace(0, 20, 201)
    sup = th.free_response_sup(A, C, x0, t)
    direct = np.array([np.linalg.norm(C @ expm(A * s) @ x0) for s in t])
    assert np.all(np.diff(sup) <= 1e-12) and np.all(sup >= direct - 1e-12)
    assert sup[0] == pytest.approx(max(direct.max(), sup[0]))


def test_linearized_cbar_with_no_dead_band_has_the_designed_poles_yet_a_larger_steering_gain():
    """Lemma 1 at its strongest: with eps_d = 0 C-bar's d-bar_0 vanishes to first
    order, so its tracking poles are the designed cubic's (twice) and its roll
    poles the designed quadratic's; C's d_p, which depends on the state, moves
    them. The jerk channel's steady state is 1/b0 under both."""
    g = EicGains()
    rec = th.linear_disturbance_gains(gains=g, speed=2.1, frequencies=np.logspace(-2, 2, 200))
    eig = lambda name: np.array([complex(*e) for e in rec["loops"][name]["eigenvalues"]])  # noqa: E731
    designed = np.concatenate([g.tracking_poles(), g.tracking_poles(), g.roll_poles(), [0.0]])
    cbar = eig("Cbar")
    for s in designed:
        assert np.min(np.abs(cbar - s)) < 1e-5
    assert np.min(np.abs(eig("C")[:, None] - g.roll_poles()[None, :])) > 1.0
    for name in ("C", "Cbar"):
        assert rec["loops"][name]["jerk"]["steady_state_m"] == pytest.approx(1 / g.b0, rel=1e-6)
    assert (
        rec["loops"]["Cbar"]["steer_rate"]["steady_state_m"]
        > rec["loops"]["C"]["steer_rate"]["steady_state_m"]
    )


# -- Theorem 1 against simulated runs -------------------------------------------


@pytest.fixture(scope="module")
def circle_runs():
    from bikebot_drake.loop.run import run
    from bikebot_drake.simulation import SimulationConfig

    base = SimulationConfig(scenario="circle", radius=4.0, speed=2.1, duration=12.0, transient=4.0)
    return {
        s: run(config=base.replace(sensors=s, controller=c)) for s, c in (("ideal", "C"), ("paper", "Cbar"))
    }


def test_the_bound_on_the_runs_own_residual_holds_on_simulated_runs(circle_runs):
    """Applied to the disturbance that actually drives Eq. (17), Theorem 1 is
    a theorem: its bound and the L1 bound must hold (up to sampling)."""
    for r in circle_runs.values():
        m = r.metrics
        assert m["completed"]
        assert m["theorem1_effective_holds"] and m["theorem1_l1_holds"]
        assert m["theorem1_measured_sup_m"] == pytest.approx(r.metrics["position_error_max_m"], rel=1e-9)
        # the orders of the readings: L1 <= derived <= printed (B3)
        assert m["theorem1_l1_bound_m"] <= m["theorem1_bound_effective_m"]
        assert m["theorem1_bound_m"] < m["theorem1_bound_paper_m"]
        assert 0 <= m["theorem1_k1_per_s3"] < m["theorem1_k1_max"]


def test_theorem1_names_the_assumptions_a_run_violates(circle_runs):
    ideal = circle_runs["ideal"].metrics["theorem1_assumptions"]
    paper = circle_runs["paper"].metrics["theorem1_assumptions"]
    assert not any("full-state feedback" in a for a in ideal)
    assert any("full-state feedback" in a for a in paper)
    # with ideal sensors d_p of Eq. (19) is the disturbance of Eq. (17), to the tolerance
    err = th.run_errors(circle_runs["ideal"])
    mask = circle_runs["ideal"].t >= 4.0
    listed = any(a.startswith("Eq. (17)") for a in ideal)
    ratio = err["d_diff_norm"][mask].max() / err["d_p_norm"][mask].max()
    assert listed == (ratio > th.EQ17_TOLERANCE)


def test_gyro_scenarios_report_no_bound():
    from bikebot_drake.loop.run import run
    from bikebot_drake.params import BikebotParams
    from bikebot_drake.simulation import SimulationConfig

    p = BikebotParams().replace(omega_s=314.16)
    m = run(config=SimulationConfig(scenario="stationary", duration=0.5, transient=0.1, params=p)).metrics
    assert m["theorem1_bound_m"] is None and m["theorem1_holds"] is None
    assert m["theorem1_assumptions"] and "tracking scenario" in m["theorem1_assumptions"][0]

"""Gyrobalancer laws: pivot bounds of Eq. (21), Lemma 1 for Eqs. (22)-(23),
the orbital law of Eq. (31) against Appendix C, and orbit feasibility."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from bikebot_drake.controllers.gyro_laws import (
    OrbitGains,
    gyro_enhanced_tracking,
    max_orbit_amplitude,
    momentum_for_orbit,
    orbit_constants,
    orbit_design_problems,
    orbit_frequency,
    orbit_inertia,
    orbit_kappas,
    orbit_rates,
    orbit_requirements,
    orbital_energy,
    orbital_law,
    orbital_lyapunov,
    pivot_rate_bounds,
    simplified_roll_dynamics,
)
from bikebot_drake.params import BikebotParams
from bikebot_drake.plant import equations as eq

P = BikebotParams()
G = OrbitGains()
GP = OrbitGains(inertia="paper")  # Eq. (31) exactly as the paper derives it on Eq. (29)


def test_pivot_rate_bounds():
    phi1 = P.phi_w_max - P.u_w_max**2 / (2 * P.gamma_w_max)
    w = np.linspace(-P.phi_w_max, P.phi_w_max, 2001)
    lo, hi = pivot_rate_bounds(P, w)
    np.testing.assert_allclose(lo, -hi[::-1])  # f_wc^- = -f_wc^+(-phi_w)
    assert np.all(hi[w <= phi1] == P.u_w_max)
    far = w > phi1
    np.testing.assert_allclose(hi[far], np.sqrt(2 * P.gamma_w_max * (P.phi_w_max - w[far])))
    assert hi[-1] == 0.0 and pivot_rate_bounds(P, 2.0)[1] == 0.0
    # braking from the bound at gamma_w^max stops exactly at the stop
    for w0 in (phi1, 0.5 * (phi1 + P.phi_w_max)):
        u = pivot_rate_bounds(P, w0)[1]
        assert w0 + u**2 / (2 * P.gamma_w_max) == pytest.approx(P.phi_w_max)


def _random_states(n, seed):
    rng = np.random.default_rng(seed)
    x = np.zeros((9, n))
    x[3] = rng.uniform(0.5, 3, n)
    x[5] = rng.uniform(-0.4, 0.4, n)
    x[6] = rng.uniform(-0.4, 0.4, n)
    x[7] = rng.uniform(-1, 1, n)
    x[8] = rng.uniform(-1.5, 1.5, n)
    return x, rng.uniform(-20, 20, n), rng.uniform(-20, 20, n)


def test_lemma_1_and_the_pivot_bounds_hold_for_every_sample():
    x, u_int, u_ext = _random_states(5000, 1)
    u_w0, u_bar, d0, d0_bar = gyro_enhanced_tracking(P, x, u_int, u_ext)
    assert np.all(np.abs(d0_bar) <= np.abs(d0) + 1e-12)  # Lemma 1
    active = np.abs(d0) > P.eps_d
    assert np.all(u_w0[~active] == 0) and np.any(u_w0[active] != 0)
    # |d-bar_0| >= eps_d where the gyro acts: it never over-corrects
    assert np.all(np.abs(d0_bar[active]) >= P.eps_d - 1e-9)
    assert np.all(np.sign(d0_bar[active]) == np.sign(d0[active]))
    lo, hi = pivot_rate_bounds(P, x[8])
    assert np.all((lo - 1e-12 <= u_w0) & (u_w0 <= hi + 1e-12))
    # Eq. (16): the balancing torque is unchanged: g_psi u_psi^int = g_psi u-bar + g_w u_w^0
    w = eq.yaw_rate(P, x[3], x[5], x[6])
    g_w, g_psi = eq.gyro_gain(P, x[6], x[7], w, x[8]), eq.yaw_accel_gain(P, x[6])
    np.testing.assert_allclose(g_psi * u_int, g_psi * u_bar + g_w * u_w0, rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize("g", [GP, G], ids=["paper", "plant"])
def test_orbital_energy_is_constant_on_the_orbit(g):
    # On O_b, xi_2' = -(b m_b h_b / J) sin xi_1 (Eq. 30 when J = m_b h_b^2): E, with
    # its factor b, is conserved at E_d.
    w = g.b * P.m_b * P.h_b / orbit_inertia(P, g)
    sol = solve_ivp(
        lambda t, y: [y[1], -w * math.sin(y[0])],
        (0, 10),
        [g.amplitude, 0.0],
        rtol=1e-11,
        atol=1e-13,
        dense_output=True,
    )
    t = np.linspace(0, 10, 500)
    roll, rate = sol.sol(t)
    E, E_d = orbital_energy(P, g, roll, rate)
    np.testing.assert_allclose(E, E_d, rtol=1e-7)


@pytest.mark.parametrize("inertia", ["paper", "plant"])
def test_lyapunov_derivative_is_exactly_appendix_c_on_eq_29(inertia):
    # dV1/dt = -(g + b) m_b h_b kappa_2 v_g^2 on the simplified model with the roll
    # inertia J the law is built on, by the chain rule.
    rng = np.random.default_rng(2)
    for _ in range(50):
        roll, rate, pivot = rng.uniform(-0.1, 0.1), rng.uniform(-0.2, 0.2), rng.uniform(-1.2, 1.2)
        g = OrbitGains(
            b=rng.uniform(0.3, 4),
            kappa_1=rng.uniform(0.1, 3),
            kappa_2=rng.uniform(0.1, 3),
            amplitude=rng.uniform(0, 0.05),
            inertia=inertia,
        )
        _, u_g, v_g = orbital_law(P, g, roll, rate, pivot)
        J = orbit_inertia(P, g)
        xdot = np.array([rate, simplified_roll_dynamics(P, roll, u_g, J), u_g])  # (xi_1, xi_2, xi_3)'
        h = 1e-6

        def V(xi):
            return orbital_lyapunov(P, g, xi[0], xi[1], math.asin(xi[2]))

        xi = np.array([roll, rate, math.sin(pivot)])
        grad = np.array([(V(xi + h * e) - V(xi - h * e)) / (2 * h) for e in np.eye(3)])
        expected = -(P.g + g.b) * P.m_b * P.h_b * g.kappa_2 * v_g**2
        assert grad @ xdot == pytest.approx(expected, rel=1e-5, abs=1e-9)


def _simulate_eq_29(p, g, gamma=None, T=20.0, x0=(math.radians(-1.2), 0.0, 0.0)):
    def f(t, y):
        roll, rate, xi3 = y
        _, u_g, _ = orbital_law(p, g, roll, rate, math.asin(np.clip(xi3, -1, 1)), gamma=gamma)
        return [rate, simplified_roll_dynamics(p, roll, u_g), u_g]

    t = np.linspace(0, T, 4001)
    sol = solve_ivp(f, (0, T), list(x0), t_eval=t, rtol=1e-10, atol=1e-12, method="LSODA")
    V = orbital_lyapunov(p, g, sol.y[0], sol.y[1], np.arcsin(np.clip(sol.y[2], -1, 1)))
    return sol, V


@pytest.mark.parametrize("kappa_1,kappa_2", [(0.2, 0.2), (1.0, 1.0), (1.0, 10.0), (0.05, 5.0)])
def test_v1_never_increases_with_the_reading_notes_gamma_and_does_with_the_printed_one(kappa_1, kappa_2):
    # Released at -1.2 deg (Fig. 10) with 3x Table 1's flywheel momentum, so that
    # xi_3 = sin(phi_w) stays inside [-1, 1]: with Table 1's the transient runs the
    # pivot into 90 deg, where Eq. (29) no longer describes the gyro.
    p = P.replace(omega_s=3 * P.omega_s)
    g = OrbitGains(amplitude=math.radians(0.8), kappa_1=kappa_1, kappa_2=kappa_2, inertia="paper")
    sol, V = _simulate_eq_29(p, g)
    assert sol.success and np.abs(sol.y[2]).max() < 0.9
    assert np.all(np.diff(V) <= 1e-9 * V[0])
    assert V[-1] < V[0]
    L, _ = orbit_constants(p, g)
    printed = p.g / (g.b * L * p.omega_s)  # Eq. (31) as printed, L in place of I_z
    _, Vp = _simulate_eq_29(p, g, gamma=printed)
    assert np.max(np.diff(Vp)) > 1e-4 * Vp[0]


def test_orbit_requirement_matches_the_reading_notes_estimate():
    # sin(phi_w) ~ (g + b) m_b h_b A / (I_z omega_s sqrt(b / h_b)) for small A.
    for A in (0.2, 0.5, 1.0):
        req = orbit_requirements(P, GP, math.radians(A))
        estimate = (
            (P.g + G.b) * P.m_b * P.h_b * math.radians(A) / (P.I_z * P.omega_s * math.sqrt(G.b / P.h_b))
        )
        assert req.sin_pivot_max == pytest.approx(estimate, rel=1e-3)
    assert not orbit_requirements(P, G, math.radians(2.0)).feasible  # the paper's orbit, Table 1


def test_max_amplitude_and_needed_momentum_are_tight():
    A = max_orbit_amplitude(P, G)
    assert orbit_requirements(P, G, A).feasible and not orbit_requirements(P, G, A + 1e-4).feasible
    H = momentum_for_orbit(P, G, math.radians(2.0))
    assert H > P.I_z * P.omega_s
    big = P.replace(omega_s=H / P.I_z)
    assert orbit_requirements(big, G, math.radians(2.0)).feasible
    assert not orbit_requirements(P.replace(omega_s=0.99 * H / P.I_z), G, math.radians(2.0)).feasible


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(b=0.0), r"OrbitGains\.b must be"),
        (dict(kappa_1=-1.0), r"OrbitGains\.kappa_1 must be"),
        (dict(amplitude=2.0), r"OrbitGains\.amplitude must lie in"),
    ],
)
def test_bad_orbit_gains_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        OrbitGains(**kwargs)


def test_orbital_law_needs_a_spinning_flywheel():
    with pytest.raises(ValueError, match="needs a spinning flywheel"):
        orbital_law(P.replace(omega_s=0.0), G, 0.01, 0.0, 0.0)


def test_momentum_for_the_upright_orbit_is_zero():
    assert momentum_for_orbit(P, G, 0.0) == 0.0


# ---------------------------------------------------------------------------
# Gains from time scales (orbit_kappas): the identities behind them, and the
# energy rate they promise, on Eq. (29)
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("inertia", ["paper", "plant"])
def test_pivot_error_and_energy_obey_the_design_identities_on_eq_29(inertia):
    # s = xi_3 + L xi_2: s' = -(g / b) K kappa_2 v_g, K = (g + b) m_b h_b / (I_z omega_s)
    # (the sin xi_1 terms cancel), and E' = -(g + b) m_b h_b kappa_2 xi_2 v_g, by the
    # chain rule on the simplified model with the law's inertia.
    rng = np.random.default_rng(5)
    for _ in range(50):
        p = P.replace(omega_s=P.omega_s * rng.uniform(0.5, 4))
        g = OrbitGains(
            b=rng.uniform(0.3, 4),
            amplitude=rng.uniform(0, 0.05),
            kappa_1=rng.uniform(1e-4, 1),
            kappa_2=rng.uniform(0.1, 30),
            inertia=inertia,
        )
        roll, rate, pivot = rng.uniform(-0.1, 0.1), rng.uniform(-0.2, 0.2), rng.uniform(-1.2, 1.2)
        _, u_g, v_g = orbital_law(p, g, roll, rate, pivot)
        J = orbit_inertia(p, g)
        L, _ = orbit_constants(p, g)
        rate_dot = simplified_roll_dynamics(p, roll, u_g, J)
        K = (p.g + g.b) * p.m_b * p.h_b / (p.I_z * p.omega_s)
        assert u_g + L * rate_dot == pytest.approx(-(p.g / g.b) * K * g.kappa_2 * v_g, rel=1e-9, abs=1e-12)
        h = 1e-6
        E_dot = (
            orbital_energy(p, g, roll + h * rate, rate + h * rate_dot)[0]
            - orbital_energy(p, g, roll - h * rate, rate - h * rate_dot)[0]
        ) / (2 * h)
        assert E_dot == pytest.approx(
            -(p.g + g.b) * p.m_b * p.h_b * g.kappa_2 * rate * v_g, rel=1e-5, abs=1e-10
        )


def test_orbit_kappas_give_the_requested_rates_and_respect_explicit_gains():
    p = P.replace(omega_s=2 * P.omega_s)
    g = OrbitGains(energy_rate=0.7, centering_rate=0.2)
    k1, k2 = orbit_kappas(p, g)
    # centering rate (g / b) K kappa_2 gamma kappa_1 from the printed structure of Eq. (31)
    L, gamma = orbit_constants(p, g)
    K = L * g.b * p.m_b * p.h_b / orbit_inertia(p, g)
    assert (p.g / g.b) * K * k2 * gamma * k1 == pytest.approx(0.2, rel=1e-12)
    E_d = orbital_energy(p, g, 0.0, 0.0)[1]
    assert (p.g + g.b) * p.m_b * p.h_b * k2 * E_d / orbit_inertia(p, g) == pytest.approx(0.7, rel=1e-12)
    assert orbit_kappas(p, OrbitGains(kappa_1=0.3, kappa_2=2.0)) == (0.3, 2.0)
    r = orbit_rates(p, OrbitGains(kappa_1=1.0, kappa_2=1.0))
    assert r["centering_rate"] > 100  # the "kappa = 1" law: hundreds of 1/s


@pytest.mark.parametrize("energy_rate", [0.3, 0.5])
def test_energy_error_decays_at_the_designed_rate_on_eq_29(energy_rate):
    # Released near the orbit (1.9 of 2 deg) on Eq. (29): |Delta E| falls by e at
    # about 1 / energy_rate when the rates sit well below the orbit's frequency.
    p = P.replace(omega_s=2 * P.omega_s)
    g = OrbitGains(energy_rate=energy_rate, centering_rate=0.2 * energy_rate)
    assert energy_rate < 0.5 * orbit_frequency(p, g)
    J = orbit_inertia(p, g)

    def f(t, y):
        _, u_g, _ = orbital_law(p, g, y[0], y[1], math.asin(np.clip(y[2], -1, 1)))
        return [y[1], simplified_roll_dynamics(p, y[0], u_g, J), u_g]

    T = 3 / energy_rate
    t = np.linspace(0, T, 3001)
    sol = solve_ivp(f, (0, T), [math.radians(-1.9), 0, 0], t_eval=t, rtol=1e-10, atol=1e-12)
    E, E_d = orbital_energy(p, g, sol.y[0], sol.y[1])
    dE = np.abs(E - E_d)
    t_e = t[np.argmax(dE < dE[0] * math.exp(-1))]
    assert t_e == pytest.approx(1 / energy_rate, rel=0.15)


def test_orbit_design_problems_name_what_is_wrong():
    p2 = P.replace(omega_s=2 * P.omega_s)
    assert orbit_design_problems(p2, OrbitGains(), 0.01) == []
    unit = orbit_design_problems(p2, OrbitGains(kappa_1=1.0, kappa_2=1.0), 0.01)
    assert any("centering rate" in m and "half the orbit frequency" in m for m in unit)
    assert any("too fast for a 0.01 s controller period" in m for m in unit)
    assert any("beyond what this flywheel" in m for m in orbit_design_problems(P, OrbitGains(), 0.01))


@pytest.mark.parametrize("name", ["energy_rate", "centering_rate", "kappa_2"])
def test_bad_orbit_rates_raise(name):
    with pytest.raises(ValueError, match=rf"OrbitGains\.{name} must be"):
        OrbitGains(**{name: 0.0})

"""Three laws against references computed another way, so that a mistake in
the law and the same mistake in its own helpers cannot pass together:

- solve_bem (Eq. 13) against a bracketing solve of Eq. (13) as printed,
  written out here from the paper (not through bem_residual or eq.*);
- pivot_rate_upper_bound (Eq. 21) against a simulated braking of the pivot
  at gamma_w^max: from the bound the pivot stops at the stop, from above it
  overshoots;
- steering_torque (Sec. 3.4) against the terms of the sympy Lagrangian
  (rider/derivation.py at m_h = 0) that the steering brings in.
"""

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from bikebot_drake.controllers.eic_laws import solve_bem
from bikebot_drake.controllers.gyro_laws import pivot_rate_upper_bound
from bikebot_drake.params import BikebotParams
from bikebot_drake.plant import equations as eq

P = BikebotParams()


def _eq13(p, roll, v, w, u_psi, pivot):
    """F(phi_b) of Eq. (13), N m: f of Eq. (12) at zero roll rate, the
    steering tan(phi) = psi' l cos(phi_b) / (v cos eps) of Eq. (1), and
    g_psi u_psi; g_w = -I_z cos(phi_w) (omega_s - psi' cos(phi_b) cos(phi_w) / 2)."""
    c, s = math.cos(roll), math.sin(roll)
    tan_steer = w * p.l * c / (v * math.cos(p.eps))
    g_w = -p.I_z * math.cos(pivot) * (p.omega_s - 0.5 * w * c * math.cos(pivot))
    f = (
        -p.m_b * p.h_b * c * v * w
        + p.m_b * p.h_b**2 * c * s * w**2
        + p.m_b * p.g * p.h_b * s
        + g_w * w * s
        + p.m_b * p.g * p.l_t * p.l_b * tan_steer * c / p.l
    )
    return f - p.m_b * p.h_b * p.l_b * c * u_psi


def _bracketed_root(p, v, w, u_psi, pivot):
    """The root of Eq. (13) in (-80, 80) deg nearest the first-order lean."""
    grid = np.radians(np.linspace(-80, 80, 1601))
    vals = np.array([_eq13(p, r, v, w, u_psi, pivot) for r in grid])
    roots = [
        brentq(lambda r: _eq13(p, r, v, w, u_psi, pivot), grid[i], grid[i + 1], xtol=1e-15)
        for i in np.nonzero(np.sign(vals[:-1]) != np.sign(vals[1:]))[0]
    ]
    lean = math.atan(v * w / p.g)
    return min(roots, key=lambda r: abs(r - lean))


@pytest.mark.parametrize("seed", range(6))
def test_solve_bem_equals_a_bracketing_solve_of_eq_13(seed):
    rng = np.random.default_rng(seed)
    v, w, u_psi, pivot = (
        rng.uniform(0.5, 4.0),
        rng.uniform(-1.0, 1.0),
        rng.uniform(-3, 3),
        rng.uniform(-1.2, 1.2),
    )
    expected = _bracketed_root(P, v, w, u_psi, pivot)
    assert float(solve_bem(P, v, w, u_psi, pivot)) == pytest.approx(expected, abs=1e-9)


def test_solve_bem_on_a_turn_leans_into_it():
    # 2 m/s on a 0.5 rad/s turn, no yaw acceleration: a lean of the order of
    # atan(v psi' / g) = 5.8 deg, into the turn
    phi = float(solve_bem(P, 2.0, 0.5, 0.0, 0.0))
    assert phi == pytest.approx(_bracketed_root(P, 2.0, 0.5, 0.0, 0.0), abs=1e-9)
    assert 0.5 * math.atan(1.0 / P.g) < phi < 2 * math.atan(1.0 / P.g)


def _braking_overshoot(p, pivot, rate, dt=1e-4):
    """Brake the pivot from (pivot, rate) at gamma_w^max; how far past the
    stop it comes to rest (rad, < 0: short of it). Exact per step for a
    constant deceleration (the position update uses the mean rate)."""
    while rate > 0:
        new_rate = max(rate - p.gamma_w_max * dt, 0.0)
        pivot += 0.5 * (rate + new_rate) * dt
        rate = new_rate
    return pivot - p.phi_w_max


@pytest.mark.parametrize("params", [P, P.replace(gamma_w_max=2.0, u_w_max=3.0)], ids=["table1", "weak"])
def test_pivot_rate_bound_is_the_fastest_rate_that_can_still_brake_at_the_stop(params):
    p = params
    pivots = np.linspace(p.phi_w_max - 4.0, p.phi_w_max - 1e-3, 13)
    bounds = np.array([float(pivot_rate_upper_bound(p, x)) for x in pivots])
    assert np.all(bounds <= p.u_w_max + 1e-12) and np.all(np.diff(bounds) <= 1e-12)
    for x, b in zip(pivots, bounds, strict=True):
        # from the bound the pivot stops at or before the stop
        assert _braking_overshoot(p, x, b) <= 1e-6
        if b < p.u_w_max:
            # and the bound is tight: 1 % faster overshoots the stop
            assert _braking_overshoot(p, x, 1.01 * b) > 1e-6
            assert _braking_overshoot(p, x, 0.99 * b) < -1e-6
        else:
            # far from the stop the rate limit decides, and braking from it ends short
            assert _braking_overshoot(p, x, b) < 0
    assert float(pivot_rate_upper_bound(p, p.phi_w_max)) == 0.0
    assert float(pivot_rate_upper_bound(p, p.phi_w_max + 0.1)) == 0.0


@pytest.fixture(scope="module")
def lagrangian_steering_torque():
    """tau_s from the Lagrangian: the roll torque -(C + G) of Eq. (3) for the
    riderless bike (m_h = 0), at zero roll rate and yaw acceleration, keeps
    only its terms in v psi' (centripetal) and in tan(phi) (trail), sign
    flipped (tau_s is a righting torque)."""
    sp = pytest.importorskip("sympy")
    from bikebot_drake.rider import derivation as d

    _, C, G, _ = d.split()
    torque = sp.simplify(-(C[0] + G[0]).subs({d.m_h: 0, d.qbd: 0, d.qhd: 0, d.qh: 0}))  # the yaw cancels
    vw, tan_steer = sp.symbols("vw tan_steer")
    torque = sp.expand(torque.subs(d.v, vw / d.w).subs(sp.tan(d.steer), tan_steer))
    steering_terms = sp.diff(torque, vw) * vw + sp.diff(torque, tan_steer) * tan_steer
    values = {s: getattr(P, name) for name, s in d.PARAM_SYMBOLS.items() if name != "m_h"}
    return sp.lambdify((vw, tan_steer, d.qb), -steering_terms.subs(values), "math")


@pytest.mark.parametrize(
    "speed, steer_deg, roll_deg",
    [(2.0, 10.0, 0.0), (3.5, -15.0, 8.0), (0.3, 20.0, -12.0), (1.0, 5.0, 25.0), (4.0, 30.0, -3.0)],
)
def test_steering_torque_equals_the_lagrangian_steering_terms(
    lagrangian_steering_torque, speed, steer_deg, roll_deg
):
    steer, roll = math.radians(steer_deg), math.radians(roll_deg)
    w = speed * math.tan(steer) * math.cos(P.eps) / (P.l * math.cos(roll))  # Eq. (1)
    expected = lagrangian_steering_torque(speed * w, math.tan(steer), roll)
    assert float(eq.steering_torque(P, speed, steer, roll)) == pytest.approx(expected, rel=1e-10)

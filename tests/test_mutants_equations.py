"""Checks of plant/equations.py that its mutants showed missing (issue 16).

Each reference is written out here from the paper (Eq. 12 with the readings
adopted in READING-NOTES.md), or from another parameter set, not taken from
the module: f of Eq. (12) typed in term by term; the "disturbance" input
against the same plant with its flywheel spin changed in the parameters and
the torque added by hand; the stops against their definition with outward
rates smaller than 1 rad/s.
"""

import math

import numpy as np
import pytest

from bikebot_drake.params import BikebotParams
from bikebot_drake.plant import equations as eq

P = BikebotParams()
RNG = np.random.default_rng(16)


def _f_by_hand(p, v, phi, roll, roll_rate, pivot):
    """f of Eq. (12), N m, with psi' of Eq. (1), g_w as READING-NOTES reads it
    (roll rate in its second term) and the trail term with l_t."""
    c, s = math.cos(roll), math.sin(roll)
    w = v * math.tan(phi) * math.cos(p.eps) / (p.l * c)
    g_w = (
        -p.I_z
        * math.cos(pivot)
        * (p.omega_s - 0.5 * roll_rate * math.sin(pivot) - 0.5 * w * c * math.cos(pivot))
    )
    return (
        -p.m_b * p.h_b * c * v * w
        + p.m_b * p.h_b**2 * c * s * w**2
        + p.m_b * p.g * p.h_b * s
        + g_w * w * s
        + p.m_b * p.g * p.l_t * p.l_b * math.tan(phi) * c / p.l
    )


def _roll_inertia_by_hand(p, pivot):
    return p.m_b * p.h_b**2 + p.J_b + 0.5 * p.I_z * (1 + math.sin(pivot) ** 2)


@pytest.mark.parametrize("roll", [0.0, 0.3, -0.2])
def test_roll_drift_is_f_of_eq_12_typed_in(roll):
    """Also at roll = 0, where a pivot rate of 0 / roll would be NaN; the gyro
    term g_w psi' sin(phi_b) has its sign only off upright, at roll != 0."""
    for v, phi, roll_rate, pivot in ((2.0, 0.3, 0.4, 0.5), (1.2, -0.25, -0.7, -0.9)):
        got = eq.roll_drift(P, v, phi, roll, roll_rate, pivot)
        assert got == pytest.approx(_f_by_hand(P, v, phi, roll, roll_rate, pivot), rel=1e-12, abs=1e-12)


def test_roll_drift_gyro_term_has_the_sign_of_g_w_psi_dot_sin_roll():
    """The flywheel's part of f alone: f minus f without a flywheel."""
    v, phi, roll, roll_rate, pivot = 2.0, 0.3, 0.3, 0.0, 0.2
    no_gyro = P.replace(I_z=0.0)
    part = eq.roll_drift(P, v, phi, roll, roll_rate, pivot) - eq.roll_drift(
        no_gyro, v, phi, roll, roll_rate, pivot
    )
    w = v * math.tan(phi) * math.cos(P.eps) / (P.l * math.cos(roll))
    g_w = -P.I_z * math.cos(pivot) * (P.omega_s - 0.5 * w * math.cos(roll) * math.cos(pivot))
    assert part == pytest.approx(g_w * w * math.sin(roll), rel=1e-12)
    assert part < 0  # spin > 0, yaw right, lean right: the flywheel pushes back


def _sample(n=6):
    x = RNG.uniform(-0.5, 0.5, (9, n))
    x[3] += 2.0  # moving
    u = RNG.uniform(-1.0, 1.0, (3, n))
    return x, u


@pytest.mark.parametrize("tau,spin_fraction", [(7.0, 1.0), (0.0, 0.4), (-3.0, 0.7)])
def test_disturbance_input_is_a_torque_over_j_t_and_the_spin_in_eq_11(tau, spin_fraction):
    """plant_dynamics with disturbance (tau, omega) equals the undisturbed
    plant of parameters with omega_s = omega, plus tau / J_t in the roll
    acceleration only."""
    x, u = _sample()
    omega = spin_fraction * P.omega_s
    d = np.array([tau + 0 * x[0], omega + 0 * x[0]])
    got = eq.plant_dynamics(P, x, u, d)
    ref = eq.plant_dynamics(P.replace(omega_s=omega), x, u)
    j_t = np.array([_roll_inertia_by_hand(P, a) for a in x[8]])
    ref[7] = ref[7] + tau / j_t
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-12)


def test_disturbance_spin_changes_the_roll_acceleration_as_eq_11_does():
    """A slower flywheel changes phi_b'' by exactly the change of g_w's
    omega_s term: -I_z cos(phi_w) d_omega (u_w + psi' sin phi_b) / J_t."""
    x, u = _sample(1)
    x, u = x[:, 0], u[:, 0]
    base = eq.plant_dynamics(P, x, u, np.array([0.0, P.omega_s]))[7]
    slow = eq.plant_dynamics(P, x, u, np.array([0.0, 0.5 * P.omega_s]))[7]
    speed, steer, roll, pivot = x[3], x[5], x[6], x[8]
    pivot_rate = eq.stopped_rate(pivot, u[2], P.phi_w_max)
    w = speed * math.tan(steer) * math.cos(P.eps) / (P.l * math.cos(roll))
    expected = (
        -P.I_z * math.cos(pivot) * (-0.5 * P.omega_s) * (pivot_rate + w * math.sin(roll))
    ) / _roll_inertia_by_hand(P, pivot)
    assert slow - base == pytest.approx(expected, rel=1e-9)


@pytest.mark.parametrize("rate", [0.3, 1e-3, 0.999])
def test_a_stop_cuts_every_outward_rate_and_passes_every_inward_one(rate):
    """At +limit an outward (positive) rate below 1 rad/s is cut too; at
    -limit likewise for negative rates; inward rates pass unchanged."""
    limit = 0.7
    assert eq.stopped_rate(limit, rate, limit) == 0.0
    assert eq.stopped_rate(-limit, -rate, limit) == 0.0
    assert eq.stopped_rate(limit, -rate, limit) == -rate
    assert eq.stopped_rate(-limit, rate, limit) == rate
    assert eq.stopped_rate(0.0, rate, limit) == rate

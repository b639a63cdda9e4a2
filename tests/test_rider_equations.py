"""The bikebot-rider closed forms against the sympy Lagrangian, the m_h -> 0
limit, energy conservation, and the rider plant as a Drake system."""

import numpy as np
import pytest
import sympy as sp
from pydrake.autodiffutils import AutoDiffXd
from pydrake.symbolic import Expression
from pydrake.systems.analysis import ResetIntegratorFromFlags, Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from bikebot_drake.params import BikebotParams
from bikebot_drake.plant import equations as eq
from bikebot_drake.rider import BikebotRiderPlant, BikebotRiderPlant_
from bikebot_drake.rider import derivation as d
from bikebot_drake.rider import equations as req

P = BikebotParams()


def _subs(p):
    return {sym: getattr(p, name) for name, sym in d.PARAM_SYMBOLS.items()}


@pytest.fixture(scope="module")
def sym():
    M, C, G, B = d.split()
    args = (d.qb, d.qh, d.qbd, d.qhd, d.v, d.w, d.steer, d.yaw)
    sub = _subs(P.replace(I_z=0.0))
    f = sp.lambdify(args, [M.subs(sub), (C + G).subs(sub), B.subs(sub)], "numpy")
    return f, (M, C, G, B)


def _random_state(rng, n=None):
    x = np.zeros(11)
    x[0:3] = rng.uniform(-5, 5, 3)
    x[3], x[4] = rng.uniform(0.5, 4.0), rng.uniform(-1, 1)
    x[5] = rng.uniform(-0.5, 0.5)
    x[6], x[7] = rng.uniform(-0.6, 0.6), rng.uniform(-1, 1)
    x[8] = rng.uniform(-1.2, 1.2)
    x[9], x[10] = rng.uniform(-0.6, 0.6), rng.uniform(-1, 1)
    return x


@pytest.mark.parametrize("seed", range(8))
def test_closed_forms_equal_the_lagrangian(sym, seed):
    # The hand-written M, B and -(C + G) of rider/equations.py against the sympy
    # Lagrangian at random states and yaw (the Lagrangian must not depend on yaw).
    f, _ = sym
    p = P.replace(I_z=0.0)
    rng = np.random.default_rng(seed)
    x = _random_state(rng)
    speed, steer, roll, roll_rate, pivot, trunk, trunk_rate = (x[i] for i in (3, 5, 6, 7, 8, 9, 10))
    w = eq.yaw_rate(p, speed, steer, roll)
    M_s, CG_s, B_s = (
        np.array(a, dtype=float) for a in f(roll, trunk, roll_rate, trunk_rate, speed, w, steer, x[2])
    )
    scale = p.m_b * p.g * p.h_b
    np.testing.assert_allclose(req.mass_matrix(p, roll, trunk, pivot), M_s, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(req.input_matrix(p, roll, trunk), B_s, rtol=0, atol=1e-12 * scale)
    D = req.drift(p, speed, steer, roll, trunk, roll_rate, trunk_rate, pivot)
    np.testing.assert_allclose(D, -CG_s.ravel(), rtol=0, atol=1e-12 * scale)


def test_legible_parts_of_eq_4_hold_symbolically(sym):
    _, (M, C, G, B) = sym
    c_h = sp.cos(d.qh)
    J_a = d.J_b + d.m_b * d.h_b**2 + d.m_h * (d.h_s**2 + d.h_h**2) + 2 * d.m_h * d.h_s * d.h_h * c_h
    assert sp.simplify(M[0, 0] - J_a) == 0
    assert sp.simplify(M[0, 1] - d.m_h * d.h_h * (d.h_h + d.h_s * c_h)) == 0
    assert sp.simplify(M[1, 1] - d.m_h * d.h_h**2) == 0
    assert B[0, 0] == 0 and B[1, 0] == 0  # the first column of B is zero
    # M_h and J_m as printed: the coefficients of g sin(phi_b) and psi'^2 sin cos in row 1.
    M_h, J_m = d.m_b * d.h_b + d.m_h * d.h_s, d.m_b * d.h_b**2 + d.m_h * d.h_s**2
    at_upright_trunk = {d.qh: 0, d.h_h: 0}
    g1 = sp.expand(G[0].subs(at_upright_trunk).subs(d.l_t, 0))
    assert sp.simplify(g1 + M_h * d.g * sp.sin(d.qb)) == 0
    c1 = sp.expand(C[0].subs(at_upright_trunk).subs(d.v, 0))
    assert sp.simplify(c1 + J_m * sp.sin(d.qb) * sp.cos(d.qb) * d.w**2) == 0


@pytest.mark.parametrize("seed", range(10))
def test_vanishing_trunk_mass_gives_bikebot_plant_roll_equation(seed):
    # m_h -> 0 (1e-13 kg): phi_b'' of the 2x2 system equals BikebotPlant's Eq. (12)
    # with the full Table 1 bike (gyro, trail, pivot) to 1e-12, at random states.
    rng = np.random.default_rng(100 + seed)
    x = _random_state(rng)
    u = np.array([rng.uniform(-1, 1), rng.uniform(-2, 2), rng.uniform(-3, 3)])
    tau = rng.uniform(-50, 50) * 1e-13  # a torque that scales with the trunk
    p = P.replace(m_h=1e-13)
    rider = req.roll_accels(p, x, u, tau)[0]
    bike = eq.roll_accel(p, x[3], x[4], x[5], u[1], x[6], x[7], x[8], u[2])
    assert rider == pytest.approx(bike, rel=1e-12, abs=1e-12)
    # and at m_h = 0 exactly, row 1 of every piece is the riderless one
    p0 = P.replace(m_h=0.0)
    M = req.mass_matrix(p0, x[6], x[9], x[8])
    assert M[0, 0] == eq.roll_inertia(p0, x[8]) and M[0, 1] == 0
    assert req.input_matrix(p0, x[6], x[9])[0, 1] == eq.yaw_accel_gain(p0, x[6])
    T = req.generalized_torque(p0, x, u, 0.0)[0]
    assert T == pytest.approx(eq.roll_torque(p0, x[3], x[4], x[5], u[1], x[6], x[7], x[8], u[2]), rel=1e-14)


def test_energy_function_is_the_lagrangian_energy_at_standstill():
    h = d.jacobi_integral().subs({d.v: 0, d.w: 0})
    p = P.replace(I_z=0.0)
    f = sp.lambdify((d.qb, d.qh, d.qbd, d.qhd, d.steer, d.yaw), h.subs(_subs(p)), "numpy")
    rng = np.random.default_rng(5)
    for _ in range(5):
        x = _random_state(rng)
        assert req.energy(p, x) == pytest.approx(f(x[6], x[9], x[7], x[10], x[5], x[2]), rel=1e-12)


def _passive_simulation(p, x0, duration, accuracy):
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("plant", BikebotRiderPlant(p))
    zero_u = builder.AddSystem(ConstantVectorSource(np.zeros(3)))
    zero_tau = builder.AddSystem(ConstantVectorSource(np.zeros(1)))
    builder.Connect(zero_u.get_output_port(), plant.GetInputPort("actuation"))
    builder.Connect(zero_tau.get_output_port(), plant.GetInputPort("trunk_torque"))
    sim = Simulator(builder.Build())
    ctx = plant.GetMyMutableContextFromRoot(sim.get_mutable_context())
    ctx.SetContinuousState(x0)
    ResetIntegratorFromFlags(sim, "runge_kutta5", 0.01).set_target_accuracy(accuracy)
    energies = []
    for t in np.linspace(0, duration, 101):
        sim.AdvanceTo(t)
        energies.append(req.energy(p, ctx.get_continuous_state_vector().CopyToVector()))
    return np.array(energies), ctx.get_continuous_state_vector().CopyToVector()


def test_passive_double_pendulum_conserves_energy_to_integrator_tolerance():
    # No inputs, no dissipation, at standstill, with a steering angle (trail potential)
    # and a tilted flywheel (inertia only): bike and trunk fall and swing through large
    # angles for 10 s (the equations, not the ground, govern; the trunk turns over many
    # times). The energy error must be of the integrator's accuracy and shrink with it.
    p = P
    x0 = np.zeros(11)
    x0[5], x0[6], x0[8], x0[9], x0[10] = 0.2, 0.3, 0.4, -0.5, 1.0
    scale = p.m_b * p.g * p.h_b  # J
    drifts = {}
    for accuracy in (1e-6, 1e-8):
        E, x_end = _passive_simulation(p, x0, 10.0, accuracy)
        assert abs(x_end[9]) > 2 * np.pi  # the trunk went over: a large-motion test
        drifts[accuracy] = np.max(np.abs(E - E[0])) / scale
        assert drifts[accuracy] < 20 * accuracy, drifts
    assert drifts[1e-8] < drifts[1e-6] / 10, drifts


@pytest.mark.parametrize("T", [AutoDiffXd, Expression])
def test_rider_plant_converts_and_has_no_feedthrough(T):
    plant = BikebotRiderPlant()
    assert not plant.HasAnyDirectFeedthrough()
    other = plant.ToAutoDiffXd() if T is AutoDiffXd else plant.ToSymbolic()
    ctx = other.CreateDefaultContext()
    x = _random_state(np.random.default_rng(9))
    ctx.SetContinuousState(x.astype(object) if T is Expression else [AutoDiffXd(v) for v in x])
    other.get_input_port(0).FixValue(
        ctx, np.zeros(3).astype(object) if T is Expression else [AutoDiffXd(0.0)] * 3
    )
    other.get_input_port(1).FixValue(ctx, [T(2.0)])
    xdot = other.EvalTimeDerivatives(ctx).CopyToVector()
    expected = req.plant_dynamics(P, x, np.zeros(3), 2.0)
    got = np.array([v.Evaluate() if T is Expression else v.value() for v in xdot])
    np.testing.assert_allclose(got, expected, rtol=1e-12)
    # the converted system is an instance of the template at T, with the same ports
    assert isinstance(other, BikebotRiderPlant_[T])
    assert other.num_input_ports() == 2 and other.num_continuous_states() == len(req.STATE_NAMES)


def test_batched_dynamics_match_single_samples():
    rng = np.random.default_rng(11)
    X = np.stack([_random_state(rng) for _ in range(5)], axis=1)
    U = rng.uniform(-1, 1, (3, 5))
    tau = rng.uniform(-20, 20, 5)
    batch = req.plant_dynamics(P, X, U, tau)
    for k in range(5):
        np.testing.assert_allclose(batch[:, k], req.plant_dynamics(P, X[:, k], U[:, k], tau[k]), rtol=1e-14)


@pytest.mark.parametrize(
    "change, match",
    [
        ({"m_h": 400.0}, "m_h = 400.0 kg"),
        ({"m_h": 0.0}, "riderless"),
        ({"h_h": 3.0}, "h_h"),
        ({"h_s": 5.0}, "h_s"),
    ],
)
def test_unphysical_rider_is_refused(change, match):
    with pytest.raises(ValueError, match=match):
        BikebotRiderPlant(P.replace(**change))


def test_package_does_not_import_sympy_at_runtime():
    import subprocess
    import sys

    code = "import sys, bikebot_drake.rider, bikebot_drake.rider.eic; print('sympy' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"

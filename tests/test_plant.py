"""BikebotPlant as a Drake system: contract, scalar conversion, linearization,
limits, stops, and Eq. (2) on a simulated run."""

import math

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd
from pydrake.symbolic import Expression, MakeVectorVariable, cos, sin
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import Linearize

from bikebot_drake import BikebotParams, BikebotPlant, BikebotPlant_, BikebotState
from bikebot_drake.plant import (
    ACTUATION_NAMES,
    DERIVED_NAMES,
    STATE_NAMES,
    BikebotSignals,
)
from bikebot_drake.plant import equations as eq

P = BikebotParams()


def _derivatives(plant, x, u):
    context = plant.CreateDefaultContext()
    context.SetContinuousState(x)
    plant.get_input_port(0).FixValue(context, u)
    return plant.EvalTimeDerivatives(context).CopyToVector()


def test_public_contract_ports_and_state():
    plant = BikebotPlant(P)
    assert plant.num_continuous_states() == 9
    assert STATE_NAMES == ("x", "y", "yaw", "speed", "accel", "steer", "roll", "roll_rate", "pivot")
    assert ACTUATION_NAMES == ("jerk", "steer_rate", "pivot_rate")
    assert plant.get_input_port(0).get_name() == "actuation" and plant.get_input_port(0).size() == 3
    assert plant.GetOutputPort("state").size() == 9
    assert plant.GetOutputPort("derived").size() == len(DERIVED_NAMES)
    assert not plant.HasAnyDirectFeedthrough()
    assert BikebotPlant().params == BikebotParams()
    with pytest.raises(TypeError, match="needs a BikebotParams"):
        BikebotPlant({"m_b": 51})


def test_scalar_conversion_keeps_parameters():
    plant = BikebotPlant(P.replace(omega_s=300.0))
    assert plant.ToAutoDiffXd().params.omega_s == 300.0
    assert plant.ToSymbolic().params.omega_s == 300.0
    assert isinstance(BikebotPlant_[AutoDiffXd](P), BikebotPlant_[AutoDiffXd])


def test_symbolic_kinematics_structure():
    plant = BikebotPlant(P).ToSymbolic()
    context = plant.CreateDefaultContext()
    x = MakeVectorVariable(9, "x")
    u = MakeVectorVariable(3, "u")
    context.SetContinuousState([Expression(v) for v in x])
    plant.get_input_port(0).FixValue(context, [Expression(v) for v in u])
    xdot = plant.EvalTimeDerivatives(context).CopyToVector()
    s = BikebotState(x)
    assert xdot[0].EqualTo(s.speed * cos(s.yaw))
    assert xdot[1].EqualTo(s.speed * sin(s.yaw))
    assert xdot[3].EqualTo(Expression(s.accel))
    assert xdot[4].EqualTo(Expression(u[0]))
    assert xdot[6].EqualTo(Expression(s.roll_rate))


def test_linearize_at_upright_standstill_equals_finite_differences():
    plant = BikebotPlant(P)
    context = plant.CreateDefaultContext()
    plant.get_input_port(0).FixValue(context, np.zeros(3))
    lin = Linearize(plant, context, equilibrium_check_tolerance=1e-12)
    x0, u0, h = np.zeros(9), np.zeros(3), 1e-6
    A = np.column_stack(
        [
            (_derivatives(plant, x0 + h * e, u0) - _derivatives(plant, x0 - h * e, u0)) / (2 * h)
            for e in np.eye(9)
        ]
    )
    B = np.column_stack(
        [
            (_derivatives(plant, x0, u0 + h * e) - _derivatives(plant, x0, u0 - h * e)) / (2 * h)
            for e in np.eye(3)
        ]
    )
    np.testing.assert_allclose(lin.A(), A, atol=1e-7)
    np.testing.assert_allclose(lin.B(), B, atol=1e-7)
    # Pivot rate at the standstill drives roll through -I_z omega_s / J_t.
    J_t = P.m_b * P.h_b**2 + P.J_b + 0.5 * P.I_z
    assert lin.B()[7, 2] == pytest.approx(-P.I_z * P.omega_s / J_t, rel=1e-12)


@pytest.mark.parametrize("m_b,h_b,J_b", [(51.0, 0.64, 2.5), (20.0, 0.4, 1.0), (80.0, 1.0, 6.0)])
def test_standstill_roll_eigenvalues_are_the_inverted_pendulum(m_b, h_b, J_b):
    p = P.replace(m_b=m_b, h_b=h_b, J_b=J_b)
    plant = BikebotPlant(p)
    context = plant.CreateDefaultContext()
    plant.get_input_port(0).FixValue(context, np.zeros(3))
    eig = np.linalg.eigvals(Linearize(plant, context).A())
    lam = math.sqrt(m_b * p.g * h_b / (m_b * h_b**2 + J_b + 0.5 * p.I_z))
    nonzero = np.sort(eig[np.abs(eig) > 1e-9].real)
    np.testing.assert_allclose(nonzero, [-lam, lam], rtol=1e-10)
    assert np.sum(np.abs(eig) <= 1e-9) == 7


def test_standstill_reduces_to_eq_28_and_small_angles_to_eq_29():
    # Eq. (28) at v = 0: xi_2' = (m_b g h_b sin xi_1 + (-I_z omega_s + 0.5 I_z xi_2 xi_3) u_g) / J_t,
    # with xi_3 = sin(phi_w), u_g = cos(phi_w) u_w. (The printed g_g drops g_w's 0.5.)
    for roll, rate, pivot, u_w in np.random.default_rng(1).uniform(-0.5, 0.5, (8, 4)):
        x = np.array([0, 0, 0, 0, 0, 0, roll, rate, pivot])
        J_t = eq.roll_inertia(P, pivot)
        xi3, u_g = math.sin(pivot), math.cos(pivot) * u_w
        eq28 = (
            P.m_b * P.g * P.h_b * math.sin(roll) + (-P.I_z * P.omega_s + 0.5 * P.I_z * rate * xi3) * u_g
        ) / J_t
        assert _derivatives(BikebotPlant(P), x, [0, 0, u_w])[7] == pytest.approx(eq28, rel=1e-12)
    # Eq. (29) needs I_z << J_b << m_b h_b^2 and |xi_2| << omega_s: keep the momentum
    # I_z omega_s of Table 1 while shrinking I_z and J_b.
    q = P.replace(I_z=1e-7, J_b=1e-7, omega_s=P.I_z * P.omega_s / 1e-7)
    for roll, rate, pivot, u_w in np.random.default_rng(2).uniform(-0.05, 0.05, (8, 4)):
        x = np.array([0, 0, 0, 0, 0, 0, roll, rate, pivot])
        u_g = math.cos(pivot) * u_w
        eq29 = q.g / q.h_b * math.sin(roll) - q.I_z * q.omega_s / (q.m_b * q.h_b**2) * u_g
        assert _derivatives(BikebotPlant(q), x, [0, 0, u_w])[7] == pytest.approx(eq29, rel=1e-6)


def test_no_nan_at_standstill_for_any_steering_and_pivot():
    steer = np.linspace(-math.pi / 2, math.pi / 2, 25)
    pivot = np.linspace(-math.pi, math.pi, 25)
    S, W = np.meshgrid(steer, pivot)
    n = S.size
    x = np.zeros((9, n))
    x[5], x[8] = S.ravel(), W.ravel()
    x[6] = np.random.default_rng(0).uniform(-1.2, 1.2, n)
    x[7] = np.random.default_rng(1).uniform(-3, 3, n)
    u = np.random.default_rng(2).uniform(-5, 5, (3, n))
    xdot = eq.plant_dynamics(P, x, u)
    assert np.all(np.isfinite(xdot))
    assert np.all(xdot[2] == 0.0)  # no yaw without speed
    plant = BikebotPlant(P)
    for j in range(0, n, 37):
        assert np.all(np.isfinite(_derivatives(plant, x[:, j], u[:, j])))


@pytest.mark.parametrize("backend", ["off", "auto"])
def test_pivot_and_steer_stops_cut_the_rate_and_say_so(backend, monkeypatch):
    # "off" runs the equation functions themselves (equal to the bit); the
    # compiled path runs them traced and compiled (equal to rounding).
    monkeypatch.setenv("BIKEBOT_COMPILE", backend)
    exact = backend == "off"
    same = (lambda a, b: a == b) if exact else (lambda a, b: a == pytest.approx(b, rel=1e-13))
    plant = BikebotPlant(P)
    context = plant.CreateDefaultContext()
    x = np.zeros(9)
    x[8] = P.phi_w_max
    x[5] = -P.steer_max
    context.SetContinuousState(x)
    plant.get_input_port(0).FixValue(context, [0.0, -1.0, 2.0])
    xdot = plant.EvalTimeDerivatives(context).CopyToVector()
    assert xdot[8] == 0.0 and xdot[5] == 0.0
    # The cut rates, not the commanded ones, enter Eq. (12).
    assert same(xdot[7], eq.roll_accel(P, 0.0, 0.0, x[5], 0.0, 0.0, 0.0, x[8], 0.0))
    # At pivot = 90 deg the uncut rates change Eq. (12) by about 1e-17 only:
    # visible to the bit, not through the rounding of the compiled path.
    assert not exact or xdot[7] != eq.roll_accel(P, 0.0, 0.0, x[5], -1.0, 0.0, 0.0, x[8], 2.0)
    sig = eq.signals(P, x, np.array([0.0, -1.0, 2.0]))
    assert sig["pivot_rate_applied"] == 0.0 and sig["steer_rate_applied"] == 0.0
    derived = dict(zip(DERIVED_NAMES, plant.GetOutputPort("derived").Eval(context), strict=True))
    assert derived["pivot_at_stop"] == 1.0 and derived["steer_at_stop"] == 1.0
    plant.get_input_port(0).FixValue(context, [0.0, 1.0, -2.0])  # back inside: passes
    xdot = plant.EvalTimeDerivatives(context).CopyToVector()
    assert xdot[8] == -2.0 and xdot[5] == 1.0


def test_simulated_pivot_never_passes_its_stop():
    builder = DiagramBuilder()
    plant = builder.AddSystem(BikebotPlant(P))
    diagram = builder.Build()
    sim = Simulator(diagram)
    ctx = plant.GetMyMutableContextFromRoot(sim.get_mutable_context())
    plant.get_input_port(0).FixValue(ctx, [0.0, 3.0, P.u_w_max])
    sim.AdvanceTo(0.6)  # 6 rad/s for 0.6 s would reach 3.6 rad
    x = ctx.get_continuous_state_vector().CopyToVector()
    # The stop is a discontinuity in the vector field: the step that crosses it
    # may overshoot by what the error control allows, and no further.
    assert x[8] == pytest.approx(P.phi_w_max, abs=1e-3)
    assert x[5] == pytest.approx(P.steer_max, abs=1e-3)
    assert plant.EvalTimeDerivatives(ctx).CopyToVector()[[5, 8]].tolist() == [0.0, 0.0]


class _SmoothInputs(LeafSystem):
    """Actuation u(t) = (0.3 cos t, 0.4 sin 2t, 0): smooth, so FD of the run works."""

    def __init__(self):
        super().__init__()
        self.DeclareVectorOutputPort("actuation", 3, self._calc)

    def _calc(self, context, output):
        t = context.get_time()
        output.SetFromVector([0.3 * math.cos(t), 0.4 * math.sin(2 * t), 0.0])


def test_eq_2_holds_on_a_simulated_run():
    builder = DiagramBuilder()
    plant = builder.AddSystem(BikebotPlant(P))
    src = builder.AddSystem(_SmoothInputs())
    builder.Connect(src.get_output_port(), plant.get_input_port(0))
    diagram = builder.Build()
    sim = Simulator(diagram)
    sim.get_mutable_integrator().set_target_accuracy(1e-12)
    ctx = plant.GetMyMutableContextFromRoot(sim.get_mutable_context())
    ctx.SetContinuousState([0, 0, 0.3, 2.0, 0.0, 0.05, 0.0, 0.0, 0.0])
    h, n = 1e-2, 80
    times = np.arange(n) * h
    pos, states = [], []
    for ti in times:
        sim.AdvanceTo(ti)
        x = ctx.get_continuous_state_vector().CopyToVector()
        pos.append(x[:2])
        states.append(x)
    pos, states = np.array(pos), np.array(states).T
    # Third derivative by the 5-point central stencil, O(h^2).
    k = np.arange(2, n - 2)
    fd = (pos[k + 2] - 2 * pos[k + 1] + 2 * pos[k - 1] - pos[k - 2]) / (2 * h**3)
    u = np.array([[0.3 * math.cos(ti), 0.4 * math.sin(2 * ti), 0.0] for ti in times]).T
    s = BikebotState(states)
    w = eq.yaw_rate(P, s.speed, s.steer, s.roll)
    dw = eq.yaw_accel(P, s.speed, s.accel, s.steer, u[1], s.roll, s.roll_rate)
    jerk = eq.rear_contact_jerk(s.speed, s.accel, s.yaw, w, u[0], dw).T
    np.testing.assert_allclose(fd, jerk[k], atol=2e-3 * np.abs(jerk).max())
    assert np.abs(jerk).max() > 0.1  # the check is not vacuous
    assert np.abs(s.roll).max() < 0.3  # and stays where the bike has not fallen


def test_signals_system_matches_equations_and_plant():
    builder = DiagramBuilder()
    plant = builder.AddSystem(BikebotPlant(P))
    sig = builder.AddSystem(BikebotSignals(P))
    builder.Connect(plant.GetOutputPort("state"), sig.GetInputPort("state"))
    builder.ExportInput(plant.get_input_port(0), "actuation")
    builder.ConnectInput("actuation", sig.GetInputPort("actuation"))
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    x = np.array([1.0, 2.0, 0.3, 2.0, 0.1, 0.2, 0.05, -0.1, 0.3])
    u = np.array([0.2, -0.5, 1.5])
    ctx.SetContinuousState(x)
    diagram.get_input_port(0).FixValue(ctx, u)
    out = sig.get_output_port().Eval(sig.GetMyContextFromRoot(ctx))
    xdot = plant.EvalTimeDerivatives(plant.GetMyContextFromRoot(ctx)).CopyToVector()
    s = dict(zip(eq.SIGNAL_NAMES, out, strict=True))
    assert s["roll_accel"] == pytest.approx(xdot[7], rel=1e-14)
    assert s["yaw_rate"] == pytest.approx(xdot[2], rel=1e-14)
    assert s["gyro_torque"] == pytest.approx(eq.gyro_torque(P, x[6], x[7], xdot[2], x[8], u[2]), rel=1e-14)
    assert BikebotSignals(P).HasDirectFeedthrough(1, 0)  # signals depend on the actuation

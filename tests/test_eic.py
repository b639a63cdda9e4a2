"""The EIC controller C: BEM solver, directional derivatives, linearization in
tracking-error coordinates, closed-loop behaviour and the typed errors."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.framework import DiagramBuilder

from bikebot_drake.analysis.linearization import (
    LineErrorLoop,
    error_dynamics,
    line_equilibrium,
    line_reference,
    linearize_line,
    loop_actuation,
)
from bikebot_drake.controllers import (
    DIAGNOSTIC_NAMES,
    BemInfeasibleError,
    EicController,
    EicGains,
    LowSpeedError,
)
from bikebot_drake.controllers.eic_laws import (
    BEM_RELATIVE_TOLERANCE,
    bem_derivatives,
    bem_residual,
    eic_control,
    solve_bem,
)
from bikebot_drake.loop.run import run
from bikebot_drake.params import BikebotParams
from bikebot_drake.plant import BikebotPlant
from bikebot_drake.plant import equations as eq
from bikebot_drake.simulation import SimulationConfig

P = BikebotParams()
TOL = BEM_RELATIVE_TOLERANCE * P.m_b * P.g * P.h_b


# --------------------------------------------------------------------------- BEM


@settings(max_examples=200, deadline=None)
@given(
    speed=st.floats(0.5, 5.0),
    yaw_rate=st.floats(-1.5, 1.5),
    yaw_accel=st.floats(-5.0, 5.0),
    pivot=st.floats(-1.5, 1.5),
)
def test_bem_roots_satisfy_eq_13(speed, yaw_rate, yaw_accel, pivot):
    phi = solve_bem(P, speed, yaw_rate, yaw_accel, pivot)
    assert abs(phi) < math.pi / 2
    assert abs(bem_residual(P, phi, speed, yaw_rate, yaw_accel, pivot)) < TOL


def test_bem_batched_equals_scalar_and_uses_fallback_from_a_bad_guess():
    rng = np.random.default_rng(0)
    v, w, u, pw = (
        rng.uniform(0.5, 4, 50),
        rng.uniform(-1, 1, 50),
        rng.uniform(-3, 3, 50),
        rng.uniform(-1, 1, 50),
    )
    batch = solve_bem(P, v, w, u, pw)
    one = np.array([solve_bem(P, *a) for a in zip(v, w, u, pw, strict=True)])
    np.testing.assert_allclose(batch, one, atol=1e-12)
    far = solve_bem(P, v, w, u, pw, guess=np.full(50, 1.5))  # Newton from near the stop
    np.testing.assert_allclose(far, batch, atol=1e-9)


def test_bem_without_gyro_or_trail_solves_the_closed_form_turn():
    # With I_z = 0 and l_t = 0 on a circle (u_psi = 0, psi' = v / R), Eq. (13) is
    # g tan(phi) + h_b sin(phi) psi'^2 = v psi', an independent closed form.
    q = P.replace(I_z=0.0, l_t=0.0)
    for v, R in [(1.7, 4.0), (2.6, 4.0), (2.1, 6.0), (4.0, 10.0)]:
        w = v / R
        phi = solve_bem(q, v, w, 0.0, 0.0)
        assert q.g * math.tan(phi) + q.h_b * math.sin(phi) * w**2 == pytest.approx(v * w, rel=1e-9)
        # ... and the first-order lean atan(v^2 / (g R)) is close, the extra terms small.
        assert abs(math.degrees(phi - math.atan(v**2 / (q.g * R)))) < 0.3


def test_bem_raises_typed_error_when_no_root():
    with pytest.raises(BemInfeasibleError, match=r"t = 2\.000 s: no balance equilibrium .*speed nan m/s"):
        solve_bem(P, math.nan, 0.1, 0.0, 0.0, time=2.0)


def test_bem_autodiff_derivatives_match_finite_differences():
    from pydrake.autodiffutils import InitializeAutoDiff

    x = np.array([2.1, 0.35, 0.4, 0.2])
    ad = InitializeAutoDiff(x).ravel()
    phi = solve_bem(P, *ad)
    h = 1e-6
    fd = [(solve_bem(P, *(x + h * e)) - solve_bem(P, *(x - h * e))) / (2 * h) for e in np.eye(4)]
    assert phi.value() == pytest.approx(solve_bem(P, *x), abs=1e-13)
    np.testing.assert_allclose(phi.derivatives(), fd, rtol=1e-6, atol=1e-9)


# ------------------------------------------------------------- linearization


@pytest.mark.parametrize("speed", [1.7, 2.1, 2.6])
def test_linearize_line_loop_equals_finite_differences(speed):
    lin = linearize_line(P, EicGains(), speed=speed)
    z0 = line_equilibrium(speed)

    def f(z):
        return error_dynamics(P, z, loop_actuation(P, EicGains(), z, speed, "C"), speed)

    assert np.abs(f(z0)).max() < 1e-9  # the straight line is an equilibrium here
    h = 1e-6
    J = np.column_stack([(f(z0 + h * e) - f(z0 - h * e)) / (2 * h) for e in np.eye(9)])
    np.testing.assert_allclose(lin.A, J, atol=1e-5 * np.abs(J).max())


@pytest.mark.parametrize("gains", [EicGains(), EicGains(b0=2.0, b1=5.0, b2=4.0), EicGains(a0=60.0, a1=14.0)])
def test_along_track_eigenvalues_are_the_designed_cubic(gains):
    lin = linearize_line(P, gains, speed=2.1)
    eig = lin.eigenvalues
    for root in gains.tracking_poles():
        assert np.min(np.abs(eig - root)) < 1e-6
    # the along-track block (e_x, speed, accel) decouples exactly
    idx = [0, 3, 4]
    other = [i for i in range(9) if i not in idx]
    assert np.abs(lin.A[np.ix_(idx, other)]).max() < 1e-9


def test_printed_gains_are_unstable_and_defaults_stable_continuous_and_at_100_hz():
    for period in (None, 0.01):
        assert linearize_line(P, EicGains(), speed=2.1, period=period).stable
        assert not linearize_line(P, EicGains.paper(), speed=2.1, period=period).stable


def test_open_loop_line_has_the_inverted_pendulum_roll_modes():
    lin = linearize_line(P, speed=2.1, controller="open")
    lam = math.sqrt(P.m_b * P.g * P.h_b / eq.roll_inertia(P, 0.0))
    nonzero = np.sort(lin.eigenvalues[np.abs(lin.eigenvalues) > 1e-9].real)
    np.testing.assert_allclose(nonzero, [-lam, lam], rtol=1e-9)


def test_sampled_data_loop_tends_to_continuous_as_period_shrinks():
    cont = np.sort_complex(linearize_line(P, speed=2.1).eigenvalues)
    fine = np.sort_complex(linearize_line(P, speed=2.1, period=1e-4).eigenvalues)
    np.testing.assert_allclose(fine, cont, atol=0.02)


def test_loop_system_converts_to_autodiff():
    loop = LineErrorLoop(P, EicGains(), 2.0, "C")
    assert loop.ToAutoDiffXd().speed == 2.0


# ------------------------------------------------------------ the controller


def _controller_context(ctl, x, ref, t=0.0):
    ctx = ctl.CreateDefaultContext()
    ctx.SetTime(t)
    ctl.GetInputPort("state").FixValue(ctx, x)
    ctl.GetInputPort("reference").FixValue(ctx, ref)
    return ctx


def test_controller_ports_feedthrough_and_diagnostics():
    x = np.array([0.1, -0.2, 0.05, 2.0, 0.1, 0.1, 0.01, 0.02, 0.3])
    ref = line_reference(2.0)
    cont = EicController(P, EicGains(), period=None)
    assert cont.HasDirectFeedthrough(0, 0)
    disc = EicController(P, EicGains())
    assert not disc.HasAnyDirectFeedthrough()
    ctx = _controller_context(cont, x, ref)
    d = dict(zip(DIAGNOSTIC_NAMES, cont.GetOutputPort("diagnostics").Eval(ctx), strict=True))
    u = cont.GetOutputPort("actuation").Eval(ctx)
    assert d["d_0"] == pytest.approx(d["u_psi_int"] - d["u_psi_ext"])
    assert d["e_p"] == pytest.approx(math.hypot(0.1, -0.2))
    assert u[2] == 0.0  # controller C leaves the gyro idle (Eq. 15)
    assert d["saturated"] == 0.0 and abs(u[1]) < P.steer_rate_max
    # the commanded steering rate realises u_psi^int through the derivative of Eq. (1)
    assert eq.yaw_accel(P, x[3], x[4], x[5], u[1], x[6], x[7]) == pytest.approx(d["u_psi_int"], rel=1e-10)
    # and with it the plant's roll acceleration is v^int (feedback linearisation, u_w = 0)
    assert eq.roll_accel(P, x[3], x[4], x[5], u[1], x[6], x[7], x[8], 0.0) == pytest.approx(
        d["v_int"], rel=1e-9
    )


def test_discrete_controller_holds_between_samples():
    from pydrake.systems.analysis import Simulator

    x = np.array([0.1, -0.2, 0.05, 2.0, 0.1, 0.1, 0.01, 0.02, 0.3])
    disc = EicController(P, EicGains(), period=0.01)
    ctx = _controller_context(disc, x, line_reference(2.0))
    sim = Simulator(disc, ctx)
    sim.AdvanceTo(0.005)  # the sample at t = 0 is held
    u_held = disc.GetOutputPort("actuation").Eval(ctx).copy()
    cont = EicController(P, EicGains(), period=None)
    np.testing.assert_allclose(
        u_held, cont.GetOutputPort("actuation").Eval(_controller_context(cont, x, line_reference(2.0)))
    )
    disc.GetInputPort("state").FixValue(ctx, x * 1.1)  # the input changes between samples ...
    sim.AdvanceTo(0.009)
    np.testing.assert_array_equal(
        disc.GetOutputPort("actuation").Eval(ctx), u_held
    )  # ... the output does not
    sim.AdvanceTo(0.011)
    assert not np.array_equal(disc.GetOutputPort("actuation").Eval(ctx), u_held)  # until the next sample


def test_low_speed_raises_typed_error_with_time():
    x = np.zeros(9)
    x[3] = 0.3
    with pytest.raises(
        LowSpeedError, match=r"t = 1\.500 s: speed 0\.300 m/s is below the EIC minimum v_min = 0\.500"
    ):
        eic_control(P, EicGains(), x, line_reference(2.0), time=1.5)
    cont = EicController(P, EicGains(), period=None, v_min=0.2)
    cont.GetOutputPort("actuation").Eval(_controller_context(cont, x, line_reference(2.0)))  # 0.3 > 0.2: fine


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(a0=0.0), r"EicGains\.a0 must be a finite number > 0"),
        (dict(b1=math.nan), r"EicGains\.b1 must be"),
        (dict(b0=100.0), r"not Hurwitz \(needs b2 b1 > b0"),
    ],
)
def test_bad_gains_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        EicGains(**kwargs)


def test_bad_controller_arguments_raise():
    with pytest.raises(ValueError, match=r"EicController\.period must be None or > 0 s"):
        EicController(P, EicGains(), period=0.0)
    with pytest.raises(ValueError, match=r"EicController\.v_min must be > 0"):
        EicController(P, EicGains(), v_min=-1.0)


# ------------------------------------------------------------ closed loop


@pytest.fixture(scope="module")
def circle_continuous():
    return run(config=SimulationConfig(scenario="circle", radius=6.0, speed=2.1, duration=30.0, period=None))


def test_circle_roll_settles_on_the_bem_and_error_below_1_cm(circle_continuous):
    r = circle_continuous
    late = r.t > 20.0
    assert r.metrics["completed"]
    assert r.position_error()[late].max() < 0.01
    assert np.abs(r.get("roll") - r.get("roll_e"))[late].max() < math.radians(0.01)
    lean = math.atan(2.1**2 / (P.g * 6.0))
    assert abs(np.mean(r.get("roll_e")[late]) - lean) < math.radians(0.5)


class _ExternalLawOnly:
    """u_r = u_r^ext, u_psi = u_psi^ext (no balance): the planar motion of the
    plant then follows the nominal external vector field N_ext exactly."""

    @staticmethod
    def actuation(x, ref):
        from bikebot_drake.controllers import eic_laws as laws

        e = laws.tracking_errors(laws.external_state(P, x), ref)
        w = eq.yaw_rate(P, x[3], x[5], x[6])
        u_r, u_psi = laws.external_input(x[3], x[4], x[2], w, laws.external_jerk(EicGains(), e, ref[6:8]))
        return np.array([u_r, eq.steer_rate_for_yaw_accel(P, x[3], x[4], x[5], u_psi, x[6], x[7]), 0.0])


def test_directional_derivatives_are_derivatives_along_the_nominal_flow():
    # Independent check: simulate the real plant under the external law alone, so
    # its planar motion is the flow of N_ext, and differentiate phi_b^e (solved at
    # each logged state) in time; compare with L and L^2 from the controller.
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import LeafSystem
    from pydrake.systems.primitives import VectorLogSink

    from bikebot_drake.trajectories import TrajectorySource

    cfg = SimulationConfig(
        scenario="figure8-smooth", radius=6.0, speed=2.1, start_offset=0.5, perturbation=0.0
    )

    class Law(LeafSystem):
        def __init__(self):
            super().__init__()
            self.x = self.DeclareVectorInputPort("state", 9)
            self.r = self.DeclareVectorInputPort("reference", 10)
            self.DeclareVectorOutputPort("actuation", 3, self.calc)

        def calc(self, context, output):
            output.SetFromVector(_ExternalLawOnly.actuation(self.x.Eval(context), self.r.Eval(context)))

    from bikebot_drake import BikebotPlant

    b = DiagramBuilder()
    src = b.AddSystem(TrajectorySource(cfg.trajectory()))
    plant = b.AddSystem(BikebotPlant(P))
    law = b.AddSystem(Law())
    b.Connect(src.get_output_port(), law.r)
    b.Connect(plant.GetOutputPort("state"), law.x)
    b.Connect(law.get_output_port(), plant.get_input_port(0))
    log = b.AddSystem(VectorLogSink(9, 0.005))
    b.Connect(plant.GetOutputPort("state"), log.get_input_port())
    rlog = b.AddSystem(VectorLogSink(10, 0.005))
    b.Connect(src.get_output_port(), rlog.get_input_port())
    d = b.Build()
    sim = Simulator(d)
    sim.get_mutable_integrator().set_target_accuracy(1e-10)
    x0 = cfg.initial_state()
    x0[7] = 0.0
    plant.GetMyMutableContextFromRoot(sim.get_mutable_context()).SetContinuousState(x0)
    sim.AdvanceTo(1.0)  # the roll is unbalanced, but the planar motion is nominal
    X, R = log.FindLog(sim.get_context()).data(), rlog.FindLog(sim.get_context()).data()
    t = log.FindLog(sim.get_context()).sample_times()
    out = np.array([bem_derivatives(P, EicGains(), X[:, k], R[:, k])[:3] for k in range(X.shape[1])]).T
    phi, dphi, ddphi = out
    h = t[1] - t[0]
    fd1 = (phi[2:] - phi[:-2]) / (2 * h)
    fd2 = (phi[2:] - 2 * phi[1:-1] + phi[:-2]) / h**2
    assert np.abs(dphi).max() > 0.02 and np.abs(ddphi).max() > 0.02  # a real transient
    np.testing.assert_allclose(dphi[1:-1], fd1, atol=2e-3 * np.abs(dphi).max())
    np.testing.assert_allclose(ddphi[1:-1], fd2, atol=2e-2 * np.abs(ddphi).max())


def test_same_seed_same_result_bit_for_bit_and_seeds_differ():
    cfg = SimulationConfig(scenario="line", duration=3.0, sensors="paper", seed=3)
    a, b = run(config=cfg), run(config=cfg)
    for k in a.series:
        np.testing.assert_array_equal(a.series[k], b.series[k])
    c = run(config=cfg.replace(seed=4))
    assert not np.array_equal(a.series["state"], c.series["state"])


def test_fall_and_nan_end_the_run_in_bounded_time(monkeypatch):
    r = run(config=SimulationConfig(scenario="line", duration=20.0, gains=EicGains.paper()))
    assert r.metrics["fell"] and r.metrics["sim_time_s"] < 5.0
    # A NaN start is refused where it is given, naming the field.
    x0 = SimulationConfig(scenario="line").initial_state()
    x0[7] = math.nan
    with pytest.raises(ValueError, match=r"BikebotPlant\.initial_state must be 9 finite numbers"):
        BikebotPlant(P, x0)
    # A NaN that appears in the dynamics mid-run ends the run at once.
    import bikebot_drake.plant.equations as eq_module

    real = eq_module.plant_dynamics

    def nan_after_a_metre(p, x, u):
        xdot = real(p, x, u)
        return np.where(x[0] > 1.0, np.nan, xdot) if np.ndim(x[0]) == 0 else xdot

    monkeypatch.setattr(eq_module, "plant_dynamics", nan_after_a_metre)
    # the patch is seen by the generic path; the compiled one traced the real
    # function (tests/test_compile.py checks its NaN handling)
    monkeypatch.setenv("BIKEBOT_COMPILE", "off")
    r = run(config=SimulationConfig(scenario="line", duration=20.0, start_offset=0.0, perturbation=0.0))
    assert not r.metrics["completed"] and r.metrics["sim_time_s"] < 1.5
    assert r.metrics["end_cause"].startswith(("non-finite state", "controller:"))


def test_saturation_is_reported():
    r = run(
        config=SimulationConfig(
            scenario="line",
            duration=3.0,
            start_offset=1.0,
            params=P.replace(steer_rate_max=0.3),
            transient=0.0,
        )
    )
    assert r.metrics["saturated_fraction"] > 0
    assert np.abs(r.get("steer_rate")).max() <= 0.3 + 1e-12


def test_config_and_result_round_trip(tmp_path):
    from bikebot_drake.loop.run import Result

    cfg = SimulationConfig(
        scenario="line",
        duration=1.0,
        gains=EicGains(a0=150.0),
        params=P.replace(m_b=50.0),
        sensors="paper",
        seed=5,
    )
    assert SimulationConfig.from_json(cfg.to_json()) == cfg
    with pytest.raises(ValueError, match="SimulationConfig has no field 'colour'"):
        SimulationConfig.from_dict({"colour": "red"})
    r = run(config=cfg)
    r.save(tmp_path)
    back = Result.load(tmp_path)
    assert back.config == cfg and back.metrics == r.metrics
    np.testing.assert_array_equal(back.get("roll"), r.get("roll"))
    with pytest.raises(KeyError, match="no series 'rol'"):
        r.get("rol")


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(scenario="spiral"), r"SimulationConfig\.scenario must be one of"),
        (dict(sensors="perfect"), r"SimulationConfig\.sensors must be one of"),
        (dict(duration=0.0), r"SimulationConfig\.duration must be a finite number > 0"),
        (dict(period=-0.01), r"SimulationConfig\.period must be None or > 0 s"),
        (dict(seed=-1), r"SimulationConfig\.seed must be an integer >= 0"),
        (dict(speed=9.0), r"exceeds BikebotParams\.v_max"),
    ],
)
def test_bad_configs_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        SimulationConfig(**kwargs)


@pytest.mark.parametrize("period", [None, 0.01])
def test_controller_converts_to_autodiff_with_exact_derivatives(period):
    from pydrake.autodiffutils import InitializeAutoDiff
    from pydrake.systems.analysis import Simulator_

    x = np.array([0.1, -0.2, 0.05, 2.0, 0.1, 0.1, 0.01, 0.02, 0.3])
    ref = line_reference(2.0)
    ad = EicController(P, EicGains(), period=period).ToAutoDiffXd()
    ctx = ad.CreateDefaultContext()
    ad.GetInputPort("state").FixValue(ctx, InitializeAutoDiff(x).ravel())
    ad.GetInputPort("reference").FixValue(ctx, np.array([AutoDiffXd(r) for r in ref]))
    if period is not None:
        Simulator_[AutoDiffXd](ad, ctx).AdvanceTo(0.001)  # take the first sample
    u = ad.GetOutputPort("actuation").Eval(ctx)
    jac = np.array([ui.derivatives() for ui in u[:2]])
    h = 1e-4  # the BEM is solved to 1e-11 relative: smaller steps difference its tolerance

    def f(z):
        return eic_control(P, EicGains(), z, ref)[0][:2]

    fd = np.column_stack([(f(x + h * e) - f(x - h * e)) / (2 * h) for e in np.eye(9)])
    np.testing.assert_allclose(jac, fd, rtol=1e-5, atol=1e-5)


def test_external_input_fed_into_eq_2_gives_the_commanded_jerk():
    # Eq. (7) inverts Eq. (2): r''' = R_psi u^ext - Psi psi' must equal u_N, on a
    # batch of random states (speed away from the singular standstill).
    from bikebot_drake.controllers.eic_laws import external_input
    from bikebot_drake.plant.equations import rear_contact_jerk

    rng = np.random.default_rng(7)
    n = 500
    speed, accel = rng.uniform(0.3, 5.0, n), rng.normal(0, 1, n)
    yaw, yaw_rate_ = rng.uniform(-np.pi, np.pi, n), rng.normal(0, 1, n)
    u_N = rng.normal(0, 3, (2, n))
    u_r, u_psi = external_input(speed, accel, yaw, yaw_rate_, u_N)
    np.testing.assert_allclose(rear_contact_jerk(speed, accel, yaw, yaw_rate_, u_r, u_psi), u_N, atol=1e-10)

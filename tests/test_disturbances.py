"""Plant disturbances (gusts, a flywheel spinning down): the "disturbance"
input of DisturbedBikebotPlant and the Disturbance source that feeds it.

The gust's effect is derived here independently of the equations module: a
short roll-torque pulse of impulse P on the upright bike at rest changes its
roll rate by P / J_t, J_t = m_b h_b^2 + J_b + I_z / 2 the roll inertia about
the ground line (Eq. 12 at phi_w = 0), since every other roll torque vanishes
there. The spin input is checked against Eq. (11) by differentiation.
"""

import math

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from bikebot_drake.loop.faults import Disturbance, Faults
from bikebot_drake.params import BikebotParams
from bikebot_drake.plant.bikebot import BikebotPlant, DisturbedBikebotPlant

P = BikebotParams()


def _roll_inertia_by_hand(p):
    return p.m_b * p.h_b**2 + p.J_b + 0.5 * p.I_z  # point mass at h_b, the frame, a disc's diameter


def test_disturbance_source_gives_the_stated_impulses_and_decay():
    f = Faults(gust_impulse=6.0, gust_duration=0.1, gust_start=2.0, gust_interval=3.0,
               spindown_tau=4.0, spindown_start=1.0)  # fmt: skip
    src = Disturbance(f, omega_s=P.omega_s)
    t = np.arange(0.0, 12.0, 1e-4) + 0.5e-4  # midpoints
    torque = np.array([src.value(ti)[0] for ti in t])
    for k, start in enumerate((2.0, 5.0, 8.0, 11.0)):  # one pulse every 3 s, alternating
        window = (t >= start - 1.0) & (t < start + 1.0)
        assert np.sum(torque[window]) * 1e-4 == pytest.approx((-1) ** k * 6.0, rel=1e-3)
    assert np.all(torque[t < 2.0] == 0.0)
    assert np.count_nonzero(torque) * 1e-4 == pytest.approx(4 * 0.1, rel=1e-2)
    assert src.value(0.5)[1] == P.omega_s and src.value(1.0)[1] == P.omega_s
    assert src.value(5.0)[1] == pytest.approx(P.omega_s / math.e)
    ctx = src.CreateDefaultContext()
    ctx.SetTime(2.05)
    np.testing.assert_allclose(src.get_output_port().Eval(ctx), [60.0, P.omega_s * math.exp(-1.05 / 4)])


@pytest.mark.parametrize("impulse", [2.0, -5.0])
def test_a_short_pulse_changes_the_roll_rate_by_impulse_over_roll_inertia(impulse):
    """Open loop, upright at rest, no actuation: a 10 ms pulse of impulse P."""
    builder = DiagramBuilder()
    plant = builder.AddSystem(DisturbedBikebotPlant(P, np.zeros(9)))
    zero = builder.AddSystem(ConstantVectorSource(np.zeros(3)))
    gust = builder.AddSystem(
        Disturbance(Faults(gust_impulse=impulse, gust_duration=0.01, gust_start=0.0), P.omega_s)
    )
    builder.Connect(zero.get_output_port(), plant.GetInputPort("actuation"))
    builder.Connect(gust.get_output_port(), plant.GetInputPort("disturbance"))
    diagram = builder.Build()
    sim = Simulator(diagram)
    sim.get_mutable_integrator().set_maximum_step_size(1e-3)
    sim.AdvanceTo(0.01)
    x = plant.GetOutputPort("state").Eval(plant.GetMyContextFromRoot(sim.get_context()))
    # gravity acts on the roll the pulse builds up: m g h_b phi, of relative size m g h_b tau^2 / (6 J_t)
    assert x[7] == pytest.approx(impulse / _roll_inertia_by_hand(P), rel=1e-3)
    assert x[6] == pytest.approx(0.5 * impulse * 0.01 / _roll_inertia_by_hand(P), rel=2e-3)
    assert np.all(x[[0, 1, 2, 3, 4, 5, 8]] == 0.0)  # nothing else moves


def test_autodiff_derivatives_of_the_roll_acceleration_follow_eq_11_and_12():
    """d phi_b''/d tau = 1 / J_t; d phi_b''/d omega = -I_z cos(phi_w) (u_w +
    psi' sin(phi_b)) / J_t (Eq. 11 with J_t of Eq. 12), on the AutoDiffXd plant."""
    plant = DisturbedBikebotPlant(P).ToAutoDiffXd()
    ctx = plant.CreateDefaultContext()
    speed, steer, roll, pivot, u_w = 2.0, 0.1, 0.05, 0.3, 0.7
    x = np.zeros(9)
    x[[3, 5, 6, 8]] = speed, steer, roll, pivot
    ctx.SetContinuousState([AutoDiffXd(v) for v in x])
    plant.GetInputPort("actuation").FixValue(ctx, [AutoDiffXd(v) for v in (0.0, 0.0, u_w)])
    d = [AutoDiffXd(3.0, [1.0, 0.0]), AutoDiffXd(0.5 * P.omega_s, [0.0, 1.0])]
    plant.GetInputPort("disturbance").FixValue(ctx, d)
    grad = plant.EvalTimeDerivatives(ctx).CopyToVector()[7].derivatives()
    J_t = P.m_b * P.h_b**2 + P.J_b + 0.5 * P.I_z * (1 + math.sin(pivot) ** 2)
    yaw_rate = speed * math.tan(steer) * math.cos(P.eps) / (P.l * math.cos(roll))
    assert grad[0] == pytest.approx(1 / J_t, rel=1e-12)
    want = -P.I_z * math.cos(pivot) * (u_w + yaw_rate * math.sin(roll)) / J_t
    assert grad[1] == pytest.approx(want, rel=1e-12)


def test_the_symbolic_plant_carries_the_disturbance():
    from pydrake.symbolic import Variable

    plant = DisturbedBikebotPlant(P).ToSymbolic()
    ctx = plant.CreateDefaultContext()
    tau = Variable("tau")
    plant.GetInputPort("actuation").FixValue(ctx, np.zeros(3))
    plant.GetInputPort("disturbance").FixValue(ctx, np.array([tau, P.omega_s], dtype=object))
    roll_accel = plant.EvalTimeDerivatives(ctx).CopyToVector()[7]
    assert roll_accel.Differentiate(tau).Evaluate() == pytest.approx(1 / _roll_inertia_by_hand(P))


def test_gusts_and_spindown_are_systems_of_the_diagram():
    from bikebot_drake.loop.build import build_diagram
    from bikebot_drake.simulation import SimulationConfig
    from bikebot_drake.whipple_simulation import WhippleConfig

    cfg = SimulationConfig(scenario="line", speed=2.1, duration=1.0)
    plain, h = build_diagram(cfg)
    assert type(h["plant"]) is BikebotPlant and "disturbance" not in {
        s.get_name() for s in plain.GetSystems()
    }
    for faults in (Faults(gust_impulse=3.0), Faults(spindown_tau=2.0)):
        diagram, h = build_diagram(cfg, faults)
        assert type(h["plant"]) is DisturbedBikebotPlant
        assert isinstance(h["disturbance"], Disturbance) and h["disturbance"].faults == faults
    with pytest.raises(TypeError, match="riderless closed loop"):
        build_diagram(WhippleConfig(scenario="line", speed=2.1, duration=1.0), Faults(gust_impulse=3.0))


def test_a_gust_campaign_value_and_its_settings():
    from bikebot_drake.scenarios.campaign import _settings, faults_of

    assert faults_of("gust", 4.0) == Faults(gust_impulse=4.0)
    assert faults_of("spindown", 3.0) == Faults(spindown_tau=3.0)
    assert _settings("gust")["pulse_duration_s"] == Faults().gust_duration
    with pytest.raises(ValueError, match=r"--fault spindown --values -1: Faults.spindown_tau must be > 0"):
        faults_of("spindown", -1.0)


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (["--fault", "spindown", "--values", "0"], "--fault spindown --values 0"),
        (["--fault", "gust", "--values", "nan"], "--fault gust --values nan"),
    ],
)
def test_gust_and_spindown_bad_values_exit_2_with_one_line(args, match, tmp_path, capsys):
    from bikebot_drake.cli import main

    assert main(["campaign", *args, "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and match in err, err


def test_the_campaign_figure_puts_wide_value_ranges_on_a_log_axis():
    import matplotlib

    matplotlib.use("Agg")
    from bikebot_drake.viz.robustness import plot_campaign

    def summary(values):
        rows = [{"value": v, "runs": 8, "success_rate": 1.0 if v > 500 else 0.0, "ci95": [0.0, 1.0],
                 "position_error_mean_m": 0.1 if v > 500 else None} for v in values]  # fmt: skip
        sc = {"scenario": "stationary", "radius_m": None, "speed_mps": 0.0, "duration_s": 30.0,
              "sensors": "ideal", "controller": "Cbar"}  # fmt: skip
        return {"fault": "spindown", "scenario": sc, "results": rows}

    fig = plot_campaign(summary([10000, 3000, 1000, 300, 100]))
    assert [a.get_xscale() for a in fig.axes[:2]] == ["log", "log"]
    assert sorted(fig.axes[0].get_xticks()) == [100, 300, 1000, 3000, 10000]
    assert plot_campaign(summary([5, 10, 20, 30, 40])).axes[0].get_xscale() == "linear"


def test_the_campaign_figure_leaves_room_above_the_largest_error():
    import matplotlib

    matplotlib.use("Agg")
    from bikebot_drake.viz.robustness import plot_campaign

    sc = {"scenario": "figure8", "radius_m": 6.0, "speed_mps": 2.1, "duration_s": 30.0,
          "sensors": "paper", "controller": "C"}  # fmt: skip
    errors = [0.138, 0.136, None]
    rows = [{"value": v, "runs": 8, "success_rate": 0.0 if e is None else 1.0, "ci95": [0.0, 1.0],
             "position_error_mean_m": e} for v, e in zip([0.8, 0.9, 1.1], errors, strict=True)]  # fmt: skip
    lo, hi = plot_campaign({"fault": "mismatch:m_b", "scenario": sc, "results": rows}).axes[1].get_ylim()
    assert lo == 0 and hi >= 1.1 * max(e for e in errors if e is not None)  # room above the top marker
    none = [{**r, "position_error_mean_m": None, "success_rate": 0.0} for r in rows]
    assert plot_campaign({"fault": "mismatch:m_b", "scenario": sc, "results": none}).axes[1].get_ylim()[1] > 0

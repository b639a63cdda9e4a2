"""trajectories/progress.py's law and its Drake source against the module
docstring, typed in here (issue 16: PathFollowingSource met only
closed-loop runs).

sigma_e = clip((e_stop - |e_n|) / (e_stop - e_start), 0, 1), sigma_f =
feasibility_rate while saturated, sigma = rho_min + (1 - rho_min)
min(sigma_e, sigma_f); the three lags rho_i' = a (rho_(i-1) - rho_i) with
rho_0 = sigma, tau' = rho_3; settings not the defaults, so a constant of the
code cannot pass for a setting.
"""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from bikebot_drake.controllers.eic_laws import DIAGNOSTIC_NAMES
from bikebot_drake.trajectories import Circle
from bikebot_drake.trajectories.progress import (
    PathFollowing,
    PathFollowingSource,
    progress_rates,
    progress_target,
)

CFG = PathFollowing(
    enabled=True, error_start_m=0.4, error_stop_m=1.2, feasibility_rate=0.3, filter_rate_per_s=4.0,
    min_rate=0.2, period=0.02,
)  # fmt: skip
CIRCLE = Circle(radius=4.0, speed=2.0)


def _sigma_by_hand(cfg, cross, saturated):
    e = min(max((cfg.error_stop_m - abs(cross)) / (cfg.error_stop_m - cfg.error_start_m), 0.0), 1.0)
    f = cfg.feasibility_rate if saturated else 1.0
    return cfg.min_rate + (1 - cfg.min_rate) * min(e, f)


@pytest.mark.parametrize("cross", [0.0, 0.39, 0.4, 0.5, -0.8, 1.1, 1.2, -3.0])
@pytest.mark.parametrize("saturated", [0.0, 1.0])
def test_target_is_the_docstrings_sigma(cross, saturated):
    assert progress_target(CFG, cross, saturated) == pytest.approx(
        _sigma_by_hand(CFG, cross, saturated), rel=1e-14, abs=1e-15
    )


def test_lags_follow_one_another_at_the_filter_rate():
    rho = np.array([0.9, 0.6, 0.5])
    np.testing.assert_allclose(progress_rates(CFG, rho, 0.3), [4.0 * -0.6, 4.0 * 0.3, 4.0 * 0.1], rtol=1e-14)


def _source(diag=None, cfg=CFG):
    src = PathFollowingSource(CIRCLE, cfg, DIAGNOSTIC_NAMES)
    context = src.CreateDefaultContext()
    values = dict.fromkeys(DIAGNOSTIC_NAMES, 0.0) | (diag or {})
    src.get_input_port(0).FixValue(context, [values[n] for n in DIAGNOSTIC_NAMES])
    return src, context


def test_starts_on_the_nominal_schedule_with_the_plain_reference():
    src, context = _source()
    np.testing.assert_array_equal(context.get_continuous_state_vector().CopyToVector(), [0, 1, 1, 1])
    ref = src.GetOutputPort("reference").Eval(context)
    np.testing.assert_allclose(ref, CIRCLE.reference_vector(0.0), rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(src.GetOutputPort("progress").Eval(context), [0.0, 1.0, 1.0, 0.0])
    assert src.get_input_port(0).size() == len(DIAGNOSTIC_NAMES)
    assert src.get_input_port(0).get_name() == "diagnostics"  # the name loop/build.py connects
    assert [src.get_output_port(i).get_name() for i in range(2)] == ["reference", "progress"]


def _cross_by_hand(tau, e_x, e_y):
    """e_p across the circle's travel at tau: +right of the velocity."""
    d = CIRCLE.derivatives(np.asarray(tau))
    vx, vy = float(d[1][0]), float(d[1][1])
    return (vx * e_y - vy * e_x) / math.hypot(vx, vy)


@pytest.mark.parametrize("saturated", [0.0, 1.0])
def test_the_update_reads_the_errors_across_the_travel_at_tau(saturated):
    src, context = _source({"e_x": 0.3, "e_y": -0.7, "saturated": saturated})
    tau = 2.5  # the circle's heading there is 1.25 rad: the two errors both count
    context.SetContinuousState([tau, 0.8, 0.7, 0.6])
    sigma = src.EvalUniquePeriodicDiscreteUpdate(context).get_vector(0).GetAtIndex(0)
    assert sigma == pytest.approx(_sigma_by_hand(CFG, _cross_by_hand(tau, 0.3, -0.7), saturated), rel=1e-12)
    assert sigma < 1.0


def test_derivatives_and_progress_follow_the_state():
    src, context = _source()
    context.SetContinuousState([3.0, 0.8, 0.7, 0.6])
    context.get_mutable_discrete_state(0).SetAtIndex(0, 0.5)
    context.SetTime(3.4)
    xdot = src.EvalTimeDerivatives(context).CopyToVector()
    np.testing.assert_allclose(xdot, [0.6, 4.0 * (0.5 - 0.8), 4.0 * 0.1, 4.0 * 0.1], rtol=1e-14)
    np.testing.assert_allclose(src.GetOutputPort("progress").Eval(context), [3.0, 0.6, 0.5, 0.4], rtol=1e-14)
    # the reference: p(tau) and p'(tau) rho (chain rule, first two orders)
    ref = src.GetOutputPort("reference").Eval(context)
    d = CIRCLE.derivatives(np.asarray(3.0))
    np.testing.assert_allclose(ref[0:2], np.asarray(d[0], float), rtol=1e-14)
    np.testing.assert_allclose(ref[2:4], 0.6 * np.asarray(d[1], float), rtol=1e-14)


def test_the_target_is_re_read_every_period():
    src, context = _source({"e_x": 0.0, "e_y": 2.0})  # beyond error_stop_m
    sim = Simulator(src, context)
    sim.AdvanceTo(0.5 * CFG.period)
    assert context.get_discrete_state(0).GetAtIndex(0) == pytest.approx(CFG.min_rate)
    src.get_input_port(0).FixValue(context, np.zeros(len(DIAGNOSTIC_NAMES)))
    sim.AdvanceTo(0.9 * CFG.period)
    assert context.get_discrete_state(0).GetAtIndex(0) == pytest.approx(CFG.min_rate)  # held
    sim.AdvanceTo(1.1 * CFG.period)
    assert context.get_discrete_state(0).GetAtIndex(0) == 1.0  # re-read at one period


def test_a_source_needs_a_trajectory():
    with pytest.raises(TypeError, match=r"^PathFollowingSource needs a Trajectory, got str$"):
        PathFollowingSource("circle", CFG, DIAGNOSTIC_NAMES)


@pytest.mark.parametrize(
    "kwargs,match",
    [
        ({"enabled": 1}, r"^PathFollowing\.enabled must be true or false, got 1$"),
        (
            {"error_start_m": -0.1},
            r"^PathFollowing\.error_start_m must be a finite number >= 0 m, got -0\.1$",
        ),
        ({"error_stop_m": 0.0}, r"^PathFollowing\.error_stop_m must be a finite number > 0 m, got 0\.0$"),
        (
            {"feasibility_rate": 1.01},
            r"^PathFollowing\.feasibility_rate must be a finite number in \[0, 1\] \(1\)",
        ),
        ({"feasibility_rate": -0.01}, r"^PathFollowing\.feasibility_rate must be"),
        ({"min_rate": 1.5}, r"^PathFollowing\.min_rate must be a finite number in \[0, 1\] \(1\), got 1\.5$"),
        ({"filter_rate_per_s": -1.0}, r"^PathFollowing\.filter_rate_per_s must be a finite number > 0 1/s"),
        ({"period": math.inf}, r"^PathFollowing\.period must be a finite number > 0 s, got inf$"),
        ({"period": 0.0}, r"^PathFollowing\.period must be a finite number > 0 s, got 0\.0$"),
        ({"filter_rate_per_s": 0.0}, r"^PathFollowing\.filter_rate_per_s must be a finite number > 0 1/s"),
        ({"period": True}, r"^PathFollowing\.period must be a finite number > 0 s, got True$"),
        ({"min_rate": "0.5"}, r"^PathFollowing\.min_rate must be"),
        (
            {"error_start_m": 1.5},
            r"^PathFollowing\.error_stop_m = 1\.5 m must exceed error_start_m = 1\.5 m$",
        ),
    ],
)
def test_bad_settings_give_the_field_value_and_rule(kwargs, match):
    with pytest.raises(ValueError, match=match):
        PathFollowing(**({"error_stop_m": 1.5} if "error_start_m" in kwargs else {}) | kwargs)


def test_the_edges_of_each_range_are_accepted():
    cfg = PathFollowing(error_start_m=0.0, feasibility_rate=1.0, min_rate=0.0)
    assert cfg.min_rate == 0.0 and cfg.feasibility_rate == 1.0
    assert PathFollowing(feasibility_rate=0.0, min_rate=1.0).min_rate == 1.0
    small = PathFollowing(error_start_m=0.1, error_stop_m=0.5, filter_rate_per_s=0.5, period=0.001)
    assert (small.error_stop_m, small.filter_rate_per_s, small.period) == (0.5, 0.5, 0.001)

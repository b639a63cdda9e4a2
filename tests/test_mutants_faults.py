"""The fault systems and their config (loop/faults.py) alone, against their
docstrings: every bad value named in one error, the delay line's steps,
the GPS fix held only while lost, the pivot stuck from its time on
(docs/testing.md, scores)."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from bikebot_drake.loop.faults import MISMATCH_PARAMS, Faults, GpsDropout, StuckPivot
from bikebot_drake.params import BikebotParams


def test_the_defaults_are_no_fault():
    f = Faults()
    p = BikebotParams()
    assert f.controller_params(p) is p
    assert f.delay_line(0.01) == (0.0, 0) and f.delay_line(None) == (0.0, 0)
    assert (f.noise_scale, f.roll_bias, f.gps_dropout, f.steer_rate_scale, f.pivot_stuck_at) == (
        1.0,
        0.0,
        0.0,
        1.0,
        None,
    )


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(delay=-0.01), r"Faults\.delay must be a finite number >= 0, got -0\.01"),
        (dict(noise_scale=math.inf), r"Faults\.noise_scale must be a finite number >= 0, got inf"),
        (dict(gps_dropout=-1.0), r"Faults\.gps_dropout must be a finite number >= 0"),
        (dict(gps_dropout_start=math.nan), r"Faults\.gps_dropout_start must be a finite number >= 0"),
        (dict(mismatch_param="mass"), r"Faults\.mismatch_param must be one of .*'m_b'.*, got 'mass'"),
        (dict(mismatch_scale=0.0), r"Faults\.mismatch_scale must be > 0, got 0\.0"),
        (dict(mismatch_scale=math.nan), r"Faults\.mismatch_scale must be > 0"),
        (dict(roll_bias=math.inf), r"Faults\.roll_bias must be finite \(rad\), got inf"),
        (dict(steer_rate_scale=0.0), r"Faults\.steer_rate_scale must lie in \(0, 1\], got 0\.0"),
        (dict(steer_rate_scale=1.01), r"Faults\.steer_rate_scale must lie in \(0, 1\], got 1\.01"),
        (dict(pivot_stuck_at=-0.5), r"Faults\.pivot_stuck_at must be >= 0 s or None, got -0\.5"),
        (dict(pivot_stuck_at=math.nan), r"Faults\.pivot_stuck_at must be >= 0 s or None"),
    ],
)
def test_bad_faults_raise_naming_the_field_and_value(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Faults(**kwargs)


def test_the_edges_of_the_allowed_ranges_are_allowed():
    Faults(
        delay=0.0,
        noise_scale=0.0,
        gps_dropout=0.0,
        gps_dropout_start=0.0,
        steer_rate_scale=1.0,
        pivot_stuck_at=0.0,
    )


@pytest.mark.parametrize("name", MISMATCH_PARAMS)
def test_a_mismatch_scales_only_its_parameter_for_the_controllers(name):
    p = BikebotParams()
    q = Faults(mismatch_param=name, mismatch_scale=1.3).controller_params(p)
    assert getattr(q, name) == pytest.approx(1.3 * getattr(p, name))
    others = [f for f in ("m_b", "h_b", "J_b", "l", "l_t", "I_z", "omega_s", "g", "steer_max") if f != name]
    assert all(getattr(q, f) == getattr(p, f) for f in others)


def test_the_delay_line_steps_at_the_common_divisor_of_delay_and_period():
    # (steps + 1) * step is the delay: the line holds steps + 1 samples
    assert Faults(delay=0.01).delay_line(0.01) == pytest.approx((0.01, 0))
    assert Faults(delay=0.03).delay_line(0.01) == pytest.approx((0.01, 2))
    assert Faults(delay=0.05).delay_line(0.025) == pytest.approx((0.025, 1))
    assert Faults(delay=0.0125).delay_line(0.01) == pytest.approx((0.0025, 4))
    assert Faults(delay=0.015).delay_line(0.01) == pytest.approx((0.005, 2))
    assert Faults(delay=0.0101).delay_line(0.01) == pytest.approx((0.0001, 100))
    for d in (0.0125, 0.015, 0.0175, 0.02, 0.0371):
        step, n = Faults(delay=d).delay_line(0.01)
        assert step * (n + 1) == pytest.approx(d) and round(0.01 / step) * step == pytest.approx(0.01)
    with pytest.raises(
        ValueError, match=r"Faults\.delay = 0\.01234 s is not a multiple of the period 0\.01 s / 100"
    ):
        Faults(delay=0.01234).delay_line(0.01)
    with pytest.raises(
        ValueError, match=r"^an actuation delay needs a sampled controller \(config\.period\)$"
    ):
        Faults(delay=0.03).delay_line(None)


@pytest.mark.parametrize("delay", [0.01, 0.0125, 0.015, 0.0175, 0.02, 0.03])
def test_the_delay_line_shifts_a_held_signal_by_exactly_the_delay(delay):
    """A signal held every 10 ms (as the controllers' outputs are: a
    ZeroOrderHold of u = t, updated at the same instants as the line) leaves
    the line ``delay`` later, also for a delay that is not a whole period:
    y(t) = hold(t - delay). (Until this test the line had ``delay / period``
    steps and shifted a held signal by one period more than asked.)"""
    from pydrake.systems.primitives import DiscreteTimeDelay, ZeroOrderHold

    period = 0.01
    step, n = Faults(delay=delay).delay_line(period)
    b = DiagramBuilder()
    src = b.AddSystem(
        TrajectorySource(PiecewisePolynomial.FirstOrderHold([0.0, 1.0], np.array([[0.0, 1.0]])))
    )
    zoh = b.AddSystem(ZeroOrderHold(period, 1))
    line = b.AddSystem(DiscreteTimeDelay(step, n, 1))
    b.Connect(src.get_output_port(), zoh.get_input_port())
    b.Connect(zoh.get_output_port(), line.get_input_port())
    diagram = b.Build()
    sim = Simulator(diagram)
    ctx = line.GetMyContextFromRoot(sim.get_mutable_context())
    for t in np.arange(0.0513, 0.3, 0.0071):  # between the updates
        sim.AdvanceTo(t)
        held = period * math.floor((t - delay) / period + 1e-9)
        assert line.get_output_port().Eval(ctx)[0] == pytest.approx(held, abs=1e-12), t


def _run(system, truth_rows, times, t_end, sample_times):
    b = DiagramBuilder()
    src = b.AddSystem(TrajectorySource(PiecewisePolynomial.FirstOrderHold(times, truth_rows)))
    sys_ = b.AddSystem(system)
    b.Connect(src.get_output_port(), sys_.get_input_port())
    sim = Simulator(b.Build())
    ctx = sys_.GetMyContextFromRoot(sim.get_mutable_context())
    out = []
    for t in sample_times:
        sim.AdvanceTo(t)
        out.append(sys_.get_output_port().Eval(ctx).copy())
    return np.array(out)


def test_gps_dropout_holds_the_last_fix_only_while_lost():
    x0 = np.arange(1.0, 10.0)
    rows = np.column_stack([x0, x0 + np.r_[10.0, -10.0, np.ones(7)]])  # x, y move 10 m over 10 s
    drop = GpsDropout(start=1.0, duration=0.5, period=0.01, initial_state=x0)
    out = _run(drop, rows, [0.0, 10.0], 2.0, [0.505, 1.2, 1.495, 1.6])
    x = lambda t: x0[0] + t  # noqa: E731
    assert out[0][0] == pytest.approx(x(0.505))  # not lost: passes through
    # lost: the fix taken at the last sample before 1.0 s (0.99 s), in x and y only
    assert out[1][0] == pytest.approx(x(0.99)) and out[2][0] == pytest.approx(x(0.99))
    assert out[1][1] == pytest.approx(x0[1] - 0.99)
    assert out[1][2] == pytest.approx(x0[2] + 0.12)  # the other channels pass through
    assert out[3][0] == pytest.approx(x(1.6))  # found again after 1.5 s
    # lost on [start, start + duration): at 1.5 s exactly the fix is back
    again = GpsDropout(start=1.0, duration=0.5, period=0.01, initial_state=x0)
    assert _run(again, rows, [0.0, 10.0], 2.0, [1.5])[0][0] == pytest.approx(x(1.5))
    # the default context holds the initial fix (a dropout from t = 0 holds it)
    d0 = GpsDropout(start=0.0, duration=1.0, period=0.01, initial_state=x0)
    np.testing.assert_allclose(_run(d0, rows, [0.0, 10.0], 1.0, [0.5])[0][:2], x0[:2])
    bare = GpsDropout(start=0.0, duration=1.0, period=0.01)
    np.testing.assert_array_equal(_run(bare, rows, [0.0, 10.0], 1.0, [0.5])[0][:2], [0.0, 0.0])


def test_ports_are_named_as_documented():
    d = GpsDropout(start=1.0, duration=0.5, period=0.01)
    assert d.get_input_port().get_name() == d.get_output_port().get_name() == "measured_state"
    s = StuckPivot(at=1.0)
    assert s.get_input_port().get_name() == s.get_output_port().get_name() == "actuation"


def test_the_pivot_sticks_from_its_time_on_and_not_before():
    s = StuckPivot(at=2.0)
    ctx = s.CreateDefaultContext()
    s.get_input_port().FixValue(ctx, np.array([1.0, 2.0, 3.0]))
    for t, expected in ((0.0, 3.0), (1.999, 3.0), (2.0, 0.0), (5.0, 0.0)):
        ctx.SetTime(t)
        np.testing.assert_array_equal(s.get_output_port().Eval(ctx), [1.0, 2.0, expected])

"""Reference trajectories: closed-form derivatives against finite differences,
geometry, continuity of the "8", the speed profile, and bad input."""

import math

import numpy as np
import pytest

from bikebot_drake.params import BikebotParams
from bikebot_drake.trajectories import (
    Circle,
    FigureEight,
    Line,
    SmoothFigureEight,
    SpeedProfileLine,
    TrajectorySource,
)

TRAJECTORIES = [
    Line(speed=1.7, heading=0.4, start=(1.0, -2.0)),
    Circle(radius=4.0, speed=2.1),
    Circle(radius=6.0, speed=2.6, turn=-1),
    FigureEight(radius=4.0, speed=2.1),
    SmoothFigureEight(radius=6.0, speed=2.1),
    SpeedProfileLine(speed=2.0, t_rest=2.0, t_accel=4.0, t_cruise=3.0, t_decel=5.0, t_rest_end=2.0),
]


def _interior_times(traj, n=40):
    """Times away from the "8"'s lap switches (where the acceleration jumps)."""
    t = np.linspace(0.05, traj.duration - 0.05, n)
    if isinstance(traj, FigureEight):
        t = t[np.abs(np.mod(t + 0.5 * traj.lap_time, traj.lap_time) - 0.5 * traj.lap_time) > 0.05]
    return t


@pytest.mark.parametrize("traj", TRAJECTORIES, ids=lambda tr: type(tr).__name__)
def test_derivatives_agree_with_finite_differences(traj):
    t = _interior_times(traj)
    h = 1e-4
    d = traj.derivatives(t)
    assert d.shape == (5, 2, t.size)
    for k in range(1, 5):
        fd = (traj.derivatives(t + h)[k - 1] - traj.derivatives(t - h)[k - 1]) / (2 * h)
        scale = max(1.0, np.abs(d[k]).max())
        np.testing.assert_allclose(d[k], fd, atol=1e-5 * scale, err_msg=f"order {k}")


@pytest.mark.parametrize("traj", TRAJECTORIES, ids=lambda tr: type(tr).__name__)
def test_scalar_time_and_source_system(traj):
    t = 1.234
    vec = traj.reference_vector(t)
    assert vec.shape == (10,)
    np.testing.assert_allclose(vec[0::2], traj.derivatives(t)[:, 0])
    src = TrajectorySource(traj)
    ctx = src.CreateDefaultContext()
    ctx.SetTime(t)
    np.testing.assert_allclose(src.GetOutputPort("reference").Eval(ctx), vec)
    assert not src.HasAnyDirectFeedthrough()


def test_circle_geometry():
    c = Circle(radius=4.0, speed=2.1, turn=1)
    t = np.linspace(0, c.duration, 200)
    d = c.derivatives(t)
    np.testing.assert_allclose(np.hypot(d[0, 0], d[0, 1] - 4.0), 4.0)
    np.testing.assert_allclose(np.hypot(*d[1]), 2.1)
    np.testing.assert_allclose(np.hypot(*d[2]), 2.1**2 / 4.0)
    # Turning right is positive yaw rate: cross(v, a) > 0 with Y to the right.
    assert np.all(d[1, 0] * d[2, 1] - d[1, 1] * d[2, 0] > 0)
    assert c.initial_state()["yaw"] == pytest.approx(0.0, abs=1e-15)


def test_figure_eight_is_continuous_in_position_and_velocity_and_jumps_in_curvature():
    f = FigureEight(radius=6.0, speed=2.1)
    T = f.lap_time
    for ts in (T, 2 * T, 3 * T):
        before, after = f.derivatives(ts - 1e-9), f.derivatives(ts + 1e-9)
        np.testing.assert_allclose(before[0], after[0], atol=1e-7)
        np.testing.assert_allclose(before[1], after[1], atol=1e-7)
        # the lateral acceleration flips from one side to the other: a jump of 2 v^2 / R
        assert np.hypot(*(after[2] - before[2])) == pytest.approx(2 * 2.1**2 / 6.0, rel=1e-6)
    # one lap each way: right circle centred at +R, left at -R
    t = np.linspace(0, T, 50, endpoint=False)
    assert np.all(f.position(t)[1] >= -1e-12) and np.all(f.position(t + T)[1] <= 1e-12)


def test_speed_profile_line():
    tr = SpeedProfileLine(speed=2.0, t_rest=3.0, t_accel=4.0, t_cruise=5.0, t_decel=6.0, t_rest_end=2.0)
    s = tr.arc(np.array([0.0, 2.9, 7.5, 12.0, 18.5, 20.0]))
    np.testing.assert_allclose(s[1], [0, 0, 2.0, 2.0, 0, 0], atol=1e-12)
    assert s[0, -1] == pytest.approx(2.0 * (4.0 / 2 + 5.0 + 6.0 / 2))
    # C^3 speed: jerk and snap continuous across every ramp end
    for tb in (3.0, 7.0, 12.0, 18.0):
        np.testing.assert_allclose(tr.arc(tb - 1e-9), tr.arc(tb + 1e-9), atol=1e-6)
    assert tr.duration == 20.0
    t = np.linspace(0, tr.duration, 400)
    assert np.all(tr.arc(t)[1] >= -1e-12) and np.all(tr.arc(t)[1] <= 2.0 + 1e-12)
    assert tr.initial_state() == {"x": 0.0, "y": 0.0, "yaw": 0.0, "speed": 0.0, "accel": 0.0, "yaw_rate": 0.0}


def test_smooth_figure_eight_mean_speed():
    tr = SmoothFigureEight(radius=6.0, speed=2.1)
    t = np.linspace(0, tr.duration, 20001)[:-1]
    assert np.mean(np.hypot(*tr.derivatives(t)[1])) == pytest.approx(2.1, rel=1e-6)
    np.testing.assert_allclose(tr.position(0.0), tr.position(tr.duration), atol=1e-9)


@pytest.mark.parametrize(
    "make,match",
    [
        (lambda: Circle(radius=-4.0), r"Circle\.radius must be a finite number > 0 m, got -4\.0"),
        (lambda: Circle(radius=0.0), r"Circle\.radius must be"),
        (lambda: FigureEight(radius=math.nan), r"FigureEight\.radius must be a finite number"),
        (lambda: Circle(duration=0.0), r"Circle\.duration must be a finite number > 0 s"),
        (lambda: Line(duration=-1.0), r"Line\.duration must be"),
        (lambda: SpeedProfileLine(t_accel=0.0), r"SpeedProfileLine\.t_accel must be"),
        (lambda: Line(speed=0.0), r"Line\.speed must be"),
        (lambda: Line(speed=7.0), r"Line\.speed = 7 m/s exceeds BikebotParams\.v_max = 5 m/s"),
        (lambda: Line(speed=4.0, params=BikebotParams(v_max=3.0)), r"exceeds BikebotParams\.v_max = 3"),
        (lambda: Circle(radius=1.0, speed=1.0), r"needs a steering angle of 49\.5 deg, beyond .*steer_max"),
        (lambda: FigureEight(radius=3.0, speed=4.5), r"needs a lean of .* beyond BikebotParams\.roll_fall"),
        (lambda: SmoothFigureEight(radius=6.0, speed=4.0), r"peak speed = .* exceeds BikebotParams\.v_max"),
        (lambda: Circle(turn=0), r"Circle\.turn must be \+1 \(right\) or -1 \(left\)"),
        # SmoothFigureEight: its tightest turn is 0.42 R, at its own (lower) speed there
        (
            lambda: SmoothFigureEight(radius=3.0, speed=1.0),
            r"tightest turn is 0\.42 R\): turning radius 1\.2588\d* m needs a steering angle",
        ),
        (
            lambda: SmoothFigureEight(radius=6.0, speed=6.0, params=BikebotParams(v_max=20.0)),
            r"tightest turn is 0\.42 R\): .* needs a lean of",
        ),
    ],
)
def test_bad_references_raise(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_source_rejects_non_trajectories():
    with pytest.raises(TypeError, match="needs a Trajectory"):
        TrajectorySource(lambda t: t)

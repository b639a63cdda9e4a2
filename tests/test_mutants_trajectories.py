"""The reference trajectories (trajectories/library.py) against their
docstrings and against numerical derivatives of their own positions: every
bad option named in one error, the envelope checks, the default durations,
each derivative the derivative of the one before, and the initial state
the reference's own kinematics (docs/testing.md, scores)."""

import math

import numpy as np
import pytest

from bikebot_drake.params import BikebotParams
from bikebot_drake.trajectories.library import (
    Circle,
    FigureEight,
    Line,
    Rest,
    SmoothFigureEight,
    SpeedProfileLine,
    Trajectory,
)

P = BikebotParams()

BAD = [
    (Line, "speed", 0.0, "m/s"),
    (Line, "duration", -1.0, "s"),
    (Circle, "radius", math.nan, "m"),
    (Circle, "speed", -2.0, "m/s"),
    (Circle, "duration", 0.0, "s"),
    (FigureEight, "radius", 0.0, "m"),
    (FigureEight, "speed", math.inf, "m/s"),
    (FigureEight, "duration", -5.0, "s"),
    (SmoothFigureEight, "radius", -1.0, "m"),
    (SmoothFigureEight, "speed", 0.0, "m/s"),
    (SmoothFigureEight, "duration", 0.0, "s"),
    *((SpeedProfileLine, n, 0.0, "s") for n in ("t_rest", "t_accel", "t_cruise", "t_decel", "t_rest_end")),
    (SpeedProfileLine, "speed", -1.0, "m/s"),
    (Rest, "duration", 0.0, "s"),
]


@pytest.mark.parametrize("cls, name, value, unit", BAD, ids=lambda v: getattr(v, "__name__", str(v)))
def test_a_bad_option_raises_naming_class_option_unit_and_value(cls, name, value, unit):
    match = rf"^{cls.__name__}\.{name} must be a finite number > 0 {unit}, got {value!r}$".replace("(", r"\(")
    with pytest.raises(ValueError, match=match):
        cls(**{name: value})


@pytest.mark.parametrize("turn", [0, 2, -2, 1.5])
def test_circle_turn_is_plus_or_minus_one(turn):
    with pytest.raises(
        ValueError, match=rf"^Circle\.turn must be \+1 \(right\) or -1 \(left\), got {turn!r}$"
    ):
        Circle(turn=turn)


def test_the_envelope_names_the_owner_and_the_limit():
    with pytest.raises(ValueError, match=r"^Line\.speed = 6 m/s exceeds BikebotParams\.v_max = 5 m/s$"):
        Line(speed=6.0)
    with pytest.raises(ValueError, match=r"^SpeedProfileLine\.speed = 6 m/s exceeds BikebotParams\.v_max"):
        SpeedProfileLine(speed=6.0)
    with pytest.raises(ValueError, match=r"^Circle: turning radius 1 m needs a steering angle of 49\.5 deg"):
        Circle(radius=1.0, speed=1.0)
    with pytest.raises(
        ValueError, match=r"^FigureEight: 4\.5 m/s on a turning radius of 3 m needs a lean of 34\.6 deg"
    ):
        FigureEight(radius=3.0, speed=4.5)
    with pytest.raises(
        ValueError, match=r"^SmoothFigureEight\.peak speed = .* m/s exceeds BikebotParams\.v_max"
    ):
        SmoothFigureEight(speed=4.0)
    with pytest.raises(
        ValueError, match=r"^SmoothFigureEight \(radius is a shape scale; the tightest turn is 0\.42 R\)"
    ):
        SmoothFigureEight(radius=2.0, speed=2.0)


def test_default_durations_and_lap_times():
    c = Circle(radius=4.0, speed=2.0)
    assert c.lap_time == pytest.approx(2 * math.pi * 2.0) and c.duration == pytest.approx(2 * c.lap_time)
    assert Circle(turn=-1, duration=7.0).duration == 7.0
    e = FigureEight(radius=4.0, speed=2.0)
    assert e.lap_time == pytest.approx(4 * math.pi) and e.duration == pytest.approx(8 * math.pi)
    s = SmoothFigureEight()
    np.testing.assert_allclose(s.derivatives(s.duration)[:2], s.derivatives(0.0)[:2], atol=1e-9)  # one period
    assert not np.allclose(s.position(0.25 * s.duration), s.position(0.0))
    # the mean speed over the period is the requested one
    t = np.linspace(0.0, s.duration, 20001)[:-1]
    v = s.derivatives(t)[1]
    assert np.mean(np.hypot(v[0], v[1])) == pytest.approx(2.1, rel=1e-6)
    sp = SpeedProfileLine(t_rest=1.0, t_accel=2.0, t_cruise=3.0, t_decel=4.0, t_rest_end=5.0)
    assert sp.duration == 15.0


def _all():
    return [
        Line(speed=1.5, heading=0.4, start=(1.0, -2.0)),
        Circle(radius=5.0, speed=2.0),
        Circle(radius=5.0, speed=2.0, turn=-1),
        FigureEight(radius=4.0, speed=2.1),
        SmoothFigureEight(radius=6.0, speed=2.1),
        SpeedProfileLine(
            speed=2.0, t_rest=1.0, t_accel=2.0, t_cruise=1.5, t_decel=2.5, t_rest_end=1.0, heading=0.3
        ),
        Rest(heading=0.7, start=(2.0, 3.0)),
    ]


@pytest.mark.parametrize("traj", _all(), ids=lambda t: type(t).__name__)
def test_each_derivative_is_the_numerical_derivative_of_the_one_before(traj):
    h = 1e-5
    ts = np.linspace(0.3, 7.7, 23)
    # off the FigureEight's curvature steps and the profile's phase boundaries
    d, dp, dm = traj.derivatives(ts), traj.derivatives(ts + h), traj.derivatives(ts - h)
    for k in range(4):
        np.testing.assert_allclose(
            (dp[k] - dm[k]) / (2 * h), d[k + 1], atol=2e-5 * max(1, np.abs(d[k + 1]).max())
        )
    np.testing.assert_array_equal(traj.position(ts), d[0])
    assert traj.reference_vector(ts).shape == (10, ts.size)
    np.testing.assert_array_equal(traj.reference_vector(ts)[2:4], d[1])


def _forward(f, t, h):
    """Second-order forward difference f'(t) (the "8" turns the other way just before t = 0)."""
    return (-3 * f(t) + 4 * f(t + h) - f(t + 2 * h)) / (2 * h)


@pytest.mark.parametrize("traj", _all(), ids=lambda t: type(t).__name__)
@pytest.mark.parametrize("t", [0.0, 1.5, 2.2, 5.0])  # 1.5 s: the profile's ramp below 1 m/s
def test_the_initial_state_is_the_references_own_kinematics(traj, t):
    s = traj.initial_state(t)
    assert (s["x"], s["y"]) == pytest.approx(tuple(traj.position(t)), abs=1e-12)
    vel = lambda tt: _forward(traj.position, tt, 1e-6)  # noqa: E731
    speed = lambda tt: float(np.hypot(*vel(tt)))  # noqa: E731
    if speed(t) > 1e-6:
        v = vel(t)
        assert s["speed"] == pytest.approx(speed(t), abs=1e-6)
        assert math.cos(s["yaw"] - math.atan2(v[1], v[0])) == pytest.approx(1.0, abs=1e-9)
        assert s["accel"] == pytest.approx(_forward(speed, t, 1e-3), abs=2e-3)
        yaw = lambda tt: float(np.unwrap([math.atan2(v[1], v[0]), math.atan2(*vel(tt)[::-1])])[1])  # noqa: E731
        assert s["yaw_rate"] == pytest.approx(_forward(yaw, t, 1e-3), abs=2e-3)
    else:
        assert s["speed"] == s["accel"] == s["yaw_rate"] == 0.0
        # at rest the yaw is the documented heading (0 where none)
        assert s["yaw"] == getattr(traj, "heading", 0.0)


def test_speed_profile_is_rest_ramp_cruise_ramp_rest_and_continuous():
    sp = SpeedProfileLine(speed=2.0, t_rest=1.0, t_accel=2.0, t_cruise=3.0, t_decel=4.0, t_rest_end=5.0)
    t1, t2, t3, t4 = 1.0, 3.0, 6.0, 10.0
    s = sp.arc(np.array([0.5, t1, 4.5, 12.0, 14.9]))
    np.testing.assert_allclose(
        s[0], [0.0, 0.0, 2.0 + 2.0 * 1.5, 2.0 + 6.0 + 4.0, 12.0]
    )  # V ta/2 + V tc + V td/2
    np.testing.assert_allclose(s[1], [0.0, 0.0, 2.0, 0.0, 0.0])
    np.testing.assert_allclose(s[2:, [0, 2, 3]], 0.0)
    for tb in (t1, t2, t3, t4):
        lo, hi = sp.arc(tb - 1e-9), sp.arc(tb + 1e-9)
        np.testing.assert_allclose(lo[:4], hi[:4], atol=1e-6)  # C^3 through each phase boundary
    # mid-ramp: half the speed (the smoothstep's symmetry)
    assert sp.arc(t1 + 1.0)[1] == pytest.approx(1.0) and sp.arc(t3 + 2.0)[1] == pytest.approx(1.0)
    # the direction of travel and the start
    line = SpeedProfileLine(heading=math.pi / 2, start=(1.0, 2.0))
    p = line.position(line.duration)
    assert p[0] == pytest.approx(1.0) and p[1] > 2.0


def test_rest_stands_at_its_start_facing_its_heading():
    r = Rest(duration=5.0, heading=0.7, start=(2.0, 3.0))
    d = r.derivatives(np.array([0.0, 1.0]))
    np.testing.assert_array_equal(d[0, 0], [2.0, 2.0]) and np.testing.assert_array_equal(d[0, 1], [3.0, 3.0])
    np.testing.assert_array_equal(d[1:], 0.0)
    assert r.initial_state(3.0) == {
        "x": 2.0,
        "y": 3.0,
        "yaw": 0.7,
        "speed": 0.0,
        "accel": 0.0,
        "yaw_rate": 0.0,
    }


@pytest.fixture
def fresh_python_compile(monkeypatch):
    """An empty compile cache, python backend: the compilation runs in this
    test (an earlier one in the process, e.g. mutmut's forked stats run,
    would otherwise serve it and hide the code under test)."""
    from bikebot_drake.trajectories import library

    monkeypatch.setenv("BIKEBOT_COMPILE", "python")
    monkeypatch.setattr(library, "_COMPILED", {})
    return library


def test_compiled_reference_built_afresh_is_the_numpy_reference(fresh_python_compile):
    library = fresh_python_compile
    ts = np.random.default_rng(7).uniform(-30.0, 120.0, 60)
    for traj in [
        Circle(radius=6.0, speed=2.1),
        Circle(radius=4.0, speed=1.3, turn=-1),
        FigureEight(radius=5.0, speed=1.7),
        FigureEight(radius=8.0, speed=2.4),
    ]:
        fn, values = traj.compiled_reference()
        np.testing.assert_array_equal(
            values, [float(getattr(traj, n)) for n in library._numeric_fields(traj)]
        )
        compiled = np.array([fn((t,), values) for t in ts]).T
        want = traj.reference_vector(ts)
        np.testing.assert_allclose(compiled, want, rtol=1e-10, atol=1e-10 * np.abs(want).max())
    # one compilation per class and backend, reused for every radius and speed
    assert len(library._COMPILED) == 2
    assert Circle(radius=9.0).compiled_reference()[0] is Circle().compiled_reference()[0]


def test_compiled_reference_is_none_when_off_or_not_compiling(fresh_python_compile, monkeypatch):
    library = fresh_python_compile
    assert Line().compiled_reference() is None and Rest().compiled_reference() is None
    monkeypatch.setenv("BIKEBOT_COMPILE", "off")
    assert Circle().compiled_reference() is None
    assert library._COMPILED == {}


def _gerono_radii():
    """The tightest turning radius / R of X = 2 sin th, Y = sin 2th on a fine
    grid, and the radius / R where the lateral acceleration v^2 kappa peaks."""
    th = np.linspace(0.0, 2 * np.pi, 200001)
    vx, vy, ax, ay = 2 * np.cos(th), 2 * np.cos(2 * th), -2 * np.sin(th), -4 * np.sin(2 * th)
    v = np.hypot(vx, vy)
    kappa = np.abs(vx * ay - vy * ax) / v**3
    return 1 / kappa.max(), 1 / kappa[np.argmax(v**2 * kappa)]


def test_the_smooth_eights_tightest_turn_alone_can_exceed_the_steering_stop():
    """The tightest turn (0.4175 R) is a little tighter than the turn of the
    largest lateral acceleration (0.4196 R): a radius R between the two
    limits passes the lean check at the second and fails the steering
    check at the first, named as the tightest turn."""
    r_min, r_lat = _gerono_radii()
    assert r_min < r_lat
    r_stop = P.l / (math.cos(P.eps) * math.tan(P.steer_max))  # steering at steer_max
    R = 0.5 * (r_stop / r_lat + r_stop / r_min)
    with pytest.raises(
        ValueError, match=r"^SmoothFigureEight \(radius is a shape scale; the tightest turn"
    ) as e:
        SmoothFigureEight(radius=R, speed=0.5)
    radius = float(str(e.value).split("turning radius ")[1].split(" m")[0])
    assert radius == pytest.approx(r_min * R, rel=1e-4)
    assert "beyond BikebotParams.steer_max" in str(e.value)
    SmoothFigureEight(radius=1.01 * r_stop / r_min, speed=0.5)  # just wide enough


def test_speed_steering_and_lean_exactly_at_their_limits_are_allowed():
    """_check_envelope raises only beyond a limit (its docstring), not at it."""
    Line(speed=P.v_max)
    # a radius whose steering angle atan(l / (R cos eps)) is steer_max to the last bit
    r = P.l / (math.tan(P.steer_max) * math.cos(P.eps))
    near, lo, hi = [r], r, r
    for _ in range(4):
        lo, hi = np.nextafter(lo, -np.inf), np.nextafter(hi, np.inf)
        near += [lo, hi]
    exact = [x for x in near if math.atan(P.l / (x * math.cos(P.eps))) == P.steer_max]
    assert exact, "no radius within 4 ulp gives steer_max exactly"
    Circle(radius=float(exact[0]), speed=0.5)
    # a speed whose steady lean atan(v^2 / (g R)) on R = 2 m is roll_fall to the last bit
    v = math.sqrt(P.g * 2.0 * math.tan(P.roll_fall))
    assert math.atan(v**2 / (P.g * 2.0)) == P.roll_fall
    Circle(radius=2.0, speed=v)
    with pytest.raises(ValueError, match="beyond BikebotParams.roll_fall"):
        Circle(radius=2.0, speed=1.001 * v)


@pytest.mark.parametrize("traj", [Circle(), FigureEight()], ids=["circle", "eight"])
def test_the_compiling_trajectories_take_times_as_a_list(traj):
    ts = [0.0, 3.5, 20.0]
    np.testing.assert_array_equal(traj.derivatives(ts), traj.derivatives(np.array(ts)))
    assert traj.derivatives(ts).shape == (5, 2, 3)


class _Given(Trajectory):
    """A trajectory whose derivatives are given: the base class's initial_state."""

    duration = 1.0

    def __init__(self, velocity, accel):
        self.d = np.zeros((5, 2))
        self.d[0] = (1.0, 2.0)
        self.d[1], self.d[2] = velocity, accel

    def derivatives(self, t):
        return self.d + 0 * np.asarray(t)


@pytest.mark.parametrize(
    "velocity, accel",
    [
        ((2.0, 0.0), (0.0, 0.0)),
        ((0.0, 1.5), (0.0, 0.0)),
        ((0.0, 1.5), (-0.3, 0.0)),
        ((-1.0, 0.0), (0.0, 0.4)),
    ],
)
def test_the_base_initial_state_moves_exactly_when_the_velocity_is_not_zero(velocity, accel):
    """Velocity along one axis only, the acceleration zero along it: the
    speed is |r'|, the yaw its direction, the yaw rate (r' x r'') / |r'|^2."""
    s = _Given(velocity, accel).initial_state()
    vx, vy = velocity
    speed = math.hypot(vx, vy)
    assert (s["x"], s["y"]) == (1.0, 2.0)
    assert s["speed"] == pytest.approx(speed, rel=1e-12)
    assert s["yaw"] == pytest.approx(math.atan2(vy, vx), abs=1e-12)
    assert s["accel"] == pytest.approx((vx * accel[0] + vy * accel[1]) / speed, abs=1e-12)
    assert s["yaw_rate"] == pytest.approx((vx * accel[1] - vy * accel[0]) / speed**2, abs=1e-12)


def test_the_base_initial_state_at_rest_is_all_zeros_but_the_position():
    s = _Given((0.0, 0.0), (0.7, -0.2)).initial_state()
    assert s == {"x": 1.0, "y": 2.0, "yaw": 0.0, "speed": 0.0, "accel": 0.0, "yaw_rate": 0.0}


def test_each_backend_gets_its_own_compilation(fresh_python_compile, monkeypatch):
    """The cache is per class and backend: switching BIKEBOT_COMPILE (python, auto =
    numba) in a process compiles again rather than serving the other backend's function
    (compile_traced stands in, so numba never runs here)."""
    library = fresh_python_compile
    made = []
    monkeypatch.setattr(library._compile, "compile_traced", lambda *a, **k: made.append(object()) or made[-1])
    first = Circle().compiled_reference()[0]
    pytest.importorskip("numba")
    monkeypatch.setenv("BIKEBOT_COMPILE", "auto")  # numba, installed
    second = Circle().compiled_reference()[0]
    monkeypatch.setenv("BIKEBOT_COMPILE", "python")
    assert second is not first and Circle().compiled_reference()[0] is first and len(made) == 2


def test_a_slow_smooth_eight_fits_a_bike_slower_than_1_mps():
    """Peak speed 1.46 x 0.3 m/s < v_max = 0.9 m/s: nothing in the envelope
    is exceeded (the tightest-turn check is a steering check, at no speed)."""
    SmoothFigureEight(radius=6.0, speed=0.3, params=P.replace(v_max=0.9))
    with pytest.raises(ValueError, match=r"peak speed = .* exceeds BikebotParams.v_max = 0.9 m/s"):
        SmoothFigureEight(radius=6.0, speed=0.7, params=P.replace(v_max=0.9))


def test_the_speed_profile_starts_at_rest_at_its_start_by_default():
    """initial_state() is the state at t = 0 (its signature), still at rest
    even when the rest lasts only 0.5 s."""
    line = SpeedProfileLine(t_rest=0.5, heading=0.3, start=(1.0, -1.0))
    assert line.initial_state() == {
        "x": 1.0,
        "y": -1.0,
        "yaw": 0.3,
        "speed": 0.0,
        "accel": 0.0,
        "yaw_rate": 0.0,
    }
    assert line.initial_state(1.0)["speed"] > 0  # half a second into the ramp

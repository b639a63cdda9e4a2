"""Reference trajectories for the rear contact C2, in closed form.

Each trajectory returns its planar position and derivatives up to the 4th
order (Eqs. 6 and 14 need r_d''' and r_d''''), vectorised over time:
``traj.derivatives(t)`` has shape (5, 2, *np.shape(t)) with axis 0 the order
(0 = position in m, 1 = velocity in m/s, ... 4 = snap in m/s^4) and axis 1
(X, Y) in frame N (X forward at yaw 0, Y right, Z down; a right turn has
positive yaw). A trajectory with ``compiles = True`` writes
``derivatives`` traceably (``_math`` operations, no item assignment), so
:class:`TrajectorySource` runs it compiled on floats
(:meth:`Trajectory.compiled_reference`). Construction checks the trajectory against the bike: a
negative radius, a non-positive duration, or a speed, steering angle or
steady lean beyond what :class:`BikebotParams` allows raises ValueError.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from bikebot_drake import _compile
from bikebot_drake._math import stack, where
from bikebot_drake.params import BikebotParams
from bikebot_drake.plant import equations as eq

ORDERS = 5  # position and its first four derivatives


def _positive(owner: str, name: str, value: float, unit: str) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise ValueError(f"{owner}.{name} must be a finite number > 0 {unit}, got {value!r}")


def _check_envelope(owner: str, p: BikebotParams, *, speed: float, radius: float | None, speed_name="speed"):
    """Raise ValueError if a path of turning radius ``radius`` (m, None for
    straight) at ``speed`` (m/s) is beyond the bike: speed above v_max, the
    steering for that curvature beyond steer_max, or the steady lean
    atan(v^2 / (g R)) beyond roll_fall."""
    if speed > p.v_max:
        raise ValueError(
            f"{owner}.{speed_name} = {speed:g} m/s exceeds BikebotParams.v_max = {p.v_max:g} m/s"
        )
    if radius is None:
        return
    steer = math.atan(p.l / (radius * math.cos(p.eps)))
    if steer > p.steer_max:
        raise ValueError(
            f"{owner}: turning radius {radius:g} m needs a steering angle of "
            f"{math.degrees(steer):.1f} deg, beyond BikebotParams.steer_max = "
            f"{math.degrees(p.steer_max):.1f} deg"
        )
    lean = math.atan(speed**2 / (p.g * radius))
    if lean > p.roll_fall:
        raise ValueError(
            f"{owner}: {speed:g} m/s on a turning radius of {radius:g} m needs a lean of "
            f"{math.degrees(lean):.1f} deg, beyond BikebotParams.roll_fall = "
            f"{math.degrees(p.roll_fall):.1f} deg"
        )


def _time(t):
    """t as a float array, or itself when traced for the compiled path."""
    return t if getattr(t, "traced", False) else np.asarray(t, dtype=float)


def _circle(t, radius, speed, turn):
    """Derivatives (5, 2, ...) of a circle through the origin, heading +X at
    t = 0, turning right (turn = +1, centre at +Y) or left (turn = -1).
    Traceable: every argument may be a traced value."""
    t = _time(t)
    w = speed / radius
    rows = []
    for k in range(ORDERS):
        phase = w * t + k * np.pi / 2
        x = radius * w**k * np.sin(phase)
        y = -turn * radius * w**k * np.cos(phase)
        rows.append(stack([x, y + turn * radius if k == 0 else y]))
    return stack(rows)


_COMPILED: dict = {}


def _is_number(value) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)


def _numeric_fields(traj) -> tuple[str, ...]:
    return tuple(f.name for f in dataclasses.fields(traj) if _is_number(getattr(traj, f.name)))


def _tuple_fields(traj) -> tuple[tuple[str, int], ...]:
    """(name, length) of the fields that are sequences of numbers (``start``:
    a tuple, a list or a 1-d array), traced entry by entry."""
    return tuple(
        (f.name, len(v))
        for f in dataclasses.fields(traj)
        if isinstance(v := getattr(traj, f.name), (tuple, list, np.ndarray))
        and np.ndim(v) == 1
        and all(_is_number(e) for e in v)
    )


def _compiled_reference(kind: type, backend: str, names: tuple[str, ...], tuples=()):
    key = (kind, backend, names, tuples)
    if key not in _COMPILED:
        tape = _compile.Tape()
        tracer = object.__new__(kind)  # a trajectory whose numbers are traced inputs
        width = len(names) + sum(n for _, n in tuples)
        values = list(tape.inputs("traj", width))
        for name in names:
            object.__setattr__(tracer, name, values.pop(0))
        for name, n in tuples:
            object.__setattr__(tracer, name, tuple(values.pop(0) for _ in range(n)))
        (t,) = tape.inputs("t", 1)
        ref = tracer.reference_vector(t)
        _COMPILED[key] = _compile.compile_traced(f"{kind.__name__}_reference", tape, ["t", "traj"], list(ref))
    return _COMPILED[key]


class Trajectory:
    """Base class: a planar reference r_d(t) with four derivatives.

    Subclasses implement :meth:`derivatives`; every trajectory also gives a
    nominal ``duration`` (s) for a default run and :meth:`initial_state` for
    starting the bike on it.
    """

    duration: float
    #: True when :meth:`derivatives` is traceable (``_math`` operations on
    #: any scalar type) and depends on nothing but t and the numeric fields:
    #: :class:`TrajectorySource` then runs :meth:`compiled_reference`.
    compiles: bool = False

    def derivatives(self, t) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def compiled_reference(self):
        """(f, values) with ``f((t,), values)`` the tuple
        :meth:`reference_vector` (t) on floats, compiled
        (:mod:`bikebot_drake._compile`), or None when the trajectory does not
        compile or BIKEBOT_COMPILE=off. The numeric fields (and after them
        the entries of tuples of numbers, such as ``start``) are arguments, so
        one compilation per class and backend serves every radius and speed."""
        if not (self.compiles and _compile.enabled()):
            return None
        names, tuples = _numeric_fields(self), _tuple_fields(self)
        fn = _compiled_reference(type(self), _compile.backend(), names, tuples)
        values = [float(getattr(self, n)) for n in names]
        values += [float(e) for n, _ in tuples for e in getattr(self, n)]
        return fn, np.array(values)

    def position(self, t) -> np.ndarray:
        """r_d(t) (m), shape (2, ...)."""
        return self.derivatives(t)[0]

    def reference_vector(self, t) -> np.ndarray:
        """The 10-vector [X, Y, X', Y', ..., X'''', Y''''] that
        :class:`TrajectorySource` outputs (order-major)."""
        d = self.derivatives(t)
        return d.reshape((2 * ORDERS,) + d.shape[2:])

    def initial_state(self, t: float = 0.0) -> dict:
        """Position (m), yaw (rad), speed (m/s), accel (m/s^2) and yaw rate
        (rad/s) of the reference at time t, for a bike started on it (zeros
        for the derived quantities at rest)."""
        d = self.derivatives(np.asarray(float(t)))
        state = {
            "x": float(d[0, 0]),
            "y": float(d[0, 1]),
            "yaw": 0.0,
            "speed": 0.0,
            "accel": 0.0,
            "yaw_rate": 0.0,
        }
        if np.hypot(d[1, 0], d[1, 1]) > 0:
            speed, accel, yaw, w = eq.kinematics_from_flat(d[1], d[2])
            state.update(yaw=float(yaw), speed=float(speed), accel=float(accel), yaw_rate=float(w))
        return state


@dataclass(frozen=True)
class Line(Trajectory):
    """Straight line at constant speed.

    Args:
        speed: m/s, > 0.
        heading: rad, direction of travel in frame N.
        start: (X, Y) at t = 0, m.
        duration: nominal run length, s.
    """

    speed: float = 2.1
    heading: float = 0.0
    start: tuple = (0.0, 0.0)
    duration: float = 60.0
    params: BikebotParams = field(default_factory=BikebotParams, repr=False, compare=False)

    def __post_init__(self):
        _positive("Line", "speed", self.speed, "m/s")
        _positive("Line", "duration", self.duration, "s")
        _check_envelope("Line", self.params, speed=self.speed, radius=None)

    def derivatives(self, t):
        t = np.asarray(t, dtype=float)
        out = np.zeros((ORDERS, 2) + t.shape)
        e = np.array([math.cos(self.heading), math.sin(self.heading)])
        for i in range(2):
            out[0, i] = self.start[i] + self.speed * t * e[i]
            out[1, i] = self.speed * e[i]
        return out


@dataclass(frozen=True)
class Circle(Trajectory):
    """Circle of radius R at constant speed, through the origin heading +X.

    Args:
        radius: m, > 0.
        speed: m/s, > 0.
        turn: +1 turns right (positive yaw rate, centre at (0, R)), -1 left.
        duration: nominal run length, s (default: two laps).
    """

    radius: float = 6.0
    speed: float = 2.1
    turn: int = 1
    duration: float | None = None
    params: BikebotParams = field(default_factory=BikebotParams, repr=False, compare=False)
    compiles = True

    def __post_init__(self):
        _positive("Circle", "radius", self.radius, "m")
        _positive("Circle", "speed", self.speed, "m/s")
        if self.turn not in (1, -1):
            raise ValueError(f"Circle.turn must be +1 (right) or -1 (left), got {self.turn!r}")
        if self.duration is None:
            object.__setattr__(self, "duration", 2 * self.lap_time)
        _positive("Circle", "duration", self.duration, "s")
        _check_envelope("Circle", self.params, speed=self.speed, radius=self.radius)

    @property
    def lap_time(self) -> float:
        """Time of one lap, 2 pi R / v (s)."""
        return 2 * math.pi * self.radius / self.speed

    def derivatives(self, t):
        return _circle(t, self.radius, self.speed, self.turn)


@dataclass(frozen=True)
class FigureEight(Trajectory):
    """The paper's "8": two tangent circles of radius R, one lap each.

    Starts at the origin heading +X, first turning right (centre (0, R)),
    then after one lap left (centre (0, -R)), and repeats. Position and
    velocity are continuous; the curvature, and so the acceleration and the
    BEM, jump where the turning direction changes (Figs. 6c, 6f).

    Args:
        radius: m, > 0.
        speed: m/s, > 0.
        duration: nominal run length, s (default: one full "8").
    """

    radius: float = 6.0
    speed: float = 2.1
    duration: float | None = None
    params: BikebotParams = field(default_factory=BikebotParams, repr=False, compare=False)

    def __post_init__(self):
        _positive("FigureEight", "radius", self.radius, "m")
        _positive("FigureEight", "speed", self.speed, "m/s")
        if self.duration is None:
            object.__setattr__(self, "duration", 2 * self.lap_time)
        _positive("FigureEight", "duration", self.duration, "s")
        _check_envelope("FigureEight", self.params, speed=self.speed, radius=self.radius)

    @property
    def lap_time(self) -> float:
        """Time of one circle, 2 pi R / v (s); the "8" takes twice this."""
        return 2 * math.pi * self.radius / self.speed

    compiles = True

    def derivatives(self, t):
        t = _time(t)
        T = self.lap_time
        phase = np.mod(t, 2 * T)
        second = phase >= T
        tau = where(second, phase - T, phase)
        right = _circle(tau, self.radius, self.speed, 1)
        left = _circle(tau, self.radius, self.speed, -1)
        return where(second, left, right)


@dataclass(frozen=True)
class SmoothFigureEight(Trajectory):
    """A smooth figure-eight: the lemniscate of Gerono
    X = 2R sin(w t), Y = R sin(2 w t).

    The curve spans 4R in X and 2R in Y and crosses itself at the origin at
    +-45 deg; its tightest turn has radius 0.42 R. The speed is not constant:
    |r'| = 2 R w sqrt(cos^2 wt + cos^2 2wt), from 0.68 to 1.46 times the
    mean; ``w`` is chosen so the mean speed over a period is ``speed``, and
    the envelope check uses the peak speed and the tightest turn. Every
    derivative is continuous, unlike :class:`FigureEight`.

    Args:
        radius: R, m, > 0.
        speed: mean speed, m/s, > 0.
        duration: nominal run length, s (default: one period).
    """

    radius: float = 6.0
    speed: float = 2.1
    duration: float | None = None
    params: BikebotParams = field(default_factory=BikebotParams, repr=False, compare=False)

    def __post_init__(self):
        _positive("SmoothFigureEight", "radius", self.radius, "m")
        _positive("SmoothFigureEight", "speed", self.speed, "m/s")
        # Mean of |r'| / (R w) = 2 sqrt(cos^2 th + cos^2 2th) over a period.
        th = np.linspace(0.0, 2 * np.pi, 4001)[:-1]
        mean_factor = float(np.mean(2 * np.sqrt(np.cos(th) ** 2 + np.cos(2 * th) ** 2)))
        object.__setattr__(self, "omega", self.speed / (self.radius * mean_factor))
        if self.duration is None:
            object.__setattr__(self, "duration", 2 * np.pi / self.omega)
        _positive("SmoothFigureEight", "duration", self.duration, "s")
        d = self.derivatives(th / self.omega)
        v = np.hypot(d[1, 0], d[1, 1])
        curvature = np.abs(d[1, 0] * d[2, 1] - d[1, 1] * d[2, 0]) / v**3
        # The envelope check at the worst point: top speed, tightest turn,
        # and the largest lateral acceleration v^2 kappa expressed as a lean.
        _check_envelope(
            "SmoothFigureEight", self.params, speed=float(v.max()), radius=None, speed_name="peak speed"
        )
        i = int(np.argmax(v**2 * curvature))
        owner = "SmoothFigureEight (radius is a shape scale; the tightest turn is 0.42 R)"
        _check_envelope(owner, self.params, speed=float(v[i]), radius=float(1 / curvature[i]))
        _check_envelope(owner, self.params, speed=0.0, radius=float(1 / curvature.max()))

    def derivatives(self, t):
        t = np.asarray(t, dtype=float)
        w, R = self.omega, self.radius
        out = np.empty((ORDERS, 2) + t.shape)
        for k in range(ORDERS):
            out[k, 0] = 2 * R * w**k * np.sin(w * t + k * np.pi / 2)
            out[k, 1] = R * (2 * w) ** k * np.sin(2 * w * t + k * np.pi / 2)
        return out


#: S(tau) = 35 tau^4 - 84 tau^5 + 70 tau^6 - 20 tau^7, the C^3 smoothstep.
_SMOOTHSTEP = np.polynomial.Polynomial([0, 0, 0, 0, 35, -84, 70, -20])
_SMOOTHSTEP_COEFFICIENTS: dict[int, tuple[float, ...]] = {}


def _smoothstep(tau, k: int):
    """k-th derivative (k = -1: integral from 0) of the C^3 smoothstep
    S(tau) = 35 tau^4 - 84 tau^5 + 70 tau^6 - 20 tau^7 on [0, 1], whose first
    three derivatives vanish at both ends. The coefficients come from numpy's
    ``Polynomial.integ`` / ``deriv`` once per k; the value is Horner's rule
    in the order of numpy's ``polyval`` (the same floats), written on any
    scalar type so that a traced ``tau`` compiles."""
    c = _SMOOTHSTEP_COEFFICIENTS.get(k)
    if c is None:
        poly = _SMOOTHSTEP.integ() if k < 0 else _SMOOTHSTEP.deriv(k)
        c = _SMOOTHSTEP_COEFFICIENTS[k] = tuple(float(a) for a in poly.coef)
    value = c[-1] + tau * 0
    for a in c[-2::-1]:
        value = a + value * tau
    return value


def _direction(heading):
    """(cos, sin) of a heading (rad): ``math``'s on floats, recorded when traced."""
    if getattr(heading, "traced", False):
        return np.cos(heading), np.sin(heading)
    return math.cos(heading), math.sin(heading)


def _by_phase(t, bounds, values):
    """values[i] where bounds[i - 1] <= t < bounds[i] (values[0] before
    bounds[0] and for NaN, values[-1] from bounds[-1] on), for increasing
    bounds: ``np.select`` over the phases, written with ``where``."""
    out = values[0]
    for bound, value in zip(bounds, values[1:], strict=True):
        out = where(t >= bound, value, out)
    return out


@dataclass(frozen=True)
class SpeedProfileLine(Trajectory):
    """Straight line with a speed profile: rest, accelerate, cruise,
    decelerate, rest (the switching scenario of Fig. 11).

    The speed follows a C^3 smoothstep in each ramp, so the position has
    continuous derivatives up to the 4th order.

    Args:
        speed: cruise speed, m/s, > 0.
        t_rest: rest before starting, s, > 0.
        t_accel: ramp-up time, s, > 0.
        t_cruise: cruise time, s, > 0.
        t_decel: ramp-down time, s, > 0.
        t_rest_end: rest after stopping, s, > 0.
        heading: rad.
        start: (X, Y), m.
    """

    speed: float = 2.0
    t_rest: float = 15.0
    t_accel: float = 6.0
    t_cruise: float = 15.0
    t_decel: float = 6.0
    t_rest_end: float = 15.0
    heading: float = 0.0
    start: tuple = (0.0, 0.0)
    params: BikebotParams = field(default_factory=BikebotParams, repr=False, compare=False)

    def __post_init__(self):
        _positive("SpeedProfileLine", "speed", self.speed, "m/s")
        for name in ("t_rest", "t_accel", "t_cruise", "t_decel", "t_rest_end"):
            _positive("SpeedProfileLine", name, getattr(self, name), "s")
        _check_envelope("SpeedProfileLine", self.params, speed=self.speed, radius=None)

    @property
    def duration(self) -> float:
        return self.t_rest + self.t_accel + self.t_cruise + self.t_decel + self.t_rest_end

    compiles = True

    def arc(self, t) -> np.ndarray:
        """Distance along the line s(t) and its derivatives 1..4, shape (5, ...).
        Traceable (``where``, no item assignment), so the line compiles."""
        t = _time(t)
        V = self.speed
        t1 = self.t_rest
        t2 = t1 + self.t_accel
        t3 = t2 + self.t_cruise
        t4 = t3 + self.t_decel
        bounds = (t1, t2, t3, t4)
        ta, td = self.t_accel, self.t_decel
        s2 = V * ta * 0.5  # distance covered by the ramp up
        s3 = s2 + V * self.t_cruise
        tau_a = np.minimum(np.maximum((t - t1) / ta, 0.0), 1.0)
        tau_d = np.minimum(np.maximum((t - t3) / td, 0.0), 1.0)
        rows = [
            _by_phase(
                t,
                bounds,
                (
                    0.0,
                    V * ta * _smoothstep(tau_a, -1),
                    s2 + V * (t - t2),
                    s3 + V * td * (tau_d - _smoothstep(tau_d, -1)),
                    s3 + V * td * 0.5,
                ),
            ),
            _by_phase(
                t, bounds, (0.0, V * _smoothstep(tau_a, 0), V + 0 * t, V * (1 - _smoothstep(tau_d, 0)), 0.0)
            ),
        ]
        for k in (2, 3, 4):
            up = V * _smoothstep(tau_a, k - 1) / ta ** (k - 1)
            down = -V * _smoothstep(tau_d, k - 1) / td ** (k - 1)
            rows.append(_by_phase(t, bounds, (0.0, up, 0.0, down, 0.0)))
        return stack(rows)

    def derivatives(self, t):
        s = self.arc(t)
        e = _direction(self.heading)
        rows = []
        for k in range(ORDERS):
            xy = [s[k] * e[i] for i in range(2)]
            rows.append(stack([xy[i] + self.start[i] for i in range(2)] if k == 0 else xy))
        return stack(rows)

    def initial_state(self, t: float = 0.0) -> dict:
        state = super().initial_state(t)
        state["yaw"] = self.heading  # defined even at rest
        return state


@dataclass(frozen=True)
class Rest(Trajectory):
    """Standing still at ``start`` facing ``heading`` (the stationary
    scenario): every derivative is zero.

    Args:
        duration: s, > 0.
        heading: rad.
        start: (X, Y), m.
    """

    duration: float = 60.0
    heading: float = 0.0
    start: tuple = (0.0, 0.0)
    params: BikebotParams = field(default_factory=BikebotParams, repr=False, compare=False)

    def __post_init__(self):
        _positive("Rest", "duration", self.duration, "s")

    def derivatives(self, t):
        t = np.asarray(t, dtype=float)
        out = np.zeros((ORDERS, 2) + t.shape)
        out[0, 0] += self.start[0]
        out[0, 1] += self.start[1]
        return out

    def initial_state(self, t: float = 0.0) -> dict:
        return {
            "x": self.start[0],
            "y": self.start[1],
            "yaw": self.heading,
            "speed": 0.0,
            "accel": 0.0,
            "yaw_rate": 0.0,
        }

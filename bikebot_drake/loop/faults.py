"""Faults of the riderless closed loop, as data, and the Drake systems that
``build_diagram(config, faults=...)`` puts in the diagram for them. Each
fault is a system in the diagram or a parameter of one, never a patch
inside a controller:

- model mismatch (``mismatch_param``, ``mismatch_scale``): the controllers
  are built with ``params.<name> * scale``; the plant keeps the truth;
- sensors: ``noise_scale`` multiplies every noise sigma of the Sensors
  system; ``roll_bias`` is added to the measured roll (a constant source and
  an Adder); ``gps_dropout`` holds the last GPS fix for that long from
  ``gps_dropout_start`` (:class:`GpsDropout`);
- actuators: ``steer_rate_scale`` lowers the steering motor's rate limit (a
  Saturation of the commanded rate to ``scale * steer_rate_max``);
  ``pivot_stuck_at`` stops the pivot motor from that time on
  (:class:`StuckPivot`);
- ``delay``: an actuation delay, a DiscreteTimeDelay between the
  controllers and the plant (:meth:`Faults.delay_line`);
- disturbances of the plant itself, through the "disturbance" input of
  :class:`~bikebot_drake.plant.bikebot.DisturbedBikebotPlant` fed by one
  :class:`Disturbance` source: lateral gusts (``gust_impulse``: roll-torque
  pulses of that impulse, ``gust_duration`` long, every ``gust_interval``
  from ``gust_start``, alternating in direction) and the flywheel spinning
  down (``spindown_tau``: omega_s decays with that time constant from
  ``spindown_start``). Without them the plant is the undisturbed one.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from bikebot_drake.params import BikebotParams
from bikebot_drake.plant.bikebot import ACTUATION_NAMES, STATE_NAMES

#: Parameters a model-mismatch campaign may scale (the issue's list).
MISMATCH_PARAMS = ("m_b", "h_b", "J_b", "l", "l_t", "I_z", "omega_s")


@dataclass(frozen=True)
class Faults:
    """Faults of one run (the defaults: none).

    Args:
        delay: s, actuation delay (>= 0; a multiple of the controller period / 100).
        mismatch_param: "" or one of :data:`MISMATCH_PARAMS`.
        mismatch_scale: the controllers' value of it over the plant's (> 0).
        noise_scale: factor on every sensor noise sigma (paper sensors).
        roll_bias: rad, added to the measured roll.
        gps_dropout: s, how long the GPS fix is lost (0: never).
        gps_dropout_start: s, when it is lost.
        steer_rate_scale: the steering motor's rate limit over steer_rate_max (0, 1].
        pivot_stuck_at: s, the pivot motor stops from then on (None: never).
        gust_impulse: N m s, the roll impulse of each gust (0: none); the
            first pushes toward +roll, the next toward -roll, and so on.
        gust_duration: s, how long each gust's constant torque
            (gust_impulse / gust_duration) lasts.
        gust_start: s, when the first gust begins.
        gust_interval: s, from one gust's start to the next (> gust_duration).
        spindown_tau: s, the time constant of the flywheel spinning down:
            omega = omega_s exp(-(t - spindown_start) / tau) (None: never).
        spindown_start: s, when the flywheel's motor stops.
    """

    delay: float = 0.0
    mismatch_param: str = ""
    mismatch_scale: float = 1.0
    noise_scale: float = 1.0
    roll_bias: float = 0.0
    gps_dropout: float = 0.0
    gps_dropout_start: float = 5.0
    steer_rate_scale: float = 1.0
    pivot_stuck_at: float | None = None
    gust_impulse: float = 0.0
    gust_duration: float = 0.1
    gust_start: float = 5.0
    gust_interval: float = 5.0
    spindown_tau: float | None = None
    spindown_start: float = 5.0

    def __post_init__(self):
        names = ("delay", "noise_scale", "gps_dropout", "gps_dropout_start", "gust_start", "spindown_start")
        for name in names:
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"Faults.{name} must be a finite number >= 0, got {v!r}")
        if self.mismatch_param not in ("", *MISMATCH_PARAMS):
            raise ValueError(
                f"Faults.mismatch_param must be one of {MISMATCH_PARAMS}, got {self.mismatch_param!r}"
            )
        if not (math.isfinite(self.mismatch_scale) and self.mismatch_scale > 0):
            raise ValueError(f"Faults.mismatch_scale must be > 0, got {self.mismatch_scale!r}")
        if not math.isfinite(self.roll_bias):
            raise ValueError(f"Faults.roll_bias must be finite (rad), got {self.roll_bias!r}")
        if not (0 < self.steer_rate_scale <= 1):
            raise ValueError(f"Faults.steer_rate_scale must lie in (0, 1], got {self.steer_rate_scale!r}")
        if self.pivot_stuck_at is not None and not (self.pivot_stuck_at >= 0):
            raise ValueError(f"Faults.pivot_stuck_at must be >= 0 s or None, got {self.pivot_stuck_at!r}")
        if not math.isfinite(self.gust_impulse):
            raise ValueError(f"Faults.gust_impulse must be finite (N m s), got {self.gust_impulse!r}")
        if not (math.isfinite(self.gust_duration) and self.gust_duration > 0):
            raise ValueError(f"Faults.gust_duration must be > 0 s, got {self.gust_duration!r}")
        if not (math.isfinite(self.gust_interval) and self.gust_interval > self.gust_duration):
            raise ValueError(
                f"Faults.gust_interval must exceed gust_duration = {self.gust_duration:g} s, "
                f"got {self.gust_interval!r}"
            )
        if self.spindown_tau is not None and not (math.isfinite(self.spindown_tau) and self.spindown_tau > 0):
            raise ValueError(f"Faults.spindown_tau must be > 0 s or None, got {self.spindown_tau!r}")

    def disturbs_plant(self) -> bool:
        """True when the plant needs its disturbance input (a gust or a spin-down)."""
        return self.gust_impulse != 0 or self.spindown_tau is not None

    def controller_params(self, p: BikebotParams) -> BikebotParams:
        """The parameters the controllers are built with."""
        if not self.mismatch_param:
            return p
        value = getattr(p, self.mismatch_param) * self.mismatch_scale
        return dataclasses.replace(p, **{self.mismatch_param: value})

    def delay_line(self, period: float | None) -> tuple[float, int]:
        """The actuation delay as ``DiscreteTimeDelay(step, steps)``: (step in
        s, steps); (0.0, 0) without a delay.

        The step is the largest that divides both the delay and the
        controller period (0.0125 s at a 0.01 s period: 0.0025 s). Such a
        line samples its input at each step before the controllers' update
        of the same instant, and holds steps + 1 samples (Drake's
        DiscreteTimeDelay keeps steps + 1 for a continuous input's
        u(t - steps * step)): a held output, which changes only at
        multiples of the period, leaves it (steps + 1) * step later. So
        ``steps = delay / step - 1`` gives exactly ``delay``
        (tests/test_mutants_faults.py). Raises ValueError when the delay is
        not a multiple of period / 100 (a finer step costs a discrete
        update per step)."""
        if self.delay == 0:
            return 0.0, 0
        if period is None:
            raise ValueError("an actuation delay needs a sampled controller (config.period)")
        grain = period / 100
        n = round(self.delay / grain)
        if abs(n * grain - self.delay) > 1e-9 * max(1.0, self.delay):
            raise ValueError(
                f"Faults.delay = {self.delay:g} s is not a multiple of "
                f"the period {period:g} s / 100 = {grain:g} s"
            )
        k = math.gcd(n, 100)  # the step in grains: divides the delay's n and the period's 100
        return k * grain, n // k - 1


class GpsDropout(LeafSystem):
    """The GPS fix lost for ``duration`` s from ``start``: the x, y channels
    of the measurement hold their last value before ``start``.

    Input port "measured_state", output port "measured_state" (STATE_NAMES
    layout); discrete state: the last fix, sampled every ``period``.
    """

    def __init__(self, start: float, duration: float, period: float, initial_state=None):
        super().__init__()
        self.start, self.end = float(start), float(start) + float(duration)
        n = len(STATE_NAMES)
        self._in = self.DeclareVectorInputPort("measured_state", n)
        xy0 = np.zeros(2) if initial_state is None else np.asarray(initial_state, float)[:2]
        self._fix = self.DeclareDiscreteState(BasicVector(xy0))
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareVectorOutputPort("measured_state", n, self._output)

    def _lost(self, t: float) -> bool:
        return self.start <= t < self.end

    def _update(self, context, discrete_state):
        if not self._lost(context.get_time()):
            discrete_state.set_value(self._fix, self._in.Eval(context)[:2])

    def _output(self, context, output):
        y = np.array(self._in.Eval(context), float)
        if self._lost(context.get_time()):
            y[:2] = context.get_discrete_state(self._fix).value()
        output.SetFromVector(y)


class StuckPivot(LeafSystem):
    """The pivot motor stuck from ``at`` s: the actuation passes through with
    its pivot rate zero from then on.

    Input port "actuation", output port "actuation" (ACTUATION_NAMES layout).
    """

    def __init__(self, at: float):
        super().__init__()
        self.at = float(at)
        n = len(ACTUATION_NAMES)
        self._i = ACTUATION_NAMES.index("pivot_rate")
        self._in = self.DeclareVectorInputPort("actuation", n)
        self.DeclareVectorOutputPort("actuation", n, self._output)

    def _output(self, context, output):
        u = np.array(self._in.Eval(context), float)
        if context.get_time() >= self.at:
            u[self._i] = 0.0
        output.SetFromVector(u)


class Disturbance(LeafSystem):
    """The plant's disturbances as a source: output port "disturbance"
    (:data:`~bikebot_drake.plant.equations.DISTURBANCE_NAMES`), a function
    of time alone.

    - roll_torque (N m): gust k (k = 0, 1, ...) is a constant torque
      (-1)^k gust_impulse / gust_duration on [gust_start + k gust_interval,
      that + gust_duration), zero between gusts; its impulse is
      gust_impulse.
    - spin (rad/s): ``omega_s`` until spindown_start, then
      omega_s exp(-(t - spindown_start) / spindown_tau); ``omega_s`` always
      when spindown_tau is None.

    Args:
        faults: the :class:`Faults` that set the gusts and the spin-down.
        omega_s: rad/s, the plant's flywheel spin before any spin-down.
    """

    def __init__(self, faults: Faults, omega_s: float):
        super().__init__()
        self.faults, self.omega_s = faults, float(omega_s)
        self.DeclareVectorOutputPort("disturbance", 2, self._output)

    def value(self, t: float) -> np.ndarray:
        """[roll_torque (N m), spin (rad/s)] at time ``t`` (s)."""
        f = self.faults
        torque = 0.0
        if f.gust_impulse and t >= f.gust_start:
            k = math.floor((t - f.gust_start) / f.gust_interval)
            if t - f.gust_start - k * f.gust_interval < f.gust_duration:
                torque = (-1) ** k * f.gust_impulse / f.gust_duration
        spin = self.omega_s
        if f.spindown_tau is not None and t > f.spindown_start:
            spin = self.omega_s * math.exp(-(t - f.spindown_start) / f.spindown_tau)
        return np.array([torque, spin])

    def _output(self, context, output):
        output.SetFromVector(self.value(context.get_time()))

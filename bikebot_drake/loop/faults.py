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
  controllers and the plant (whole controller periods).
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
        delay: s, actuation delay (>= 0; a multiple of the controller period).
        mismatch_param: "" or one of :data:`MISMATCH_PARAMS`.
        mismatch_scale: the controllers' value of it over the plant's (> 0).
        noise_scale: factor on every sensor noise sigma (paper sensors).
        roll_bias: rad, added to the measured roll.
        gps_dropout: s, how long the GPS fix is lost (0: never).
        gps_dropout_start: s, when it is lost.
        steer_rate_scale: the steering motor's rate limit over steer_rate_max (0, 1].
        pivot_stuck_at: s, the pivot motor stops from then on (None: never).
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

    def __post_init__(self):
        for name in ("delay", "noise_scale", "gps_dropout", "gps_dropout_start"):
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

    def controller_params(self, p: BikebotParams) -> BikebotParams:
        """The parameters the controllers are built with."""
        if not self.mismatch_param:
            return p
        value = getattr(p, self.mismatch_param) * self.mismatch_scale
        return dataclasses.replace(p, **{self.mismatch_param: value})

    def delay_steps(self, period: float | None) -> int:
        """The delay in controller periods (raises ValueError when it is not whole)."""
        if self.delay == 0:
            return 0
        if period is None:
            raise ValueError("an actuation delay needs a sampled controller (config.period)")
        n = round(self.delay / period)
        if abs(n * period - self.delay) > 1e-9:
            raise ValueError(f"Faults.delay = {self.delay:g} s is not a multiple of the period {period:g} s")
        return n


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

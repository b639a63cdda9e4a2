"""Sensors of the bikebot (paper Sec. 4.1), optional and seeded.

RTK GPS for position (about 20 Hz, held between fixes), an IMU for roll,
yaw and their rates, encoders for speed, steering and pivot. The noise is
Gaussian and a pure function of (seed, sample index), so a run is
reproducible bit for bit and independent of how the simulator steps.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from bikebot_drake.plant.bikebot import STATE_NAMES

_DEG = math.pi / 180


@dataclass(frozen=True)
class SensorConfig:
    """Noise and rates of the sensors (SI units).

    Defaults are "paper-like": an RTK GPS at 20 Hz with 2 cm noise, an IMU
    with 0.1 deg roll and yaw noise and 0.5 deg/s rate noise, encoders with
    1 cm/s speed noise and 0.05 deg steering and pivot noise. The
    acceleration state is the controller's own integrator (Remark 1) and is
    passed through.

    Args:
        period: sampling period of IMU and encoders, s (the 100 Hz loop).
        gps_period: s, a multiple of ``period``.
        gps_sigma: m, per axis.
        roll_sigma, yaw_sigma: rad.
        rate_sigma: rad/s (roll rate).
        speed_sigma: m/s.
        steer_sigma, pivot_sigma: rad.
    """

    period: float = 0.01
    gps_period: float = 0.05
    gps_sigma: float = 0.02
    roll_sigma: float = 0.1 * _DEG
    yaw_sigma: float = 0.1 * _DEG
    rate_sigma: float = 0.5 * _DEG
    speed_sigma: float = 0.01
    steer_sigma: float = 0.05 * _DEG
    pivot_sigma: float = 0.05 * _DEG

    def __post_init__(self):
        for name, v in asdict(self).items():
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"SensorConfig.{name} must be a finite number >= 0, got {v!r}")
        for name in ("period", "gps_period"):
            if getattr(self, name) <= 0:
                raise ValueError(f"SensorConfig.{name} must be > 0 s, got {getattr(self, name)!r}")
        ratio = self.gps_period / self.period
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ValueError(
                f"SensorConfig.gps_period = {self.gps_period:g} s must be a multiple of "
                f"period = {self.period:g} s"
            )

    def at_period(self, period: float) -> SensorConfig:
        """These sensors in a loop sampled every ``period`` s: the IMU and
        encoders at that period, the GPS every ``gps_period``, or every
        sample when the period is longer. A ValueError when ``gps_period``
        is not then a whole number of periods."""
        return replace(self, period=period, gps_period=max(self.gps_period, period))

    def sigmas(self) -> np.ndarray:
        """Noise standard deviation of each state component (STATE_NAMES order)."""
        return np.array(
            [self.gps_sigma, self.gps_sigma, self.yaw_sigma, self.speed_sigma, 0.0,
             self.steer_sigma, self.roll_sigma, self.rate_sigma, self.pivot_sigma]
        )  # fmt: skip


def uint32_words(n: int) -> list[int]:
    """The integer n >= 0 as numpy's SeedSequence reads an int of its
    entropy: 32-bit words, least significant first ([0] for 0)."""
    if n <= 0xFFFFFFFF:  # one word: the sensors' sample index, every sample
        return [n]
    words = [n & 0xFFFFFFFF]
    n >>= 32
    while n:
        words.append(n & 0xFFFFFFFF)
        n >>= 32
    return words


class Sensors(LeafSystem):
    """Sampled, noisy measurement of BikebotPlant's state.

    Input port "state" (the true state); output port "measured_state" (same
    layout), held between samples. At each sample k (every ``period``) the
    IMU and encoder channels are the true values plus noise; the position
    channels are refreshed only every ``gps_period`` and held in between.
    Noise is N(0, sigma^2) drawn from ``numpy.random.default_rng((seed, k))``.

    Timing: sensors and a controller sampled at the same instants see each
    other's previous values, so the controller acts on a measurement one
    period old (10 ms at 100 Hz), a latency of the order of a real loop's.

    Args:
        config: SensorConfig.
        seed: non-negative integer.
        initial_state: the true state at t = 0; the default context then
            holds its measurement (sample k = 0), so a controller's first
            sample sees the initial state, not zeros.
    """

    def __init__(self, config: SensorConfig, seed: int = 0, initial_state=None):
        super().__init__()
        if not (isinstance(seed, (int, np.integer)) and seed >= 0):
            raise ValueError(f"Sensors.seed must be an integer >= 0, got {seed!r}")
        self.config, self.seed = config, int(seed)
        self._seed_words = uint32_words(self.seed)
        self._gps_every = int(round(config.gps_period / config.period))
        self._sigmas = config.sigmas()
        n = len(STATE_NAMES)
        self._in = self.DeclareVectorInputPort("state", n)
        x0 = np.zeros(n) if initial_state is None else np.asarray(initial_state, float) + self.noise(0)
        self._xd = self.DeclareDiscreteState(BasicVector(x0))
        self.DeclarePeriodicDiscreteUpdateEvent(config.period, 0.0, self._update)
        self.DeclareStateOutputPort("measured_state", self._xd)

    def noise(self, k: int) -> np.ndarray:
        """The noise vector of sample k (deterministic in seed and k): the
        draws of ``numpy.random.default_rng((seed, k))``, its SeedSequence
        given the same 32-bit words as a uint32 array (numpy converts the
        tuple to them on every call: 1.4 us of the 10 us a sample costs)."""
        entropy = np.array(self._seed_words + uint32_words(k), dtype=np.uint32)
        rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence(entropy)))
        noise = rng.standard_normal(len(STATE_NAMES))
        noise *= self._sigmas  # in place: the same products, one array fewer
        return noise

    def _update(self, context, discrete_state):
        k = int(round(context.get_time() / self.config.period))
        measured = self.noise(k)
        measured += self._in.Eval(context)  # truth + noise (the same sums)
        if k % self._gps_every != 0:
            measured[:2] = context.get_discrete_state(self._xd).value()[:2]
        discrete_state.set_value(self._xd, measured)

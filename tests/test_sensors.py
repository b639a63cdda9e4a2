"""The sensors in a Drake diagram (sensors.py): GPS fixes every gps_period,
held in between; every channel's noise at its configured sigma, zero-mean
and independent of the others; reproducible per seed; config errors."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from bikebot_drake.sensors import SensorConfig, Sensors, uint32_words

PERIOD = 0.01


def _measure(truth_source, cfg, seed, n):
    """The measured state just after each of the first n samples, (n, 9)."""
    b = DiagramBuilder()
    src = b.AddSystem(truth_source)
    sensors = b.AddSystem(Sensors(cfg, seed=seed))
    b.Connect(src.get_output_port(), sensors.get_input_port())
    diagram = b.Build()
    sim = Simulator(diagram)
    ctx = sensors.GetMyContextFromRoot(sim.get_mutable_context())
    out = []
    for k in range(n):
        sim.AdvanceTo((k + 0.5) * cfg.period)
        out.append(sensors.get_output_port().Eval(ctx).copy())
    return np.array(out)


def _ramp(x_rate=1.0, y_rate=-0.5, t_end=100.0):
    """True state moving in x and y (and in every other channel, slowly)."""
    start = np.zeros(9)
    end = np.concatenate([[x_rate, y_rate], 0.01 * np.arange(1, 8)]) * t_end
    return TrajectorySource(PiecewisePolynomial.FirstOrderHold([0.0, t_end], np.column_stack([start, end])))


def test_gps_fixes_every_gps_period_and_is_held_between_fixes():
    cfg = SensorConfig(period=PERIOD, gps_period=0.05)  # a fix every 5th sample
    m = _measure(_ramp(), cfg, seed=3, n=60)
    k = np.arange(60)
    fix = k % 5 == 0
    for axis, rate in ((0, 1.0), (1, -0.5)):
        held = m[:, axis]
        # between fixes the value is the last fix's, unchanged
        last_fix = k - k % 5
        np.testing.assert_array_equal(held, held[last_fix])
        # each fix is the truth at that sample plus noise of the GPS's size
        err = held[fix] - rate * k[fix] * PERIOD
        assert np.abs(err).max() < 5 * cfg.gps_sigma and np.abs(err).max() > 0
    # the IMU and encoder channels are refreshed at every sample
    assert np.all(np.diff(m[:, 6]) != 0)


def test_noise_matches_the_configured_sigmas_per_channel():
    cfg = SensorConfig(
        period=PERIOD,
        gps_period=PERIOD,  # a fix at every sample, for the statistics
        gps_sigma=0.05,
        roll_sigma=math.radians(0.3),
        yaw_sigma=math.radians(0.2),
        rate_sigma=math.radians(1.0),
        speed_sigma=0.03,
        steer_sigma=math.radians(0.1),
        pivot_sigma=math.radians(0.4),
    )
    truth = np.array([1.0, 2.0, 0.3, 1.5, 0.2, 0.1, 0.02, -0.05, 0.4])
    n = 2000
    noise = _measure(ConstantVectorSource(truth), cfg, seed=11, n=n) - truth
    expected = np.array(
        [cfg.gps_sigma, cfg.gps_sigma, cfg.yaw_sigma, cfg.speed_sigma, 0.0,
         cfg.steer_sigma, cfg.roll_sigma, cfg.rate_sigma, cfg.pivot_sigma]
    )  # fmt: skip
    noisy = expected > 0
    # sample std within 10 % (its standard error is 1/sqrt(2n) = 1.6 %), mean within 4 standard errors
    np.testing.assert_allclose(noise[:, noisy].std(axis=0), expected[noisy], rtol=0.10)
    assert np.all(np.abs(noise[:, noisy].mean(axis=0)) < 4 * expected[noisy] / math.sqrt(n))
    # the acceleration (the controller's own integrator) passes through exactly
    np.testing.assert_array_equal(noise[:, 4], 0.0)
    # channels independent: correlations of the order of 1/sqrt(n) only
    corr = np.corrcoef(noise[:, noisy].T)
    assert np.abs(corr - np.eye(noisy.sum())).max() < 4 / math.sqrt(n)


def test_noise_is_reproducible_per_seed_and_differs_between_seeds():
    cfg = SensorConfig()
    src = lambda: ConstantVectorSource(np.zeros(9))  # noqa: E731
    a, b, c = (_measure(src(), cfg, seed=s, n=20) for s in (5, 5, 6))
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a[:, 6], c[:, 6])


@pytest.mark.parametrize("seed", [0, 7, 2**32 - 1, 2**32, 3 * 2**40 + 11])
def test_noise_is_the_documented_default_rng_draw(seed):
    """noise(k) gives its SeedSequence the 32-bit words of (seed, k) itself:
    the same draws as default_rng((seed, k)), also for seeds and sample
    indices of more than one word, and uint32_words reads an int as numpy's
    SeedSequence does (its entropy, converted back, is the int)."""
    sensors = Sensors(SensorConfig(), seed=seed)
    for k in (0, 1, 99, 2**31, 2**32 - 1, 2**32, 2**45 + 3):
        expected = np.random.default_rng((seed, k)).standard_normal(9) * SensorConfig().sigmas()
        np.testing.assert_array_equal(sensors.noise(k), expected)
    words = uint32_words(seed)
    assert sum(w << (32 * i) for i, w in enumerate(words)) == seed and all(0 <= w < 2**32 for w in words)
    assert (len(words) == 1) == (seed < 2**32)


def test_zero_sigmas_measure_the_truth_at_each_sample():
    sigmas = {f: 0.0 for f in SensorConfig.__dataclass_fields__ if f.endswith("sigma")}
    cfg = SensorConfig(period=PERIOD, gps_period=PERIOD, **sigmas)
    m = _measure(_ramp(), cfg, seed=0, n=10)
    truth = _ramp()
    ctx = truth.CreateDefaultContext()
    expected = []
    for k in range(10):
        ctx.SetTime(k * PERIOD)
        expected.append(truth.get_output_port().Eval(ctx))
    np.testing.assert_allclose(m, np.array(expected), rtol=0, atol=1e-12)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(period=0.0), r"SensorConfig\.period must be > 0 s"),
        (dict(gps_period=-0.05), r"SensorConfig\.gps_period must be a finite number >= 0"),
        (dict(gps_period=0.025), r"gps_period = 0\.025 s must be a multiple of period = 0\.01 s"),
        (dict(gps_period=0.005), r"gps_period = 0\.005 s must be a multiple of period"),
        (dict(gps_period=1e-13), r"gps_period = 1e-13 s must be a multiple of period"),  # 0 periods
        (dict(gps_sigma=-0.01), r"SensorConfig\.gps_sigma must be a finite number >= 0"),
        (dict(roll_sigma=math.nan), r"SensorConfig\.roll_sigma must be a finite number >= 0"),
        (dict(rate_sigma="0.1"), r"SensorConfig\.rate_sigma must be a finite number >= 0"),
    ],
)
def test_bad_sensor_config_raises(kwargs, match):
    with pytest.raises(ValueError, match=match):
        SensorConfig(**kwargs)


@pytest.mark.parametrize("seed", [-1, 1.5, "0"])
def test_bad_seed_raises(seed):
    with pytest.raises(ValueError, match=r"Sensors\.seed must be an integer >= 0"):
        Sensors(SensorConfig(), seed=seed)

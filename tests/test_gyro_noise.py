"""The stationary gyro and the switch under paper-like sensor noise (docs/gyro.md,
"Sensor noise: why the stationary gyro fell")."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from bikebot_drake.controllers.gyro_laws import OrbitGains, max_orbit_amplitude, orbit_requirements
from bikebot_drake.controllers.supervisor import MOVING, STATIONARY, TRANSITION, SwitchConfig, next_mode
from bikebot_drake.loop.run import run
from bikebot_drake.params import BikebotParams
from bikebot_drake.sensors import SensorConfig
from bikebot_drake.simulation import SimulationConfig

P2 = BikebotParams().replace(omega_s=314.16)  # twice Table 1's momentum, as Fig. 10 and 11 run
DT = 0.01


def _modes(speeds, cfg, mode=MOVING, armed=False):
    """Run next_mode along a speed series sampled every DT; return the mode sequence."""
    since, out = 0.0, []
    for k, v in enumerate(speeds):
        new, armed = next_mode(mode, v, k * DT - since, armed, cfg)
        if new != mode:
            since = k * DT
        mode = int(new)
        out.append(mode)
    return np.array(out)


def _switches(modes, a, b):
    return int(np.sum((modes[:-1] == a) & (modes[1:] == b)))


def _dither(centre, half_width, n, seed):
    return centre + np.random.default_rng(seed).uniform(-half_width, half_width, n)


@pytest.mark.parametrize("seed", [0, 1])
def test_speed_dithering_at_v2_within_the_band_does_not_chatter(seed):
    cfg = SwitchConfig()
    assert cfg.band > 0
    n = 300  # 3 s of speed noise within the band around v2*, 100 Hz
    # (a) accelerating: the speed dithers around v2* before it rises clear of the band
    up = np.concatenate([np.linspace(1.5, cfg.v2, 50), _dither(cfg.v2, 0.9 * cfg.band, n, seed), [2.1] * 20])
    modes = _modes(up, cfg)
    assert np.all(modes == MOVING)  # never armed inside the band, so never switched back
    # (b) decelerating from cruise: one switch back, then no resume while dithering
    down = np.concatenate(
        [[2.1] * 20, np.linspace(2.1, cfg.v2, 50), _dither(cfg.v2, 0.9 * cfg.band, n, seed)]
    )
    modes = _modes(down, cfg)
    assert _switches(modes, MOVING, TRANSITION) == 1 and _switches(modes, TRANSITION, MOVING) == 0
    # the same speeds with the paper's single threshold (band 0) chatter both ways
    plain = SwitchConfig(band=0.0)
    for speeds in (up, down):
        modes = _modes(speeds, plain)
        assert _switches(modes, MOVING, TRANSITION) > 3 and _switches(modes, TRANSITION, MOVING) > 3


def test_the_band_only_delays_arming_and_resume_by_the_band():
    cfg = SwitchConfig(v1=1.2, v2=1.9, band=0.1)
    # arms only above v2* + band; the switch back still fires just below v2*
    assert next_mode(MOVING, 1.99, 0.1, False, cfg) == (MOVING, False)
    assert next_mode(MOVING, 2.01, 0.1, False, cfg) == (MOVING, True)
    assert next_mode(MOVING, 1.89, 0.1, True, cfg) == (TRANSITION, False)
    # the transition resumes moving only above max(v1*, v2*) + band
    assert next_mode(TRANSITION, 1.99, 0.1, False, cfg)[0] == TRANSITION
    assert next_mode(TRANSITION, 2.01, 0.1, False, cfg)[0] == MOVING
    # start from standstill is untouched (v1*), and an unarmed bike below v1* still goes back
    assert next_mode(STATIONARY, 1.21, 0.1, False, cfg)[0] == MOVING
    assert next_mode(MOVING, 1.15, 0.1, False, cfg)[0] == MOVING  # within the band below v1*
    assert next_mode(MOVING, 1.09, 0.1, False, cfg)[0] == TRANSITION


@pytest.mark.parametrize("seed", [0, 1])
def test_speed_dithering_at_v1_on_the_start_does_not_fall_back(seed):
    cfg = SwitchConfig()
    start = np.concatenate([np.linspace(0.0, cfg.v1, 50), _dither(cfg.v1, 0.9 * cfg.band, 300, seed)])
    modes = _modes(start, cfg, mode=STATIONARY)
    assert _switches(modes, STATIONARY, MOVING) == 1 and not np.any(modes == TRANSITION)
    # with the paper's single threshold the first noisy dip below v1* sends it back
    assert _switches(_modes(start, SwitchConfig(band=0.0), mode=STATIONARY), MOVING, TRANSITION) >= 1


@pytest.mark.parametrize("band", [-0.01, math.nan, math.inf, "0.05"])
def test_bad_band_raises(band):
    with pytest.raises(ValueError, match=r"SwitchConfig\.band must be a finite number >= 0 m/s"):
        SwitchConfig(band=band)


def test_bad_band_on_the_cli_is_a_one_line_error(tmp_path):
    cmd = [sys.executable, "-m", "bikebot_drake.cli", "simulate", "--scenario", "switching"]
    cmd += ["--set", "switch.band=-0.1", "--out", str(tmp_path)]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert "band" in r.stderr and "-0.1" in r.stderr and "Traceback" not in r.stderr


def test_the_default_orbit_is_near_its_feasibility_limit_and_1_5_deg_has_margin():
    """The diagnosis in numbers: at 314 rad/s the 2 deg orbit is 95 % of the largest
    feasible one and swings the pivot to 67 of its 90 deg; 1.5 deg needs 44 deg."""
    g = OrbitGains()
    a_max = max_orbit_amplitude(P2, g)
    assert 0.9 < g.amplitude / a_max < 1.0
    two, one_half = (orbit_requirements(P2, g, math.radians(a)) for a in (2.0, 1.5))
    assert two.pivot_max > 0.7 * P2.phi_w_max and one_half.pivot_max < 0.5 * P2.phi_w_max
    assert one_half.pivot_accel_max < 0.5 * two.pivot_accel_max


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_stationary_gyro_with_a_1_5_deg_orbit_holds_under_paper_sensors(seed):
    cfg = SimulationConfig(
        scenario="stationary",
        sensors="paper",
        sensor_config=SensorConfig(),
        seed=seed,
        duration=15.0,
        params=P2,
        orbit=OrbitGains(amplitude=math.radians(1.5)),
    )
    r = run(config=cfg)
    assert r.metrics["end_cause"] == "duration reached"
    roll, pivot = r.get("roll"), r.get("pivot")
    assert np.max(np.abs(roll)) < math.radians(3.0)  # an orbit near its amplitude, not a slow fall
    assert np.max(np.abs(pivot)) < math.radians(80.0)  # clear of the 90 deg stop


@pytest.mark.parametrize("value", ["linear", "", 1.0])
def test_bad_transition_steer_raises(value):
    with pytest.raises(ValueError, match=r"SwitchConfig\.transition_steer must be 'return' or 'ramp'"):
        SwitchConfig(transition_steer=value)

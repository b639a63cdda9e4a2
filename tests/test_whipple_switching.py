"""The stationary -> moving -> stationary switching scenario (Fig. 11) on the
Whipple bicycle behind its servos: the supervisor's switches happen in its
order at the speeds it specifies, the bike does not fall, and the orbit and
the tracking stay within what docs/whipple.md states (issue 17).

The whole scenario is run, its own 57 s speed profile (as ``bikebot
simulate --model whipple --scenario switching --speed 2 --controller Cbar
--set omega_s=314.16``: twice Table 1's momentum, Fig. 10's setting; with
Table 1's flywheel the 2 deg orbit is infeasible).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from bikebot_drake.controllers.supervisor import SwitchConfig
from bikebot_drake.loop.run import run
from bikebot_drake.params import BikebotParams
from bikebot_drake.whipple_simulation import WhippleConfig

GYRO = BikebotParams().replace(omega_s=314.16)


@pytest.fixture(scope="module")
def switching():
    config = WhippleConfig(scenario="switching", speed=2.0, controller="Cbar", params=GYRO, transient=5.0)
    return config, run(config=config)


@pytest.mark.slow
def test_whipple_switching_follows_the_supervisor(switching):
    config, result = switching
    m, sw = result.metrics, config.switch
    assert m["completed"] and not m["fell"], m["end_cause"]
    switches = m["switches"]
    assert [(s["from"], s["to"]) for s in switches] == [
        ("stationary", "moving"),
        ("moving", "transition"),
        ("transition", "stationary"),
    ]
    start, back, rest = switches
    # the supervisor runs every period: a switch fires in the first sample
    # past its threshold, so the speed there is within one period's change
    ramp = config.trajectory()
    dv = 2.1875 * config.speed / ramp.t_accel * config.period  # S'(1/2) = 2.1875: the ramp's steepest
    assert sw.v1 < start["speed_mps"] <= sw.v1 + dv + 0.02
    assert sw.v2 - dv - 0.02 <= back["speed_mps"] < sw.v2
    assert rest["time_s"] - back["time_s"] == pytest.approx(sw.transition, abs=2 * config.period)
    # the mode log agrees: moving only above v1* (the servo's measured speed)
    t, mode, speed = result.t, result.get("mode").round(), result.get("speed")
    moving = mode == 1
    assert np.all(speed[moving] > sw.v1 - 0.02)
    assert t[moving].min() == pytest.approx(start["time_s"]) and t[moving].max() < back["time_s"]
    assert SwitchConfig() == sw  # the paper's v1*, v2* (docs state the run at these)


@pytest.mark.slow
def test_whipple_switching_holds_the_orbit_and_the_track(switching):
    config, result = switching
    m = result.metrics
    # docs/whipple.md: the 2 deg orbit is held after the hand-back (2.01 deg
    # measured; the orbital law's target is config.orbit.amplitude)
    assert m["orbit_amplitude_deg"] == pytest.approx(math.degrees(config.orbit.amplitude), rel=0.05)
    assert m["orbit_energy_error"] < 0.05
    assert m["pivot_limits_respected"]
    # docs: position error mean 0.005 m, max 0.058 m; steer below the 40 deg stop
    assert m["position_error_mean_m"] < 0.01 and m["position_error_max_m"] < 0.1
    assert m["steer_max_deg"] < math.degrees(config.params.steer_max)
    # the servo never passes its limit, and the pitch integration stays on the contact
    assert m["steer_torque_peak_Nm"] <= config.servo.torque_max + 1e-9
    assert m["front_contact_height_max_m"] < 1e-6

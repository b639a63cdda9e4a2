"""The bikebot-rider at its mechanical stops (rider/equations.py): a rate
commanded into a stop moves nothing and, for the pivot, exerts no gyro
torque (Eq. 11 at the applied rate, which the stop cuts to zero); a rate
back out of the stop passes. The pivot stop is tested at 60 deg: at Table
1's 90 deg stop the gyro gain g_w carries cos(phi_w) = 0, so there the cut
rate and the commanded one give the same torque."""

import math

import numpy as np
import pytest

from bikebot_drake.params import BikebotParams
from bikebot_drake.rider import equations as req

P60 = BikebotParams().replace(phi_w_max=math.radians(60.0))
TRUNK_TORQUE = 1.5  # N m, so the trunk moves too


def _state(steer=0.1, pivot=0.0, speed=1.5):
    #      x    y    yaw  speed  accel steer  roll  roll_rate pivot  trunk  trunk_rate
    return np.array([0.0, 0.0, 0.2, speed, 0.1, steer, 0.05, -0.1, pivot, 0.03, 0.2])


@pytest.mark.parametrize(
    "state, index, outward",
    [
        (_state(pivot=P60.phi_w_max), 2, +3.0),
        (_state(pivot=-P60.phi_w_max), 2, -3.0),
        (_state(steer=P60.steer_max), 1, +2.0),
        (_state(steer=-P60.steer_max), 1, -2.0),
    ],
    ids=["pivot+", "pivot-", "steer+", "steer-"],
)
def test_a_rate_into_a_stop_acts_as_zero_and_a_rate_out_passes(state, index, outward):
    u_out = np.zeros(3)
    u_out[index] = outward
    u_in = -u_out
    at_rest = req.plant_dynamics(P60, state, np.zeros(3), TRUNK_TORQUE)
    into = req.plant_dynamics(P60, state, u_out, TRUNK_TORQUE)
    back = req.plant_dynamics(P60, state, u_in, TRUNK_TORQUE)
    np.testing.assert_allclose(into, at_rest, rtol=0, atol=1e-12)
    angle = 8 if index == 2 else 5
    assert back[angle] == pytest.approx(-outward)
    # out of the stop the rate acts: on the roll (gyro torque, or steering)
    assert abs(back[7] - at_rest[7]) > 1e-3


def _rk4(f, x, t_end, h=1e-3):
    for _ in range(int(round(t_end / h))):
        k1 = f(x)
        k2 = f(x + 0.5 * h * k1)
        k3 = f(x + 0.5 * h * k2)
        k4 = f(x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def test_driving_the_pivot_into_its_stop_ends_the_gyro_torque():
    # At standstill, the pivot driven at 2 rad/s from 0.2 rad inside the stop:
    # it reaches the stop at 0.1 s; from then on the run must be the one whose
    # command is zero, the flywheel's torque gone with the pivot's motion.
    rate, t_hit = 2.0, 0.1
    x0 = _state(steer=0.0, pivot=P60.phi_w_max - rate * t_hit, speed=0.0)
    x0[3:5] = 0.0
    x_hit = _rk4(lambda x: req.plant_dynamics(P60, x, np.array([0.0, 0.0, rate]), TRUNK_TORQUE), x0, t_hit)
    # (RK4's last stage already sees the stop, so it lands a third of a step short)
    assert x_hit[8] == pytest.approx(P60.phi_w_max, abs=rate * 1e-3)
    x_hit[8] = P60.phi_w_max  # at the stop
    pushed = _rk4(lambda x: req.plant_dynamics(P60, x, np.array([0.0, 0.0, rate]), TRUNK_TORQUE), x_hit, 0.3)
    cut = _rk4(lambda x: req.plant_dynamics(P60, x, np.zeros(3), TRUNK_TORQUE), x_hit, 0.3)
    np.testing.assert_allclose(pushed, cut, rtol=0, atol=1e-12)
    assert pushed[8] == P60.phi_w_max
    # the torque the stop removes is not small: I_z omega_s cos(60 deg) * 2 rad/s
    g_w = -P60.I_z * math.cos(P60.phi_w_max) * P60.omega_s
    assert abs(g_w * rate) > 1.0

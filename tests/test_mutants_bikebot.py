"""The riderless plant's module (plant/bikebot.py): its derived output read
against the dynamics and Table 1 (yaw rate = the yaw's derivative, gravity
torque = m_b g h_b sin(roll), the stops' flags at speed and on a batch), and
the disturbed model's two inputs against the plain one. Fast, for mutation
testing of the module (tools/mutation.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bikebot_drake.params import BikebotParams
from bikebot_drake.plant.bikebot import (
    DERIVED_NAMES,
    DisturbedRiderlessModel,
    RiderlessModel,
    derived_outputs,
)

P = BikebotParams()


def _state(speed, steer, roll, pivot):
    return np.array([1.0, -2.0, 0.3, speed, 0.4, steer, roll, 0.2, pivot])


def test_the_yaw_rate_is_the_yaw_derivative_and_gravity_is_table_1s():
    model = RiderlessModel(P)
    for speed, steer, roll in [(2.1, 0.2, 0.1), (0.7, -0.4, -0.3), (3.0, 0.05, 0.5)]:
        x = _state(speed, steer, roll, 0.1)
        d = dict(zip(DERIVED_NAMES, model.derived(x), strict=True))
        xdot = model.dynamics(x, {"actuation": np.array([0.0, 0.3, -0.2])})
        assert d["yaw_rate"] == pytest.approx(xdot[2], rel=1e-12) and d["yaw_rate"] != 0.0
        assert d["gravity_torque"] == pytest.approx(P.m_b * P.g * P.h_b * math.sin(roll), rel=1e-12)


@pytest.mark.parametrize("speed", [0.0, 2.5])
def test_the_stop_flags_are_one_at_either_stop_and_zero_inside(speed):
    cases = [
        (0.0, 0.0, 0.0, 0.0),
        (P.steer_max, 0.0, 1.0, 0.0),
        (-P.steer_max, 0.0, 1.0, 0.0),
        (0.5 * P.steer_max, P.phi_w_max, 0.0, 1.0),
        (0.0, -1.01 * P.phi_w_max, 0.0, 1.0),
    ]
    for steer, pivot, at_steer, at_pivot in cases:
        d = dict(zip(DERIVED_NAMES, derived_outputs(P, _state(speed, steer, 0.1, pivot)), strict=True))
        assert (d["steer_at_stop"], d["pivot_at_stop"]) == (at_steer, at_pivot), (steer, pivot)
    batch = np.stack([_state(speed, c[0], 0.1, c[1]) for c in cases], axis=-1)
    out = derived_outputs(P, batch)
    assert out.shape == (len(DERIVED_NAMES), len(cases))
    assert out[3].tolist() == [c[2] for c in cases] and out[4].tolist() == [c[3] for c in cases]


def test_the_disturbed_model_is_the_plain_one_at_no_disturbance_and_adds_its_torque():
    plain, disturbed = RiderlessModel(P), DisturbedRiderlessModel(P)
    assert disturbed.inputs == {
        "actuation": plain.inputs["actuation"],
        "disturbance": ("roll_torque", "spin"),
    }
    assert disturbed.disturbance_port == "disturbance" and set(disturbed.input_units) == set(disturbed.inputs)
    x, u = _state(2.0, 0.1, 0.05, 0.2), np.array([0.1, 0.2, 0.3])
    base = plain.dynamics(x, {"actuation": u})
    same = disturbed.dynamics(x, {"actuation": u, "disturbance": np.array([0.0, P.omega_s])})
    np.testing.assert_allclose(same, base, rtol=1e-14)
    pushed = disturbed.dynamics(x, {"actuation": u, "disturbance": np.array([5.0, P.omega_s])})
    diff = pushed - base
    assert (
        np.all(diff[:7] == 0.0) and diff[8] == 0.0 and diff[7] > 0.0
    )  # only the roll acceleration, to +roll

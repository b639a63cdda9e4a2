"""The RoA criterion decides real cases: a point is recovered when it has
neither fallen nor failed AND at T its roll is within roll_tol of the target
AND its roll rate within rate_tol (analysis/roa.py). Each case below is built
so that exactly one part of the criterion decides it: an upright bike that
has not converged at a short horizon T is not recovered, whether its roll or
its roll rate is what is still off. Batch and Drake runs are both checked,
through the public functions only."""

import math

import numpy as np
import pytest

from bikebot_drake.analysis.roa import RoaConfig, initial_states, simulate_batch, simulate_drake

D = math.radians

# (controller, config changes, roll0 deg, roll-rate0 deg/s, what decides it)
CASES = [
    # still rolling at T = 0.3 s, roll within a wide 10 deg tolerance: only the rate is off
    ("eic", dict(horizon=0.3, roll_tol=D(10.0)), 0.0, 20.0, "rate"),
    # released at 8 deg, still 5 deg off at T with a 60 deg/s rate tolerance: only the roll is off
    ("eic", dict(horizon=0.3, rate_tol=D(60.0)), 8.0, 0.0, "roll"),
    # nearly upright: converged within both tolerances at T
    ("eic", dict(horizon=0.3), 0.3, 0.5, "recovered"),
    ("gyro", dict(horizon=0.2, roll_tol=D(2.0)), 0.0, 6.0, "rate"),
    ("gyro", dict(horizon=0.2, rate_tol=D(60.0)), 1.5, 0.0, "roll"),
    ("gyro", dict(horizon=0.2), 0.1, 0.1, "recovered"),
]


def _config(controller, changes):
    return RoaConfig(controller=controller, speed=2.0 if controller == "eic" else 0.0, **changes)


def _check(cfg, decides, fell, failed, recovered, roll_err, rate):
    assert not fell and not failed  # upright all along: only the end state can decide
    roll_ok, rate_ok = abs(roll_err) < cfg.roll_tol, abs(rate) < cfg.rate_tol
    # the premise of the case: exactly the named part is off
    assert (roll_ok, rate_ok) == {"rate": (True, False), "roll": (False, True), "recovered": (True, True)}[
        decides
    ]
    assert recovered == (decides == "recovered")


@pytest.mark.parametrize("controller, changes, roll0, rate0, decides", CASES)
def test_batch_criterion_needs_roll_and_rate_converged_at_t(controller, changes, roll0, rate0, decides):
    cfg = _config(controller, changes)
    out = simulate_batch(cfg, initial_states(cfg, np.array([D(roll0)]), np.array([D(rate0)])))
    x = out.final_state[:, 0]
    _check(cfg, decides, out.fell[0], out.failed[0], bool(out.recovered[0]), x[6] - out.target[0], x[7])


@pytest.mark.parametrize("controller, changes, roll0, rate0, decides", CASES)
def test_drake_criterion_needs_roll_and_rate_converged_at_t(controller, changes, roll0, rate0, decides):
    cfg = _config(controller, changes)
    r = simulate_drake(cfg, initial_states(cfg, np.array([D(roll0)]), np.array([D(rate0)]))[:, 0])
    x = r["final_state"]
    _check(cfg, decides, r["fell"], r["failed"], r["recovered"], x[6] - r["target"], x[7])


def test_a_fall_is_never_recovered_even_with_loose_tolerances():
    # released far past what the gyro can hold: falls before T, whatever the tolerances
    cfg = _config("gyro", dict(horizon=3.0, roll_tol=D(89.0), rate_tol=D(1e4)))
    out = simulate_batch(cfg, initial_states(cfg, np.array([D(20.0)]), np.array([0.0])))
    assert out.fell[0] and not out.recovered[0]

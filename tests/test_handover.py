"""The gyro's region at the hand-over (analysis/handover.py, issue 13 part
3): the pivot angle and the held pivot rate enter the same batch loop as
analysis/roa.py's region."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bikebot_drake.analysis import handover as ho
from bikebot_drake.analysis import roa
from bikebot_drake.cli import main
from bikebot_drake.params import BikebotParams

P2 = BikebotParams().replace(omega_s=314.16)  # twice Table 1's momentum, as in Fig. 11
CFG = roa.RoaConfig(speed=0.0, controller="gyro", grid=9, horizon=2.0, params=P2)


def test_at_zero_pivot_and_rate_it_is_the_sampled_region():
    """Starting the law at t = period with a zero held rate (the hand-over
    path) gives sampled_roa's map, which starts at t = 0 from rest."""
    a, b = roa.sampled_roa(CFG), ho.gyro_region(CFG, 0.0, 0.0)
    np.testing.assert_array_equal(a.recovered, b.recovered)
    assert a.recovered.any() and not a.recovered.all()


@pytest.mark.parametrize(("pivot_deg", "rate"), [(30.0, 1.0), (-50.0, 0.5)])
def test_region_is_point_symmetric_in_roll_pivot_and_pivot_rate(pivot_deg, rate):
    """The plant and the law are odd in (roll, roll rate, pivot, pivot rate):
    the region at (pivot, rate) is the one at (-pivot, -rate) reflected
    through the origin of the (symmetric) grid."""
    a = ho.gyro_region(CFG, math.radians(pivot_deg), rate)
    b = ho.gyro_region(CFG, -math.radians(pivot_deg), -rate)
    np.testing.assert_array_equal(a.recovered, b.recovered[::-1, ::-1])


@pytest.mark.parametrize("rate", [1.0, -2.0])
def test_the_held_pivot_rate_is_the_laws_memory(rate):
    """Over one period the pivot moves by the applied rate, which the
    acceleration limit keeps within gamma_w^max * period of the held rate
    (from rest it could move only gamma_w^max * period^2)."""
    cfg = CFG.replace(horizon=CFG.period)
    pivot0 = math.radians(10.0)
    out = ho.handover_outcome(cfg, 0.0, 0.0, pivot0, rate)
    applied = (out.final_state[8, 0] - pivot0) / cfg.period
    assert abs(applied - rate) <= P2.gamma_w_max * cfg.period * (1 + 1e-9)
    assert abs(applied) > 2 * P2.gamma_w_max * cfg.period


def test_bad_pivot_or_controller_raise():
    with pytest.raises(ValueError, match="pivot"):
        ho.handover_outcome(CFG, 0.0, 0.0, 2.0, 0.0)
    with pytest.raises(ValueError, match="pivot_rate"):
        ho.handover_outcome(CFG, 0.0, 0.0, 0.0, 7.0)
    with pytest.raises(ValueError, match="controller"):
        ho.gyro_region(roa.RoaConfig(speed=2.0, grid=3))


class _Run:
    """A logged run with a mode switch stationary -> moving -> transition."""

    names = ("mode", "speed", "steer", "roll", "roll_rate", "pivot", "pivot_rate")

    def __init__(self):
        self.t = np.arange(6) * 0.01
        self.s = {
            "mode": np.array([0, 0, 1, 1, 2, 2], float),
            "speed": np.linspace(0, 1, 6),
            "steer": np.zeros(6),
            "roll": np.radians([0, 1, 2, 3, 4, 5]),
            "roll_rate": np.radians([0, 10, 20, 30, 40, 50]),
            "pivot": np.radians([0, -5, -10, -15, -20, -25]),
            "pivot_rate": np.array([0.0, 0.1, 0.2, 0.3, 0.4, 0.5]),
        }

    def get(self, name):
        return self.s[name]


def test_handover_states_take_the_state_after_and_the_rate_before_the_switch():
    states = ho.handover_states(_Run())
    assert [(s["from"], s["to"]) for s in states] == [("stationary", "moving"), ("moving", "transition")]
    last = states[1]
    assert last["time_s"] == pytest.approx(0.04)
    assert last["roll_deg"] == pytest.approx(4.0) and last["roll_rate_deg_s"] == pytest.approx(40.0)
    assert last["pivot_deg"] == pytest.approx(-20.0) and last["pivot_rate_rad_s"] == pytest.approx(0.3)


@pytest.mark.parametrize(
    "argv",
    [
        ["--pivots-deg", "100"],
        ["--pivot-rates", "7"],
        ["--pivot-rates", "x"],
        ["--controllers", "D"],
        ["--horizon", "0"],
        ["--speed", "-1"],
        ["--sensors", "perfect"],
    ],
)
def test_cli_bad_input_exits_2(argv, tmp_path, capsys):
    assert main(["handover", *argv, "--seeds", "0", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and argv[0] in err[0]

"""Trunk-torque drivers: the PD law, the replayed series and their bad input."""

import numpy as np
import pytest

from bikebot_drake.params import BikebotParams
from bikebot_drake.rider.trunk import TrunkLaw, TrunkTorqueDriver, TrunkTorqueSeries

P = BikebotParams()


def test_default_law_holds_the_trunk_with_critical_damping():
    law = TrunkLaw.for_params(P)
    k_net = law.k_p - P.m_h * P.g * P.h_h
    inertia = P.m_h * P.h_h**2
    poles = np.roots([inertia, law.k_d, k_net])
    assert np.all(poles.real < 0)
    np.testing.assert_allclose(poles, poles[0], rtol=1e-6)  # a double pole: critical damping
    assert law.torque(0.1, 0.0) == pytest.approx(-law.k_p * 0.1)


def test_series_interpolates_and_round_trips_through_csv(tmp_path):
    t = np.linspace(0, 2, 201)
    s = TrunkTorqueSeries(t, 5 * np.sin(t))
    assert s(0.505) == pytest.approx(5 * (np.sin(0.5) + np.sin(0.51)) / 2, rel=1e-12)
    s.save_csv(tmp_path / "tau.csv")
    s2 = TrunkTorqueSeries.load_csv(tmp_path / "tau.csv")
    np.testing.assert_allclose(s2.tau, s.tau)


@pytest.mark.parametrize(
    "t, tau, match",
    [
        ([0, 0.01, 0.02, 0.03], [1.0, np.nan, 0.0, 0.0], r"tau\[1\] is nan \(t = 0.01 s\)"),
        ([0, 0.01, np.nan, 0.03], [0.0] * 4, r"t\[2\] is nan"),
        ([0, 0.01, 0.02, 0.015, 0.03], [0.0] * 5, "not strictly increasing at sample 3"),
        ([0, 0.01, 0.01, 0.02], [0.0] * 4, "not strictly increasing"),
        ([0, 0.01, 0.02, 0.5, 0.51], [0.0] * 5, "gap of 0.48 s after t = 0.02 s"),
        ([0.0], [1.0], "at least 2 samples"),
        ([0, 1, 2], [0.0, 1.0], "equal length"),
    ],
)
def test_bad_series_are_refused_naming_the_problem(t, tau, match):
    with pytest.raises(ValueError, match=match):
        TrunkTorqueSeries(t, tau)


def test_series_outside_its_span_and_missing_file(tmp_path):
    s = TrunkTorqueSeries([0, 1], [0, 1])
    with pytest.raises(ValueError, match="outside the series"):
        s(1.5)
    with pytest.raises(ValueError, match="no such file"):
        TrunkTorqueSeries.load_csv(tmp_path / "missing.csv")


def test_driver_refuses_a_law_that_cannot_hold_the_trunk():
    with pytest.raises(ValueError, match="does not hold the trunk up"):
        TrunkTorqueDriver(P, TrunkLaw(k_p=50.0, k_d=10.0))
    with pytest.raises(ValueError, match="needs a law, a series"):
        TrunkTorqueDriver(P)
    with pytest.raises(ValueError, match="k_d must be"):
        TrunkLaw(k_p=1.0, k_d=-1.0)


def test_driver_adds_law_and_series():
    law = TrunkLaw(k_p=300.0, k_d=20.0)
    series = TrunkTorqueSeries([0, 10], [0, 10])
    d = TrunkTorqueDriver(P, law, series)
    ctx = d.CreateDefaultContext()
    x = np.zeros(11)
    x[9], x[10] = 0.1, -0.2
    d.get_input_port(0).FixValue(ctx, x)
    ctx.SetTime(2.5)
    assert d.get_output_port(0).Eval(ctx)[0] == pytest.approx(-30.0 + 4.0 + 2.5)

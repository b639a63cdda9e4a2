"""The rider's trunk drivers (rider/trunk.py) where test_rider_trunk.py
does not look: each refusal's full one-line message, the limits of each
check (zero gains, the stiffness of 1, a gap of exactly max_gap, k_p equal
to m_h g h_h), the default gap of 5 median spacings, the CSV's header,
blank lines and bad rows, and the driver with a law alone or a series
alone. Fast, for mutation testing of the module (tools/mutation.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bikebot_drake.params import BikebotParams
from bikebot_drake.rider.trunk import TrunkLaw, TrunkTorqueDriver, TrunkTorqueSeries

P = BikebotParams()


@pytest.mark.parametrize(
    "k_p, k_d, message",
    [
        (math.nan, 1.0, "TrunkLaw.k_p must be a finite number >= 0, got nan"),
        (-1.0, 1.0, "TrunkLaw.k_p must be a finite number >= 0, got -1.0"),
        ("1", 1.0, "TrunkLaw.k_p must be a finite number >= 0, got '1'"),
        (1.0, math.inf, "TrunkLaw.k_d must be a finite number >= 0, got inf"),
    ],
)
def test_a_bad_gain_is_one_line_naming_it(k_p, k_d, message):
    with pytest.raises(ValueError) as info:
        TrunkLaw(k_p=k_p, k_d=k_d)
    assert str(info.value) == message


def test_the_default_gains_are_the_module_docs():
    """k_p = 2 m_h g h_h = 206 N m/rad, k_d = 36 N m s/rad for Table 1's rider."""
    law = TrunkLaw.for_params(P)
    assert law.k_p == pytest.approx(2 * P.m_h * P.g * P.h_h) and round(law.k_p) == 206
    assert round(law.k_d) == 36
    assert TrunkLaw(k_p=0, k_d=0).torque(0.3, 0.2) == 0.0
    stiff = TrunkLaw.for_params(P, stiffness=3.0)
    assert stiff.k_p == pytest.approx(3 * P.m_h * P.g * P.h_h)
    with pytest.raises(ValueError) as info:
        TrunkLaw.for_params(P, stiffness=1.0)
    assert str(info.value) == "TrunkLaw.for_params: stiffness must be > 1 to hold the trunk, got 1.0"
    assert TrunkLaw.for_params(P, stiffness=1.01).k_d > 0
    law = TrunkLaw(k_p=300.0, k_d=20.0)
    assert law.torque(0.1, -0.2) == pytest.approx(-30.0 + 4.0)
    np.testing.assert_allclose(law.torque(np.array([0.1, 0.0]), np.array([0.0, 1.0])), [-30.0, -20.0])


def test_series_messages_name_the_sample_and_time():
    e = "TrunkTorqueSeries: "
    cases = [
        (([0, 1, 2], [0.0, 1.0]), "TrunkTorqueSeries: t and tau must be 1-D of equal length, got (3,), (2,)"),
        (
            ([[0, 1], [2, 3]], [[0, 1], [2, 3]]),
            e + "t and tau must be 1-D of equal length, got (2, 2), (2, 2)",
        ),
        (([0.0], [1.0]), "TrunkTorqueSeries: needs at least 2 samples, got 1"),
        (([0, 1, 2], [0.0, math.inf, 1.0]), e + "tau[1] is inf (t = 1 s): NaN or infinite sample"),
        (([0, math.nan, 2], [0.0, math.nan, 1.0]), "TrunkTorqueSeries: t[1] is nan: NaN or infinite sample"),
        (
            ([0, 1, 0.5, 2], [0.0] * 4),
            e + "time base not strictly increasing at sample 2 (t = 1 s then 0.5 s)",
        ),
        (([0, 1, 2, 30], [0.0] * 4), "TrunkTorqueSeries: gap of 28 s after t = 2 s exceeds max_gap = 5 s"),
    ]
    for (t, tau), message in cases:
        with pytest.raises(ValueError) as info:
            TrunkTorqueSeries(t, tau)
        assert str(info.value) == message
    for bad in (0.0, -1.0, math.nan):
        with pytest.raises(ValueError) as info:
            TrunkTorqueSeries([0, 1], [0, 1], max_gap=bad)
        assert str(info.value) == f"TrunkTorqueSeries.max_gap must be > 0 s, got {bad!r}"


def test_the_default_gap_is_five_median_spacings_and_max_gap_itself_is_allowed():
    t = [0.0, 1.0, 2.0, 3.0, 8.0]  # median spacing 1 s, one gap of 5 s
    assert TrunkTorqueSeries(t, [0.0] * 5).max_gap == 5.0
    with pytest.raises(ValueError, match="gap of 5.1 s"):
        TrunkTorqueSeries([0.0, 1.0, 2.0, 3.0, 8.1], [0.0] * 5)
    assert TrunkTorqueSeries([0.0, 1.0, 2.0, 3.0, 8.1], [0.0] * 5, max_gap=6.0).max_gap == 6.0
    s = TrunkTorqueSeries([1.0, 3.0], [2.0, 6.0])
    assert s.span == (1.0, 3.0) and (s(1.0), s(3.0), s(2.5)) == (2.0, 6.0, 5.0)
    with pytest.raises(ValueError) as info:
        s(0.5)
    assert str(info.value) == "TrunkTorqueSeries: t = 0.5 s is outside the series [1, 3] s"


def test_the_csv_has_a_header_skips_blank_lines_and_names_a_bad_row(tmp_path):
    path = tmp_path / "tau.csv"
    TrunkTorqueSeries([0.0, 0.5, 1.0], [1.0, -2.0, 3.0]).save_csv(path)
    assert path.read_text().splitlines()[0] == "t_s,tau_h_Nm"
    path.write_text("time,torque\n0,1\n\n1,2\n  \n2,0.5\n")
    s = TrunkTorqueSeries.load_csv(path)
    assert s.t.tolist() == [0.0, 1.0, 2.0] and s.tau.tolist() == [1.0, 2.0, 0.5]
    assert TrunkTorqueSeries.load_csv(path, max_gap=1.5).max_gap == 1.5
    for text, message in (
        ("h\n0,1\n1,2,3\n", f"TrunkTorqueSeries: {path} line 3: expected 2 columns (t, tau_h), got 3"),
        ("h\n0,1\n1, x \n", f"TrunkTorqueSeries: {path} line 3, column 2 (tau_h_Nm): 'x' is not a number"),
        ("h\nzero,1\n", f"TrunkTorqueSeries: {path} line 2, column 1 (t_s): 'zero' is not a number"),
    ):
        path.write_text(text)
        with pytest.raises(ValueError) as info:
            TrunkTorqueSeries.load_csv(path)
        assert str(info.value) == message
    with pytest.raises(ValueError) as info:
        TrunkTorqueSeries.load_csv(tmp_path / "none.csv")
    assert str(info.value) == f"TrunkTorqueSeries: no such file {str(tmp_path / 'none.csv')!r}"


def _eval(driver, t, trunk, rate):
    ctx = driver.CreateDefaultContext()
    x = np.zeros(11)
    x[9], x[10] = trunk, rate
    driver.GetInputPort("state").FixValue(ctx, x)
    ctx.SetTime(t)
    return driver.GetOutputPort("trunk_torque").Eval(ctx)[0]


def test_the_driver_with_a_law_alone_or_a_series_alone():
    held = P.m_h * P.g * P.h_h
    law = TrunkLaw(k_p=300.0, k_d=20.0)
    assert _eval(TrunkTorqueDriver(P, law), 1.0, 0.1, -0.2) == pytest.approx(-26.0)
    series = TrunkTorqueSeries([0, 10], [0, 10])
    assert _eval(TrunkTorqueDriver(P, series=series), 2.5, 0.1, -0.2) == pytest.approx(2.5)
    with pytest.raises(ValueError) as info:
        TrunkTorqueDriver(P, TrunkLaw(k_p=held, k_d=10.0))
    assert str(info.value) == (
        f"TrunkLaw.k_p = {held:g} N m/rad does not hold the trunk up: it must exceed "
        f"m_h g h_h = {held:g} N m/rad"
    )
    soft = TrunkTorqueDriver(P, TrunkLaw(k_p=1.0, k_d=0.0), series)  # a soft law with a replay is allowed
    assert _eval(soft, 4.0, 0.5, 0.0) == pytest.approx(4.0 - 0.5)
    assert TrunkTorqueDriver(P, law).HasDirectFeedthrough(0, 0)
    with pytest.raises(ValueError) as info:
        TrunkTorqueDriver(P)
    assert str(info.value) == "TrunkTorqueDriver needs a law, a series, or both"

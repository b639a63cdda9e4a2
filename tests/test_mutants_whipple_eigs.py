"""analysis/whipple_eigs.py beyond test_whipple.py (issue 16's mutation
score): the lean rows against the published benchmark matrices and against
central differences of Eq. (12) with the flywheel, the band's edges where
the search range cuts them, the limit bicycle's mass properties and the
sweep's JSON."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_whipple import CAPSIZE_SPEED, PUBLISHED_MATRICES, WEAVE_SPEED

from bikebot_drake.analysis import whipple_eigs as we
from bikebot_drake.params import BikebotParams
from bikebot_drake.plant import equations as eq
from bikebot_drake.plant.whipple import WhippleModel, benchmark, bikebot


@pytest.fixture(scope="module")
def model():
    return WhippleModel(benchmark())


@pytest.mark.parametrize("v", [0.0, 1.5, 4.0])
def test_whipple_lean_row_is_the_published_first_row(v):
    """Meijaard's lean row at v: M[0], v C1[0], g K0[0] + v^2 K2[0]."""
    M, C1, K0, K2 = (np.array(PUBLISHED_MATRICES[k]) for k in ("M", "C1", "K0", "K2"))
    g = benchmark().g
    row = we.whipple_lean_row(benchmark(), v)
    want = {
        "M_rr": M[0, 0], "M_rs": M[0, 1], "C_rr": v * C1[0, 0], "C_rs": v * C1[0, 1],
        "K_rr": g * K0[0, 0] + v**2 * K2[0, 0], "K_rs": g * K0[0, 1] + v**2 * K2[0, 1],
    }  # fmt: skip
    for k, w in want.items():
        assert row[k] == pytest.approx(w, abs=1e-11), k


@pytest.mark.parametrize("v", [0.7, 3.0])
def test_kinematic_lean_row_with_the_flywheel_is_eq_12_differenced(v):
    """Table 1's bike with its flywheel (I_z > 0): the coefficients are
    -J_t times central differences of Eq. (12)'s roll acceleration in
    (roll, steer, roll rate, steer rate) at upright straight running,
    pivot 0, with J_t = m_b h_b^2 + J_b + I_z / 2 written out here."""
    p = BikebotParams()
    assert p.I_z > 0
    J_t = p.m_b * p.h_b**2 + p.J_b + 0.5 * p.I_z

    def accel(z):
        x = np.zeros(9)
        x[3], x[6], x[5], x[7] = v, z[0], z[1], z[2]
        return eq.plant_dynamics(p, x, np.array([0.0, z[3], 0.0]))[7]

    h = 1e-6
    d = [(accel(h * e) - accel(-h * e)) / (2 * h) for e in np.eye(4)]
    row = we.kinematic_lean_row(p, v)
    assert row["M_rr"] == pytest.approx(J_t, rel=1e-14) and row["M_rs"] == 0.0
    for k, i in (("K_rr", 0), ("K_rs", 1), ("C_rr", 2), ("C_rs", 3)):
        assert row[k] == pytest.approx(-J_t * d[i], rel=1e-7, abs=1e-7), k
    assert row["K_rr"] == pytest.approx(-p.m_b * p.g * p.h_b, rel=1e-9)  # gravity alone at upright


def test_the_band_edges_where_the_search_range_ends(model):
    """Below the weave speed no edge is found, between the two only the
    weave edge, and the capsize edge (6.024 m/s) once the range covers
    it: 6.1 m/s takes it in, 6.0 does not."""
    assert all(math.isnan(e) for e in we.stable_band(model, v_max=3.0))
    up, down = we.stable_band(model, v_max=6.0)
    assert up == pytest.approx(WEAVE_SPEED, abs=1e-12) and math.isnan(down)
    up, down = we.stable_band(model, v_max=6.1)
    assert down == pytest.approx(CAPSIZE_SPEED, abs=1e-12)
    # a coarser grid finds the same edges (Brent's method refines them)
    up2, down2 = we.stable_band(model, v_max=10.0, step=0.7)
    assert (up2, down2) == pytest.approx((WEAVE_SPEED, CAPSIZE_SPEED), abs=1e-12)


def test_the_limit_bicycle_is_the_riderless_plant_as_one_rigid_body():
    """kinematic_limit_params: the whole mass m_b at (l_b, -h_b) with roll
    inertia J_b about its centre and no xz product, fork and wheels
    without mass or inertia, no flywheel; the plant's geometry."""
    p = BikebotParams(m_b=47.0, J_b=2.1, h_b=0.6, l_b=0.3)
    wp = we.kinematic_limit_params(p)
    assert (wp.mR, wp.mF, wp.mH) == (0.0, 0.0, 0.0)
    assert (wp.IRxx, wp.IRyy, wp.IFxx, wp.IFyy, wp.IHxx, wp.IHyy, wp.IHzz, wp.IHxz) == (0.0,) * 8
    assert (wp.mB, wp.xB, wp.zB, wp.IBxx, wp.IBxz) == (47.0, 0.3, -0.6, 2.1, 0.0)
    assert (wp.I_z, wp.omega_s) == (0.0, 0.0)
    assert (wp.w, wp.c, wp.lam, wp.g) == (p.l, p.l_t, p.eps, p.g)


def test_benchmark_matrices_of_another_bicycle_come_from_its_own_parameters():
    """The bikebot mapping's matrices: M is the lean-steer mass matrix at
    rest and K0 g + v^2 K2 its stiffness at v (checked at 2 m/s against
    the lean row computed at that speed)."""
    wp = bikebot(BikebotParams())
    bm = we.benchmark_matrices(WhippleModel(wp))
    row = we.whipple_lean_row(wp, 2.0)
    assert bm.M[0, 0] == pytest.approx(row["M_rr"], rel=1e-12)
    assert bm.M[0, 1] == pytest.approx(row["M_rs"], rel=1e-12)
    assert 2.0 * bm.C1[0, 1] == pytest.approx(row["C_rs"], rel=1e-9)
    assert wp.g * bm.K0[0, 0] + 4.0 * bm.K2[0, 0] == pytest.approx(row["K_rr"], rel=1e-9)
    assert wp.g * bm.K0[0, 1] + 4.0 * bm.K2[0, 1] == pytest.approx(row["K_rs"], rel=1e-9)
    assert not np.allclose(bm.M, PUBLISHED_MATRICES["M"])


def test_the_sweep_of_a_given_bicycle_and_its_json():
    wp = bikebot(BikebotParams())
    s = we.eigen_sweep(params=wp, speeds=[0.5, 2])
    want = we.lean_steer_eigenvalues(WhippleModel(wp), [0.5, 2.0])
    np.testing.assert_allclose(s.eigenvalues, want, rtol=1e-12)
    assert not np.allclose(s.eigenvalues, we.lean_steer_eigenvalues(WhippleModel(benchmark()), [0.5, 2.0]))
    d = s.to_json()
    assert d["model"] == "whipple" and d["state_names"] == ["roll", "steer", "roll_rate", "steer_rate"]
    assert d["speeds_mps"] == [0.5, 2.0] and all(type(v) is float for v in d["speeds_mps"])
    assert d["eigenvalues"][1] == [[e.real, e.imag] for e in want[1]]


def test_no_speeds_still_gives_the_band_and_no_edge_gives_null():
    s = we.eigen_sweep(params=benchmark(), speeds=[])
    assert s.eigenvalues.size == 0
    assert (s.weave_speed_mps, s.capsize_speed_mps) == pytest.approx((WEAVE_SPEED, CAPSIZE_SPEED), abs=1e-12)
    e = we.EigenSweep(np.array([1.0]), np.zeros((1, 4), complex), math.nan, math.inf).to_json()
    assert e["weave_speed_mps"] is None and e["capsize_speed_mps"] is None
    e = we.EigenSweep(np.array([1.0]), np.zeros((1, 4), complex), 4.5, 6.0).to_json()
    assert (e["weave_speed_mps"], e["capsize_speed_mps"]) == (4.5, 6.0)


def _scaled_gravity(capsize):
    """The benchmark bicycle under gravity s g, s chosen to put its capsize
    edge at ``capsize`` m/s. Meijaard's M q'' + v C1 q' + (g K0 + v^2 K2) q
    = 0 is unchanged by g -> s g, v -> sqrt(s) v, t -> t / sqrt(s), so the
    eigenvalues scale by sqrt(s) and both band edges by sqrt(s)."""
    s = (capsize / CAPSIZE_SPEED) ** 2
    wp = benchmark().replace(g=benchmark().g * s)
    return wp, math.sqrt(s)


def test_gravity_scales_the_eigenvalues_and_the_band_edges_by_its_square_root():
    wp, r = _scaled_gravity(9.95)
    e = we.lean_steer_eigenvalues(WhippleModel(wp), [r * 2.5])
    np.testing.assert_allclose(e, r * we.lean_steer_eigenvalues(WhippleModel(benchmark()), [2.5]), rtol=1e-10)
    # the default range (0 to 10 m/s in 0.1 m/s steps) reaches an edge at 9.95 m/s
    band = we.stable_band(WhippleModel(wp))
    assert band == pytest.approx((r * WEAVE_SPEED, 9.95), abs=1e-9)
    # both edges below 1 m/s: the grid starts at rest
    wp, r = _scaled_gravity(0.8)
    assert we.stable_band(WhippleModel(wp), v_max=1.2) == pytest.approx((r * WEAVE_SPEED, 0.8), abs=1e-9)


def test_an_edge_beyond_the_search_range_is_missing_until_the_range_covers_it():
    """Capsize at 10.5 m/s: past stable_band's default 10 m/s and a sweep's
    range, max(10 m/s, its top speed), until a sweep's speeds pass it."""
    wp, r = _scaled_gravity(10.5)
    up, down = we.stable_band(WhippleModel(wp))
    assert up == pytest.approx(r * WEAVE_SPEED, abs=1e-9) and math.isnan(down)
    s = we.eigen_sweep(params=wp, speeds=[1.0])
    assert s.weave_speed_mps == pytest.approx(up, abs=1e-12) and math.isnan(s.capsize_speed_mps)
    s = we.eigen_sweep(params=wp, speeds=[1.0, 10.6])
    assert s.capsize_speed_mps == pytest.approx(10.5, abs=1e-9)


@pytest.mark.parametrize("J_b", [0.3, 2.5, 9.0])
def test_the_limit_bodys_inertia_is_physically_valid(J_b):
    """The placeholders IByy and IBzz (the lean row does not see them) keep
    the rear body a rigid body Drake accepts: positive principal moments
    obeying the triangle inequality, for small and large roll inertias."""
    from pydrake.multibody.tree import RotationalInertia

    wp = we.kinematic_limit_params(BikebotParams(J_b=J_b))
    inertia = RotationalInertia(wp.IBxx, wp.IByy, wp.IBzz, 0.0, wp.IBxz, 0.0)
    assert inertia.CouldBePhysicallyValid()
    assert min(wp.IBxx, wp.IByy, wp.IBzz) > 0.0


def test_the_band_search_stops_at_v_max_whatever_the_step(model):
    """The grid spans [0, v_max] exactly: with v_max = 6.01 m/s (below the
    6.024 m/s capsize edge) and a 1.6 m/s step, a grid of whole steps would
    reach 6.4 m/s and report the capsize edge past the range asked for."""
    up, down = we.stable_band(model, v_max=6.01, step=1.6)
    assert up == pytest.approx(WEAVE_SPEED, abs=1e-12) and math.isnan(down)
    for v_max, step in ((6.1, 1.6), (6.03, 0.7), (7.3, 2.9)):
        up, down = we.stable_band(model, v_max=v_max, step=step)
        assert down == pytest.approx(CAPSIZE_SPEED, abs=1e-12), (v_max, step)


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"v_max": 0.0}, "v_max"),
        ({"v_max": float("nan")}, "v_max"),
        ({"step": -0.1}, "step"),
        ({"step": float("inf")}, "step"),
        ({"v_max": "6"}, "v_max"),
        ({"step": True}, "step"),
    ],
)
def test_the_band_search_refuses_a_bad_range_naming_it(model, kwargs, name):
    with pytest.raises(ValueError, match=rf"stable_band: {name} must be a finite speed > 0 in m/s, got "):
        we.stable_band(model, **kwargs)

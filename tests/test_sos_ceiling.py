"""The sampled ceiling (analysis/sos_ceiling.py, docs/roa.md "The sampled
ceiling"): the Gram V's rows against the V and dV/dt they stand for (a
finite difference along the flow, the slice's extents by hand), the
ceiling on toy fields whose answer is known by hand (the box, an invariant
line, the command's limit), and bad input refused in one line."""

from __future__ import annotations

import numpy as np
import pytest

from bikebot_drake.analysis import sos
from bikebot_drake.analysis import sos_ceiling as sc
from bikebot_drake.analysis.roa import RoaConfig

_ROT = np.array([[-1.0, 2.0], [-2.0, -1.0]])  # A + A' = -2 I: V = z'z decreases everywhere


def _linear(Z):
    return _ROT @ Z, None


def _cubic(Z):
    # z1' = -z1 + z1^3: z1 = +-1 are equilibria for every z2, so no region of attraction
    # reaches |z1| = 1, and V = z'z shows |z1| < 1 with z2 = 0 is in it
    return np.stack([-Z[0] + Z[0] ** 3, -Z[1]]), None


@pytest.mark.parametrize("degree", [2, 4])
def test_the_gram_rows_are_V_and_its_rate_along_the_flow(degree):
    rng = np.random.default_rng(0)
    Vc = sc._GramV(3, degree)
    G = rng.standard_normal((Vc.k, Vc.k))
    Q = G @ G.T
    Z = rng.uniform(-1, 1, (3, 50))
    F = np.stack([Z[1], -Z[0] - Z[2] ** 2, Z[0] * Z[1] - Z[2]])
    q = Q[Vc.iu]
    m = np.array([[np.prod([z[i] for i in t]) for t in Vc.mono] for z in Z.T]).T  # the monomials by hand
    assert Vc.row_V(Z) @ q == pytest.approx(np.einsum("in,ij,jn->n", m, Q, m), rel=1e-12)
    h = 1e-6  # d/dt V(z + t F) at t = 0, central difference
    fd = (Vc.value(Q, Z + h * F) - Vc.value(Q, Z - h * F)) / (2 * h)
    assert Vc.row_dV(Z, F) @ q == pytest.approx(fd, rel=1e-6, abs=1e-6)
    assert Vc.rate(Q, Z, F) == pytest.approx(fd, rel=1e-6, abs=1e-6)
    U = sc._unit(rng.standard_normal((3, 40)))
    r = Vc.crossing(Q, U)
    assert Vc.value(Q, U * r) == pytest.approx(np.ones(40), rel=1e-9)


def test_the_slice_extents_of_a_quadratic_are_slice_halfwidths():
    rng = np.random.default_rng(1)
    G = rng.standard_normal((4, 4))
    P = G @ G.T + np.eye(4)
    roll, ends, disc = sc._slice_extents(sc._GramV(4, 2), P, (1, 3), rays=20_000)
    assert roll == pytest.approx(sos.slice_halfwidths(P, 1.0, (1, 3))[0], rel=1e-4)
    S = P[np.ix_([1, 3], [1, 3])]
    assert disc == pytest.approx(1.0 / np.sqrt(np.linalg.eigvalsh(S)[-1]), rel=1e-4)  # the inscribed disc
    for e in ends:
        assert e @ P @ e == pytest.approx(1.0, rel=1e-9)


@pytest.mark.parametrize("degree", [2, 4])
def test_on_a_linear_field_the_ceiling_is_the_box(degree):
    """Every level of V = z'z holds on z' = A z with A + A' < 0, so only the
    box |z_i| <= 1 stops the set: half-width 1 and the box binds."""
    out = sc.sampled_ceiling(_linear, 2, (0, 1), degree=degree, samples=200, check=3000)
    assert out["roll_halfwidth"] == pytest.approx(1.0, abs=2e-3)
    assert out["binds"] == ["box"]
    assert out["check"]["failures"] == 0


@pytest.mark.parametrize("degree", [2, 4])
def test_on_a_cubic_field_the_ceiling_is_the_invariant_line(degree):
    """The box is |z_i| <= 2 here; the line z1 = 1 of equilibria stops every
    V class, and the quadratic z'z reaches it: the ceiling is 1 from below,
    and dV/dt is what binds."""
    out = sc.sampled_ceiling(_cubic, 2, (0, 1), degree=degree, box=np.array([2.0, 2.0]), samples=200,
                             check=3000)  # fmt: skip
    assert 0.95 < out["roll_halfwidth"] <= 1.0
    assert out["binds"] == ["dV/dt"]
    assert out["check"]["failures"] == 0


def test_the_command_limit_cuts_the_ceiling_where_the_command_reaches_it():
    """On the linear field a command 2 z1 with limit 1 allows |z1| <= 1/2."""
    out = sc.sampled_ceiling(lambda Z: (_ROT @ Z, 2.0 * Z[0]), 2, (0, 1), limit=1.0, samples=200, check=3000)
    assert out["roll_halfwidth"] == pytest.approx(0.5, abs=5e-3)
    assert "rate limit" in out["binds"] and "box" not in out["binds"]
    assert out["check"]["command_use"] <= 1.0


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"degree": 3}, r"^degree 3: must be one of \(2, 4\)"),
        ({"objective": "area"}, r"^objective 'area': must be one of"),
        ({"samples": 5}, r"^samples 5: must be an integer >= 10"),
        ({"eps": float("nan")}, r"^eps nan: must be finite and >= 0"),
        ({"limit": -1.0}, r"^limit -1.0: must be > 0"),
    ],
)
def test_bad_settings_are_refused_in_one_line(kwargs, message):
    with pytest.raises(ValueError, match=message):
        sc.sampled_ceiling(_linear, 2, (0, 1), **kwargs)


def test_the_eic_field_is_the_loops_own_code_or_its_cubic():
    cfg = RoaConfig(speed=2.0)
    with pytest.raises(ValueError, match="^model 'fit': must be one of"):
        sc.eic_sampled_field(cfg, model="fit")
    true, scale, tay = sc.eic_sampled_field(cfg)
    cubic, _, _ = sc.eic_sampled_field(cfg, model="taylor3", taylor=tay)
    f, _ = sos.eic_line_field(cfg)
    Z = np.random.default_rng(2).uniform(-1e-2, 1e-2, (8, 20))
    F, cmd = true(Z)
    assert np.array_equal(F, np.array(f(Z)[:8])) and np.array_equal(cmd, f(Z)[8])
    Fc, cc = cubic(Z)
    # near 0 the cubic is the field to its 4th order: |f - T3| / |z|^4 stays bounded
    err = np.max(np.abs(np.vstack([F - Fc, cmd - cc])), axis=0) / np.max(np.abs(Z), axis=0) ** 4
    assert err.max() < 1e3
    assert sc._jacobian(true, 8) == pytest.approx(tay[1][:8, :8], abs=1e-6)


def test_the_box_ceiling_is_the_box_on_a_linear_field_and_the_invariant_line_on_the_cubic():
    """On z' = A z (A + A' = -2I) |z| never grows: every point of the unit
    disc stays in the box, so the bound is the grid's last roll inside it; on
    the cubic (box 2) every point with z1 > 1 runs off to the box, so the bound
    is the last roll below 1. Points outside the box at t = 0 never survive."""
    rolls = np.linspace(0.0, 1.5, 16)
    lin = sc.box_ceiling(_linear, 2, (0, 1), rolls, [0.0], horizon=3.0, dt=0.01)
    assert lin["largest_roll"] == pytest.approx(1.0)
    assert lin["surviving_rates"] == [1] * 11 + [0] * 5
    cub = sc.box_ceiling(_cubic, 2, (0, 1), rolls, [-0.5, 0.0, 0.5], box=np.array([2.0, 2.0]), horizon=6.0)
    assert cub["largest_roll"] == pytest.approx(1.0)  # z1 = 1 itself is an equilibrium: it stays
    assert cub["surviving_rates"] == [3] * 11 + [0] * 5
    assert set(np.array(cub["why"])[11:].ravel()) == {"box"}

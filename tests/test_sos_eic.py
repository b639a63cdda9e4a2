"""The EIC loop as a Taylor model (analysis/sos.py, _jets.py): nested jets
against series by hand, the BEM root continued on state jets and enclosed
by interval Newton, the loop's linear part against finite differences of
EicLaw's own float loop, and the remainder bound against the float loop."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bikebot_drake._jets import Jet, coefficient, taylor_root
from bikebot_drake.analysis import sos
from bikebot_drake.analysis.roa import RoaConfig
from bikebot_drake.params import BikebotParams


def _t(*c):
    """A jet in the state direction t (nesting level 1)."""
    return sos.BranchJet(tuple(float(x) for x in c) + (0.0,) * (4 - len(c)))


def test_nested_jets_are_the_bivariate_series_by_hand():
    """y = a + b tau + c t as a jet in tau of jets in t: the tau^j t^k
    coefficients of sin(y) are those of the bivariate series by hand
    (d^(j+k) sin / j! k! times b^j c^k), and an operation with a jet in t on
    either side treats it as a constant coefficient of the jet in tau."""
    a, b, c = 0.3, 0.7, -1.1
    y = Jet((_t(a, c), _t(b)))
    Y = Jet((y.c[0], y.c[1], _t(0.0)))
    s = np.sin(Y)
    d = [math.sin(a), math.cos(a), -math.sin(a), -math.cos(a), math.sin(a)]  # sin's derivatives at a
    for j in range(3):
        for k in range(4 - j):
            want = d[j + k] * b**j * c**k / (math.factorial(j) * math.factorial(k))
            assert coefficient(coefficient(s, j), k, 1) == pytest.approx(want, abs=1e-14)
    w = _t(2.0, 1.0)  # 2 + t
    for out in (w * Y / w, Y * w / w, (w + Y) - w, -(w - Y) + w):
        for j in range(3):
            np.testing.assert_allclose(coefficient(out, j).c, coefficient(Y, j).c, atol=1e-15)
    # arctan2 of a jet in tau against a jet in t: d/dtau atan2(y, w) = w y_tau / (w^2 + y^2)
    at = np.arctan2(Y, w)
    want = (2.0 * b) / (4.0 + a * a)
    assert coefficient(coefficient(at, 1), 0, 1) == pytest.approx(want, rel=1e-14)


def test_taylor_root_continues_a_root_along_jets_in_t():
    """x^2 = 4 + t: the root's jet in t is sqrt(4 + t) = 2 + t/4 - t^2/64 + t^3/512."""
    (x,) = taylor_root(lambda x, th: (x[0] * x[0] - th[0],), (2.0,), (_t(4.0, 1.0),), 3)
    np.testing.assert_allclose(x, [2.0, 1 / 4, -1 / 64, 1 / 512], rtol=1e-14)


def test_interval_bem_root_encloses_every_float_root_and_is_tight():
    """For (v, psi', u_psi) in intervals around a straight run at 2 m/s,
    the interval Newton enclosure holds solve_bem's root at 500 random
    points of the intervals, and is no wider than 3 times their spread."""
    from bikebot_drake.controllers.eic_laws import solve_bem

    p = BikebotParams()
    Iv = sos.Interval
    theta = [Iv(1.9, 2.1), Iv(-0.02, 0.03), Iv(-0.2, 0.1), Iv(0.0)]
    X = sos.interval_bem_root(p, *theta)
    rng = np.random.default_rng(10)
    pts = [rng.uniform(t.lo, t.hi, 500) for t in theta[:3]] + [np.zeros(500)]
    roots = solve_bem(p, *pts)
    assert X.lo <= roots.min() and roots.max() <= X.hi
    assert X.hi - X.lo <= 3 * (roots.max() - roots.min())


def _eic():
    field, scale = sos.eic_line_field(RoaConfig(speed=2.0))
    exps, coef, resid = sos.taylor_polynomials(field, 8, 3)
    return field, exps, coef, resid


def test_eic_taylor_model_is_the_law_and_its_remainder_holds():
    """The EIC loop on jets: the field on floats equals the EicLaw loop of
    the fitted model's sampler (EicLaw's own float path, solve_bem's Newton
    and the diagram's law); the jets' linear part equals central differences
    of that loop; and on a box of 0.05 (scaled) the interval remainder
    bounds |f - T| of the float loop at 500 random points, for the eight
    rates and the steering-rate command (by far: the largest sampled error
    of the steering row is 5e-4 of its bound, the dependency problem of
    interval evaluation over an 8-D box)."""
    field, exps, coef, resid = _eic()
    fun, n, _, _ = sos._eic_model(RoaConfig(speed=2.0))
    Z = np.random.default_rng(11).uniform(-0.3, 0.3, (8, 50))
    np.testing.assert_allclose(np.array(field(list(Z))), fun(Z), rtol=1e-12, atol=1e-12)
    assert resid < 1e-10
    d = 1e-5
    E = np.eye(8) * d
    J = (fun(E) - fun(-E)) / (2 * d)
    np.testing.assert_allclose(coef[:, :8], J, rtol=1e-5, atol=1e-5 * np.abs(J).max())
    h = np.full(8, 0.05)
    M = sos.taylor_remainder_bound(field, 8, h, 3)
    Z = np.random.default_rng(12).uniform(-1, 1, (8, 500)) * h[:, None]
    err = np.abs(fun(Z) - sos.evaluate_polynomials(exps, coef, Z))
    assert np.all(err <= M[:, None] * np.abs(Z / h[:, None]).max(axis=0) ** 4 + 1e-12)
    # on half the box the bound is at most 1/16 of it: the 4th coefficient is homogeneous of
    # degree 4 in the direction, and interval evaluation is monotone in the base box
    M_half = sos.taylor_remainder_bound(field, 8, h / 2, 3)
    assert np.all(M_half <= M / 16 * (1 + 1e-9) + 1e-300)


def test_split_remainder_settles_a_guard_that_interval_overestimation_leaves_open():
    """where((x - y)^2 written out > -0.1, ...) is always the first branch,
    but its interval value over the whole box straddles -0.1: one piece is
    refused, split pieces decide it, and the bound then holds at samples."""
    from bikebot_drake._math import where

    def field(z):
        x, y = z
        q = x * x - 2 * x * y + y * y
        return [y, where(q > -0.1, -np.sin(x) - y, 0 * x) + 0 * q]

    h = [0.5, 0.5]
    with pytest.raises(sos.UndecidedGuardError):
        sos.taylor_remainder_bound(field, 2, h)
    stats = {}
    M = sos.taylor_remainder_bound(field, 2, h, max_boxes=256, stats=stats)
    assert 1 < stats["boxes"] <= 256
    exps, coef, _ = sos.taylor_polynomials(field, 2, 3)
    Z = np.random.default_rng(13).uniform(-1, 1, (2, 2000)) * 0.5
    err = np.abs(np.array(field(list(Z))) - sos.evaluate_polynomials(exps, coef, Z))
    assert np.all(err <= M[:, None] * np.abs(Z / 0.5).max(axis=0) ** 4 + 1e-12)  # T rounded to 1e-16
    assert M[1] >= math.sin(0.5) * 0.5**4 / 24  # the sine's own Lagrange bound on the box


@pytest.mark.parametrize("h", [0.3, 1.0])
def test_higher_order_remainder_of_sine_is_the_next_lagrange_term(h):
    """For sin after x - x^3/6, through the degree-4 Taylor polynomial (whose
    x^4 term is 0) and the order-5 interval remainder: cos(xi) x^5 / 120 at
    most h^5 / 120 on |x| <= h, which the bound finds exactly; below the
    order-4 bound sin(h) h^4 / 24 when h / 5 < sin h."""
    field = lambda z: [np.sin(z[0])]  # noqa: E731
    higher = sos.taylor_polynomials(field, 1, 4)[:2]
    (M,) = sos.higher_order_remainder_bound(field, 1, [h], 3, higher)
    assert M == pytest.approx(h**5 / 120, rel=1e-9)
    assert M < math.sin(h) * h**4 / 24


def test_higher_order_remainder_bound_holds_on_a_mixed_field():
    """Through degree 5, the bound of |f - T3| still holds at 4000 random
    points of the box for a field of sin, cos, tan, atan and a division."""

    def field(z):
        x, y, w = z
        return [
            y * np.cos(x) + np.arctan(x * w),
            -np.sin(x) - y + x * y * w,
            np.tan(w) * (1 + y) / (2 + x) - w,
        ]

    h = np.array([0.4, 0.5, 0.3])
    exps, coef, _ = sos.taylor_polynomials(field, 3, 3)
    M = sos.higher_order_remainder_bound(field, 3, h, 3, sos.taylor_polynomials(field, 3, 5)[:2])
    Z = np.random.default_rng(14).uniform(-1, 1, (3, 4000)) * h[:, None]
    err = np.abs(np.array(field(list(Z))) - sos.evaluate_polynomials(exps, coef, Z))
    assert np.all(err <= M[:, None] * np.abs(Z / h[:, None]).max(axis=0) ** 4 + 1e-12)

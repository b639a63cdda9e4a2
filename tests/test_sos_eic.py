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
    # the steering direction split at 0, each half with its own base box hull(0, W): inside the
    # unsplit bound (interval evaluation is monotone in the boxes), and a bound still
    M_split = sos.taylor_remainder_bound(field, 8, h, 3, direction_split=((5,), 1))
    assert np.all(M_split <= M * (1 + 1e-12)) and M_split[5] < M[5]
    assert np.all(err <= M_split[:, None] * np.abs(Z / h[:, None]).max(axis=0) ** 4 + 1e-12)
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


def _mixed_field(z):
    """A field of sin, cos, tan, atan and a division on 3 states."""
    x, y, w = z
    return [
        y * np.cos(x) + np.arctan(x * w),
        -np.sin(x) - y + x * y * w,
        np.tan(w) * (1 + y) / (2 + x) - w,
    ]


def test_higher_order_remainder_bound_holds_on_a_mixed_field():
    """Through degree 5, the bound of |f - T3| still holds at 4000 random
    points of the box for a field of sin, cos, tan, atan and a division."""

    h = np.array([0.4, 0.5, 0.3])
    exps, coef, _ = sos.taylor_polynomials(_mixed_field, 3, 3)
    M = sos.higher_order_remainder_bound(
        _mixed_field, 3, h, 3, sos.taylor_polynomials(_mixed_field, 3, 5)[:2]
    )
    Z = np.random.default_rng(14).uniform(-1, 1, (3, 4000)) * h[:, None]
    err = np.abs(np.array(_mixed_field(list(Z))) - sos.evaluate_polynomials(exps, coef, Z))
    assert np.all(err <= M[:, None] * np.abs(Z / h[:, None]).max(axis=0) ** 4 + 1e-12)


def test_remainder_weights_are_the_am_gm_split_by_hand_and_never_above_the_max_norm_bound():
    """f = (x^2 y^2, x^5): through degree 5 the terms above the cubic are
    the field itself, so the interval part is 0 and the weights are those of
    |x^2 y^2| <= (x^4 h_y^2/h_x^2 + y^4 h_x^2/h_y^2) / 2 and |x^5| <= h x^4
    (AM-GM by hand, in w = z / h); each weight is at most the max-norm
    bound of :func:`higher_order_remainder_bound`, and the bound holds at
    sampled points of the box."""
    field = lambda z: [z[0] ** 2 * z[1] ** 2, z[0] ** 5]  # noqa: E731
    h = np.array([0.4, 0.7])
    higher = sos.taylor_polynomials(field, 2, 5)[:2]
    C = sos.remainder_weights(field, 2, h, 3, higher)
    hx, hy = h
    want = np.array([[hx**2 * hy**2 / 2, hx**2 * hy**2 / 2], [hx**5, 0.0]])
    np.testing.assert_allclose(C, want, rtol=1e-9, atol=1e-14)  # the Taylor solve rounds to 1e-16
    M = sos.higher_order_remainder_bound(field, 2, h, 3, higher)
    assert np.all(C <= M[:, None] * (1 + 1e-12))
    W = np.random.default_rng(15).uniform(-1, 1, (2, 2000))
    Z = W * h[:, None]
    err = np.abs(np.array(field(list(Z))))  # T3 = 0
    assert np.all(err <= C @ W**4 + 1e-15)


def test_remainder_weights_hold_on_a_mixed_field():
    """The per-coordinate bound sum_j C_ij (z_j/h_j)^4 holds at 4000 random
    points of the box for a field of sin, cos, tan, atan and a division,
    with an interval part (M_D > 0) charged to every coordinate."""

    h = np.array([0.4, 0.5, 0.3])
    exps, coef, _ = sos.taylor_polynomials(_mixed_field, 3, 3)
    higher = sos.taylor_polynomials(_mixed_field, 3, 5)[:2]
    C = sos.remainder_weights(_mixed_field, 3, h, 3, higher)
    M = sos.higher_order_remainder_bound(_mixed_field, 3, h, 3, higher)
    assert np.all(C <= M[:, None] * (1 + 1e-12)) and np.all(C.min(axis=1) > 0)
    Z = np.random.default_rng(16).uniform(-1, 1, (3, 4000)) * h[:, None]
    err = np.abs(np.array(_mixed_field(list(Z))) - sos.evaluate_polynomials(exps, coef, Z))
    assert np.all(err <= C @ (Z / h[:, None]) ** 4 + 1e-12)
    # every direction split (2 x 4 pieces): inside the unsplit weights, and still a bound
    Cs = sos.remainder_weights(_mixed_field, 3, h, 3, higher, direction_split=((0, 2), 2))
    assert np.all(Cs <= C * (1 + 1e-12))
    assert np.all(err <= Cs @ (Z / h[:, None]) ** 4 + 1e-12)


def _tri(z):
    """A damped pendulum driven by a third, decaying state."""
    x, y, w = z
    return [y, -np.sin(x) - y + 0.5 * w * x, -2.0 * w + x * y]


def test_per_coordinate_remainder_never_certifies_less_and_the_set_holds():
    """On _tri, with the remainder through degree 5: the per-coordinate term
    (weights) certifies at least the level of the max-norm term (its
    coefficients are no larger, so its SOS program is no harder), and
    dV/dt of the true field is negative at 2000 states of that set."""
    A = sos.taylor_polynomials(_tri, 3, 1)[1]
    P = sos.quadratic_lyapunov(A)
    taylor = sos.taylor_polynomials(_tri, 3, 3)
    higher = sos.taylor_polynomials(_tri, 3, 5)[:2]
    kw = dict(level_max=100.0, form="quartic", extra_orders=2, taylor=taylor, higher=higher)
    plain = sos.rigorous_level(_tri, 3, P, **kw)
    split = sos.rigorous_level(_tri, 3, P, weights=True, **kw)
    assert split["level"] >= plain["level"] > 0 and split["eps"] > 0
    Z = sos._sample_ellipsoid(P, split["level"], 2000, np.random.default_rng(17))
    F = np.array(_tri(list(Z)))
    assert np.all(2 * np.einsum("im,ij,jm->m", Z, P, F) < 0)


def test_rigorous_V_step_never_loses_the_certified_level():
    """The alternation with the remainder in both steps, on _tri in the
    (x, y) slice: every step that is kept is re-certified (its level >= 1
    for V normalised at the previous set), the slice never shrinks, the
    returned P passes an independent margin check on its own box, and
    dV/dt of the true field is negative at 2000 states inside it. A
    margin check on a box that does not contain the set is refused."""
    A = sos.taylor_polynomials(_tri, 3, 1)[1]
    P = sos.quadratic_lyapunov(A)
    taylor = sos.taylor_polynomials(_tri, 3, 3)
    higher = sos.taylor_polynomials(_tri, 3, 5)[:2]
    s0 = sos.rigorous_level(_tri, 3, P, level_max=100.0, form="quartic", extra_orders=2, weights=True,
                            taylor=taylor, higher=higher)["level"]  # fmt: skip
    out = sos.rigorous_optimise_V(_tri, 3, P, (0, 1), level=s0, higher=higher, taylor=taylor, iterations=2,
                                  inflate=1.2)  # fmt: skip
    w0 = min(sos.slice_halfwidths(P, s0, (0, 1)))
    widths = [w0] + [min(h["halfwidths"]) for h in out["history"][1:] if h["certified"]]
    assert all(b >= a * (1 - 1e-9) for a, b in zip(widths, widths[1:], strict=False))
    Pb = np.array(out["P"])
    assert min(sos.slice_halfwidths(Pb, 1.0, (0, 1))) >= w0 * (1 - 1e-9)
    h = np.sqrt(np.diag(np.linalg.inv(Pb)))
    C = sos.remainder_weights(_tri, 3, h, 3, higher)
    prog = sos.MathematicalProgram()
    z = list(prog.NewIndeterminates(3, "z"))
    f = [sos.to_polynomial(taylor[0], taylor[1][i], z) for i in range(3)]
    eps, _, _ = sos.rigorous_margin_step(f, z, Pb, 1.0, C, form="quartic")
    assert eps > 0
    Z = sos._sample_ellipsoid(Pb, 1.0, 2000, np.random.default_rng(18))
    F = np.array(_tri(list(Z)))
    assert np.all(2 * np.einsum("im,ij,jm->m", Z, Pb, F) < 0)
    with pytest.raises(ValueError, match="do not contain"):
        sos.rigorous_margin_step(f, z, Pb, 1.0, C, form="quartic", halfwidths=0.5 * h)

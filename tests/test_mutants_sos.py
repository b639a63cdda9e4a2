"""Small, fast cases for analysis/sos.py where the other fast tests leave
mutants alive (docs/testing.md, Scores): the interval arithmetic against
exact endpoints (tight, not only enclosing), the comparisons against the
corner rule written out here, poison and jets, dual numbers against
derivatives by hand, polynomial evaluation against numpy, the remainder
bound failing where a term is dropped, and tiny SDPs whose answers are
known in closed form (a linear 2-state loop)."""

from __future__ import annotations

import itertools
import math
import warnings
from fractions import Fraction

import numpy as np
import pytest
from pydrake.solvers import MathematicalProgram
from pydrake.symbolic import Polynomial, Variables

from bikebot_drake._jets import Jet, coefficient
from bikebot_drake._math import where
from bikebot_drake.analysis import sos
from bikebot_drake.params import BikebotParams

Iv = sos.Interval
ULP = 4 * np.finfo(float).eps  # a few ulps of slack, relative


def _tight(out, lo, hi, rel=ULP, floor=1e-300):
    """out encloses [lo, hi] and is wider by at most ``rel`` of its largest end
    (a few ulps for + - * /, the libm slack for the functions)."""
    assert isinstance(out, Iv), out
    assert out.lo <= lo and hi <= out.hi, (out, lo, hi)
    s = rel * max(abs(lo), abs(hi)) + floor
    assert out.lo >= lo - s and out.hi <= hi + s, (out, lo, hi)


# ---------------------------------------------------------------------------
# Interval
# ---------------------------------------------------------------------------


def test_interval_construction_points_and_refusal():
    p = Iv(3)
    assert (p.lo, p.hi) == (3.0, 3.0) and isinstance(p.lo, float)
    q = Iv(1.0, 1.0)  # a point interval given both ends
    assert (q.lo, q.hi) == (1.0, 1.0)
    with pytest.raises(ValueError, match=r"lo <= hi, got \[2, 1\]"):
        Iv(2, 1)
    with pytest.raises(ValueError):
        Iv(float("nan"), 1.0)
    r = eval(repr(Iv(-0.5, 2.25)), {"Interval": Iv})
    assert (r.lo, r.hi) == (-0.5, 2.25)
    assert Iv(-3.0, 2.0).mag == 3.0 and Iv(-1.0, 2.0).mag == 2.0 and Iv(-4.0, -2.0).mag == 4.0
    X = Iv(1.0, 2.0)
    assert +X is X
    n = -X
    assert (n.lo, n.hi) == (-2.0, -1.0)


def _exact(op, a, b):
    """The exact range of op over [a0, a1] x [b0, b1] (rational corners: +, -, * and / are monotone
    in each argument on boxes where the divisor keeps its sign)."""
    vals = [op(Fraction(x), Fraction(y)) for x in a for y in b]
    return float(min(vals)), float(max(vals))


@pytest.mark.parametrize("a", [(1.0, 2.0), (-3.0, 0.5), (-2.5, -0.25), (0.1, 0.3)])
@pytest.mark.parametrize("b", [(3.0, 5.0), (-1.5, -0.5), (0.2, 0.7)])
def test_interval_arithmetic_is_the_exact_range_widened_by_ulps(a, b):
    X, Y = Iv(*a), Iv(*b)
    ops = {
        "add": (lambda x, y: x + y),
        "sub": (lambda x, y: x - y),
        "mul": (lambda x, y: x * y),
        "div": (lambda x, y: x / y),
    }
    for name, op in ops.items():
        _tight(op(X, Y), *_exact(op, a, b))
        # a float on either side is a point interval (the reflected operators)
        for s in (0.75, 2, np.float64(-1.25), np.int64(3)):
            _tight(op(X, s), *_exact(op, a, (float(s), float(s))))
            if name != "div" or a[0] * a[1] > 0:
                _tight(op(s, X), *_exact(op, (float(s), float(s)), a))
    # the ends are rounded outward: 0.1 + 0.2 is not a float, so the result is strictly wider
    s = Iv(0.1) + Iv(0.2)
    assert s.lo < 0.1 + 0.2 < s.hi or s.lo < s.hi
    assert s.lo < s.hi


def test_division_by_an_interval_holding_zero_is_poison():
    for den in (Iv(0.0, 1.0), Iv(-1.0, 0.0), Iv(-1.0, 1.0), Iv(0.0)):
        assert Iv(1.0, 2.0) / den is sos._POISON
        assert 1.0 / den is sos._POISON
    assert 1.0 / Iv(2.0, 4.0) != sos._POISON


@pytest.mark.parametrize(
    "a, k, want",
    [
        ((-2.0, 1.0), 2, (0.0, 4.0)),
        ((-1.0, 3.0), 2, (0.0, 9.0)),
        ((-2.0, -1.0), 2, (1.0, 4.0)),
        ((1.0, 2.0), 3, (1.0, 8.0)),
        ((-2.0, -1.0), 3, (-8.0, -1.0)),
        ((-2.0, 1.5), 3, (-8.0, 3.375)),
        ((0.0, 2.0), 2, (0.0, 4.0)),
        ((-3.0, 2.0), 4, (0.0, 81.0)),
        ((2.0, 3.0), 0, (1.0, 1.0)),
        ((-3.0, 2.0), 1, (-3.0, 2.0)),
    ],
)
def test_interval_powers_are_the_exact_range(a, k, want):
    _tight(Iv(*a) ** k, *want)
    _tight(Iv(*a) ** np.int64(k), *want)


def test_the_zeroth_power_of_an_interval_across_zero_encloses_one():
    """x^0 = 1, but an interval across 0 takes the even-power branch, [0, 1]:
    an enclosure, not the tight [1, 1] (noted in docs/testing.md)."""
    out = Iv(-3.0, 2.0) ** 0
    assert out.lo <= 1.0 <= out.hi <= 1.0 + ULP


@pytest.mark.parametrize("k", [-1, 1.5, 2.0])
def test_interval_refuses_non_integer_or_negative_powers(k):
    with pytest.raises(TypeError, match=rf"Interval \*\* {k!r}"):
        _ = Iv(1.0, 2.0) ** k


def _true_range(fn, lo, hi):
    """The range of fn over [lo, hi] from a dense grid plus the extrema of sin and cos
    (the points pi/2 + k pi, k pi) that fall inside."""
    x = np.linspace(lo, hi, 4001)
    ext = [k * math.pi / 2 for k in range(-20, 21) if lo <= k * math.pi / 2 <= hi]
    v = np.concatenate([fn(x), fn(np.array(ext, float))])
    return v.min(), v.max()


def test_sin_and_cos_of_intervals_are_their_ranges():
    """Over random intervals of widths up to 7 (some across one or two
    extrema): the enclosure holds the range and is no wider than the libm
    slack; an extremum inside gives exactly +-1, never beyond."""
    rng = np.random.default_rng(20)
    for _ in range(200):
        lo = rng.uniform(-10, 10)
        hi = lo + rng.uniform(0, 7)
        for out, fn in ((Iv(lo, hi).sin(), np.sin), (Iv(lo, hi).cos(), np.cos)):
            tmin, tmax = _true_range(fn, lo, hi)
            assert out.lo <= tmin and tmax <= out.hi
            assert out.lo >= tmin - 1e-8 and out.hi <= tmax + 1e-8
            assert -1.0 <= out.lo and out.hi <= 1.0
    assert Iv(1.0, 2.0).sin().hi == 1.0 and Iv(3.0, 3.5).cos().lo == -1.0
    assert Iv(4.0, 5.0).sin().lo == -1.0 and Iv(-0.5, 0.5).cos().hi == 1.0
    full = Iv(0.0, 2 * math.pi).sin()
    assert (full.lo, full.hi) == (-1.0, 1.0)
    z = Iv(0.0).sin()  # at the endpoints themselves: sin(0) is 0, to the last bit
    assert z.lo <= 0.0 <= z.hi and max(-z.lo, z.hi) < 1e-290
    s = Iv(0.1, 0.2).sin()  # widened by the libm slack, not more
    assert s.lo < math.sin(0.1) and s.hi > math.sin(0.2)
    assert s.lo > math.sin(0.1) * (1 - 2.0**-30) and s.hi < math.sin(0.2) * (1 + 2.0**-30)


def test_tan_arctan_arctan2_and_sqrt_of_intervals_are_their_ranges():
    _tight(Iv(0.1, 0.3).tan(), math.tan(0.1), math.tan(0.3), rel=1e-9)
    _tight(Iv(-0.4, 0.2).arctan(), math.atan(-0.4), math.atan(0.2), rel=1e-9)
    _tight(np.arctan(Iv(-2.0, 3.0)), math.atan(-2.0), math.atan(3.0), rel=1e-9)
    # arctan2(y, x) for x > 0: atan(y / x) over the box, its corners
    out = Iv(1.0, 2.0).arctan2(Iv(2.0, 4.0))
    _tight(out, math.atan2(1.0, 4.0), math.atan2(2.0, 2.0), rel=1e-9)
    _tight(Iv(-1.0, 1.0).arctan2(2.0), math.atan2(-1.0, 2.0), math.atan2(1.0, 2.0), rel=1e-9)
    _tight(Iv(0.2, 0.4).arctan2(Iv(0.5, 0.8)), math.atan2(0.2, 0.8), math.atan2(0.4, 0.5), rel=1e-9)
    for x in (Iv(0.0, 1.0), Iv(-1.0, 1.0), 0.0, -1.0):
        assert Iv(1.0, 2.0).arctan2(x) is sos._POISON
    _tight(Iv(0.0, 4.0).sqrt(), 0.0, 2.0, rel=1e-9)
    _tight(np.sqrt(Iv(2.25, 9.0)), 1.5, 3.0, rel=1e-9)
    assert Iv(-1e-12, 4.0).sqrt() is sos._POISON


def _corner_rule(a, b, op):
    """True if op holds for every pair of points, False if it fails for every
    pair, None if neither (op is monotone, so the four corners decide)."""
    held = [op(x, y) for x in (a.lo, a.hi) for y in (b.lo, b.hi)]
    return True if all(held) else (False if not any(held) else None)


def test_comparisons_decide_only_what_holds_on_the_whole_box():
    import operator

    ends = [0.0, 1.0, 2.0, 3.0]
    boxes = [Iv(lo, hi) for lo, hi in itertools.combinations_with_replacement(ends, 2)]
    ops = {"<": operator.lt, "<=": operator.le, ">": operator.gt, ">=": operator.ge}
    for a, b in itertools.product(boxes, boxes):
        for sym, op in ops.items():
            want = _corner_rule(a, b, op)
            if want is None:
                with pytest.raises(sos.UndecidedGuardError, match="undecided on the box"):
                    op(a, b)
            else:
                assert op(a, b) is want, (a, sym, b)
    # a float on the right is a point
    assert (Iv(0.0, 1.0) <= 1.0) is True and (Iv(0.0, 1.0) > 1.0) is False
    with pytest.raises(sos.UndecidedGuardError, match="<="):
        _ = Iv(0.0, 1.0) <= 0.5


def test_abs_of_intervals():
    cases = [((1.0, 2.0), (1.0, 2.0)), ((-2.0, -1.0), (1.0, 2.0)), ((-1.0, 2.0), (0.0, 2.0)),
             ((-3.0, 1.0), (0.0, 3.0)), ((0.0, 0.5), (0.0, 0.5)), ((-0.5, 0.0), (0.0, 0.5)),
             ((0.25, 0.5), (0.25, 0.5)), ((-0.5, -0.25), (0.25, 0.5)), ((-0.5, 0.25), (0.0, 0.5))]  # noqa: E501  # fmt: skip
    for a, want in cases:
        out = abs(Iv(*a))
        assert (out.lo, out.hi) == want, a
        out = np.abs(np.array([Iv(*a)], dtype=object))[0]  # numpy's ufunc calls .absolute
        assert (out.lo, out.hi) == want, a


def test_poison_absorbs_every_operation_and_an_interval_defers_to_it():
    P = sos._POISON
    X = Iv(1.0, 2.0)
    for out in (X + P, P + X, X - P, P - X, X * P, P * X, X / P, P / X, 1.0 - P, 2.0 * P, P**2,
                -P, +P, abs(P), np.sin(P), np.cos(P), np.tan(P), np.arctan(P), np.sqrt(P)):  # fmt: skip
        assert out is P
    assert repr(P) == "POISON" and P.traced is False
    for meth in ("__add__", "__sub__", "__rsub__", "__mul__", "__truediv__", "__rtruediv__"):
        assert getattr(X, meth)(P) is NotImplemented, meth
        assert getattr(X, meth)(Jet((1.0, 2.0))) is NotImplemented, meth
    # a jet with an interval coefficient: the jet does the arithmetic
    j = X + Jet((1.0, 2.0))
    assert isinstance(j, Jet)
    _tight(j.c[0], 2.0, 3.0)


# ---------------------------------------------------------------------------
# Guards, BranchJet, duals
# ---------------------------------------------------------------------------


def test_separated_of_intervals_floats_arrays_and_poison():
    sep = sos._separated
    assert sep(Iv(2.0, 3.0), 1.0) == 1 and sep(1.0, Iv(2.0, 3.0)) == -1
    assert sep(Iv(1.0, 3.0), 1.0) == 0 and sep(Iv(0.0, 1.0), 1.0) == 0  # touching: not strict
    assert sep(Iv(-1.0, -0.5), Iv(0.0, 1.0)) == -1
    assert sep(np.array([2.0, 3.0]), 1.0) == 1 and sep(np.array([-2.0, -3.0]), 0.0) == -1
    assert sep(np.array([0.0, 2.0]), 1.0) == 0 and sep(np.array([1.0, 2.0]), 1.0) == 0
    assert sep(2.0, 1.0) == 1 and sep(sos._POISON, 0.0) == 0 and sep(0.0, sos._POISON) == 0


def _bj(*c):
    return sos.BranchJet(tuple(c))


def test_branch_jet_guards_pick_a_branch_or_poison_it():
    a, b = _bj(1.0, 2.0, 3.0), _bj(-1.0, 0.5, 0.25, 0.125)
    assert where(_bj(1.0, 5.0) > 0.5, a, b) is a and where(_bj(1.0, 5.0) < 0.5, a, b) is b
    assert where(_bj(0.0, 5.0) >= 0.5, a, b) is b and where(_bj(0.0, 5.0) <= 0.5, a, b) is a
    g = _bj(Iv(0.0, 1.0), 1.0) > 0.5  # undecided on the box
    assert g.value is None and g.traced is True
    out = g.select(a, b)
    assert isinstance(out, sos.BranchJet) and len(out.c) == 4 and all(x is sos._POISON for x in out.c)
    assert g.select(1.0, 2.0) is sos._POISON
    assert sos._Guard(1, (1,)).value is True and sos._Guard(-1, (1,)).value is False
    assert sos._c0(a) == 1.0 and sos._c0(2.5) == 2.5


def test_branch_jet_abs_and_ufuncs():
    p = _bj(2.0, -1.0, 0.5)
    assert abs(p) is p and np.abs(p) is p
    m = abs(_bj(-2.0, -1.0, 0.5))
    np.testing.assert_array_equal(m.c, [2.0, 1.0, -0.5])
    u = abs(_bj(Iv(-1.0, 1.0), 1.0, 0.0))
    assert len(u.c) == 3 and all(x is sos._POISON for x in u.c)
    s = np.sin(_bj(0.0, 1.0, 0.0, 0.0))  # Jet's own ufuncs: sin t = t - t^3/6
    np.testing.assert_allclose([coefficient(s, k, 1) for k in range(4)], [0.0, 1.0, 0.0, -1 / 6], atol=1e-16)
    assert sos.BranchJet.level == 1 and sos.BranchJet.traced is True and issubclass(sos.BranchJet, Jet)


def test_a_branch_jet_class_built_afresh_compares_takes_abs_and_nests_as_the_modules(monkeypatch):
    """_branch_jet_class builds BranchJet at import; built again here, so that
    its own code is what the test runs: the comparisons give guards by the
    value at t = 0 (-1, 0, +1 as _separated says), abs picks the sign or
    poisons, other ufuncs are the Jet's, and it nests at level 1, traced."""
    B = sos._branch_jet_class()
    assert B is not sos.BranchJet and issubclass(B, Jet) and B.__slots__ == ()
    assert not hasattr(B((1.0,)), "__dict__")  # slots all the way: a jet per operation stays small
    monkeypatch.setattr(sos, "BranchJet", B)  # what _c0 and _Guard look for
    assert B.level == 1 and B.traced is True and "BranchJet" == B.__name__ and "t = 0" in B.__doc__
    x = B((1.0, 2.0, 0.0))
    assert (x > 0.5).value is True and (x >= 0.5).value is True and (x < 0.5).value is False
    assert (x <= 0.5).value is False and (x < 1.5).value is True and (x > 1.5).value is False
    assert (x <= 1.5).value is True and (x >= 1.5).value is False
    assert (x > 1.0).value is None and (x < 1.0).value is None  # not strictly on either side
    u = B((Iv(0.0, 2.0), 1.0))
    assert (u > 1.0).value is None and (u < 3.0).value is True
    assert abs(x) is x and np.absolute(x) is x
    m = np.absolute(B((-1.0, 2.0, -3.0)))
    assert type(m) is B and [float(c) for c in m.c] == [1.0, -2.0, 3.0]
    p = abs(B((Iv(-1.0, 1.0), 1.0)))
    assert len(p.c) == 2 and all(c is sos._POISON for c in p.c)
    e = np.sin(B((0.0, 1.0, 0.0)))
    np.testing.assert_allclose([float(coefficient(e, k, 1)) for k in range(3)], [0.0, 1.0, 0.0])
    # nested: a level-0 jet takes it as a constant coefficient
    inner = Jet((B((2.0, 1.0)), 1.0))
    out = inner * inner
    np.testing.assert_allclose([float(c) for c in coefficient(out, 0).c], [4.0, 4.0])


def test_dual_numbers_give_the_derivative_by_hand():
    """f(x) = (3 x^2 - x) / (x + 2) + 5 - x sin x cos x - (1 - x)^3 at x = 0.7,
    its derivative written out by hand."""
    D = sos._Dual
    x0 = 0.7
    x = D(x0, 1.0)
    f = (3 * x**2 - x) / (x + 2) + 5 - x * np.sin(x) * np.cos(x) - (1 - x) ** 3 + x / 4.0
    f0 = (3 * x0**2 - x0) / (x0 + 2) + 5 - x0 * math.sin(x0) * math.cos(x0) - (1 - x0) ** 3 + x0 / 4
    df = (
        ((6 * x0 - 1) * (x0 + 2) - (3 * x0**2 - x0)) / (x0 + 2) ** 2
        - (math.sin(x0) * math.cos(x0) + x0 * math.cos(2 * x0))
        + 3 * (1 - x0) ** 2
        + 0.25
    )
    assert f.a == pytest.approx(f0, rel=1e-14) and f.b == pytest.approx(df, rel=1e-13)
    y = D(2.0, 0.5) - D(0.5, 3.0)
    assert (y.a, y.b) == (1.5, -2.5)
    one = x**0
    assert one == 1.0
    with pytest.raises(TypeError, match="_Dual"):
        _ = x**-1
    with pytest.raises(TypeError, match="_Dual"):
        _ = x**0.5


def test_rate_field_with_a_scale_is_the_chain_rule_against_differences():
    """V(x) at x = s z with z' = F(z): dV/dt = grad V(s z) . (s F(z)); central
    differences of V along the flow agree."""
    s = np.array([2.0, 0.5])

    def F(z):
        x, y = z
        return [y - x * y, -np.sin(x) - 0.3 * y]

    def V(a, b):
        return a * a + a * b + np.cos(a) * b**2 / (2.0 + b)

    g = sos.rate_field(F, V, s)
    Z = np.random.default_rng(21).uniform(-1, 1, (2, 20))
    got = g(list(Z))[0]
    d = 1e-6
    Fz = np.array(F(list(Z)))
    Xp, Xm = s[:, None] * (Z + d * Fz), s[:, None] * (Z - d * Fz)
    want = (V(*Xp) - V(*Xm)) / (2 * d)
    np.testing.assert_allclose(got, want, rtol=1e-7, atol=1e-9)
    g1 = sos.rate_field(F, V)  # no scale: x = z
    want1 = (V(*(Z + d * Fz)) - V(*(Z - d * Fz))) / (2 * d)
    np.testing.assert_allclose(g1(list(Z))[0], want1, rtol=1e-7, atol=1e-9)


# ---------------------------------------------------------------------------
# Polynomials and Taylor models
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("n, d", [(1, 3), (2, 3), (3, 2), (3, 4)])
def test_exponents_are_every_monomial_of_degree_1_to_d_once_in_degree_order(n, d):
    exps = sos._exponents(n, d)
    want = {e for e in itertools.product(range(d + 1), repeat=n) if 1 <= sum(e) <= d}
    assert len(exps) == len(set(exps)) == len(want) == math.comb(n + d, d) - 1
    assert set(exps) == want
    assert [sum(e) for e in exps] == sorted(sum(e) for e in exps)
    assert sos._homogeneous_exponents(n, d) == [e for e in exps if sum(e) == d]


def test_evaluate_and_to_polynomial_agree_with_numpy():
    rng = np.random.default_rng(22)
    exps = sos._exponents(2, 3)
    coef = rng.standard_normal((2, len(exps)))
    coef[1, 3] = 1e-13  # below to_polynomial's cut: dropped
    Z = rng.uniform(-1, 1, (2, 30))
    x, y = Z
    want = np.array([sum(c * x ** e[0] * y ** e[1] for c, e in zip(row, exps, strict=True)) for row in coef])
    got = sos.evaluate_polynomials(exps, coef, Z)
    np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-14)
    prog = MathematicalProgram()
    z = list(prog.NewIndeterminates(2, "z"))
    for i in range(2):
        p = sos.to_polynomial(exps, coef[i], z)
        for k in range(5):
            env = {z[0]: Z[0, k], z[1]: Z[1, k]}
            assert p.Evaluate(env) == pytest.approx(want[i, k] - (i == 1) * 1e-13 * x[k] ** 3, abs=1e-12)
    mono = sos.to_polynomial(exps, coef[1], z).monomial_to_coefficient_map()
    assert len(mono) == len(exps) - 1


def test_fit_polynomials_recovers_a_cubic_exactly_and_keeps_its_sample_count():
    exps = sos._exponents(2, 3)
    true = np.random.default_rng(23).standard_normal((2, len(exps)))

    def fun(Z):
        return sos.evaluate_polynomials(exps, true, Z)

    e, c, r = sos.fit_polynomials(fun, 2, 3, seed=4)
    assert e == exps
    np.testing.assert_allclose(c, true, atol=1e-10)
    assert np.all(r < 1e-10)
    # a quartic term is not in the model: the residual sees it
    e, c, r = sos.fit_polynomials(lambda Z: Z[0] ** 4 + Z[1], 2, 3, samples=200)
    assert r[0] > 0.1
    calls = []
    sos.fit_polynomials(lambda Z: calls.append(Z) or Z[0], 2, 3)
    assert calls[0].shape == (2, 12 * len(exps))
    # the samples fill the box |z_i| <= 1 and no more
    assert (
        np.abs(calls[0]).max() <= 1
        and np.all(calls[0].min(axis=1) < -0.9)
        and np.all(calls[0].max(axis=1) > 0.9)
    )
    sos.fit_polynomials(lambda Z: calls.append(Z) or Z[0], 2, 3, samples=50)
    assert calls[-1].shape == (2, 50)


def test_fit_polynomials_defaults_are_a_reproducible_cubic():
    """Without degree and seed: the cubic model on the samples of seed 0,
    the same on every call; another seed fits a non-polynomial function on
    other samples."""

    def fun(Z):
        return np.array([np.sin(2 * Z[0]) * np.cos(Z[1]), np.exp(Z[0] * Z[1])])

    e, c, r = sos.fit_polynomials(fun, 2)
    assert e == sos._exponents(2, 3)
    e0, c0, r0 = sos.fit_polynomials(fun, 2, 3, seed=0)
    np.testing.assert_array_equal(c, c0)
    np.testing.assert_array_equal(sos.fit_polynomials(fun, 2)[1], c)
    assert np.abs(sos.fit_polynomials(fun, 2, seed=1)[1] - c).max() > 1e-6


def test_taylor_polynomials_do_not_depend_on_the_random_directions():
    def field(z):
        x, y = z
        return [np.sin(x + 2 * y) * np.cos(y), x * y / (1 + x) - y**3]

    e1, c1, r1 = sos.taylor_polynomials(field, 2, 3, seed=0)
    e2, c2, r2 = sos.taylor_polynomials(field, 2, 3, seed=11)
    np.testing.assert_allclose(c1, c2, atol=1e-12)
    assert r1 < 1e-10 and r2 < 1e-10
    e, c, _ = sos.taylor_polynomials(field, 2)  # the default degree is the cubic
    assert e == sos._exponents(2, 3)
    e, c, _ = sos.taylor_polynomials(field, 2, 2)
    assert e == sos._exponents(2, 2)
    np.testing.assert_allclose(c, c1[:, : len(e)], atol=1e-12)


def test_taylor_polynomials_refuse_a_guard_at_the_origin():
    def field(z):
        x, y = z
        return [y, where(x > 0.0, -x, -2 * x)]

    with pytest.raises(sos.UndecidedGuardError, match="component 1"):
        sos.taylor_polynomials(field, 2, 3)


def _quad_field(z):
    """Terms of degrees 1, 4, 5 and sin: the remainder after the cubic is known."""
    x, y = z
    return [y + x**4, -x - 0.5 * y + x * y**4 + np.sin(x) - x]


def test_remainder_bound_is_the_exact_coefficient_sum_for_polynomials():
    """On the box |z_j| <= h_j with w = z/h: |x^4| <= h_x^4 ||w||^4 and
    |x y^4| <= h_x h_y^4 ||w||^5 <= ... as the order-4 Lagrange coefficient
    over the box (Taylor of degree 3: the 4th coefficient of f along theta z
    at theta in [0, 1]); the bound holds at sampled points and fails for
    component 0 if the x^4 term is left out of the field the bound is
    computed on."""
    h = np.array([0.5, 0.8])
    exps, coef, _ = sos.taylor_polynomials(_quad_field, 2, 3)
    M = sos.taylor_remainder_bound(_quad_field, 2, h, 3)
    assert M[0] == pytest.approx(h[0] ** 4, rel=1e-12)  # x^4: exactly its own coefficient
    Z = np.random.default_rng(24).uniform(-1, 1, (2, 3000)) * h[:, None]
    err = np.abs(np.array(_quad_field(list(Z))) - sos.evaluate_polynomials(exps, coef, Z))
    bound = M[:, None] * np.abs(Z / h[:, None]).max(axis=0) ** 4
    assert np.all(err <= bound + 1e-15)
    dropped = sos.taylor_remainder_bound(lambda z: [z[1], _quad_field(z)[1]], 2, h, 3)
    assert np.any(err[0] > dropped[0] * np.abs(Z / h[:, None]).max(axis=0) ** 4 + 1e-15)


def test_direction_split_bounds_hold_count_their_pieces_and_never_exceed_the_whole():
    h = np.array([0.5, 0.8])
    M = sos.taylor_remainder_bound(_quad_field, 2, h, 3)
    for coords, N in [((0,), 1), ((1,), 2), ((0, 1), 1)]:
        st = {}
        Ms = sos.taylor_remainder_bound(_quad_field, 2, h, 3, direction_split=(coords, N), stats=st)
        assert st["boxes"] == (2 * N) ** len(coords)
        assert np.all(Ms <= M * (1 + 1e-12))
        assert Ms[0] == pytest.approx(h[0] ** 4, rel=1e-12)  # x^4's maximum is on the box's edge
    st = {}
    sos.taylor_remainder_bound(_quad_field, 2, h, 3, stats=st)
    assert st["boxes"] == 1


def test_split_on_a_guard_goes_along_the_heaviest_coordinate_and_counts_its_pieces():
    """A guard that interval arithmetic leaves open by the dependency problem
    (x - x over |x| <= 0.5 is [-1, 1], undecided against -0.6) is settled by
    cutting x once (x - x over each half is [-0.5, 0.5]): three pieces with
    x weighted; too few pieces refuse, naming how many were evaluated; with
    y weighted, y is cut instead, which never settles it."""

    def field(z):
        x, y = z
        return [y, where(x - x > -0.6, -x, -2 * x) - y]

    h = [0.5, 0.5]
    with pytest.raises(sos.UndecidedGuardError, match=r"\(1 pieces evaluated\)"):
        sos.taylor_remainder_bound(field, 2, h, max_boxes=2)
    st = {}
    M = sos.taylor_remainder_bound(field, 2, h, max_boxes=16, weights=[1.0, 1e-3], stats=st)
    assert np.all(M < 1e-300) and st["boxes"] == 3
    st = {}
    sos.taylor_remainder_bound(field, 2, h, max_boxes=3, stats=st)  # unweighted: the first coordinate
    assert st["boxes"] == 3
    with pytest.raises(sos.UndecidedGuardError):
        sos.taylor_remainder_bound(field, 2, h, max_boxes=16, weights=[1e-3, 1.0])
    # the direction of y cut at 0: each half (base box hull(0, W), x still whole) is split on x
    # as the unsplit box was, with the same weights and limit on the pieces and the box named
    st = {}
    M = sos.taylor_remainder_bound(
        field, 2, h, max_boxes=16, weights=[1.0, 1e-3], stats=st, direction_split=((1,), 1)
    )
    assert np.all(M < 1e-300) and st["boxes"] == 6
    with pytest.raises(sos.UndecidedGuardError, match=r"on the box \[0.5, 0.5\] \(1 pieces"):
        sos.taylor_remainder_bound(field, 2, h, max_boxes=2, direction_split=((1,), 1))
    with pytest.raises(sos.UndecidedGuardError):  # y weighted: y is cut, which never settles it
        sos.taylor_remainder_bound(field, 2, h, max_boxes=16, weights=[1e-3, 1.0], direction_split=((1,), 1))


# ---------------------------------------------------------------------------
# Ellipsoids and small SDPs with known answers
# ---------------------------------------------------------------------------


def _ellipse_edge(P, level, i, j, m=40001):
    th = np.linspace(0, 2 * np.pi, m)
    u = np.array([np.cos(th), np.sin(th)])
    S = P[np.ix_([i, j], [i, j])]
    return u * np.sqrt(level / np.einsum("im,ij,jm->m", u, S, u))


def test_box_level_and_slice_halfwidths_against_the_sampled_ellipse():
    P = np.array([[2.0, 0.6, 0.1], [0.6, 1.0, -0.2], [0.1, -0.2, 0.5]])
    L = sos._box_level(P)
    # the set touches the box: max |z_i| over {z'Pz <= L} is sqrt(L (P^-1)_ii) <= 1, one of them 1
    ext = np.sqrt(L * np.diag(np.linalg.inv(P)))
    assert ext.max() == pytest.approx(1.0, rel=1e-12) and np.all(ext <= 1 + 1e-12)
    edge = _ellipse_edge(P, 0.7, 0, 2)
    wi, wj = sos.slice_halfwidths(P, 0.7, (0, 2))
    assert wi == pytest.approx(np.abs(edge[0]).max(), rel=1e-6)
    assert wj == pytest.approx(np.abs(edge[1]).max(), rel=1e-6)
    assert wi != pytest.approx(wj, rel=1e-3)


def test_sampled_ellipsoid_is_uniform_in_volume():
    """A uniform sample of an n-ball has P(V <= level r^2) = r^n: checked at
    r = 1/2 on 6000 points (binomial standard error 0.006)."""
    P = np.array([[3.0, 1.0, 0.0], [1.0, 2.0, 0.5], [0.0, 0.5, 1.0]])
    Z = sos._sample_ellipsoid(P, 0.5, 6000, np.random.default_rng(25))
    v = np.einsum("im,ij,jm->m", Z, P, Z)
    assert np.mean(v <= 0.5 * 0.25) == pytest.approx(0.125, abs=0.03)
    assert np.mean(v <= 0.5 * 0.81) == pytest.approx(0.729, abs=0.03)
    # and in every direction alike: the mean is 0
    assert np.all(np.abs(Z.mean(axis=1)) < 0.05)


def test_quadratic_lyapunov_solves_the_lyapunov_equation():
    A = np.array([[0.0, 1.0, 0.0], [-2.0, -0.5, 0.3], [0.1, 0.0, -1.0]])
    P = sos.quadratic_lyapunov(A)
    np.testing.assert_allclose(A.T @ P + P @ A, -np.eye(3), atol=1e-12)
    assert np.all(np.linalg.eigvalsh(0.5 * (P + P.T)) > 0)


@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")  # numpy on Drake's objects
def test_marginal_lyapunov_of_a_center_is_the_identity_and_none_when_unstable():
    """A rotation z' = [[0, w], [-w, 0]] z keeps z'z: P = I is the least-trace
    P >= I with A'P + PA <= 0; a center coupled to a decaying mode needs more
    than I (and A'P + PA = 0 is not reachable: the sign of the condition
    matters); an unstable A has none."""
    P = sos.marginal_lyapunov(np.array([[0.0, 2.0], [-2.0, 0.0]]))
    np.testing.assert_allclose(P, np.eye(2), atol=1e-5)
    np.testing.assert_array_equal(P, P.T)
    # a center beside a decaying mode (3 states): P >= I and A'P + PA <= 0 hold
    A = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.5], [0.0, 0.0, -1.0]])
    P = sos.marginal_lyapunov(A)
    assert P.shape == (3, 3) and np.linalg.eigvalsh(P).min() >= 1 - 1e-6
    assert np.linalg.eigvalsh(A.T @ P + P @ A).max() <= 1e-6
    assert sos.marginal_lyapunov(np.array([[0.5, 0.0], [0.0, -1.0]])) is None


def _linear(A):
    prog = MathematicalProgram()
    z = list(prog.NewIndeterminates(len(A), "z"))
    zs = Variables(z)
    f = [Polynomial(sum(A[i, j] * z[j] for j in range(len(A))), zs) for i in range(len(A))]
    return f, z, zs


A2 = np.array([[0.0, 1.0], [-2.0, -1.5]])


def test_level_of_a_linear_loop_is_capped_at_the_box():
    """A Hurwitz linear loop with V of A'P + PA = -I: dV/dt = -z'z < 0
    everywhere, so the level is the box's, exactly; an unstable loop has none."""
    f, z, _ = _linear(A2)
    P = sos.quadratic_lyapunov(A2)
    rho, lam = sos.level_of_V(f, z, P)
    assert rho == pytest.approx(sos._box_level(P), rel=1e-5) and lam > 0
    rho_eps, _ = sos.level_of_V(f, z, P, eps=0.5)  # dV/dt + 0.5 z'z = -0.5 z'z < 0 still
    assert rho_eps == pytest.approx(sos._box_level(P), rel=1e-5)
    rho_bad, _ = sos.level_of_V(f, z, P, eps=1.5)  # dV/dt + 1.5 z'z > 0: refused
    assert rho_bad == pytest.approx(0.0, abs=1e-6)
    # an indefinite P: (z'z) (V - rho) is SOS for no rho >= 0, the program fails, (0, 0)
    assert sos.level_of_V(f, z, np.diag([1.0, -1.0])) == (0.0, 0.0)


def test_multiplier_step_margin_of_a_linear_loop_is_one():
    """-dV/dt - lambda (1 - V) - eps z'z SOS with -dV/dt = z'z: at z -> 0 the
    quadratic part is (1 - eps) z'z - lambda's quadratic part, so eps <= 1,
    and lambda = 0 reaches it."""
    f, z, _ = _linear(A2)
    eps, lam = sos.multiplier_step(f, z, sos.quadratic_lyapunov(A2))
    assert eps == pytest.approx(1.0, abs=1e-4) and lam is not None
    f_bad, z_bad, _ = _linear(-A2)  # unstable: dV/dt = +z'z
    eps_bad, _ = sos.multiplier_step(f_bad, z_bad, sos.quadratic_lyapunov(A2))
    assert eps_bad < 0


def test_bound_on_set_of_a_linear_function_is_the_support_function():
    """max of c'z over {z'Pz <= L} is sqrt(L c'P^-1 c) (Cauchy-Schwarz), which
    the S-procedure with one quadratic reaches."""
    f, z, zs = _linear(A2)
    P = np.array([[2.0, 0.5], [0.5, 1.0]])
    c = np.array([1.0, -2.0])
    gamma, sigma = sos.bound_on_set(Polynomial(c[0] * z[0] + c[1] * z[1], zs), z, P, 0.7)
    assert gamma == pytest.approx(math.sqrt(0.7 * c @ np.linalg.solve(P, c)), rel=1e-4)
    assert sigma is not None


def test_certify_region_bisects_to_the_known_levels():
    """x' = -x + x^3, V = x^2: rho -> 1 (known_case_rho); with the limit
    0.25 - x^2 >= 0 on the set, rho -> 0.25; an rho_max already feasible is
    returned as is; an unstable field gives None. known_case_rho bisects to
    its tolerance, 1e-5 of its rho_max 2, from below."""
    assert 1.0 - 2e-5 <= sos.known_case_rho() <= 1.0
    prog = MathematicalProgram()
    x = prog.NewIndeterminates(1, "x")[0]
    xs = Variables([x])
    f = [Polynomial(-x + x**3, xs)]
    V = Polynomial(x * x, xs)
    rho = sos.certify_region(f, [x], V, [Polynomial(0.25 - x * x, xs)], rho_max=2.0, tol=1e-3)
    assert rho == pytest.approx(0.25, rel=5e-3) and rho <= 0.25 * (1 + 1e-3)
    assert sos.certify_region(f, [x], V, rho_max=0.5) == 0.5
    # the default tolerance (1e-4, relative) and the margin eps: -dV/dt - eps x^2 = (2 - eps) x^2 - 2 x^4
    # is >= 0 on {x^2 <= rho} exactly for rho <= 1 - eps / 2
    rho = sos.certify_region(f, [x], V, [Polynomial(0.25 - x * x, xs)], rho_max=2.0)
    assert rho == pytest.approx(0.25, rel=1e-3)
    assert sos.certify_region(f, [x], V, rho_max=2.0, eps=0.5, tol=1e-3) == pytest.approx(0.75, rel=3e-3)
    # a limit of degree 6, 0.25^3 - x^6 >= 0 (again |x| <= 0.5): its multiplier needs degree 4 to meet x^6
    g6 = Polynomial(0.25**3 - x**6, xs)
    assert sos.certify_region(f, [x], V, [g6], rho_max=2.0, tol=1e-3) == pytest.approx(0.25, rel=5e-3)
    assert sos.certify_region([Polynomial(x, xs)], [x], V, rho_max=1.0) is None


def test_rigorous_margin_step_of_a_linear_loop_and_its_box_check():
    """With no remainder (M = 0) the margin is the multiplier step's, 1, and K
    is 0; the box of the set is sqrt(level diag(P^-1)); a box smaller than
    that is refused naming both."""
    f, z, _ = _linear(A2)
    P = sos.quadratic_lyapunov(A2)
    eps, K, h = sos.rigorous_margin_step(f, z, P, 0.3, np.zeros(2))
    assert eps == pytest.approx(1.0, abs=1e-4) and K == 0.0
    np.testing.assert_allclose(h, np.sqrt(0.3 * np.diag(np.linalg.inv(P))), rtol=1e-12)
    with pytest.raises(ValueError, match="do not contain the set's box"):
        sos.rigorous_margin_step(f, z, P, 0.3, np.zeros(2), halfwidths=0.5 * h)
    eps2, K2, h2 = sos.rigorous_margin_step(f, z, P, 0.3, np.array([0.1, 0.2]), halfwidths=2 * h)
    np.testing.assert_allclose(h2, 2 * h)
    assert K2 == pytest.approx(2 * math.sqrt(0.3) * (math.sqrt(P[0, 0]) * 0.1 + math.sqrt(P[1, 1]) * 0.2))
    assert eps2 < eps  # the remainder term costs margin


def _cubic_damped():
    """x' = -x^3 + y, y' = -x - y^3: V = x^2 + y^2 has dV/dt = -2 (x^4 + y^4),
    zero to second order at 0 (its linear part is a center)."""
    prog = MathematicalProgram()
    z = list(prog.NewIndeterminates(2, "z"))
    zs = Variables(z)
    x, y = z
    return [Polynomial(-(x**3) + y, zs), Polynomial(-x - y**3, zs)], z


def test_quartic_margin_of_a_center_with_cubic_damping_is_one():
    """power=4 asks -dV/dt - eps (z'z)^2 SOS: 2 (x^4 + y^4) - eps (x^2 + y^2)^2
    is a nonnegative form exactly for eps <= 1 (the Gram matrix in x^2, y^2
    is [[2 - eps, -eps], [-eps, 2 - eps]]); the quadratic margin (power 2)
    finds none, the decay being quartic; a remainder term lowers the margin."""
    f, z = _cubic_damped()
    P = np.eye(2)
    eps4, K4, _ = sos.rigorous_margin_step(f, z, P, 0.5, np.zeros(2), power=4)
    assert eps4 == pytest.approx(1.0, abs=1e-3) and K4 == 0.0
    eps2, _, _ = sos.rigorous_margin_step(f, z, P, 0.5, np.zeros(2))
    assert eps2 < 1e-3  # 0 up to the solver's tolerance
    eps4m, K, h = sos.rigorous_margin_step(f, z, P, 0.5, np.array([0.05, 0.05]), power=4)
    assert 0 < eps4m < eps4 - 0.01 and K > 0
    lam = sos.rigorous_margin_step(f, z, P, 0.5, np.zeros(2), power=4, return_multiplier=True)[3]
    assert lam is not None


def test_reshape_V_keeps_every_constraint_it_is_given():
    """The V step on the linear loop, checked with the closed forms: the set
    {z'Pz <= 1} inside the box (sqrt((P^-1)_ii) <= h_i), a limit |z_0| <= b with
    the multipliers sigma = b / 2 (for which the S-procedure is exactly
    sqrt((P^-1)_00) <= b), P_ii <= diag_max, and dV/dt <= -eps z'z (the
    eigenvalues of A'P + PA); each one binds when it is the tightest."""
    f, z, zs = _linear(A2)
    zero = Polynomial(0.0, zs)
    eps = 1e-3

    def check(P, box=(1.0, 1.0)):
        Pi = np.linalg.inv(P)
        assert np.all(np.sqrt(np.diag(Pi)) <= np.array(box) * (1 + 1e-5))
        assert np.linalg.eigvalsh(A2.T @ P + P @ A2).max() <= -eps * (1 - 1e-4)
        return Pi

    Pi = check(sos.reshape_V(f, z, zero, (0, 1), eps=eps))
    assert np.sqrt(np.diag(Pi)).max() == pytest.approx(1.0, rel=1e-4)  # the box binds
    Pi = check(sos.reshape_V(f, z, zero, (0, 1), eps=eps, box=[0.5, 2.0]), box=(0.5, 2.0))
    assert math.sqrt(Pi[0, 0]) == pytest.approx(0.5, rel=1e-4)
    c = Polynomial(z[0], zs)
    half = Polynomial(0.15, zs)
    Pi = check(sos.reshape_V(f, z, zero, (0, 1), eps=eps, limits=[(c, 0.3, (half, half))]))
    assert math.sqrt(Pi[0, 0]) == pytest.approx(0.3, rel=1e-3)
    P = sos.reshape_V(f, z, zero, (0, 1), eps=eps, diag_max=[5.0, 5.0])
    check(P)
    assert np.all(np.diag(P) <= 5.0 * (1 + 1e-6))
    # an impossible margin: no P
    assert sos.reshape_V(f, z, zero, (0, 1), eps=eps, diag_max=[1e-4, 1e-4]) is None
    # a robust term subtracted: the margin it takes must come from P
    P = sos.reshape_V(f, z, zero, (0, 1), eps=eps, robust=Polynomial(0.5 * z[0] ** 2 + 0.5 * z[1] ** 2, zs))
    assert np.linalg.eigvalsh(A2.T @ P + P @ A2).max() <= -(eps + 0.5) * (1 - 1e-4)


def test_alternation_with_a_limit_keeps_it_and_refuses_one_the_first_set_breaks():
    """optimise_quadratic_V on the linear loop with |z_0| <= b: every step
    kept has the limit's SOS bound <= b, and the set keeps it; a limit the
    first set already breaks ends the alternation with no P."""
    f, z, zs = _linear(A2)
    P0 = sos.quadratic_lyapunov(A2)
    c = Polynomial(z[0], zs)
    P, hist = sos.optimise_quadratic_V(f, z, P0, (0, 1), iterations=2, limits=[(c, 0.6)])
    assert P is not None and all(h["limit_bounds"][0] <= 0.6 + 1e-6 for h in hist if h["certified"])
    assert math.sqrt(np.linalg.inv(P)[0, 0]) <= 0.6 * (1 + 1e-4)
    logged = []
    P, hist = sos.optimise_quadratic_V(f, z, P0, (0, 1), limits=[(c, 0.01)], log=logged.append)
    assert P is None and hist == logged and hist[0]["certified"] is False
    assert hist[0]["limit_bounds"][0] > 0.01
    f_bad, z_bad, _ = _linear(-A2)
    P, hist = sos.optimise_quadratic_V(f_bad, z_bad, P0, (0, 1))
    assert P is None and not any(h["certified"] for h in hist)


def test_reshape_V_with_a_multiplier_keeps_the_sos_condition_it_was_given():
    """The V step with the multiplier lambda(z) of the multiplier step (not 0)
    on reversed Van der Pol: the P it returns satisfies -dV/dt - lambda (1 - V)
    - eps z'z >= 0, an SOS condition, at every one of 300 points of the plane,
    inside the set and outside it (where 1 - V < 0 makes the sign matter)."""
    prog = MathematicalProgram()
    z = list(prog.NewIndeterminates(2, "z"))
    zs = Variables(z)
    f = [Polynomial(-z[1], zs), Polynomial(z[0] + (9.0 * z[0] * z[0] - 1) * z[1], zs)]
    P0 = sos.quadratic_lyapunov(np.array([[0.0, -1.0], [1.0, -1.0]]))
    rho, _ = sos.level_of_V(f, z, P0)
    eps0, lam = sos.multiplier_step(f, z, P0 / (0.98 * rho))
    assert eps0 > 0 and lam.TotalDegree() == 2
    eps = 0.5 * eps0
    P = sos.reshape_V(f, z, lam, (0, 1), eps=eps)
    Z = np.random.default_rng(23).uniform(-2, 2, (2, 300))
    x, y = Z
    fx, fy = -y, x + (9.0 * x * x - 1) * y
    V = np.einsum("im,ij,jm->m", Z, P, Z)
    vdot = 2 * ((P[0, 0] * x + P[0, 1] * y) * fx + (P[1, 0] * x + P[1, 1] * y) * fy)
    lv = np.array([lam.Evaluate({z[0]: a, z[1]: b}) for a, b in Z.T])
    assert np.all(lv >= -1e-9)
    cond = -vdot - lv * (1 - V) - eps * (x * x + y * y)
    assert np.all(cond >= -1e-6 * (1 + np.abs(vdot) + np.abs(lv * V)))


def test_alternation_on_van_der_pol_stops_by_its_rule_and_keeps_the_widest_slice():
    """The reversed Van der Pol oscillator (scaled by 3), default rtol and
    margin: the history's steps are numbered from 0 with the same fields;
    every step but the last grew the slice's smaller extent by more than
    rtol = 2 %, and it stops at the step that grew less or after
    ``iterations`` V steps (here it grows, so at least one V step is made);
    the P returned is the widest step's, certified at 1."""
    prog = MathematicalProgram()
    z = list(prog.NewIndeterminates(2, "z"))
    zs = Variables(z)
    f = [Polynomial(-z[1], zs), Polynomial(z[0] + (9.0 * z[0] * z[0] - 1) * z[1], zs)]
    P0 = sos.quadratic_lyapunov(np.array([[0.0, -1.0], [1.0, -1.0]]))
    P, hist = sos.optimise_quadratic_V(f, z, P0, (0, 1), iterations=3)
    assert [h["step"] for h in hist] == list(range(len(hist))) and len(hist) >= 2
    assert all(set(h) == {"step", "eps", "halfwidths", "limit_bounds", "certified"} for h in hist)
    assert all(h["certified"] and h["eps"] > 0 for h in hist)
    m = [min(h["halfwidths"]) for h in hist]
    assert all(b > 1.02 * a for a, b in zip(m[:-2], m[1:-1], strict=True))
    assert len(hist) == 4 or m[-1] <= 1.02 * m[-2]
    assert min(sos.slice_halfwidths(P, 1.0, (0, 1))) == pytest.approx(max(m), rel=1e-9)
    assert sos.multiplier_step(f, z, P)[0] > 0


def test_rigorous_level_of_a_polynomial_field_is_its_taylor_level_and_a_known_level_is_kept():
    """A cubic field is its own Taylor polynomial (remainder 0 over any box):
    the level with the remainder equals the one without; a level_known is
    where the search starts, and never lost."""

    def field(z):
        x, y = z
        return [y, -x - y + x**3]

    P = sos.quadratic_lyapunov(np.array([[0.0, 1.0], [-1.0, -1.0]]))
    a = sos.rigorous_level(field, 2, P, level_max=10.0, tol=0.03)
    b = sos.rigorous_level(field, 2, P, level_max=10.0, tol=0.03, remainder=False)
    assert 0 < a["level"] < 10.0 and a["level"] == pytest.approx(b["level"], rel=1e-9)
    assert max(a["M"]) < 1e-12
    # x^3 = x at the saddles x = +-1: the set stays off them
    assert np.array([1.0, 0.0]) @ P @ np.array([1.0, 0.0]) > a["level"]
    k = sos.rigorous_level(field, 2, P, level_max=10.0, tol=0.03, level_known=0.5 * a["level"])
    assert k["level"] >= 0.5 * a["level"] and k["trials"][0]["level"] == 0.5 * a["level"]
    assert k["level"] == pytest.approx(a["level"], rel=0.03)


def test_higher_order_parts_are_the_coefficients_by_hand_rounded_outward_and_pass_their_options():
    """f = (x^2 y^2, x^5) through degree 5: the terms above the cubic are f
    itself, so the interval part is 0 and M is the max-norm sum by hand,
    (h_x^2 h_y^2, h_x^5); both M and the weights C are at or above their exact
    values (rounded outward, by 1e-12), never below; the options reach the
    interval bound (its stats, a direction split); halfwidths as a list of ints."""
    field = lambda z: [z[0] ** 2 * z[1] ** 2, z[0] ** 5]  # noqa: E731
    h = np.array([0.4, 0.7])
    higher = sos.taylor_polynomials(field, 2, 5)[:2]
    hx, hy = h
    exact_M = np.array([hx**2 * hy**2, hx**5])
    st = {}
    M = sos.higher_order_remainder_bound(field, 2, h, 3, higher, stats=st)
    assert st["boxes"] == 1
    np.testing.assert_allclose(M, exact_M, rtol=1e-9)
    assert np.all(M >= exact_M * (1 + 1e-13))
    exact_C = np.array([[hx**2 * hy**2 / 2, hx**2 * hy**2 / 2], [hx**5, 0.0]])
    st = {}
    C = sos.remainder_weights(field, 2, h, 3, higher, stats=st, direction_split=((0,), 1))
    assert st["boxes"] == 2
    assert np.all(C[exact_C > 0] >= exact_C[exact_C > 0] * (1 + 1e-13))
    np.testing.assert_allclose(C, exact_C, rtol=1e-9, atol=1e-14)
    # integer halfwidths: the box |x| <= 1, |y| <= 2 (no integer arithmetic in h^alpha)
    Mi = sos.higher_order_remainder_bound(field, 2, [1, 2], 3, higher)
    np.testing.assert_allclose(Mi, [4.0, 1.0], rtol=1e-9)
    Ci = sos.remainder_weights(field, 2, [1, 2], 3, higher)
    np.testing.assert_allclose(Ci, [[2.0, 2.0], [1.0, 0.0]], rtol=1e-9, atol=1e-12)  # the solve rounds


def test_an_undecided_strict_comparison_names_its_operator():
    with pytest.raises(sos.UndecidedGuardError, match=r"\) < Interval"):
        _ = Iv(0.0, 1.0) < 0.5
    with pytest.raises(sos.UndecidedGuardError, match=r"\) <= Interval"):
        _ = Iv(0.0, 1.0) >= 0.5


def test_direction_split_takes_the_largest_piece_over_the_whole_box_by_hand():
    """For x^4 +- x^5 the t^4 coefficient along xi + t z is z^4 (1 +- 5 xi):
    with the direction of x cut at 0, the piece W = [0, h] has base points in
    [0, h], the piece [-h, 0] in [-h, 0], so the bound is h^4 (1 + 5 h) from
    the piece on the side where 1 +- 5 xi grows, the other piece giving
    h^4 max(1, |1 - 5 h|); y's direction (not cut) spans all of [-h, h]."""
    h = 0.5

    def field(z):
        x, y = z
        return [x**4 + x**5, y**4 - y**5, x**4 - x**5]

    st = {}
    M = sos.taylor_remainder_bound(field, 2, [h, h], 3, direction_split=((0,), 1), stats=st)
    np.testing.assert_allclose(M, h**4 * (1 + 5 * h) * np.ones(3), rtol=1e-12)
    assert st["boxes"] == 2


# ---------------------------------------------------------------------------
# The rigorous margin and level in closed form (branch mutsos)
# ---------------------------------------------------------------------------


def test_rigorous_margin_of_a_linear_loop_is_the_closed_form_of_each_robust_term():
    """On the linear loop with -dV/dt = z'z the multiplier cannot help a
    quadratic target (its constant term must vanish), so the margin is
    closed-form: the quadratic form K z'H^-2 z leaves eps = 1 - K / min h_i^2;
    the form (V / level)^2 is met by lambda = K V / level^2, leaving eps = 1 -
    K lambda_max(P) / level. The quartic form vanishes to 4th order at 0, so
    it certifies more than the quadratic and less than no remainder; the
    per-coordinate K_j add up to the max-norm K and certify at least as much.
    A 2-D M with another form is its row sums."""
    f, z, _ = _linear(A2)
    P = sos.quadratic_lyapunov(A2)
    level = 0.3
    h = np.sqrt(level * np.diag(np.linalg.inv(P)))
    M = np.array([0.01, 0.02])
    C = np.array([[0.004, 0.006], [0.01, 0.01]])  # rows summing to M
    K = 2 * math.sqrt(level) * (math.sqrt(P[0, 0]) * 0.01 + math.sqrt(P[1, 1]) * 0.02)
    eps_q, K_q, _ = sos.rigorous_margin_step(f, z, P, level, M)
    assert K_q == pytest.approx(K, rel=1e-12)
    assert eps_q == pytest.approx(1 - K / h.min() ** 2, abs=1e-5)
    eps_v, _, _ = sos.rigorous_margin_step(f, z, P, level, M, form="V")
    assert eps_v == pytest.approx(1 - K * np.linalg.eigvalsh(P).max() / level, abs=1e-5)
    eps_4, K_4, _ = sos.rigorous_margin_step(f, z, P, level, M, form="quartic")
    assert K_4 == pytest.approx(K, rel=1e-12) and eps_q + 1e-3 < eps_4 < 1 - 1e-3
    eps_c, K_c, _ = sos.rigorous_margin_step(f, z, P, level, C, form="quartic")
    assert np.shape(K_c) == (2,) and float(np.sum(K_c)) == pytest.approx(K, rel=1e-12)
    np.testing.assert_allclose(K_c, 2 * math.sqrt(level) * np.sqrt(np.diag(P)) @ C, rtol=1e-12)
    assert eps_c >= eps_4 - 1e-6
    for form, eps in (("quadratic", eps_q), ("V", eps_v)):
        e, k, _ = sos.rigorous_margin_step(f, z, P, level, C, form=form)
        assert np.ndim(k) == 0 and k == pytest.approx(K, rel=1e-12) and e == pytest.approx(eps, abs=1e-6)


def test_rigorous_margin_holds_for_the_worst_remainder_at_sampled_points():
    """The claim itself: for every field A z + r with |r_i| <= M_i
    ||z/h||_inf^4 on the set, dV/dt <= -eps z'z. The worst r at a point
    pushes each component along sign(dV/dz_i); at 4000 points of the set
    the rate stays below -eps z'z, and a remainder large enough to break
    the linear decay at the set's edge gives no margin."""
    f, z, _ = _linear(A2)
    P = sos.quadratic_lyapunov(A2)
    level = 0.3
    M = np.array([0.05, 0.1])
    rng = np.random.default_rng(3)
    Z = sos._sample_ellipsoid(P, level, 4000, rng)
    for form in ("quadratic", "quartic", "V"):
        eps, _, h = sos.rigorous_margin_step(f, z, P, level, M, form=form)
        assert eps > 0
        grad = 2 * P @ Z
        w = np.abs(Z / h[:, None]).max(axis=0) ** 4
        worst = np.sum(grad * (A2 @ Z), axis=0) + np.sum(np.abs(grad) * M[:, None], axis=0) * w
        assert np.all(worst <= -eps * np.sum(Z * Z, axis=0) + 1e-9)
    eps_bad, _, _ = sos.rigorous_margin_step(f, z, P, level, np.array([5.0, 5.0]))
    assert eps_bad < 0
    # the per-coordinate quartic term, |r_i| <= sum_j C_ij (z_j / h_j)^4, near its limit (eps ~ 0.1)
    C = np.array([[0.08, 0.12], [0.16, 0.24]])
    eps, _, h = sos.rigorous_margin_step(f, z, P, level, C, form="quartic")
    assert 0 < eps < 0.3
    grad = 2 * P @ Z
    r = C @ (Z / h[:, None]) ** 4
    worst = np.sum(grad * (A2 @ Z), axis=0) + np.sum(np.abs(grad) * r, axis=0)
    assert np.all(worst <= -eps * np.sum(Z * Z, axis=0) + 1e-9)
    # the max-norm quartic term K sum_i (z_i / h_i)^4 near its limit, on a box with h_i < 1
    Zs = sos._sample_ellipsoid(P, 0.05, 4000, rng)
    M = np.array([0.03, 0.06])
    eps, _, h = sos.rigorous_margin_step(f, z, P, 0.05, M, form="quartic")
    assert 0 < eps < 0.3 and np.all(h < 0.5)
    grad = 2 * P @ Zs
    w = np.abs(Zs / h[:, None]).max(axis=0) ** 4
    worst = np.sum(grad * (A2 @ Zs), axis=0) + np.sum(np.abs(grad) * M[:, None], axis=0) * w
    assert np.all(worst <= -eps * np.sum(Zs * Zs, axis=0) + 1e-9)


class _FailedSolver:
    """A solver whose every solve fails (what a numerical failure returns)."""

    def Solve(self, prog):  # noqa: N802 (Drake's name)
        class Result:
            def is_success(self):
                return False

        return Result()


def test_rigorous_margin_of_a_failed_program_is_minus_infinity_without_a_multiplier():
    """The solver given is the one used; its failure gives eps = -inf and no
    multiplier, with K and h still those of the set."""
    f, z, _ = _linear(A2)
    P = sos.quadratic_lyapunov(A2)
    eps, K, h, lam = sos.rigorous_margin_step(
        f, z, P, 0.3, np.array([0.1, 0.0]), solver=_FailedSolver(), return_multiplier=True
    )
    assert eps == -math.inf and lam is None
    assert K == pytest.approx(2 * math.sqrt(0.3 * P[0, 0]) * 0.1)
    np.testing.assert_allclose(h, np.sqrt(0.3 * np.diag(np.linalg.inv(P))), rtol=1e-12)


def _quartic_perturbed(c=0.5):
    """x' = y, y' = -2 x - 1.5 y + c x^4: the Taylor cubic is the linear loop
    A2 and the remainder is c x^4 itself, whose 4th coefficient along xi + t z
    is c z_x^4 exactly, so M = (0, c h_x^4) on any box."""

    def field(z):
        x, y = z
        return [y, -2.0 * x - 1.5 * y + c * x**4]

    P = sos.quadratic_lyapunov(A2)
    Pi = np.linalg.inv(P)
    # eps(s) = 1 - K(s) / min h(s)^2 with h(s)^2 = s diag(P^-1), K(s) = 2 sqrt(s P_11) c h_x(s)^4:
    # eps(s) > 0 exactly below s_quad; for the form (V / level)^2, eps = 1 - K lambda_max(P) / s
    k = 2 * math.sqrt(P[1, 1]) * c * Pi[0, 0] ** 2
    s_quad = (Pi.diagonal().min() / k) ** (2 / 3)
    s_V = (1 / (k * np.linalg.eigvalsh(P).max())) ** (2 / 3)
    return field, P, Pi, s_quad, s_V


def test_rigorous_level_is_the_closed_form_level_of_a_known_remainder():
    """rigorous_level's bisection ends within tol below the level where the
    closed-form margin reaches 0, searching down from level_max by factors of
    4 first; the form reaches the margin step (V's level is another one);
    the reported M is c h_x^4 at the level found, eps and K are the margin
    step's there; a log receives every trial; without the remainder the
    linear loop holds at level_max."""
    field, P, Pi, s_quad, s_V = _quartic_perturbed()
    tol = 0.03
    logged = []
    # level_known 0 is no level: the search starts from level_max as without it
    out = sos.rigorous_level(field, 2, P, level_max=10 * s_quad, tol=tol, log=logged.append, level_known=0.0)
    s = out["level"]
    assert s_quad / (1 + tol) <= s <= s_quad
    assert [t["level"] for t in out["trials"][:3]] == pytest.approx(
        [10 * s_quad, 2.5 * s_quad, 0.625 * s_quad]
    )
    assert logged == out["trials"] and all(t["eps"] > 0 for t in logged if t["level"] <= s)
    np.testing.assert_allclose(out["M"], [0.0, 0.5 * (s * Pi[0, 0]) ** 2], rtol=1e-9, atol=1e-15)
    f, z, _ = _linear(A2)
    eps, K, _ = sos.rigorous_margin_step(f, z, P, s, np.array(out["M"]))
    assert out["eps"] == pytest.approx(eps, abs=1e-6) and out["K"] == pytest.approx(K, rel=1e-9)
    (best,) = [t for t in out["trials"] if t["level"] == s]  # the trial it came from, as logged
    assert best["K"] == out["K"] and best["M"] == out["M"] and best["eps"] == out["eps"]
    assert out["taylor_solve_residual"] < 1e-12
    np.testing.assert_allclose(out["taylor_coefficients"][:, :2], A2, atol=1e-12)
    # the default tolerance: 2 %, relative
    default = sos.rigorous_level(field, 2, P, level_max=10 * s_quad)
    assert s_quad / 1.02 <= default["level"] <= s_quad
    v = sos.rigorous_level(field, 2, P, level_max=10 * s_quad, tol=tol, form="V")
    assert s_V / (1 + tol) <= v["level"] <= s_V
    free = sos.rigorous_level(field, 2, P, level_max=10 * s_quad, tol=tol, remainder=False)
    assert free["level"] == 10 * s_quad and free["M"] == [0.0, 0.0] and len(free["trials"]) == 1
    # a level_known that fails is tried first, then the search from level_max runs as without it
    k = sos.rigorous_level(field, 2, P, level_max=10 * s_quad, tol=tol, level_known=2 * s_quad)
    assert k["trials"][0]["level"] == 2 * s_quad and k["trials"][0]["eps"] < 0
    assert s_quad / (1 + tol) <= k["level"] <= s_quad


def test_rigorous_level_bisects_to_a_small_level_and_gives_up_after_40_factors_of_4():
    """The bisection's tolerance is relative to the level: with c 100 times
    larger the closed-form level is 100^(2/3) times smaller, and it is still
    found within tol below; an unstable loop is certified at no level: level
    0, no eps, after level_max and 40 factors of 4 below it (41 trials), from
    level_max 4^30 and from level_max 1, whose trials go down to 1e-24 (the
    program posed at level 1: before, below about 1e-12 the solver reported
    the margin at its bound 1e3 for this loop and certified it at 1.2e-12)."""
    field, P, _, s_quad, _ = _quartic_perturbed(c=50.0)
    tol = 0.03
    out = sos.rigorous_level(field, 2, P, level_max=10 * s_quad, tol=tol)
    assert s_quad < 0.1 and s_quad / (1 + tol) <= out["level"] <= s_quad

    def unstable(z):
        x, y = z
        return [-y, 2.0 * x + 1.5 * y]

    out = sos.rigorous_level(unstable, 2, np.eye(2), level_max=4.0**30, remainder=False)
    assert out["level"] == 0.0 and "eps" not in out and "M" not in out
    assert [t["level"] for t in out["trials"]] == pytest.approx([4.0 ** (30 - k) for k in range(41)])
    out = sos.rigorous_level(unstable, 2, np.eye(2), level_max=1.0, remainder=False)
    assert out["level"] == 0.0 and len(out["trials"]) == 41
    # the margin of V = z'z is the same at every level: the largest eigenvalue of A + A' over 2, negated
    A = np.array([[0.0, -1.0], [2.0, 1.5]])
    exact = -np.linalg.eigvalsh(A + A.T).max()
    assert [t["eps"] for t in out["trials"]] == pytest.approx([exact] * 41, abs=1e-5)


@pytest.mark.parametrize("level", [1e-14, 1e-6, 1.0, 1e6])
def test_rigorous_margin_step_is_the_same_program_at_any_level(level):
    """The condition is posed at level 1 (z = sqrt(level) w, divided by the
    level): on a linear loop, whose margin does not depend on the level, the
    stable A2 gives its Lyapunov margin 1 and the unstable one -3.30 at
    every level from 1e-14 to 1e6."""
    f, z, _ = _linear(A2)
    eps, _, h = sos.rigorous_margin_step(f, z, sos.quadratic_lyapunov(A2), level, np.zeros(2))
    assert eps == pytest.approx(1.0, abs=1e-4)
    np.testing.assert_allclose(h, np.sqrt(level * np.diag(np.linalg.inv(sos.quadratic_lyapunov(A2)))))
    A = np.array([[0.0, -1.0], [2.0, 1.5]])
    f, z, _ = _linear(A)
    eps, _, _ = sos.rigorous_margin_step(f, z, np.eye(2), level, np.zeros(2))
    assert eps == pytest.approx(-np.linalg.eigvalsh(A + A.T).max(), abs=1e-4)


def test_rigorous_level_through_a_higher_order_model_charges_x4_to_x_only(monkeypatch):
    """extra_orders = 1: the degree-4 Taylor polynomial holds c x^4 exactly,
    so its order-5 interval part is 0 and the bound is the same c h_x^4
    (rounded outward by 1e-12), the same level; with weights, C charges all
    of it to x (the coordinate of x^4), none to y, and the quartic form
    reports one K per coordinate, K_y = 0; given taylor and higher, the
    same level without computing them."""
    field, P, Pi, s_quad, _ = _quartic_perturbed()
    tol = 0.03
    base = sos.rigorous_level(field, 2, P, level_max=10 * s_quad, tol=tol)
    hi = sos.rigorous_level(field, 2, P, level_max=10 * s_quad, tol=tol, extra_orders=1)
    assert hi["level"] == pytest.approx(base["level"], rel=1e-9)
    assert np.all(np.array(hi["M"]) >= np.array(base["M"])) and "C" not in hi
    # rounded outward twice by 1e-12 (the weights' sum, then M's), never below the exact c h_x^4
    assert hi["M"][1] >= 0.5 * (hi["level"] * Pi[0, 0]) ** 2 * (1 + 1.5e-12)
    w = sos.rigorous_level(
        field, 2, P, level_max=10 * s_quad, tol=tol, extra_orders=1, weights=True, form="quartic"
    )
    s = w["level"]
    np.testing.assert_allclose(w["C"], [[0.0, 0.0], [0.5 * (s * Pi[0, 0]) ** 2, 0.0]], rtol=1e-9, atol=1e-12)
    assert len(w["K"]) == 2 and abs(w["K"][1]) < 1e-9 < w["K"][0]
    taylor = sos.taylor_polynomials(field, 2, 3)
    higher = sos.taylor_polynomials(field, 2, 4)[:2]

    def refuse(*_, **__):
        raise AssertionError("recomputed")

    monkeypatch.setattr(sos, "taylor_polynomials", refuse)
    assert (
        sos.rigorous_level(field, 2, P, level_max=10 * s_quad, tol=tol, taylor=taylor)["level"]
        == base["level"]
    )
    g = sos.rigorous_level(
        field, 2, P, level_max=10 * s_quad, tol=tol, extra_orders=1, taylor=taylor, higher=higher
    )
    assert g["level"] == hi["level"]


# ---------------------------------------------------------------------------
# The BEM root on intervals and jets (branch mutsos)
# ---------------------------------------------------------------------------


def test_interval_bem_root_of_a_point_is_the_float_root_to_rounding_and_of_a_family_is_tight():
    """Point intervals: the enclosure holds solve_bem's root and is a few
    ulps of the residual wide; u_psi in [-w, w]: it holds the roots of the
    whole family (monotone in u_psi, so the ends are the extremes) and is no
    wider than a few percent above their spread for a small family (the
    slope over X is nearly constant), 1.6 times for one 10 times wider (the
    slope's spread over X widens N(X))."""
    from bikebot_drake.controllers.eic_laws import solve_bem

    p = BikebotParams()
    m = float(solve_bem(p, 2.0, 0.01, -0.05, 0.0))
    X = sos.interval_bem_root(p, Iv(2.0), Iv(0.01), Iv(-0.05), 0.0)
    assert X.lo <= m <= X.hi and X.hi - X.lo < 1e-10
    # an asymmetric family (the residual is linear in u_psi, so a family in u_psi alone is
    # symmetric about the midpoint root): the speed in [1.5, 2.5] in a turn
    X = sos.interval_bem_root(p, Iv(1.5, 2.5), Iv(0.3), Iv(0.0), Iv(0.0))
    roots = solve_bem(p, np.linspace(1.5, 2.5, 201), np.full(201, 0.3), np.zeros(201), np.zeros(201))
    assert X.lo <= roots.min() and roots.max() <= X.hi
    for w, ratio in ((1.0, 1.05), (10.0, 1.6)):
        X = sos.interval_bem_root(p, 2.0, Iv(0.0), Iv(-w, w), Iv(0.0))
        roots = solve_bem(p, np.full(201, 2.0), np.zeros(201), np.linspace(-w, w, 201), np.zeros(201))
        assert X.lo <= roots.min() and roots.max() <= X.hi
        assert X.hi - X.lo <= ratio * (roots.max() - roots.min())


def test_interval_bem_root_refuses_what_it_cannot_enclose_naming_why():
    """A speed interval holding 0: no enclosure of the residual at the
    midpoint root; a u_psi family too wide for one root per residual: the
    slope is not sign-definite; no widening step allowed: no enclosure."""
    p = BikebotParams()
    with pytest.raises(
        sos.UndecidedGuardError,
        match="^interval_bem_root: the residual has no enclosure at the midpoint root$",
    ):
        sos.interval_bem_root(p, Iv(-1.0, 5.0), Iv(0.01), Iv(0.0), Iv(0.0))
    with pytest.raises(sos.UndecidedGuardError, match="not sign-definite on Interval"):
        sos.interval_bem_root(p, Iv(2.0), Iv(0.0), Iv(-20.0, 20.0), Iv(0.0))
    with pytest.raises(
        sos.UndecidedGuardError, match="^interval_bem_root: no interval Newton enclosure of the root$"
    ):
        sos.interval_bem_root(p, Iv(2.0), Iv(0.0), Iv(-1.0, 1.0), Iv(0.0), steps=0)
    # u_psi in +-14: N(X) is not inside the first X; widening X (doubling) reaches a slope
    # interval across 0 before an enclosure, so the refusal names the slope, not the steps
    with pytest.raises(sos.UndecidedGuardError, match="^interval_bem_root: no interval Newton enclosure"):
        sos.interval_bem_root(p, Iv(2.0), Iv(0.0), Iv(-14.0, 14.0), Iv(0.0), steps=1)
    with pytest.raises(
        sos.UndecidedGuardError, match=r"^interval_bem_root: dF/dphi Interval\(.* not sign-definite"
    ):
        sos.interval_bem_root(p, Iv(2.0), Iv(0.0), Iv(-14.0, 14.0), Iv(0.0))


def test_bem_root_on_jets_is_the_root_along_the_curve_by_differences():
    """The root's jet along (v, psi', u_psi, phi_w)(t) = base + t dir: its
    coefficients are the root's derivatives along the curve / k! (central
    differences of solve_bem); on floats it is solve_bem; poison in a base
    value poisons the whole jet; an interval base gives the interval Newton
    enclosure as the value."""
    from bikebot_drake.controllers.eic_laws import solve_bem

    p = BikebotParams()
    solve = sos._bem_root_on_jets(p)
    base = np.array([2.0, 0.02, -0.1, 0.0])
    d = np.array([0.3, 0.05, 0.4, 0.0])
    args = [sos.BranchJet((float(b), float(e), 0.0, 0.0)) for b, e in zip(base, d, strict=True)]
    jet = solve(*args)
    assert isinstance(jet, sos.BranchJet) and len(jet.c) == 4
    r = lambda t: float(solve_bem(p, *(base + t * d)))  # noqa: E731
    s = 1e-3
    want = [r(0.0), (r(s) - r(-s)) / (2 * s), (r(s) - 2 * r(0.0) + r(-s)) / (2 * s * s)]
    assert jet.c[0] == pytest.approx(want[0], abs=1e-12)
    assert jet.c[1] == pytest.approx(want[1], rel=1e-5)
    assert jet.c[2] == pytest.approx(want[2], rel=1e-3)
    assert solve(*base) == pytest.approx(want[0], abs=1e-12)
    poisoned = solve(sos.BranchJet((sos._POISON, 1.0, 0.0, 0.0)), *args[1:])
    assert all(isinstance(c, sos._Poison) for c in poisoned.c) and len(poisoned.c) == 4
    box = [sos.BranchJet((Iv(b - 1e-3, b + 1e-3), float(e), 0.0, 0.0)) for b, e in zip(base, d, strict=True)]
    enc = solve(*box).c[0]
    want_enc = sos.interval_bem_root(p, *[Iv(b - 1e-3, b + 1e-3) for b in base])
    assert (enc.lo, enc.hi) == (want_enc.lo, want_enc.hi) and enc.lo <= want[0] <= enc.hi


def test_eic_line_field_on_floats_and_on_jets_is_the_eic_loop():
    """The fast check of eic_line_field (test_sos_eic.py's Taylor model
    takes seconds): on floats, at 40 points and at a single point, it equals
    _eic_model's loop (EicLaw's own float path), all 8 rates and the
    steering-rate command; on jets, its linear part (a degree-1 Taylor
    model) equals central differences of that loop; the scale is the
    documented one (m, rad, m/s, m/s^2 per unit of z)."""
    from bikebot_drake.analysis.roa import RoaConfig
    from bikebot_drake.controllers.eic_laws import EicGains

    # a bike and gains that are not the defaults, so both are seen to take the config's
    bike = BikebotParams().replace(J_b=3.0, steer_rate_max=5.0)
    cfg = RoaConfig(speed=2.0, params=bike, gains=EicGains(a0=150.0, a1=20.0))
    field, scale = sos.eic_line_field(cfg)
    fun, n, scale_model, limits = sos._eic_model(cfg)
    assert n == 8 and limits == [("steer_rate", 8, 5.0)]  # the command is row 8 of fun's 9
    np.testing.assert_array_equal(scale, scale_model)
    np.testing.assert_allclose(
        scale, [0.3, 0.3, math.radians(10), 0.6, 0.5, math.radians(10), math.radians(5), math.radians(20)]
    )
    Z = np.random.default_rng(21).uniform(-0.5, 0.5, (8, 40))
    np.testing.assert_allclose(np.array(field(list(Z))), fun(Z), rtol=1e-12, atol=1e-12)
    z1 = Z[:, 3]
    np.testing.assert_allclose(
        np.array(field(list(z1[:, None])))[:, 0], fun(z1[:, None])[:, 0], rtol=1e-12, atol=1e-12
    )
    # at the line itself (e = 0) the law's |e_p| divides 0 by 0 for a diagnostic: silenced, not warned
    with np.errstate(divide="warn", invalid="warn"), warnings.catch_warnings():
        warnings.simplefilter("error")
        np.testing.assert_allclose(np.array(field(list(np.zeros((8, 1))))), fun(np.zeros((8, 1))), atol=1e-12)
    _, coef, resid = sos.taylor_polynomials(field, 8, 1)
    d = 1e-5
    E = np.eye(8) * d
    J = (fun(E) - fun(-E)) / (2 * d)
    assert coef.shape == (9, 8) and resid < 1e-10
    np.testing.assert_allclose(coef, J, rtol=1e-5, atol=1e-5 * np.abs(J).max())


def test_rigorous_level_takes_its_degree_and_bounds_the_remainder_of_that_degree():
    """The Taylor model and the remainder are of the degree asked: to degree 1
    the model is the linear part (2 monomials) and M is the interval bound
    of order 2 at the level found; with an x^5 term the default (no extra
    orders) reports the interval bound of order 4 at its level, which the
    model of degree 4 (extra_orders = 1) lowers, so it certifies more. (An
    even degree gives dV/dt of odd degree, which no SOS program certifies.)"""
    field, P, Pi, s_quad, _ = _quartic_perturbed()
    out = sos.rigorous_level(field, 2, P, level_max=10 * s_quad, degree=1, tol=0.03)
    assert len(out["taylor_exponents"]) == 2 and 0 < out["level"] < s_quad
    h1 = np.sqrt(out["level"] * np.diag(Pi))
    np.testing.assert_allclose(out["M"], sos.taylor_remainder_bound(field, 2, h1, 1), rtol=1e-12)

    def field5(z):
        x, y = z
        return [y, -2.0 * x - 1.5 * y + 0.5 * x**4 + 2.0 * x**5]

    a = sos.rigorous_level(field5, 2, P, level_max=10 * s_quad, tol=0.01)
    h = np.sqrt(a["level"] * np.diag(Pi))
    np.testing.assert_allclose(a["M"], sos.taylor_remainder_bound(field5, 2, h, 3), rtol=1e-12)
    b = sos.rigorous_level(field5, 2, P, level_max=10 * s_quad, tol=0.01, extra_orders=1)
    assert b["level"] > a["level"] * 1.01


def test_rigorous_margin_and_level_refuse_unknown_options_naming_them():
    """A misspelt form was taken as the quadratic one, a power other than 4
    as 2, and an even degree reached the solver as a program it refuses
    outright (dV/dt of odd degree): each is now a ValueError naming the
    option and its value, before any Taylor model or SDP."""
    f, z, _ = _linear(A2)
    P = sos.quadratic_lyapunov(A2)
    for kw, msg in (
        ({"form": "quadratc"}, r"form: 'quadratc' is not one of quadratic, quartic, V"),
        ({"power": 3}, r"power: 3 is not 2 or 4"),
    ):
        with pytest.raises(ValueError, match=msg):
            sos.rigorous_margin_step(f, z, P, 0.3, np.zeros(2), **kw)
        with pytest.raises(ValueError, match=msg):
            sos.rigorous_level(_refuse_call, 2, P, level_max=1.0, **kw)
    for degree in (0, 2, 4):
        with pytest.raises(ValueError, match=rf"degree: {degree} is not an odd degree >= 1"):
            sos.rigorous_level(_refuse_call, 2, P, level_max=1.0, degree=degree)
    for form in sos.REMAINDER_FORMS:  # every documented form is accepted
        assert sos.rigorous_margin_step(f, z, P, 0.3, np.zeros(2), form=form)[0] > 0


def _refuse_call(z):
    raise AssertionError("the field was evaluated before the options were checked")


def test_rigorous_level_passes_the_piece_options_to_the_remainder():
    """x^5 - x^5 is 0, but interval evaluation bounds its 4th coefficient
    5 xi z^4 - 5 xi z^4 by 10 h_x^5 (the dependency problem); with x's
    direction cut at 0 each piece's base box is hull(0, W), so the bound is
    5 h_x^5: rigorous_level reports that M at its level and certifies more
    with the split. A guard left open on the whole box (x - x > -0.6, as
    above) is undecided once 2 h_x >= 0.6: with the default max_boxes every
    such trial is refused, so the level stays below; with 16 pieces it goes
    higher. A given ``higher`` is ignored without
    extra orders."""
    P = sos.quadratic_lyapunov(A2)
    Pi = np.linalg.inv(P)

    def field(z):
        x, y = z
        return [y, -2.0 * x - 1.5 * y + x**5 - x**5]

    h = [0.4, 0.6]
    assert sos.taylor_remainder_bound(field, 2, h, 3)[1] == pytest.approx(10 * 0.4**5, rel=1e-12)
    assert sos.taylor_remainder_bound(field, 2, h, 3, direction_split=((0,), 1))[1] == pytest.approx(
        5 * 0.4**5, rel=1e-12
    )
    whole = sos.rigorous_level(field, 2, P, level_max=20.0, tol=0.05)
    cut = sos.rigorous_level(field, 2, P, level_max=20.0, tol=0.05, direction_split=((0,), 1))
    assert cut["M"][1] == pytest.approx(5 * (cut["level"] * Pi[0, 0]) ** 2.5, rel=1e-9)
    assert whole["M"][1] == pytest.approx(10 * (whole["level"] * Pi[0, 0]) ** 2.5, rel=1e-9)
    assert cut["level"] > 1.1 * whole["level"]
    higher = sos.taylor_polynomials(field, 2, 4)[:2]
    assert sos.rigorous_level(field, 2, P, level_max=20.0, tol=0.05, higher=higher)["M"] == whole["M"]

    def guarded(z):
        x, y = z
        return [y, where(x - x > -0.6, -2.0 * x, -x) - 1.5 * y + x**4]

    one = sos.rigorous_level(guarded, 2, P, level_max=1.0, tol=0.05)
    wide = [t for t in one["trials"] if 2 * math.sqrt(t["level"] * Pi[0, 0]) >= 0.6]  # x - x reaches -0.6
    assert wide and all("undecided" in t["note"] and t["eps"] == -math.inf for t in wide)
    assert 2 * math.sqrt(one["level"] * Pi[0, 0]) < 0.6
    split = sos.rigorous_level(guarded, 2, P, level_max=1.0, tol=0.05, max_boxes=16)
    assert split["level"] > 1.1 * one["level"]
    # the same through the model of degree 4 (extra_orders = 1): the guard, and x^6 - x^6, whose
    # order-5 coefficient 6 xi z^5 - 6 xi z^5 is bounded by 12 h_x^6, 6 h_x^6 with the cut
    one4 = sos.rigorous_level(guarded, 2, P, level_max=1.0, tol=0.05, extra_orders=1)
    split4 = sos.rigorous_level(guarded, 2, P, level_max=1.0, tol=0.05, extra_orders=1, max_boxes=16)
    assert split4["level"] > 1.1 * one4["level"] > 0

    def field6(z):
        x, y = z
        return [y, -2.0 * x - 1.5 * y + x**6 - x**6]

    cut6 = sos.rigorous_level(
        field6, 2, P, level_max=20.0, tol=0.05, extra_orders=1, direction_split=((0,), 1)
    )
    assert cut6["M"][1] == pytest.approx(6 * (cut6["level"] * Pi[0, 0]) ** 3, rel=1e-9)


def test_rigorous_level_passes_the_power_on():
    """The center with cubic damping (remainder 0: a cubic field): with
    power 4 its margin is 1 at level_max (test above), with power 2 it is 0
    up to the solver's tolerance."""

    def field(z):
        x, y = z
        return [-(x**3) + y, -x - y**3]

    out = sos.rigorous_level(field, 2, np.eye(2), level_max=0.5, tol=0.05, power=4)
    assert out["level"] == 0.5 and out["eps"] == pytest.approx(1.0, abs=1e-3)


def test_split_pieces_keep_zero_in_their_base_box_and_the_unweighted_split_takes_the_widest():
    """x^4 - x^6 has the 4th coefficient z^4 (1 - 15 xi^2), largest (h^4) at
    xi = 0: with x's direction cut in 4, every piece's base box hull(0, W)
    holds 0, so the bound stays >= h^4. A guard on y (y - y > -0.6) with no
    weights: the first cut takes x (all relative widths tie at 2), its two
    halves are still open and are cut along y, the widest relative to h
    now: 1 + 2 + 4 = 7 pieces."""
    h = 0.3
    M = sos.taylor_remainder_bound(
        lambda z: [z[0] ** 4 - z[0] ** 6, z[1]], 2, [h, h], 3, direction_split=((0,), 2)
    )
    assert M[0] >= h**4

    def field(z):
        x, y = z
        return [x, where(y - y > -0.6, -y, -2 * y) - x]

    st = {}
    M = sos.taylor_remainder_bound(field, 2, [0.5, 0.5], max_boxes=16, stats=st)
    assert st["boxes"] == 7 and np.all(M < 1e-300)


# ---------------------------------------------------------------------------
# Group D: the fitted certificate and the loop models, on toy models (branch mutsos)
# ---------------------------------------------------------------------------

_TOY_SCALE = np.array([0.01, 0.02, 0.05])


def _toy_rates(Z, damping=1.0):
    """Reversed Van der Pol in (roll, roll rate), a decaying pivot (scaled states)."""
    x, y, w = Z
    return np.array([-y, x + (x**2 - damping) * y, -w])


def _toy_gyro_model(bound=2.0, damping=1.0, seen=None):
    """A stand-in for _gyro_model: the rates, a cubic (so their fit is exact), and two
    commands, y and x + 0.01 x^4 (whose degree-3 fit leaves a residual); records its cfg."""

    def fun(Z):
        return np.vstack([_toy_rates(Z, damping), Z[1], Z[0] + 0.01 * Z[0] ** 4])

    def model(cfg):
        if seen is not None:
            seen.append(cfg)
        return fun, 3, _TOY_SCALE, [("pivot_rate", 3, bound), ("pivot_accel", 4, bound)]

    return model


class _Region:
    area_deg2_per_s = 0.5  # deg^2/s, below 1 (an area, not a fraction)


def _stand_in_batch(monkeypatch, fail=None):
    """simulate_batch stood in for: records the plant states, fails where ``fail``(x0) holds."""
    from bikebot_drake.analysis import roa

    seen = []

    def fake(cfg_, x0):
        assert cfg_.controller in ("gyro", "eic")  # the item's config, not None
        seen.append(np.array(x0))
        bad = np.zeros(x0.shape[1], bool) if fail is None else fail(x0)
        return roa.BatchOutcome(~bad, *([None] * 5))

    monkeypatch.setattr(roa, "simulate_batch", fake)
    return seen


def _shoelace(b):
    x, y = np.asarray(b)
    return 0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def test_certify_item_on_a_toy_model_reports_the_set_it_certified(monkeypatch):
    """certify_item with _gyro_model stood in for by a cubic toy (reversed Van
    der Pol, a decaying pivot) and the 100 Hz loop by a recorder: the fit is
    exact, the linear eigenvalues are the toy's by hand, the validation
    states lie in {z'Pz <= 1} as plant states (roll, roll rate, pivot at rows
    6, 7, 8), dV/dt of the true toy is negative there, the slice's
    half-widths and boundary are the sampled ellipse's (deg, deg/s), the area
    fraction the shoelace area over the region's, and the scenario estimate
    is made on the same P. A state that fails leaves rho None, with no P."""
    from bikebot_drake.analysis.roa import RoaConfig

    cfg = RoaConfig(speed=0.0, controller="gyro")
    cfgs = []
    monkeypatch.setattr(sos, "_gyro_model", _toy_gyro_model(seen=cfgs))
    seen = _stand_in_batch(monkeypatch)
    out = sos.certify_item(cfg, samples=300, region=_Region(), scenario=40)
    assert cfgs == [cfg] and out["rho"] == 1.0 and out["rho_sos"] == 1.0
    # degree 3: the rates exactly, not the command's x^4
    assert max(out["fit_residual_max"][:4]) < 1e-9 < 1e-5 < out["fit_residual_max"][4]
    assert len(out["history"]) <= 2 and 0 < out["certificate_seconds"] < 600  # iterations=1: two steps
    lin = sorted(out["linear_eigenvalues"])
    assert np.allclose(lin, [[-1.0, 0.0], [-0.5, -math.sqrt(3) / 2], [-0.5, math.sqrt(3) / 2]], atol=1e-9)
    P = np.array(out["P"])
    assert out["scale"] == _TOY_SCALE.tolist()
    x0 = seen[0]
    assert x0.shape == (9, 300) and np.all(x0[[0, 1, 2, 4, 5]] == 0) and np.all(x0[3] == cfg.speed)
    Z = x0[6:9] / _TOY_SCALE[:, None]
    assert np.all(np.einsum("im,ij,jm->m", Z, P, Z) <= 1.0 + 1e-9)
    rel = 2 * np.einsum("im,ij,jm->m", Z, P, _toy_rates(Z)) / np.einsum("im,im->m", Z, Z)
    assert out["true_vdot_violations"] == 0 and out["true_vdot_max_relative"] == pytest.approx(rel.max())
    assert (
        out["validation_samples"] == out["samples"] == 300
        and out["validation_failures"] == out["failures"] == 0
    )
    th = np.linspace(0, 2 * np.pi, 20001)
    c = np.array([np.cos(th), np.sin(th)])
    S = P[:2, :2]
    b = np.degrees(c * np.sqrt(1.0 / np.einsum("im,ij,jm->m", c, S, c)) * _TOY_SCALE[:2, None])
    assert out["certified_roll_halfwidth_deg"] == pytest.approx(b[0].max(), rel=1e-6)
    assert out["certified_roll_rate_halfwidth_deg_s"] == pytest.approx(b[1].max(), rel=1e-6)
    assert out["certified_area_deg2_per_s"] == pytest.approx(_shoelace(b), rel=1e-6)
    assert out["certified_area_fraction"] == pytest.approx(_shoelace(b) / 0.5, rel=1e-6)
    bd = np.array(out["boundary_deg"])
    assert bd.shape == (2, 73) and bd[0].max() == pytest.approx(b[0].max(), rel=1e-3)
    assert bd[1].max() == pytest.approx(b[1].max(), rel=1e-3)
    assert _shoelace(bd) == pytest.approx(_shoelace(b), rel=5e-3)  # 73 points on the same ellipse
    for h in out["history"]:
        assert h["halfwidths_deg"] == pytest.approx(np.degrees(np.array(h["halfwidths"]) * _TOY_SCALE[:2]))
    # the scenario estimate: on the same P, with as many fresh states to check
    sc = out["scenario"]  # on {V <= 400} by default: nothing fails, so the level is 400
    assert sc["samples"] == sc["check_samples"] == 40 and sc["level"] == 400.0 and sc["level_max"] == 400.0
    assert sc["roll_halfwidth_deg"] == pytest.approx(b[0].max() * 20.0, rel=1e-6)
    assert sc["roll_rate_halfwidth_deg_s"] == pytest.approx(b[1].max() * 20.0, rel=1e-6)
    bs = np.array(sc["boundary_deg"])
    assert bs.shape == (2, 73) and len(seen) == 3
    assert bs[0].max() == pytest.approx(20.0 * bd[0].max()) and bs[1].max() == pytest.approx(
        20.0 * bd[1].max()
    )
    assert _shoelace(bs) == pytest.approx(400.0 * _shoelace(bd), rel=1e-9)
    Zs = seen[1][6:9] / _TOY_SCALE[:, None]
    assert np.einsum("im,ij,jm->m", Zs, P, Zs).max() <= 400.0 * (1 + 1e-9)  # in {V <= level_max}
    # states that fail: counted, no rho, no P
    seen = _stand_in_batch(monkeypatch, fail=lambda x: x[6] > 0)
    empty = _Region()
    empty.area_deg2_per_s = 0.0  # a region with no recovered state: no fraction
    out = sos.certify_item(cfg, samples=200, region=empty, scenario=40)
    assert out["certified_area_fraction"] is None and out["certified_area_deg2_per_s"] > 0
    assert out["rho"] is None and out["rho_sos"] == 1.0 and "P" not in out and "scenario" not in out
    assert out["validation_failures"] == out["failures"] == int((seen[0][6] > 0).sum()) > 0
    assert len(seen) == 1


def test_certify_item_refuses_an_unstable_model_and_a_broken_limit(monkeypatch):
    """A toy whose linear part is not Hurwitz gets the note and no
    certificate; a command bound the first set breaks gives no rho_sos."""
    from bikebot_drake.analysis.roa import RoaConfig

    cfg = RoaConfig(speed=0.0, controller="gyro")
    seen = _stand_in_batch(monkeypatch)
    monkeypatch.setattr(sos, "_gyro_model", _toy_gyro_model(damping=-0.5))  # eigenvalues 0.25 +- 0.97j
    out = sos.certify_item(cfg, samples=50, region=_Region())
    assert out["note"] == "linear part not Hurwitz: no quadratic certificate" and out["rho"] is None
    assert "rho_sos" not in out and 0 <= out["certificate_seconds"] < 600
    assert out["model"] == "gyro loop, 3 states, fitted degree 3 on |z| <= 1"
    for key in ("certified_roll_halfwidth_deg", "certified_area_fraction", "validation_failures"):
        assert out[key] is None
    monkeypatch.setattr(sos, "_gyro_model", _toy_gyro_model(bound=1e-3))
    out = sos.certify_item(cfg, samples=50, region=_Region())
    assert out["rho_sos"] is None and out["rho"] is None and out["history"][0]["certified"] is False
    assert seen == []


def test_plant_states_put_each_model_state_in_its_named_slot():
    """_plant_states against the plant's STATE_NAMES: the gyro model's
    (roll, roll rate, pivot) at standstill, the EIC model's errors from the
    line (x, y, yaw, speed - v, accel, steer, roll, roll rate) with the
    speed v added back and the pivot at 0."""
    from bikebot_drake.analysis.roa import RoaConfig
    from bikebot_drake.plant.bikebot import STATE_NAMES

    row = {name: k for k, name in enumerate(STATE_NAMES)}
    rng = np.random.default_rng(21)
    G = rng.uniform(-1, 1, (3, 5))
    x = sos._plant_states(RoaConfig(speed=0.0, controller="gyro"), G)
    assert x.shape == (9, 5)
    for k, name in enumerate(("roll", "roll_rate", "pivot")):
        assert np.array_equal(x[row[name]], G[k])
    assert not np.any(x[[row[n] for n in STATE_NAMES if n not in ("roll", "roll_rate", "pivot")]])
    E = rng.uniform(-1, 1, (8, 5))
    x = sos._plant_states(RoaConfig(speed=2.5), E)
    names = ("x", "y", "yaw", "speed", "accel", "steer", "roll", "roll_rate")
    for k, name in enumerate(names):
        assert np.allclose(x[row[name]], E[k] + (2.5 if name == "speed" else 0.0), rtol=0, atol=1e-15)
    assert not np.any(x[row["pivot"]])


def test_gyro_model_is_the_standstill_loop_with_its_command_and_rate(monkeypatch):
    """_gyro_model's rows against two other routes: the rates equal
    gyro_standstill_field's (the diagram's law with its limited actuation:
    the same inside the limits), the command row is the pivot's own rate
    (an ideal pivot), the command's rate along the flow equals its gradient
    (central differences per coordinate) times the flow; the pivot-rate
    limit is the rate from which braking at gamma_w_max stops at phi_w_max
    from the box's pivot angle."""
    from bikebot_drake.analysis.roa import RoaConfig
    from bikebot_drake.controllers.eic_laws import EicGains

    # not the defaults, so the law is seen to take the config's bike and gains
    bike = BikebotParams().replace(J_b=3.0, I_z=0.05, gamma_w_max=5.0)
    cfg = RoaConfig(speed=0.0, controller="gyro", params=bike, gains=EicGains(a0=150.0, a1=20.0))
    fun, n, scale, limits = sos._gyro_model(cfg)
    field, scale2 = sos.gyro_standstill_field(cfg)
    assert n == 3 and np.array_equal(scale, scale2)
    Z = np.random.default_rng(22).uniform(-0.3, 0.3, (3, 7))
    F = fun(Z)
    assert F.shape == (5, 7)
    assert np.allclose(F[:3], np.array(field(list(Z))), rtol=1e-9, atol=1e-12)
    assert np.allclose(F[3], F[2] * scale[2], rtol=1e-9, atol=1e-12)
    h = 1e-4
    grad = [(fun(Z + h * e[:, None])[3] - fun(Z - h * e[:, None])[3]) / (2 * h) for e in np.eye(3)]
    assert np.allclose(F[4], sum(g * F[k] for k, g in enumerate(grad)), rtol=1e-4, atol=1e-8)
    p = cfg.params
    (name1, row1, b1), (name2, row2, b2) = limits
    assert (name1, row1, name2, row2) == ("pivot_rate", 3, "pivot_accel", 4) and b2 == p.gamma_w_max
    assert b1 <= p.u_w_max
    if b1 < p.u_w_max:
        assert scale[2] + b1**2 / (2 * p.gamma_w_max) == pytest.approx(p.phi_w_max, rel=1e-12)


def test_scenario_level_statistics_against_sampling_and_the_binomial(monkeypatch):
    """scenario_level on a 3-state P (the gyro's states) with a stand-in loop
    that fails where |roll| > 0.5 scale: eps is the scenario theorem's, in
    (0, 1); the set's share eps_within_set is eps over the sampled share of
    {V <= level_max} that lies in {V < level} (the volume ratio
    (level / level_max)^(n/2)); the check's failures are the stand-in's on
    the fresh states, and its upper bound is Clopper-Pearson's, the u at which
    P(Binomial(check, u) <= k) = beta; the defaults: beta 1e-3, no check."""
    from scipy.stats import binom

    from bikebot_drake.analysis.roa import RoaConfig

    cfg = RoaConfig(speed=0.0, controller="gyro")
    scale = np.array([0.01, 0.02, 0.05])
    seen = _stand_in_batch(monkeypatch, fail=lambda x: np.abs(x[6]) > 0.5 * 0.01)
    P = np.diag([1.0, 2.0, 0.5])
    out = sos.scenario_level(cfg, P, scale, level_max=4.0, samples=3000, check=800, beta=0.01)
    assert set(out) >= {
        "level",
        "level_max",
        "eps",
        "beta",
        "samples",
        "failures",
        "eps_within_set",
        "seconds",
    }
    assert out["beta"] == 0.01 and out["samples"] == 3000 and 0 < out["seconds"] < 600
    assert 0 < out["eps"] < 1 and (1 - out["eps"]) ** 3000 == pytest.approx(0.01, rel=1e-9)
    s = out["level"]
    assert 0.25 <= s < 4.0  # {V <= 0.25} keeps |z_0| <= 0.5
    Z = seen[0][6:9] / scale[:, None]
    share = np.mean(np.einsum("im,ij,jm->m", Z, P, Z) < s)
    assert share == pytest.approx((s / 4.0) ** 1.5, rel=0.15)
    assert out["eps_within_set"] == pytest.approx(min(1.0, out["eps"] / share), rel=0.15)
    k = int((np.abs(seen[1][6]) > 0.005).sum())
    assert out["check_samples"] == 800 and out["check_failures"] == k
    u = out["check_failure_upper"]
    assert k / 800 < u < 1 and binom.cdf(k, 800, u) == pytest.approx(0.01, rel=1e-6)
    plain = sos.scenario_level(cfg, P, scale, level_max=4.0, samples=200)
    assert plain["beta"] == 1e-3 and "check_samples" not in plain and len(seen) == 3


def _tri3(z):
    """test_sos_eic.py's damped pendulum driven by a third, decaying state."""
    x, y, w = z
    return [y, -np.sin(x) - y + 0.5 * w * x, -2.0 * w + x * y]


def test_rigorous_V_step_with_a_limit_logs_its_steps_and_keeps_the_limit():
    """rigorous_optimise_V with a limit on component 2 (w' as a stand-in
    command) and a log: step 0 records the given P at its level; every step
    is logged; a step kept has the limit's bound on its set at most b, and
    that bound is above |w'| of the true field at 2000 states of the
    returned set; a limit the old set already breaks stops at once with the
    given P kept (its Taylor model computed when not given)."""
    taylor = sos.taylor_polynomials(_tri3, 3, 3)
    higher = sos.taylor_polynomials(_tri3, 3, 5)[:2]
    P = sos.quadratic_lyapunov(taylor[1][:, :3])
    s0 = sos.rigorous_level(_tri3, 3, P, level_max=100.0, form="quartic", extra_orders=2, weights=True,
                            taylor=taylor, higher=higher)["level"]  # fmt: skip
    logged = []
    out = sos.rigorous_optimise_V(_tri3, 3, P, (0, 1), level=s0, higher=higher, taylor=taylor, iterations=1,
                                  limit=(2, 10.0), log=logged.append)  # fmt: skip
    h0 = out["history"][0]
    assert h0 == {"step": 0, "halfwidths": list(sos.slice_halfwidths(P, s0, (0, 1))), "level_of_given_P": s0,
                  "certified": True}  # fmt: skip
    assert logged[0] == h0 and all(h in logged for h in out["history"])
    step = out["history"][1]
    assert step["step"] == 1 and 0 < step["limit_bound_old_on_box"] <= 10.0
    assert step["certified"] and step["limit_bound"] <= 10.0 and out["limit_bound"] == step["limit_bound"]
    # the step's record, and the kept P: the new one normalised to its certified level
    assert step["inflate"] == 1.0 and step["eps_old_on_box"] > 0 and step["trials"] >= 1
    assert step["level"] >= 1.0 and step["eps"] > 0 and "stopped" not in step
    assert set(out) == {"P", "level", "eps", "K", "M", "C", "limit_bound", "history"}
    assert out["level"] == 1.0 and out["eps"] == step["eps"] and len(out["K"]) == 3
    assert np.array(out["M"]).shape == (3,) and np.array(out["C"]).shape == (3, 3)
    Pb = np.array(out["P"])
    assert list(sos.slice_halfwidths(Pb, 1.0, (0, 1))) == pytest.approx(step["halfwidths"], rel=1e-12)
    Z = sos._sample_ellipsoid(Pb, 1.0, 2000, np.random.default_rng(24))
    assert np.abs(np.array(_tri3(list(Z)))[2]).max() <= out["limit_bound"]
    tight = sos.rigorous_optimise_V(_tri3, 3, P, (0, 1), level=s0, higher=higher, iterations=1,
                                    limit=(2, 1e-6))  # fmt: skip
    assert tight["history"][1]["stopped"] == "the old P has no margin on the box"
    assert tight["history"][1]["certified"] is False and tight["history"][1]["limit_bound_old_on_box"] > 1e-6
    np.testing.assert_allclose(tight["P"], P / s0, rtol=1e-12)
    # a margin no V can meet: the V step fails, recorded, and the given P is kept
    fail = sos.rigorous_optimise_V(_tri3, 3, P, (0, 1), level=s0, higher=higher, taylor=taylor, iterations=2,
                                   eps_fraction=1e3)  # fmt: skip
    assert fail["history"][1]["stopped"] == "V step failed" and fail["history"][1]["certified"] is False
    assert len(fail["history"]) == 2 and "eps" not in fail
    np.testing.assert_allclose(fail["P"], P / s0, rtol=1e-12)
    # a growth of less than rtol (here 1000 %) ends the search after the step that made it
    slow = sos.rigorous_optimise_V(_tri3, 3, P, (0, 1), level=s0, higher=higher, taylor=taylor, iterations=2,
                                   rtol=10.0)  # fmt: skip
    assert (
        len(slow["history"]) == 2 and slow["history"][1]["certified"] and "stopped" not in slow["history"][1]
    )


def test_quadratic_part_of_dV_dt_is_the_lyapunov_matrix():
    """For V = z'Pz on a field with linear part A (plus cubic terms, which do
    not enter), the degree-2 part of dV/dt is z'(A'P + PA)z."""
    rng = np.random.default_rng(3)
    A = rng.normal(size=(3, 3))
    B = rng.normal(size=(3, 3))
    P = B @ B.T + np.eye(3)
    f, z, zs = _linear(A)
    f = [fi + Polynomial(0.7 * z[i] ** 3 - 0.2 * z[0] * z[1] * z[2], zs) for i, fi in enumerate(f)]
    V = sos._quadratic(P, z, zs)
    np.testing.assert_allclose(sos._quadratic_part(sos._vdot(V, f, z), z), A.T @ P + P @ A, atol=1e-12)


def test_level_of_V_is_zero_where_the_linear_part_is_not_decreasing():
    """An unstable loop (x' = -y, y' = 2x + 1.5y) with the Lyapunov P of its
    mirror: no level (the program returned 2.9e-12 before, within the
    solver's tolerance); the stable A2 with its Lyapunov P (dV/dt = -z'z at
    second order) keeps its level for eps = 0.5 and has none at eps = 1, where
    dV/dt + eps z'z has no negative quadratic part."""
    A = np.array([[0.0, -1.0], [2.0, 1.5]])
    f, z, _ = _linear(A)
    assert sos.level_of_V(f, z, sos.quadratic_lyapunov(-A)) == (0.0, 0.0)
    f, z, _ = _linear(A2)
    P = sos.quadratic_lyapunov(A2)
    rho, lam = sos.level_of_V(f, z, P, eps=0.5)
    assert rho == pytest.approx(sos._box_level(P), rel=1e-6) and lam > 0
    assert sos.level_of_V(f, z, P, eps=1.0) == (0.0, 0.0)

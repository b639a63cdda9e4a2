"""analysis/sos_gyro.py in seconds (issue 16's mutation score; the
certificate itself, test_sos_gyro.py's slow test, takes a minute): the box
coordinates, the SOS pieces on small problems against hand values and
against sampling, and gyro_certificate's assembly with its three SOS steps
and the 100 Hz validation replaced by stand-ins whose answers are known."""

from __future__ import annotations

import math
import time
from types import SimpleNamespace

import numpy as np
import pytest
from pydrake.symbolic import Polynomial, Variable, Variables

from bikebot_drake.analysis import roa, sos, sos_gyro
from bikebot_drake.analysis.roa import RoaConfig
from bikebot_drake.controllers import gyro_laws as gl

CFG = RoaConfig(speed=0.0, controller="gyro")


def _unit_quadratic(mons):
    """V = |w|^2 on the monomials ``mons``."""
    return np.array([1.0 if sum(m) == 2 and max(m) == 2 else 0.0 for m in mons])


def test_box_axes_are_roll_roll_rate_and_the_pivot_error():
    """w = (1, 0, 0) is roll r; (0, 1, 0) roll rate omega_0 r with the pivot
    at -L times it, so that s = pivot + L roll_rate is 0; (0, 0, 1) the
    pivot error s_max alone."""
    r, s_max = math.radians(0.2), 0.02
    g = sos_gyro.gyro_box_field(CFG, roll_halfwidth=r, pivot_error_max=s_max)
    L, _ = gl.orbit_constants(CFG.params, CFG.orbit)
    w0 = gl.orbit_frequency(CFG.params, CFG.orbit)
    np.testing.assert_allclose(g.to_state([1, 0, 0]), [r, 0, 0], rtol=1e-15)
    np.testing.assert_allclose(g.to_state([0, 1, 0]), [0, w0 * r, -L * w0 * r], rtol=1e-15)
    np.testing.assert_allclose(g.to_state([0, 0, 1]), [0, 0, s_max], rtol=1e-15)
    W = np.random.default_rng(1).uniform(-1, 1, (3, 20))
    X = g.to_state(W)
    np.testing.assert_allclose((X[2] + L * X[1]) / s_max, W[2], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(g.to_w(X), W, rtol=1e-12, atol=1e-15)
    assert np.allclose(g([np.zeros(1)] * 3), 0.0, atol=1e-15)  # upright at rest is the equilibrium


def test_even_monomials_and_V_values_agree_with_drakes_polynomial():
    mons = sos_gyro._even_monomials(4)
    assert len(mons) == len(set(mons)) == 6 + 15  # every monomial of degree 2 and of degree 4 in 3 variables
    assert {sum(m) for m in mons} == {2, 4}
    assert len(sos_gyro._even_monomials(2)) == 6
    rng = np.random.default_rng(2)
    coef = rng.standard_normal(len(mons))
    w = [Variable(f"w{i}") for i in range(3)]
    P = sos_gyro._poly(coef, mons, w, Variables(w))
    W = rng.uniform(-1, 1, (3, 5))
    want = [P.Evaluate({w[i]: W[i, j] for i in range(3)}) for j in range(5)]
    np.testing.assert_allclose(sos_gyro.V_values(coef, mons, W), want, rtol=1e-12)
    assert isinstance(P, Polynomial) and P.TotalDegree() == 4


@pytest.mark.parametrize(
    "terms, want",
    [
        # 4 w1^2 + 9 w2^2 + w3^2 + w3/2: least on the face w3 = -1, 1 - 1/2
        ({(2, 0, 0): 4.0, (0, 2, 0): 9.0, (0, 0, 2): 1.0, (0, 0, 1): 0.5}, 0.5),
        # w1^2 + 4 w2^2 + 4 w3^2 - 3 w1 / 4: least on the face w1 = +1, 1 - 3/4
        ({(2, 0, 0): 1.0, (0, 2, 0): 4.0, (0, 0, 2): 4.0, (1, 0, 0): -0.75}, 0.25),
        # 9 |w|^2 + w2: least on the face w2 = -1, 9 - 1
        ({(2, 0, 0): 9.0, (0, 2, 0): 9.0, (0, 0, 2): 9.0, (0, 1, 0): 1.0}, 8.0),
        # -(w1^2 + w2^2) / 2 + w3^2: least on an edge (w1 = +-1, w2 = +-1, w3 = 0), -1: the face's
        # multiplier of (1 - w2^2) has to carry it
        ({(2, 0, 0): -0.5, (0, 2, 0): -0.5, (0, 0, 2): 1.0}, -1.0),
    ],
)
def test_face_minimum_finds_the_least_face_by_hand(terms, want):
    mons = list(terms)
    assert sos_gyro.face_minimum(np.array(list(terms.values())), mons) == pytest.approx(want, abs=1e-6)


class _FailingSolver:
    def Solve(self, prog):
        return SimpleNamespace(is_success=lambda: False)


def test_a_failed_program_gives_the_documented_answer():
    """face_minimum -inf (no bound), annulus_certificate -inf (no margin),
    search_V None: each refuses rather than certifies."""
    mons = sos_gyro._even_monomials(2)
    coef = _unit_quadratic(mons)
    assert sos_gyro.face_minimum(coef, mons, solver=_FailingSolver()) == -math.inf
    T = _linear((-1.0, -1.0, -1.0))
    assert (
        sos_gyro.annulus_certificate(
            T, np.zeros(3), coef, mons, level=1.0, inner=0.25, solver=_FailingSolver()
        )
        == -math.inf
    )
    assert sos_gyro.search_V(T, solver=_FailingSolver()) is None


def _linear(T_diag):
    exps = sos._exponents(3, 3)
    T = np.zeros((3, len(exps)))
    for i, c in enumerate(T_diag):
        T[i, exps.index(tuple(int(k == i) for k in range(3)))] = c
    return exps, T


def test_annulus_margin_is_a_sound_and_close_bound_for_a_lopsided_field():
    """V = |w|^2, T with quadratic terms (not odd, so each sign pattern of
    the gradient counts; the w1^2 term weakens the decrease where w1 < 0, so
    the least margin lies where the gradient's first component is negative)
    and a remainder bound different per component, large enough to move the
    margin by a third: the margin is at most the least of -grad V . T - q
    sum |dV/dw_i| M_i over 200k samples of the box (the annulus 1/4 <= V <=
    1 of them), and within 5 % of it (the SOS relaxation's gap)."""
    mons = sos_gyro._even_monomials(2)
    coef = _unit_quadratic(mons)
    exps, T = _linear((-1.0, -1.5, -1.0))
    T[0, exps.index((0, 2, 0))] = 0.3
    T[2, exps.index((1, 1, 0))] = -0.4
    T[0, exps.index((2, 0, 0))] = -0.5
    M = np.array([0.4, 0.5, 0.2])
    eps = sos_gyro.annulus_certificate((exps, T), M, coef, mons, level=1.0, inner=0.25)
    W = np.random.default_rng(0).uniform(-1, 1, (3, 200_000))
    r2 = (W**2).sum(0)
    W = W[:, (r2 >= 0.25) & (r2 <= 1.0)]
    grad = 2 * W
    worst = (
        -(grad * sos.evaluate_polynomials(exps, T, W)).sum(0)
        - (W**4).sum(0) * (np.abs(grad) * M[:, None]).sum(0)
    ).min()
    assert worst > 0 and 0.95 * worst <= eps <= worst + 1e-9


def test_search_V_finds_a_lyapunov_function_of_a_stable_field_and_none_of_an_unstable_one():
    T = _linear((-1.0, -2.0, -0.5))
    coef, mons = sos_gyro.search_V(T)
    assert all(sum(m) % 2 == 0 for m in mons)
    W = np.random.default_rng(3).uniform(-1, 1, (3, 2000))
    V = sos_gyro.V_values(coef, mons, W)
    assert np.all(V >= W[0] ** 4 + W[1] ** 4 + W[2] ** 2 - 1e-6)
    # dV/dt along T by central differences of V: negative in the box
    h, F = 1e-6, sos.evaluate_polynomials(*T, W)
    dV = (sos_gyro.V_values(coef, mons, W + h * F) - sos_gyro.V_values(coef, mons, W - h * F)) / (2 * h)
    assert np.all(dV < 0)
    assert sos_gyro.search_V(_linear((1.0, -1.0, -1.0))) is None


def test_search_V_uses_the_box_for_a_field_stable_only_inside_it():
    """w_i' = -w_i + w_i^3 / 2: stable in the box, unstable beyond |w_i| =
    sqrt 2, so no V decreases everywhere; the box multipliers let the
    search find one that decreases in the box."""
    exps, T = _linear((-1.0, -1.0, -1.0))
    for i in range(3):
        T[i, exps.index(tuple(3 * int(k == i) for k in range(3)))] = 0.5
    coef, mons = sos_gyro.search_V((exps, T))
    W = np.random.default_rng(7).uniform(-1, 1, (3, 2000))
    h, F = 1e-6, sos.evaluate_polynomials(exps, T, W)
    dV = (sos_gyro.V_values(coef, mons, W + h * F) - sos_gyro.V_values(coef, mons, W - h * F)) / (2 * h)
    assert np.all(dV < 0)


def test_sample_set_returns_m_points_of_the_set_spread_over_it():
    mons = sos_gyro._even_monomials(2)
    coef = _unit_quadratic(mons)
    for level, m in ((0.05, 300), (3.5, 4000)):  # a small ball (2.6 % of the box); all of the box
        W = sos_gyro.sample_set(coef, mons, level, m, np.random.default_rng(4))
        assert W.shape == (3, m)
        assert np.all(sos_gyro.V_values(coef, mons, W) <= level) and np.all(np.abs(W) <= 1)
    # uniform in the box: each coordinate's mean 0 and variance 1/3 (4000 samples: sd 0.009, 0.0075)
    assert np.all(np.abs(W.mean(axis=1)) < 0.05) and np.all(np.abs(W.var(axis=1) - 1 / 3) < 0.04)


class _Stand:
    """gyro_certificate's SOS steps and validation, replaced: V = |w|^2
    from the search (on the quadratic monomials, to keep the slice's
    evaluation cheap), its face bound 1, a table of annulus margins by inner
    fraction, and a 100 Hz loop whose result is given."""

    def __init__(self, monkeypatch, *, margins, found=True, recovered=None, final=None, face=1.0):
        self.annulus, self.batch = [], []
        mons = sos_gyro._even_monomials(2)
        V = _unit_quadratic(mons)

        def search(T):
            assert len(T[0]) == T[1].shape[1] and T[1].shape[0] == 3  # the Taylor model, not None
            return (V, mons) if found else None

        def face_min(c, m):
            assert c is V and m is mons  # the search's V
            return face

        monkeypatch.setattr(sos_gyro, "search_V", search)
        monkeypatch.setattr(sos_gyro, "face_minimum", face_min)

        def annulus(T, M, coef, m, *, level, inner):
            assert coef is V and m is mons
            self.annulus.append((T, np.array(M), level, inner))
            return margins[round(inner / level, 6)]

        monkeypatch.setattr(sos_gyro, "annulus_certificate", annulus)

        def batch(cfg, x0):
            assert cfg is CFG
            self.batch.append(x0)
            n = x0.shape[1]
            rec = np.ones(n, bool) if recovered is None else recovered(n)
            fin = np.zeros((9, n)) if final is None else final(x0)
            return SimpleNamespace(recovered=rec, final_state=fin)

        monkeypatch.setattr(roa, "simulate_batch", batch)


def test_the_certificate_keeps_the_last_inner_level_that_holds(monkeypatch):
    stand = _Stand(monkeypatch, margins={0.1: 0.3, 0.05: 0.2, 0.02: -1e-3}, face=2.0)
    logged = []
    out = sos_gyro.gyro_certificate(
        CFG, inner_fractions=(0.1, 0.05, 0.02, 0.01), samples=50, log=logged.append
    )
    assert out["certified"] and out["face_minimum"] == 2.0
    level = out["level"]
    assert level == pytest.approx(0.999 * 2.0, rel=1e-12)
    assert out["V_monomials"] == [list(m) for m in sos_gyro._even_monomials(2)]
    assert out["V_coefficients"] == _unit_quadratic(sos_gyro._even_monomials(2)).tolist()
    assert [t["inner_fraction"] for t in out["annulus_trials"]] == [0.1, 0.05, 0.02]  # stops at the failure
    assert logged == out["annulus_trials"] and [t["eps"] for t in logged] == [0.3, 0.2, -1e-3]
    assert out["inner"] == pytest.approx(0.05 * level) and out["eps"] == 0.2
    assert out["convergence_time_bound_s"] == pytest.approx(0.95 * level / 0.2)
    # every annulus program got the same Taylor cubic and remainder bound at this level
    assert all(a[2] == level for a in stand.annulus)
    T, M = stand.annulus[0][:2]
    np.testing.assert_array_equal(M, out["M"])
    assert max(sum(e) for e in T[0]) == 3 and T[1].shape == (3, len(T[0]))  # the Taylor cubic
    # labelled as the study labels the EIC's certificate of the loop itself (roa_study.certify_study_item)
    assert out["model_kind"] == "taylor+remainder" and out["is_certificate"] is True
    # the remainder bound holds: |f - T| <= M ||w||_inf^4 at samples of the box
    r = math.radians(sos_gyro.ROLL_HALFWIDTH_DEG)
    field = sos_gyro.gyro_box_field(CFG, roll_halfwidth=r, pivot_error_max=sos_gyro.PIVOT_ERROR_MAX)
    W = np.random.default_rng(6).uniform(-1, 1, (3, 500))
    gap = np.abs(np.array(field(list(W))) - sos.evaluate_polynomials(T[0], T[1], W))
    assert np.all(gap <= np.array(out["M"])[:, None] * np.abs(W).max(axis=0) ** 4 * (1 + 1e-9) + 1e-12)
    # the linear part: the box field's Jacobian at 0 by central differences
    h = 1e-7

    def f1(w):
        return np.array(field([np.array([wi]) for wi in w]), float)[:, 0]

    A = np.array([(f1(h * e) - f1(-h * e)) / (2 * h) for e in np.eye(3)]).T
    key = lambda e: (round(e.real, 6), e.imag)  # noqa: E731
    got = sorted((complex(*e) for e in out["linear_eigenvalues"]), key=key)
    np.testing.assert_allclose(sorted(np.linalg.eigvals(A), key=key), got, atol=1e-5)
    # the docstring's linear part: 0 +- 1.18j and -3.00 rad/s
    np.testing.assert_allclose(got, [-3.0, -1.18j, 1.18j], atol=0.01)
    # the box, in degrees
    w0 = gl.orbit_frequency(CFG.params, CFG.orbit)
    assert out["box"] == {
        "roll_halfwidth_deg": sos_gyro.ROLL_HALFWIDTH_DEG,
        "roll_rate_halfwidth_deg_s": pytest.approx(w0 * sos_gyro.ROLL_HALFWIDTH_DEG, rel=1e-12),
        "pivot_error_max_rad": sos_gyro.PIVOT_ERROR_MAX,
    }
    assert out["remainder_extra_orders"] == 2 and out["taylor_solve_residual"] < 1e-9


def test_the_certified_slice_is_the_ellipse_of_the_level_set(monkeypatch):
    """V = |w|^2 at pivot 0: w_3 = k w_2 with k = L omega_0 r / s_max, so
    the slice is w_1^2 + (1 + k^2) w_2^2 <= level (inside the box): its roll
    and roll-rate half-widths and its area pi a b, to the search's grid."""
    _Stand(monkeypatch, margins={0.1: 0.3})
    out = sos_gyro.gyro_certificate(CFG, inner_fractions=(0.1,), samples=20)
    level, r = out["level"], sos_gyro.ROLL_HALFWIDTH_DEG
    L, _ = gl.orbit_constants(CFG.params, CFG.orbit)
    w0 = gl.orbit_frequency(CFG.params, CFG.orbit)
    k = L * w0 * math.radians(r) / sos_gyro.PIVOT_ERROR_MAX
    b2 = min(math.sqrt(level / (1 + k * k)), 1.0, 1.0 / abs(k))
    assert b2 == math.sqrt(level / (1 + k * k))  # the box does not cut the ellipse
    a, b = math.sqrt(level) * r, b2 * w0 * r
    assert out["certified_roll_halfwidth_deg"] == pytest.approx(a, rel=3e-3)
    assert out["certified_roll_halfwidth_deg"] <= a
    assert out["certified_roll_rate_halfwidth_deg_s"] == pytest.approx(b, rel=3e-3)
    assert out["certified_area_deg2_per_s"] == pytest.approx(math.pi * a * b, rel=1e-2)
    bd = np.array(out["boundary_deg"])
    assert bd.shape == (2, 361)
    assert np.all((bd[0] / a) ** 2 + (bd[1] / b) ** 2 <= 1 + 1e-9)
    assert out["certificate_seconds"] >= 0 and out["certificate_cpu_seconds"] >= 0
    # all recovered and at the upright: rho is the level
    assert out["validation_failures"] == 0 and out["left_set"] == 0 and out["rho"] == level


def test_the_validation_counts_states_that_fall_or_leave_the_set(monkeypatch):
    """20 samples of Omega start the 100 Hz loop at standstill; the stand-in
    loop reports the first 3 fallen and ends the last 4 outside the box."""

    def final(x0):
        fin = np.zeros((9, x0.shape[1]))
        fin[6, -4:] = math.radians(1.0)  # roll 1 deg: w_1 = 10, outside
        return fin

    stand = _Stand(monkeypatch, margins={0.1: 0.3}, recovered=lambda n: np.arange(n) >= 3, final=final)
    out = sos_gyro.gyro_certificate(CFG, inner_fractions=(0.1,), samples=20)
    (x0,) = stand.batch
    assert x0.shape == (9, 20) and np.all(x0[3] == 0) and np.all(x0[[0, 1, 2, 4, 5]] == 0)
    field = sos_gyro.gyro_box_field(
        CFG,
        roll_halfwidth=math.radians(sos_gyro.ROLL_HALFWIDTH_DEG),
        pivot_error_max=sos_gyro.PIVOT_ERROR_MAX,
    )
    W = field.to_w(x0[[6, 7, 8]])
    assert np.all((W**2).sum(0) <= out["level"]) and np.ptp(W[0]) > 0.5  # spread over Omega
    assert out["validation_samples"] == 20
    assert out["validation_not_recovered"] == 3 and out["left_set"] == 4
    assert out["validation_failures"] == 7 and out["rho"] is None


def test_a_certificate_that_fails_says_where(monkeypatch):
    _Stand(monkeypatch, margins={}, found=False)
    t0, c0 = time.perf_counter(), time.process_time()
    out = sos_gyro.gyro_certificate(CFG, samples=10)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    assert not out["certified"] and out["note"] == "the SOS search found no V on the Taylor model"
    assert out["certified_roll_halfwidth_deg"] is None and out["validation_failures"] is None
    assert out["certified_area_fraction"] is None and out["validation_samples"] is None
    assert 0 <= out["certificate_seconds"] <= wall and 0 <= out["certificate_cpu_seconds"] <= cpu + 1e-6
    assert out["rho"] is None and out["certificate_cpu_seconds"] >= 0
    stand = _Stand(monkeypatch, margins={0.1: -0.25})
    out = sos_gyro.gyro_certificate(CFG, samples=10)
    assert not out["certified"] and out["note"] == "the annulus condition failed (eps = -0.25)"
    assert len(out["annulus_trials"]) == 1 and out["inner"] is None and not stand.batch
    stand = _Stand(monkeypatch, margins={}, face=-1.0)  # V not above its level on the faces: no annulus
    out = sos_gyro.gyro_certificate(CFG, samples=10)
    assert out["note"] == "the annulus condition failed (eps = -inf)" and not stand.annulus


def test_without_extra_orders_the_remainder_is_the_cruder_taylor_bound(monkeypatch):
    stand = _Stand(monkeypatch, margins={0.1: -1.0})  # stops after the annulus: only M is looked at
    sos_gyro.gyro_certificate(CFG, inner_fractions=(0.1,), samples=5, extra_orders=0)
    sos_gyro.gyro_certificate(CFG, inner_fractions=(0.1,), samples=5)
    crude, fine = stand.annulus[0][1], stand.annulus[1][1]
    assert np.all(crude >= fine) and np.any(crude > 2 * fine)


def test_the_study_certificate_gives_its_area_as_a_fraction_of_the_region(monkeypatch):
    seen = []

    def cert(cfg, *, samples, seed, **kw):
        assert cfg is CFG
        seen.append((samples, seed, kw))
        return {"certified_area_deg2_per_s": 2.0}

    monkeypatch.setattr(sos_gyro, "gyro_certificate", cert)
    region = SimpleNamespace(area_deg2_per_s=8.0)
    out = sos_gyro.gyro_study_certificate(CFG, samples=7, seed=3, region=region, extra_orders=1)
    assert out["certified_area_fraction"] == 0.25 and seen == [(7, 3, {"extra_orders": 1})]
    assert sos_gyro.gyro_study_certificate(CFG)["certified_area_fraction"] is None
    assert seen[-1][:2] == (10_000, 0)
    zero = SimpleNamespace(area_deg2_per_s=0.0)
    assert sos_gyro.gyro_study_certificate(CFG, region=zero)["certified_area_fraction"] is None
    monkeypatch.setattr(sos_gyro, "gyro_certificate", lambda cfg, **kw: {"certified_area_fraction": 0.5})
    assert sos_gyro.gyro_study_certificate(CFG, region=region)["certified_area_fraction"] == 0.5


def test_sample_set_refuses_a_set_it_cannot_sample_instead_of_drawing_for_ever(monkeypatch):
    mons = sos_gyro._even_monomials(2)
    coef = _unit_quadratic(mons)  # V = |w|^2 >= 0: the level -1 set is empty
    monkeypatch.setattr(sos_gyro, "SAMPLE_ROUNDS", 5)
    with pytest.raises(ValueError, match=r"level = -1\.0: 0 of 200 points .* fewer than the m = 10"):
        sos_gyro.sample_set(coef, mons, -1.0, 10, np.random.default_rng(0))
    # within the same rounds, the unit ball (half the box) is sampled
    W = sos_gyro.sample_set(coef, mons, 1.0, 10, np.random.default_rng(0))
    assert W.shape == (3, 10)


def test_sample_set_draws_the_points_its_refusal_counts(monkeypatch):
    """The refusal says how many box points were drawn: SAMPLE_ROUNDS draws
    of 4 m each, counted on the generator itself."""
    mons = sos_gyro._even_monomials(2)
    coef = _unit_quadratic(mons)
    monkeypatch.setattr(sos_gyro, "SAMPLE_ROUNDS", 3)
    rng, drawn = np.random.default_rng(1), []

    class Counting:
        def uniform(self, low, high, size):
            drawn.append(size)
            return rng.uniform(low, high, size)

    with pytest.raises(ValueError, match=r"0 of 84 points drawn"):
        sos_gyro.sample_set(coef, mons, -1.0, 7, Counting())
    assert drawn == [(3, 28)] * 3


def test_the_study_certificate_is_gyro_certificate_with_its_defaults(monkeypatch):
    """gyro_study_certificate's defaults (samples, seed) are gyro_certificate's:
    the same validation states reach the loop either way."""
    stand = _Stand(monkeypatch, margins={0.1: 0.3, 0.05: 0.2, 0.02: 0.1, 0.01: 0.05})
    sos_gyro.gyro_certificate(CFG)
    sos_gyro.gyro_study_certificate(CFG)
    a, b = stand.batch
    assert a.shape == b.shape and np.array_equal(a, b)


def test_a_zero_face_bound_or_a_zero_margin_proves_nothing(monkeypatch):
    """eps must be > 0 (the entry time bound is (level - inner) / eps) and V
    above 0 on the faces; with neither, eps is reported as -inf, the value
    of a failed program, not a margin."""
    stand = _Stand(monkeypatch, margins={}, face=0.0)
    out = sos_gyro.gyro_certificate(CFG, samples=10)
    assert not out["certified"] and not stand.annulus and out["eps"] == -math.inf
    stand = _Stand(monkeypatch, margins={0.1: 0.0})
    out = sos_gyro.gyro_certificate(CFG, samples=10)
    assert not out["certified"] and out["inner"] is None and out["eps"] == -math.inf
    assert len(stand.annulus) == 1 and not stand.batch


def test_where_the_box_cuts_the_set_the_slice_and_the_validation_keep_to_the_box(monkeypatch):
    """V = |w|^2 with a face bound of 2: {V <= level} holds the box's roll
    axis to past its face, so the slice's roll half-width is the box's; of five
    end states (inside; in the box above the level; outside the box in roll,
    in roll rate, in the pivot error, each below the level) the last four
    have left Omega. The validation states repeat with the seed."""
    field = sos_gyro.gyro_box_field(
        CFG,
        roll_halfwidth=math.radians(sos_gyro.ROLL_HALFWIDTH_DEG),
        pivot_error_max=sos_gyro.PIVOT_ERROR_MAX,
    )
    ends = np.array([[0.3, 0.3, 0.3], [0.9, 0.9, 0.9], [1.2, 0, 0], [0, 1.3, 0], [0, 0, 1.3]]).T
    face = 2.0  # level 1.998: (0.9, 0.9, 0.9) is above it (2.43), the three outside the box below it

    def final(x0):
        fin = np.zeros((9, x0.shape[1]))
        fin[[6, 7, 8]] = field.to_state(ends)
        return fin

    stand = _Stand(monkeypatch, margins={0.1: 0.3}, final=final, face=face)
    t0, c0 = time.perf_counter(), time.process_time()
    out = sos_gyro.gyro_certificate(CFG, inner_fractions=(0.1,), samples=5, seed=3)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    assert out["certified"] and 1.69 < out["level"] < 2.43
    assert out["certified_roll_halfwidth_deg"] == pytest.approx(sos_gyro.ROLL_HALFWIDTH_DEG, rel=1e-9)
    assert out["left_set"] == 4 and out["validation_not_recovered"] == 0 and out["validation_failures"] == 4
    assert 0 <= out["certificate_seconds"] <= wall and 0 <= out["certificate_cpu_seconds"] <= cpu + 1e-6
    sos_gyro.gyro_certificate(CFG, inner_fractions=(0.1,), samples=5, seed=3)
    np.testing.assert_array_equal(stand.batch[0], stand.batch[1])


class _Recording:
    """Clarabel, keeping its result: search_V returns only V, and the margin
    eps it maximised is the negated optimal cost of its program."""

    def Solve(self, prog):
        from pydrake.solvers import ClarabelSolver

        self.result = ClarabelSolver().Solve(prog)
        return self.result


def _field(terms):
    """The cubic field with the given {(component, exponent): coefficient}."""
    exps = sos._exponents(3, 3)
    T = np.zeros((3, len(exps)))
    for (i, e), c in terms.items():
        T[i, exps.index(e)] = c
    return exps, T


def _search(T):
    rec = _Recording()
    found = sos_gyro.search_V(T, solver=rec)
    assert found is not None and rec.result.is_success()
    return found[0], found[1], -rec.result.get_optimal_cost()


def _claims_hold(T, coef, mons, eps, rng):
    """What search_V's two SOS conditions imply, checked at samples: V - (w1^4
    + w2^4 + w3^2) >= 0 everywhere (a global SOS; sampled on |w_i| <= 3), and
    -dV/dt >= eps (r^6 + w3^2) in the box (the box multipliers vanish on its
    faces only; dV/dt by central differences of V along T)."""
    W = rng.uniform(-3, 3, (3, 3000))
    low = W[0] ** 4 + W[1] ** 4 + W[2] ** 2
    assert np.all(sos_gyro.V_values(coef, mons, W) >= low - 1e-6 * (1 + low))
    W = rng.uniform(-1, 1, (3, 3000))
    h, F = 1e-6, sos.evaluate_polynomials(*T, W)
    dV = (sos_gyro.V_values(coef, mons, W + h * F) - sos_gyro.V_values(coef, mons, W - h * F)) / (2 * h)
    weight = (W[0] ** 2 + W[1] ** 2) ** 3 + W[2] ** 2
    scale = np.abs(coef).max()
    assert np.all(-dV >= eps * weight - 1e-6 * scale)


@pytest.mark.parametrize(
    "terms, want",
    [
        # roll axis unstable, cubic: w1' = k w1^3 (k = 1), the rest stable
        ({(0, (3, 0, 0)): 1.0, (1, (0, 1, 0)): -1.0, (2, (0, 0, 1)): -1.0}, -4.0),
        # roll-rate axis unstable, cubic, k = 2
        ({(0, (1, 0, 0)): -1.0, (1, (0, 3, 0)): 2.0, (2, (0, 0, 1)): -1.0}, -8.0),
        # pivot-error axis unstable, linear: w3' = k w3, k = 1.5
        ({(0, (1, 0, 0)): -1.0, (1, (0, 1, 0)): -1.0, (2, (0, 0, 1)): 1.5}, -3.0),
    ],
)
def test_search_V_margin_of_a_field_unstable_on_one_axis_is_the_hand_value(terms, want):
    """The search's optimum, derived by hand. On the roll axis (w2 = w3 = 0)
    V = a w1^2 + b w1^4 with b >= 1 and a >= 0 (V - (w1^4 + w2^4 + w3^2) is
    SOS), and w1' = k w1^3 gives -dV/dt = -k (2 a w1^4 + 4 b w1^6), which must
    be >= eps w1^6 on the box (the weight r^6 + w3^2 there; the box
    multipliers only lower the left side inside the box): a = 0 and eps <=
    -4 k b <= -4 k. V = w1^4 + w2^4 + w3^2 attains it (-dV/dt + 4 k (r^6 +
    w3^2) = 4 k (r^6 - w1^6) + 4 w2^4 + (2 + 4 k) w3^2, SOS). The same on
    the roll-rate axis; on the pivot-error axis V = c w3^2 + d w3^4 with c >=
    1, w3' = k w3 gives -2 k c w3^2 - 4 k d w3^4 >= eps w3^2: eps = -2 k.
    So each term of the normalisation and of the margin's weight decides one
    of these numbers."""
    T = _field(terms)
    coef, mons, eps = _search(T)
    assert eps == pytest.approx(want, rel=1e-6)
    _claims_hold(T, coef, mons, eps, np.random.default_rng(11))


def test_search_V_decreases_on_the_box_and_not_beyond_it():
    """w_i' = -w_i + 0.6 w_i^3 has equilibria at |w_i| = 1/sqrt(0.6) = 1.29,
    outside the box |w_i| <= 1 and inside |w_i| <= sqrt 2: the search finds
    a strict decrease (eps > 0) on the box; on the box that reaches an
    equilibrium no V can decrease (dV/dt = 0 there), so a search over a
    larger box would not."""
    terms = {(i, tuple(int(j == i) for j in range(3))): -1.0 for i in range(3)}
    terms |= {(i, tuple(3 * int(j == i) for j in range(3))): 0.6 for i in range(3)}
    T = _field(terms)
    coef, mons, eps = _search(T)
    assert eps > 0
    _claims_hold(T, coef, mons, eps, np.random.default_rng(12))


def test_search_V_claims_hold_for_a_stable_rotating_field():
    """A field like the gyro's (a rotation in (w1, w2) with cubic damping, a
    decaying w3, coupled): the margin is positive and both conditions hold
    at samples."""
    T = _field(
        {
            (0, (0, 1, 0)): 1.0,
            (1, (1, 0, 0)): -1.0,
            (1, (0, 1, 0)): -0.3,
            (1, (0, 0, 1)): 0.2,
            (2, (0, 0, 1)): -3.0,
            (0, (3, 0, 0)): -0.5,
            (1, (0, 3, 0)): -0.5,
        }
    )
    coef, mons, eps = _search(T)
    assert eps > 0
    _claims_hold(T, coef, mons, eps, np.random.default_rng(13))


def _cubic_damped(c):
    """w_i' = -w_i + c w_i^3, each axis on its own."""
    terms = {(i, tuple(int(j == i) for j in range(3))): -1.0 for i in range(3)}
    return _field(terms | {(i, tuple(3 * int(j == i) for j in range(3))): c for i in range(3)})


def test_the_box_bounds_the_annulus_where_the_level_set_leaves_it():
    """V = |w|^2 at level 2.5: the sphere of radius 1.58 leaves the box, and
    w_i' = -w_i + w_i^3 / 2 is unstable beyond |w_i| = sqrt 2 (at w = (1.58,
    0, 0), -grad V . T = 2 V - V^2 = -1.25). Inside the box -grad V . T =
    sum 2 w_i^2 - w_i^4 >= |w|^2, least on the inner sphere V = 1/4 at an
    axis: 1/2 - 1/16 = 0.4375. So the margin is positive and at most that;
    without the box (or with a box reaching sqrt 2) it would be <= 0."""
    mons = sos_gyro._even_monomials(2)
    eps = sos_gyro.annulus_certificate(
        _cubic_damped(0.5), np.zeros(3), _unit_quadratic(mons), mons, level=2.5, inner=0.25
    )
    assert 1e-3 < eps <= 0.4375 + 1e-9  # positive beyond the solver tolerance, and sound


def test_the_level_bounds_the_annulus_where_the_box_would_not():
    """V = |w|^2 at level 1/2 and w_i' = -w_i + 1.5 w_i^3 (equilibria at |w_i|
    = 0.816, inside the box, outside the level set of radius 0.707): on the
    sphere V = s, -grad V . T = 2 s - 3 sum w_i^4 is least at an axis, 2 s -
    3 s^2, and over 1/4 <= s <= 1/2 least at s = 1/2: 0.25. Past the level,
    at w = (1, 0, 0), it is -1."""
    mons = sos_gyro._even_monomials(2)
    eps = sos_gyro.annulus_certificate(
        _cubic_damped(1.5), np.zeros(3), _unit_quadratic(mons), mons, level=0.5, inner=0.25
    )
    assert 1e-3 < eps <= 0.25 + 1e-9


def test_face_minimum_of_a_quartic_needs_quadratic_multipliers():
    """V = -(w1^4 + w2^4 + w3^4) / 2, least at the box's corners: -3/2. On a
    face, V - gamma - sum nu_j (1 - w_j^2) can only cancel the -w_j^4 / 2
    terms with nu_j of degree 2 (nu_j = w_j^2 / 2 gives the bound exactly)."""
    mons = [(4, 0, 0), (0, 4, 0), (0, 0, 4)]
    assert sos_gyro.face_minimum(np.full(3, -0.5), mons) == pytest.approx(-1.5, abs=1e-6)


def test_box_field_on_the_fields_own_scale_is_the_matrix_product():
    """A box of the standstill field's own scale (r = scale_roll, s_max =
    scale_pivot) makes the map z = Zw w hold exact ones; the box field is
    still Zw^-1 f(Zw w), here evaluated by plain matrix products."""
    f, scale = sos.gyro_standstill_field(CFG)
    g = sos_gyro.gyro_box_field(CFG, roll_halfwidth=float(scale[0]), pivot_error_max=float(scale[2]))
    Zw = g.to_state(np.eye(3)) / scale[:, None]
    assert Zw[0, 0] == 1.0 and Zw[2, 2] == 1.0
    W = np.random.default_rng(14).uniform(-1, 1, (3, 40))
    want = np.linalg.solve(Zw, np.array(f(list(Zw @ W))))
    np.testing.assert_allclose(np.array(g(list(W))), want, rtol=1e-10, atol=1e-14)


def test_coefficients_that_do_not_match_the_monomials_are_refused():
    """One coefficient fewer than monomials: an error, not a V silently cut
    to the first terms (face_minimum, annulus_certificate and search_V's
    result all go through the same pairing)."""
    mons = sos_gyro._even_monomials(2)
    coef = _unit_quadratic(mons)
    with pytest.raises(ValueError, match="zip"):
        sos_gyro.face_minimum(coef[:-1], mons)
    with pytest.raises(ValueError, match="zip"):
        sos_gyro.annulus_certificate(
            _linear((-1.0, -1.0, -1.0)), np.zeros(3), coef, mons[:-1], level=1.0, inner=0.5
        )
    w = [Variable(f"w{i}") for i in range(3)]
    with pytest.raises(ValueError, match="zip"):
        sos_gyro._poly(list(coef) + [1.0], mons, w, Variables(w))


def test_even_monomials_stop_at_the_degree_asked():
    """The even degrees 2, 4, ... up to ``degree``: an odd degree adds none."""
    for degree, degrees in ((2, {2}), (3, {2}), (4, {2, 4}), (5, {2, 4})):
        assert {sum(m) for m in sos_gyro._even_monomials(degree)} == degrees


class _Designed:
    """A generator whose draws are given: ``rounds`` arrays, counted."""

    def __init__(self, rounds):
        self.rounds, self.calls = list(rounds), 0

    def uniform(self, low, high, size):
        self.calls += 1
        out = self.rounds.pop(0)
        assert out.shape == size
        return out


def test_sample_set_keeps_the_level_sets_boundary_and_stops_when_it_has_m():
    """{V <= level} is closed: points with V exactly at the level are in it.
    A first draw of 4 m points of which exactly m are in is enough: no second
    draw."""
    mons = sos_gyro._even_monomials(2)
    coef = _unit_quadratic(mons)
    m = 3
    W = np.zeros((3, 4 * m))
    W[0, :m] = [0.5, -0.5, 0.0]
    W[1, :m] = [0.0, 0.0, 0.5]  # V = 0.25 exactly (binary fractions) at the first three
    W[:, m:] = 0.9  # V = 2.43 at the rest
    rng = _Designed([W, np.zeros((3, 4 * m))])
    got = sos_gyro.sample_set(coef, mons, 0.25, m, rng)
    np.testing.assert_array_equal(got, W[:, :m])
    assert rng.calls == 1


def test_a_level_below_the_slice_grid_certifies_no_half_width(monkeypatch):
    """The slice is searched on rays in steps of 1/400 of the box: a level
    set smaller than the first step holds no grid point but the upright,
    so the certified half-widths are 0, not the first step outside the set."""
    _Stand(monkeypatch, margins={0.1: 0.3}, face=1e-6)
    # too small a set to sample by rejection: the validation starts at the upright
    monkeypatch.setattr(sos_gyro, "sample_set", lambda coef, mons, level, m, rng: np.zeros((3, m)))
    out = sos_gyro.gyro_certificate(CFG, inner_fractions=(0.1,), samples=5)
    assert out["certified"] and out["level"] < 0.0025**2
    assert out["certified_roll_halfwidth_deg"] == 0.0 and out["certified_roll_rate_halfwidth_deg_s"] == 0.0


def test_V_values_at_integer_points_are_the_float_values():
    """Integer points are evaluated in floating point: w1 = 60000 gives
    w1^4 = 1.296e19, past int64."""
    mons = [(4, 0, 0), (0, 0, 2)]
    got = sos_gyro.V_values(np.array([1.0, 1.0]), mons, np.array([[60_000], [0], [3]]))
    np.testing.assert_allclose(got, [60_000.0**4 + 9.0], rtol=1e-15)


def _face_for_level(level):
    """The face bound whose level 0.999 * face is ``level`` to the last bit."""
    face = level / 0.999
    while 0.999 * face != level:
        face = np.nextafter(face, np.inf if 0.999 * face < level else -np.inf)
    return face


def test_omega_is_closed_in_the_slice_and_in_the_validation(monkeypatch):
    """Omega = {V <= level} in the box |w_i| <= 1 is a closed set: a slice
    grid point with V exactly at the level is in it (V = |w|^2 at level 1/4:
    the ray along roll reaches w_1 = 1/2, the grid's 200th step, exactly),
    and so are end states with V exactly at the level or on a face of the box."""
    field = sos_gyro.gyro_box_field(
        CFG,
        roll_halfwidth=math.radians(sos_gyro.ROLL_HALFWIDTH_DEG),
        pivot_error_max=sos_gyro.PIVOT_ERROR_MAX,
    )
    for face, ends in (
        (_face_for_level(0.25), [[0.5], [0.0], [0.0]]),
        (2.0, [[1.0, 0.0], [0.0, -1.0], [0.0, 0.0]]),
    ):

        def final(x0, ends=np.array(ends)):
            fin = np.zeros((9, x0.shape[1]))
            fin[[6, 7, 8]] = field.to_state(ends)
            return fin

        _Stand(monkeypatch, margins={0.1: 0.3}, final=final, face=face)
        out = sos_gyro.gyro_certificate(CFG, inner_fractions=(0.1,), samples=len(ends[0]))
        assert out["left_set"] == 0 and out["validation_failures"] == 0
    _Stand(monkeypatch, margins={0.1: 0.3}, face=_face_for_level(0.25))
    out = sos_gyro.gyro_certificate(CFG, inner_fractions=(0.1,), samples=1)
    assert out["level"] == 0.25
    assert out["certified_roll_halfwidth_deg"] == pytest.approx(0.5 * sos_gyro.ROLL_HALFWIDTH_DEG, rel=1e-12)


class _CostRecorder:
    """Clarabel, recording each program's optimal cost (-eps)."""

    def __init__(self):
        self.costs = []

    def Solve(self, prog):
        from pydrake.solvers import ClarabelSolver

        result = ClarabelSolver().Solve(prog)
        self.costs.append(result.get_optimal_cost())
        return result


def _odd_coupled_field():
    """An odd cubic field with coupling (each term of degree 1 or 3) whose
    sign patterns differ: a lopsided remainder M makes each pattern's
    margin its own, and the mirror pairs equal."""
    return _field(
        {
            (0, (1, 0, 0)): -1.0,
            (0, (0, 1, 0)): 0.4,
            (1, (1, 0, 0)): -0.7,
            (1, (0, 1, 0)): -1.2,
            (2, (0, 0, 1)): -0.9,
            (2, (1, 0, 0)): 0.3,
            (0, (1, 2, 0)): 0.2,
            (1, (0, 1, 2)): -0.3,
            (2, (2, 0, 1)): 0.25,
        }  # fmt: skip
    )


def test_the_mirror_sign_patterns_of_an_odd_field_have_the_same_margin():
    """For an odd T and an even V the program of sigma and that of -sigma
    (w -> -w) have the same optimum: all 8 solved, pattern k and 7 - k agree;
    with the symmetry (the default) only the 4 with sigma_1 = +1 are solved
    and the margin is the same least one."""
    mons = sos_gyro._even_monomials(2)
    coef = _unit_quadratic(mons) + np.array([0.2 if m == (1, 1, 0) else 0.0 for m in mons])
    T, M = _odd_coupled_field(), np.array([0.3, 0.05, 0.15])
    full = _CostRecorder()
    eps8 = sos_gyro.annulus_certificate(
        T, M, coef, mons, level=0.8, inner=0.2, solver=full, use_symmetry=False
    )
    assert len(full.costs) == 8
    costs = np.array(full.costs)
    assert np.ptp(costs) > 1e-3  # the patterns differ ...
    np.testing.assert_allclose(costs, costs[::-1], rtol=1e-5, atol=1e-7)  # ... in mirror pairs
    half = _CostRecorder()
    eps4 = sos_gyro.annulus_certificate(T, M, coef, mons, level=0.8, inner=0.2, solver=half)
    assert len(half.costs) == 4
    assert eps4 == pytest.approx(eps8, rel=1e-5, abs=1e-7) and eps8 == pytest.approx(-costs.max(), rel=1e-9)


class _CountingSolver:
    """Solves nothing: counts the programs and reports eps = 0 for each."""

    def __init__(self):
        self.calls = 0

    def Solve(self, prog):
        self.calls += 1
        return SimpleNamespace(is_success=lambda: True, GetSolution=lambda v: 0.0)


def test_a_field_or_V_that_is_not_odd_or_even_solves_all_8_patterns():
    """One even-degree term in T, or one odd-degree term in V, and the
    symmetry no longer holds: all 8 programs are posed (4 for the odd field
    and even V)."""
    mons = sos_gyro._even_monomials(2)
    coef = _unit_quadratic(mons)
    exps, T = _odd_coupled_field()

    def count(T, coef, mons):
        rec = _CountingSolver()
        sos_gyro.annulus_certificate(T, np.full(3, 0.1), coef, mons, level=0.8, inner=0.2, solver=rec)
        return rec.calls

    assert count((exps, T), coef, mons) == 4
    T[0, exps.index((0, 2, 0))] = 0.05
    assert count((exps, T), coef, mons) == 8
    assert count(_odd_coupled_field(), [*coef, 0.01], [*mons, (1, 0, 0)]) == 8
    # an odd monomial whose coefficient is exactly 0 keeps V even
    assert count(_odd_coupled_field(), [*coef, 0.0], [*mons, (1, 0, 0)]) == 4

"""SOS certificates (analysis/sos.py): the level step, the V step of the
bilinear alternation and the bound of a command on the set, each checked
against an independent answer (a known region, sampling, simulation)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydrake.solvers import MathematicalProgram
from pydrake.symbolic import Polynomial, Variables

from bikebot_drake.analysis import sos
from bikebot_drake.params import BikebotParams


def _van_der_pol():
    """The reversed Van der Pol oscillator x' = -y, y' = x + (x^2 - 1) y:
    its region of attraction is bounded by an unstable limit cycle."""
    prog = MathematicalProgram()
    z = list(prog.NewIndeterminates(2, "z"))
    zs = Variables(z)
    x, y = z
    f = [Polynomial(-y, zs), Polynomial(x + (x * x - 1) * y, zs)]
    A = np.array([[0.0, -1.0], [1.0, -1.0]])
    return f, z, A


def _vdp_flow(z, t_end=30.0, h=0.01):
    def F(z):
        return np.array([-z[1], z[0] + (z[0] ** 2 - 1) * z[1]])

    with np.errstate(all="ignore"):
        for _ in range(int(t_end / h)):
            k1 = F(z)
            k2 = F(z + h / 2 * k1)
            k3 = F(z + h / 2 * k2)
            k4 = F(z + h * k3)
            z = z + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return z


def test_level_step_finds_the_known_interval():
    """x' = -x + x^3 with V = x^2: the region is |x| < 1, found in one SDP
    (no bisection), the box |x| <= 1.5 not binding."""
    prog = MathematicalProgram()
    x = prog.NewIndeterminates(1, "x")[0]
    f = [Polynomial(-x + x**3, Variables([x]))]
    rho, lam = sos.level_of_V(f, [x], np.array([[1.0 / 1.5**2]]))
    # {x^2 / 2.25 <= rho} = {|x| <= 1.5 sqrt(rho)}
    assert 1.5 * math.sqrt(rho) == pytest.approx(1.0, abs=2e-3)
    assert lam > 0


def test_alternation_keeps_the_van_der_pol_certificate_and_it_holds():
    """The alternation starts from the Lyapunov P's level, every P it keeps
    is certified (the multiplier step finds a margin eps > 0 for it), its
    slice never shrinks, and the set stays an inner estimate: every state
    sampled inside converges, and the set does not reach the limit cycle
    (which crosses x = 0 near |y| = 2.17)."""
    _, z, A = _van_der_pol()
    # scaled states z = x / s: the box |z_i| <= 1 holds the true region
    s = 3.0
    zs_ = Variables(z)
    fs = [Polynomial(-z[1], zs_), Polynomial(z[0] + (s * s * z[0] * z[0] - 1) * z[1], zs_)]
    P0 = sos.quadratic_lyapunov(A)
    rho0, _ = sos.level_of_V(fs, z, P0)
    w0 = min(sos.slice_halfwidths(P0, rho0, (0, 1)))
    P, history = sos.optimise_quadratic_V(fs, z, P0, (0, 1), iterations=4)
    rho = 1.0
    w = min(sos.slice_halfwidths(P, rho, (0, 1)))
    assert min(history[0]["halfwidths"]) == pytest.approx(math.sqrt(0.98) * w0, rel=1e-6)
    assert history[0]["certified"] and history[0]["eps"] > 0
    assert sos.multiplier_step(fs, z, P)[0] > 0
    assert w >= 0.98 * w0  # P0 is scaled 2 % inside its tight level
    zs = sos._sample_ellipsoid(P, rho, 400, np.random.default_rng(0)) * s
    end = _vdp_flow(zs)
    assert np.all(np.isfinite(end)) and np.abs(end).max() < 1e-3
    # an inner estimate: the ellipse's extent along y stays inside the cycle's 2.17
    assert sos.slice_halfwidths(P, rho, (0, 1))[1] * s < 2.2


def test_bound_on_set_is_an_upper_bound_close_to_the_sampled_maximum():
    """max of c = x^3 + x y over {z'Pz <= 1}: the SOS bound is above every
    sampled value and within a few percent of the largest."""
    prog = MathematicalProgram()
    z = list(prog.NewIndeterminates(2, "z"))
    zs = Variables(z)
    c = Polynomial(z[0] ** 3 + z[0] * z[1], zs)
    P = np.array([[2.0, 0.3], [0.3, 1.0]])
    gamma, sigma = sos.bound_on_set(c, z, P, 1.0)
    th = np.linspace(0, 2 * np.pi, 20001)
    u = np.array([np.cos(th), np.sin(th)])
    edge = u / np.sqrt(np.einsum("im,ij,jm->m", u, P, u))
    vals = edge[0] ** 3 + edge[0] * edge[1]
    inside = sos._sample_ellipsoid(P, 1.0, 2000, np.random.default_rng(1))
    assert gamma >= vals.max() - 1e-6
    assert gamma >= (inside[0] ** 3 + inside[0] * inside[1]).max()
    assert gamma <= 1.05 * vals.max()
    assert sigma is not None


def test_samples_lie_in_the_ellipsoid():
    P = np.array([[3.0, 1.0, 0.0], [1.0, 2.0, 0.5], [0.0, 0.5, 1.0]])
    Z = sos._sample_ellipsoid(P, 0.5, 1000, np.random.default_rng(2))
    v = np.einsum("im,ij,jm->m", Z, P, Z)
    assert v.max() <= 0.5 + 1e-12 and v.max() > 0.45


@pytest.mark.slow
def test_roa_sos_writes_validated_certificates(tmp_path):
    """`bikebot roa --sos --sos-model fitted` at one speed, with no V step
    and few validation samples (the small configuration): the fitted
    model's set, labelled not a certificate, is
    nonempty, its steering-rate command bound is below the limit, every
    state sampled inside recovers on the true 100 Hz loop, and the
    scenario estimate's level is not below the certified one."""
    import json

    from bikebot_drake import cli

    out = tmp_path / "roa"
    rc = cli.main(
        ["roa", "--speeds", "2.0", "--grid", "5", "--horizon", "2", "--check", "0", "--jobs", "1",
         "--scheduler", "in-process", "--sos", "--sos-model", "fitted", "--sos-iterations", "0",
         "--sos-samples", "100",
         "--sos-scenario", "100",
         "--out", str(out), "--json", str(tmp_path / "roa.json")]
    )  # fmt: skip
    assert rc == 0
    summary = json.loads((tmp_path / "roa.json").read_text())
    (row,) = summary["speeds"]
    cert = row["certificate"]
    assert row["certified_rho"] is None and row["fitted_rho_not_a_certificate"] == 1.0
    assert cert["model_kind"] == "fitted" and cert["is_certificate"] is False
    assert cert["validation_samples"] == 100 and cert["validation_failures"] == 0
    assert cert["certified_roll_halfwidth_deg"] > 0.05
    assert 0 < cert["certified_area_fraction"] < 1
    assert cert["history"][0]["limit_bounds"][0] < BikebotParams().steer_rate_max
    assert cert["certificate_seconds"] > 0
    # the full-state scenario set: no failure inside the certified set, so it contains the certificate's slice
    sc = cert["scenario"]
    assert sc["samples"] == 100 and sc["check_samples"] == 100
    assert 1.0 <= sc["level"] <= sc["level_max"]
    assert sc["roll_halfwidth_deg"] >= cert["certified_roll_halfwidth_deg"] * (1 - 1e-9)
    assert sc["check_failures"] / 100 <= sc["check_failure_upper"]


@pytest.mark.parametrize(
    "args", [["--sos-samples", "0"], ["--sos-iterations", "-1"], ["--sos-scenario", "-5"]]
)
def test_roa_sos_bad_options_exit_nonzero_with_one_line(args, capsys, tmp_path):
    from bikebot_drake import cli

    rc = cli.main(["roa", "--sos", *args, "--out", str(tmp_path)])
    err = capsys.readouterr().err.strip()
    assert rc != 0
    assert len(err.splitlines()) == 1 and "--sos-" in err


# ---------------------------------------------------------------------------
# Taylor models with a rigorous remainder
# ---------------------------------------------------------------------------


def test_interval_operations_enclose_every_point_value():
    """Each operation of two random intervals contains the operation of any
    two points in them (the libm functions included), and a comparison that
    holds for part of the intervals refuses to pick a branch."""
    rng = np.random.default_rng(3)
    Iv = sos.Interval
    for _ in range(300):
        a, b = np.sort(rng.uniform(-4, 4, 2))
        c, d = np.sort(rng.uniform(0.2, 3, 2))
        X, Y = Iv(a, b), Iv(c, d)
        x, y = rng.uniform(a, b, 50), rng.uniform(c, d, 50)
        for out, val in [
            (X + Y, x + y), (X - Y, x - y), (X * Y, x * y), (X / Y, x / y),
            (Y / X if a * b > 0 else Y, y / x if a * b > 0 else y),
            (np.sin(X), np.sin(x)), (np.cos(X), np.cos(x)), (np.arctan(X), np.arctan(x)),
            (np.sqrt(Y), np.sqrt(y)),
            (X**2, x**2), (X**3, x**3), (abs(X), np.abs(x)), (1.5 - X, 1.5 - x),
        ]:  # fmt: skip
            assert out.lo <= val.min() and val.max() <= out.hi
    # a point interval at 0 and across the extrema
    assert np.sin(Iv(0.0)).lo <= 0.0 <= np.sin(Iv(0.0)).hi
    assert np.sin(Iv(1.0, 2.0)).hi >= 1.0 and np.cos(Iv(3.0, 3.5)).lo <= -1.0
    assert (Iv(0.0, 1.0) < Iv(2.0, 3.0)) is True and (Iv(0.0, 1.0) > 2.0) is False
    with pytest.raises(sos.UndecidedGuardError):
        _ = Iv(0.0, 1.0) < 0.5
    assert isinstance(1.0 / Iv(-1.0, 1.0), sos._Poison)  # no enclosure: poisons what depends on it


def _mixed_field(z):
    x, y, w = z
    return [y * np.cos(x) + np.arctan(x * w), -np.sin(x) - y + x * y * w, np.tan(w) * (1 + y) / (2 + x) - w]


def test_taylor_polynomials_are_the_series_by_hand():
    """The Taylor polynomials from jets along directions against the series
    written out by hand: y cos x + atan(x w) = y + x w - x^2 y / 2 + O(4),
    -sin x - y + x y w = -x - y + x^3 / 6 + x y w + O(5), and
    tan(w)(1 + y)/(2 + x) - w = -w / 2 - x w / 4 + y w / 2 + x^2 w / 8 - x y w / 4 + w^3 / 6 + O(4)."""
    exps, coef, resid = sos.taylor_polynomials(_mixed_field, 3, 3)
    want = [
        {(0, 1, 0): 1.0, (1, 0, 1): 1.0, (2, 1, 0): -0.5},
        {(1, 0, 0): -1.0, (0, 1, 0): -1.0, (3, 0, 0): 1 / 6, (1, 1, 1): 1.0},
        {
            (0, 0, 1): -0.5,
            (1, 0, 1): -0.25,
            (0, 1, 1): 0.5,
            (2, 0, 1): 0.125,
            (1, 1, 1): -0.25,
            (0, 0, 3): 1 / 6,
        },
    ]
    for i in range(3):
        expect = np.array([want[i].get(e, 0.0) for e in exps])
        np.testing.assert_allclose(coef[i], expect, atol=1e-10)
    assert resid < 1e-10


def test_remainder_bound_bounds_the_true_field_and_is_not_vacuous():
    """|f - T| at 4000 random points of the box is below M ||z/h||_inf^4,
    and within a factor 100 of it somewhere (the bound is not vacuous)."""
    h = np.array([0.4, 0.5, 0.3])
    exps, coef, _ = sos.taylor_polynomials(_mixed_field, 3, 3)
    M = sos.taylor_remainder_bound(_mixed_field, 3, h, 3)
    Z = np.random.default_rng(4).uniform(-1, 1, (3, 4000)) * h[:, None]
    err = np.abs(np.array(_mixed_field(list(Z))) - sos.evaluate_polynomials(exps, coef, Z))
    bound = M[:, None] * (np.abs(Z / h[:, None]).max(axis=0) ** 4)
    assert np.all(err <= bound)
    assert np.all((err / bound).max(axis=1) > 0.01)


def test_remainder_refuses_a_branch_undecided_on_the_box():
    """A guard inside the box has no Taylor model there; outside it, it does."""
    from bikebot_drake._math import where

    def field(z, c):
        x, y = z
        return [y, where(x > c, -x, -2 * x) - y]

    with pytest.raises(sos.UndecidedGuardError):
        sos.taylor_remainder_bound(lambda z: field(z, 0.1), 2, [0.5, 0.5])
    M = sos.taylor_remainder_bound(lambda z: field(z, 0.9), 2, [0.5, 0.5])
    assert np.all(M < 1e-300)  # a linear field on the box: no remainder (but outward rounding)


def _pendulum(z):
    x, y = z
    return [y, -np.sin(x) - y]


@pytest.mark.parametrize("form", ["quadratic", "quartic", "V"])
def test_rigorous_certificate_of_the_damped_pendulum_holds_for_the_true_field(form):
    """x'' = -sin x - x' with V = z'Pz (A'P + PA = -I), the remainder term
    in either form: the certified level with the remainder is below the
    Taylor polynomial's own (whose extra equilibria are at x = +-sqrt 6, not
    +-pi), the set misses the saddle (pi, 0), dV/dt of the true field is
    negative at 2000 states inside, and they all converge."""
    P = sos.quadratic_lyapunov(np.array([[0.0, 1.0], [-1.0, -1.0]]))
    out = sos.rigorous_level(_pendulum, 2, P, level_max=100.0, form=form)
    poly = sos.rigorous_level(_pendulum, 2, P, level_max=100.0, remainder=False)
    s = out["level"]
    assert 0 < s < poly["level"] and out["eps"] > 0
    assert np.array([math.pi, 0.0]) @ P @ np.array([math.pi, 0.0]) > s
    Z = sos._sample_ellipsoid(P, s, 2000, np.random.default_rng(5))
    F = np.array(_pendulum(list(Z)))
    assert np.all(2 * np.einsum("im,ij,jm->m", Z, P, F) < 0)
    with np.errstate(all="ignore"):
        for _ in range(3000):  # RK4, 30 s
            k1 = np.array(_pendulum(list(Z)))
            k2 = np.array(_pendulum(list(Z + 0.005 * k1)))
            k3 = np.array(_pendulum(list(Z + 0.005 * k2)))
            k4 = np.array(_pendulum(list(Z + 0.01 * k3)))
            Z = Z + 0.01 / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    assert np.abs(Z).max() < 1e-4


def test_scenario_level_stops_at_the_first_failure_and_bounds_the_rest(monkeypatch):
    """With a loop that fails exactly where |roll| > 2 deg (a stand-in for
    simulate_batch, so the answer is known): the scenario level lies between
    the largest failure-free level of V and the sampled range, no state
    below it failed, and the fresh check's failures sit under their bound."""
    from bikebot_drake.analysis import roa
    from bikebot_drake.analysis.roa import RoaConfig

    def fake(cfg, x0):
        return roa.BatchOutcome(np.abs(x0[6]) < math.radians(2.0), *([None] * 5))

    monkeypatch.setattr(roa, "simulate_batch", fake)
    rng = np.random.default_rng(6)
    G = rng.standard_normal((8, 8))
    P = G @ G.T + 8 * np.eye(8)
    scale = np.array([0.3, 0.3, 0.17, 0.6, 0.5, 0.17, math.radians(5), 0.35])
    out = sos.scenario_level(
        RoaConfig(speed=2.0), P, scale, level_max=50.0, samples=3000, check=2000, beta=1e-3
    )
    safe = (2.0 / 5.0) ** 2 / np.linalg.inv(P)[6, 6]  # {V <= safe} keeps |roll| <= 2 deg
    assert 0 < out["failures"] < 3000
    assert safe <= out["level"] < 50.0
    assert (1 - out["eps"]) ** 3000 == pytest.approx(1e-3, rel=1e-9)  # the scenario theorem, d = 1
    assert out["check_failures"] / 2000 <= out["check_failure_upper"] < 1


def test_gyro_law_taylor_model_agrees_with_the_float_loop_and_its_remainder_holds():
    """The diagram's GyroLaw at standstill on jets: its linear part equals
    central differences of the same loop on float batches, and on a box of
    +-0.2 deg roll, +-0.4 deg/s, +-1 deg pivot the interval remainder bounds
    |f - T| of the float loop at 2000 random points."""
    from bikebot_drake.analysis.roa import RoaConfig

    field, _ = sos.gyro_standstill_field(RoaConfig(speed=0.0, controller="gyro"))
    exps, coef, resid = sos.taylor_polynomials(field, 3, 3)
    d = 1e-5
    E = np.eye(3) * d
    J = (np.array(field(list(E))) - np.array(field(list(-E)))) / (2 * d)
    np.testing.assert_allclose(coef[:, :3], J, rtol=1e-6, atol=1e-6)
    assert resid < 1e-10
    h = np.array([0.2, 0.2, 0.2])
    M = sos.taylor_remainder_bound(field, 3, h, 3)
    Z = np.random.default_rng(7).uniform(-1, 1, (3, 2000)) * h[:, None]
    err = np.abs(np.array(field(list(Z)), float) - sos.evaluate_polynomials(exps, coef, Z))
    assert np.all(err <= M[:, None] * np.abs(Z / h[:, None]).max(axis=0) ** 4 + 1e-15)


@pytest.mark.parametrize("h", [0.3, 1.0])
def test_remainder_bound_of_sine_is_the_lagrange_bound_by_hand(h):
    """For sin on |x| <= h the remainder after x - x^3/6 is sin(xi) x^4 / 24
    (Lagrange, xi between 0 and x), whose largest value on the box is
    sin(h) h^4 / 24: the interval jet finds exactly that (and so does not
    lose to overestimation in one dimension)."""
    (M,) = sos.taylor_remainder_bound(lambda z: [np.sin(z[0])], 1, [h], 3)
    assert M == pytest.approx(math.sin(h) * h**4 / 24, rel=1e-9)
    assert M >= math.sin(h) * h**4 / 24


def test_map_figure_draws_the_certified_and_the_scenario_boundaries():
    """The map of a certified item draws both sets, each where its boundary
    says (the scenario's dashed), beside the sampled map."""
    import matplotlib

    matplotlib.use("Agg")
    from bikebot_drake.analysis.roa import RoaConfig, RoaResult
    from bikebot_drake.viz.roa import plot_maps

    cfg = RoaConfig(speed=2.0, grid=5)
    rolls, rates = cfg.axes()
    roa = RoaResult(cfg, rolls, rates, np.ones((5, 5), bool), 1.0, 1.0, 0.0)
    th = np.linspace(0, 2 * np.pi, 9)
    ring = [np.cos(th).tolist(), np.sin(th).tolist()]
    cert = {
        "rho": 1.0,
        "boundary_deg": ring,
        "scenario": {"beta": 1e-3, "boundary_deg": (5 * np.array(ring)).tolist()},
    }
    fig = plot_maps([roa], [cert])
    lines = fig.axes[0].get_lines()
    assert [ln.get_linestyle() for ln in lines] == ["-", "--"]
    assert np.abs(lines[1].get_xdata()).max() == pytest.approx(5.0)
    assert "99.9%" in lines[1].get_label()


def test_rate_field_is_the_lyapunov_rate_and_zero_at_the_gyro_orbits_turning_points():
    """rate_field on a linear field and V = z'Pz is 2 z'P A z (by hand); on
    the gyro's standstill loop with V1 of Appendix C it is <= 0 at random
    states and exactly 0 where the roll rate and the pivot are 0 (V1 is a
    LaSalle function there, not a strict one)."""
    from bikebot_drake.analysis.roa import RoaConfig
    from bikebot_drake.controllers.gyro_laws import orbital_lyapunov

    A = np.array([[0.0, 1.0], [-2.0, -0.5]])
    P = np.array([[3.0, 0.5], [0.5, 1.0]])
    g = sos.rate_field(lambda z: list(A @ np.array(z)), lambda x, y: 3 * x * x + x * y + y**2)
    Z = np.random.default_rng(8).standard_normal((2, 50))
    np.testing.assert_allclose(g(list(Z))[0], 2 * np.einsum("im,ij,jm->m", Z, P, A @ Z), rtol=1e-12)
    cfg = RoaConfig(speed=0.0, controller="gyro")
    f, scale = sos.gyro_standstill_field(cfg)
    r = sos.rate_field(f, lambda *x: orbital_lyapunov(cfg.params, cfg.orbit, *x), scale)
    Z = np.random.default_rng(9).uniform(-1, 1, (3, 2000))
    assert np.all(r(list(Z))[0] <= 0)
    turning = [np.array([0.5, -0.8]), np.zeros(2), np.zeros(2)]
    assert np.all(r(turning)[0] == 0.0)

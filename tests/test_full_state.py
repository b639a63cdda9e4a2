"""The full-state scenario estimate (analysis/full_state.py, `bikebot roa
--full-state`): the bound's arithmetic against the binomial tail, the
search on loops whose region is known, its guarantee over many seeds, the
shapes, the study's JSON, and bad input refused."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import binom

from bikebot_drake.analysis import full_state as fs
from bikebot_drake.analysis import roa_study
from bikebot_drake.analysis.roa import RoaConfig

_EIC = RoaConfig(speed=2.0, horizon=2.0)
_ONES = np.ones(8)


@pytest.mark.parametrize("n, beta", [(1, 0.5), (59, 0.05), (3000, 1e-3), (10_000, 1e-6)])
def test_zero_failure_eps_is_the_binomial_tail_at_zero(n, beta):
    eps = fs.zero_failure_eps(n, beta)
    # P(no failure among n | p = eps) = beta, by scipy's binomial
    assert binom.pmf(0, n, eps) == pytest.approx(beta, rel=1e-9)
    assert binom.pmf(0, n, eps * 1.001) < beta  # and any larger p is rejected
    assert eps <= math.log(1 / beta) / n  # the textbook N >= ln(1/beta)/eps
    # the least N for that eps is n itself, and N = ln(1/beta)/eps is enough
    assert fs.samples_needed(eps, beta) == n
    assert binom.pmf(0, n - 1, eps) > beta if n > 1 else True
    e2 = math.log(1 / beta) / n
    assert binom.pmf(0, fs.samples_needed(e2, beta), e2) <= beta
    assert fs.samples_needed(e2, beta) <= n


def test_a_loop_that_always_recovers_gives_the_top_in_one_level():
    out = fs.full_state_scale(_EIC, fs.box_shape(_EIC, _ONES), samples=50, r_max=3.0,
                              recovers=lambda X: np.ones(X.shape[1], bool))  # fmt: skip
    assert out["scale"] == 3.0 and len(out["levels"]) == 1 and out["simulated"] == 50
    # the union bound is over every level the search could have tested
    assert out["levels_max"] == 11
    assert binom.pmf(0, 50, out["eps"]) * 11 == pytest.approx(1e-3, rel=1e-9)


def test_a_loop_failing_outside_a_box_is_resolved_below_it():
    rho, steps, r_max = 0.37, 10, 1.0
    out = fs.full_state_scale(_EIC, fs.box_shape(_EIC, _ONES), samples=200, r_max=r_max, steps=steps,
                              recovers=lambda X: np.abs(X).max(axis=0) <= rho)  # fmt: skip
    assert rho - r_max / 2**steps <= out["scale"] <= rho
    assert len(out["levels"]) == steps + 1
    assert all((lv["failures"] == 0) == (lv["r"] <= rho) for lv in out["levels"])


def test_the_true_loop_recovers_near_the_upright_and_not_past_the_fall_angle():
    """On the true 100 Hz batch: a box of 1/50 the Taylor model's scale
    (0.1 deg of roll) recovers whole; one with 45 deg of roll cannot pass
    above 30/45 of it (|roll| > 30 deg is a fall by the criterion)."""
    small = fs.full_state_scale(_EIC, fs.box_shape(_EIC), samples=40, r_max=0.02, steps=2)
    assert small["scale"] == 0.02 and small["levels"] == [
        {"r": 0.02, "failures": 0, "rejected_past_stops": 0}
    ]
    h = np.array(fs.box_shape(_EIC).halfwidths)
    h[6] = math.radians(45.0)
    wide = fs.full_state_scale(_EIC, fs.box_shape(_EIC, h), samples=40, r_max=1.0, steps=2)
    assert wide["levels"][0]["failures"] > 0
    assert wide["scale"] < 30.0 / 45.0
    again = fs.full_state_scale(_EIC, fs.box_shape(_EIC, h), samples=40, r_max=1.0, steps=2)
    assert again["levels"] == wide["levels"]  # the same seed: the same states, the same r*


def test_the_same_seed_gives_the_same_search_and_another_seed_other_states():
    def rec(X):  # a region with a ragged edge: fails where a mix of coordinates is large
        return np.sin(7 * X[0]) + X[1] ** 2 + X[6] < 0.6

    shape = fs.box_shape(_EIC, _ONES)
    a, b = (fs.full_state_scale(_EIC, shape, samples=100, steps=6, recovers=rec) for _ in range(2))
    c = fs.full_state_scale(_EIC, shape, samples=100, steps=6, recovers=rec, seed=1)
    assert a["levels"] == b["levels"] and a["scale"] == b["scale"]
    assert [lv["failures"] for lv in a["levels"]] != [lv["failures"] for lv in c["levels"]]


def test_the_statement_holds_over_many_seeds():
    """The claim: with confidence 1 - beta, P(a state uniform in r* S fails)
    <= eps. A loop failing where x_0 > rho has, in the box r S, the exact
    failed fraction max(0, (r - rho) / (2 r)); over 400 seeds the share of
    runs whose r* has a larger failed fraction than eps stays below beta."""
    rho, beta = 0.5, 0.2
    shape = fs.box_shape(_EIC, _ONES)
    bad = 0
    for seed in range(400):
        out = fs.full_state_scale(_EIC, shape, samples=10, beta=beta, r_max=1.0, steps=3, seed=seed,
                                  recovers=lambda X: X[0] <= rho)  # fmt: skip
        r = out["scale"]
        bad += r > 0 and max(0.0, (r - rho) / (2 * r)) > out["eps"]
    assert bad / 400 <= beta


def test_the_certificate_shapes_sample_inside_their_sets():
    rng = np.random.default_rng(0)
    P = np.diag([1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0])
    P[6, 7] = P[7, 6] = 2.0
    scale = np.linspace(0.1, 0.8, 8)
    cert = {"certified": True, "P": P.tolist(), "level": 0.01, "scale": scale.tolist()}
    shape = fs.certificate_shape(_EIC, cert)
    X = shape.sample(4000, rng)
    Z = X / scale[:, None]
    assert np.einsum("im,ij,jm->m", Z, P, Z).max() <= 0.01 * (1 + 1e-12)
    assert np.all(np.abs(X).max(axis=1) <= np.array(shape.halfwidths) * (1 + 1e-12))
    assert np.all(np.abs(X).max(axis=1) >= 0.8 * np.array(shape.halfwidths))  # reaches its extents
    gyro = RoaConfig(speed=0.0, controller="gyro")
    mons = [(2, 0, 0), (0, 2, 0), (0, 0, 2)]
    gcert = {"certified": True, "V_coefficients": [1.0, 1.0, 1.0], "V_monomials": mons, "level": 0.5,
             "box": {"roll_halfwidth_deg": 0.1, "pivot_error_max_rad": 0.01}}  # fmt: skip
    gs = fs.certificate_shape(gyro, gcert)
    from bikebot_drake.analysis import sos_gyro

    field = sos_gyro.gyro_box_field(gyro, roll_halfwidth=math.radians(0.1), pivot_error_max=0.01)
    W = field.to_w(gs.sample(2000, rng))
    assert (W**2).sum(axis=0).max() <= 0.5 * (1 + 1e-9)
    assert abs(gs.halfwidths[0] - math.radians(0.1)) < 1e-15
    with pytest.raises(ValueError, match="^certificate: not certified"):
        fs.certificate_shape(_EIC, {"certified": False})


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"samples": 0}, "samples 0"),
        ({"samples": 2.5}, "samples 2.5"),
        ({"beta": 0.0}, "beta 0.0"),
        ({"beta": 1.0}, "beta 1.0"),
        ({"r_max": -1.0}, "r_max -1.0"),
        ({"r_max": math.nan}, "r_max nan"),
        ({"steps": -1}, "steps -1"),
        ({"steps": 31}, "steps 31"),
        ({"seed": -2}, "seed -2"),
    ],
)
def test_bad_arguments_give_one_line_naming_the_field_and_value(kwargs, field):
    with pytest.raises(ValueError) as e:
        fs.full_state_scale(_EIC, fs.box_shape(_EIC, _ONES), recovers=lambda X: None, **kwargs)
    assert str(e.value).startswith(field) and "\n" not in str(e.value)


def test_bad_shapes_and_bound_inputs_are_refused():
    with pytest.raises(ValueError, match=r"^halfwidths \[1.0, 1.0\]: must be 8 finite"):
        fs.box_shape(_EIC, [1.0, 1.0])
    with pytest.raises(ValueError, match=r"^halfwidths .*: must be 3 finite"):
        fs.box_shape(RoaConfig(speed=0.0, controller="gyro"), [1.0, -1.0, 1.0])
    with pytest.raises(ValueError, match="^shape 'box': must be a Shape of the gyro loop"):
        fs.full_state_scale(RoaConfig(speed=0.0, controller="gyro"), fs.box_shape(_EIC, _ONES))
    with pytest.raises(ValueError, match="^eps 0: must be"):
        fs.samples_needed(0, 0.1)
    with pytest.raises(ValueError, match="^beta 2: must be"):
        fs.zero_failure_eps(10, 2)


_ROA = ["roa", "--speeds", "2.0", "--grid", "3", "--horizon", "0.5", "--check", "0", "--jobs", "1",
        "--scheduler", "in-process"]  # fmt: skip


@pytest.mark.parametrize(
    "args, option",
    [
        (["--full-state", "-1"], "--full-state"),
        (["--full-state", "10", "--confidence", "1.5"], "--confidence"),
        (["--full-state", "10", "--confidence", "0"], "--confidence"),
        (["--full-state", "10", "--full-state-shape", "ball"], "--full-state-shape"),
        (["--full-state", "10", "--full-state-shape", "certificate"], "--full-state-shape"),  # needs --sos
        (["--full-state", "10", "--full-state-max", "0"], "--full-state-max"),
        (["--full-state", "10", "--full-state-max", "inf"], "--full-state-max"),
        (["--full-state", "10", "--full-state-steps", "31"], "--full-state-steps"),
        (["--full-state", "10", "--full-state-seed", "-1"], "--full-state-seed"),
    ],
)
def test_bad_options_exit_2_naming_the_option(args, option, capsys, tmp_path):
    from bikebot_drake import cli

    rc = cli.main([*_ROA, *args, "--out", str(tmp_path)])
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert len(err.splitlines()) == 1 and option in err
    assert not (tmp_path / "items").exists()


def test_roa_writes_the_full_state_keys_and_resumes_them(tmp_path):
    def run(seed=0):
        settings = fs.FullStateSettings(samples=20, confidence=0.99, r_max=0.5, steps=1, seed=seed)
        return roa_study.run_roa_study(tmp_path, speeds=[2.0], grid=3, horizon=0.5, jobs=1,
                                       scheduler="in-process", check=0, full_state=settings, progress=False,
                                       figures=False, announce=lambda _: None)  # fmt: skip

    s = run()
    for row in (s["speeds"][0], s["gyro_standstill"]):
        assert row["full_state_samples"] == 20 and row["full_state_beta"] == pytest.approx(0.01)
        assert row["full_state_eps"] == pytest.approx(fs.zero_failure_eps(20, 0.01 / 2))
        assert row["full_state_scale"] in {lv["r"] for lv in row["full_state"]["levels"]} | {0.0}
        assert "area_deg2_per_s" in row and "certified_rho" in row  # the existing keys stay
    items = sorted(p.name for p in (tmp_path / "items").glob("*.json"))
    again = run()  # the same settings: the stored items
    assert sorted(p.name for p in (tmp_path / "items").glob("*.json")) == items
    assert again["speeds"][0]["full_state"] == s["speeds"][0]["full_state"]
    run(seed=1)
    assert len(list((tmp_path / "items").glob("*.json"))) == len(items) + 2  # another seed: recomputed
    # without --full-state an item's store config has no full_state entry: old stores keep their keys
    assert "full_state" not in roa_study._item_config(_EIC, 0, None)


def test_states_past_the_stops_are_not_drawn():
    """A box reaching past the steering stop (80 deg against 40) is cut at
    it: every state drawn has |steer| <= steer_max, about half are rejected
    at r = 1, and the states inside stay uniform (the mean |steer| is 20 deg)."""
    h = np.ones(8)
    h[5] = math.radians(80.0)
    seen = []

    def rec(X):
        seen.append(X)
        return np.ones(X.shape[1], bool)

    out = fs.full_state_scale(_EIC, fs.box_shape(_EIC, h), samples=4000, r_max=1.0, recovers=rec)
    steer = np.abs(seen[0][5])
    assert steer.max() <= _EIC.params.steer_max and seen[0].shape == (8, 4000)
    assert 0.4 < out["levels"][0]["rejected_past_stops"] / 8000 < 0.6
    assert math.degrees(steer.mean()) == pytest.approx(20.0, abs=1.0)


def test_the_polynomial_ceiling_refuses_what_it_cannot_run():
    """sos_ceiling (docs/roa.md, What binds): the alternation's degree-2
    multipliers cannot take a quintic's degree-6 dV/dt, so degree 5 is
    refused in one line, and an SOS multiplier of odd degree too."""
    from bikebot_drake.analysis import sos_ceiling

    with pytest.raises(ValueError, match="^degree 5: the alternation runs on the Taylor cubic only"):
        sos_ceiling.taylor_ceiling(_EIC, degree=5)
    with pytest.raises(ValueError, match="^iterations -1: must be"):
        sos_ceiling.taylor_ceiling(_EIC, iterations=-1)
    with pytest.raises(ValueError, match="^lam_degree 3: must be an even integer"):
        sos_ceiling.margins_on_model(_EIC, np.eye(8), [1.0], lam_degree=3)


def test_the_model_margin_of_a_linear_field_is_the_lyapunov_equations_and_scales_with_the_level():
    """margins_on_model on a linear Taylor model z' = A z (given as
    ``taylor``): for V = z'Pz / s with A'P + PA = -Q, dV/dt = -z'Qz / s, and
    the multiplier (a constant here, lam_degree 0) must vanish, as the SOS
    polynomial is -lambda at z = 0, so the largest eps is lambda_min(Q) / s
    at every level s; the
    slice's roll half-width is scale x sqrt(s (S^-1)_00), S the slice's
    block of P (by hand, not by slice_halfwidths)."""
    from scipy.linalg import solve_continuous_lyapunov

    from bikebot_drake.analysis import sos, sos_ceiling

    rng = np.random.default_rng(3)
    A = -2.0 * np.eye(8) + 0.2 * rng.standard_normal((8, 8))
    assert np.linalg.eigvals(A).real.max() < 0
    Q = np.diag(np.linspace(1.0, 2.0, 8))
    P = solve_continuous_lyapunov(A.T, -Q)
    exps = sos._exponents(8, 1)
    cols = [int(np.argmax(e)) for e in exps]  # the unit exponent of each column
    coef = np.zeros((9, len(exps)))
    coef[:8] = A[:, cols]
    _, scale = sos.eic_line_field(_EIC)
    rows = sos_ceiling.margins_on_model(_EIC, P, [0.5, 2.0], degree=1, lam_degree=0, taylor=(exps, coef, 0.0))
    S = P[np.ix_([6, 7], [6, 7])]
    for row, s in zip(rows, (0.5, 2.0), strict=True):
        assert row["level"] == s
        assert row["eps"] == pytest.approx(1.0 / s, rel=1e-3)  # lambda_min(Q) = 1
        roll = math.degrees(scale[6] * math.sqrt(s * np.linalg.inv(S)[0, 0]))
        assert row["roll_halfwidth_deg"] == pytest.approx(roll, rel=1e-12)


def test_the_study_refuses_the_certificates_shape_without_a_certificate(tmp_path):
    # the API's refusal, the one the command's --full-state-shape case above also reaches
    with pytest.raises(ValueError, match=r"^--full-state-shape 'certificate': needs --sos"):
        roa_study.run_roa_study(tmp_path, speeds=[2.0], full_state={"shape": "certificate"}, progress=False)
    assert not (tmp_path / "items").exists()

"""analysis/reach.py beyond tests/test_reach.py: the feasibility report on
fields whose figures are known by hand (a linear field: exact flow,
Gronwall, zero curvature; a kinked field: a window across its kink is
undecided), the tube's radius step by step against the scalar recursion
written out here, and the command line (`python -m
bikebot_drake.analysis.reach`): bad input refused in one line naming the
argument and its value (exit 2), and its ``cells`` report on a small case
checked cell by cell against the set's own inequality."""

from __future__ import annotations

import json
import math
import time

import numpy as np
import pytest
import scipy.linalg as sl

from bikebot_drake.analysis import reach, sos

A_LIN = np.array([[0.0, 1.0], [-2.0, -1.0]])


def _linear(z):
    x, y = z
    return [A_LIN[0, 0] * x + A_LIN[0, 1] * y, A_LIN[1, 0] * x + A_LIN[1, 1] * y]


def _kinked(z):
    """x'' = -2x - x' - |x - 0.5| / 2 + 1/4: smooth where x != 0.5, the
    equilibrium at 0 with J = [[0, 1], [-1.5, -1]]."""
    x, y = z
    return [y, -2.0 * x - y - 0.5 * np.abs(x - 0.5) + 0.25]


def _mu(A, M):
    L = np.linalg.cholesky(M).T
    B = L @ A @ np.linalg.inv(L)
    return float(np.linalg.eigvalsh(0.5 * (B + B.T))[-1])


def test_feasibility_of_a_linear_field_is_its_exact_flow_and_has_no_curvature():
    """x' = A x: slowest real part -0.5; the contraction metric of fraction b
    has mu_M(A) <= -0.5 b (its defining property); the growth along any path
    is exp(mu_M(A) t) (J constant), largest exp(0) = 1 where mu < 0; the
    entry time is the exact flow's first node inside {z'Pz <= s}; H = 0."""
    P = sos.quadratic_lyapunov(A_LIN)
    Z0 = np.array([[0.8, -0.4], [0.0, 0.3]])
    D, T, every, level = 0.01, 4.0, 2, 0.05
    rep = reach.feasibility(_linear, 2, P, level, Z0, D=D, T=T, every=every, fractions=(0.5, 0.8),
                            point_halfwidths=(1e-3, 0.1), window_starts=(0.0, 1.0),
                            window_nodes=4)  # fmt: skip
    assert rep["slowest_real"] == pytest.approx(-0.5, abs=1e-12)
    assert rep["level"] == level
    assert [r["name"] for r in rep["metrics"]] == [
        "P (the certificate's)", "contraction, beta = 0.5 x 0.500", "contraction, beta = 0.8 x 0.500"
    ]  # fmt: skip
    for row, frac in zip(rep["metrics"], (None, 0.5, 0.8), strict=True):
        M = (
            P
            if frac is None
            else sl.solve_continuous_lyapunov((A_LIN + frac * 0.5 * np.eye(2)).T, -np.eye(2))
        )
        mu = _mu(A_LIN, M)
        assert row["mu_A"] == pytest.approx(mu, rel=1e-9)
        assert row["cond"] == pytest.approx(np.linalg.cond(M), rel=1e-9)
        if frac is not None:
            assert mu <= -frac * 0.5 + 1e-9
        assert row["final_growth"] == pytest.approx([math.exp(mu * T)] * 2, rel=1e-9)
        assert row["max_growth"] == pytest.approx([max(1.0, math.exp(mu * T))] * 2, rel=1e-9)
        assert row["t_max"] == ([0.0] * 2 if mu < 0 else pytest.approx([T] * 2, abs=every * D))
    # the entry time: the first sub-sampled node (every D s) of the exact flow inside the set
    ts = np.arange(0, T + 1e-12, every * D)
    for k in range(2):
        X = np.array([sl.expm(A_LIN * t) @ Z0[:, k] for t in ts])
        inside = np.nonzero(np.einsum("ki,ij,kj->k", X, P, X) <= level)[0]
        assert len(inside) and rep["entry_time"][k] == pytest.approx(ts[inside[0]], abs=1e-12)
        assert rep["entry_time"][k] > 0
    assert [p["halfwidth"] for p in rep["points"]] == [1e-3, 0.1]
    # zero up to the intervals' outward rounding (a few subnormals)
    assert all(p["max_H"] < 1e-300 and p["kappa_P"] < 1e-300 for p in rep["points"])
    assert [(w["t0"], w["t1"]) for w in rep["windows"]] == [
        (0.0, pytest.approx(3 * every * D)), (1.0, pytest.approx(1.0 + 3 * every * D))
    ]  # fmt: skip
    assert all(w["max_H"] < 1e-300 and w["kappa_P"] < 1e-300 for w in rep["windows"])
    # a path that does not get in by T: None
    far = reach.feasibility(_linear, 2, P, 1e-9, Z0[:, :1], D=D, T=0.1, every=1, fractions=(),
                            point_halfwidths=(), window_starts=())  # fmt: skip
    assert far["entry_time"] == [None] and len(far["metrics"]) == 1


def test_feasibility_reports_a_window_across_the_kink_as_undecided_and_the_curvature_where_it_is_not():
    """The kinked field from x = 0.45 (its path stays below the kink at
    0.5): its first window, padded by 0.2, straddles x = 0.5 (undecided);
    the window at 3 s is near 0, on one branch (linear there: H = 0), and
    so is the point box at the start; the slowest eigenvalue is that of
    [[0, 1], [-1.5, -1]] (real part -0.5)."""
    P = sos.quadratic_lyapunov(np.array([[0.0, 1.0], [-1.5, -1.0]]))
    cpu = time.process_time()
    rep = reach.feasibility(_kinked, 2, P, 0.01, np.array([[0.45], [0.0]]), D=0.01, T=4.0, every=1,
                            fractions=(),
                            point_halfwidths=(1e-3,), window_starts=(0.0, 3.0), window_nodes=5,
                            window_pad=0.2)  # fmt: skip
    assert rep["slowest_real"] == pytest.approx(-0.5, abs=1e-12)
    assert rep["windows"][0]["undecided"].startswith("a guard of the field is undecided on the box")
    assert "max_H" not in rep["windows"][0]
    assert 0 <= rep["cpu_seconds"] <= time.process_time() - cpu
    assert rep["windows"][1]["max_H"] < 1e-300 and "undecided" not in rep["windows"][1]
    assert rep["points"][0]["max_H"] < 1e-300


def test_point_jacobians_refuse_points_on_both_sides_of_a_kink_and_agree_with_the_branch_on_one():
    """The batch of points shares its guards: points either side of the
    kink give the guard's error (it was a TypeError from the poisoned
    object array before), points on one side the branch's J by hand."""
    with pytest.raises(sos.UndecidedGuardError, match="differs between the points"):
        reach.point_jacobians(_kinked, 2, np.array([[0.4, 0.6], [0.0, 0.0]]))
    J = reach.point_jacobians(_kinked, 2, np.array([[0.4, 0.1], [0.3, -1.0]]))
    assert np.array_equal(J, np.broadcast_to([[0.0, 1.0], [-1.5, -1.0]], (2, 2, 2)))
    J = reach.point_jacobians(_kinked, 2, np.array([[0.7], [0.3]]))
    assert np.array_equal(J[0], [[0.0, 1.0], [-2.5, -1.0]])


def test_feasibility_curvature_of_the_pendulum_encloses_the_true_second_derivative():
    """x'' = -sin x - x' shifted to have J(0) Hurwitz: the only second
    derivative is d2/dx2 of -sin x = sin x, so on a box of half-width w
    about x0 the bound is at least the largest |sin| there and, for small
    w, close to it; kappa follows hessian_kappa."""

    def pend(z):
        x, y = z
        return [y, -np.sin(x) - y]

    P = sos.quadratic_lyapunov(np.array([[0.0, 1.0], [-1.0, -1.0]]))
    x0 = 2.0  # past pi/2: the largest |sin| on [x0 - w, x0 + w] is at x0 - w
    rep = reach.feasibility(pend, 2, P, 0.01, np.array([[x0], [0.0]]), D=0.01, T=0.2, every=1, fractions=(),
                            point_halfwidths=(1e-4, 0.3), window_starts=(), window_nodes=3)  # fmt: skip
    small, wide = rep["points"]
    assert math.sin(x0 - 1e-4) <= small["max_H"] <= math.sin(x0 - 1e-4) + 1e-6
    assert wide["max_H"] >= math.sin(x0 - 0.3) and wide["max_H"] > small["max_H"]
    Hb = np.zeros((2, 2, 2))
    Hb[1, 0, 0] = small["max_H"]
    # the off-diagonal entries are intervals of width ~1e-4 about 0, not 0
    assert small["kappa_P"] == pytest.approx(reach.hessian_kappa(Hb, P, 2), rel=1e-3)


def test_feasibility_in_three_states_has_the_largest_log_norm_and_refuses_a_zero_eigenvalue():
    """x' = A x in 3 states, M = P and a contraction metric: mu_M(A) is the
    largest eigenvalue of the symmetric part of L A L^-1 (by hand); a field
    whose J(0) has an eigenvalue 0 is refused (not Hurwitz)."""
    A = np.array([[-1.0, 2.0, 0.0], [-2.0, -1.0, 0.5], [0.0, 0.0, -3.0]])

    def lin(z):
        return [sum(A[i, j] * z[j] for j in range(3)) for i in range(3)]

    P = sos.quadratic_lyapunov(A)
    rep = reach.feasibility(lin, 3, P, 0.1, np.ones((3, 1)), D=0.01, T=0.1, every=1, fractions=(0.5,),
                            point_halfwidths=(), window_starts=())  # fmt: skip
    M = sl.solve_continuous_lyapunov((A + 0.5 * 1.0 * np.eye(3)).T, -np.eye(3))
    assert [r["mu_A"] for r in rep["metrics"]] == pytest.approx([_mu(A, P), _mu(A, M)], rel=1e-9)
    assert rep["slowest_real"] == pytest.approx(-1.0)
    with pytest.raises(ValueError, match="^the field's Jacobian at 0 has an eigenvalue of real part 0 >= 0"):
        reach.feasibility(lambda z: [z[1], -z[1]], 2, np.eye(2), 0.1, np.ones((2, 1)), T=0.05, fractions=(),
                          point_halfwidths=(), window_starts=())  # fmt: skip


def test_a_metric_must_be_a_square_symmetric_positive_definite_matrix_and_a_field_callable():
    for M in (np.ones((2, 3)), np.ones(2), np.array([[2.0, 1.0], [0.0, 2.0]])):
        with pytest.raises(ValueError) as e:
            reach._sqrtm_factor(M)
        assert str(e.value) == f"metric M of shape {M.shape}: must be a symmetric positive definite matrix"
    with pytest.raises(ValueError, match="^metric M: must be symmetric positive definite$"):
        reach._sqrtm_factor(np.array([[1.0, 2.0], [2.0, 1.0]]))
    with pytest.raises(
        ValueError, match=r"^field 3: must be callable field\(z\) -> list of >= n components$"
    ):
        reach.reach_tubes(
            3, 2, np.zeros((2, 1)), 0.1, np.eye(2), P=np.eye(2), level=0.1, boxes=[], D=0.01, T=0.1
        )


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"level": 0.0}, "^level 0.0: must be a finite number > 0"),
        ({"level": math.inf}, "^level inf: must be"),
        ({"Z0": np.zeros((3, 1))}, r"^Z0 of shape \(3, 1\): must be finite"),
        ({"Z0": np.zeros((2, 0))}, r"^Z0 of shape \(2, 0\)"),
        ({"Z0": np.full((2, 1), np.nan)}, r"^Z0 of shape \(2, 1\)"),
        ({"P": -np.eye(2)}, "^metric M: must be symmetric positive definite"),
        (
            {"field": lambda z: [z[1], z[0]]},
            "^the field's Jacobian at 0 has an eigenvalue of real part 1 >= 0",
        ),
    ],
)
def test_feasibility_refuses_bad_input_in_one_line(kwargs, message):
    args = {"field": _linear, "P": np.eye(2), "level": 0.1, "Z0": np.ones((2, 1))} | kwargs
    with pytest.raises(ValueError, match=message) as e:
        reach.feasibility(args["field"], 2, args["P"], args["level"], args["Z0"], T=0.05, fractions=(),
                          point_halfwidths=(), window_starts=())  # fmt: skip
    assert "\n" not in str(e.value)


def test_the_tube_radius_follows_the_scalar_recursion_written_out():
    """One cell of x' = A x, M = I, two steps: r_{k+1} = (r_k e^{aD} + b D
    (e^{aD} - 1)/(aD)) (1 + 1e-9) with a = mu_I(A) (H = 0) and b the
    Hermite defect's ||.|| (from hermite_defect_bound itself: the defect of
    RK4's own step), computed here step by step."""
    D, r0 = 0.05, 0.01
    c = np.array([[0.3], [0.2]])
    G = np.array([[-2.0, 2.0], [-2.0, 2.0]])
    boxes = [(0.0, 1.0, G, np.abs(A_LIN), np.zeros((2, 2, 2)))]
    res = reach.reach_tubes(_linear, 2, c, r0, np.eye(2), P=np.eye(2), level=1e-12, boxes=boxes, D=D, T=2 * D,
                            record=True)  # fmt: skip
    mu = _mu(A_LIN, np.eye(2))
    y, r = c[:, 0], r0
    for _, Yk, rk in res.history[1:]:
        y1 = reach.rk4_step(_linear, 2, y[:, None], D)[:, 0]
        f0, f1 = A_LIN @ y, A_LIN @ y1
        margin = reach.FLOAT_MARGIN * (1 + np.maximum(np.abs(f0), np.abs(f1)))
        dbar, _ = reach.hermite_defect_bound(y[:, None], y1[:, None], f0[:, None], f1[:, None], D,
                                             np.abs(A_LIN), np.zeros((2, 2, 2)), margin[:, None])  # fmt: skip
        b = np.linalg.norm(dbar[:, 0]) * (1 + reach.FLOAT_MARGIN)
        a = mu + reach.FLOAT_MARGIN * (1 + np.linalg.norm(A_LIN))
        r = (r * math.exp(a * D) + b * D * math.expm1(a * D) / (a * D)) * (1 + reach.FLOAT_MARGIN)
        y = y1
        assert rk[0] == pytest.approx(r, rel=1e-12) and np.allclose(Yk[:, 0], y, rtol=1e-14)
    assert res.reason[0] == "time" and res.stats["steps"] == 2


# ---------------------------------------------------------------------------
# The command line
# ---------------------------------------------------------------------------


def _cert_file(tmp_path, **cert):
    path = tmp_path / "cert.json"
    path.write_text(json.dumps(cert) if not isinstance(cert.get("raw"), str) else cert["raw"])
    return str(path)


_GOOD = {"P": np.eye(8).tolist(), "level": 0.5}


@pytest.mark.parametrize(
    "args, cert, start",
    [
        (["{missing}"], None, "error: CERT.json '{missing}': cannot be read"),
        (["{cert}"], {"raw": "{not json"}, "error: CERT.json '{cert}': not JSON"),
        (
            ["{cert}"],
            {"P": [[1.0]]},
            "error: CERT.json '{cert}': must be an object with the certificate's P and level",
        ),
        (
            ["{cert}"],
            {"raw": '["P", "level"]'},
            "error: CERT.json '{cert}': must be an object with the certificate's P and level",
        ),
        (
            ["{cert}"],
            {"P": [[1.0, 2.0], [2.0, 1.0]], "level": 1.0},
            "error: CERT.json '{cert}': its P must be a symmetric positive definite",
        ),
        (["{cert}"], {"P": "abc", "level": 1.0}, "error: CERT.json '{cert}': its P must be"),
        (
            ["{cert}"],
            {"P": np.eye(3).tolist(), "level": 1.0},
            "error: CERT.json '{cert}': its P is 3 x 3, the EIC's set needs 8 x 8",
        ),
        (
            ["{cert}"],
            {"P": np.eye(8).tolist(), "level": -1.0},
            "error: CERT.json '{cert}': its level -1.0 must be a finite number > 0",
        ),
        (
            ["{cert}"],
            {"P": np.eye(8).tolist(), "level": True},
            "error: CERT.json '{cert}': its level True must be",
        ),
        (["{cert}"], {"P": np.eye(8).tolist(), "level": 0}, "error: CERT.json '{cert}': its level 0 must be"),
        (["{cert}", "cell", "0", "1", "0.1"], _GOOD, "error: 'cell': the second word must be 'cells'"),
        (["{cert}", "cells"], _GOOD, "error: cells: needs FROM TO HALFWIDTH [WINDOW D T], got 0 numbers"),
        (
            ["{cert}", "cells", "0", "1"],
            _GOOD,
            "error: cells: needs FROM TO HALFWIDTH [WINDOW D T], got 2 numbers",
        ),
        (
            ["{cert}", "cells", "0", "1", "0.1", "1", "1", "1", "1"],
            _GOOD,
            "error: cells: needs FROM TO HALFWIDTH [WINDOW D T], got 7 numbers",
        ),
        (["{cert}", "cells", "abc", "1", "0.1"], _GOOD, "error: FROM 'abc': must be a finite number (deg)"),
        (["{cert}", "cells", "0", "nan", "0.1"], _GOOD, "error: TO 'nan': must be a finite number (deg)"),
        (
            ["{cert}", "cells", "0", "1", "-0.1"],
            _GOOD,
            "error: HALFWIDTH '-0.1': must be a finite number > 0 (deg)",
        ),
        (
            ["{cert}", "cells", "0", "1", "0.1", "0"],
            _GOOD,
            "error: WINDOW '0': must be a finite number > 0 (s)",
        ),
        (
            ["{cert}", "cells", "0", "1", "0.1", "0.1", "inf"],
            _GOOD,
            "error: D 'inf': must be a finite number > 0 (s)",
        ),
        (
            ["{cert}", "cells", "0", "1", "0.1", "0.1", "1e-3", "-6"],
            _GOOD,
            "error: T '-6': must be a finite number > 0 (s)",
        ),
        (
            ["{cert}", "cells", "0", "0.05", "0.1"],
            _GOOD,
            "error: TO '0.05': must exceed FROM + HALFWIDTH = 0.1 deg",
        ),
        (
            ["{cert}", "cells", "0", "1", "0.1", "0.1", "0.5", "0.2"],
            _GOOD,
            "error: D '0.5': must be at most T = 0.2 s",
        ),
        (
            ["{cert}", "cells", "0", "1", "0.1", "--validate", "-3"],
            _GOOD,
            "error: --validate '-3': must be an integer >= 0",
        ),
        (
            ["{cert}", "cells", "0", "1", "0.1", "--validate", "2.5"],
            _GOOD,
            "error: --validate '2.5': must be an integer >= 0",
        ),
        (["{cert}", "--speed", "2"], _GOOD, "error: unrecognized arguments: --speed 2 (usage: python -m"),
    ],
)
def test_bad_input_exits_2_with_one_line_naming_the_argument_and_value(args, cert, start, tmp_path, capsys):
    path = _cert_file(tmp_path, **cert) if cert is not None else ""
    missing = str(tmp_path / "none.json")
    argv = [a.format(cert=path, missing=missing) for a in args]
    assert reach.main(argv) == 2
    out = capsys.readouterr()
    assert out.out == ""
    err = out.err.strip()
    assert len(err.splitlines()) == 1
    assert err.startswith(start.format(cert=path, missing=missing))
    if "not JSON" in start:  # with the parser's reason
        assert err.endswith("(Expecting property name enclosed in double quotes: line 1 column 2 (char 1))")


def _eic_lyapunov():
    from bikebot_drake.analysis.roa import RoaConfig

    field, scale = sos.eic_line_field(RoaConfig(speed=2.0))
    A = reach.point_jacobians(field, 8, np.zeros((8, 1)))[0, :8]
    return sos.quadratic_lyapunov(A), scale


def test_the_cells_report_proves_the_cells_inside_the_set_and_not_those_outside():
    """A Lyapunov P of the EIC loop's A at 2 m/s and a level whose slice
    reaches about 0.2 deg of roll; cells of +-0.04 deg, one 1 ms step: a
    cell whose ball (r0 = the largest corner's ||.||_P, by hand here) lies
    in the set, ||c||_P + r0 <= sqrt(s), is proved at once, a cell wholly
    outside, ||c||_P - r0 > sqrt(s), is not; the counts are the cells', and
    the proved cells' states recover on the 100 Hz loop."""
    P, scale = _eic_lyapunov()
    S = np.linalg.inv(np.linalg.inv(P)[6:, 6:])  # the (roll, roll rate) slice's matrix at the others' minimum
    edge = math.radians(0.2) / scale[6]
    level = float(edge**2 * S[0, 0])
    rep = reach.axis_cells_report({"P": P.tolist(), "level": level}, -0.04, 0.44, 0.04, window=1e-3, D=1e-3,
                                  T=1e-3, validate=6)  # fmt: skip
    rolls = np.array(rep["rolls"])
    assert rolls == pytest.approx(np.arange(0.0, 0.44 - 1e-9, 0.08))
    h = np.radians(0.04) / scale[6:8]
    corners = [np.array([a, b]) for a in (-h[0], h[0]) for b in (-h[1], h[1])]
    r0 = max(math.sqrt(x @ P[6:, 6:] @ x) for x in corners)
    assert rep["r0"] == pytest.approx(r0, rel=1e-12)
    c = np.radians(rolls) / scale[6]
    norm = np.sqrt(c**2 * P[6, 6])
    inside, outside = norm + r0 <= math.sqrt(level) * (1 - 1e-8), norm - r0 > math.sqrt(level)
    assert inside.any() and outside.any()
    proved = np.array(rep["proved"])
    assert np.all(proved[inside]) and not np.any(proved[outside])
    assert rep["cells"] == len(rolls) and sum(rep["reasons"].values()) == len(rolls)
    assert rep["reasons"].get("", 0) == proved.sum()  # a proved cell has no reason
    assert rep["proved_cells"] == [(round(r - 0.04, 5), round(r + 0.04, 5)) for r in rolls[proved]]
    assert rep["first_failure"] == 0.0 and rep["windows"] >= 1
    assert rep["validated"] == 6 and rep["validation_failed"] == 0


def test_the_cells_report_counts_what_the_tubes_and_the_loop_return(monkeypatch):
    """With the tubes and the 100 Hz loop stood in for: the report's counts,
    first failure and proved cells are the tubes', the validation draws its
    states inside the proved cells (roll within +-halfwidth of a proved
    centre, roll rate within +-halfwidth) and counts the loop's failures;
    no validation without a proved cell or with validate 0."""
    from bikebot_drake.analysis import roa

    calls = []

    def tubes(cfg, P, level, *, roll_deg, halfwidth_deg, D, T, window):
        calls.append((cfg.speed, level, list(roll_deg), halfwidth_deg, D, T, window))
        n = len(roll_deg)
        proved = np.array([k % 2 == 0 for k in range(n)]) if level > 1 else np.zeros(n, bool)
        failed = np.where(proved, np.nan, 0.5 + np.arange(n))
        reason = np.array(["" if p else "growth" for p in proved], dtype=object)
        res = reach.TubeResult(proved=proved, time=np.zeros(n), reason=reason, radius=np.zeros(n),
                               centre=np.zeros((8, n)), stats={"failed_at": failed})  # fmt: skip
        return res, {"r0": 0.25, "windows": 3, "cpu_seconds": 1.5}

    seen = []

    class Out:
        def __init__(self, X):
            self.recovered = X[6] < 0  # fails where the roll is >= 0

    def batch(cfg, X):
        seen.append(X)
        return Out(X)

    monkeypatch.setattr(reach, "eic_axis_cells", tubes)
    monkeypatch.setattr(roa, "simulate_batch", batch)
    monkeypatch.setattr(sos, "_plant_states", lambda cfg, X: X)
    cert = {"P": np.eye(8).tolist(), "level": 2.0}
    rep = reach.axis_cells_report(cert, -1.0, 0.6, 0.2, window=0.1, D=1e-3, T=0.5, validate=400, speed=3.0)
    assert calls == [(3.0, 2.0, pytest.approx([-0.8, -0.4, 0.0, 0.4]), 0.2, 1e-3, 0.5, 0.1)]
    assert rep["cells"] == 4 and rep["proved"] == [True, False, True, False]
    assert rep["reasons"] == {"": 2, "growth": 2} and rep["first_failure"] == 1.5
    assert rep["proved_cells"] == [(-1.0, -0.6), (-0.2, 0.2)]
    assert (rep["r0"], rep["windows"], rep["cpu_seconds"]) == (0.25, 3, 1.5)
    (X,) = seen
    roll, rate = np.degrees(X[6]), np.degrees(X[7])
    assert X.shape == (8, 400) and not X[:6].any()
    near = np.minimum(np.abs(roll + 0.8), np.abs(roll - 0.0))
    assert near.max() <= 0.2 + 1e-12 and np.abs(rate).max() <= 0.2 + 1e-12
    assert (roll < -0.6).any() and (np.abs(roll) < 0.2).any()  # both proved cells drawn
    assert rep["validated"] == 400 and rep["validation_failed"] == int((X[6] >= 0).sum()) > 0
    assert rate.min() < -0.1 and rate.max() > 0.1 and len(np.unique(rate)) == 400  # uniform, not one value
    rep = reach.axis_cells_report(cert, -1.0, 0.6, 0.2, validate=0)
    assert rep["validated"] == 0 and rep["validation_failed"] is None and len(seen) == 1
    none = reach.axis_cells_report({"P": cert["P"], "level": 0.5}, -1.0, 0.6, 0.2, validate=10)
    assert none["proved_cells"] == [] and none["validation_failed"] is None and len(seen) == 1
    assert none["first_failure"] == 0.5
    one = reach.axis_cells_report(cert, -1.0, 0.6, 0.2, validate=1)
    assert one["validated"] == 1 and len(seen) == 2 and seen[-1].shape == (8, 1)
    assert calls[-1][0] == 2.0  # the speed of the command (and of docs/roa.md's certificate) by default
    done = reach.TubeResult(
        proved=np.ones(2, bool),
        time=np.zeros(2),
        reason=np.array(["", ""], dtype=object),
        radius=np.zeros(2),
        centre=np.zeros((8, 2)),
        stats={"failed_at": np.full(2, np.nan)},
    )
    monkeypatch.setattr(
        reach, "eic_axis_cells", lambda cfg, P, level, **kw: (done, {"r0": 0.1, "cpu_seconds": 0})
    )
    every = reach.axis_cells_report(cert, -0.4, 0.4, 0.2, validate=0)
    assert every["first_failure"] is None and every["windows"] is None and every["reasons"] == {"": 2}


def test_the_cells_command_passes_its_numbers_and_prints_the_report(tmp_path, capsys, monkeypatch):
    """``CERT.json cells FROM TO HALFWIDTH [WINDOW D T] --validate N``: the
    certificate and numbers reach axis_cells_report (WINDOW, D, T default
    0.25 s, 5 ms, 6 s), and its report is printed in three lines."""
    got = []
    rep = {"cells": 4, "proved": [True, False, True, False], "reasons": {"": 2, "growth": 2},
           "first_failure": None, "r0": 0.0123, "windows": 3, "cpu_seconds": 1.25,
           "proved_cells": [(-1.0, -0.6)], "validated": 7, "validation_failed": 1}  # fmt: skip

    def report(cert, a0, a1, hw, **kw):
        got.append((cert, a0, a1, hw, kw))
        return rep

    monkeypatch.setattr(reach, "axis_cells_report", report)
    path = _cert_file(tmp_path, **_GOOD)
    assert reach.main([path, "cells", "-1", "0.6", "0.2", "--validate", "7"]) == 0
    assert got == [(_GOOD, -1.0, 0.6, 0.2, {"window": 0.25, "D": 5e-3, "T": 6.0, "validate": 7})]
    lines = capsys.readouterr().out.splitlines()
    assert lines == [
        "cells 4, proved 2, reasons {'': 2, 'growth': 2}, first failure at none, r0 0.0123, windows 3, "
        "CPU 1.2 s",
        "proved cells (roll deg): [(-1.0, -0.6)]",
        "validation: 1 of 7 failed on the 100 Hz loop",
    ]
    assert reach.main([path, "cells", "-1", "0.6", "0.2", "--validate", "0"]) == 0  # no validation: allowed
    assert got[-1][4]["validate"] == 0
    capsys.readouterr()
    rep.update(first_failure=0.5, validation_failed=None)
    assert reach.main([path, "cells", "-1", "0.6", "0.2", "0.1", "1e-3", "2"]) == 0
    assert got[-1][4] == {"window": 0.1, "D": 1e-3, "T": 2.0, "validate": 10_000}
    lines = capsys.readouterr().out.splitlines()
    assert "first failure at 0.5 s" in lines[0] and len(lines) == 2
    assert reach.main([path, "cells", "-1", "0.6", "0.2", "0.1", "2", "2"]) == 0  # one step of D = T: allowed
    assert got[-1][4]["D"] == got[-1][4]["T"] == 2.0


def test_help_names_the_command_its_usage_and_its_arguments(capsys):
    with pytest.raises(SystemExit) as e:
        reach.main(["--help"])
    assert e.value.code == 0
    out = " ".join(capsys.readouterr().out.split())  # argparse wraps the lines
    assert out.startswith(
        f"usage: {reach.USAGE} Validated reachability into a certified invariant set (issue 14)."
    )
    assert "words CERT.json, then optionally: cells FROM TO HALFWIDTH [WINDOW D T]" in out
    assert "--validate VALIDATE states run on the 100 Hz loop in the proved cells" in out


def test_without_a_certificate_file_the_report_computes_the_certificate_at_its_speed(capsys, monkeypatch):
    """No CERT.json: the certificate is sos.rigorous_eic_certificate's at the
    report's speed (one sample: only P and level are read), and the
    report's field is the EIC line field there (both stood in for)."""
    from bikebot_drake.analysis.roa import RoaConfig

    asked, fields = [], []

    def certificate(cfg, **kw):
        asked.append((cfg.speed, cfg.controller, kw))
        return {"P": (2.0 * np.eye(8)).tolist(), "level": 0.25}

    def feas(field, n, P, level, Z0, **kw):
        fields.append(field)
        assert np.array_equal(P, 2.0 * np.eye(8)) and level == 0.25
        return {"slowest_real": -0.3, "level": level, "metrics": [], "entry_time": [None] * 3, "points": [],
                "windows": [], "cpu_seconds": 0.0}  # fmt: skip

    monkeypatch.setattr(sos, "rigorous_eic_certificate", certificate)
    monkeypatch.setattr(reach, "feasibility", feas)
    reach._eic_feasibility(None, speed=3.0)
    assert asked == [(3.0, "eic", {"samples": 1})]
    assert capsys.readouterr().out.startswith("EIC at 3.0 m/s, level s = 0.25;")
    z = list(np.random.default_rng(0).uniform(-0.5, 0.5, (8, 3)))
    want, _ = sos.eic_line_field(RoaConfig(speed=3.0))
    assert np.allclose(np.array(fields[0](z)), np.array(want(z)), rtol=1e-12, atol=1e-12)


def test_the_feasibility_command_reads_the_certificate_and_prints_its_figures(tmp_path, capsys, monkeypatch):
    """``CERT.json`` alone: the report of :func:`feasibility` for the EIC
    field with the file's P and level, paths from roll 1, 2, 3 deg (the
    feasibility itself stood in for: it is minutes on the EIC field)."""
    got = []

    def feas(field, n, P, level, Z0, **kw):
        got.append((n, np.asarray(P), level, Z0))
        row = {"name": "P (the certificate's)", "cond": 2.0, "mu_A": -0.5, "max_growth": [1.0, 1.5, 2.0],
               "t_max": [0.0, 1.0, 2.0], "final_growth": [0.5, 0.6, 0.7]}  # fmt: skip
        return {"slowest_real": -0.302, "level": level, "metrics": [row], "entry_time": [4.4, None, 9.3],
                "points": [{"halfwidth": 1e-6, "max_H": 45.2, "kappa_P": 10.6}],
                "windows": [{"t0": 0.0, "t1": 0.1, "undecided": "why"},
                            {"t0": 5.0, "t1": 5.1, "max_H": 49.9, "kappa_P": 19.2}],
                "cpu_seconds": 3.0}  # fmt: skip

    monkeypatch.setattr(reach, "feasibility", feas)
    path = _cert_file(tmp_path, **_GOOD)
    assert reach.main([path]) == 0
    out = capsys.readouterr().out
    ((n, P, level, Z0),) = got
    from bikebot_drake.analysis.roa import RoaConfig

    _, scale = sos.eic_line_field(RoaConfig(speed=2.0))
    assert n == 8 and np.array_equal(P, np.eye(8)) and level == 0.5
    assert np.allclose(np.degrees(Z0[6] * scale[6]), [1.0, 2.0, 3.0]) and not np.delete(Z0, 6, axis=0).any()
    assert out.splitlines() == [
        "EIC at 2.0 m/s, level s = 0.5; slowest eigenvalue real part -0.3020 1/s",
        "P (the certificate's): cond 2, mu_M(A) -0.5000",
        "  roll 1 deg: max growth 1 (t = 0.00 s), growth at 15 s 0.5",
        "  roll 2 deg: max growth 1.5 (t = 1.00 s), growth at 15 s 0.6",
        "  roll 3 deg: max growth 2 (t = 2.00 s), growth at 15 s 0.7",
        "  roll 1 deg: the centre enters z'Pz <= s at 4.4 s",
        "  roll 2 deg: the centre enters z'Pz <= s at None s",
        "  roll 3 deg: the centre enters z'Pz <= s at 9.3 s",
        "box +-1e-06 about roll 1 deg: max Hbar 45.2, kappa_P 10.6",
        "window box 0.0..0.1 s: undecided (why)",
        "window box 5.0..5.1 s of the 1 deg path (+-1e-3): max Hbar 49.9, kappa_P 19.2",
        "CPU 3.0 s",
    ]

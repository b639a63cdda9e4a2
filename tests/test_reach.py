"""Validated reach into a certified set (analysis/reach.py): the tube
bound against exact solutions, sampled true trajectories and sampled
defects; the interval derivative bounds against finite differences."""

import math

import numpy as np
import pytest
import scipy.linalg as sl

from bikebot_drake.analysis import reach, sos

A_LIN = np.array([[0.0, 1.0], [-2.0, -1.0]])


def _linear(z):
    x, y = z
    return [A_LIN[0, 0] * x + A_LIN[0, 1] * y, A_LIN[1, 0] * x + A_LIN[1, 1] * y]


def _pendulum(z):
    x, y = z
    return [y, -np.sin(x) - y]


def _tube(field, c, r0, M, *, T, level=1e-12, D=0.01, pad=0.3, record=False, P=None):
    C = np.asarray(c, float).reshape(2, -1)
    boxes = reach.window_boxes(field, 2, C, D=D, T=T, pad=pad, window=0.5)
    return reach.reach_tubes(field, 2, C, r0, M, P=M if P is None else P, level=level, boxes=boxes, D=D,
                             T=T, record=record)  # fmt: skip


def _rk4(field, Z, h, steps):
    for _ in range(steps):
        k1 = np.array(field(list(Z)))
        k2 = np.array(field(list(Z + 0.5 * h * k1)))
        k3 = np.array(field(list(Z + 0.5 * h * k2)))
        k4 = np.array(field(list(Z + h * k3)))
        Z = Z + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return Z


def _ball_boundary(M, r, m, seed):
    th = np.random.default_rng(seed).uniform(0, 2 * np.pi, m)
    L = np.linalg.cholesky(M).T
    return np.linalg.solve(L, r * np.stack([np.cos(th), np.sin(th)]))


def test_linear_tube_holds_against_the_exact_flow_and_is_near_gronwall():
    """x' = A x: ||x(T) - y(T)||_M of the exact flow from the M-ball's
    boundary stays within the tube's r(T), which is below r0 (the tube
    shrinks, mu_M(A) < 0) and within 1e-2 r0 of Gronwall's r0 exp(mu T)
    (H = 0, only the small Hermite defect adds)."""
    M = sos.quadratic_lyapunov(A_LIN)
    L = np.linalg.cholesky(M).T
    B = L @ A_LIN @ np.linalg.inv(L)
    mu = np.linalg.eigvalsh(0.5 * (B + B.T))[-1]
    c, r0, T = np.array([0.5, -0.2]), 0.05, 2.0
    res = _tube(_linear, c, r0, M, T=T)
    assert res.reason[0] == "time"
    E0 = _ball_boundary(M, r0, 200, 0)
    X = sl.expm(A_LIN * T) @ (c[:, None] + E0)
    y = sl.expm(A_LIN * T) @ c
    assert np.allclose(res.centre[:, 0], y, atol=1e-7)  # RK4's centre
    dist = np.sqrt(np.einsum("im,ij,jm->m", X - res.centre, M, X - res.centre))
    r = res.radius[0]
    assert dist.max() <= r < r0
    assert r <= r0 * math.exp(mu * T) + 1e-2 * r0


def test_pendulum_true_trajectories_stay_in_the_tube_at_every_node():
    """x'' = -sin x - x': 64 states on the boundary of a cell's ball, run
    by a 10x finer RK4, are within r(t_k) of the centre at every node."""
    M = sos.quadratic_lyapunov(np.array([[0.0, 1.0], [-1.0, -1.0]]))
    c, r0, D = np.array([1.2, 0.0]), 0.02, 0.01
    res = _tube(_pendulum, c, r0, M, T=1.5, D=D, record=True)
    assert res.reason[0] == "time" and res.radius[0] > 0
    Z = c[:, None] + _ball_boundary(M, r0, 64, 1)
    worst = 0.0
    for t, Yk, rk in res.history[1:]:
        Z = _rk4(_pendulum, Z, D / 10, 10)
        E = Z - Yk[:, :1]
        dist = np.sqrt(np.einsum("im,ij,jm->m", E, M, E)).max()
        assert dist <= rk[0], t
        worst = max(worst, dist / rk[0])
    assert worst > 0.2  # the tube is not vacuous: the samples come close to it


def test_hermite_defect_bound_holds_against_sampled_defects():
    """The cubic Hermite interpolant of one RK4 step of the pendulum: its
    sampled defect y' - f(y) on the step is below the bound. The bound
    sums |y(3)|, |H| |y'|^2 and |J| |y''| with no cancellation between
    them (they cancel for an exact solution), so it is O(D^2) against the
    true O(D^4): 70x to 800x the largest sampled defect here (D = 0.05),
    the looseness docs/roa.md reports; asserted below 2000x."""
    D = 0.05
    Y0 = np.array([[0.3, 1.5, -2.0], [0.5, -1.0, 0.2]])
    Y1 = _rk4(_pendulum, Y0, D, 1)
    F0, F1 = np.array(_pendulum(list(Y0))), np.array(_pendulum(list(Y1)))
    box = np.stack([np.minimum(Y0, Y1).min(1) - 0.2, np.maximum(Y0, Y1).max(1) + 0.2], 1)
    Jb, Hb = reach.interval_derivative_bounds(_pendulum, 2, box)
    bound, _ = reach.hermite_defect_bound(Y0, Y1, F0, F1, D, Jb, Hb)
    s = np.linspace(0, 1, 101)[:, None, None]
    h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2
    Y = h00 * Y0 + h10 * D * F0 + h01 * Y1 + h11 * D * F1
    dY = ((6 * s**2 - 6 * s) * Y0 + (3 * s**2 - 4 * s + 1) * D * F0 + (-6 * s**2 + 6 * s) * Y1
          + (3 * s**2 - 2 * s) * D * F1) / D  # fmt: skip
    d = np.abs(dY - np.array([_pendulum([Y[k, 0], Y[k, 1]]) for k in range(len(s))]))
    assert np.all(d.max(axis=0) <= bound)
    assert np.all(bound <= 2e3 * d.max(axis=0))


def _three(z):
    x, y, w = z
    return [y * w - np.sin(x), np.cos(y) * x * x + w, x * y * w + np.sin(w) * y, x * np.cos(w)]


def test_interval_bounds_enclose_finite_difference_jacobians_and_hessians():
    """A 3-state field with products and trig (and a 4th output): at 50
    points of the box, |J| and the central-difference Hessians of the
    float jets' Jacobians lie under the interval bounds, and the largest
    sampled entries reach a good part of them (tight enough to use)."""
    box = np.array([[-0.5, 0.7], [0.2, 1.0], [-1.0, -0.1]])
    Jb, Hb = reach.interval_derivative_bounds(_three, 3, box)
    assert Jb.shape == (4, 3) and Hb.shape == (4, 3, 3)
    X = np.random.default_rng(3).uniform(box[:, 0, None], box[:, 1, None], (3, 50))
    J = reach.point_jacobians(_three, 3, X)
    h = 1e-5
    H = np.stack([(reach.point_jacobians(_three, 3, X + h * e[:, None])
                   - reach.point_jacobians(_three, 3, X - h * e[:, None])) / (2 * h)
                  for e in np.eye(3)], axis=-1)  # fmt: skip
    assert np.all(np.abs(J) <= Jb + 1e-12)
    assert np.all(np.abs(H) <= Hb + 1e-6)
    assert np.abs(H).max() > 0.3 * Hb.max() and np.abs(J).max() > 0.3 * Jb.max()


def test_a_cell_that_cannot_reach_the_set_is_refused():
    """The pendulum's upright equilibrium (pi, 0) never enters a set about
    0: refused ("time"); a cell at (1.2, 0) whose ball is wider than the
    set is refused too, while the same centre with a small ball is
    proved, after the time its centre needs to get in."""
    M = sos.quadratic_lyapunov(np.array([[0.0, 1.0], [-1.0, -1.0]]))
    up = _tube(_pendulum, [math.pi, 0.0], 1e-3, M, T=2.0, level=0.05, pad=0.05)
    assert not up.proved[0] and up.reason[0] == "time"
    wide = _tube(_pendulum, [1.2, 0.0], 0.5, M, T=8.0, level=0.05, pad=1.0)
    assert not wide.proved[0]
    ok = _tube(_pendulum, [1.2, 0.0], 0.01, M, T=8.0, level=0.05, pad=0.1)
    assert ok.proved[0] and ok.time[0] > 0
    y = ok.centre[:, 0]
    assert math.sqrt(y @ M @ y) + ok.radius[0] <= math.sqrt(0.05)


def test_an_undecided_guard_of_the_eic_field_is_refused():
    """A box of the EIC loop that straddles the steering stop (steer +-50
    deg, the stop at 40 deg) has no decided branch: refused."""
    from bikebot_drake.analysis.roa import RoaConfig

    field, scale = sos.eic_line_field(RoaConfig(speed=2.0))
    box = np.zeros((8, 2))
    box[5] = np.array([-1.0, 1.0]) * math.radians(50) / scale[5]
    with pytest.raises(sos.UndecidedGuardError):
        reach.interval_derivative_bounds(field, 8, box)


@pytest.mark.parametrize(
    "kwargs, word",
    [
        ({"field": 3}, "field"),
        ({"field": lambda z: [z[0]]}, "field"),
        ({"M": np.array([[1.0, 0.0], [0.0, -1.0]])}, "metric M"),
        ({"D": 0.0}, "D = 0.0"),
        ({"level": -1.0}, "level"),
        ({"centres": np.full((2, 1), np.nan)}, "centres"),
        ({"r0": -1.0}, "r0"),
    ],
)
def test_bad_input_is_refused_naming_it(kwargs, word):
    M = np.eye(2)
    args = dict(field=_pendulum, centres=np.zeros((2, 1)), r0=0.1, M=M, D=0.01, level=0.1)
    args.update(kwargs)
    boxes = [(0.0, 1.0, np.array([[-1.0, 1.0], [-1.0, 1.0]]), np.ones((2, 2)), np.zeros((2, 2, 2)))]
    with pytest.raises(ValueError, match=word):
        reach.reach_tubes(args["field"], 2, args["centres"], args["r0"], args["M"], P=np.eye(2),
                          level=args["level"], boxes=boxes, D=args["D"], T=0.1)  # fmt: skip
    with pytest.raises(ValueError, match="box"):
        reach.interval_derivative_bounds(_pendulum, 2, np.array([[1.0, 0.0], [0.0, 1.0]]))


def test_lognorm_growth_of_a_linear_field_is_exp_mu_t():
    """x' = A x: J = A everywhere, so the growth is exp(mu_M(A) t), its
    largest value 1 at t = 0 when mu < 0, in the Lyapunov metric and in I
    (where mu > 0: the largest is the last)."""
    for M in (sos.quadratic_lyapunov(A_LIN), np.eye(2)):
        L = np.linalg.cholesky(M).T
        B = L @ A_LIN @ np.linalg.inv(L)
        mu = np.linalg.eigvalsh(0.5 * (B + B.T))[-1]
        g = reach.lognorm_growth(_linear, 2, np.array([[0.3], [0.1]]), M, D=0.01, T=2.0, every=1)
        assert g["final_growth"][0] == pytest.approx(math.exp(mu * 2.0), rel=1e-9)
        assert g["max_growth"][0] == pytest.approx(max(1.0, math.exp(mu * 2.0)), rel=1e-9)


def test_hessian_kappa_in_the_identity_metric_is_the_weighted_hessian_norm():
    """M = I: sigma = 1 and L = I, so kappa is the Frobenius norm of
    sum_j Hbar_ijk; with M = 4 I it is halved (sigma = 1/2)."""
    Hb = np.zeros((2, 2, 2))
    Hb[1, 0, 0], Hb[0, 1, 0], Hb[0, 0, 1] = 3.0, 1.0, 1.0
    X = Hb.sum(axis=1)
    assert reach.hessian_kappa(Hb, np.eye(2), 2) == pytest.approx(np.linalg.norm(X))
    assert reach.hessian_kappa(Hb, 4 * np.eye(2), 2) == pytest.approx(np.linalg.norm(X) / 2)

"""Exact directional derivatives of the balance equilibrium along N_ext (Eq. 8).

``bem_derivatives`` pushes jets in tau through the equation functions and
solves the implicit function theorem order by order. The independent check
here is the definition it replaced: phi_b^e solved on the nominal flow at
t + tau, with e(tau) = expm(A tau) e(0) and the reference's 4th-order Taylor
polynomial, differenced centrally at h = 0.1, 0.05, ... s and extrapolated
to h = 0 (Richardson).
"""

import json
import math

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, ExtractValue, InitializeAutoDiff
from scipy.linalg import expm

from bikebot_drake import _jets
from bikebot_drake.analysis.linearization import linearize_line
from bikebot_drake.cli import main
from bikebot_drake.controllers import eic_laws as laws
from bikebot_drake.controllers.eic_laws import EicGains, bem_derivatives, solve_bem
from bikebot_drake.params import BikebotParams
from bikebot_drake.plant import equations as eq
from bikebot_drake.rider import eic as rider_eic
from bikebot_drake.trajectories import Circle, Line, SmoothFigureEight

P = BikebotParams()
GAINS = EicGains()
STEPS = 0.1 / 2.0 ** np.arange(6)  # s: 0.1 ... 3.1e-3

# (trajectory, t (s), offsets of x, y (m), yaw (rad), speed (m/s), accel (m/s^2), roll (rad), pivot (rad))
CASES = {
    "line-on": (Line(speed=2.1), 0.0, (0, 0, 0, 0, 0, 0, 0)),
    "line-off": (Line(speed=2.1, heading=0.4), 1.0, (0.1, -0.3, 0.05, 0.2, 0.1, 0.02, 0.3)),
    "line-slow": (Line(speed=1.0), 2.0, (-0.2, 0.15, -0.1, -0.1, -0.2, -0.03, 0.0)),
    "circle-right": (Circle(radius=6.0, speed=2.1), 1.5, (0.05, 0.2, -0.04, 0.1, 0.0, 0.05, -0.2)),
    "circle-left": (Circle(radius=8.0, speed=3.5, turn=-1), 0.7, (-0.1, 0.1, 0.03, -0.3, 0.3, -0.1, 0.1)),
    "figure8": (SmoothFigureEight(radius=6.0, speed=2.1), 2.3, (0.2, -0.1, 0.08, 0.15, -0.1, 0.04, 0.5)),
    "figure8-slow": (SmoothFigureEight(radius=5.0, speed=1.2), 5.1, (-0.05, 0.25, -0.06, 0.05, 0.05, 0, 0)),
}


def _case(name):
    traj, t, (dx, dy, dyaw, dv, da, droll, pivot) = CASES[name]
    s = traj.initial_state(t)
    speed, roll = s["speed"] + dv, droll
    x = np.array(
        [
            s["x"] + dx,
            s["y"] + dy,
            s["yaw"] + dyaw,
            speed,
            s["accel"] + da,
            float(eq.steer_for_yaw_rate(P, speed, s["yaw_rate"] * 1.1, roll)),
            roll,
            0.1,
            pivot,
        ]
    )
    return x, traj.reference_vector(t)


def _flow_inputs(gains, state, reference, tau):
    """(speed, yaw_rate, u_psi^ext) at t + tau on the nominal flow, the way the
    central differences computed it: expm(A tau) e(0), Taylor reference."""
    A = np.array([[0, 1, 0], [0, 0, 1], [-gains.b0, -gains.b1, -gains.b2]], float)
    M = expm(A * tau)
    e = laws.tracking_errors(laws.external_state(P, state), reference)
    et = [M[k, 0] * e[0] + M[k, 1] * e[1] + M[k, 2] * e[2] for k in range(3)]
    d = np.asarray(reference, float).reshape(5, 2)
    rd = [sum(d[j] * tau ** (j - k) / math.factorial(j - k) for j in range(k, 5)) for k in range(4)]
    speed, accel, yaw, w = eq.kinematics_from_flat(rd[1] + et[1], rd[2] + et[2])
    _, u_psi = laws.external_input(speed, accel, yaw, w, laws.external_jerk(gains, et, rd[3]))
    return speed, w, u_psi


def _central(f, h):
    """(f'(0), f''(0)) by central differences with step h."""
    fm, f0, fp = f(-h), f(0.0), f(h)
    return np.array([(fp - fm) / (2 * h), (fp - 2 * f0 + fm) / h**2])


def _richardson(estimates):
    """Extrapolate estimates at h, h/2, h/4, ... (error series in h^2) to h = 0.
    Returns the extrapolated value and the change made by the last level."""
    T = [np.asarray(e, float) for e in estimates]
    last = None
    for level in range(1, len(T)):
        r = 4.0**level
        new = [(r * T[i + 1] - T[i]) / (r - 1) for i in range(len(T) - 1)]
        last = np.abs(new[-1] - T[-1])
        T = new
    return T[0], last


def _extrapolated_phi_derivatives(state, reference):
    def phi(tau):
        v, w, u = _flow_inputs(GAINS, state, reference, tau)
        return float(solve_bem(P, v, w, u, state[8]))

    return _richardson([_central(phi, h) for h in STEPS])


# ------------------------------------------------------------------ the jets


def test_jets_give_the_taylor_coefficients_of_the_numpy_functions():
    t = 0.3

    def f(x):
        angle = np.arctan2(2 * np.sin(x), np.cos(x) ** 2 + 1.0)
        return np.sqrt(angle + np.tan(x) / (1 + x * x) + np.arctan(3 * x))

    jet = f(_jets.Jet((t, 1.0, 0.0, 0.0)))
    derivs = _richardson(
        [
            [
                (f(t + h) - f(t - h)) / (2 * h),
                (f(t + h) - 2 * f(t) + f(t - h)) / h**2,
                (f(t + 2 * h) - 2 * f(t + h) + 2 * f(t - h) - f(t - 2 * h)) / (2 * h**3),
            ]
            for h in 0.1 / 2.0 ** np.arange(5)
        ]
    )[0]
    assert jet.c[0] == pytest.approx(f(t), abs=1e-15)
    np.testing.assert_allclose([jet.derivative(k) for k in (1, 2, 3)], derivs, rtol=1e-7)


def test_jet_rejects_non_integer_powers_and_arrays_of_jets():
    j = _jets.Jet((0.5, 1.0))
    with pytest.raises(TypeError, match="only integer powers"):
        j**0.5
    with pytest.raises(TypeError, match="array of jets"):
        j * np.array([j, j], dtype=object)


# ------------------------------------------------- riderless: exact vs FD


@pytest.mark.parametrize("name", sorted(CASES))
def test_exact_derivatives_equal_extrapolated_central_differences(name):
    x, ref = _case(name)
    phi, dphi, ddphi, u_r, u_psi = bem_derivatives(P, GAINS, x, ref)
    v, w, u = _flow_inputs(GAINS, x, ref, 0.0)
    assert u_psi == pytest.approx(u, rel=1e-13, abs=1e-13)
    assert phi == pytest.approx(float(solve_bem(P, v, w, u, x[8])), abs=1e-14)
    (d1, d2), last = _extrapolated_phi_derivatives(x, ref)
    assert np.all(last < 1e-8)  # the extrapolation has converged
    assert dphi == pytest.approx(d1, abs=1e-8 * (1 + abs(d1)))
    assert ddphi == pytest.approx(d2, abs=1e-7 * (1 + abs(d2)))


def test_a_10_ms_step_was_off_by_its_o_h2_error():
    # The figure the old central differences (h = 10 ms) gave: off by ~1e-4 rad/s
    # and ~2e-3 rad/s^2 here; the exact value sits on the extrapolation.
    x, ref = _case("line-off")
    _, dphi, ddphi, _, _ = bem_derivatives(P, GAINS, x, ref)

    def phi(tau):
        return float(solve_bem(P, *_flow_inputs(GAINS, x, ref, tau), x[8]))

    old = _central(phi, 0.01)
    assert abs(old[0] - dphi) > 1e-5 and abs(old[1] - ddphi) > 1e-4
    half = _central(phi, 0.005)
    np.testing.assert_allclose(old - half, 3 * (half - [dphi, ddphi]), rtol=1e-2)  # O(h^2) toward exact


def test_on_a_steady_circle_the_equilibrium_is_constant_along_the_flow():
    traj = Circle(radius=6.0, speed=2.1)
    s = traj.initial_state(1.0)
    x = np.array([s["x"], s["y"], s["yaw"], s["speed"], 0.0, 0.0, 0.0, 0.0, 0.0])
    phi0 = solve_bem(P, s["speed"], s["yaw_rate"], 0.0, 0.0)
    x[5] = eq.steer_for_yaw_rate(P, s["speed"], s["yaw_rate"], phi0)
    x[6] = phi0
    phi, dphi, ddphi, _, u_psi = bem_derivatives(P, GAINS, x, traj.reference_vector(1.0))
    assert phi == pytest.approx(phi0, abs=1e-12)
    assert abs(dphi) < 1e-12 and abs(ddphi) < 1e-11 and abs(u_psi) < 1e-12


# ----------------------------------------------------- batches and AutoDiff


def test_batched_evaluation_equals_elementwise():
    names = sorted(CASES)
    X = np.column_stack([_case(n)[0] for n in names])
    R = np.column_stack([_case(n)[1] for n in names])
    batch = np.array(bem_derivatives(P, GAINS, X, R))
    one = np.array([bem_derivatives(P, GAINS, X[:, k], R[:, k]) for k in range(len(names))]).T
    assert batch.shape == one.shape == (5, len(names))
    np.testing.assert_allclose(batch, one, rtol=1e-12, atol=1e-13)


@pytest.mark.parametrize("name", ["line-off", "circle-left", "figure8"])
def test_autodiff_values_equal_floats_and_gradients_equal_finite_differences(name):
    x, ref = _case(name)
    z = np.concatenate([x, ref])
    zad = InitializeAutoDiff(z).ravel()
    out = bem_derivatives(P, GAINS, zad[:9], zad[9:])
    assert all(isinstance(o, AutoDiffXd) for o in out)
    np.testing.assert_allclose(
        ExtractValue(np.array(out)).ravel(), bem_derivatives(P, GAINS, x, ref), rtol=1e-13, atol=1e-14
    )
    grad = ExtractGradient(np.array(out))

    def f(zz):
        return np.array(bem_derivatives(P, GAINS, zz[:9], zz[9:]))

    h = 1e-5  # the BEM is solved to 1e-11 relative: smaller steps difference its tolerance
    fd = np.column_stack([(f(z + h * e) - f(z - h * e)) / (2 * h) for e in np.eye(len(z))])
    np.testing.assert_allclose(grad, fd, rtol=1e-5, atol=1e-5 * np.abs(fd).max())


def test_autodiff_solve_bem_slope_is_exact():
    # The Newton refinement divides by the exact F_phi (an order-1 jet), so the
    # gradient of phi_b^e is -F_theta / F_phi to rounding, not to 1e-8.
    args = np.array([2.1, 0.3, -0.7, 0.2])
    phi = solve_bem(P, *InitializeAutoDiff(args).ravel())
    root = float(solve_bem(P, *args))
    F_phi = _jets.value_and_derivative(lambda r: laws.bem_residual(P, r, *args), root)[1]
    F_theta = laws.bem_residual(P, root, *InitializeAutoDiff(args).ravel()).derivatives()
    np.testing.assert_allclose(phi.derivatives(), -F_theta / F_phi, rtol=1e-12)


# ------------------------------------------------------------------ rider


@pytest.mark.parametrize(
    "speed, offset, tau",
    [(2.1, (0.3, 0.05), 0.0), (1.5, (-0.2, -0.08), 4.0), (3.0, (0.1, 0.1), -6.0)],
)
def test_rider_exact_derivatives_equal_extrapolated_central_differences(speed, offset, tau):
    traj = Circle(radius=6.0, speed=speed)
    ref, s = traj.reference_vector(1.0), traj.initial_state(1.0)
    x = np.zeros(11)  # rider state: off the circle, leaning at its steady-turn q_e
    x[6], x[9] = rider_eic.solve_bem(P, s["speed"], s["yaw_rate"], 0.0, 0.0, 0.0)
    x[0], x[1], x[2], x[3], x[4] = s["x"], s["y"] + offset[0], s["yaw"] + offset[1], s["speed"], s["accel"]
    x[5] = eq.steer_for_yaw_rate(P, s["speed"], s["yaw_rate"], x[6])
    q, dq, ddq, _, _ = rider_eic.bem_derivatives(P, GAINS, x, ref, tau)

    def qe(t):
        args = (*(float(a) for a in _flow_inputs(GAINS, x, ref, t)), tau, x[8])
        root = rider_eic.solve_bem(P, *args, guess=q)
        # solve_bem stops at |F| < 1e-11 m_b g h_b, which leaves ~1e-11 rad in the
        # trunk: two more Newton steps so the differences see the curve, not that.
        for _ in range(2):
            F = rider_eic.bem_residual(P, *root, *args)
            J = np.column_stack(
                [(rider_eic.bem_residual(P, *(root + d), *args) - F) / 1e-7 for d in 1e-7 * np.eye(2)]
            )
            root = root - np.linalg.solve(J, F)
        return root

    est, last = _richardson([np.concatenate(_central(qe, h)) for h in STEPS])
    assert np.all(last < 1e-7)
    assert np.max(np.abs(dq)) > 1e-3  # off the reference q_e moves
    np.testing.assert_allclose(dq, est[:2], atol=1e-8 * (1 + np.abs(est[:2]).max()))
    np.testing.assert_allclose(ddq, est[2:], atol=1e-7 * (1 + np.abs(est[2:]).max()))


# -------------------------------------------------------- the linearization


def _fd_bem_derivatives(step):
    """bem_derivatives with the central differences of step ``step`` (s) along
    the nominal flow: the method the exact one replaced."""

    def fd(p, gains, state, reference, guess=None, time=None):
        rolls = []
        for tau in (-step, 0.0, step):
            v, w, u = _flow_inputs(gains, state, reference, tau)
            rolls.append(solve_bem(p, v, w, u, state[8], guess=guess, time=time))
        e = laws.tracking_errors(laws.external_state(p, state), reference)
        d = [eq.stack([reference[2 * k], reference[2 * k + 1]]) for k in range(4)]
        speed, accel, yaw, w = eq.kinematics_from_flat(d[1] + e[1], d[2] + e[2])
        u_r, u_psi = laws.external_input(speed, accel, yaw, w, laws.external_jerk(gains, e, d[3]))
        m, z, p_ = rolls
        return z, (p_ - m) / (2 * step), (p_ - 2 * z + m) / step**2, u_r, u_psi

    return fd


def _sorted_eigs(A):
    lam = np.linalg.eigvals(A)
    return lam[np.lexsort((lam.imag, np.round(lam.real, 6)))]


def test_cli_linearization_eigenvalues_equal_the_step_extrapolated_ones(tmp_path, monkeypatch):
    out = tmp_path / "lin.json"
    argv = ["linearize", "--speed", "2.1", "--controller", "C", "--gains", "a0=180,a1=25,b0=3,b1=6,b2=10"]
    assert main(argv + ["--period", "none", "--json", str(out)]) == 0
    exact = np.array(json.loads(out.read_text())["eigenvalues"])
    exact = _sorted_eigs(np.diag(exact[:, 0] + 1j * exact[:, 1]))
    # Independent: A with the FD step h = 40, 20, 10, 5, 2.5 ms, extrapolated to h = 0.
    As = {}
    for h in 0.04 / 2.0 ** np.arange(5):
        monkeypatch.setattr(laws, "bem_derivatives", _fd_bem_derivatives(h))
        As[h] = linearize_line(P, GAINS, speed=2.1).A
    monkeypatch.undo()
    A0, last = _richardson(list(As.values()))
    assert np.max(last) < 1e-6 * np.abs(A0).max()
    np.testing.assert_allclose(exact, _sorted_eigs(A0), atol=1e-8)  # measured: 3e-11
    # the old 10 ms step moved the roll pair by about 0.03 1/s
    shift = np.max(np.abs(_sorted_eigs(As[0.01]) - exact))
    assert 0.02 < shift < 0.05

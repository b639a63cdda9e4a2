"""Linearization at the upright standstill and on straight lines: Drake's
Linearize against finite differences, the designed poles, the inverted
pendulum, the sampled-data loop against a nonlinear one-step map, and the
`bikebot linearize` / `bikebot eigs` commands."""

import json
import math
import re

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from bikebot_drake.analysis.eigs import (
    SWEEP_LOOPS,
    eig_sweep,
    linear_range,
    linearization_record,
    parse_speed_range,
)
from bikebot_drake.analysis.linearization import (
    ERROR_STATE_NAMES,
    error_dynamics,
    line_equilibrium,
    line_reference,
    linearize_line,
    loop_actuation,
)
from bikebot_drake.cli import main
from bikebot_drake.controllers import DIAGNOSTIC_NAMES, EicGains
from bikebot_drake.controllers.eic_laws import eic_control
from bikebot_drake.controllers.gyro import GyroLaw
from bikebot_drake.controllers.gyro_laws import OrbitGains
from bikebot_drake.controllers.supervisor import MOVING, STATIONARY
from bikebot_drake.params import BikebotParams

P = BikebotParams()
P0 = P.replace(eps_d=0.0)


def _closed_loop(p, gains, speed, controller):
    def f(z, w=np.zeros(3)):
        return error_dynamics(p, z, loop_actuation(p, gains, z, speed, controller) + w, speed)

    return f


def _fd(f, x0, h=1e-6):
    return np.column_stack([(f(x0 + h * e) - f(x0 - h * e)) / (2 * h) for e in np.eye(len(x0))])


# ------------------------------------------------- Linearize vs finite differences


@pytest.mark.parametrize(
    "p,controller,speed",
    [
        (P, "open", 0.0),
        (P, "open", 2.1),
        (P, "gyro", 0.0),
        (P, "gyro", 1.0),
        (P, "C", 0.8),
        (P, "Cbar", 2.6),
        (P0, "Cbar", 1.5),  # eps_d = 0: the Taylor Jacobians on both sides of the kink
    ],
)
def test_linearize_equals_central_differences_of_the_same_loop(p, controller, speed):
    g = EicGains()
    lin = linearize_line(p, g, speed=speed, controller=controller)
    f = _closed_loop(p, g, speed, controller)
    z0 = line_equilibrium(speed)
    assert np.abs(f(z0)).max() < 1e-9  # a true equilibrium
    A = _fd(f, z0)
    B = _fd(lambda w: f(z0, w), np.zeros(3))
    np.testing.assert_allclose(lin.A, A, atol=1e-5 * np.abs(A).max())
    np.testing.assert_allclose(lin.B, B, atol=1e-7 * np.abs(B).max())
    assert lin.method == ("Taylor, both sides of the kink" if p is P0 else "Linearize")


@pytest.mark.parametrize("controller,speed", [("C", 2.1), ("Cbar", 1.2), ("gyro", 0.0)])
def test_closed_loop_is_plant_plus_input_matrix_times_gain(controller, speed):
    # The two paths the module uses: Linearize of the closed loop, and the
    # plant's (A, B) closed with the controller's K (the sampled-data path).
    lin = linearize_line(P, speed=speed, controller=controller)
    plant = linearize_line(P, speed=speed, controller="open")
    np.testing.assert_allclose(lin.A, plant.A + plant.B @ lin.K, atol=1e-8 * np.abs(lin.A).max())
    np.testing.assert_allclose(lin.B, plant.B, atol=1e-12)


# ------------------------------------------------------------ designed poles


def _near(eig, root, tol=1e-6):
    return np.min(np.abs(eig - root)) < tol


def _assert_same_multiset(actual, desired, tol):
    """Each desired value matched to a distinct actual one within tol (handles repeated roots)."""
    left = list(actual)
    assert len(left) == len(desired)
    for d in desired:
        i = int(np.argmin([abs(a - d) for a in left]))
        assert abs(left[i] - d) < tol, (d, actual)
        left.pop(i)


@pytest.mark.parametrize("controller", ["C", "Cbar", "gyro"])
@pytest.mark.parametrize("gains", [EicGains(), EicGains(b0=2.0, b1=5.0, b2=4.0)])
def test_along_track_eigenvalues_are_the_designed_cubic(controller, gains):
    for speed in (0.9, 3.0) if controller != "gyro" else (0.0, 1.5):
        lin = linearize_line(P, gains, speed=speed, controller=controller)
        along = [0, 3, 4]  # e_x, speed, accel
        other = [i for i in range(9) if i not in along]
        assert np.abs(lin.A[np.ix_(along, other)]).max() < 1e-9
        block = np.linalg.eigvals(lin.A[np.ix_(along, along)])
        np.testing.assert_allclose(np.sort_complex(block), np.sort_complex(gains.tracking_poles()), atol=1e-6)
        for root in gains.tracking_poles():
            assert _near(lin.eigenvalues, root)


@pytest.mark.parametrize("gains", [EicGains(), EicGains(a0=60.0, a1=14.0, b0=2.0, b1=5.0, b2=4.0)])
@pytest.mark.parametrize("speed", [0.6, 2.1, 4.0])
def test_cbar_without_dead_band_is_the_two_designed_polynomials_side_by_side(gains, speed):
    # With eps_d = 0 the gyro takes d_0 (u_w = k d_0) and the steering does u_psi^ext:
    # along- and cross-track errors obey the cubic, the roll error the quadratic,
    # and the pivot (which nothing returns) is the one neutral mode.
    lin = linearize_line(P0, gains, speed=speed, controller="Cbar")
    designed = np.concatenate([gains.tracking_poles(), gains.tracking_poles(), gains.roll_poles(), [0.0]])
    _assert_same_multiset(lin.eigenvalues, designed, 1e-5 * np.abs(designed).max())
    assert lin.stable and lin.neutral == 1


def test_cbar_with_dead_band_linearizes_exactly_as_c():
    for speed, period in [(1.0, None), (2.6, 0.01)]:
        c = linearize_line(P, speed=speed, controller="C", period=period)
        cb = linearize_line(P, speed=speed, controller="Cbar", period=period)
        np.testing.assert_array_equal(c.A, cb.A)
        np.testing.assert_array_equal(c.K, cb.K)


# ------------------------------------------------------- the upright standstill


def test_standstill_open_loop_roll_eigenvalues_are_the_inverted_pendulum():
    # Table 1 typed in here, independently of BikebotParams: m_b = 51 kg,
    # h_b = 0.64 m, J_b = 2.5 kg m^2, I_z = 0.036 kg m^2 (thin disc: 0.5 I_z
    # about the roll axis at zero pivot), g = 9.8 m/s^2.
    J_t = 51.0 * 0.64**2 + 2.5 + 0.5 * 0.036
    lam = math.sqrt(51.0 * 9.8 * 0.64 / J_t)
    for speed in (0.0, 1.0, 3.0):  # steering held at zero: the roll pendulum is speed-independent
        eig = linearize_line(P, speed=speed, controller="open").eigenvalues
        moving = np.sort(eig[np.abs(eig) > 1e-9].real)
        np.testing.assert_allclose(moving, [-lam, lam], rtol=1e-10)
        assert np.abs(eig[np.abs(eig) > 1e-9].imag).max() == 0.0


def test_upright_regulation_modes_follow_from_lemma_2():
    # Linearised Eq. (31) with E_d = 0, H = I_z omega_s, J = J_t(0): on
    # s = sin(phi_w) + L phi_b' the law gives s' = -(L m_b h_b g kappa_1 kappa_2 gamma / J) s,
    # and on s = 0 the roll is the orbit's pendulum J phi_b'' = -b m_b h_b phi_b.
    for b, k1, k2 in [(1.0, 1.0, 1.0), (2.0, 0.5, 3.0)]:
        orbit = OrbitGains(b=b, amplitude=0.0, kappa_1=k1, kappa_2=k2)
        H = 0.036 * 1500 * 2 * math.pi / 60
        J = 51.0 * 0.64**2 + 2.5 + 0.5 * 0.036
        L, gamma = (9.8 + b) * J / (H * b), 9.8 / (b * H)
        fast = -L * 51.0 * 0.64 * 9.8 * k1 * k2 * gamma / J
        w = math.sqrt(b * 51.0 * 0.64 / J)
        eig = linearize_line(P, speed=0.0, controller="gyro", orbit=orbit).eigenvalues
        assert _near(eig, fast, 1e-6 * abs(fast))
        assert _near(eig, 1j * w) and _near(eig, -1j * w)
        assert _near(eig, -2.0)  # the steering returned to zero at k_steer = 2 1/s


def test_upright_regulation_at_100_hz_unit_gains_unstable_hold_lag_pumps_prediction_cures():
    # kappa_1 = kappa_2 = 1: a centering mode of hundreds of 1/s, beyond what a
    # 100 Hz ZOH loop realises: |z| > 1.
    unit = linearize_line(
        P,
        speed=0.0,
        controller="gyro",
        period=0.01,
        orbit=OrbitGains(amplitude=0.0, kappa_1=1.0, kappa_2=1.0),
    )
    assert np.abs(unit.z_eigenvalues).max() > 1.0 and not unit.stable
    # Designed gains: the held rate lags the law, and a lagging gyro torque feeds
    # the roll oscillation (growth > 0); evaluated half a period ahead it does not.
    lagging = linearize_line(P, speed=0.0, controller="gyro", period=0.01, predict_lag=False)
    predicted = linearize_line(P, speed=0.0, controller="gyro", period=0.01)
    assert lagging.max_growth > 1e-3
    assert predicted.max_growth < 1e-6
    assert predicted.A_d.shape == (10, 10)
    assert linearize_line(P, speed=0.0, controller="gyro", period=1e-4).max_growth < 1e-3


# ---------------------------------------------------------- sampled-data loops


def test_sampled_loop_matches_the_nonlinear_one_step_map():
    # Independent of the ZOH formula: integrate the nonlinear plant over one
    # period with the actuation held at the controller's value at the sample,
    # and difference the map z[k] -> z[k+1].
    speed, T = 2.1, 0.01
    lin = linearize_line(P, speed=speed, controller="C", period=T)

    def step(z):
        u = loop_actuation(P, EicGains(), z, speed, "C")
        sol = solve_ivp(lambda t, y: error_dynamics(P, y, u, speed), (0, T), z, rtol=1e-12, atol=1e-13)
        return sol.y[:, -1]

    z0 = line_equilibrium(speed)
    J = _fd(step, z0, h=1e-5)
    np.testing.assert_allclose(lin.A_d, J, atol=1e-6)


@pytest.mark.parametrize("controller,speed", [("C", 2.1), ("gyro", 0.0)])
def test_sampled_eigenvalues_tend_to_continuous_as_the_period_shrinks(controller, speed):
    # log(z) / T of the ZOH loop is s + O(s^2 T): each mode within |s|^2 T.
    T = 1e-5
    cont = linearize_line(P, speed=speed, controller=controller).eigenvalues
    fine = linearize_line(P, speed=speed, controller=controller, period=T).eigenvalues
    left = list(fine)
    for s in cont:
        i = int(np.argmin([abs(a - s) for a in left]))
        assert abs(left.pop(i) - s) < 1e-3 + abs(s) ** 2 * T, (s, fine)


# ----------------------------------- the loops are the Drake controller's laws


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_loop_actuation_equals_gyro_balancer_controller(seed):
    rng = np.random.default_rng(seed)
    # the continuous-time law: the controller evaluated at the state itself
    from bikebot_drake.analysis.linearization import UPRIGHT

    ctl = GyroLaw(P, orbit=UPRIGHT, moving_law="Cbar", predict_lag=False)
    for controller, mode, speed in (("gyro", STATIONARY, 0.0), ("Cbar", MOVING, 1.5)):
        p = P0 if controller == "Cbar" else P  # eps_d = 0, so the gyro acts
        ctl.params = p
        z = line_equilibrium(speed) + rng.normal(0, 1, 9) * [0.02, 0.02, 0.01, 0, 0, 0.01, 0.002, 0.002, 0.01]
        ref = line_reference(speed)
        u = loop_actuation(p, EicGains(), z, speed, controller)
        if controller == "Cbar":
            eic_u, d = eic_control(p, EicGains(), z, ref)
            eic_d = np.array([d[k] for k in DIAGNOSTIC_NAMES])
        else:
            eic_u, eic_d = np.zeros(3), np.zeros(len(DIAGNOSTIC_NAMES))
        # the previous pivot rate equal to the command, so the acceleration limit is idle
        got, _ = ctl.control(z, ref, eic_u, eic_d, mode, 0.0, 10.0, float(u[2]))
        np.testing.assert_allclose(got, u, rtol=1e-9, atol=1e-12)


# ------------------------------------------------------------- linear range


def test_linear_range_scales_and_names_the_binding_limit():
    lin = linearize_line(P, speed=2.1, controller="C")
    r = linear_range(lin, P)
    assert r.binding == min(r.roll_max, key=r.roll_max.get)
    assert r.roll_max["steer_rate"] == pytest.approx(P.steer_rate_max / r.peaks["steer_rate"])
    assert r.peaks["pivot_rate"] == 0.0  # C leaves the pivot idle
    assert linear_range(linearize_line(P, speed=0.0, controller="open"), P).peaks is None  # unstable
    # doubling the limit doubles the roll it allows
    r2 = linear_range(lin, P.replace(steer_rate_max=2 * P.steer_rate_max))
    assert r2.roll_max["steer_rate"] == pytest.approx(2 * r.roll_max["steer_rate"])


# -------------------------------------------------------------------- errors


@pytest.mark.parametrize(
    "kwargs,match",
    [
        ({"speed": -0.1, "controller": "open"}, r"speed must lie in \[0, v_max = 5\] m/s, got -0.1"),
        ({"speed": 0.3, "controller": "C"}, "below controller C's minimum v_min = 0.5"),
        ({"speed": 6.0, "controller": "gyro"}, "speed must lie in"),
        ({"speed": 1.0, "controller": "D"}, "controller must be one of"),
        ({"speed": 1.0, "controller": "C", "period": 0.0}, "period must be None or a number of seconds > 0"),
    ],
)
def test_bad_linearization_input_raises_naming_it(kwargs, match):
    with pytest.raises(ValueError, match=match):
        linearize_line(P, **kwargs)


@pytest.mark.parametrize(
    "text,match",
    [
        ("", "is not start:stop:step"),
        ("4:0.2:0.1", "empty or reversed"),
        ("-1:2:0.1", "speeds must be >= 0"),
        ("0.2:4:0", "step must be > 0"),
        ("a:b:c", "is not start:stop:step"),
    ],
)
def test_bad_speed_ranges_raise(text, match):
    with pytest.raises(ValueError, match=match):
        parse_speed_range(text)


def test_speed_range_includes_its_end():
    s = parse_speed_range("0.2:4:0.1")
    assert len(s) == 39 and s[0] == 0.2 and s[-1] == 4.0
    assert parse_speed_range("1.5").tolist() == [1.5]


# ----------------------------------------------------------------------- CLI


def test_linearize_cli_json_round_trip(tmp_path):
    path = tmp_path / "lin.json"
    argv = ["linearize", "--speed", "2.1", "--controller", "Cbar", "--period", "0.01"]
    assert main(argv + ["--gains", "a0=150,a1=22", "--json", str(path)]) == 0
    rec = json.loads(path.read_text())
    gains = EicGains(a0=150.0, a1=22.0)
    lin = linearize_line(P, gains, speed=2.1, controller="Cbar", period=0.01)
    assert rec["controller"] == "Cbar" and rec["speed_mps"] == 2.1 and rec["period_s"] == 0.01
    assert rec["gains"]["a0"] == 150.0 and rec["state_names"] == list(ERROR_STATE_NAMES)
    np.testing.assert_allclose(rec["A"], lin.A)
    np.testing.assert_allclose(rec["B"], lin.B)
    # the eigenvalues in the file are those of the matrices in the file
    z = np.array([complex(*e) for e in rec["z_eigenvalues"]])
    np.testing.assert_allclose(np.sort_complex(z), np.sort_complex(np.linalg.eigvals(rec["A_d"])), atol=1e-9)
    s = np.array([complex(*e) for e in rec["eigenvalues"]])
    np.testing.assert_allclose(np.sort_complex(np.exp(s * 0.01)), np.sort_complex(z), atol=1e-9)
    assert len(rec["state_units"]) == 9 and rec["input_names"] == ["jerk", "steer_rate", "pivot_rate"]


def test_linearization_record_of_the_standstill():
    rec = linearization_record(P, speed=0.0, controller="open", period=None)
    assert rec["equilibrium"] == "upright standstill" and rec["linear_range"]["binding"] is None
    s = np.array([complex(*e) for e in rec["eigenvalues"]])
    np.testing.assert_allclose(np.sort_complex(s), np.sort_complex(np.linalg.eigvals(rec["A"])), atol=1e-12)


def test_eigs_cli_writes_figure_json_csv_and_the_stability_boundary(tmp_path, capsys):
    out = tmp_path / "eigs"
    # on a local cluster of its own, of one worker process (the sweep on a cluster
    # equals the in-process one: test_distributed.py's eigs test)
    argv = ["eigs", "--speeds", "0.5:0.7:0.1", "--out", str(out), "--quiet", "--workers", "1"]
    assert main(argv) == 0
    text = capsys.readouterr().out
    # the stability in words, never "stable above -" (issue 15)
    assert "above -" not in text
    assert re.search(r"^open .*continuous unstable at every swept speed", text, re.M), text
    assert re.search(r"^gyro .*continuous neutral .*never asymptotically stable", text, re.M), text
    assert re.search(r"^C .*continuous stable above 0\.6\d\d m/s", text, re.M), text
    for name in ("eigs.png", "eigs.pdf", "eigs.svg", "eigs.csv", "eigs.json"):
        assert (out / name).is_file()
    rec = json.loads((out / "eigs.json").read_text())
    assert rec["speeds_mps"] == [0.5, 0.6, 0.7]
    assert set(rec["series"]) == {name for name, _, _ in SWEEP_LOOPS}
    b = rec["series"]["C"]["continuous"]["stable_above_mps"]
    assert 0.5 < b < 0.7
    assert linearize_line(P, speed=b, controller="C").stable
    assert not linearize_line(P, speed=b - 2e-3, controller="C").stable
    rows = (out / "eigs.csv").read_text().splitlines()
    # 9 eigenvalues per loop, speed and kind; the 100 Hz gyro loop carries the held
    # pivot rate its lag prediction uses (1 more)
    assert rows[0].startswith("loop,kind,speed_mps") and len(rows) == 1 + 9 * 3 * 2 * len(SWEEP_LOOPS) + 3


def test_sweep_skips_steering_loops_below_v_min():
    calls = []
    sw = eig_sweep([0.3, 1.0], P, period=0.01, loops=(("C", "C", None),), progress=lambda: calls.append(1))
    assert sw.eigenvalues["C"]["continuous"][0] is None and sw.stable["C"]["sampled"][1] is True
    assert len(calls) == 2 * 2  # the skipped speed counts too: a progress bar ends full


@pytest.mark.parametrize(
    "argv,message",
    [
        (["eigs", "--speeds", "4:0.2:0.1"], "empty or reversed"),
        (["eigs", "--speeds", ""], "is not start:stop:step"),
        (["eigs", "--speeds=-1:1:0.5"], "speeds must be >= 0"),
        (["eigs", "--period", "0"], "--period must be > 0"),
        (["linearize", "--speed", "-1"], "--speed must be >= 0 m/s"),
        (["linearize", "--speed", "1", "--gains", "a9=3"], "--gains: unknown gain 'a9'"),
        (["linearize", "--speed", "1", "--gains", "a1"], "--gains 'a1': expected NAME=VALUE"),
        (["linearize", "--speed", "1", "--period", "-0.01"], "--period must be > 0"),
        (["linearize", "--speed", "1", "--period", "fast"], "--period: 'fast' is not"),
        (["linearize", "--speed", "0.2", "--controller", "C"], "below controller C's minimum"),
        (["linearize", "--speed", "1", "--gains", "a1=0"], "EicGains.a1 must be a finite number > 0"),
    ],
)
def test_bad_cli_input_exits_2_with_one_line(argv, message, tmp_path, capsys):
    extra = ["--out", str(tmp_path), "--quiet"] if argv[0] == "eigs" else []
    assert main(argv + extra) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err

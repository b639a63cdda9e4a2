"""Theorem 1's check of a run (analysis/theorem1.py: check_run, run_errors,
violated_assumptions) on logged runs built here, without a simulation: the
bike drives straight along x (yaw, steering and roll rate of the path zero,
so r, r', r'' of the rear contact are (x, 0), (v, 0), (a, 0)) and the
reference is r minus a tracking error e_p(t) chosen in the test, the exact
solution of Eq. (17) driven by a constant d. The expected figures are the
closed forms of those solutions (matrix exponentials of the 3 x 3 companion,
||h||_1 of (s + 1)^3 = 1, of (s + 2)(s + 5) = 1/10) and P from the Kronecker
solve of A^T P + P A = -I, not the module's functions."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from scipy.linalg import expm

from bikebot_drake.analysis import theorem1 as th
from bikebot_drake.controllers import EicGains
from bikebot_drake.loop.run import Result
from bikebot_drake.plant.bikebot import STATE_NAMES
from bikebot_drake.simulation import SimulationConfig

# (s + 1)^3 for the tracking error, (s + 2)(s + 5) for the roll error: both
# impulse responses are >= 0, so ||h||_1 = H(0) = 1 / c_0
GAINS = EicGains(a0=10.0, a1=7.0, b0=1.0, b1=3.0, b2=3.0)
DT, T_END, T0 = 0.01, 3.0, 1.0
SPEED = 2.0
D = 0.4  # m/s^3, the constant disturbance of the x channel
E0 = np.array([[0.6, 0.0, 0.0], [-0.3, 0.1, 0.0]])  # e, e', e'' of x and y at t = 0
ROLL0, RATE0 = math.radians(3.0), 0.2  # the roll error (rad) and its rate (rad/s) at t0
CURV = 0.01  # rad/s^2: phi_b^e = 1e-3 t + CURV t^2


def _p_matrix(gains):
    """P of A^T P + P A = -I_6 by the Kronecker solve (not scipy's Lyapunov solver)."""
    A0 = np.array([[0, 1, 0], [0, 0, 1], [-gains.b0, -gains.b1, -gains.b2]], float)
    A = np.kron(A0, np.eye(2))
    M = np.kron(np.eye(6), A.T) + np.kron(A.T, np.eye(6))
    return np.linalg.solve(M, -np.eye(6).ravel(order="F")).reshape((6, 6), order="F"), A0


def _errors(t, gains=GAINS, d=D):
    """e, e', e'' (3, 2, N) of Eq. (17) from E0 with d = (d, 0): the exact solution."""
    _, A0 = _p_matrix(gains)
    ss = np.array([d / gains.b0, 0.0, 0.0])
    step = expm(A0 * DT)  # t is uniform from 0: e^{A t_i} = step^i
    out = np.empty((3, 2, len(t)))
    z = np.array([E0[0] - ss, E0[1]]).T
    for i in range(len(t)):
        out[:, :, i] = z + np.array([ss, 0 * ss]).T
        z = step @ z
    return out


def _roll_error(t):
    """e'' + a1 e' + a0 e = 0 through (ROLL0, RATE0) at T0: A e^-2s + B e^-5s."""
    s = t - T0
    B = -(RATE0 + 2 * ROLL0) / 3
    return (ROLL0 - B) * np.exp(-2 * s) + B * np.exp(-5 * s)


def logged_run(*, d0_scale=1.0, roll_lie_rate=0.0, roll_lie_accel=0.0, saturated=None, controller="C",
               sensors="ideal", gyro=None, n=None):  # fmt: skip
    """A Result of a straight run whose tracking error is _errors(t)."""
    t = np.arange(int(round(T_END / DT)) + 1) * DT
    if n is not None:
        t = t[:n]
    e = _errors(t)
    x = SPEED * t
    state = np.zeros((9, len(t)))
    state[0], state[3] = x, SPEED
    roll_e = 1e-3 * t + CURV * t**2
    state[6] = roll_e + _roll_error(t)
    ref = np.zeros((10, len(t)))
    ref[0], ref[1] = x - e[0, 0], -e[0, 1]
    ref[2], ref[3] = SPEED - e[1, 0], -e[1, 1]
    ref[4], ref[5] = -e[2, 0], -e[2, 1]
    d0 = d0_scale * D / SPEED * np.ones(len(t))  # ||d_p|| = v |d_0| = d0_scale * D
    diag = {
        "d_0": d0,
        "roll_e": roll_e,
        "roll_e_rate": 1e-3 + 2 * CURV * t + roll_lie_rate,
        "roll_e_accel": 2 * CURV + roll_lie_accel + 0 * t,
        "speed": SPEED + 0 * t,
        "saturated": np.zeros(len(t)) if saturated is None else saturated,
    }
    series = {"state": state, "reference": ref, "diagnostics": np.array(list(diag.values()))}
    names = {"state": STATE_NAMES, "reference": tuple(f"r{i}" for i in range(10)), "diagnostics": tuple(diag)}
    if gyro is not None:
        series["gyro_diagnostics"] = np.array([gyro[0], gyro[1]])
        names["gyro_diagnostics"] = ("d_0", "d_bar_0")
    cfg = SimulationConfig(scenario="line", controller=controller, sensors=sensors, gains=GAINS, transient=T0,
                           duration=T_END)  # fmt: skip
    return Result(config=cfg, t=t, series=series, names=names, metrics={})


# function-scoped: mutmut maps each test to the functions it reaches, and a
# module fixture's calls would count only for the first test that made it
@pytest.fixture
def run():
    return logged_run()


@pytest.fixture
def checked(run):
    return th.check_run(run)


def test_constants_are_the_extreme_eigenvalues_of_the_kronecker_p(checked):
    P, _ = _p_matrix(GAINS)
    lam = np.linalg.eigvalsh(0.5 * (P + P.T))
    assert checked["theorem1_lambda_1_s"] == pytest.approx(lam[0], rel=1e-9)
    assert checked["theorem1_lambda_2_s"] == pytest.approx(lam[-1], rel=1e-9)
    assert checked["theorem1_k1_max"] == pytest.approx(lam[0] / (2 * lam[-1] ** 2), rel=1e-9)


def test_run_errors_recover_the_chosen_error_and_its_disturbance(run):
    err = th.run_errors(run)
    e = _errors(run.t)
    np.testing.assert_allclose(err["e_x"], e.reshape(6, -1), atol=1e-12)
    np.testing.assert_allclose(err["e_p_norm"], np.hypot(e[0, 0], e[0, 1]), atol=1e-12)
    np.testing.assert_allclose(err["e_x_norm"], np.linalg.norm(e.reshape(6, -1), axis=0), atol=1e-12)
    # d = e''' + b2 e'' + b1 e' + b0 e is (D, 0) up to differencing e'' (first order at the ends)
    np.testing.assert_allclose(err["d_eff"][0], D, atol=4e-3)
    np.testing.assert_allclose(err["d_eff"][1], 0.0, atol=4e-3)
    np.testing.assert_allclose(err["d_eff_norm"], np.hypot(*err["d_eff"]), atol=1e-15)
    np.testing.assert_allclose(err["d_p_norm"], D, rtol=1e-12)
    np.testing.assert_allclose(err["d_diff_norm"], np.abs(err["d_eff_norm"] - D), atol=1e-15)
    assert np.array_equal(err["t"], run.t)


def test_the_bounds_of_a_run_against_their_closed_forms(run, checked):
    c = checked
    mask = run.t >= T0
    e = _errors(run.t)
    ep = np.hypot(e[0, 0], e[0, 1])
    ex = np.linalg.norm(e.reshape(6, -1), axis=0)
    # the error decays from t0: its sup is the sample at t0 itself
    assert c["theorem1_measured_sup_m"] == pytest.approx(ep[mask].max(), rel=1e-12)
    assert ep[mask].max() == ep[mask][0] and ep[~mask].max() > ep[mask][0]
    l1, l2 = c["theorem1_lambda_1_s"], c["theorem1_lambda_2_s"]
    k0, k1 = c["theorem1_k0_m_s3"], c["theorem1_k1_per_s3"]
    v = 0.5 * (1 / l2 - 2 * k1 * l2 / l1)
    assert c["theorem1_decay_rate_per_s"] == pytest.approx(v, rel=1e-12) and v > 0
    assert 0 <= k1 < c["theorem1_k1_max"] and k0 >= 0
    # Eq. (26) holds at every sample after t0 for the d_p of the log (= D)
    assert np.all(D <= k0 + k1 * ex[mask] + 1e-12)
    assert c["theorem1_ultimate_bound_m"] == pytest.approx(l2 / l1 * k0 / v, rel=1e-9)
    # the derived reading at t = t0: sqrt(lambda_r) ||e_x(t0)|| + lambda_r k0 / v
    bound = math.sqrt(l2 / l1) * ex[mask][0] + l2 / l1 * k0 / v
    assert c["theorem1_bound_m"] == pytest.approx(bound, rel=1e-9)
    assert ep[mask].max() <= bound and c["theorem1_holds"] is True
    assert c["theorem1_bound_paper_m"] > c["theorem1_bound_m"]
    # the bound on the run's own residual: Eq. (26) for the differenced d
    err = th.run_errors(run)
    k0e, k1e = c["theorem1_k0_effective_m_s3"], c["theorem1_k1_effective_per_s3"]
    assert np.all(err["d_eff_norm"][mask] <= k0e + k1e * ex[mask] + 1e-12)
    assert k0e == pytest.approx(D, rel=0.05) and 0 <= k1e < c["theorem1_k1_max"]
    ve = 0.5 * (1 / l2 - 2 * k1e * l2 / l1)
    eff = math.sqrt(l2 / l1) * ex[mask][0] + l2 / l1 * k0e / ve
    assert c["theorem1_bound_effective_m"] == pytest.approx(eff, rel=1e-9)
    assert c["theorem1_effective_holds"] is True
    # L1: the free response's sup from e_x(t0) (monotone here) + ||h||_1 = 1 times max ||d||
    _, A0 = _p_matrix(GAINS)
    i0 = int(np.argmax(mask))
    step, z, free = expm(A0 * 0.05), e[:, :, i0], 0.0
    for _ in range(800):  # 40 s: e^-40 of the start is left
        free = max(free, math.hypot(*z[0]))
        z = step @ z
    assert c["theorem1_l1_bound_m"] == pytest.approx(free + err["d_eff_norm"][mask].max(), rel=1e-3)
    assert c["theorem1_l1_holds"] is True
    assert c["theorem1_assumptions"] == []


def test_the_roll_bound_is_the_free_response_plus_h1_times_d_phi():
    """With the law's L phi_e, L^2 phi_e off the true rates by c1, c2,
    d_phi = c2 + a1 c1 (Eq. 27); with them exact, d_phi is only the error of
    np.gradient's one-sided ends on phi_b^e = 1e-3 t + CURV t^2: CURV in the
    acceleration and CURV DT in the rate at the last sample. The roll error
    is the free response through (ROLL0, RATE0) at t0, whose sup the closed
    form gives; ||h||_1 = 1 / a0."""
    c1, c2 = 0.01, -0.3
    base = th.check_run(logged_run())
    off = th.check_run(logged_run(roll_lie_rate=c1, roll_lie_accel=c2))
    dphi, ends = abs(c2 + GAINS.a1 * c1), CURV * (1 + GAINS.a1 * DT)
    assert off["theorem1_d_phi_max_rad_s2"] == pytest.approx(dphi, rel=1e-9)
    assert base["theorem1_d_phi_max_rad_s2"] == pytest.approx(ends, rel=1e-6)
    t = np.arange(int(round(T_END / DT)) + 1) * DT
    sampled = math.degrees(np.abs(_roll_error(t[t >= T0])).max())
    assert base["theorem1_roll_error_sup_deg"] == pytest.approx(sampled, rel=1e-12)
    assert off["theorem1_roll_error_sup_deg"] == pytest.approx(sampled, rel=1e-12)
    free = math.degrees(np.abs(_roll_error(T0 + np.linspace(0, 20, 200001))).max())
    assert free > 3.5  # the rate at t0 carries it beyond ROLL0 = 3 deg
    assert base["theorem1_roll_bound_deg"] == pytest.approx(free + math.degrees(ends / GAINS.a0), rel=1e-3)
    assert off["theorem1_roll_bound_deg"] - base["theorem1_roll_bound_deg"] == pytest.approx(
        math.degrees((dphi - ends) / GAINS.a0), rel=1e-4
    )
    assert off["theorem1_roll_holds"] is True and base["theorem1_roll_holds"] is True


def test_three_samples_after_the_transient_are_enough_two_are_not():
    i0 = int(round(T0 / DT))
    short = th.check_run(logged_run(n=i0 + 3))
    assert short["theorem1_bound_m"] is not None and short["theorem1_holds"] is not None
    none = th.check_run(logged_run(n=i0 + 2))
    assert none["theorem1_bound_m"] is None and none["theorem1_holds"] is None
    assert none["theorem1_assumptions"] == ["no samples after the transient"]
    assert none["theorem1_lambda_1_s"] == short["theorem1_lambda_1_s"] > 0
    assert none["theorem1_k1_max"] == short["theorem1_k1_max"] > 0


def test_a_logged_d_p_that_is_not_the_runs_disturbance_is_listed():
    """max | ||d|| - ||d_p|| | against EQ17_TOLERANCE x max ||d_p||: d_p at
    0.9 D is a 0.11 mismatch (listed), at 0.95 D 0.053 (not listed)."""
    listed = th.check_run(logged_run(d0_scale=0.9))["theorem1_assumptions"]
    assert len(listed) == 1 and listed[0].startswith("Eq. (17) driven by d_p of Eq. (19) alone")
    pattern = r"max \| \|\|d\|\| - \|\|d_p\|\| \| = (\S+) m/s\^3, (\S+) x max \|\|d_p\|\| = (\S+) m/s\^3$"
    m = re.search(pattern, listed[0])
    diff, ratio, dp = (float(g) for g in m.groups())
    assert diff == pytest.approx(0.1 * D, rel=0.01) and dp == pytest.approx(0.9 * D, rel=1e-3)
    assert ratio == pytest.approx(0.1 / 0.9, abs=0.006)
    assert th.check_run(logged_run(d0_scale=0.95))["theorem1_assumptions"] == []
    # no d_p at all: every mismatch is listed (no division by zero)
    zero = th.check_run(logged_run(d0_scale=0.0))["theorem1_assumptions"]
    assert len(zero) == 1 and zero[0].startswith("Eq. (17) driven by d_p of Eq. (19) alone")
    # ... and it names the missing d_p, not a ratio to the 1e-12 floor (once printed as 4e11 x)
    assert zero[0].endswith(", while max ||d_p|| = 0 m/s^3"), zero[0]


def test_saturation_sensors_and_an_early_end_are_listed_over_the_samples_after_t0(run):
    n = len(run.t)
    sat = np.zeros(n)
    i0 = int(round(T0 / DT))
    sat[:i0] = 1.0  # before t0: not counted
    after = n - i0
    sat[i0 : i0 + after // 4] = 1.0
    sat[i0 + after // 4 : i0 + after // 2] = 0.5  # at 0.5: not limited
    out = th.check_run(logged_run(saturated=sat), cause="fell at t = 3.0 s")["theorem1_assumptions"]
    assert out[0] == "the run goes on for all t >= 0: it ended early (fell at t = 3.0 s)"
    pct = 100 * (after // 4) / after
    assert out[1] == f"u_psi realised (Eq. 2): the steering command was limited on {pct:.1f} % of samples"
    assert len(out) == 2
    noisy = th.check_run(logged_run(sensors="paper"))["theorem1_assumptions"]
    assert noisy == ["e_x known exactly (full-state feedback): the law sees paper-like sensors"]
    # violated_assumptions alone over all samples counts the saturation before t0 too
    err = th.run_errors(run)
    whole = th.violated_assumptions(logged_run(saturated=sat), err)
    assert whole[0].endswith(f"limited on {100 * (i0 + after // 4) / n:.1f} % of samples")


def test_cbar_reads_d_bar_0_and_lists_where_it_exceeds_d_0():
    n = int(round(T_END / DT)) + 1
    i0 = int(round(T0 / DT))
    d0 = np.full(n, D / SPEED)
    # d-bar_0 = d_0 but larger on 50 samples after t0 (by more than 1e-9) and on 5 before
    db = d0.copy()
    db[i0 + 10 : i0 + 60] += 1e-6
    db[:5] += 1.0
    db[i0 + 30] += 5e-10  # within the tolerance: not counted
    r = logged_run(controller="Cbar", gyro=(d0, db))
    err = th.run_errors(r)
    np.testing.assert_allclose(err["d_p_norm"], SPEED * np.abs(db))
    # the EIC's own d_0 (the logged diagnostics) is not what C-bar's d_p reads
    r_eic = logged_run(controller="Cbar", d0_scale=3.0, gyro=(d0, db))
    np.testing.assert_allclose(th.run_errors(r_eic)["d_p_norm"], SPEED * np.abs(db))
    out = th.check_run(r)["theorem1_assumptions"]
    assert out == [
        f"Lemma 1 (|d-bar_0| <= |d_0|): fails on {100 * 50 / (n - i0):.1f} % of samples "
        "(gamma_w^max holds the pivot back)"
    ]
    # under C the gyro's diagnostics are not read
    assert th.check_run(logged_run(controller="C", gyro=(d0, db)))["theorem1_assumptions"] == []


# -- Lemma 1's linear comparison ---------------------------------------------------------


def test_the_jerk_channel_is_the_designed_cubic_and_the_options_reach_both_loops():
    """On a straight line the jerk disturbance enters the along-track error
    alone, which obeys the designed cubic under C and C-bar: |e_p / jerk|
    at s = j w is 1 / |s^3 + b2 s^2 + b1 s + b0| (a cubic with a resonance
    near 2 rad/s here, so the peak is not at an end of the grid). The
    eigenvalues are those of linearize_line with the same bike and gains."""
    from bikebot_drake.analysis.linearization import linearize_line
    from bikebot_drake.params import BikebotParams

    g = EicGains(b0=2.0, b1=4.2, b2=0.9)  # (s + 0.5)(s^2 + 0.4 s + 4)
    p = BikebotParams().replace(m_b=30.0)
    w = np.logspace(-1, 1, 81)
    rec = th.linear_disturbance_gains(p, g, speed=1.5, frequencies=w)
    assert rec["speed_mps"] == 1.5 and rec["frequencies_rad_s"] == w.tolist()
    cubic = 1 / np.abs((1j * w) ** 3 + g.b2 * (1j * w) ** 2 + g.b1 * (1j * w) + g.b0)
    lins = {"C": linearize_line(p, g, speed=1.5, controller="C"),
            "Cbar": linearize_line(p.replace(eps_d=0.0), g, speed=1.5, controller="Cbar")}  # fmt: skip
    for name, lin in lins.items():
        loop = rec["loops"][name]
        jerk = loop["jerk"]
        np.testing.assert_allclose(jerk["magnitude_m"], cubic, rtol=1e-9)
        assert jerk["peak_m"] == pytest.approx(cubic.max(), rel=1e-9)
        assert (
            jerk["peak_frequency_rad_s"] == w[np.argmax(cubic)] and 1.0 < jerk["peak_frequency_rad_s"] < 3.0
        )
        assert jerk["steady_state_m"] == pytest.approx(1 / g.b0, rel=1e-9)
        steer = loop["steer_rate"]
        assert len(steer["magnitude_m"]) == len(w) and steer["peak_m"] == max(steer["magnitude_m"])
        assert steer["peak_frequency_rad_s"] == w[int(np.argmax(steer["magnitude_m"]))]
        got = np.array([complex(*e) for e in loop["eigenvalues"]])
        np.testing.assert_allclose(got, np.sort_complex(lin.eigenvalues), atol=1e-9)
    # the defaults are Table 1's bike and EicGains()
    d = th.linear_disturbance_gains(speed=1.5, frequencies=w[:3])
    e = th.linear_disturbance_gains(BikebotParams(), EicGains(), speed=1.5, frequencies=w[:3])
    assert d == e
    assert d["loops"]["C"]["eigenvalues"] != th.linear_disturbance_gains(
        p, speed=1.5, frequencies=w[:3])["loops"]["C"]["eigenvalues"]  # fmt: skip


def test_the_default_frequency_grid_finds_a_resonance_peak():
    """Without ``frequencies`` the grid must still resolve the H-infinity
    norm: for the jerk channel, the peak of 1 / |p(jw)| of a cubic with a
    lightly damped pair (zeta = 0.1 at 2 rad/s), found here by a dense
    search, to 1 %."""
    g = EicGains(b0=2.0, b1=4.2, b2=0.9)
    rec = th.linear_disturbance_gains(gains=g, speed=1.5)
    w = np.asarray(rec["frequencies_rad_s"])
    assert np.all(np.isfinite(w)) and np.all(np.diff(w) > 0) and w[0] < 0.1 and w[-1] > 10.0
    dense = np.linspace(1.0, 3.0, 200001)
    peak = (1 / np.abs((1j * dense) ** 3 + g.b2 * (1j * dense) ** 2 + g.b1 * (1j * dense) + g.b0)).max()
    for name in ("C", "Cbar"):
        jerk = rec["loops"][name]["jerk"]
        assert jerk["peak_m"] == pytest.approx(peak, rel=0.01) and jerk["peak_m"] <= peak * (1 + 1e-9)
        assert len(jerk["magnitude_m"]) == len(w)


def test_a_cbar_log_without_the_gyros_diagnostics_reads_the_eics_d_0():
    r = logged_run(controller="Cbar", d0_scale=0.5)
    np.testing.assert_allclose(th.run_errors(r)["d_p_norm"], 0.5 * D, rtol=1e-12)


def test_run_errors_of_one_and_two_samples():
    """Two samples: the third derivative is their difference quotient; one: none."""
    for n in (1, 2):
        r = logged_run(n=n)
        err = th.run_errors(r)
        e = _errors(np.arange(3) * DT)
        e3 = (e[2, :, 1] - e[2, :, 0]) / DT if n == 2 else np.zeros(2)
        want = e3 + GAINS.b2 * e[2, :, 0] + GAINS.b1 * e[1, :, 0] + GAINS.b0 * e[0, :, 0]
        np.testing.assert_allclose(err["d_eff"][:, 0], want, rtol=1e-12, atol=1e-15)
        assert err["e_x"].shape == (6, n)


def test_k0_is_the_smallest_that_covers_every_sample():
    rng = np.random.default_rng(5)
    ex = rng.uniform(0.1, 3.0, 50)
    d = 0.3 + 0.2 * ex + rng.uniform(0, 0.1, 50)
    for k1 in (0.0, 0.05, 0.5):
        k0 = th.k0_for(d, ex, k1)
        slack = k0 + k1 * ex - d
        assert slack.min() == pytest.approx(0.0, abs=1e-12) and np.all(slack >= -1e-12)


def test_fit_k_finds_the_slope_of_a_linear_disturbance_on_its_grid():
    """||d|| = a + b ||e_x|| on ||e_x|| in [0, 3], b = 0.3 k1_max: the
    smallest k0 is a + 3 (b - k1) for k1 < b and a above, and v is
    proportional to 1 - k1 / k1_max, so the bound (a ratio of linear
    functions of k1 on each side) is smallest at k1 = b when a < 3 (k1_max -
    b) = 2.1 k1_max; b is a point of the documented grid j k1_max / n. With
    no disturbance every k1 ties at k0 = 0: the fastest decay, k1 = 0."""
    c = th.constants(EicGains())
    a, b = 0.5 * c.k1_max, 0.3 * c.k1_max
    ex = np.linspace(0.0, 3.0, 61)
    for reading in th.READINGS:
        k0, k1 = th.fit_k(c, a + b * ex, ex, reading)
        assert k1 == pytest.approx(b, rel=1e-9) and k0 == pytest.approx(a, rel=1e-9)
    assert th.fit_k(c, np.zeros(5), np.linspace(0, 1, 5)) == (0.0, 0.0)

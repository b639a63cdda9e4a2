"""rider/eic.py's law around the BEM: which trunk torque each mode reads, Eq.
(10)'s promise through the whole law (the plant's q'' is v^int), the time of
an infeasible equilibrium on every path, and RiderEicLaw / RiderEicController:
defaults, the warm start from the memory on the generic and the compiled
path, the inputs that must take the generic path, pickling and the period.

No simulation: each test evaluates the law a few times at one state near the
rider's steady turn (test_rider_eic.py runs the closed loop)."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest

from bikebot_drake._jets import constant
from bikebot_drake.controllers.eic_laws import V_MIN, EicGains, external_flow_jets, external_state
from bikebot_drake.params import BikebotParams
from bikebot_drake.rider import eic as reic
from bikebot_drake.rider import eic_compiled
from bikebot_drake.rider import equations as req
from bikebot_drake.rider.eic import (
    DIAGNOSTIC_NAMES,
    RiderBemInfeasibleError,
    RiderEicController,
    RiderEicLaw,
    bem_residual,
    rider_eic_control,
    solve_bem,
)
from bikebot_drake.rider.scenarios import RiderConfig

P = BikebotParams()
G = EicGains()
CFG = RiderConfig(radius=6.0, speed=2.1, start_offset=0.2)
REF = CFG.trajectory().reference_vector(0.0)


def _state():
    """Near the steady turn's BEM, off it in every angle and rate (little
    enough that the steering rate stays inside its limit)."""
    x = CFG.initial_state()
    x[6] += 0.006
    x[7], x[9], x[10] = 0.015, x[9] - 0.01, -0.012
    return x


def _v_int(x, d, gains=G):
    """v^int of Eq. (10) from the diagnostics' q_e and its derivatives."""
    k = {n: d[n] for n in DIAGNOSTIC_NAMES}
    q, qd = np.array([x[6], x[9]]), np.array([x[7], x[10]])
    q_e = np.array([k["roll_e"], k["trunk_e"]])
    dq_e = np.array([k["roll_e_rate"], k["trunk_e_rate"]])
    ddq_e = np.array([k["roll_e_accel"], k["trunk_e_accel"]])
    return ddq_e - gains.a1 * (qd - dq_e) - gains.a0 * (q - q_e)


def test_the_eic_mode_ignores_the_trunk_torque_the_measured_mode_uses_it():
    x = _state()
    u0, tau0, d0 = rider_eic_control(P, G, x, REF, trunk="eic", trunk_torque=0.0)
    u5, tau5, d5 = rider_eic_control(P, G, x, REF, trunk="eic", trunk_torque=5.0)
    np.testing.assert_array_equal(u5, u0)
    assert tau5 == tau0 and d5 == d0
    um, taum, dm = rider_eic_control(P, G, x, REF, trunk="measured", trunk_torque=5.0)
    assert taum == 5.0 and dm["trunk_torque"] == 5.0
    # the BEM holds 5 N m on the trunk: q_e moves, and each solves Eq. (9) with its torque
    assert abs(dm["trunk_e"] - d0["trunk_e"]) > 1e-3
    speed, _, _, w, _, u_psi = (constant(j) for j in external_flow_jets(G, external_state(P, x), REF))
    tol = 1e-9 * P.m_b * P.g * P.h_b
    for d, tau in ((d0, 0.0), (dm, 5.0)):
        F = bem_residual(P, d["roll_e"], d["trunk_e"], speed, w, u_psi, tau, x[8])
        assert np.all(np.abs(F) < tol), (tau, F)


@pytest.mark.parametrize("trunk", ["eic", "measured"])
def test_the_plant_under_the_law_accelerates_q_as_v_int(trunk):
    # Eq. (10): q'' = v^int exactly (both rows with Eq. 10's tau_h; the roll row with a
    # measured tau_h, which the law passes through), at a state where nothing saturates
    x = _state()
    tau = 3.0 if trunk == "measured" else 0.0
    u, tau_h, d = rider_eic_control(P, G, x, REF, trunk=trunk, trunk_torque=tau)
    assert d["saturated"] == 0.0
    v = _v_int(x, d)
    qdd = req.roll_accels(P, x, u, tau_h)
    if trunk == "eic":
        np.testing.assert_allclose(qdd, v, rtol=1e-9, atol=1e-9)
        assert tau_h != 0.0
    else:
        assert tau_h == 3.0
        assert qdd[0] == pytest.approx(v[0], abs=1e-9)
        assert abs(qdd[1] - v[1]) > 1e-3  # the trunk follows its torque, not v^int


def test_an_infeasible_equilibrium_names_its_time_on_every_path(monkeypatch):
    x = _state()
    with pytest.raises(RiderBemInfeasibleError, match=r"^t = 2\.500 s: no bikebot-rider") as e:
        solve_bem(P, 2.0, 0.0, 0.0, 900.0, 0.0, time=2.5)
    assert e.value.time == 2.5 and e.value.trunk_torque == 900.0
    with pytest.raises(RiderBemInfeasibleError, match=r"^t = 1\.250 s") as e:
        rider_eic_control(P, G, x, REF, trunk="measured", trunk_torque=900.0, time=1.25)
    assert e.value.time == 1.25
    inputs = {"state": x, "reference": REF, "trunk_torque": np.array([900.0])}
    for backend in ("off", "python"):
        monkeypatch.setenv("BIKEBOT_COMPILE", backend)
        law = RiderEicLaw(P, G, trunk="measured")
        with pytest.raises(RiderBemInfeasibleError, match=r"^t = 0\.750 s") as e:
            law(0.75, inputs, np.zeros(3))
        assert e.value.time == 0.75, backend


def test_the_law_keeps_its_arguments_and_defaults():
    law = RiderEicLaw()
    assert (law.params, law.gains, law.trunk, law.v_min) == (BikebotParams(), EicGains(), "eic", V_MIN)
    p, g = P.replace(m_h=40.0), EicGains(a0=150.0, a1=25.0)
    law = RiderEicLaw(p, g, "measured", 1.5)
    assert (law.params, law.gains, law.trunk, law.v_min) == (p, g, "measured", 1.5)
    with pytest.raises(ValueError, match=r"RiderEicController\.trunk must be one of \('eic', 'measured'\)"):
        RiderEicLaw(trunk="passive")
    with pytest.raises(ValueError, match=r"^rider_eic_control: trunk must be one of .* got 'passive'"):
        reic.RiderInternal("passive")


def _recording(monkeypatch, module):
    """Replace ``module.solve_bem`` by one that records each call's guess."""
    seen = []
    real = module.solve_bem

    def solve(*a, guess=None, **k):
        seen.append(None if guess is None else np.array(guess, float))
        return real(*a, guess=guess, **k)

    monkeypatch.setattr(module, "solve_bem", solve)
    return seen


@pytest.mark.parametrize("backend", ["off", "python"])
@pytest.mark.parametrize("trunk", ["eic", "measured"])
def test_the_memory_is_newtons_warm_start_and_the_outputs_are_the_laws(backend, trunk, monkeypatch):
    monkeypatch.setenv("BIKEBOT_COMPILE", backend)
    seen = _recording(monkeypatch, reic if backend == "off" else eic_compiled)
    x, tau = _state(), 4.0
    inputs = {"state": x, "reference": REF, "trunk_torque": np.array([tau])}
    law = RiderEicLaw(P, G, trunk=trunk)
    cold, memory = law(0.0, inputs, np.zeros(3))
    warm_start = np.array([0.11, -0.02])
    warm, _ = law(0.0, inputs, np.array([*warm_start, 1.0]))
    assert seen[0] is None and len(seen) == 2
    np.testing.assert_array_equal(seen[1], warm_start)
    u, tau_h, d = rider_eic_control(P, G, x, REF, trunk=trunk, trunk_torque=tau)
    for out in (cold, warm):
        np.testing.assert_allclose(out["actuation"], u, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(out["trunk_torque"], [tau_h], rtol=1e-9, atol=1e-12)
        want = [d[k] for k in DIAGNOSTIC_NAMES]
        np.testing.assert_allclose(out["diagnostics"], want, rtol=1e-9, atol=1e-12)
        assert out["diagnostics"].dtype == np.float64
    if trunk == "measured":
        assert tau_h == tau
    # the memory is this sample's q_e and "warm"
    np.testing.assert_allclose(memory, [d["roll_e"], d["trunk_e"], 1.0], rtol=1e-9)


def test_only_float64_vectors_at_speed_take_the_compiled_path(monkeypatch):
    monkeypatch.setenv("BIKEBOT_COMPILE", "python")
    fast = _recording(monkeypatch, eic_compiled)
    generic = _recording(monkeypatch, reic)
    law = RiderEicLaw(P, G, v_min=1.0)
    x = _state()
    ok = {"state": x, "reference": REF, "trunk_torque": np.array([0.0])}
    law(0.0, ok, np.zeros(3))
    assert (len(fast), len(generic)) == (1, 0)
    for bad in (
        {"reference": REF.astype(np.float32)},
        {"state": x.astype(np.float32)},
        {"trunk_torque": np.array([0.0], np.float32)},
    ):
        law(0.0, {**ok, **bad}, np.zeros(3))
        assert (len(fast), len(generic)) == (1, 1), bad
        generic.clear()
    at_v_min = x.copy()
    at_v_min[3] = 1.0  # the law runs at v_min (LowSpeedError is below it), compiled
    law(0.0, {**ok, "state": at_v_min}, np.zeros(3))
    assert (len(fast), len(generic)) == (2, 0)


def test_a_pickled_law_drops_its_compiled_cache_and_gives_the_same_outputs(monkeypatch):
    monkeypatch.setenv("BIKEBOT_COMPILE", "python")
    law = RiderEicLaw(P, G)
    inputs = {"state": _state(), "reference": REF, "trunk_torque": np.array([0.0])}
    a, _ = law(0.0, inputs, np.zeros(3))
    assert law._compiled
    copy = pickle.loads(pickle.dumps(law))
    assert copy._compiled is None and law._compiled
    assert (copy.params, copy.gains, copy.trunk, copy.v_min) == (law.params, law.gains, law.trunk, law.v_min)
    b, _ = copy(0.0, inputs, np.zeros(3))
    np.testing.assert_array_equal(b["actuation"], a["actuation"])


def test_the_controller_system_samples_the_configured_law():
    c = RiderEicController()
    assert (c.period, c.offset) == (0.01, 0.0)
    assert (c.law.params, c.law.gains, c.law.trunk, c.law.v_min) == (
        BikebotParams(),
        EicGains(),
        "eic",
        V_MIN,
    )
    assert c.GetUniquePeriodicDiscreteUpdateAttribute().period_sec() == 0.01
    p, g = P.replace(m_h=40.0), EicGains(a0=150.0)
    c = RiderEicController(p, g, "measured", 0.02, 1.5)
    assert (c.period, c.law.params, c.law.gains, c.law.trunk, c.law.v_min) == (0.02, p, g, "measured", 1.5)
    assert RiderEicController(period=0.05).GetUniquePeriodicDiscreteUpdateAttribute().period_sec() == 0.05
    for bad in (None, 0.0, -0.01, math.nan):
        with pytest.raises(ValueError, match=rf"^RiderEicController\.period must be > 0 s, got {bad!r}"):
            RiderEicController(period=bad)


def _counting(calls):
    def res(*a):
        calls.append(a)
        return bem_residual(P, *a)

    return res


@pytest.mark.parametrize(
    "args", [(2.1, 0.35, 0.0, 0.0, 0.0), (3.0, -0.5, 0.4, 5.0, 0.3), (1.2, 0.2, -0.3, -3.0, -0.5)]
)
def test_newton_converges_quadratically_on_the_given_residual(args, monkeypatch):
    # each iteration is one residual and four for the central-difference Jacobian; from the
    # default start 2 iterations reach 1e-11 m_b g h_b, from 0.05 rad off the root 3; allow one
    # more. A slower (linear) convergence, or a loop that never stops early, needs more.
    monkeypatch.setattr(reic, "bem_residual", None)  # the given residual only (the compiled path's)
    calls = []
    q = solve_bem(P, *args, residual=_counting(calls))
    assert len(calls) <= 16, len(calls)
    F = bem_residual(P, *q, *args)  # this module's reference to the real one
    assert np.all(np.abs(F) < reic.BEM_RELATIVE_TOLERANCE * P.m_b * P.g * P.h_b)
    calls.clear()
    q2 = solve_bem(P, *args, guess=q + 0.05, residual=_counting(calls))
    assert len(calls) <= 21, len(calls)
    np.testing.assert_allclose(q2, q, atol=1e-9)
    assert all(len(a) == 7 and a[2:] == tuple(float(v) for v in args) for a in calls)


def test_the_solve_hook_gets_the_bem_arguments_and_its_root_is_used():
    x = _state()
    x[8] = 0.4  # the pivot reaches the solve
    seen = []

    def solve(*a):
        seen.append(a)
        return solve_bem(P, *a)

    tau = 2.5
    want = reic.bem_derivatives(P, G, x, REF, tau)
    got = reic.bem_derivatives(P, G, x, REF, tau, solve=solve)
    speed, _, _, w, _, u_psi = (constant(j) for j in external_flow_jets(G, external_state(P, x), REF))
    assert seen == [(speed, w, u_psi, tau, 0.4)]
    for a, b in zip(got, want, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-14)
    # the root the hook returns is the one the derivatives start from
    shifted = reic.bem_derivatives(P, G, x, REF, tau, solve=lambda *a: solve_bem(P, *a) + 1e-3)
    np.testing.assert_allclose(shifted[0], want[0] + 1e-3, atol=1e-15)


def test_the_defaults_are_the_eic_trunk_at_zero_torque_and_v_min_reaches_the_law():
    from bikebot_drake.controllers.eic_laws import LowSpeedError

    x = _state()
    u, tau_h, d = rider_eic_control(P, G, x, REF)
    u2, tau2, d2 = rider_eic_control(P, G, x, REF, trunk="eic", trunk_torque=0.0)
    np.testing.assert_array_equal(u, u2)
    assert (tau_h, d) == (tau2, d2)
    u, tau_h, d = rider_eic_control(P, G, x, REF, trunk="measured")
    u2, tau2, d2 = rider_eic_control(P, G, x, REF, trunk="measured", trunk_torque=0.0)
    np.testing.assert_array_equal(u, u2)
    assert tau_h == tau2 == 0.0 and d == d2
    internal = reic.RiderInternal()
    assert (internal.trunk, internal.trunk_torque) == ("eic", 0.0)
    assert reic.RiderInternal("measured").extra_inputs() == {"trunk_torque": 0.0}
    with pytest.raises(LowSpeedError):
        rider_eic_control(P, G, x, REF, v_min=3.0)  # 2.1 m/s is below it


@pytest.mark.parametrize("name", ["speed", "yaw_rate", "yaw_accel", "trunk_torque", "pivot"])
@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_a_non_finite_bem_input_is_refused_by_name(name, bad):
    args = dict(speed=2.0, yaw_rate=0.3, yaw_accel=0.1, trunk_torque=1.0, pivot=0.2)
    args[name] = bad
    with pytest.raises(ValueError, match=rf"^rider solve_bem: {name} must be finite, got {bad!r}$"):
        solve_bem(P, *args.values())


def test_an_infeasible_bem_names_its_inputs_and_the_starts_tried():
    with pytest.raises(RiderBemInfeasibleError) as e:
        solve_bem(P, 2.0, 0.3, -0.25, 900.0, 0.1)
    err = e.value
    assert (err.speed, err.yaw_rate, err.yaw_accel, err.trunk_torque, err.time) == (
        2.0,
        0.3,
        -0.25,
        900.0,
        None,
    )
    assert str(err).startswith(
        "no bikebot-rider balance equilibrium (Eq. 9) with |phi_b|, |phi_b + phi_h| < 90 deg for speed "
        "2.000 m/s, yaw rate 0.300 rad/s, u_psi^ext -0.250 rad/s^2, trunk torque 900.000 N m: "
        "Newton did not converge from 27 starts (|F| = ["
    )
    assert err.reason.startswith("Newton did not converge from 27 starts")  # guess, default, 5 x 5 grid


def test_the_starts_are_the_guess_the_default_then_the_grid():
    first, default = np.array([0.1, 0.2]), np.array([0.3, 0.0])
    starts = list(reic._starts(first, default))
    assert len(starts) == 27
    np.testing.assert_array_equal(starts[0], first)
    np.testing.assert_array_equal(starts[1], default)
    # a 5 x 5 grid of (phi_b, phi_b + phi_h) over +-60 deg, phi_b the outer loop
    grid = [(b, h) for b in (-60, -30, 0, 30, 60) for h in (-60, -30, 0, 30, 60)]
    got = [(math.degrees(s[0]), math.degrees(s[0] + s[1])) for s in starts[2:]]
    np.testing.assert_allclose(got, grid, atol=1e-12)


def test_the_grid_finds_a_root_the_first_two_starts_miss(monkeypatch):
    # a residual whose only root is at phi_b = -50 deg, phi_b + phi_h = 25 deg, and which
    # Newton cannot leave near the upright (flat there: a zero Jacobian); starts 0.6 rad from
    # the root see a plane
    root = np.radians([-50.0, 75.0])

    def residual(roll, trunk, *args):
        d = np.array([roll, trunk]) - root
        return np.where(np.hypot(*d) < 0.6, 10.0 * d, 10.0)

    calls = []
    q = solve_bem(P, 2.0, 0.3, 0.0, 0.0, 0.0, residual=lambda *a: (calls.append(a), residual(*a))[1])
    np.testing.assert_allclose(q, root, atol=1e-9)
    # the two first starts fail at once, then grid starts until one is near enough
    assert len(calls) < 27 * 5


def _linear(root, calls):
    """F = 10 (q - root): one exact Newton step reaches the root."""

    def res(roll, trunk, *args):
        calls.append((roll, trunk))
        return 10.0 * (np.array([roll, trunk]) - root)

    return res


def test_a_start_at_the_root_takes_one_residual_and_the_guess_is_that_start():
    calls = []
    root = np.array([0.3, -0.1])
    q = solve_bem(P, 2.0, 0.3, 0.0, 0.0, 0.0, guess=root, residual=_linear(root, calls))
    np.testing.assert_array_equal(q, root)
    assert len(calls) == 1


def test_newton_steps_at_most_0_2_rad_and_stops_outside_the_domain():
    tol = 1e-9
    calls = []
    root = np.array([0.9, -0.6])
    x, F = reic._newton(P, (), np.zeros(2), tol, residual=_linear(root, calls))
    np.testing.assert_allclose(x, root, atol=1e-12)
    # 0.9 rad in steps of at most 0.2: 5 steps, each 1 + 4 residuals, then the converged check
    points = np.array(calls[::5])
    assert len(calls) == 26
    assert np.all(np.max(np.abs(np.diff(points, axis=0)), axis=1) <= 0.2 + 1e-12)
    # a root beyond |phi_b| < 90 deg (its trunk in range): Newton gives up on leaving
    for far in ([2.0, -0.5], [0.5, 1.2]):  # phi_b, then phi_b + phi_h beyond 90 deg
        x, F = reic._newton(P, (), np.zeros(2), tol, residual=_linear(np.array(far), []))
        assert x is None, far


def test_newton_accepts_a_root_met_at_its_last_iteration_only():
    # F = (q - r)^5: Newton's step cuts the distance by 4/5 (linear convergence), so after
    # k steps |F| = (0.1 0.8^k)^5 (the distance stays far above the Jacobian's 1e-7 step);
    # with the tolerance between k = 39 and k = 40 the 40th and last step meets it, between
    # 40 and 41 none does
    r = np.array([0.2, 0.1])

    def res(roll, trunk, shift):  # the root moved by the solve's argument
        return (np.array([roll, trunk]) - r - shift) ** 5

    F = [(0.1 * 0.8**k) ** 5 for k in (39, 40, 41)]
    x, _ = reic._newton(P, (0.05,), r - 0.05, math.sqrt(F[0] * F[1]), residual=res)
    assert x is not None and np.all(np.abs(x - r - 0.05) < 0.1 * 0.8**39)
    x, last = reic._newton(P, (0.05,), r - 0.05, math.sqrt(F[1] * F[2]), residual=res)
    assert x is None and np.all(np.abs(last) > math.sqrt(F[1] * F[2]))


def test_the_generic_law_passes_v_min_and_a_cold_build_traces_the_solve_hook(monkeypatch):
    from bikebot_drake.controllers.eic_laws import LowSpeedError

    monkeypatch.setenv("BIKEBOT_COMPILE", "off")
    inputs = {"state": _state(), "reference": REF, "trunk_torque": np.array([0.0])}
    with pytest.raises(LowSpeedError):
        RiderEicLaw(P, G, v_min=3.0)(0.0, inputs, np.zeros(3))  # 2.1 m/s
    # the compiled pieces built from nothing (the cache may hold them from an earlier test)
    monkeypatch.setenv("BIKEBOT_COMPILE", "python")
    monkeypatch.setattr(eic_compiled, "_CACHE", {})
    out, _ = RiderEicLaw(P, G)(0.0, inputs, np.zeros(3))
    u, _, _ = rider_eic_control(P, G, inputs["state"], REF)
    np.testing.assert_allclose(out["actuation"], u, rtol=1e-9, atol=1e-12)

"""Fast tests of analysis/roa.py's behaviour, the module's mutation-testing
selection (docs/testing.md, scores): RoaConfig's checks and defaults, the
grid and its flattening, the recovery criterion on constructed end states,
the element-wise fallback of a failing law, the stops' hit times, RK4
against an accurate integration, the batch against the Drake Simulator on a
handful of states (final states, targets, falls) and against itself run one
element at a time, and the result's map, area and round trip. Horizons are
short (0.3-0.5 s): each test takes a second or less."""

import json
import math
import time

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from bikebot_drake.analysis import roa
from bikebot_drake.controllers import eic_laws
from bikebot_drake.params import BikebotParams
from bikebot_drake.plant import equations as eq

D = math.radians
P = BikebotParams()


def _states(cfg, pts_deg):
    """(9, N) released states of ``cfg`` from (roll deg, roll rate deg/s)."""
    pts = np.radians(np.array(pts_deg, float).reshape(-1, 2))
    return roa.initial_states(cfg, pts[:, 0], pts[:, 1])


# --- RoaConfig: defaults and one-line errors ----------------------------------


def test_axis_defaults_follow_the_controller_and_explicit_values_stay():
    eic = roa.RoaConfig(speed=2.0)
    assert (eic.roll_max, eic.roll_rate_max) == pytest.approx((D(30.0), D(90.0)), rel=1e-15)
    gyro = roa.RoaConfig(controller="gyro", speed=0.0)
    assert (gyro.roll_max, gyro.roll_rate_max) == pytest.approx((D(3.0), D(10.0)), rel=1e-15)
    mine = roa.RoaConfig(controller="gyro", speed=0.0, roll_max=0.2, roll_rate_max=0.7)
    assert (mine.roll_max, mine.roll_rate_max) == (0.2, 0.7)
    # the boundaries of the checks are allowed
    roa.RoaConfig(grid=3, substeps=1, speed=P.v_max)
    roa.RoaConfig(speed=eic_laws.V_MIN)
    assert roa.RoaConfig(speed=2.0).replace(grid=5).grid == 5


def test_a_change_of_controller_by_replace_takes_the_new_controllers_axis_defaults():
    # RoaConfig().replace(controller="gyro") kept the EIC's 30 deg, 90 deg/s
    # (found by the mutation round): __post_init__ fills only None fields
    made = roa.RoaConfig(controller="gyro", speed=0.0)
    replaced = roa.RoaConfig(speed=2.0).replace(controller="gyro", speed=0.0)
    assert (replaced.roll_max, replaced.roll_rate_max) == (made.roll_max, made.roll_rate_max)
    back = replaced.replace(controller="eic", speed=2.0)
    assert (back.roll_max, back.roll_rate_max) == pytest.approx((D(30.0), D(90.0)), rel=1e-15)
    # a half-width the user set, given now or before, stays
    assert roa.RoaConfig(speed=2.0).replace(controller="gyro", speed=0.0, roll_max=0.2).roll_max == 0.2
    mine = roa.RoaConfig(speed=2.0, roll_rate_max=0.7).replace(controller="gyro", speed=0.0)
    assert mine.roll_rate_max == 0.7 and mine.roll_max == made.roll_max


BAD = [
    (dict(controller="pid"), "RoaConfig.controller must be one of ('eic', 'gyro'), got 'pid'"),
    (dict(grid=2), "RoaConfig.grid must be an integer >= 3, got 2"),
    (dict(grid=5.0), "RoaConfig.grid must be an integer >= 3, got 5.0"),
    (dict(substeps=0), "RoaConfig.substeps must be an integer >= 1, got 0"),
    (dict(substeps=2.0), "RoaConfig.substeps must be an integer >= 1, got 2.0"),
    *[
        (dict([(name, v)]), f"RoaConfig.{name} must be a finite number > 0, got {v!r}")
        for name in ("roll_max", "roll_rate_max", "horizon", "period", "roll_tol", "rate_tol")
        for v in (0.0, -1.0, math.inf, math.nan, "1")
    ],
    (dict(speed=-0.1), "RoaConfig.speed must lie in [0, v_max = 5] m/s, got -0.1"),
    (dict(speed=5.01), "RoaConfig.speed must lie in [0, v_max = 5] m/s, got 5.01"),
    (dict(speed=math.nan), "RoaConfig.speed must lie in [0, v_max = 5] m/s, got nan"),
    (dict(speed="2"), "RoaConfig.speed must lie in [0, v_max = 5] m/s, got '2'"),
    (dict(speed=0.4), "RoaConfig.speed = 0.4 m/s is below the EIC controller's minimum 0.5 m/s"),
    (
        dict(controller="gyro", speed=1.0),
        "RoaConfig.speed = 1 m/s: the gyro's region is computed at standstill (with the steering at zero "
        "the roll dynamics do not depend on the speed)",
    ),
]


@pytest.mark.parametrize("changes, message", BAD, ids=[m[:40] for _, m in BAD])
def test_bad_config_raises_one_line_naming_the_option_and_value(changes, message):
    assert P.v_max == 5.0  # the messages below quote Table 1's v_max
    with pytest.raises(ValueError) as info:
        roa.RoaConfig(**changes)
    assert str(info.value) == message


# --- the grid ----------------------------------------------------------------


def test_axes_span_both_half_widths_and_flatten_roll_rate_major():
    cfg = roa.RoaConfig(speed=2.0, grid=5, roll_max=0.2, roll_rate_max=0.9)
    rolls, rates = cfg.axes()
    np.testing.assert_allclose(rolls, [-0.2, -0.1, 0.0, 0.1, 0.2], rtol=0, atol=1e-15)
    np.testing.assert_allclose(rates, [-0.9, -0.45, 0.0, 0.45, 0.9], rtol=0, atol=1e-15)
    roll, rate = cfg.grid_states()
    assert roll.shape == rate.shape == (25,)
    for i_rate in range(5):
        for i_roll in range(5):
            k = i_rate * 5 + i_roll
            assert (roll[k], rate[k]) == (rolls[i_roll], rates[i_rate])


def test_initial_states_release_upright_at_the_origin_at_speed():
    cfg = roa.RoaConfig(speed=1.5)
    x = roa.initial_states(cfg, np.array([0.1, -0.2, 0.3]), 0.5)  # one rate for all
    assert x.shape == (9, 3)
    s = roa.BikebotState(x)
    np.testing.assert_array_equal(s.speed, 1.5)
    np.testing.assert_array_equal(s.roll, [0.1, -0.2, 0.3])
    np.testing.assert_array_equal(s.roll_rate, 0.5)
    others = [
        i for i, n in enumerate(roa.BikebotState.get_fields()) if n not in ("speed", "roll", "roll_rate")
    ]
    assert not x[others].any()


def test_the_reference_is_a_line_at_the_speed_or_rest_through_the_horizon():
    line = roa.trajectory(roa.RoaConfig(speed=1.5, horizon=4.0))
    rest = roa.trajectory(roa.RoaConfig(controller="gyro", speed=0.0, horizon=4.0))
    assert type(line).__name__ == "Line" and line.speed == 1.5 and line.duration > 4.0
    assert type(rest).__name__ == "Rest" and rest.duration > 4.0
    assert line.params is P or line.params == P


def test_drake_config_runs_the_loop_of_the_region():
    from bikebot_drake.simulation import SimulationConfig
    from bikebot_drake.whipple_simulation import WhippleConfig

    cfg = roa.RoaConfig(speed=1.5, horizon=2.5, period=0.02)
    sim = roa.drake_config(cfg)
    assert isinstance(sim, SimulationConfig) and not isinstance(sim, WhippleConfig)
    assert (sim.scenario, sim.speed, sim.controller) == ("line", 1.5, "C")
    assert (sim.duration, sim.period, sim.transient) == (2.5, 0.02, 0.0)
    gyro = roa.RoaConfig(controller="gyro", speed=0.0, orbit=roa.OrbitGains(amplitude=0.0, b=3.0))
    g = roa.drake_config(gyro, "whipple")
    assert isinstance(g, WhippleConfig) and g.scenario == "stationary" and g.orbit == gyro.orbit
    with pytest.raises(ValueError, match=r"^roa model must be one of \('bikebot', 'whipple'\), got 'x'$"):
        roa.drake_config(cfg, "x")


# --- the recovery criterion on constructed end states ------------------------


def test_criterion_needs_no_fall_no_failure_and_roll_and_rate_near_the_target():
    cfg = roa.RoaConfig(speed=2.0, roll_tol=0.01, rate_tol=0.03)
    n = 8
    final = np.full((9, n), 5.0)  # every other entry far off: only roll and rate count
    target = np.full(n, 0.2)
    final[6], final[7] = 0.2, 0.0
    final[6, 1] = 0.2 + 0.0099  # just inside roll_tol
    final[6, 2] = 0.2 - 0.0101  # just outside
    final[6, 3] = 0.0  # upright, but the target is 0.2: off by 20 roll_tol
    final[7, 4] = -0.0299  # just inside rate_tol
    final[7, 5] = 0.03  # exactly rate_tol: |rate| < rate_tol fails
    fell = np.zeros(n, bool)
    failed = np.zeros(n, bool)
    fell[6], failed[7] = True, True  # end state on target, but fell / failed
    sat = np.zeros(n, bool)
    out = roa._outcome(cfg, fell, failed, final, target, sat)
    np.testing.assert_array_equal(out.recovered, [1, 1, 0, 0, 1, 0, 0, 0])
    assert out.fell is fell and out.failed is failed and out.saturated is sat
    assert out.final_state is final and out.target is target


# --- the element-wise fallback of a law that raises --------------------------


class _Doubler(roa.Law):
    """A law that doubles its input and counts in its memory, and raises
    EicError on any batch holding an input above 1."""

    inputs = {"u": ("a",), "k": ("b",)}
    outputs = {"y": ("a2", "s")}
    memory_names = ("count",)

    def __call__(self, time, inputs, memory):
        u = np.asarray(inputs["u"], float)
        if (u > 1).any():
            raise eic_laws.EicError("too big")
        k = np.asarray(inputs["k"], float)
        return {"y": np.vstack([2 * u[0] + k[0], u[0] + time])}, memory + 1


def test_call_law_runs_element_by_element_where_the_batch_raises():
    law = _Doubler()
    u = np.array([[0.5, 3.0, -1.0]])
    memory = np.array([[10.0, 20.0, 30.0]])
    k = np.array([[7.0]])  # shared by the batch: passed whole to each element
    out, mem, ok = roa.call_law(law, 0.25, {"u": u, "k": k}, memory)
    np.testing.assert_array_equal(ok, [True, False, True])
    np.testing.assert_array_equal(out["y"], [[8.0, 0.0, 5.0], [0.75, 0.0, -0.75]])
    np.testing.assert_array_equal(mem, [[11.0, 20.0, 31.0]])  # the failed element's memory kept
    assert mem.dtype == float
    # a batch that does not raise is one call
    out, mem, ok = roa.call_law(law, 0.0, {"u": u[:, [0, 2]], "k": k}, memory[:, :2])
    assert ok.all() and ok.shape == (2,)
    np.testing.assert_array_equal(out["y"][0], [8.0, 5.0])
    # an error not listed propagates
    with pytest.raises(eic_laws.EicError):
        roa.call_law(law, 0.0, {"u": u, "k": k}, memory, errors=(KeyError,))


def test_an_element_below_the_eic_minimum_fails_alone():
    cfg = roa.RoaConfig(speed=2.0, horizon=0.3)
    x0 = _states(cfg, [(2.0, 0.0), (2.0, 0.0), (-1.0, 5.0)])
    x0[3, 1] = 0.3  # below V_MIN: the EIC law raises for this element only
    out = roa.simulate_batch(cfg, x0, compiled=False)
    np.testing.assert_array_equal(out.failed, [False, True, False])
    assert not out.fell.any() and not out.recovered[1]
    alone = roa.simulate_batch(cfg, x0[:, [0, 2]], compiled=False)
    np.testing.assert_array_equal(out.final_state[:, [0, 2]], alone.final_state)
    np.testing.assert_array_equal(out.target[[0, 2]], alone.target)


# --- the stops and the integration --------------------------------------------


def test_time_to_stops_is_the_distance_over_the_held_rate():
    x = np.zeros((9, 5))
    u = np.zeros((3, 5))
    x[5] = [0.0, 0.1, P.steer_max, 0.2, 0.0]
    u[1] = [2.0, -0.5, 1.0, 0.0, 0.0]  # toward +stop, toward -stop, on the stop outward, still
    x[8] = [0.3, -0.2, 0.0, P.phi_w_max, -P.phi_w_max]
    u[2] = [-3.0, 1.0, 0.0, -1.0, -2.0]  # toward -stop, +stop, still, back inside, outward at -stop
    steer, pivot = roa._time_to_stops(P, x, u)
    np.testing.assert_allclose(steer[:2], [P.steer_max / 2.0, (P.steer_max + 0.1) / 0.5], rtol=1e-14)
    assert np.isinf(steer[2:]).all() and (steer[2:] > 0).all()
    np.testing.assert_allclose(pivot[:2], [(P.phi_w_max + 0.3) / 3.0, (P.phi_w_max + 0.2) / 1.0], rtol=1e-14)
    assert np.isinf(pivot[2:]).all() and (pivot[2:] > 0).all()


def _accurate(x0, u, t_end):
    """solve_ivp of the plant under a held actuation, with no stop on the way."""
    sol = solve_ivp(lambda t, y: eq.plant_dynamics(P, y, u), (0, t_end), x0, rtol=1e-12, atol=1e-13)
    return sol.y[:, -1]


def test_rk4_steps_agree_with_an_accurate_integration_to_fifth_order():
    x0 = np.array([0.0, 0.0, 0.1, 2.0, 0.3, 0.1, D(5.0), D(-10.0), 0.2])
    u = np.array([0.5, 0.4, -0.6])
    errs = []
    for h in (0.02, 0.01):
        x = roa._rk4(P, x0[:, None], u[:, None], h)[:, 0]
        errs.append(np.abs(x - _accurate(x0, u, h)).max())
    assert errs[1] < 1e-9
    assert errs[0] / errs[1] > 16  # local error O(h^5): 32x per halving (>16 allows rounding)
    # a sample without a stop on the way: substeps RK4 steps, no stop reached
    x, down, reached = roa._hold_sample(P, x0[:, None].copy(), u[:, None], 0.01, 2)
    np.testing.assert_allclose(x[:, 0], _accurate(x0, u, 0.01), rtol=0, atol=1e-11)
    assert not down[0] and not reached[0]


def test_a_step_that_meets_both_stops_splits_at_each():
    """The steering and the pivot reach their stops 2 ms and 6 ms into one
    10 ms step: both land on their stops and the state matches an
    event-by-event accurate integration."""
    x0 = np.array([0.0, 0.0, 0.0, 2.0, 0.0, P.steer_max - 0.002, D(2.0), D(-3.0), -(P.phi_w_max - 0.006)])
    u = np.array([0.2, 1.0, -1.0])
    x, reached = roa._step(P, x0[:, None].copy(), u[:, None], 0.01)
    assert reached[0]
    assert x[5, 0] == P.steer_max and x[8, 0] == -P.phi_w_max

    def rhs(t, y):
        return eq.plant_dynamics(P, y, u)

    y, t = x0.copy(), 0.0
    for angle in (5, 8):
        limit = P.steer_max if angle == 5 else P.phi_w_max

        def hit(t, y, angle=angle, limit=limit):
            return abs(y[angle]) - limit

        hit.terminal = True
        sol = solve_ivp(rhs, (t, 0.01), y, events=hit, rtol=1e-12, atol=1e-13)
        y, t = sol.y[:, -1].copy(), sol.t[-1]
        y[angle] = np.sign(y[angle]) * limit
    y = solve_ivp(rhs, (t, 0.01), y, rtol=1e-12, atol=1e-13).y[:, -1]
    np.testing.assert_allclose(x[:, 0], y, rtol=0, atol=1e-9)


def test_a_sample_marks_a_roll_past_the_fall_angle_on_the_way():
    x0 = np.zeros((9, 2))
    x0[3] = 2.0
    x0[6] = P.roll_fall - D(0.05)
    x0[7] = [D(30.0), D(-30.0)]  # 0.3 deg in 10 ms: past the fall angle, or back inside
    x, down, reached = roa._hold_sample(P, x0, np.zeros((3, 2)), 0.01, 2)
    np.testing.assert_array_equal(down, [True, False])
    assert not reached.any()


# --- the batch against Drake and against itself -------------------------------

#: (controller, speed, (roll deg, roll rate deg/s)): one that falls, ones that
#: saturate the steering, ones that do neither.
DRAKE_CASES = [
    ("eic", 2.0, [(0, 20), (8, 0), (20, 0), (25, 60), (-3, -40)]),
    ("gyro", 0.0, [(0, 6), (1.5, 0), (0.5, -3)]),
]


@pytest.mark.parametrize("controller, speed, pts", DRAKE_CASES, ids=["eic", "gyro"])
def test_the_batch_ends_where_the_drake_simulator_ends(controller, speed, pts):
    """Same final states (to the integrators' accuracy: Drake's
    error-controlled RK3 at 1e-6 against RK4 of 5 ms), same targets phi_b^e,
    same falls, on the generic and on the compiled batch."""
    cfg = roa.RoaConfig(controller=controller, speed=speed, horizon=0.5, roll_tol=D(3.0), rate_tol=D(20.0))
    x0 = _states(cfg, pts)
    generic = roa.simulate_batch(cfg, x0, compiled=False)
    drake = [roa.simulate_drake(cfg, x0[:, j]) for j in range(x0.shape[1])]
    for out in (generic, roa.simulate_batch(cfg, x0)):
        for j, r in enumerate(drake):
            assert (out.fell[j], out.failed[j], out.recovered[j]) == (r["fell"], r["failed"], r["recovered"])
            np.testing.assert_allclose(out.final_state[:, j], r["final_state"], rtol=0, atol=2e-5)
            if not r["fell"]:
                assert out.target[j] == pytest.approx(r["target"], abs=1e-6)
        np.testing.assert_array_equal(out.saturated, generic.saturated)
    if controller == "eic":  # what the cases are for
        assert generic.fell.any() and generic.saturated.any() and generic.recovered.any()
        assert (~generic.fell & ~generic.recovered).any()
        assert np.abs(generic.target).max() > D(5.0)  # phi_b^e far from 0: the target matters
        # a fallen element's final state is where it fell, not later
        j = int(np.argmax(generic.fell))
        assert P.roll_fall < abs(generic.final_state[6, j]) < P.roll_fall + D(2.0)


def test_a_batch_is_its_elements_run_alone():
    cfg = roa.RoaConfig(speed=2.0, horizon=0.4)
    x0 = _states(cfg, [(25, 60), (0, 20), (20, 0), (-3, -40)])
    x0[0, 2] = math.nan  # a non-finite state fails at once
    out = roa.simulate_batch(cfg, x0, compiled=False)
    assert out.fell[0] and out.failed[2] and not out.fell[2] and not out.failed[[1, 3]].any()
    for j in range(4):
        one = roa.simulate_batch(cfg, x0[:, j : j + 1], compiled=False)
        for name in ("recovered", "fell", "failed", "saturated", "target"):
            np.testing.assert_array_equal(getattr(out, name)[j], getattr(one, name)[0], err_msg=name)
        np.testing.assert_array_equal(out.final_state[:, j], one.final_state[:, 0])


def test_more_substeps_converge_and_the_horizon_is_the_number_of_samples():
    cfg = roa.RoaConfig(speed=2.0, horizon=0.3, substeps=1)
    x0 = _states(cfg, [(3, 10)])

    def final(**changes):
        return roa.simulate_batch(cfg.replace(**changes), x0, compiled=False).final_state[:, 0]

    ref = final(substeps=16)
    err1, err4 = (np.abs(final(substeps=s) - ref).max() for s in (1, 4))
    assert 0 < err4 < err1 / 16  # RK4: the error falls as h^4 with the substeps
    # one period more is a different end state; the x travelled is about speed * T on a line
    assert final(horizon=0.31)[0] > final()[0] + 0.9 * 2.0 * 0.01
    assert final()[0] == pytest.approx(2.0 * 0.3, rel=0.02)


def test_memory0_and_t0_start_the_gyro_from_a_given_pivot_rate():
    """The gyro's law reads its held pivot rate from memory0 once t0 >= one
    period; 1-D and (1, N) memories broadcast alike; from rest at t0 = 0 is
    the default memory."""
    cfg = roa.RoaConfig(controller="gyro", speed=0.0, horizon=0.2)
    x0 = _states(cfg, [(0.5, 0.0), (0.5, 0.0)])
    rest = roa.simulate_batch(cfg, x0, compiled=False)
    np.testing.assert_array_equal(
        roa.simulate_batch(cfg, x0, memory0=np.zeros(1), compiled=False).final_state, rest.final_state
    )
    one = roa.simulate_batch(cfg, x0, memory0=np.array([2.0]), t0=0.5)
    two = roa.simulate_batch(cfg, x0, memory0=np.array([[2.0, 2.0]]), t0=0.5)
    np.testing.assert_array_equal(one.final_state, two.final_state)
    assert np.abs(one.final_state - rest.final_state).max() > 1e-3  # the pivot rate carried over
    other = roa.simulate_batch(cfg, x0, memory0=np.array([[2.0, -2.0]]), t0=0.5)
    np.testing.assert_array_equal(other.final_state[:, 0], one.final_state[:, 0])
    assert not np.array_equal(other.final_state[:, 1], one.final_state[:, 1])


def test_the_compiled_batch_refuses_a_memory0_and_a_missing_kernel(monkeypatch):
    from bikebot_drake.analysis import roa_compiled

    cfg = roa.RoaConfig(controller="gyro", speed=0.0, horizon=0.1)
    x0 = _states(cfg, [(0.5, 0.0)])
    msg = r"^simulate_batch\(compiled=True\) starts from rest at t0 = 0: pass memory0=None, t0=0$"
    with pytest.raises(ValueError, match=msg):
        roa.simulate_batch(cfg, x0, memory0=np.zeros(1), compiled=True)
    with pytest.raises(ValueError, match=msg):
        roa.simulate_batch(cfg, x0, t0=0.01, compiled=True)
    monkeypatch.setattr(roa_compiled, "available", lambda: False)
    with pytest.raises(ValueError, match=r"^simulate_batch\(compiled=True\) needs numba and BIKEBOT_COMPILE"):
        roa.simulate_batch(cfg, x0, compiled=True)
    # without the kernel the default is the generic batch
    np.testing.assert_array_equal(
        roa.simulate_batch(cfg, x0).final_state, roa.simulate_batch(cfg, x0, compiled=False).final_state
    )


def test_deferred_elements_are_finished_by_the_generic_batch(monkeypatch):
    """The kernel hands back the elements it cannot finish (its BEM loop did
    not converge); their outcome is the generic batch's."""
    from bikebot_drake.analysis import roa_compiled

    cfg = roa.RoaConfig(speed=2.0, horizon=0.3, roll_tol=D(3.0), rate_tol=D(20.0))
    x0 = _states(cfg, [(25, 60), (3, 10), (20, 0)])
    real = roa_compiled.simulate_compiled

    def defer_all(cfg_, x):
        final, status, target, saturated, rest = real(cfg_, x)
        status = np.full_like(status, roa_compiled.DEFERRED)
        return np.zeros_like(final), status, np.zeros_like(target), np.zeros_like(saturated), rest

    monkeypatch.setattr(roa_compiled, "simulate_compiled", defer_all)
    out = roa.simulate_batch(cfg, x0, compiled=True)
    generic = roa.simulate_batch(cfg, x0, compiled=False)
    for name in ("recovered", "fell", "failed", "saturated", "target", "final_state"):
        np.testing.assert_array_equal(getattr(out, name), getattr(generic, name), err_msg=name)
    assert generic.fell.any() and generic.saturated.any() and generic.recovered.any()


# --- the sampled region: its map, area, lookup and round trip ------------------


@pytest.fixture(scope="module")
def region():
    cfg = roa.RoaConfig(
        speed=2.0,
        grid=3,
        horizon=0.3,
        roll_max=D(6.0),
        roll_rate_max=D(40.0),
        roll_tol=D(3.0),
        rate_tol=D(20.0),
    )
    return roa.sampled_roa(cfg)


def test_the_map_holds_each_grid_point_at_rate_row_and_roll_column(region):
    cfg = region.config
    rolls, rates = cfg.axes()
    np.testing.assert_array_equal(region.rolls, rolls)
    np.testing.assert_array_equal(region.roll_rates, rates)
    assert region.recovered.shape == (3, 3) and region.recovered.dtype == bool
    for i_rate in range(3):
        for i_roll in range(3):
            x0 = roa.initial_states(cfg, np.array([rolls[i_roll]]), np.array([rates[i_rate]]))
            alone = roa.simulate_batch(cfg, x0, compiled=False).recovered[0]
            assert region.recovered[i_rate, i_roll] == alone
    assert 0 < region.recovered.sum() < 9  # both outcomes, or the checks below test little
    assert not np.array_equal(region.recovered, region.recovered.T)  # rows and columns differ
    cell = (2 * 6.0 / 2) * (2 * 40.0 / 2)  # deg x deg/s
    assert region.area_deg2_per_s == pytest.approx(region.recovered.sum() * cell, rel=1e-12)
    assert region.fraction == pytest.approx(region.recovered.sum() / 9, rel=1e-15)
    assert region.wall_s >= 0


def test_contains_looks_up_the_nearest_grid_point_and_is_false_outside(region):
    rolls, rates = region.rolls, region.roll_rates
    dr, dw = rolls[1] - rolls[0], rates[1] - rates[0]
    for i_rate in range(3):
        for i_roll in range(3):
            want = region.recovered[i_rate, i_roll]
            # the grid point and a point 0.4 cell away in each axis
            for a, b in ((0, 0), (0.4, -0.4), (-0.4, 0.4)):
                assert region.contains(rolls[i_roll] + a * dr, rates[i_rate] + b * dw) == want
    assert not region.contains(rolls[0] - 0.6 * dr, 0.0)
    assert not region.contains(rolls[-1] + 0.6 * dr, 0.0)
    assert not region.contains(0.0, rates[0] - 0.6 * dw)
    assert not region.contains(0.0, rates[-1] + 0.6 * dw)
    got = region.contains(np.array([rolls[0], rolls[2]]), np.array([rates[2], rates[0]]))
    np.testing.assert_array_equal(got, [region.recovered[2, 0], region.recovered[0, 2]])
    assert region.contains(np.zeros((2, 2)), 0.0).shape == (2, 2)
    assert region.contains(0.0, 0.0).dtype == bool


def test_a_region_survives_json(region):
    d = region.to_dict()
    assert {type(v) for row in d["recovered"] for v in row} == {int}  # 0/1 in the file
    back = roa.RoaResult.from_dict(json.loads(json.dumps(region.to_dict())))
    assert back.config == region.config
    np.testing.assert_array_equal(back.rolls, region.rolls)
    np.testing.assert_array_equal(back.roll_rates, region.roll_rates)
    np.testing.assert_array_equal(back.recovered, region.recovered)
    assert back.recovered.dtype == bool
    assert (back.area_deg2_per_s, back.fraction, back.wall_s) == (
        region.area_deg2_per_s,
        region.fraction,
        region.wall_s,
    )


# --- agreement() and the engine's task -----------------------------------------


def test_agreement_counts_what_the_batch_and_drake_say(monkeypatch):
    cfg = roa.RoaConfig(
        speed=2.0, grid=3, horizon=0.3, roll_max=D(25.0), roll_rate_max=D(60.0), roll_tol=D(3.0)
    )
    a = roa.agreement(cfg, 4, seed=3)
    roll, rate = cfg.grid_states()
    pick = np.random.default_rng(3).choice(9, size=4, replace=False)
    x0 = roa.initial_states(cfg, roll[pick], rate[pick])
    batch = roa.simulate_batch(cfg, x0, compiled=False)
    drake = [roa.simulate_drake(cfg, x0[:, j])["recovered"] for j in range(4)]
    assert a["n"] == 4 and a["agree"] == sum(b == d for b, d in zip(batch.recovered, drake, strict=True))
    assert a["fraction"] == a["agree"] / 4
    assert a["recovered"] == batch.recovered.sum() and a["saturated"] == batch.saturated.sum()
    assert a["saturated"] > 0
    # the per-state times share out the call's own time (an invariant, not a speed target)
    t = time.perf_counter()
    b = roa.agreement(cfg, 3, seed=3)
    wall = time.perf_counter() - t
    assert 0 < 3 * (b["batch_s_per_ic"] + b["drake_s_per_ic"]) <= wall
    assert b["batch_s_per_ic"] > 0 and b["drake_s_per_ic"] > 0
    # no states: nothing disagrees
    none = roa.agreement(cfg, 0)
    assert (none["n"], none["agree"], none["fraction"], none["disagreements"]) == (0, 0, 1.0, [])
    # every grid point once when n reaches the grid's size
    assert roa.agreement(cfg.replace(horizon=0.05), 100)["n"] == 9
    # a disagreement names the point and both answers: make Drake say the opposite
    monkeypatch.setattr(
        roa, "_drake_recovered", lambda item: not roa.simulate_batch(item[0], item[1][:, None]).recovered[0]
    )
    d = roa.agreement(cfg, 2, seed=1)
    pick = np.random.default_rng(1).choice(9, size=2, replace=False)
    assert d["agree"] == 0 and d["fraction"] == 0.0
    got = d["disagreements"]
    assert [(r, w) for r, w, _, _ in got] == [(float(roll[k]), float(rate[k])) for k in pick]
    assert all(b != dr for _, _, b, dr in got)


def test_drake_chunk_classifies_each_state_of_the_payload():
    cfg = roa.RoaConfig(speed=2.0, horizon=0.3)
    x0 = _states(cfg, [(25, 60), (0.3, 0.5)])
    got = roa.drake_chunk({"roa": cfg.to_dict(), "x0": x0.T.tolist()})
    assert got == [roa.simulate_drake(cfg, x0[:, j])["recovered"] for j in range(2)] == [False, True]


def test_agreement_on_the_engine_equals_the_one_process_run():
    """The engine's path (chunks of 8 states through drake_chunk, here on the
    in-process engine) gives the same counts and disagreements as the loop
    in this process; 9 states make two chunks, the second of one state."""
    cfg = roa.RoaConfig(
        speed=2.0, grid=3, horizon=0.3, roll_max=D(25.0), roll_rate_max=D(60.0), roll_tol=D(3.0)
    )
    here = roa.agreement(cfg, 9)
    engine = roa.agreement(cfg, 9, scheduler="in-process")
    for key in ("n", "agree", "fraction", "saturated", "recovered", "disagreements"):
        assert engine[key] == here[key], key
    assert here["n"] == 9 and 0 < here["recovered"] < 9


def test_a_whipple_release_starts_from_the_released_state():
    """simulate_drake(model="whipple"): the Whipple bicycle released at the
    state's roll, roll rate, steer, pivot and speed; over 20 ms it moves
    as the kinematic plant released there does (roll, pivot, distance), and
    its released steer is its own (a release at zero steer ends elsewhere)."""
    cfg = roa.RoaConfig(speed=2.0, horizon=0.02)
    x0 = _states(cfg, [(3.0, 10.0)])[:, 0]
    x0[5], x0[8] = 0.05, 0.1  # steer, pivot
    w = roa.simulate_drake(cfg, x0, "whipple")
    b = roa.simulate_drake(cfg, x0)
    xw, xb = w["final_state"], b["final_state"]
    assert xw.shape == (9,) and not (w["fell"] or w["failed"] or w["recovered"])
    assert abs(xw[6] - x0[6]) > 2e-3  # the roll moved ...
    assert xw[6] == pytest.approx(xb[6], abs=5e-4)  # ... as the kinematic plant's did
    assert xw[7] == pytest.approx(xb[7], abs=0.02) and xw[7] > 0.5 * x0[7]
    assert xw[8] == pytest.approx(x0[8], abs=1e-6) and xw[3] == pytest.approx(2.0, abs=0.01)
    assert xw[0] == pytest.approx(2.0 * 0.02, rel=0.01)
    assert w["target"] != 0.0  # the EIC's phi_b^e of the Whipple run's last sample
    straight = x0.copy()
    straight[5] = 0.0
    assert abs(roa.simulate_drake(cfg, straight, "whipple")["final_state"][5] - xw[5]) > 0.01


def test_the_region_times_itself_within_the_call():
    cfg = roa.RoaConfig(speed=2.0, grid=3, horizon=0.05)
    t = time.perf_counter()
    res = roa.sampled_roa(cfg)
    assert 0 < res.wall_s <= time.perf_counter() - t  # an invariant, not a speed target


def test_a_non_finite_release_fails_in_drake_as_in_the_batch():
    cfg = roa.RoaConfig(speed=2.0, horizon=0.1)
    x0 = _states(cfg, [(1.0, 0.0)])
    x0[7, 0] = math.nan
    r = roa.simulate_drake(cfg, x0[:, 0])
    out = roa.simulate_batch(cfg, x0, compiled=False)
    assert r["failed"] and out.failed[0]
    assert not (r["fell"] or r["recovered"] or out.fell[0] or out.recovered[0])


def test_drake_measures_the_roll_from_the_target_and_never_recovers_a_fall():
    # released at 20 deg: at T = 0.3 s the roll is still far from phi_b^e, on
    # the other side of upright from it (so |roll + target| would pass)
    cfg = roa.RoaConfig(speed=2.0, horizon=0.3, roll_tol=D(10.0), rate_tol=D(200.0))
    r = roa.simulate_drake(cfg, _states(cfg, [(20.0, 0.0)])[:, 0])
    roll, target = r["final_state"][6], r["target"]
    assert not (r["fell"] or r["failed"])
    assert abs(roll + target) < cfg.roll_tol < abs(roll - target)  # the premise
    assert not r["recovered"]
    # a fall, with tolerances that any end state meets
    loose = roa.RoaConfig(controller="gyro", speed=0.0, horizon=3.0, roll_tol=D(89.0), rate_tol=D(1e4))
    r = roa.simulate_drake(loose, _states(loose, [(20.0, 0.0)])[:, 0])
    assert r["fell"] and not r["failed"] and not r["recovered"]


def test_drake_config_carries_the_regions_bike_and_gains():
    p, g = P.replace(m_b=60.0), roa.EicGains(a0=150.0, a1=22.0)
    for cfg in (
        roa.RoaConfig(speed=1.5, horizon=2.5, period=0.02, params=p, gains=g),
        roa.RoaConfig(controller="gyro", speed=0.0, horizon=2.5, period=0.02, params=p, gains=g),
    ):
        for model in roa.DRAKE_MODELS:
            sim = roa.drake_config(cfg, model)
            assert (sim.params, sim.gains, sim.period, sim.duration, sim.transient) == (p, g, 0.02, 2.5, 0.0)


def test_the_batch_runs_the_regions_bike_gains_orbit_and_period():
    p, g = P.replace(m_b=60.0), roa.EicGains(a0=150.0, a1=22.0)
    eic = roa.RoaConfig(speed=2.0, params=p, gains=g)
    law = roa.loop_laws(eic)
    assert (law.params, law.gains) == (p, g)
    orbit = roa.OrbitGains(amplitude=0.0, b=2.0)
    gyro = roa.RoaConfig(controller="gyro", speed=0.0, params=p, gains=g, orbit=orbit, period=0.02)
    law = roa.loop_laws(gyro)
    assert (law.params, law.gains, law.orbit, law.period) == (p, g, orbit, 0.02)
    for cfg in (eic, gyro):
        assert roa.trajectory(cfg).params == p

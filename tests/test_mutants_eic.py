"""EicLaw (controllers/eic.py) without a simulation: its arguments, the
compiled float path against the generic one, the warm start it keeps in
memory, the fall-backs to the generic path, and the "idle" low-speed mode
column by column against eic_control (docs/testing.md, mutation scores)."""

import math
import pickle

import numpy as np
import pytest

from bikebot_drake._compile import CompiledDomainError
from bikebot_drake.controllers import eic as eic_mod
from bikebot_drake.controllers.eic import PAPER_PERIOD, EicController, EicLaw
from bikebot_drake.controllers.eic_laws import (
    DIAGNOSTIC_NAMES,
    V_MIN,
    EicGains,
    LowSpeedError,
    eic_control,
)
from bikebot_drake.params import BikebotParams
from bikebot_drake.plant import equations as eq
from bikebot_drake.plant.bikebot import ACTUATION_NAMES, STATE_NAMES
from bikebot_drake.trajectories import Circle
from bikebot_drake.trajectories.source import REFERENCE_NAMES

P = BikebotParams()
TRAJ = Circle(radius=6.0, speed=2.1)
T = 1.3
REF = TRAJ.reference_vector(T)


def _state(speed=None, droll=0.03):
    s = TRAJ.initial_state(T)
    v = s["speed"] if speed is None else speed
    steer = float(eq.steer_for_yaw_rate(P, v, s["yaw_rate"], droll))
    return np.array([s["x"] + 0.05, s["y"] - 0.02, s["yaw"], v, s["accel"], steer, droll, 0.1, 0.2])


def _inputs(x, ref=REF):
    return {"state": x, "reference": ref}


class _Spy:
    """Wraps a callable and records its calls' arguments."""

    def __init__(self, f):
        self.f, self.calls = f, []

    def __call__(self, *args, **kwargs):
        self.calls.append((args, kwargs))
        return self.f(*args, **kwargs)


def _compiled_spy(law):
    law(T, _inputs(_state()), np.zeros(2))  # builds the compiled path
    assert law._compiled, "the compiled path is on in these tests"
    spy = _Spy(law._compiled)
    law._compiled = spy
    return spy


# ------------------------------------------------------------ arguments


def test_defaults_names_and_ports():
    law = EicLaw()
    assert law.params == BikebotParams() and law.gains == EicGains()
    assert (law.v_min, law.on_low_speed) == (V_MIN, "raise")
    assert law.name == "eic_controller"
    assert law.inputs == {"state": STATE_NAMES, "reference": REFERENCE_NAMES}
    assert law.outputs == {"actuation": ACTUATION_NAMES, "diagnostics": DIAGNOSTIC_NAMES}
    assert tuple(law.memory_names) == ("roll_e_guess", "warm")
    q, g = P.replace(m_b=30.0), EicGains(a0=100.0)
    law = EicLaw(q, g, v_min=0.8, on_low_speed="idle")
    assert (law.params, law.gains, law.v_min, law.on_low_speed) == (q, g, 0.8, "idle")


@pytest.mark.parametrize("v_min", [0, 0.0, -0.5, math.nan, math.inf, "1", None])
def test_bad_v_min_is_named(v_min):
    with pytest.raises(ValueError, match=r"^EicController\.v_min must be > 0 m/s, got "):
        EicLaw(v_min=v_min)


def test_bad_low_speed_mode_is_named():
    with pytest.raises(
        ValueError, match=r"^EicController\.on_low_speed must be 'raise' or 'idle', got 'stop'$"
    ):
        EicLaw(on_low_speed="stop")


def test_the_system_is_sampled_at_the_paper_period_or_continuous():
    assert PAPER_PERIOD == 0.01
    system = EicController()
    assert system.period == PAPER_PERIOD and system.offset == 0.0
    event = system.GetUniquePeriodicDiscreteUpdateAttribute()
    assert (event.period_sec(), event.offset_sec()) == (PAPER_PERIOD, 0.0)
    assert EicController(period=0.05).GetUniquePeriodicDiscreteUpdateAttribute().period_sec() == 0.05
    cont = EicController(period=None)
    assert cont.period is None and cont.GetUniquePeriodicDiscreteUpdateAttribute() is None
    assert cont.HasDirectFeedthrough(0, 0)
    q, g = P.replace(m_b=30.0), EicGains(a0=100.0)
    law = EicController(q, g, 0.02, 0.7, "idle").law
    assert (law.params, law.gains, law.v_min, law.on_low_speed) == (q, g, 0.7, "idle")
    with pytest.raises(ValueError, match=r"^EicController\.period must be None or > 0 s, got 0"):
        EicController(period=0)


# ----------------------------------------------------- the compiled path


def test_compiled_and_generic_paths_agree_and_set_the_warm_start():
    fast, slow = EicLaw(), EicLaw()
    slow._compiled = False  # the generic path
    x = _state()
    for memory in (np.zeros(2), np.array([0.01, 1.0])):
        out_f, mem_f = fast(T, _inputs(x), memory)
        out_g, mem_g = slow(T, _inputs(x), memory)
        np.testing.assert_allclose(out_f["actuation"], out_g["actuation"], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(out_f["diagnostics"], out_g["diagnostics"], rtol=1e-9, atol=1e-12)
        assert out_f["actuation"].shape == (3,) and out_f["diagnostics"].shape == (len(DIAGNOSTIC_NAMES),)
        roll_e = out_g["diagnostics"][DIAGNOSTIC_NAMES.index("roll_e")]
        np.testing.assert_allclose(mem_f, [roll_e, 1.0], rtol=1e-9)
        np.testing.assert_allclose(mem_g, [roll_e, 1.0], rtol=1e-9)
    u, d = eic_control(P, EicGains(), x, REF, time=T)
    np.testing.assert_allclose(out_f["actuation"], u, rtol=1e-9, atol=1e-12)


def test_the_compiled_path_gets_the_warm_start_and_the_time():
    law = EicLaw()
    spy = _compiled_spy(law)
    x = _state()
    law(T, _inputs(x), np.array([0.04, 1.0]))
    (xa, ra, guess, t), _ = spy.calls[-1]
    assert guess == 0.04 and type(guess) is float and t == T and type(t) is float
    np.testing.assert_array_equal(xa, x)
    np.testing.assert_array_equal(ra, REF)
    for warm in (0.0, 0.5):  # not warm yet: no guess (warm must exceed 0.5)
        law(T, _inputs(x), np.array([0.04, warm]))
        assert spy.calls[-1][0][2] is None


def test_the_generic_path_gets_the_warm_start_only_when_every_sample_is_warm(monkeypatch):
    law = EicLaw()
    law._compiled = False
    spy = _Spy(eic_control)
    monkeypatch.setattr(eic_mod, "eic_control", spy)
    x = _state()
    law(T, _inputs(x), np.array([0.04, 1.0]))
    kw = spy.calls[-1][1]
    assert kw["guess"] == 0.04 and kw["time"] == T and kw["v_min"] == V_MIN
    law(T, _inputs(x), np.array([0.04, 0.5]))
    assert spy.calls[-1][1]["guess"] is None
    xb = np.stack([x, x], axis=1)
    law(T, _inputs(xb, REF[:, None]), np.array([[0.04, 0.05], [1.0, 0.0]]))
    assert spy.calls[-1][1]["guess"] is None
    law(T, _inputs(xb, REF[:, None]), np.array([[0.04, 0.05], [1.0, 1.0]]))
    np.testing.assert_array_equal(spy.calls[-1][1]["guess"], [0.04, 0.05])


def test_non_float_vectors_take_the_generic_path():
    law = EicLaw()
    spy = _compiled_spy(law)
    x = _state()
    n = len(spy.calls)
    law(T, _inputs(x.astype(np.float32)), np.zeros(2))  # another dtype
    law(T, _inputs(x), np.zeros(2, np.float32))
    law(T, _inputs(x[:, None], REF[:, None]), np.zeros((2, 1)))  # a batch of one
    law(T, _inputs(x, np.append(REF, 0.0)[:10].astype(np.float32)), np.zeros(2))
    assert len(spy.calls) == n
    law(T, _inputs(x), np.zeros(2))
    assert len(spy.calls) == n + 1


def test_a_domain_error_or_no_answer_of_the_compiled_path_falls_back_to_the_generic_one():
    ref_law = EicLaw()
    ref_law._compiled = False
    x = _state()
    expected, mem = ref_law(T, _inputs(x), np.zeros(2))
    for behaviour in ("raise", "none"):
        law = EicLaw()

        def compiled(*args, behaviour=behaviour):
            if behaviour == "raise":
                raise CompiledDomainError("log of a negative number")
            return None

        law._compiled = compiled
        out, new = law(T, _inputs(x), np.zeros(2))
        np.testing.assert_allclose(out["actuation"], expected["actuation"], rtol=1e-12)
        np.testing.assert_allclose(new, mem, rtol=1e-12)


def test_the_compiled_path_is_built_once_and_not_pickled():
    law = EicLaw()
    law(T, _inputs(_state()), np.zeros(2))
    built = law._compiled
    law(T, _inputs(_state()), np.zeros(2))
    assert law._compiled is built
    copy = pickle.loads(pickle.dumps(law))
    assert copy._compiled is None and law._compiled is built
    assert copy.params == law.params and copy.gains == law.gains and copy.v_min == law.v_min
    out_a, _ = law(T, _inputs(_state()), np.zeros(2))
    out_b, _ = copy(T, _inputs(_state()), np.zeros(2))
    np.testing.assert_allclose(out_a["actuation"], out_b["actuation"], rtol=1e-12)


# ---------------------------------------------------------- low speeds


def test_below_v_min_a_float_sample_raises_with_its_time_or_idles():
    with pytest.raises(LowSpeedError) as info:
        EicLaw()(2.5, _inputs(_state(speed=0.4)), np.zeros(2))
    assert info.value.time == 2.5 and info.value.speed == pytest.approx(0.4)
    idle = EicLaw(on_low_speed="idle")
    memory = np.array([0.07, 1.0])
    out, new = idle(2.5, _inputs(_state(speed=0.4)), memory)
    np.testing.assert_array_equal(out["actuation"], np.zeros(3))
    np.testing.assert_array_equal(out["diagnostics"], np.zeros(len(DIAGNOSTIC_NAMES)))
    np.testing.assert_array_equal(new, memory)
    # v_min itself runs (the compiled path), and so does a custom v_min above the speed
    law = EicLaw(v_min=0.9)
    spy = _compiled_spy(law)
    n = len(spy.calls)
    law(T, _inputs(_state(speed=0.9)), np.zeros(2))
    assert len(spy.calls) == n + 1
    with pytest.raises(LowSpeedError):
        law(T, _inputs(_state(speed=0.85)), np.zeros(2))
    assert len(spy.calls) == n + 1


def test_idle_batch_masks_the_slow_samples_and_keeps_their_memory():
    law = EicLaw(on_low_speed="idle", v_min=1.0)
    x = np.stack([_state(), _state(speed=0.6), _state(speed=1.8)], axis=1)
    ref = np.repeat(REF[:, None], 3, axis=1)
    memory = np.array([[0.0, 0.11, 0.0], [0.0, 0.0, 0.0]])  # the slow one not warm yet
    out, new = law(T, _inputs(x, ref), memory)
    assert out["actuation"].shape == (3, 3) and out["diagnostics"].shape == (len(DIAGNOSTIC_NAMES), 3)
    np.testing.assert_array_equal(out["actuation"][:, 1], 0.0)
    np.testing.assert_array_equal(out["diagnostics"][:, 1], 0.0)
    np.testing.assert_array_equal(new[:, 1], [0.11, 0.0])
    for k in (0, 2):  # the others as eic_control gives them alone
        u, d = eic_control(P, EicGains(), x[:, k], REF, time=T, v_min=1.0)
        np.testing.assert_allclose(out["actuation"][:, k], u, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(
            out["diagnostics"][:, k], [d[n] for n in DIAGNOSTIC_NAMES], rtol=1e-9, atol=1e-12
        )
        np.testing.assert_allclose(new[:, k], [d["roll_e"], 1.0], rtol=1e-9)
    np.testing.assert_array_equal(x[3], [_state()[3], 0.6, 1.8])  # the input is not changed


def test_idle_at_exactly_v_min_runs_and_at_standstill_gives_zeros():
    law = EicLaw(on_low_speed="idle", v_min=1.0)
    rest = _state()
    rest[3] = 0.0
    x = np.stack([_state(speed=1.0), rest], axis=1)
    out, new = law(T, _inputs(x, np.repeat(REF[:, None], 2, axis=1)), np.zeros((2, 2)))
    u, d = eic_control(P, EicGains(), x[:, 0], REF, time=T, v_min=1.0)
    np.testing.assert_allclose(out["actuation"][:, 0], u, rtol=1e-9, atol=1e-12)
    assert new[1, 0] == 1.0
    np.testing.assert_array_equal(out["actuation"][:, 1], 0.0)  # zeros, not NaN, at v = 0
    np.testing.assert_array_equal(out["diagnostics"][:, 1], 0.0)
    out, new = law(T, _inputs(rest), np.array([0.2, 1.0]))  # a float sample at rest
    np.testing.assert_array_equal(out["actuation"], np.zeros(3))
    np.testing.assert_array_equal(out["diagnostics"], np.zeros(len(DIAGNOSTIC_NAMES)))
    np.testing.assert_array_equal(new, [0.2, 1.0])


def test_with_compiling_off_the_law_runs_the_generic_path(monkeypatch):
    monkeypatch.setenv("BIKEBOT_COMPILE", "off")
    law = EicLaw()
    out, new = law(T, _inputs(_state()), np.zeros(2))
    assert law._compiled is False
    u, d = eic_control(P, EicGains(), _state(), REF, time=T)
    np.testing.assert_allclose(out["actuation"], u, rtol=1e-12)
    np.testing.assert_allclose(new, [d["roll_e"], 1.0], rtol=1e-12)


def test_idle_batch_all_slow_returns_zeros_and_the_memory():
    law = EicLaw(on_low_speed="idle")
    x = np.stack([_state(speed=0.2), _state(speed=0.3)], axis=1)
    memory = np.array([[0.01, 0.02], [1.0, 0.0]])
    out, new = law(T, _inputs(x, np.repeat(REF[:, None], 2, axis=1)), memory)
    np.testing.assert_array_equal(out["actuation"], np.zeros((3, 2)))
    np.testing.assert_array_equal(out["diagnostics"], np.zeros((len(DIAGNOSTIC_NAMES), 2)))
    np.testing.assert_array_equal(new, memory)
    with pytest.raises(LowSpeedError):
        EicLaw()(T, _inputs(x, np.repeat(REF[:, None], 2, axis=1)), memory)

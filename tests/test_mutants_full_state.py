"""analysis/full_state.py beyond tests/test_full_state.py: the shapes'
records and defaults, the stops' boundary, the rejection sampler's
bookkeeping, the search's record (its statement, its counts, its extents
by hand), the option checks of FullStateSettings with their messages, and
what study_estimate hands to the search. Stand-in loops (``recovers``)
throughout: no simulation here but one short batch."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from bikebot_drake.analysis import full_state as fs
from bikebot_drake.analysis import sos
from bikebot_drake.analysis.roa import RoaConfig

_EIC = RoaConfig(speed=2.0, horizon=2.0)
_GYRO = RoaConfig(speed=0.0, controller="gyro")


def _all(X):
    return np.ones(X.shape[1], bool)


def test_a_shape_records_its_halfwidths_with_their_units_and_refuses_a_wrong_count():
    h = np.arange(1.0, 9.0)
    d = fs.box_shape(_EIC, h).to_dict()
    assert d == {
        "name": "box",
        "description": "box, the given half-widths",
        "halfwidths": {"along (m)": 1.0, "cross (m)": 2.0, "yaw (rad)": 3.0, "speed (m/s)": 4.0,
                       "accel (m/s^2)": 5.0, "steer (rad)": 6.0, "roll (rad)": 7.0, "roll_rate (rad/s)": 8.0},
    }  # fmt: skip
    bad = fs.Shape("box", "gyro", None, (1.0, 2.0), "two half-widths for three coordinates")
    with pytest.raises(ValueError):
        bad.to_dict()


def test_the_default_box_is_the_taylor_models_scale_and_says_so():
    for cfg, n in ((_EIC, 8), (_GYRO, 3)):
        field = sos.eic_line_field if cfg.controller == "eic" else sos.gyro_standstill_field
        shape = fs.box_shape(cfg)
        assert shape.halfwidths == pytest.approx(tuple(np.asarray(field(cfg)[1], float)), rel=0, abs=0)
        assert len(shape.halfwidths) == n and shape.description == "box, the Taylor model's scale"
    # integers given: floats kept (the JSON's halfwidths are numbers of the units)
    ints = fs.box_shape(_GYRO, [1, 2, 3])
    assert all(type(x) is float for x in ints.halfwidths)


def test_a_zero_halfwidth_is_refused_and_the_message_lists_the_coordinates():
    with pytest.raises(ValueError) as e:
        fs.box_shape(_GYRO, [1.0, 0.0, 1.0])
    assert str(e.value) == (
        "halfwidths [1.0, 0.0, 1.0]: must be 3 finite numbers > 0 (roll rad, roll_rate rad/s, pivot rad)"
    )


def test_the_certificate_shapes_name_their_loop_and_level_and_have_the_ellipsoids_extents():
    P = np.diag(np.arange(1.0, 9.0))
    scale = np.linspace(0.1, 0.8, 8)
    eic = fs.certificate_shape(
        _EIC, {"certified": True, "P": P.tolist(), "level": 0.02, "scale": scale.tolist()}
    )
    assert (eic.name, eic.controller) == ("certificate", "eic")
    assert eic.description == "the certificate's ellipsoid z'Pz <= 0.02, x = scale z"
    # the extent of {z'Pz <= s} along z_i is sqrt(s / P_ii) for a diagonal P
    assert eic.halfwidths == pytest.approx(tuple(scale * np.sqrt(0.02 / np.arange(1.0, 9.0))), rel=1e-12)
    mons = [(2, 0, 0), (0, 2, 0), (0, 0, 2)]
    gcert = {"certified": True, "V_coefficients": [1.0, 1.0, 1.0], "V_monomials": mons, "level": 0.5,
             "box": {"roll_halfwidth_deg": 0.1, "pivot_error_max_rad": 0.01}}  # fmt: skip
    gyro = fs.certificate_shape(_GYRO, gcert)
    assert (gyro.name, gyro.controller) == ("certificate", "gyro")
    assert gyro.description == "the certificate's Omega = {V <= 0.5} inside its box"
    # the search takes each for its own loop only
    with pytest.raises(ValueError, match="^shape 'certificate': must be a Shape of the eic loop"):
        fs.full_state_scale(_EIC, gyro, recovers=_all)
    assert fs.full_state_scale(_GYRO, gyro, samples=5, steps=0, r_max=1.0, recovers=_all)["scale"] == 1.0
    with pytest.raises(ValueError, match="^certificate: not certified"):
        fs.certificate_shape(_GYRO, None)


def test_a_state_on_the_stop_is_admissible():
    X = np.zeros((8, 3))
    X[5] = [_EIC.params.steer_max, -_EIC.params.steer_max, np.nextafter(_EIC.params.steer_max, 1)]
    assert fs.admissible(_EIC, X).tolist() == [True, True, False]
    G = np.zeros((3, 2))
    G[2] = [_GYRO.params.phi_w_max, 1.01 * _GYRO.params.phi_w_max]
    G[0] = [1.0, 0.0]  # the roll is never a stop (a fall counts as a failure)
    assert fs.admissible(_GYRO, G).tolist() == [True, False]


def _shape(sample):
    return fs.Shape("box", "eic", sample, (1.0,) * 8, "a stand-in")


def test_the_sampler_draws_until_it_has_m_and_counts_what_it_rejected():
    """A shape whose draws put their first state past the stop: m states
    need two draws (m - 1 + m - 1 >= m) and 2 are rejected; a shape whose
    states are all admissible is drawn once; one whose states are all past
    the stop is refused after its 10000 draws, naming the level and the
    counts."""
    calls = []

    def one_bad(m, rng):
        calls.append(m)
        X = np.zeros((8, m))
        X[5, 0] = 1.0  # 57 deg of steer: past the 40 deg stop
        X[0] = np.arange(m) + 100 * len(calls)  # which draw and column
        return X

    X, rejected = fs._sample_admissible(_EIC, _shape(one_bad), 1.0, 5, np.random.default_rng(0))
    assert X.shape == (8, 5) and rejected == 2 and calls == [5, 5]
    assert X[0].tolist() == [101, 102, 103, 104, 201]  # draw 1's four, then draw 2's first admissible
    calls.clear()
    fine = _shape(lambda m, rng: calls.append(m) or np.zeros((8, m)))
    X, rejected = fs._sample_admissible(_EIC, fine, 1.0, 4, np.random.default_rng(0))
    assert X.shape == (8, 4) and rejected == 0 and calls == [4]

    def past(m, rng):
        X = np.zeros((8, m))
        X[5] = 1.0
        return X

    with pytest.raises(ValueError) as e:
        fs._sample_admissible(_EIC, _shape(past), 2.0, 1, np.random.default_rng(0))
    assert str(e.value) == "r 2.0: the shape's states are almost all past the stops (admissible 0 of 10000)"


def test_the_bounds_refuse_their_arguments_by_name():
    with pytest.raises(ValueError, match=r"^samples 0: must be an integer >= 1$"):
        fs.zero_failure_eps(0, 0.1)
    with pytest.raises(ValueError, match=r"^eps 1: must be a number in \(0, 1\)"):
        fs.samples_needed(1, 0.1)
    with pytest.raises(ValueError, match=r"^eps 1.5: must be"):
        fs.samples_needed(1.5, 0.1)
    with pytest.raises(ValueError, match=r"^beta 0: must be a number in \(0, 1\) \(1 - confidence\)$"):
        fs.samples_needed(0.1, 0)
    # at the edges that are allowed: one state, 30 steps, no bisection
    assert fs.zero_failure_eps(1, 0.25) == pytest.approx(0.75)
    # 30 steps allowed: a shape of one fixed state (x_0 = 0.01 r) failing above r = 0.3
    fixed = _shape(lambda m, rng: np.full((8, m), 0.01))
    deep = fs.full_state_scale(_EIC, fixed, samples=2, steps=30, r_max=1.0, recovers=lambda X: X[0] <= 0.003)
    assert len(deep["levels"]) == 31 and 0.3 - 2.0**-30 <= deep["scale"] <= 0.3
    with pytest.raises(ValueError, match=r"^steps 31: must be an integer from 0 to 30$"):
        fs.full_state_scale(_EIC, fs.box_shape(_EIC, np.ones(8)), steps=31, recovers=_all)
    with pytest.raises(ValueError, match=r"^samples 0: must be an integer >= 1$"):
        fs.full_state_scale(_EIC, fs.box_shape(_EIC, np.ones(8)), samples=0, recovers=_all)
    with pytest.raises(ValueError, match=r"^r_max 0: must be a finite number > 0"):
        fs.full_state_scale(_EIC, fs.box_shape(_EIC, np.ones(8)), r_max=0, recovers=_all)
    with pytest.raises(ValueError, match=r"^shape 'ball': must be a Shape of the eic loop$"):
        fs.full_state_scale(_EIC, "ball", recovers=_all)


def test_the_search_record_states_what_holds_with_its_counts_and_extents():
    """r* = 0.5 of a box (a loop failing where |x_0| > 0.6 of its half-width
    1, searched from 1 in 3 steps: 1 fails, 0.5 passes, 0.75 fails, 0.625
    fails); the statement with its numbers, the states simulated (samples
    per level), the roll and roll-rate extents of r* S by hand, the
    confidence, and the times within the call's own."""
    h = np.array([1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.1, 0.4])
    shape = fs.box_shape(_EIC, h)
    wall, cpu = time.perf_counter(), time.process_time()
    out = fs.full_state_scale(_EIC, shape, samples=30, beta=0.01, r_max=1.0, steps=3, seed=7,
                              recovers=lambda X: np.abs(X[0]) <= 0.6)  # fmt: skip
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    assert [lv["r"] for lv in out["levels"]] == [1.0, 0.5, 0.75, 0.625] and out["scale"] == 0.5
    assert (out["r_max"], out["steps"], out["samples"], out["beta"], out["seed"]) == (1.0, 3, 30, 0.01, 7)
    assert out["confidence"] == pytest.approx(0.99) and out["levels_max"] == 4
    assert out["simulated"] == 120
    assert out["roll_halfwidth_deg"] == pytest.approx(math.degrees(0.05))
    assert out["roll_rate_halfwidth_deg_s"] == pytest.approx(math.degrees(0.2))
    assert out["shape"] == shape.to_dict()
    eps = 1 - (0.01 / 4) ** (1 / 30)
    assert out["eps"] == pytest.approx(eps, rel=1e-12)
    assert out["statement"] == (
        "with confidence >= 0.99 (union bound over <= 4 levels, each 30 fresh states, none failing at the "
        "levels that passed), a state uniform in 0.5 x S (within the mechanical stop) fails with "
        f"probability <= {eps:.3g}"
    )
    assert 0 <= out["seconds"] <= wall and 0 <= out["cpu_seconds"] <= cpu


def test_a_search_with_no_level_passing_says_so_and_the_defaults_are_the_commands():
    out = fs.full_state_scale(_EIC, fs.box_shape(_EIC, np.ones(8)), samples=1, steps=0, r_max=2.0,
                              recovers=lambda X: np.zeros(X.shape[1], bool))  # fmt: skip
    assert out["scale"] == 0.0 and out["statement"] == "no level passed: no statement"
    assert [(lv["r"], lv["failures"]) for lv in out["levels"]] == [(2.0, 1)] and out["levels_max"] == 1
    # a loop answering 0/1 integers, not bools: 1 is a recovery
    ones = fs.full_state_scale(
        _EIC, fs.box_shape(_EIC, np.ones(8)), recovers=lambda X: np.ones(X.shape[1], int)
    )
    defaults = fs.FullStateSettings()
    assert ones["scale"] == fs.R_MAX["box"] and ones["levels"][0]["failures"] == 0
    assert (ones["samples"], ones["beta"], ones["steps"], ones["seed"]) == (
        defaults.samples, pytest.approx(1 - defaults.confidence), defaults.steps, defaults.seed
    )  # fmt: skip


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"samples": 0}, "--full-state 0: must be an integer >= 1 (states per level)"),
        ({"samples": 2.5}, "--full-state 2.5: must be an integer >= 1 (states per level)"),
        ({"confidence": 1}, "--confidence 1: must be a number in (0, 1) (1 - beta)"),
        ({"confidence": 0.0}, "--confidence 0.0: must be a number in (0, 1) (1 - beta)"),
        ({"shape": "ball"}, "--full-state-shape 'ball': must be one of box, certificate"),
        ({"r_max": 0.0}, "--full-state-max 0.0: must be a finite number > 0 (a multiple of the shape)"),
        ({"r_max": math.inf}, "--full-state-max inf: must be a finite number > 0 (a multiple of the shape)"),
        ({"steps": 31}, "--full-state-steps 31: must be an integer from 0 to 30"),
        ({"steps": -1}, "--full-state-steps -1: must be an integer from 0 to 30"),
        ({"seed": -1}, "--full-state-seed -1: must be an integer >= 0"),
    ],
)
def test_settings_refuse_each_option_with_its_message(kwargs, message):
    with pytest.raises(ValueError) as e:
        fs.FullStateSettings(**kwargs)
    assert str(e.value) == message


def test_settings_accept_the_edges_and_round_trip():
    for kw in (
        {"samples": 1},
        {"steps": 0},
        {"steps": 30},
        {"seed": 0},
        {"r_max": 1e-9},
        {"confidence": 0.5},
    ):
        s = fs.FullStateSettings(**kw)
        assert fs.FullStateSettings(**s.to_dict()) == s


def test_study_estimate_hands_the_settings_to_the_search(monkeypatch):
    seen = []

    def search(cfg, shape, **kw):
        seen.append((shape, kw))
        return {"scale": 1.0}

    monkeypatch.setattr(fs, "full_state_scale", search)
    settings = fs.FullStateSettings(samples=7, confidence=0.999, r_max=2.5, steps=4, seed=3)
    assert fs.study_estimate(_EIC, settings, None) == {"scale": 1.0}
    ((shape, kw),) = seen
    assert shape.to_dict() == fs.box_shape(_EIC).to_dict()
    # 1 - 0.999 is 0.0010000000000000009 in floats: the beta handed on is 0.001
    assert kw == {"samples": 7, "beta": 0.001, "r_max": 2.5, "steps": 4, "seed": 3}
    cert = {"certified": True, "P": np.eye(8).tolist(), "level": 0.02, "scale": np.ones(8).tolist()}
    cs = fs.FullStateSettings(samples=5, shape="certificate")
    fs.study_estimate(_EIC, cs, cert)
    shape, kw = seen[-1]
    assert shape.name == "certificate" and shape.description == fs.certificate_shape(_EIC, cert).description
    assert kw["r_max"] is None and kw["samples"] == 5
    note = {"scale": None, "note": "no certified set to scale (the certificate failed)"}
    assert fs.study_estimate(_EIC, cs, {"certified": False}) == note
    assert fs.study_estimate(_EIC, cs, None) == note
    assert len(seen) == 2

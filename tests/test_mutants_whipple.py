"""The Whipple bicycle model (plant/whipple.py) where test_whipple.py does
not look: the parameter checks' one-line errors, the compiled dynamics and
derived output built from a cold cache, the float fast path of ``derived``,
``measured``, the drive mass against the dynamics' response to a rear
torque, and ``upright_state``. Fast, for mutation testing of the module
(tools/mutation.py)."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest

from bikebot_drake.params import BikebotParams
from bikebot_drake.plant import whipple
from bikebot_drake.plant.bikebot import STATE_NAMES as BIKEBOT_STATE_NAMES
from bikebot_drake.plant.whipple import STATE_NAMES, WhippleModel, WhippleParams, benchmark, bikebot


@pytest.mark.parametrize(
    "field, value, message",
    [
        ("w", 0.0, "WhippleParams.w must be > 0, got 0.0"),
        ("g", -9.81, "WhippleParams.g must be > 0, got -9.81"),
        ("c", -0.01, "WhippleParams.c must be >= 0, got -0.01"),
        ("mR", -1.0, "WhippleParams.mR must be >= 0, got -1.0"),
        ("lam", math.pi / 2, f"WhippleParams.lam must lie in (-pi/2, pi/2) rad, got {math.pi / 2!r}"),
        ("lam", -math.pi / 2, f"WhippleParams.lam must lie in (-pi/2, pi/2) rad, got {-math.pi / 2!r}"),
        ("xB", math.nan, "WhippleParams.xB must be a finite real number, got nan"),
        ("zB", math.inf, "WhippleParams.zB must be a finite real number, got inf"),
        ("mB", True, "WhippleParams.mB must be a finite real number, got True"),
        ("IBxx", "9.2", "WhippleParams.IBxx must be a finite real number, got '9.2'"),
    ],
)
def test_a_bad_parameter_is_one_line_naming_it_and_its_value(field, value, message):
    with pytest.raises(ValueError) as info:
        WhippleParams(**{field: value})
    assert str(info.value) == message


def test_the_limits_of_each_rule_are_allowed():
    p = WhippleParams(c=0.0, mR=0.0, xB=-0.2, zB=0.0, IBxz=-1.0, lam=-1.5, roll_fall=1.5, mB=1)
    assert (p.c, p.mR, p.xB, p.lam, p.mB) == (0.0, 0.0, -0.2, -1.5, 1)
    q = p.replace(c=0.1)
    assert q.c == 0.1 and q.mB == 1 and p.c == 0.0
    d = benchmark().to_dict()
    assert (
        d["w"] == 1.02
        and WhippleParams(**d) == benchmark()
        and len(d) == len(WhippleParams.__dataclass_fields__)
    )


def test_the_bikebot_mapping_refuses_a_bike_too_light_for_its_wheels():
    with pytest.raises(ValueError, match=r"bikebot\(\): m_b = 11.0 kg leaves no mass for the rear body"):
        bikebot(BikebotParams().replace(m_b=11.0))
    assert bikebot(BikebotParams().replace(m_b=11.5, J_b=10.0)).mB == pytest.approx(0.5)
    assert bikebot() == bikebot(BikebotParams())


def _states(model, rng, n=6):
    out = []
    for _ in range(n):
        x = model.upright_state(rng.uniform(0.5, 5.0), roll=rng.normal(0, 0.2), steer=rng.normal(0, 0.2))
        x[[0, 1, 2, 6]] = rng.normal(0, 1.0, 4)
        x[[7, 8]] = rng.normal(0, 0.5, 2)
        out.append((x, rng.normal(0, 2.0, 3)))
    return out


@pytest.mark.parametrize("backend", ["python", "auto"])
def test_a_cold_cache_compiles_dynamics_and_derived_equal_to_the_generic_model(backend, monkeypatch):
    monkeypatch.setenv("BIKEBOT_COMPILE", backend)
    monkeypatch.setattr(whipple, "_COMPILED", {})
    rng = np.random.default_rng(3)
    for params in (benchmark(), bikebot()):
        model = WhippleModel(params)
        fn, k = model.compiled_dynamics()
        assert fn.backend == ("python" if backend == "python" else "numba")
        assert k.tolist() == [
            model.k[n] for n in whipple._compiled("dynamics", whipple._compile.backend())[1]
        ]
        for x, a in _states(model, rng):
            out = np.empty(len(STATE_NAMES))
            assert fn(x, a, k, out) == 1.0
            np.testing.assert_allclose(out, model.dynamics(x, {"actuation": a}), rtol=1e-10, atol=1e-12)
            assert model._fast_derived is not False
            np.testing.assert_allclose(model.derived(x), model._derived(x), rtol=1e-10, atol=1e-14)
        assert model._fast_derived[0].backend == fn.backend
    assert sorted(whipple._COMPILED) == sorted([("dynamics", fn.backend), ("derived", fn.backend)])


def test_derived_falls_back_to_the_generic_path(monkeypatch):
    monkeypatch.setenv("BIKEBOT_COMPILE", "python")
    model = WhippleModel()
    x = model.upright_state(3.0, roll=0.1)
    first = model.derived(x)
    again = model.derived(x)
    assert first is not again and np.array_equal(first, again)  # a copy, not the shared buffer
    bad = x.copy()
    bad[7] = math.nan
    assert np.isnan(model.derived(bad)[1])  # numpy's NaN from the generic path
    batch = np.stack([x, x], axis=-1)
    np.testing.assert_allclose(model.derived(batch)[:, 1], first, rtol=1e-12)
    monkeypatch.setenv("BIKEBOT_COMPILE", "off")
    off = WhippleModel()
    assert off.compiled_dynamics() is None
    np.testing.assert_allclose(off.derived(x), first, rtol=1e-10)
    assert off._fast_derived is False
    copy = pickle.loads(pickle.dumps(model))
    assert copy._fast_derived is None and copy.params == model.params


def test_measured_reads_the_riderless_state_off_the_whipple_state():
    model = WhippleModel(bikebot())
    x = model.upright_state(2.5, roll=0.12, steer=-0.2, pivot=0.3, yaw=0.7, x=1.5, y=-2.0, roll_rate=0.4)
    m = dict(zip(BIKEBOT_STATE_NAMES, model.measured(x, accel=0.8), strict=True))
    speed = model.derived(x)[0]
    assert speed == pytest.approx(2.5, rel=1e-3)  # the rear contact's speed, nearly r_R times the wheel rate
    want = {"x": 1.5, "y": -2.0, "yaw": 0.7, "speed": speed, "accel": 0.8, "steer": -0.2, "roll": 0.12,
            "roll_rate": 0.4, "pivot": 0.3}  # fmt: skip
    assert m == pytest.approx(want, rel=1e-12)
    assert dict(zip(BIKEBOT_STATE_NAMES, model.measured(x), strict=True))["accel"] == 0.0
    batch = model.measured(np.stack([x, x], axis=-1), accel=np.array([0.8, -1.0]))
    assert batch.shape == (len(BIKEBOT_STATE_NAMES), 2) and batch[4].tolist() == [0.8, -1.0]


def test_the_drive_mass_is_what_a_rear_torque_accelerates():
    """Upright at rest, a rear hub torque T accelerates the rear contact at
    T / (drive_mass r_R), from Kane's equations (no formula restated)."""
    for params in (benchmark(), bikebot()):
        model = WhippleModel(params)
        x = model.upright_state(0.0)
        xdot = model.dynamics(x, {"actuation": np.array([3.0, 0.0, 0.0])})
        accel = params.rR * xdot[9]  # wheel_rate' at zero pitch rate
        assert accel == pytest.approx(3.0 / (model.drive_mass() * params.rR), rel=1e-9)
        masses = params.mR + params.mB + params.mH + params.mF
        assert model.drive_mass() > masses


def test_upright_state_runs_straight_at_its_speed_with_the_pitch_solved():
    model = WhippleModel()
    x = model.upright_state(3.0)
    assert x[9] == 3.0 / model.params.rR and np.count_nonzero(np.abs(x) > 1e-12) == 1
    assert model.derived(x)[0] == pytest.approx(3.0)
    leaned = model.upright_state(3.0, roll=0.3, steer=0.2)
    assert leaned[4] == pytest.approx(whipple.pitch_for(model.params, 0.3, 0.2), abs=0.0)
    assert leaned[4] != 0.0 and abs(model.derived(leaned)[4]) < 1e-12
    given = model.upright_state(3.0, roll=0.3, pitch=0.05)
    assert given[4] == 0.05 and given[3] == 0.3
    # Newton's steps: one is not enough at 0.5 rad of lean and steer, eight are
    one, eight = (whipple.pitch_for(model.params, 0.5, 0.5, iterations=n) for n in (1, 8))
    k = whipple.geometric_parameters(model.params)
    height = [
        abs(whipple.gen.holonomic(k, {"roll": 0.5, "pitch": p, "steer": 0.5})[0, 0]) for p in (one, eight)
    ]
    assert height[1] < 1e-12 < height[0]


def test_the_model_takes_bikebot_params_or_whipple_params_only():
    assert WhippleModel(BikebotParams()).params == bikebot()
    assert WhippleModel().params == benchmark()
    with pytest.raises(TypeError, match="WhippleModel\\(params\\) needs a WhippleParams, got dict"):
        WhippleModel({"w": 1.0})


def test_the_bikebot_mapping_makes_the_assumptions_its_docstring_states():
    """bikebot()'s docstring: 26-inch wheels (r = 0.33 m), a 5 kg rear wheel
    with its hub motor and a 2 kg front wheel, axial inertias (2/3) m r^2
    and diametral half of that, the benchmark's front frame (mass 4 kg, its
    inertias) with its mass centre 0.12 m behind the front contact at
    0.75 m height, IBzz = 2 kg m^2, IByy = IBxx + IBzz, IBxz = 0; Table 1's
    g, flywheel and fall angle kept."""
    b = benchmark()
    for p in (BikebotParams(), BikebotParams().replace(l=1.1, g=9.7, roll_fall=0.6, I_z=0.05, omega_s=200.0)):
        wp = bikebot(p)
        assert (wp.rR, wp.rF, wp.mR, wp.mF, wp.mH) == (0.33, 0.33, 5.0, 2.0, 4.0)
        assert wp.IRyy == pytest.approx(2 / 3 * 5.0 * 0.33**2, rel=1e-12)
        assert wp.IFyy == pytest.approx(2 / 3 * 2.0 * 0.33**2, rel=1e-12)
        assert (wp.IRxx, wp.IFxx) == pytest.approx((wp.IRyy / 2, wp.IFyy / 2), rel=1e-12)
        assert (wp.xH, wp.zH) == pytest.approx((p.l - 0.12, -0.75), rel=1e-12)
        assert (wp.IHxx, wp.IHyy, wp.IHzz, wp.IHxz) == (b.IHxx, b.IHyy, b.IHzz, b.IHxz)
        assert (wp.IBzz, wp.IBxz) == (2.0, 0.0) and wp.IByy == pytest.approx(wp.IBxx + 2.0, rel=1e-12)
        assert (wp.g, wp.roll_fall, wp.I_z, wp.omega_s) == (p.g, p.roll_fall, p.I_z, p.omega_s)


def test_the_rear_body_may_carry_any_positive_roll_inertia():
    """J_b just above what wheels and fork carry leaves the rear body a small
    positive roll inertia; at or below it the mapping refuses."""
    p = BikebotParams()
    carried = p.J_b - bikebot(p).IBxx
    assert bikebot(p.replace(J_b=carried + 0.5)).IBxx == pytest.approx(0.5, abs=1e-9)
    with pytest.raises(
        ValueError, match=r"bikebot\(\): J_b = .* kg m\^2 is below what wheels and fork carry"
    ):
        bikebot(p.replace(J_b=carried - 1e-6))


def test_measured_at_standstill_is_finite():
    model = WhippleModel(bikebot())
    x = model.upright_state(0.0, roll=0.05)
    for accel in (None, 0.3):
        m = model.measured(x, accel=accel)
        assert np.all(np.isfinite(m)) and m[BIKEBOT_STATE_NAMES.index("accel")] == (accel or 0.0)


def test_a_finite_float_state_takes_the_compiled_derived_output(monkeypatch):
    """The float fast path is taken when its finite flag says so; only a
    non-finite state goes to the generic ``_derived``."""
    monkeypatch.setenv("BIKEBOT_COMPILE", "python")
    model = WhippleModel(bikebot())
    x = model.upright_state(2.0, roll=0.1, steer=0.05)
    want = model._derived(x)
    generic = []
    monkeypatch.setattr(model, "_derived", lambda state: generic.append(state) or want)
    np.testing.assert_allclose(model.derived(x), want, rtol=1e-10)
    assert generic == []
    bad = x.copy()
    bad[8] = math.inf
    model.derived(bad)
    assert len(generic) == 1


def test_the_compiled_dynamics_flag_a_non_finite_state_or_actuation(monkeypatch):
    """The compiled function's finite check covers the state and the
    actuation (PlantSystem_ then takes the generic path, which names the
    entry); a finite sample passes it."""
    monkeypatch.setenv("BIKEBOT_COMPILE", "python")
    monkeypatch.setattr(whipple, "_COMPILED", {})
    model = WhippleModel(bikebot())
    fn, k = model.compiled_dynamics()
    x, a = model.upright_state(2.0, roll=0.1), np.array([0.5, -0.2, 0.1])
    out = np.empty(len(STATE_NAMES))
    assert fn(x, a, k, out) == 1.0
    for which, index in (("x", 7), ("actuation", 1)):
        bx, ba = x.copy(), a.copy()
        (bx if which == "x" else ba)[index] = math.nan
        assert fn(bx, ba, k, out) != 1.0, which


def test_bikebot_params_are_mapped_as_given():
    p = BikebotParams().replace(l=1.2, J_b=3.0, I_z=0.05)
    assert WhippleModel(p).params == bikebot(p) != bikebot()

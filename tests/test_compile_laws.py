"""The compiled float paths of the gyro law (controllers/gyro_compiled.py)
and of the rider's EIC law (rider/eic_compiled.py) run the same functions:
traced and compiled, they agree with the generic ``GyroLaw.control`` and
``rider_eic_control`` at random states, inputs and gains, with numba and
with the generated Python, and the laws' float samples fall back to the
generic path where they must (non-finite inputs, low speed, batches,
AutoDiffXd, compiling off), with the same typed errors."""

from __future__ import annotations

import math
import zlib

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd

from bikebot_drake._compile import CompiledDomainError
from bikebot_drake.controllers.eic_laws import DIAGNOSTIC_NAMES, EicGains, LowSpeedError, NonFiniteInputError
from bikebot_drake.controllers.gyro import GyroLaw
from bikebot_drake.controllers.gyro_compiled import compiled_gyro
from bikebot_drake.controllers.gyro_laws import OrbitGains
from bikebot_drake.controllers.supervisor import SwitchConfig
from bikebot_drake.params import BikebotParams
from bikebot_drake.rider.eic import DIAGNOSTIC_NAMES as RIDER_DIAGNOSTIC_NAMES
from bikebot_drake.rider.eic import RiderBemInfeasibleError, RiderEicLaw, rider_eic_control
from bikebot_drake.rider.eic_compiled import compiled_rider_eic

P = BikebotParams()
BACKENDS = ["auto", "python"]


def _random_law(rng, moving_law, period, pivot_servo=True):
    b1 = rng.uniform(3.0, 8.0)
    b2 = rng.uniform(5.0, 12.0)
    gains = EicGains(
        a0=rng.uniform(50, 300), a1=rng.uniform(10, 40), b0=rng.uniform(0.5, 0.9) * b1 * b2, b1=b1, b2=b2
    )
    orbit = OrbitGains(amplitude=math.radians(rng.choice([0.0, rng.uniform(0.5, 3.0)])))
    switch = SwitchConfig(transition=rng.uniform(0.5, 6.0), transition_steer=rng.choice(["ramp", "return"]))
    return GyroLaw(
        gains=gains, orbit=orbit, switch=switch, moving_law=moving_law, period=period,
        k_center=rng.uniform(0.5, 3.0), k_steer=rng.uniform(1.0, 4.0),
        pivot_time_constant=rng.uniform(0.002, 0.02), pivot_servo=pivot_servo,
    )  # fmt: skip


def _random_args(rng):
    x = rng.uniform(-1.0, 1.0, 9)
    x[0:2] *= 20.0
    x[2] *= math.pi
    x[3] = rng.choice([0.0, rng.uniform(0.0, 4.0)])
    x[5] *= 1.2 * P.steer_max  # some beyond the stops
    x[6] *= 0.3
    x[8] *= 1.2 * P.phi_w_max
    ref = rng.normal(size=10)
    eic_u, eic_d = rng.normal(size=3), rng.normal(size=len(DIAGNOSTIC_NAMES))
    mode = float(rng.integers(0, 3))
    t = rng.uniform(0.0, 20.0)
    return x, ref, eic_u, eic_d, mode, t - rng.uniform(0.0, 6.0), t, rng.normal()


def _close(a, b):
    """Largest |a - b| / (1 + |b|); NaN and inf must sit in the same places."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    assert np.array_equal(np.isfinite(a), np.isfinite(b))
    assert np.array_equal(a[~np.isfinite(a)], b[~np.isfinite(b)], equal_nan=True)
    f = np.isfinite(b)
    return np.max(np.abs(a[f] - b[f]) / (1.0 + np.abs(b[f])), initial=0.0)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize(
    "moving_law,period,servo",
    [("C", 0.01, True), ("Cbar", 0.01, True), ("Cbar", None, True), ("C", None, False)],
)
def test_compiled_gyro_control_agrees_with_control(backend, moving_law, period, servo, monkeypatch):
    monkeypatch.setenv("BIKEBOT_COMPILE", backend)
    # a seed fixed across processes (hash() of a str is salted per process)
    rng = np.random.default_rng(zlib.crc32(repr((moving_law, period, servo)).encode()))
    for _ in range(2):  # two random gain sets
        law = _random_law(rng, moving_law, period, servo)
        fast = compiled_gyro(law)
        assert fast.fn.backend == ("python" if backend == "python" else "numba")
        worst, compared = 0.0, 0
        for _ in range(300):  # until 40 states compared: half the draws are at standstill
            if compared == 40:
                break
            args = _random_args(rng)
            with np.errstate(all="ignore"):
                u, d = law.control(*args)
            try:
                out = fast(*args)
            except CompiledDomainError:  # the generated Python at standstill: numpy gives inf there
                assert backend == "python" and args[0][3] == 0.0
                continue
            assert out is not None  # finite inputs give compiled outputs
            worst = max(worst, _close(out[0], u), _close(out[1], d))
            compared += 1
        assert compared == 40 and worst < 1e-10


def test_the_modes_and_branches_are_all_exercised():
    """The random inputs above reach every mode and both pivot-limit sides
    (else the agreement would not cover the where() branches)."""
    rng = np.random.default_rng(3)
    law = _random_law(rng, "Cbar", 0.01)
    modes, signs = set(), set()
    for _ in range(200):
        args = _random_args(rng)
        with np.errstate(all="ignore"):
            _, d = law.control(*args)
        modes.add(int(d[7]))
        signs.add(np.sign(d[1] - d[0]))  # applied pivot rate against the command: limited or not
    assert modes == {0, 1, 2} and len(signs) >= 2


def _inputs(args):
    x, ref, eic_u, eic_d, mode, since, t, prev = args
    return t, {
        "state": x, "reference": ref, "eic_actuation": eic_u, "eic_diagnostics": eic_d,
        "mode": np.array([mode, since, 1.0]),
    }, np.array([prev])  # fmt: skip


def test_gyro_law_samples_run_compiled_and_match_the_generic_path(monkeypatch):
    rng = np.random.default_rng(7)
    for moving_law in ("C", "Cbar"):
        law_on, law_off = _random_law(rng, moving_law, 0.01), None
        law_off = GyroLaw(
            **{k: getattr(law_on, k) for k in ("params", "gains", "orbit", "switch", "moving_law")}
        )
        law_off.__dict__.update({k: v for k, v in law_on.__dict__.items() if k != "_compiled"})
        for _ in range(20):
            t, inputs, memory = _inputs(_random_args(rng))
            monkeypatch.setenv("BIKEBOT_COMPILE", "auto")
            on, mem_on = law_on(t, inputs, memory)
            monkeypatch.setenv("BIKEBOT_COMPILE", "off")
            law_off._compiled = None
            with np.errstate(all="ignore"):
                off, mem_off = law_off(t, inputs, memory)
            assert law_off._compiled is False and law_on._compiled
            for port in ("actuation", "diagnostics"):
                assert _close(on[port], off[port]) < 1e-10
            assert _close(mem_on, mem_off) < 1e-10


def test_non_finite_batched_and_autodiff_inputs_take_the_generic_path(monkeypatch):
    monkeypatch.setenv("BIKEBOT_COMPILE", "auto")
    rng = np.random.default_rng(11)
    law = _random_law(rng, "Cbar", 0.01)
    args = _random_args(rng)
    bad = (args[0].copy(), *args[1:])
    bad[0][6] = math.nan
    assert law._float_control(bad) is None  # the compiled check sends it back
    with np.errstate(all="ignore"):
        u, d = law.control(*bad)
    assert np.isnan(d[5])  # the orbital energy: numpy's NaN, from the generic path
    # a batch of the same samples, column by column as the float samples
    cols = [_random_args(rng) for _ in range(4)]
    batch = [np.stack([c[k] for c in cols], axis=-1) for k in range(8)]
    assert law._float_control(batch) is None
    with np.errstate(all="ignore"):
        ub, db = law.control(*batch)
        for j, c in enumerate(cols):
            u, d = law._float_control(c)
            assert _close(u, ub[:, j]) < 1e-10 and _close(d, db[:, j]) < 1e-10
    ad = (np.array([AutoDiffXd(v, [1.0]) for v in args[0]]), *args[1:])
    assert law._float_control(ad) is None


# ---------------------------------------------------------------------------
# The rider's EIC law (rider/eic_compiled.py)
# ---------------------------------------------------------------------------


def _rider_args(rng):
    x = np.zeros(11)
    x[0:2] = rng.uniform(-5.0, 5.0, 2)
    x[2] = rng.uniform(-math.pi, math.pi)
    x[3] = rng.uniform(0.8, 4.0)
    x[4] = rng.uniform(-0.5, 0.5)
    x[5] = rng.uniform(-0.2, 0.2)
    x[6], x[7] = rng.uniform(-0.1, 0.1), rng.uniform(-0.3, 0.3)
    x[8] = rng.uniform(-0.5, 0.5) * P.phi_w_max
    x[9], x[10] = rng.uniform(-0.1, 0.1), rng.uniform(-0.3, 0.3)
    ref = np.zeros(10)
    ref[0:2] = x[0:2] + rng.normal(scale=0.3, size=2)
    ref[2:4] = x[3] * np.array([math.cos(x[2]), math.sin(x[2])]) + rng.normal(scale=0.2, size=2)
    ref[4:] = rng.normal(scale=0.3, size=6)
    return x, ref, rng.uniform(-5.0, 5.0)


def _rider_gains(rng):
    b1, b2 = rng.uniform(3.0, 8.0), rng.uniform(5.0, 12.0)
    return EicGains(
        a0=rng.uniform(50, 300), a1=rng.uniform(10, 40), b0=rng.uniform(0.5, 0.9) * b1 * b2, b1=b1, b2=b2
    )


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("trunk", ["eic", "measured"])
def test_compiled_rider_eic_agrees_with_rider_eic_control(backend, trunk, monkeypatch):
    monkeypatch.setenv("BIKEBOT_COMPILE", backend)
    rng = np.random.default_rng(17 if trunk == "eic" else 19)
    p = RiderEicLaw().params
    worst, compared = 0.0, 0
    for _ in range(2):  # two random gain sets
        gains = _rider_gains(rng)
        fast = compiled_rider_eic(p, gains, trunk)
        for _ in range(15):
            x, ref, tau = _rider_args(rng)
            guess = None if rng.uniform() < 0.3 else np.array([x[6], x[9]])
            try:
                u, tau_h, d = rider_eic_control(p, gains, x, ref, trunk=trunk, trunk_torque=tau, guess=guess)
            except RiderBemInfeasibleError:
                with pytest.raises(RiderBemInfeasibleError):
                    fast(x, ref, tau, guess, None)
                continue
            fu, ftau, fd = fast(x, ref, tau, guess, None)
            worst = max(worst, _close(fu, u), _close([ftau], [tau_h]))
            worst = max(worst, _close(fd, [d[k] for k in RIDER_DIAGNOSTIC_NAMES]))
            compared += 1
    assert compared >= 20 and worst < 1e-10


def test_rider_law_samples_run_compiled_and_keep_the_generic_errors(monkeypatch):
    rng = np.random.default_rng(23)
    on, off = RiderEicLaw(trunk="measured"), RiderEicLaw(trunk="measured")
    memory = np.zeros(3)
    for _ in range(10):
        x, ref, tau = _rider_args(rng)
        inputs = {"state": x, "reference": ref, "trunk_torque": np.array([tau])}
        monkeypatch.setenv("BIKEBOT_COMPILE", "auto")
        a, ma = on(0.0, inputs, memory)
        monkeypatch.setenv("BIKEBOT_COMPILE", "off")
        off._compiled = None
        b, mb = off(0.0, inputs, memory)
        assert on._compiled and off._compiled is False
        for port in a:
            assert _close(a[port], b[port]) < 1e-10
        assert _close(ma, mb) < 1e-10
        memory = ma
    monkeypatch.setenv("BIKEBOT_COMPILE", "auto")
    x, ref, tau = _rider_args(rng)
    slow = x.copy()
    slow[3] = 0.1
    with pytest.raises(LowSpeedError):
        on(0.0, {"state": slow, "reference": ref, "trunk_torque": np.array([tau])}, np.zeros(3))
    bad = ref.copy()
    bad[4] = math.inf
    with pytest.raises(NonFiniteInputError, match="x_d2"):
        on(0.0, {"state": x, "reference": bad, "trunk_torque": np.array([tau])}, np.zeros(3))


def test_laws_with_a_compiled_path_pickle_without_it(monkeypatch):
    """A law sent to a worker process leaves its compiled functions behind
    (numba functions and closures do not pickle) and rebuilds them there."""
    import pickle

    monkeypatch.setenv("BIKEBOT_COMPILE", "auto")
    rng = np.random.default_rng(29)
    gyro = _random_law(rng, "Cbar", 0.01)
    args = _random_args(rng)
    before = gyro._float_control(args)
    copy = pickle.loads(pickle.dumps(gyro))
    assert copy._compiled is None
    after = copy._float_control(args)
    assert _close(after[0], before[0]) == 0.0 and _close(after[1], before[1]) == 0.0
    rider = RiderEicLaw()
    x, ref, tau = _rider_args(rng)
    inputs = {"state": x, "reference": ref, "trunk_torque": np.array([tau])}
    a, _ = rider(0.0, inputs, np.zeros(3))
    assert rider._compiled
    b, _ = pickle.loads(pickle.dumps(rider))(0.0, inputs, np.zeros(3))
    assert all(_close(a[k], b[k]) == 0.0 for k in a)


# ---------------------------------------------------------------------------
# The switch supervisor (controllers/supervisor_compiled.py)
# ---------------------------------------------------------------------------


def _random_switch(rng):
    """A SwitchConfig with random thresholds (either order of v1*, v2*), a
    band and a transition time that are sometimes 0."""
    v1, v2 = rng.uniform(0.3, 3.0, 2)
    band = rng.choice([0.0, rng.uniform(0.0, 0.3)])
    transition = rng.choice([0.0, rng.uniform(0.1, 6.0)])
    return SwitchConfig(v1=v1, v2=v2, band=band, transition=transition)


def _switch_samples(rng, cfg, n):
    """n (t, memory, state) samples: random speeds and speeds exactly on
    each threshold of the band hysteresis (and one ulp either side), the
    three modes with and without arming, timers exactly at the transition
    time and random."""
    top = max(cfg.v1, cfg.v2) + cfg.band
    edges = np.array([cfg.v1, cfg.v2, cfg.v2 + cfg.band, cfg.v1 - cfg.band, top])
    edges = np.concatenate([edges, np.nextafter(edges, 0.0), np.nextafter(edges, 9.0)])
    samples = []
    for _ in range(n):
        t = rng.uniform(0.0, 30.0)
        since = t - rng.choice([cfg.transition, rng.uniform(0.0, 2.0 * cfg.transition + 1.0)])
        memory = np.array([float(rng.integers(0, 3)), since, float(rng.integers(0, 2))])
        x = rng.normal(size=9)
        x[3] = rng.choice([rng.uniform(0.0, 3.5), rng.choice(edges)])
        samples.append((t, memory, x))
    return samples


@pytest.mark.parametrize("backend", BACKENDS)
def test_compiled_supervisor_step_equals_step(backend, monkeypatch):
    """The compiled step gives exactly the generic step's mode, time stamp
    and arming (no tolerance: they are selections), at random speeds,
    modes, timers and configurations incl. the band; and the generic
    step on a batch of the samples agrees column by column."""
    from bikebot_drake.controllers.supervisor import SupervisorLaw

    monkeypatch.setenv("BIKEBOT_COMPILE", backend)
    rng = np.random.default_rng(41)
    seen = set()
    for _ in range(3):
        law = SupervisorLaw(_random_switch(rng))
        fast = law._compiled = None
        samples = _switch_samples(rng, law.config, 200)
        for t, memory, x in samples:
            fast = law._float_step(t, memory, x)
            new, since, armed = law.step(t, memory, x)
            assert fast.tolist() == [float(new), float(since), float(armed)]
            seen.add((int(memory[0]), int(new), bool(armed)))
        assert law._compiled.fn.backend == ("python" if backend == "python" else "numba")
        t, memory, x = (np.stack(c, axis=-1) for c in zip(*samples, strict=True))
        new, since, armed = law.step(t, memory, x)
        cols = np.array([law._float_step(*s) for s in samples])
        np.testing.assert_array_equal(cols, np.stack([new, since, armed], axis=-1))
    # every switch the rule can make (none from stationary to transition or
    # from moving to stationary), armed and not where the mode allows it
    assert {(m, n) for m, n, _ in seen} == {(0, 0), (0, 1), (1, 1), (1, 2), (2, 0), (2, 1), (2, 2)}
    assert {(0, 1, True), (0, 1, False), (1, 1, True), (1, 1, False), (2, 1, True)} <= seen


def test_supervisor_samples_fall_back_to_the_generic_path(monkeypatch):
    """Compiling off, a non-finite input or a batch runs the generic step;
    a float sample runs compiled, and the law pickles without it."""
    import pickle

    from bikebot_drake.controllers.supervisor import SupervisorLaw

    rng = np.random.default_rng(43)
    cfg = _random_switch(rng)
    t, memory, x = _switch_samples(rng, cfg, 1)[0]
    monkeypatch.setenv("BIKEBOT_COMPILE", "off")
    off = SupervisorLaw(cfg)
    assert off._float_step(t, memory, x) is None and off._compiled is False
    monkeypatch.setenv("BIKEBOT_COMPILE", "auto")
    on = SupervisorLaw(cfg)
    out, mem = on(t, {"state": x}, memory)
    assert on._compiled and out["mode"] is mem
    np.testing.assert_array_equal(mem, off(t, {"state": x}, memory)[1])
    bad = x.copy()
    bad[3] = math.nan
    assert on._float_step(t, memory, bad) is None
    assert on(t, {"state": bad}, memory)[1][0] == off(t, {"state": bad}, memory)[1][0]
    assert on._float_step(t, memory, np.stack([x, x], axis=-1)) is None
    copy = pickle.loads(pickle.dumps(on))
    assert copy._compiled is None
    np.testing.assert_array_equal(copy(t, {"state": x}, memory)[1], mem)

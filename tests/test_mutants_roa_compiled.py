"""The compiled RoA batch's own loop (analysis/roa_compiled.py) run as
Python, against the generic batch (issue 16's mutation score).

The kernel's functions are compiled from their source text into a
generated module, so a mutant of their bodies never reaches the numba
kernel (its text is the original's; docs/testing.md, Scores): these tests
run the module's own functions as plain Python, with the generated pieces
they call (the traced plant, laws and stops, of ``BIKEBOT_COMPILE=python``)
bound into the module, and compare the outcome with
``roa.simulate_batch(compiled=False)`` element by element. A few elements
and half a second each: the Python loop costs about 0.1 s per element."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from bikebot_drake.analysis import roa, roa_compiled
from bikebot_drake.params import BikebotParams

P = BikebotParams()
PIECES = (
    "RiderlessModel_dynamics", "stopped_rate_c", "eic_root_args", "eic_at_root", "bem_residual",
    "bem_newton_loop", "bem_newton_tolerance", "gyro_control", "_STOP_MARGIN", "_ROLL_E", "_G_INDEX",
)  # fmt: skip


@pytest.fixture
def python_kernel(monkeypatch):
    """Bind the generated pieces of a config into roa_compiled and make
    simulate_compiled run roa_compiled.batch_kernel itself."""
    monkeypatch.setenv("BIKEBOT_COMPILE", "python")
    monkeypatch.setattr(roa_compiled, "_KERNELS", {})

    def use(cfg):
        source, _, p_names = roa_compiled._module_source(cfg, roa.loop_laws(cfg))
        ns: dict = {}
        exec(compile(source, "<roa_batch>", "exec"), ns)
        for name in PIECES:
            monkeypatch.setattr(roa_compiled, name, ns[name])
        ns["_bem_res"] = roa_compiled._bem_res  # the generated Newton loop calls this module's wrapper
        kernel = SimpleNamespace(batch_kernel=roa_compiled.batch_kernel)
        monkeypatch.setattr(roa_compiled, "available", lambda: True)

        def module(c):
            assert c is cfg  # the config simulate_compiled was given
            return kernel, p_names

        monkeypatch.setattr(roa_compiled, "kernel_module", module)
        return ns

    return use


def _releases(cfg, n, seed):
    """n releases over 1.5 times the grid's box, steering and pivot displaced
    (some fall, some run onto a stop)."""
    rng = np.random.default_rng(seed)
    x0 = roa.initial_states(
        cfg, rng.uniform(-1.5, 1.5, n) * cfg.roll_max, rng.uniform(-1.5, 1.5, n) * cfg.roll_rate_max
    )
    x0[5] = rng.uniform(-0.5, 0.5, n) * P.steer_max
    x0[8] = rng.uniform(-1.0, 1.0, n) * P.phi_w_max
    return x0


def _compare(cfg, x0):
    final, status, target, saturated, samples = roa_compiled.simulate_compiled(cfg, x0)
    ref = roa.simulate_batch(cfg, x0, compiled=False)
    np.testing.assert_array_equal(status == roa_compiled.FELL, ref.fell)
    np.testing.assert_array_equal(status == roa_compiled.FAILED, ref.failed)
    assert not (status == roa_compiled.DEFERRED).any()
    np.testing.assert_allclose(final, ref.final_state, rtol=0, atol=1e-9)
    np.testing.assert_allclose(target, ref.target, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(saturated, ref.saturated)
    steps = int(round(cfg.horizon / cfg.period))
    alive = status == roa_compiled.ALIVE
    assert np.all(samples[alive] == steps) and np.all((samples[~alive] >= 1) & (samples[~alive] < steps))
    return status, saturated, ref


@pytest.mark.parametrize("controller, speed, seed, horizon", [("eic", 2.0, 2, 0.4), ("gyro", 0.0, 4, 0.6)])
def test_the_python_kernel_runs_the_generic_batch(python_kernel, controller, speed, seed, horizon):
    cfg = roa.RoaConfig(speed=speed, controller=controller, horizon=horizon, roll_max=math.radians(12.0))
    python_kernel(cfg)
    status, saturated, ref = _compare(cfg, _releases(cfg, 6, seed))
    # the cases reach the branches: some alive, some fall, some run onto a stop
    assert (status == roa_compiled.ALIVE).any() and (status == roa_compiled.FELL).any() and saturated.any()
    if controller == "eic":
        assert np.any(ref.target[status == roa_compiled.ALIVE] != 0)  # the EIC's roll target is kept


def test_a_non_finite_release_and_one_below_the_eics_speed_fail_as_in_the_generic_batch(python_kernel):
    cfg = roa.RoaConfig(speed=1.0, controller="eic", horizon=0.1)
    python_kernel(cfg)
    x0 = roa.initial_states(cfg, np.array([0.01, 0.01, 0.0]), np.zeros(3))
    x0[7, 1] = math.nan
    x0[3, 2] = 0.1  # below v_min: the law gives zeros, the element fails
    status, _, ref = _compare(cfg, x0)
    assert list(status) == [roa_compiled.ALIVE, roa_compiled.FAILED, roa_compiled.FAILED]
    assert list(ref.failed) == [False, True, True]


def test_the_scalar_helpers_are_numpys():
    values = [-2.0, -0.0, 0.0, 3.0, math.inf, -math.inf, math.nan]
    for a in values:
        s = roa_compiled._sign(a)
        assert (math.isnan(s) and math.isnan(a)) or s == np.sign(a)
        for b in values:
            m = roa_compiled._minimum(a, b)
            assert (math.isnan(m) and math.isnan(np.minimum(a, b))) or m == np.minimum(a, b)
    assert roa_compiled._finite(np.array([0.0, 1e300, -2.0]))
    for bad in (math.nan, math.inf, -math.inf):
        assert not roa_compiled._finite(np.array([0.0, bad, 1.0]))
        assert not roa_compiled._finite(np.array([bad]))


def test_the_hit_time_of_a_stop_is_the_generic_one(python_kernel):
    python_kernel(roa.RoaConfig(speed=2.0))
    rng = np.random.default_rng(5)
    x = np.zeros((9, 40))
    x[5] = rng.uniform(-1.2, 1.2, 40) * P.steer_max  # some at or beyond their stop
    x[5, :3] = (P.steer_max, -P.steer_max, 0.0)
    x[8] = rng.uniform(-1.0, 1.0, 40) * P.phi_w_max
    u = rng.normal(size=(3, 40))
    u[1, :3] = (1.0, -1.0, 0.0)
    ts, tp = roa._time_to_stops(P, x, u)
    for j in range(40):
        assert roa_compiled._time_to_stop(x[5, j], u[1, j], P.steer_max) == pytest.approx(ts[j], rel=1e-15)
        assert roa_compiled._time_to_stop(x[8, j], u[2, j], P.phi_w_max) == pytest.approx(tp[j], rel=1e-15)
    assert np.isinf(ts[:3]).all()  # on a stop moving outward, or not moving


def test_the_generated_module_names_its_functions_and_constants(python_kernel):
    cfg = roa.RoaConfig(speed=2.0)
    ns = python_kernel(cfg)
    source, _, _ = roa_compiled._module_source(cfg, roa.loop_laws(cfg))
    names = roa_compiled._entries(source)
    for f in roa_compiled._KERNEL_FUNCTIONS:
        assert f.__name__ in names and callable(ns[f.__name__])
    assert "gyro_control" in names and "RiderlessModel_dynamics" in names
    assert (ns["ALIVE"], ns["FELL"], ns["FAILED"], ns["DEFERRED"]) == (0, 1, 2, 3)
    assert ns["_STOP_MARGIN"] == roa._STOP_MARGIN
    # the Newton tolerance is solve_bem's: relative to m_b g h_b
    pv = np.array([getattr(P, n) for n in roa_compiled._module_source(cfg, roa.loop_laws(cfg))[2]])
    from bikebot_drake.controllers import eic_laws

    assert ns["bem_newton_tolerance"](pv) == pytest.approx(
        eic_laws.BEM_RELATIVE_TOLERANCE * P.m_b * P.g * P.h_b
    )
    assert ns["_G_INDEX"] == roa_compiled._module_source(cfg, roa.loop_laws(cfg))[2].index("g")


def test_the_reference_table_samples_the_line_every_period():
    cfg = roa.RoaConfig(speed=2.0, period=0.02)
    table = roa_compiled.reference_table(cfg, 5)
    traj = roa.trajectory(cfg)
    assert table.shape == (5, 10)
    for k in range(5):
        np.testing.assert_array_equal(table[k], traj.reference_vector(0.02 * k))
    assert not np.array_equal(table[1], table[0])


@pytest.mark.parametrize("choice", ["python", "off", "auto"])
def test_the_kernel_is_available_only_where_numba_compiles(monkeypatch, choice):
    """available() is the numba backend: the generated Python would run the
    loop slower than the numpy batch, so python and off give None."""
    import importlib.util

    monkeypatch.setenv("BIKEBOT_COMPILE", choice)
    numba = importlib.util.find_spec("numba") is not None
    assert roa_compiled.available() is (choice == "auto" and numba)
    if choice != "auto":
        cfg = roa.RoaConfig(speed=2.0, horizon=0.1)
        assert roa_compiled.simulate_compiled(cfg, roa.initial_states(cfg, np.zeros(1), np.zeros(1))) is None


def test_the_kernel_module_is_built_once_per_controller_parameters_gains_orbit_and_period(monkeypatch):
    """kernel_module with compile_module stood in for by an exec of the text
    (BIKEBOT_COMPILE=python pieces, no numba): the generated text of the
    config, its entry points, no numba runtime; one build per key, the
    speed (given to the kernel per element) not part of it."""
    from bikebot_drake import _compile

    monkeypatch.setenv("BIKEBOT_COMPILE", "python")
    monkeypatch.setattr(roa_compiled, "_KERNELS", {})
    builds = []

    def build(name, source, functions, nrt=True):
        ns: dict = {}
        exec(compile(source, "<roa_batch>", "exec"), ns)
        builds.append((name, source, list(functions), nrt))
        return SimpleNamespace(**ns)

    monkeypatch.setattr(_compile, "compile_module", build)
    cfg = roa.RoaConfig(speed=2.0)
    module, p_names = roa_compiled.kernel_module(cfg)
    source, _, want_names = roa_compiled._module_source(cfg, roa.loop_laws(cfg))
    assert builds == [("roa_batch", source, roa_compiled._entries(source), False)]
    assert p_names == want_names and callable(module.batch_kernel)
    assert roa_compiled.kernel_module(roa.RoaConfig(speed=3.0)) == (module, p_names)
    assert len(builds) == 1
    for other in (
        roa.RoaConfig(speed=0.0, controller="gyro"),
        roa.RoaConfig(speed=2.0, period=0.02),
        roa.RoaConfig(speed=2.0, params=BikebotParams(m_b=40.0)),
    ):
        assert roa_compiled.kernel_module(other)[0] is not module
    assert len(builds) == 4


def test_the_kernels_step_onto_the_stops_is_roas_step(python_kernel):
    """One split step per element against roa._step: angles driven onto
    their stops (steer and pivot, either side, the roll of either sign),
    each set onto its own stop by its own sign."""
    from bikebot_drake import _compile

    cfg = roa.RoaConfig(speed=2.0)
    python_kernel(cfg)
    _, plant_names, _ = roa_compiled._module_source(cfg, roa.loop_laws(cfg))
    pp = _compile.record_values(P, plant_names)
    rng = np.random.default_rng(9)
    n = 16
    x = np.zeros((9, n))
    x[3] = 2.0
    side = np.where(np.arange(n) % 2 == 0, 1.0, -1.0)
    x[5] = side * rng.uniform(0.95, 0.999, n) * P.steer_max
    x[6] = -side * rng.uniform(0.01, 0.2, n) * np.where(np.arange(n) % 4 < 2, 1.0, -1.0)
    x[8] = -side * rng.uniform(0.95, 0.999, n) * P.phi_w_max
    u = np.zeros((3, n))
    u[1], u[2] = side * 50.0, -side * 50.0
    h = cfg.period / cfg.substeps
    want, reached = roa._step(P, x, u, h)
    assert reached.all() and np.all(np.abs(want[5]) == P.steer_max) and np.all(np.sign(want[5]) == side)
    assert np.any(np.sign(x[6]) != np.sign(x[5])) and np.any(np.sign(x[6]) == np.sign(x[5]))
    for j in range(n):
        xj = x[:, j].copy()
        assert roa_compiled._step(xj, u[:, j].copy(), h, pp, P.steer_max, P.phi_w_max, *np.empty((5, 9)))
        np.testing.assert_allclose(xj, want[:, j], rtol=0, atol=1e-12)


@pytest.mark.parametrize("controller, speed", [("eic", 2.0), ("gyro", 0.0)])
def test_the_kernel_reads_no_scratch_it_did_not_write(python_kernel, monkeypatch, controller, speed):
    """The scratch handed in (``work``) filled with NaN gives the same
    elements as the generic batch: the kernel writes before it reads."""
    cfg = roa.RoaConfig(speed=speed, controller=controller, horizon=0.2)
    python_kernel(cfg)
    kernel, p_names = roa_compiled.kernel_module(cfg)
    nan_work = SimpleNamespace(batch_kernel=lambda *a: kernel.batch_kernel(*a[:-1], np.full((7, 9), np.nan)))
    monkeypatch.setattr(roa_compiled, "kernel_module", lambda c: (nan_work, p_names))
    status, _, _ = _compare(cfg, _releases(cfg, 3, 1))
    assert (status == roa_compiled.ALIVE).any()


def test_an_element_whose_newton_loop_fails_is_handed_back_at_its_start(python_kernel, monkeypatch):
    """No root accepted (the tolerance below 0): every EIC element is
    DEFERRED at its first sample, its state the release, one sample run, no
    target, no stop; the generic batch then runs it (roa.simulate_batch)."""
    cfg = roa.RoaConfig(speed=2.0, horizon=0.1)
    python_kernel(cfg)
    monkeypatch.setattr(roa_compiled, "bem_newton_tolerance", lambda pv: -1.0)
    x0 = _releases(cfg, 3, 2)
    final, status, target, saturated, samples = roa_compiled.simulate_compiled(cfg, x0)
    assert list(status) == [roa_compiled.DEFERRED] * 3 and list(samples) == [1, 1, 1]
    np.testing.assert_array_equal(final, x0)
    assert not target.any() and not saturated.any()


def test_on_a_stop_moving_inward_no_hit_is_predicted(python_kernel):
    """An angle on its stop whose rate points inward leaves it: no hit
    time (roa._time_to_stops gives inf), not the time to the other stop."""
    python_kernel(roa.RoaConfig(speed=2.0))
    x = np.zeros((9, 2))
    x[5], x[8] = (P.steer_max, -P.steer_max), (-P.phi_w_max, P.phi_w_max)
    u = np.zeros((3, 2))
    u[1], u[2] = (-100.0, 100.0), (100.0, -100.0)
    ts, tp = roa._time_to_stops(P, x, u)
    assert np.isinf(ts).all() and np.isinf(tp).all()
    for j in range(2):
        assert math.isinf(roa_compiled._time_to_stop(x[5, j], u[1, j], P.steer_max))
        assert math.isinf(roa_compiled._time_to_stop(x[8, j], u[2, j], P.phi_w_max))

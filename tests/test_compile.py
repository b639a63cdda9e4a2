"""The compiled float path (bikebot_drake._compile) runs the same equations.

Each compiled function is checked against the generic function it was
traced from, at random states, with numba and with the generated Python
(the fallback where numba is missing), and the Drake systems give the same
results with the compiled path on and off.
"""

from __future__ import annotations

import builtins
import math
import pickle

import numpy as np
import pytest
from _drake_plant import drake_derivatives

from bikebot_drake import _compile
from bikebot_drake._math import where
from bikebot_drake.params import BikebotParams
from bikebot_drake.plant import equations as eq
from bikebot_drake.plant.bikebot import (
    BikebotPlant,
    DisturbedBikebotPlant,
    DisturbedRiderlessModel,
    RiderlessModel,
)
from bikebot_drake.plant.model import NonFiniteError

P = BikebotParams()
BACKENDS = ["auto", "python"]


def _random_states(n, seed=0):
    rng = np.random.default_rng(seed)
    x = rng.uniform(-1.0, 1.0, (9, n))
    x[0:2] *= 20.0
    x[2] *= math.pi
    x[3] = rng.uniform(0.3, 4.0, n)
    x[5] = rng.uniform(-1.2, 1.2, n) * P.steer_max  # some beyond the stops
    x[8] = rng.uniform(-1.2, 1.2, n) * P.phi_w_max
    u = rng.uniform(-6.0, 6.0, (3, n))
    return x, u


def _close(a, b):
    """Largest |a - b| / (1 + |b|)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    return np.max(np.abs(a - b) / (1.0 + np.abs(b)))


def test_backend_is_chosen_by_the_environment(monkeypatch):
    monkeypatch.setenv("BIKEBOT_COMPILE", "off")
    assert _compile.backend() == "off" and not _compile.enabled()
    assert RiderlessModel(P).compiled_dynamics() is None
    monkeypatch.setenv("BIKEBOT_COMPILE", "python")
    assert _compile.backend() == "python"
    monkeypatch.setenv("BIKEBOT_COMPILE", "fast")
    with pytest.raises(ValueError, match="BIKEBOT_COMPILE must be one of .* got 'fast'"):
        _compile.backend()


def test_without_numba_the_generated_python_runs(monkeypatch):
    real_import = builtins.__import__

    def no_numba(name, *args, **kwargs):
        if name == "numba" or name.startswith("numba."):
            raise ImportError("numba hidden by the test")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_numba)
    monkeypatch.setenv("BIKEBOT_COMPILE", "auto")
    assert _compile.backend() == "python"
    fn, p = RiderlessModel(P).compiled_dynamics()
    assert fn.backend == "python"
    x, u = _random_states(5)
    out = np.empty(9)
    for j in range(5):
        assert fn(x[:, j], u[:, j], p, out) == 1.0
        assert _close(out, eq.plant_dynamics(P, x[:, j], u[:, j])) < 1e-10


def test_tape_shares_subexpressions_and_keeps_branches():
    tape = _compile.Tape()
    a, b = tape.inputs("ab", 2)
    s1, s2 = np.sin(a * b), np.sin(a * b)  # recorded once
    outputs = [s1 + s2 * s1, where(a > b, s1, np.arctan2(b, a)), 3.0, -2.0 * a**2]
    source = _compile.emit_source("f", tape, ["ab"], outputs)
    assert source.count("math.sin(") == 1
    fn = _compile.CompiledFunction("f", source, 4, use_numba=False)
    for av, bv in [(0.3, -0.7), (-1.2, 0.4)]:
        sv = math.sin(av * bv)
        want = (sv + sv * sv, sv if av > bv else math.atan2(bv, av), 3.0, -2.0 * av**2)
        assert np.allclose(fn(np.array([av, bv])), want, rtol=1e-15, atol=0)


@pytest.mark.parametrize("backend", BACKENDS)
def test_compiled_plant_dynamics_agree_with_the_equations(backend, monkeypatch):
    monkeypatch.setenv("BIKEBOT_COMPILE", backend)
    params = P.replace(m_b=47.0, omega_s=2 * P.omega_s)  # parameters are arguments, not constants
    fn, p = RiderlessModel(params).compiled_dynamics()
    x, u = _random_states(200)
    generic = eq.plant_dynamics(params, x, u)
    out = np.empty(9)
    compiled = np.array([[fn(x[:, j], u[:, j], p, out), *out] for j in range(x.shape[1])]).T
    assert np.all(compiled[0] == 1.0)  # the finite flag
    assert _close(compiled[1:], generic) < 1e-10
    # the stops: some states sit beyond them, and their cut rates agree exactly
    assert np.array_equal(compiled[[6, 9]] == 0.0, generic[[5, 8]] == 0.0)


@pytest.mark.parametrize("backend", BACKENDS)
def test_compiled_disturbed_plant_agrees_with_the_equations(backend, monkeypatch):
    """The disturbance input (roll torque, flywheel spin) on the compiled path
    is the generic equations' with the same disturbance."""
    monkeypatch.setenv("BIKEBOT_COMPILE", backend)
    params = P.replace(m_b=47.0)
    fn, p = DisturbedRiderlessModel(params).compiled_dynamics()
    x, u = _random_states(200, seed=5)
    rng = np.random.default_rng(6)
    d = np.stack([rng.uniform(-80.0, 80.0, 200), rng.uniform(0.0, 1.2, 200) * P.omega_s])
    generic = eq.plant_dynamics(params, x, u, d)
    out = np.empty(9)
    compiled = np.array([[fn(x[:, j], u[:, j], d[:, j], p, out), *out] for j in range(200)]).T
    assert np.all(compiled[0] == 1.0)
    assert _close(compiled[1:], generic) < 1e-10


@pytest.mark.parametrize("backend", ["auto", "off"])
def test_disturbed_plant_system_reads_both_inputs(backend, monkeypatch):
    """DisturbedBikebotPlant's derivatives, compiled or not: with no torque
    and the nominal spin they are BikebotPlant's; a torque tau adds tau / J_t
    to the roll acceleration alone; a spin s gives the plant whose omega_s
    is s."""
    monkeypatch.setenv("BIKEBOT_COMPILE", backend)
    x, u = _random_states(10, seed=7)

    def xdot(plant, xj, uj, d=None):
        context = plant.CreateDefaultContext()
        context.SetContinuousState(xj)
        plant.GetInputPort("actuation").FixValue(context, uj)
        if d is not None:
            plant.GetInputPort("disturbance").FixValue(context, d)
        return plant.EvalTimeDerivatives(context).CopyToVector()

    plain, slow_spin = BikebotPlant(P), BikebotPlant(P.replace(omega_s=0.3 * P.omega_s))
    disturbed = DisturbedBikebotPlant(P)
    for j in range(x.shape[1]):
        ref = xdot(plain, x[:, j], u[:, j])
        assert _close(xdot(disturbed, x[:, j], u[:, j], [0.0, P.omega_s]), ref) < 1e-12
        pushed = xdot(disturbed, x[:, j], u[:, j], [7.0, P.omega_s])
        jump = np.zeros(9)
        jump[7] = 7.0 / eq.roll_inertia(P, x[8, j])
        assert _close(pushed - ref, jump) < 1e-9
        spun = xdot(disturbed, x[:, j], u[:, j], [0.0, 0.3 * P.omega_s])
        assert _close(spun, xdot(slow_spin, x[:, j], u[:, j])) < 1e-12


@pytest.mark.parametrize("backend", BACKENDS)
def test_plant_system_gives_the_same_derivatives_compiled_or_not(backend, monkeypatch):
    x, u = _random_states(20, seed=3)

    fast, plant = drake_derivatives(lambda: BikebotPlant(P), x, u, backend, monkeypatch)
    assert plant._fast  # the compiled path ran
    slow, plant = drake_derivatives(lambda: BikebotPlant(P), x, u, "off", monkeypatch)
    assert plant._fast is False
    assert _close(fast, slow) < 1e-10


@pytest.mark.parametrize("backend", BACKENDS)
def test_the_riders_plant_compiles_and_agrees_with_its_equations(backend, monkeypatch):
    """RiderModel's dynamics (Eq. 3 with the trunk, both input ports)
    compiled against the generic function, for two parameter sets (the
    parameters are arguments of one compilation), and in its Drake system
    with the path on and off."""
    from bikebot_drake.rider import equations as req
    from bikebot_drake.rider.plant import BikebotRiderPlant, RiderModel

    monkeypatch.setenv("BIKEBOT_COMPILE", backend)
    rng = np.random.default_rng(11)
    heavy = P.replace(m_h=50.0, h_h=0.5, m_b=30.0, J_b=2.0)
    fns = []
    for params in (P, heavy):
        fn, values = RiderModel(params).compiled_dynamics()
        fns.append(fn)
        for _ in range(40):
            x = rng.uniform(-1.0, 1.0, 11)
            x[3] = rng.uniform(0.0, 4.0)
            u, tau = rng.uniform(-3.0, 3.0, 3), rng.uniform(-20.0, 20.0, 1)
            out = np.empty(11)
            assert fn(x, u, tau, values, out) == 1.0
            assert _close(out, req.plant_dynamics(params, x, u, tau[0])) < 1e-10
    assert fns[0] is fns[1]

    def derivatives(setting):
        monkeypatch.setenv("BIKEBOT_COMPILE", setting)
        plant = BikebotRiderPlant(heavy)
        context = plant.CreateDefaultContext()
        rows = []
        for seed in range(10):
            r = np.random.default_rng(seed)
            context.SetContinuousState(r.uniform(-0.5, 0.5, 11))
            plant.GetInputPort("actuation").FixValue(context, r.uniform(-2.0, 2.0, 3))
            plant.GetInputPort("trunk_torque").FixValue(context, r.uniform(-10.0, 10.0, 1))
            rows.append(plant.EvalTimeDerivatives(context).CopyToVector())
        return np.array(rows), plant

    (fast, plant), (slow, generic) = derivatives(backend), derivatives("off")
    assert plant._fast and generic._fast is False
    assert _close(fast, slow) < 1e-10


@pytest.mark.parametrize("backend", ["auto", "off"])
def test_non_finite_state_or_input_raises_on_either_path(backend, monkeypatch):
    monkeypatch.setenv("BIKEBOT_COMPILE", backend)
    plant = BikebotPlant(P)
    context = plant.CreateDefaultContext()
    x = np.zeros(9)
    x[3], x[0] = 1.0, np.nan  # a position: Eq. (1) never reads it
    context.SetContinuousState(x)
    plant.get_input_port(0).FixValue(context, [0.0, np.inf, 0.0])
    with pytest.raises(NonFiniteError, match="non-finite BikebotPlant input or state: x, steer_rate"):
        plant.EvalTimeDerivatives(context)


# ---------------------------------------------------------------------------
# The EIC law: Eqs. (6)-(14), the BEM solve of Eq. (13) and its derivatives
# ---------------------------------------------------------------------------


def _eic_samples(n, seed=0):
    """States and references near the R = 6 m "8" (the BEM feasible)."""
    from bikebot_drake.simulation import SimulationConfig

    cfg = SimulationConfig(scenario="figure8", radius=6.0, speed=2.1)
    traj = cfg.trajectory()
    rng = np.random.default_rng(seed)
    out = []
    for t in rng.uniform(0.0, 30.0, n):
        ref = traj.reference_vector(t)
        x = cfg.initial_state().astype(float)
        x[0:2] = ref[0:2] + rng.normal(0, 0.3, 2)
        x[2] = math.atan2(ref[3], ref[2]) + rng.normal(0, 0.1)
        x[3] = math.hypot(ref[2], ref[3]) + rng.normal(0, 0.2)
        x[4], x[5] = rng.normal(0, 0.3), rng.normal(0, 0.1)
        x[6], x[7], x[8] = rng.normal(0, 0.1), rng.normal(0, 0.3), rng.normal(0, 0.3)
        out.append((x, ref, float(t)))
    return out


@pytest.mark.parametrize("backend", BACKENDS)
def test_compiled_eic_law_agrees_with_eic_control(backend, monkeypatch):
    from bikebot_drake.controllers.eic_compiled import compiled_eic
    from bikebot_drake.controllers.eic_laws import DIAGNOSTIC_NAMES, EicGains, eic_control

    monkeypatch.setenv("BIKEBOT_COMPILE", backend)
    params, gains = P.replace(J_b=2.2), EicGains(a0=150.0, b1=7.0)  # arguments, not constants
    law = compiled_eic(params, gains)
    assert law.at_root.backend == ("python" if backend == "python" else _compile.backend())
    for x, ref, t in _eic_samples(25):
        for guess in (None, x[6]):
            u, d = eic_control(params, gains, x, ref, guess=guess, time=t)
            cu, cd = law(x, ref, guess, t)
            assert _close(cu, u) < 1e-10
            # the diagnostics hold phi_b^e (Eq. 13) and its derivatives along N_ext
            assert _close(cd, [d[k] for k in DIAGNOSTIC_NAMES]) < 1e-10


@pytest.mark.parametrize("backend", BACKENDS)
def test_compiled_bem_residual_and_newton_agree(backend, monkeypatch):
    from bikebot_drake._math import FLOAT_OPS
    from bikebot_drake.controllers.eic_compiled import compiled_eic
    from bikebot_drake.controllers.eic_laws import (
        BEM_RELATIVE_TOLERANCE,
        EicGains,
        _newton,
        bem_residual,
        solve_bem,
    )

    monkeypatch.setenv("BIKEBOT_COMPILE", backend)
    law = compiled_eic(P, EicGains())
    rng = np.random.default_rng(5)
    for _ in range(50):
        roll, v, w, u, pw = (
            rng.uniform(-1.2, 1.2),
            rng.uniform(0.5, 4),
            rng.normal(0, 0.5),
            rng.normal(0, 2),
            rng.normal(0, 0.5),
        )
        F = bem_residual(P, roll, v, w, u, pw)
        assert abs(law.residual(roll, v, w, u, pw) - F) < 1e-10 * (1 + abs(F))
        root = solve_bem(P, v, w, u, pw)
        fast = solve_bem(P, v, w, u, pw, residual=law.residual)
        assert type(fast) is float
        assert abs(fast - root) < 1e-10
        assert abs(bem_residual(P, fast, v, w, u, pw)) < BEM_RELATIVE_TOLERANCE * P.m_b * P.g * P.h_b
        if law.newton is not None:  # numba: the loop compiled, from the law's start and from far ones
            looped = solve_bem(P, v, w, u, pw, residual=law.residual, newton=law.newton)
            assert type(looped) is float and abs(looped - root) < 1e-10
            for x0 in (math.atan(v * w / P.g), roll, rng.uniform(-1.6, 1.6)):
                x, F = law.newton(x0, v, w, u, pw)
                x_py, F_py = _newton(law.residual, x0, (v, w, u, pw), P, FLOAT_OPS)
                assert abs(x - x_py) < 1e-10 and abs(F - F_py) < 1e-10 * (1 + abs(F_py))
    # numba compiles the loop; the generated Python (no numba) runs it in Python
    assert (law.newton is not None) == (_compile.backend() == "numba")


def test_eic_law_float_path_matches_the_generic_path_and_keeps_its_errors(monkeypatch):
    from bikebot_drake.controllers.eic import EicLaw
    from bikebot_drake.controllers.eic_laws import LowSpeedError, NonFiniteInputError

    def call(setting, x, ref, memory):
        monkeypatch.setenv("BIKEBOT_COMPILE", setting)
        law = EicLaw(P)
        out, new = law(0.5, {"state": x, "reference": ref}, memory)
        return out, new, law

    for x, ref, _ in _eic_samples(5, seed=2):
        for memory in (np.array([0.0, 0.0]), np.array([x[6], 1.0])):
            fast, new_fast, law = call("auto", x, ref, memory)
            assert law._compiled  # the compiled path ran
            slow, new_slow, law = call("off", x, ref, memory)
            assert law._compiled is False
            for port in ("actuation", "diagnostics"):
                assert _close(fast[port], slow[port]) < 1e-10
            assert _close(new_fast, new_slow) < 1e-10
    monkeypatch.setenv("BIKEBOT_COMPILE", "auto")
    x, ref, _ = _eic_samples(1)[0]
    # a used law still pickles (for worker processes); the copy compiles again
    law = EicLaw(P)
    first, _ = law(0.0, {"state": x, "reference": ref}, np.zeros(2))
    copy = pickle.loads(pickle.dumps(law))
    again, _ = copy(0.0, {"state": x, "reference": ref}, np.zeros(2))
    assert copy._compiled and np.array_equal(first["actuation"], again["actuation"])
    slow_x = x.copy()
    slow_x[3] = 0.2
    with pytest.raises(LowSpeedError, match="speed 0.200 m/s is below the EIC minimum"):
        EicLaw(P)(0.0, {"state": slow_x, "reference": ref}, np.zeros(2))
    bad = ref.copy()
    bad[4] = np.nan
    with pytest.raises(NonFiniteInputError, match="non-finite controller input"):
        EicLaw(P)(0.0, {"state": x, "reference": bad}, np.zeros(2))
    idle = EicLaw(P, on_low_speed="idle")
    out, new = idle(0.0, {"state": slow_x, "reference": ref}, np.array([0.3, 1.0]))
    assert np.all(out["actuation"] == 0.0) and np.array_equal(new, [0.3, 1.0])


@pytest.mark.parametrize("backend", BACKENDS)
def test_eic_law_flat_sample_is_its_call_flattened_and_none_where_the_generic_path_runs(backend, monkeypatch):
    """SampledLaw_ holds EicLaw.held_sample's floats on float updates: they must
    be __call__'s [memory, actuation, diagnostics], bit for bit."""
    from bikebot_drake.controllers.eic import EicLaw

    monkeypatch.setenv("BIKEBOT_COMPILE", backend)
    law = EicLaw(P)
    for x, ref, t in _eic_samples(8, seed=4):
        for memory in (np.array([0.0, 0.0]), np.array([x[6], 1.0])):
            inputs = {"state": x, "reference": ref}
            out, new = law(t, inputs, memory)
            flat = law.held_sample(t, inputs, memory)
            assert type(flat) is tuple and all(type(v) is float for v in flat)
            assert np.array_equal(np.array(flat), np.concatenate([new, out["actuation"], out["diagnostics"]]))
    x, ref, t = _eic_samples(1)[0]
    slow, bad = x.copy(), ref.copy()
    slow[3], bad[4] = 0.2, np.nan
    for inputs, memory in (
        ({"state": slow, "reference": ref}, np.zeros(2)),  # below v_min: the typed error or the idling
        ({"state": x, "reference": bad}, np.zeros(2)),  # non-finite input: the typed error
        ({"state": x[:, None], "reference": ref[:, None]}, np.zeros((2, 1))),  # a batch
        ({"state": x.astype(object), "reference": ref}, np.zeros(2)),  # not float64
    ):
        assert law.held_sample(t, inputs, memory) is None
    monkeypatch.setenv("BIKEBOT_COMPILE", "off")
    assert EicLaw(P).held_sample(t, {"state": x, "reference": ref}, np.zeros(2)) is None


def test_a_python_branch_on_a_traced_value_says_where_to_go():
    tape = _compile.Tape()
    (a,) = tape.inputs("a", 1)
    with pytest.raises(TypeError, match="no truth value: branch with bikebot_drake._math.where"):
        if a > 0:
            pass


@pytest.mark.parametrize("backend", BACKENDS)
def test_compiled_references_agree_with_the_trajectories(backend, monkeypatch):
    from bikebot_drake.trajectories import Circle, FigureEight, SpeedProfileLine, TrajectorySource

    monkeypatch.setenv("BIKEBOT_COMPILE", backend)
    ts = np.random.default_rng(4).uniform(-50.0, 200.0, 300)  # both halves of the "8", and t < 0
    # one compilation per class serves every radius and speed (they are arguments)
    profiles = [
        SpeedProfileLine(),
        SpeedProfileLine(
            speed=1.3, t_rest=2.0, t_accel=3.0, t_cruise=0.5, t_decel=7.0, heading=0.7, start=(1, -2)
        ),
    ]
    for traj in [
        FigureEight(radius=6.0, speed=2.1),
        FigureEight(radius=4, speed=1.3),
        Circle(turn=-1),
        *profiles,
    ]:
        fn, values = traj.compiled_reference()
        compiled = np.array([fn((t,), values) for t in ts]).T
        assert _close(compiled, traj.reference_vector(ts)) < 1e-10
    # the profile's phase boundaries (and one ulp before each), and its start and heading: at rest
    # after the profile it stands V (ta / 2 + tc + td / 2) = 1.3 (1.5 + 0.5 + 3.5) m from its start
    line = profiles[1]
    fn, values = line.compiled_reference()
    bounds = np.cumsum([line.t_rest, line.t_accel, line.t_cruise, line.t_decel])
    for t in [*bounds, *np.nextafter(bounds, -np.inf)]:
        assert _close(fn((t,), values), line.reference_vector(t)) < 1e-10
    end = [1.0 + 7.15 * math.cos(0.7), -2.0 + 7.15 * math.sin(0.7)]
    assert _close(fn((100.0,), values), [*end, *np.zeros(8)]) < 1e-12
    for start in ([1.0, -2.0], np.array([1.0, -2.0])):  # a start given as a list or an array is traced too
        other = SpeedProfileLine(
            **{**{k: getattr(line, k) for k in ("speed", "t_rest", "t_accel")}, "start": start}
        )
        f, v = other.compiled_reference()
        assert _close(f((100.0,), v)[:2], other.position(100.0)) < 1e-12 and other.position(100.0)[0] > 1.0
    source = TrajectorySource(FigureEight())
    context = source.CreateDefaultContext()
    context.SetTime(40.0)  # in the second (left) circle
    fast = source.get_output_port().Eval(context)
    assert source._fast and _close(fast, FigureEight().reference_vector(40.0)) < 1e-10


def test_the_smoothsteps_horner_rule_is_numpys_polynomial():
    """The speed profile's smoothstep (its integral and derivatives), written
    traceably, gives numpy Polynomial's values bit for bit."""
    from bikebot_drake.trajectories.library import _smoothstep

    tau = np.concatenate([np.random.default_rng(8).uniform(-0.5, 1.5, 500), [0.0, 0.5, 1.0]])
    S = np.polynomial.Polynomial([0, 0, 0, 0, 35, -84, 70, -20])
    for k in (-1, 0, 1, 2, 3):
        want = (S.integ() if k < 0 else S.deriv(k))(tau)
        assert np.array_equal(_smoothstep(tau, k), want) and _smoothstep(float(tau[7]), k) == want[7]
    assert _smoothstep(1.0, -1) == 0.5 and _smoothstep(1.0, 0) == 1.0  # the ramp's distance and speed


def test_traced_modulo_follows_numpy():
    tape = _compile.Tape()
    a, b = tape.inputs("ab", 2)
    source = _compile.emit_source("f", tape, ["ab"], [np.mod(a, b), 7.5 % b])
    fn = _compile.CompiledFunction("f", source, 2, use_numba=False)
    for av, bv in [(7.3, 2.0), (-7.3, 2.0), (7.3, -2.0), (-0.0, 3.0)]:
        assert fn(np.array([av, bv])) == (np.mod(av, bv), np.mod(7.5, bv))
    with pytest.raises(_compile.CompiledDomainError):  # x % 0.0: the callers fall back
        fn(np.array([1.0, 0.0]))


def test_trajectories_compile_only_when_enabled(monkeypatch):
    from bikebot_drake.trajectories import FigureEight, Line

    assert Line().compiled_reference() is None  # not written traceably
    monkeypatch.setenv("BIKEBOT_COMPILE", "off")
    assert FigureEight().compiled_reference() is None


_TWO_PROCESSES = r"""
import sys, time
from pathlib import Path
import numpy as np
from bikebot_drake import _compile

single = _compile._numba_function(
    "lock_probe", "def lock_probe(a):\n    return math.sin(a[0]) + a[1] * a[2]\n"
)
module = _compile.compile_module(
    "lock_probe_module",
    "def inner(x):\n    return x * x + 1.0\n\n\ndef outer(a):\n    return inner(a[0]) - a[1]\n",
    ["inner", "outer"],
)
Path(sys.argv[2]).touch()  # ready
while not Path(sys.argv[1]).exists():  # go: both at once
    time.sleep(0.002)
a = np.array([0.3, 2.0, 5.0])
values = [single(a), module.outer(a)]
fns = {"single": single, "inner": module.inner, "outer": module.outer}
print({k: (sum(f.stats.cache_misses.values()), sum(f.stats.cache_hits.values())) for k, f in fns.items()})
print(values)
"""


@pytest.mark.skipif(_compile.backend() != "numba", reason="numba's cache only")
def test_two_processes_compiling_the_same_new_kernels_at_once_compile_each_once(tmp_path):
    """Both pytest-xdist workers (or Dask workers) on an empty cache want the
    same kernels at the same moment: the lock on each cache file makes the
    second wait and load the first one's machine code. Counted by numba's
    own statistics (cache misses = compilations), in two processes released
    together on a new BIKEBOT_CACHE_DIR; ``outer`` calls ``inner``, so a
    compilation takes its module's lock again in the same thread."""
    import ast
    import os
    import subprocess
    import sys
    import time
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    env = dict(os.environ, BIKEBOT_CACHE_DIR=str(tmp_path / "cache"), PYTHONPATH=str(root))
    go = tmp_path / "go"
    procs = []
    for i in range(2):
        ready = tmp_path / f"ready{i}"
        cmd = [sys.executable, "-c", _TWO_PROCESSES, str(go), str(ready)]
        procs.append((ready, subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, text=True)))
    deadline = time.monotonic() + 120
    while not all(r.exists() for r, _ in procs) and time.monotonic() < deadline:
        time.sleep(0.01)
    go.touch()
    outs = [p.communicate(timeout=120)[0].splitlines() for _, p in procs]
    assert all(p.returncode == 0 for _, p in procs)
    stats = [ast.literal_eval(o[0]) for o in outs]
    for name in ("single", "inner", "outer"):
        assert sum(s[name][0] for s in stats) == 1, (name, stats)  # compiled once in all
    for name in ("single", "outer"):  # what each process called: loaded by the other
        assert sorted(s[name] for s in stats) == [(0, 1), (1, 0)], (name, stats)
    expected = [math.sin(0.3) + 2.0 * 5.0, 0.3 * 0.3 + 1.0 - 2.0]
    for o in outs:
        assert ast.literal_eval(o[1]) == pytest.approx(expected, rel=1e-15)

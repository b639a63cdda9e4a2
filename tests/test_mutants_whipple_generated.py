"""plant/whipple_generated.py (generated code) against the symbolic
derivation it was generated from, evaluated independently.

``whipple_derivation.derive()`` gives Kane's M, F and the contact height
as sympy trees; here they are evaluated by a small memoized walk over the
trees (Add, Mul, Pow, sin, cos, numbers and symbols: no cse, no printer,
no generated text), on random states and on random bicycles (each of the
29 geometric parameters scaled independently, so that no term vanishes by
a coincidence of the benchmark's values), and the generated functions
must give the same numbers: floats, batches, and AutoDiffXd object arrays
(whose derivatives are checked against the tree's own sympy derivative).

test_whipple.py::test_generated_module_is_up_to_date checks that the text
is what the generator writes; this checks what the text computes, so a
change to the file by hand is caught even where the text test is not run.
``derive`` (Kane's method, about 3 s of sympy) is memoized: one run per
process."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest

sp = pytest.importorskip("sympy")

from bikebot_drake.plant import whipple as wh  # noqa: E402
from bikebot_drake.plant import whipple_derivation as wd  # noqa: E402
from bikebot_drake.plant import whipple_generated as gen  # noqa: E402

N = 5  # random states (and random bicycles) per batch
# one worker with test_whipple.py::test_generated_module_is_up_to_date, whose
# generate() runs the same memoized derive(): the suite derives once
pytestmark = pytest.mark.xdist_group("whipple_derive")


def _evaluate(exprs, values: dict):
    """Each sympy expression of ``exprs`` at ``values`` (name -> float or
    array), by a walk over its tree with every sub-tree evaluated once."""
    memo: dict = {}

    def ev(e):
        if e in memo:
            return memo[e]
        if e.is_Symbol:
            v = values[e.name]
        elif e.is_Number:
            v = float(e)
        elif e.is_Add:
            v = functools.reduce(lambda a, b: a + b, (ev(a) for a in e.args))
        elif e.is_Mul:
            v = functools.reduce(lambda a, b: a * b, (ev(a) for a in e.args))
        elif e.is_Pow:
            v = ev(e.base) ** ev(e.exp)
        elif isinstance(e, sp.sin):
            v = np.sin(ev(e.args[0]))
        elif isinstance(e, sp.cos):
            v = np.cos(ev(e.args[0]))
        else:  # pragma: no cover - a node the derivation does not produce
            raise TypeError(f"no rule for {type(e).__name__}")
        memo[e] = v
        return v

    return [ev(e) for e in exprs]


def _random_case(seed: int):
    """k of the bikebot with each parameter scaled by U(0.7, 1.3) per
    sample, and random q, u, inputs: dicts of (N,) arrays."""
    rng = np.random.default_rng(seed)
    base = wh.geometric_parameters(wh.bikebot())
    k = {n: base[n] * rng.uniform(0.7, 1.3, N) for n in wd.GEOMETRIC_NAMES}
    k["omega_s"] = rng.uniform(50.0, 150.0, N)  # the bikebot's own spin may be 0 in some configs
    k["I_z"] = rng.uniform(0.01, 0.05, N)
    q = {"roll": rng.uniform(-0.6, 0.6, N), "pitch": rng.uniform(-0.3, 0.3, N),
         "steer": rng.uniform(-0.6, 0.6, N), "pivot": rng.uniform(-1.2, 1.2, N)}  # fmt: skip
    u = {n: rng.uniform(-2.0, 2.0, N) for n in wd.SPEED_NAMES}
    inputs = {"rear_torque": rng.uniform(-5, 5, N), "steer_torque": rng.uniform(-5, 5, N),
              "pivot_rate": rng.uniform(-3, 3, N)}  # fmt: skip
    return k, q, u, inputs


@functools.cache
def _derived():
    return wd.derive()


def _expected(name: str, values: dict) -> np.ndarray:
    m = _derived()[name]
    flat = _evaluate(list(m), values)
    return np.array([np.broadcast_to(v, (N,)) for v in flat]).reshape(m.rows, m.cols, N)


def _close(got, want):
    # the generated code's common sub-expressions round differently from the
    # tree: 1e-12 relative per entry at most here; allowed 1e-9 of the entry
    # plus 1e-12 of the matrix's largest entry per sample (some entries are
    # zero up to rounding: 1e-20 of the largest)
    scale = np.abs(want).max(axis=(0, 1), keepdims=True)
    assert got.shape == want.shape
    err = np.abs(got - want)
    assert np.all(err <= 1e-9 * np.abs(want) + 1e-12 * scale), (err / (np.abs(want) + scale)).max()


@pytest.mark.parametrize("seed", [0, 1])
def test_mass_forcing_is_kanes_m_and_f_at_random_states_and_bicycles(seed):
    k, q, u, inputs = _random_case(seed)
    M, F = gen.mass_forcing(k, q, u, inputs)
    values = k | q | u | inputs
    assert M.dtype == float and F.dtype == float
    _close(M, _expected("M", values))
    _close(F, _expected("F", values))


def test_velocity_constraints_are_the_bottom_rows_of_m_and_the_contact_height_is_the_constraint():
    k, q, _, _ = _random_case(2)
    values = k | q
    B = gen.velocity_constraints(k, q)
    _close(B, _expected("M", values | {n: 0.0 for n in ("pivot", "pivot_rate")})[3:])
    h = gen.holonomic(k, q)
    want = _expected("holonomic", values)
    assert np.all(np.abs(h - want) <= 1e-12 * np.abs(want).max() + 1e-15)
    # a pitch that solves the constraint (whipple.pitch_for, Newton on the float
    # function) is a zero of the tree's height too
    p = wh.bikebot()
    kb = wh.geometric_parameters(p)
    roll, steer = 0.2, -0.3
    pitch = wh.pitch_for(p, roll, steer)
    (height,) = _evaluate(list(_derived()["holonomic"]), kb | {"roll": roll, "pitch": pitch, "steer": steer})
    assert abs(height) < 1e-12 and abs(pitch) > 1e-4


def test_a_scalar_state_gives_scalar_entries_and_a_batch_broadcasts_against_scalar_parameters():
    k, q, u, inputs = _random_case(3)
    k1 = {n: float(v[0]) for n, v in k.items()}
    one = lambda d: {n: float(v[1]) for n, v in d.items()}  # noqa: E731
    M, F = gen.mass_forcing(k1, one(q), one(u), one(inputs))
    assert M.shape == (6, 6) and F.shape == (6, 1)
    Mb, Fb = gen.mass_forcing(k1, q, u, inputs)  # k scalar, the state a batch
    assert Mb.shape == (6, 6, N) and Fb.shape == (6, 1, N)
    assert np.allclose(Mb[..., 1], M, rtol=1e-13, atol=1e-13) and np.allclose(Fb[..., 1], F, rtol=1e-13)
    assert gen.holonomic(k1, one(q)).shape == (1, 1) and gen.velocity_constraints(k1, one(q)).shape == (3, 6)


def test_autodiff_entries_carry_the_values_and_the_derivatives_of_the_trees():
    """q and u as AutoDiffXd (derivative 1 in roll): the object arrays hold
    the float values, and d/droll of M[0, 0], F[0, 0] and of the contact
    height equal the sympy derivatives of the trees, evaluated by the walk."""
    from pydrake.autodiffutils import AutoDiffXd

    k, q, u, inputs = _random_case(4)
    k1 = {n: float(v[0]) for n, v in k.items()}
    qf, uf, inf = ({n: float(v[0]) for n, v in d.items()} for d in (q, u, inputs))
    qa = {n: AutoDiffXd(v, [1.0] if n == "roll" else [0.0]) for n, v in qf.items()}
    M, F = gen.mass_forcing(k1, qa, uf, inf)
    h = gen.holonomic(k1, qa)
    assert M.dtype == object and F.dtype == object and h.dtype == object
    Mf, Ff = gen.mass_forcing(k1, qf, uf, inf)
    value = np.vectorize(lambda e: e.value() if isinstance(e, AutoDiffXd) else e, otypes=[float])
    assert np.allclose(value(M), Mf, rtol=1e-13, atol=1e-13)
    assert np.allclose(value(F), Ff, rtol=1e-13, atol=1e-13)
    d = _derived()
    values = k1 | qf | uf | inf
    # d/droll of the trees: sympy's derivative for the small contact height,
    # a central difference of the walk for M[0, 0] and F[0, 0] (sympy's diff
    # of those trees takes seconds)
    (dh,) = _evaluate([sp.diff(d["holonomic"][0, 0], sp.Symbol("roll"))], values)
    eps = 1e-6
    up, down = ({**values, "roll": qf["roll"] + s} for s in (eps, -eps))
    pair = [d["M"][0, 0], d["F"][0, 0]]
    dM, dF = ((a - b) / (2 * eps) for a, b in zip(_evaluate(pair, up), _evaluate(pair, down), strict=True))
    wants = (dM, dF, dh)
    for got, want, rel in zip((M[0, 0], F[0, 0], h[0, 0]), wants, (1e-6, 1e-6, 1e-9), strict=True):
        assert got.derivatives()[0] == pytest.approx(float(want), rel=rel, abs=1e-9)
    assert not math.isclose(float(wants[0]), 0.0, abs_tol=1e-6)  # a derivative that says something

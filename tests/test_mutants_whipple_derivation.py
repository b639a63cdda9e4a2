"""plant/whipple_derivation.py's code generation on a small stand-in for
Kane's equations: the memoized factor_terms and cse against sympy's own, the
generated functions executed against sympy's values (floats, batches, object
arrays, each argument holding only the names it uses), and the generated
header and docstrings against the committed whipple_generated.py.

``derive`` itself (Kane's method, memoized and so not mutated: mutmut skips
decorated functions) and the whole regeneration, compared with the file
(seconds of sympy), are test_whipple.py::test_generated_module_is_up_to_date's."""

from __future__ import annotations

import importlib
import inspect

import numpy as np
import pytest

sp = pytest.importorskip("sympy")

from bikebot_drake.plant import whipple_derivation as wd  # noqa: E402

S = {n: sp.Symbol(n) for n in (*wd.GEOMETRIC_NAMES, *wd.COORDINATE_NAMES, *wd.SPEED_NAMES, *wd.INPUT_NAMES)}


def _stand_in():
    """M (6 x 6, its bottom rows of q and k only), F (6 x 1) and the contact
    height (1 x 1), with shared sub-expressions, signs, roots and powers."""
    s = S
    c = s["rR"] * sp.cos(s["roll"]) + s["forkoffset"] * sp.sin(s["steer"])
    r = sp.sqrt(s["framelength"] ** 2 + s["forklength"] ** 2 * sp.cos(s["pitch"]) ** 2)
    M = sp.zeros(6, 6)
    for i in range(6):
        for j in range(6):
            M[i, j] = (i + 1) * c - j * r * sp.sin(s["pitch"] + s["steer"]) + int(i == j) * s["rF"]
    M[0, 0] += s["Iframe11"] + s["I_z"] * sp.cos(s["pivot"]) ** 2
    M[1, 2] = -2 * s["mframe"] * c**2 - 2 * s["mfork"] * c
    F = sp.Matrix(
        [
            -s["g"] * s["mframe"] * sp.sin(s["roll"]) + s["rear_torque"] * c,
            s["steer_torque"] - s["Iwr22"] * s["wheel_rate"] * s["roll_rate"],
            s["I_z"] * s["omega_s"] * sp.cos(s["pivot"]) * s["pivot_rate"] - r * s["steer_rate"] ** 2,
            -(s["yaw_rate"] ** 2) * c - s["pitch_rate"] * s["front_wheel_rate"],
            c * r,
            -3 * s["mwf"] * s["g"] / r,
        ]
    )
    h = sp.Matrix([[s["rF"] * sp.cos(s["roll"]) - s["rR"] + s["framelength"] * sp.sin(s["pitch"])]])
    return {"M": M, "F": F, "holonomic": h}


@pytest.fixture
def generated():
    """The module generate() writes from the stand-in, executed, and the stand-in.
    Generated for each test (0.1 s): mutmut maps a function to the tests that
    ran it, and a module fixture runs only in the first test."""
    d = _stand_in()
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(wd, "derive", lambda: d)
        text = wd.generate()
    ns: dict = {}
    exec(compile(text, "whipple_generated_stand_in.py", "exec"), ns)
    return text, ns, d


def _values(rng, names, shape=()):
    return {n: rng.uniform(0.2, 1.2, shape) if shape else rng.uniform(0.2, 1.2) for n in names}


def _used(exprs, names):
    free = set().union(*(e.free_symbols for m in exprs for e in m))
    return [n for n in names if S[n] in free]


@pytest.mark.parametrize("shape", [(), (4,)])
def test_the_generated_functions_compute_the_stand_in(generated, shape):
    _, ns, d = generated
    rng = np.random.default_rng(len(shape))
    groups = (wd.GEOMETRIC_NAMES, wd.COORDINATE_NAMES, wd.SPEED_NAMES, wd.INPUT_NAMES)
    cases = [
        ("mass_forcing", [d["M"], d["F"]], 4),
        ("velocity_constraints", [d["M"][3:, :]], 2),
        ("holonomic", [d["holonomic"]], 2),
    ]
    for name, exprs, n_args in cases:
        # each argument maps only the names its function uses: unpacking another one fails
        args = [_values(rng, _used(exprs, g), shape) for g in groups[:n_args]]
        got = ns[name](*args)
        got = got if isinstance(got, tuple) else (got,)
        values = {S[n]: v for a in args for n, v in a.items()}
        for m, out in zip(exprs, got, strict=True):
            entries = sp.lambdify(list(values), list(m), "numpy")(*values.values())
            want = np.array([np.broadcast_to(e, shape) for e in entries]).reshape(m.shape + shape)
            assert out.shape == m.shape + shape and out.dtype == np.float64, name
            np.testing.assert_allclose(out, want, rtol=1e-12, err_msg=name)


def test_autodiff_arrays_give_object_arrays_of_the_same_values(generated):
    from pydrake.autodiffutils import AutoDiffXd

    _, ns, d = generated
    k = {n: 0.7 for n in _used([d["holonomic"]], wd.GEOMETRIC_NAMES)}
    qf = {n: np.array([0.3, 0.4]) for n in _used([d["holonomic"]], wd.COORDINATE_NAMES)}
    q = {n: np.array([AutoDiffXd(v, [1.0]) for v in qf[n]], dtype=object) for n in qf}
    h = ns["holonomic"](k, q)
    assert h.dtype == object and h.shape == (1, 1, 2)
    np.testing.assert_allclose([e.value() for e in h.ravel()], ns["holonomic"](k, qf).ravel(), rtol=1e-15)


def test_the_header_signatures_and_docstrings_are_the_committed_files(generated):
    text, ns, _ = generated
    committed = wd.GENERATED.read_text()
    head = "def mass_forcing("
    assert text.split(head)[0] == committed.split(head)[0]
    module = importlib.import_module("bikebot_drake.plant.whipple_generated")
    for name in ("mass_forcing", "velocity_constraints", "holonomic"):
        mine, theirs = ns[name], getattr(module, name)
        assert inspect.signature(mine) == inspect.signature(theirs), name
        assert mine.__doc__ == theirs.__doc__, name
    assert text.endswith("\n") and not text.endswith("\n\n")
    # cse's temporaries are x0, x1, ... in each function, as in the file
    for part in (text, committed):
        for body in part.split("\ndef ")[2:]:
            temps = [ln.split(" = ")[0].strip() for ln in body.splitlines() if ln.startswith("    x")]
            assert temps == [f"x{i}" for i in range(len(temps))]
    assert text.count("\n    x0 = ") == 2  # mass_forcing and velocity_constraints have shared terms
    assert "numpy." not in text


def _samples():
    s = S
    a, b, c = s["rR"], s["rF"], s["roll"]
    return [
        -2 * a * sp.cos(c) - 2 * b * sp.cos(c) ** 2,  # every term negative: the sign comes out
        3 * a * b + 6 * a * sp.sin(c) ** 2,
        sp.sqrt(4 * a**2 + 4 * a * b),
        a ** (2 * b) + a ** (2 * b) * c,  # a power with a product exponent (sympy's "special")
        sp.sin(2 * a + 2 * b) * (a * b + a * c),
        (a * b + a * c) ** 3 - (-a - b),
        -a,
        a,
        sp.Integer(4),
        sp.Rational(-6, 4) * a * c + sp.Rational(3, 2) * b * c,
        sp.cos(c) * (4 * a - 6 * b) / (2 * a + 2 * c),
        # the flags' cases: rational and radical contents, fractions, an unevaluated product
        sp.Rational(1, 2) * a * c + sp.Rational(1, 3) * b * c,
        sp.sqrt(2) * a * c + sp.sqrt(6) * b * c,
        a / (b + c) + c / (b + c) + a * c / (2 * b + 2 * c),
        -sp.Rational(3, 4) * a / b - sp.Rational(3, 2) * c / b,
        a ** sp.Mul(2, b, evaluate=False) + 2 * a * b,
        (2 * a + 2 * b) ** sp.Rational(1, 2) + (3 * a * c + 3 * b * c) ** 2,
        -sp.sin(a) * sp.cos(c) - sp.sin(c) * sp.cos(a),  # a term of Kane's M: its sign comes out
        # terms over different denominators: factor_terms (fraction=False) keeps them apart,
        # gcd_terms' default (fraction=True) would put them over rF
        c + a / b,
        a * b + a * c / b,
        # a term whose factored exponent is an unevaluated product, -(rF + 2): sympy's "special"
        a ** (-b - 2) + a,
    ]


def test_the_memoized_factor_terms_is_sympys():
    do = wd._factor_terms_memo()
    for e in _samples():
        assert do(e) == sp.factor_terms(e), e
        assert do(e) == sp.factor_terms(e), e  # from the memo too
    assert do(3) == sp.factor_terms(3)


def test_cse_is_sympys_basic_cse():
    exprs = _samples()
    want = sp.cse(exprs, symbols=sp.numbered_symbols("x"), optimizations="basic")
    assert wd._cse(exprs) == want
    exprs = list(_stand_in()["M"])
    assert wd._cse(exprs) == sp.cse(exprs, symbols=sp.numbered_symbols("x"), optimizations="basic")


def test_main_writes_the_generated_text(monkeypatch, tmp_path, capsys):
    d = _stand_in()
    monkeypatch.setattr(wd, "derive", lambda: d)
    out = tmp_path / "whipple_generated.py"
    monkeypatch.setattr(wd, "GENERATED", out)
    wd.main()
    assert out.read_text() == wd.generate()
    assert capsys.readouterr().out == f"wrote {out}\n"


def test_what_is_not_a_sum_product_power_or_function_is_sympys_factor_terms():
    a, b, c = S["rR"], S["rF"], S["roll"]
    do = wd._factor_terms_memo()
    for e in (sp.Tuple(2 * a + 2 * b, c), sp.Eq(2 * a + 2 * b, c)):
        assert do(e) == sp.factor_terms(e) != e, e


def test_the_memo_factors_each_distinct_sub_expression_once(monkeypatch):
    """The point of the memo: a + b, inside a sine, a cosine and a power,
    goes through gcd_terms once (sympy's factor_terms: once per occurrence),
    and a second call of the whole expression not at all."""
    import sympy.core.exprtools as exprtools

    a, b, c = S["rR"], S["rF"], S["roll"]
    e = sp.sin(a + b) + sp.cos(a + b) * c + (a + b) ** 3 * c
    want = sp.factor_terms(e)
    seen = []
    real = exprtools.gcd_terms
    monkeypatch.setattr(exprtools, "gcd_terms", lambda terms, **kw: seen.append(terms) or real(terms, **kw))
    do = wd._factor_terms_memo()
    assert do(e) == want
    assert seen.count(a + b) == 1 and len(seen) == 2
    assert do(e) == want and len(seen) == 2


def test_the_printer_refuses_a_function_numpy_does_not_have():
    """An unknown function in Kane's output would be printed as a call of a
    name the generated module does not define: the printer refuses it."""
    f = sp.Function("f")(S["rR"])
    with pytest.raises(Exception, match="Unsupported"):
        wd._code(wd._printer(), f)
    assert wd._code(wd._printer(), sp.sin(S["rR"])) == "np.sin(rR)"


def test_a_function_of_three_matrices_returns_each_its_own_entries(generated):
    """_function's flat cse output is split back matrix by matrix, whatever
    their number and shapes (the package's functions have one or two)."""
    _, ns, _ = generated
    a, b, c = S["rR"], S["rF"], S["roll"]
    mats = {
        "A": sp.Matrix([[a + b, a * b], [sp.sin(c), 2 * a]]),
        "B": sp.Matrix([[b**2, a - c, 3 * b]]),
        "C": sp.Matrix([[sp.cos(c) * a], [a + b + c]]),
    }
    scope = {"np": np, "_matrix": ns["_matrix"]}
    exec("\n".join(wd._function("three", "doc", "k, q", mats)), scope)
    k, q = {"rR": 0.3, "rF": 0.7}, {"roll": 0.2}
    values = {a: 0.3, b: 0.7, c: 0.2}
    for got, m in zip(scope["three"](k, q), mats.values(), strict=True):
        np.testing.assert_allclose(got, np.array(m.subs(values), float), rtol=1e-14)

"""A compiled float path for the single-source equations (issue 12).

Nothing here restates an equation. :func:`trace` runs one of the generic
functions (the same source the float, batch, AutoDiffXd and Expression
paths run) on pydrake ``symbolic.Variable`` inputs, parameters included, and
:func:`compile_expressions` turns the resulting Expressions into the source
of one scalar function: one line per distinct subexpression (common
subexpressions are shared), ``math`` functions, ``if_then_else`` as a
conditional expression. That source is then compiled by numba when numba is
importable, or executed as plain Python, which is still several times faster
than numpy on scalars.

The backend is chosen by the environment variable ``BIKEBOT_COMPILE``:

- ``auto`` (default): numba if importable, else generated Python;
- ``python``: generated Python even where numba is present;
- ``off``: no compiled path at all; every caller runs the generic functions.

A compiled function takes flat float arrays (its argument groups, in order)
and returns a tuple of floats. In Python mode a domain error (division by
zero, sqrt of a negative number) raises :class:`CompiledDomainError`, and
the callers then run the generic function, which has numpy's NaN/inf
semantics; numba is compiled with ``error_model="numpy"`` and so returns
them itself.
"""

from __future__ import annotations

import dataclasses
import math
import os
import types

import numpy as np
from pydrake.symbolic import Expression, ExpressionKind, Formula, FormulaKind, Variable

BACKENDS = ("auto", "python", "off")


class CompiledDomainError(ArithmeticError):
    """A generated Python function hit a math domain error or a division by
    zero; the caller falls back to the generic function."""


def backend() -> str:
    """The active backend, "numba", "python" or "off" (from BIKEBOT_COMPILE)."""
    choice = os.environ.get("BIKEBOT_COMPILE", "auto").strip().lower() or "auto"
    if choice not in BACKENDS:
        raise ValueError(f"BIKEBOT_COMPILE must be one of {', '.join(BACKENDS)}, got {choice!r}")
    if choice == "off":
        return "off"
    if choice == "python":
        return "python"
    try:
        import numba  # noqa: F401
    except ImportError:
        return "python"
    return "numba"


def enabled() -> bool:
    """True unless BIKEBOT_COMPILE=off."""
    return backend() != "off"


# ---------------------------------------------------------------------------
# Tracing: the generic functions on symbolic Variables
# ---------------------------------------------------------------------------


def symbolic_record(record, prefix: str):
    """(namespace, variables, field names): a stand-in for a frozen dataclass
    of floats (BikebotParams, EicGains) whose fields are symbolic Variables,
    so parameters stay arguments of the compiled function instead of
    constants baked into it."""
    names = [f.name for f in dataclasses.fields(record) if isinstance(getattr(record, f.name), float)]
    variables = [Variable(f"{prefix}_{n}") for n in names]
    ns = types.SimpleNamespace(**{n: Expression(v) for n, v in zip(names, variables, strict=True)})
    return ns, variables, names


def record_values(record, names) -> np.ndarray:
    """The float fields ``names`` of a record, as the compiled function's argument."""
    return np.array([getattr(record, n) for n in names], dtype=float)


def symbolic_vector(prefix: str, n: int):
    """(object array of n Expressions, list of their Variables)."""
    variables = [Variable(f"{prefix}_{i}") for i in range(n)]
    return np.array([Expression(v) for v in variables], dtype=object), variables


# ---------------------------------------------------------------------------
# Emission: Expressions -> the source of one scalar function
# ---------------------------------------------------------------------------

_UNARY = {
    ExpressionKind.Sin: "math.sin",
    ExpressionKind.Cos: "math.cos",
    ExpressionKind.Tan: "math.tan",
    ExpressionKind.Asin: "math.asin",
    ExpressionKind.Acos: "math.acos",
    ExpressionKind.Atan: "math.atan",
    ExpressionKind.Sinh: "math.sinh",
    ExpressionKind.Cosh: "math.cosh",
    ExpressionKind.Tanh: "math.tanh",
    ExpressionKind.Exp: "math.exp",
    ExpressionKind.Log: "math.log",
    ExpressionKind.Sqrt: "math.sqrt",
    ExpressionKind.Abs: "abs",
    ExpressionKind.Ceil: "math.ceil",
    ExpressionKind.Floor: "math.floor",
}
_COMPARE = {
    FormulaKind.Gt: ">",
    FormulaKind.Geq: ">=",
    FormulaKind.Lt: "<",
    FormulaKind.Leq: "<=",
    FormulaKind.Eq: "==",
    FormulaKind.Neq: "!=",
}


class _Emitter:
    """Hash-consing on the emitted code: a node whose code (over the names
    of its already emitted children) was seen before gets the earlier name,
    so each distinct subexpression is computed once."""

    def __init__(self, names: dict):
        self.names = names  # Variable id -> source name
        self.lines: list[str] = []
        self.memo: dict[str, str] = {}

    def _bind(self, e, code: str) -> str:
        name = self.memo.get(code)
        if name is None:
            name = self.memo[code] = f"t{len(self.lines)}"
            self.lines.append(f"    {name} = {code}")
        return name

    def term(self, e) -> str:
        if isinstance(e, (int, float)):
            return repr(float(e))
        kind = e.get_kind()
        if kind == ExpressionKind.Constant:
            return repr(float(e.Evaluate()))
        if kind == ExpressionKind.Var:
            return self.names[e.Unapply()[1][0].get_id()]
        _, args = e.Unapply()
        if kind == ExpressionKind.Add:
            code = " + ".join(self.term(a) for a in args if not (isinstance(a, float) and a == 0.0))
        elif kind == ExpressionKind.Mul:
            code = " * ".join(self.term(a) for a in args)
        elif kind == ExpressionKind.Div:
            code = f"{self.term(args[0])} / {self.term(args[1])}"
        elif kind == ExpressionKind.Pow:
            code = f"{self.term(args[0])} ** {self.term(args[1])}"
        elif kind in _UNARY:
            code = f"{_UNARY[kind]}({self.term(args[0])})"
        elif kind == ExpressionKind.Atan2:
            code = f"math.atan2({self.term(args[0])}, {self.term(args[1])})"
        elif kind in (ExpressionKind.Min, ExpressionKind.Max):
            fn = "min" if kind == ExpressionKind.Min else "max"
            code = f"{fn}({self.term(args[0])}, {self.term(args[1])})"
        elif kind == ExpressionKind.IfThenElse:
            cond, a, b = args
            code = f"({self.term(a)} if {self.formula(cond)} else {self.term(b)})"
        else:
            raise NotImplementedError(f"compile: no emitter for expression kind {kind}")
        return self._bind(e, code)

    def formula(self, f) -> str:
        kind = f.get_kind()
        _, args = f.Unapply()
        if kind in _COMPARE:
            return f"({self.term(args[0])} {_COMPARE[kind]} {self.term(args[1])})"
        if kind == FormulaKind.And:
            return "(" + " and ".join(self.formula(a) for a in args) + ")"
        if kind == FormulaKind.Or:
            return "(" + " or ".join(self.formula(a) for a in args) + ")"
        if kind == FormulaKind.Not:
            return f"(not {self.formula(args[0])})"
        if kind == FormulaKind.True_:
            return "True"
        if kind == FormulaKind.False_:
            return "False"
        raise NotImplementedError(f"compile: no emitter for formula kind {kind}")


def emit_source(name: str, groups, outputs, checked=()) -> str:
    """The source of ``def name(arg0, arg1, ...)`` returning the tuple of
    ``outputs`` (Expressions or floats) with ``groups[k]`` the Variables
    read from ``arg k``'s entries. With ``checked`` (indices of groups), the
    tuple starts with one more entry: 1.0 when every entry of those
    arguments is finite, else 0.0 (the input check, inside the compiled
    function)."""
    names, header = {}, []
    for k, group in enumerate(groups):
        for i, v in enumerate(group):
            names[v.get_id()] = f"a{k}_{i}"
            header.append(f"    a{k}_{i} = arg{k}[{i}]")
    em = _Emitter(names)
    terms = [em.term(Expression(o) if isinstance(o, (Variable, Formula)) else o) for o in outputs]
    if checked:
        finite = " and ".join(f"math.isfinite(a{k}_{i})" for k in checked for i in range(len(groups[k])))
        terms.insert(0, f"(1.0 if {finite} else 0.0)")
    args = ", ".join(f"arg{k}" for k in range(len(groups)))
    ret = ", ".join(terms) + ("," if len(terms) == 1 else "")
    return "\n".join([f"def {name}({args}):", *header, *em.lines, f"    return ({ret})", ""])


class CompiledFunction:
    """One generated scalar function: ``f(*arrays) -> tuple of floats``.

    Attributes: name, source (the generated Python), backend ("numba" or
    "python"), n_out (the number of outputs).
    """

    def __init__(self, name: str, source: str, n_out: int, use_numba: bool):
        self.name, self.source, self.n_out = name, source, n_out
        scope = {"math": math}
        exec(compile(source, f"<bikebot_drake._compile {name}>", "exec"), scope)
        self.python = scope[name]
        self.backend = "python"
        self._fn = self._python_call
        if use_numba:
            import numba

            self.numba = numba.njit(error_model="numpy", fastmath=False)(self.python)
            self.backend = "numba"
            self._fn = self.numba

    def _python_call(self, *arrays):
        try:
            return self.python(*[a.tolist() if isinstance(a, np.ndarray) else a for a in arrays])
        except (ZeroDivisionError, ValueError, OverflowError) as exc:
            raise CompiledDomainError(f"{self.name}: {exc}") from exc

    def __call__(self, *arrays):
        return self._fn(*arrays)


def compile_expressions(name: str, groups, outputs, checked=()) -> CompiledFunction:
    """Compile Expressions of the Variables in ``groups`` (one group per
    array argument) with the active backend; ``checked`` as for
    :func:`emit_source`.

    Raises:
        RuntimeError: BIKEBOT_COMPILE=off (callers check :func:`enabled`).
    """
    which = backend()
    if which == "off":
        raise RuntimeError("compile_expressions: BIKEBOT_COMPILE=off")
    source = emit_source(name, groups, list(outputs), checked)
    return CompiledFunction(name, source, len(outputs) + bool(checked), which == "numba")

"""A compiled float path for the single-source equations (issue 12).

Nothing here restates an equation. A generic function (the same source the
float, batch, AutoDiffXd and Expression paths run) is run once on
:class:`Traced` inputs, parameters included: a scalar type that records each
operation on a :class:`Tape`, once per distinct operation (common
subexpressions are shared by construction, which pydrake's Expression, with
no hash or identity visible from Python, cannot give an emitter without
walking every shared subtree again). :func:`compile_traced` turns the tape
into the source of one scalar function: one line per operation the outputs
need, ``math`` functions, ``where`` as a conditional expression. That
source is then compiled by numba when numba is importable, or executed as
plain Python, which is still several times faster than numpy on scalars.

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

import contextlib
import dataclasses
import hashlib
import importlib.util
import math
import os
import sys
import threading
import types
from pathlib import Path

import numpy as np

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
# Tracing: the generic functions on a recording scalar type
# ---------------------------------------------------------------------------


class Tape:
    """The operations of one trace, in order (so topologically sorted), each
    recorded once: an operation on the same operands returns the earlier
    node (common subexpressions are shared by construction)."""

    def __init__(self):
        self.nodes: list[tuple] = []  # (op, *operands): node indices ("input", "const": data)
        self.memo: dict[tuple, int] = {}

    def node(self, op: str, *args) -> Traced:
        key = (op, *args)
        i = self.memo.get(key)
        if i is None:
            i = self.memo[key] = len(self.nodes)
            self.nodes.append(key)
        return Traced(self, i)

    def inputs(self, prefix: str, n: int) -> np.ndarray:
        """An object array of n input nodes (one argument of the compiled
        function, read entry by entry)."""
        return np.array([self.node("input", prefix, i) for i in range(n)], dtype=object)


def _operand(tape: Tape, x):
    """The node index of x (a constant becomes a "const" node, keyed by its
    repr so that 2 and 2.0 are one node and 0.0 and -0.0 are two), or None
    for an operand a traced value does not combine with (a Jet: it then
    handles the operation)."""
    if isinstance(x, Traced):
        return x.i
    if isinstance(x, (bool, int, float, np.bool_, np.integer, np.floating)):
        return tape.node("const", repr(float(x))).i
    return None


class Traced:
    """A scalar whose operations are recorded on a :class:`Tape`.

    It behaves as floats do under arithmetic, comparisons and the numpy
    functions the equations use (through the methods numpy's object loops
    call: ``sin``, ``arctan2``, ...), alone or inside object arrays, so the
    generic functions run on it unchanged; a comparison is a traced
    condition, used by :func:`bikebot_drake._math.where`, and has no truth
    value (a Python branch on a value cannot be traced, and says so).
    """

    __slots__ = ("tape", "i")
    traced = True  # read by bikebot_drake._math.where

    def __init__(self, tape: Tape, i: int):
        self.tape, self.i = tape, i

    def _op(self, op, *others, reverse=False):
        args = [_operand(self.tape, o) for o in others]
        if any(a is None for a in args):
            return NotImplemented
        operands = [*args, self.i] if reverse else [self.i, *args]
        return self.tape.node(op, *operands)

    def select(self, a, b):
        """``a if self else b``, recorded (self a traced condition)."""
        return self.tape.node("where", self.i, _operand(self.tape, a), _operand(self.tape, b))

    def __add__(self, o):
        if isinstance(o, (int, float)) and o == 0:
            return self
        return self._op("+", o)

    def __radd__(self, o):
        if isinstance(o, (int, float)) and o == 0:
            return self
        return self._op("+", o, reverse=True)

    def __sub__(self, o):
        return self._op("-", o)

    def __rsub__(self, o):
        return self._op("-", o, reverse=True)

    def __mul__(self, o):
        if isinstance(o, (int, float, np.floating)) and o == 1:
            return self
        return self._op("*", o)

    def __rmul__(self, o):
        if isinstance(o, (int, float, np.floating)) and o == 1:
            return self
        return self._op("*", o, reverse=True)

    def __truediv__(self, o):
        return self._op("/", o)

    def __rtruediv__(self, o):
        return self._op("/", o, reverse=True)

    def __mod__(self, o):  # Python's float % and np.mod agree: the divisor's sign
        return self._op("%", o)

    def __rmod__(self, o):
        return self._op("%", o, reverse=True)

    def __pow__(self, o):
        return self._op("**", o)

    def __rpow__(self, o):
        return self._op("**", o, reverse=True)

    def __neg__(self):
        return self.tape.node("neg", self.i)

    def __pos__(self):
        return self

    def __abs__(self):
        return self.tape.node("abs", self.i)

    def __gt__(self, o):
        return self._op(">", o)

    def __ge__(self, o):
        return self._op(">=", o)

    def __lt__(self, o):
        return self._op("<", o)

    def __le__(self, o):
        return self._op("<=", o)

    def __eq__(self, o):
        return self._op("==", o)

    def __ne__(self, o):
        return self._op("!=", o)

    __hash__ = None

    def __bool__(self):
        raise TypeError("a traced value has no truth value: branch with bikebot_drake._math.where")

    def __float__(self):
        raise TypeError("a traced value has no float value")

    def sin(self):
        return self.tape.node("sin", self.i)

    def cos(self):
        return self.tape.node("cos", self.i)

    def tan(self):
        return self.tape.node("tan", self.i)

    def arctan(self):
        return self.tape.node("atan", self.i)

    def arcsin(self):
        return self.tape.node("asin", self.i)

    def arccos(self):
        return self.tape.node("acos", self.i)

    def sqrt(self):
        return self.tape.node("sqrt", self.i)

    def exp(self):
        return self.tape.node("exp", self.i)

    def log(self):
        return self.tape.node("log", self.i)

    def arctan2(self, x):
        return self._op("atan2", x)

    def rint(self):  # np.round on an object array calls it
        return self.tape.node("rint", self.i)

    # numpy's object loops call the methods above, alone (np.sin(t) on a 0-d
    # object array) and inside object arrays alike. Only np.maximum and
    # np.minimum need more: their object loop asks a comparison for its
    # truth value, so on a traced scalar they are recorded as selections.

    def __array_ufunc__(self, ufunc, method, *inputs, **kwargs):
        if method == "__call__" and ufunc.__name__ in _SELECTIONS and not kwargs and len(inputs) == 2:
            a, b = inputs
            if all(isinstance(v, Traced) or np.ndim(v) == 0 for v in inputs):
                return _SELECTIONS[ufunc.__name__](a, b)
        # everything else as before: the object loop on 0-d object arrays
        inputs = [np.asarray(v, dtype=object) if isinstance(v, Traced) else v for v in inputs]
        return getattr(ufunc, method)(*inputs, **kwargs)


def _maximum(a, b):
    """np.maximum's value on a traced scalar: a if a >= b, b if a < b, and
    NaN (a + b) when either is NaN, as numpy propagates it."""
    a, b = (v if isinstance(v, Traced) else float(v) for v in (a, b))
    return _math_where(a >= b, a, _math_where(a < b, b, a + b))


def _minimum(a, b):
    """np.minimum's value on a traced scalar (NaN propagated as numpy does)."""
    a, b = (v if isinstance(v, Traced) else float(v) for v in (a, b))
    return _math_where(a <= b, a, _math_where(a > b, b, a + b))


def _math_where(cond, a, b):
    if isinstance(cond, Traced):
        return cond.select(a, b)
    return a if cond else b


_SELECTIONS = {"maximum": _maximum, "minimum": _minimum}


def symbolic_record(tape: Tape, record, prefix: str):
    """(namespace, field names): a stand-in for a frozen dataclass of floats
    (BikebotParams, EicGains) whose fields are traced inputs, so parameters
    stay arguments of the compiled function instead of constants baked in."""
    names = [f.name for f in dataclasses.fields(record) if isinstance(getattr(record, f.name), float)]
    values = tape.inputs(prefix, len(names))
    return types.SimpleNamespace(**dict(zip(names, values, strict=True))), names


def record_values(record, names) -> np.ndarray:
    """The float fields ``names`` of a record, as the compiled function's argument."""
    return np.array([getattr(record, n) for n in names], dtype=float)


# ---------------------------------------------------------------------------
# Emission: a tape -> the source of one scalar function
# ---------------------------------------------------------------------------

_BINARY = {"+": "+", "-": "-", "*": "*", "/": "/", "%": "%", "**": "**", ">": ">", ">=": ">=", "<": "<"}
_BINARY["<="] = "<="
_BINARY.update({"==": "==", "!=": "!="})
_CALLS = {n: f"math.{n}" for n in ("sin", "cos", "tan", "atan", "asin", "acos", "sqrt", "exp", "log")}


def emit_source(name: str, tape: Tape, args, outputs, checked=(), into=False) -> str:
    """The source of ``def name(arg0, arg1, ...)`` returning the tuple of
    ``outputs`` (traced values or floats). ``args[k]`` is the prefix of the
    tape's inputs read from ``arg k``'s entries. With ``checked`` (indices
    into ``args``), the tuple starts with one more entry: 1.0 when every
    entry of those arguments is finite, else 0.0 (the input check, inside
    the compiled function). With ``into``, the function takes one more
    argument, a float array ``out``, writes the outputs into it and returns
    only the finite flag (1.0 without ``checked``): a caller that hands the
    values on as one vector (Drake's SetFromVector) then neither boxes a
    tuple nor converts it. Only the operations the outputs need are
    emitted."""
    position = {prefix: k for k, prefix in enumerate(args)}
    needed = set()
    stack = [o.i for o in outputs if isinstance(o, Traced)]
    while stack:
        i = stack.pop()
        if i in needed:
            continue
        needed.add(i)
        op, *operands = tape.nodes[i]
        if op not in ("input", "const"):
            stack.extend(operands)
    used_inputs: dict[str, int] = {}
    names: dict[int, str] = {}
    lines = []

    def term(a):
        return names[a]

    for i in sorted(needed):
        op, *operands = tape.nodes[i]
        if op == "const":
            value = float(operands[0])
            literal = operands[0] if math.isfinite(value) else f"float({operands[0]!r})"
            names[i] = f"({literal})" if literal.startswith("-") else literal
            continue
        if op == "input":
            prefix, j = operands
            names[i] = f"a{position[prefix]}_{j}"
            used_inputs[names[i]] = (position[prefix], j)
            continue
        if op in _BINARY:
            code = f"{term(operands[0])} {_BINARY[op]} {term(operands[1])}"
        elif op in _CALLS:
            code = f"{_CALLS[op]}({term(operands[0])})"
        elif op == "neg":
            code = f"-{term(operands[0])}"
        elif op == "abs":
            code = f"abs({term(operands[0])})"
        elif op == "rint":  # round half to even, as np.rint (numba: llvm.rint)
            code = f"float(round({term(operands[0])}))"
        elif op == "atan2":
            code = f"math.atan2({term(operands[0])}, {term(operands[1])})"
        elif op == "where":
            code = f"{term(operands[1])} if {term(operands[0])} else {term(operands[2])}"
        else:  # pragma: no cover - every op Traced records is above
            raise NotImplementedError(f"compile: no emitter for {op!r}")
        names[i] = f"t{i}"
        lines.append(f"    t{i} = {code}")
    header = [f"    a{k}_{j} = arg{k}[{j}]" for k in range(len(args)) for j in range(_count(tape, args[k]))]
    terms = [names[o.i] if isinstance(o, Traced) else repr(float(o)) for o in outputs]
    flag = "1.0"
    if checked:
        finite = " and ".join(
            f"math.isfinite(a{k}_{j})" for k in checked for j in range(_count(tape, args[k]))
        )
        flag = f"(1.0 if {finite} else 0.0)"
        terms.insert(0, flag)
    signature = ", ".join([*(f"arg{k}" for k in range(len(args))), *(["out"] if into else [])])
    if into:
        stores = [f"    out[{i}] = {term}" for i, term in enumerate(terms[1:] if checked else terms)]
        return "\n".join([f"def {name}({signature}):", *header, *lines, *stores, f"    return {flag}", ""])
    ret = ", ".join(terms) + ("," if len(terms) == 1 else "")
    return "\n".join([f"def {name}({signature}):", *header, *lines, f"    return ({ret})", ""])


def _count(tape: Tape, prefix: str) -> int:
    return sum(1 for node in tape.nodes if node[0] == "input" and node[1] == prefix)


class CompiledFunction:
    """One generated scalar function: ``f(*arrays) -> tuple of floats``, or
    with ``into`` ``f(*arrays, out) -> finite flag``, the outputs written
    into the float array ``out``.

    Attributes: name, source (the generated Python), backend ("numba" or
    "python"), n_out (the number of outputs), into, call (what calling the
    object calls: numba's dispatcher, or the generated Python with its
    domain errors as :class:`CompiledDomainError`; a caller that runs it
    hundreds of times a simulated second keeps ``call`` and saves the
    wrapper's Python frame).
    """

    def __init__(self, name: str, source: str, n_out: int, use_numba: bool, into: bool = False):
        self.name, self.source, self.n_out, self.into = name, source, n_out, into
        scope = {"math": math}
        exec(compile(source, f"<bikebot_drake._compile {name}>", "exec"), scope)
        self.python = scope[name]
        self.backend = "python"
        self.call = self._python_call
        if use_numba:
            self.numba = _numba_function(name, source)
            self.backend = "numba"
            self.call = self.numba

    def _python_call(self, *arrays):
        args = [a.tolist() if isinstance(a, np.ndarray) else a for a in arrays]
        if self.into:
            args[-1] = arrays[-1]  # written in place
        try:
            return self.python(*args)
        except (ZeroDivisionError, ValueError, OverflowError) as exc:  # x % 0.0 too
            raise CompiledDomainError(f"{self.name}: {exc}") from exc

    def __call__(self, *arrays):
        return self.call(*arrays)


def cache_dir() -> Path:
    """Where numba's compiled machine code is kept between processes:
    BIKEBOT_CACHE_DIR, else ~/.cache/bikebot_drake."""
    return Path(os.environ.get("BIKEBOT_CACHE_DIR") or Path.home() / ".cache" / "bikebot_drake")


#: Per cache file: the in-process lock and how deeply this process holds
#: the file's cross-process lock (a function's compilation compiles the
#: functions of its module it calls, in the same thread).
_HELD: dict[Path, list] = {}
_HELD_GUARD = threading.Lock()


@contextlib.contextmanager
def _cache_lock(path: Path):
    """Hold ``path``'s lock file (``path`` + ".lock", ``fcntl.flock``) while
    a process writes the cached source or compiles and saves its machine
    code: a second process (the other pytest-xdist worker, a Dask worker)
    that wants the same kernel waits, then loads it from numba's cache
    instead of compiling it again at the same time (docs/performance.md,
    `make test`). Reentrant within a process; no lock where fcntl is
    missing or the lock file cannot be opened."""
    with _HELD_GUARD:
        held = _HELD.setdefault(path, [threading.RLock(), 0, None])
    with held[0]:
        if held[1] == 0:
            try:
                import fcntl

                f = open(path.with_name(path.name + ".lock"), "a")  # closed below
            except (ImportError, OSError):
                f = None
            else:
                try:
                    fcntl.flock(f, fcntl.LOCK_EX)
                except OSError:
                    f.close()
                    f = None
            held[2] = f
        held[1] += 1
        try:
            yield
        finally:
            held[1] -= 1
            if held[1] == 0 and held[2] is not None:
                held[2].close()  # releases the flock
                held[2] = None


def _write_once(path: Path, text: str) -> None:
    """``text`` to ``path`` unless it is there (under :func:`_cache_lock`):
    numba's index keys the machine code by the source file's time stamp, so
    the file is never rewritten under a process that has compiled it."""
    if not path.exists():
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(text)
        os.replace(tmp, path)


def _locked_compile(dispatcher, path: Path):
    """``dispatcher`` whose ``compile`` (numba calls it for each new
    signature: a cache load or a compilation and save) runs under
    :func:`_cache_lock` of ``path``; calls of signatures already compiled
    never reach it."""
    compile_ = dispatcher.compile

    def compile(sig):
        with _cache_lock(path):
            return compile_(sig)

    dispatcher.compile = compile
    return dispatcher


def _numba_function(name: str, source: str):
    """``name`` from ``source``, compiled by numba with its on-disk cache: the
    source goes to a file named by its hash (numba caches by file), so a
    second process loads the machine code instead of compiling again, and
    one that wants it while another compiles it waits for it
    (:func:`_cache_lock`)."""
    import numba

    digest = hashlib.sha256(source.encode()).hexdigest()[:16]
    path = cache_dir() / f"{name}_{digest}.py"
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with _cache_lock(path):
            _write_once(path, "import math\n\n\n" + source)
        spec = importlib.util.spec_from_file_location(f"_bikebot_compiled_{name}_{digest}", path)
        module = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = module  # numba's cache finds the function's module by name
        spec.loader.exec_module(module)
        return _locked_compile(numba.njit(error_model="numpy", cache=True)(getattr(module, name)), path)
    except OSError:  # no writable cache: compile in memory
        scope = {"math": math}
        exec(compile(source, f"<bikebot_drake._compile {name}>", "exec"), scope)
        return numba.njit(error_model="numpy")(scope[name])


def compile_traced(name: str, tape: Tape, args, outputs, checked=(), into=False) -> CompiledFunction:
    """Compile traced ``outputs`` as a function of the inputs ``args``
    (prefixes, one array argument each) with the active backend; ``checked``
    and ``into`` as for :func:`emit_source`.

    Raises:
        RuntimeError: BIKEBOT_COMPILE=off (callers check :func:`enabled`).
    """
    which = backend()
    if which == "off":
        raise RuntimeError("compile_traced: BIKEBOT_COMPILE=off")
    outputs = list(outputs)
    source = emit_source(name, tape, args, outputs, checked, into)
    n_out = len(outputs) + bool(checked and not into)
    return CompiledFunction(name, source, n_out, which == "numba", into)


# ---------------------------------------------------------------------------
# Loops over ``ops`` and whole modules (the compiled batch, issue 12)
# ---------------------------------------------------------------------------

#: The numba-compilable form of :data:`bikebot_drake._math.FLOAT_OPS`: the
#: same four operations on floats (tests/test_compile_batch.py checks that
#: they agree), named as :func:`ops_loop_source` rewrites ``ops.NAME``.
FLOAT_OPS_SOURCE = """
def _ops_abs(x):
    return abs(x)


def _ops_all(x):
    return bool(x)


def _ops_clip(x, lo, hi):
    return lo if x < lo else (hi if x > hi else x)


def _ops_where(cond, a, b):
    return a if cond else b
"""


def ops_loop_source(fn, name: str, record_names, bind=None) -> str:
    """The source of ``fn`` (an iterative solver written over an ``ops``
    parameter and a parameter record ``p``, as
    :func:`~bikebot_drake.controllers.eic_laws._newton` is) rewritten for
    numba under the name ``name``: the ``ops`` parameter dropped and
    ``ops.NAME`` calling ``_ops_NAME`` of :data:`FLOAT_OPS_SOURCE`,
    ``p.NAME`` read as ``p[i]`` of the float array of ``record_names``
    (the parameter argument every compiled function takes), and the float
    module constants it reads defined before it. ``bind`` maps parameters
    that are functions (``residual``) to the names of module functions: the
    parameter is dropped and the calls go to that function (numba caches a
    function that calls another by name, not one handed a function). The
    loop itself is the function's own text: nothing is restated."""
    import ast
    import inspect
    import textwrap

    tree = ast.parse(textwrap.dedent(inspect.getsource(fn)))
    (func,) = tree.body
    func.name = name
    func.decorator_list = []
    func.returns = None
    bind = dict(bind or {})
    func.args.args = [a for a in func.args.args if a.arg != "ops" and a.arg not in bind]
    for a in func.args.args:
        a.annotation = None
    index = {n: i for i, n in enumerate(record_names)}

    class Rewrite(ast.NodeTransformer):
        def visit_Name(self, node):
            if node.id in bind:
                return ast.copy_location(ast.Name(bind[node.id], node.ctx), node)
            return node

        def visit_Attribute(self, node):
            self.generic_visit(node)
            if isinstance(node.value, ast.Name) and node.value.id == "ops":
                return ast.copy_location(ast.Name(f"_ops_{node.attr}", ast.Load()), node)
            if isinstance(node.value, ast.Name) and node.value.id == "p":
                sub = ast.Subscript(node.value, ast.Constant(index[node.attr]), ast.Load())
                return ast.copy_location(sub, node)
            return node

    func = ast.fix_missing_locations(Rewrite().visit(func))
    if func.body and isinstance(func.body[0], ast.Expr) and isinstance(func.body[0].value, ast.Constant):
        func.body = func.body[1:]  # the docstring
    constants = [
        f"{n} = {fn.__globals__[n]!r}"
        for n in fn.__code__.co_names
        if isinstance(fn.__globals__.get(n), float)
    ]
    return "\n".join([*constants, "", "", ast.unparse(func), ""])


def compile_module(name: str, source: str, functions, nrt: bool = True):
    """A module from ``source`` (generated text: the emitted functions and
    what calls them) with the functions named in ``functions`` compiled by
    numba, its machine code cached on disk like the single functions': the
    file is named by the hash of its source, so a changed equation is a new
    file and never a stale cache. The functions are compiled before any of
    them runs, so each one's calls to the others are calls between
    compiled functions. Returns the module; numba only (callers check
    :func:`backend`).

    ``nrt=False`` compiles without numba's runtime: no function may then
    allocate an array (the caller hands scratch arrays in), and no call
    between them increments and decrements the reference counts of the
    arrays it passes (atomic operations; in the region-of-attraction
    kernel they were a fifth of its time, docs/performance.md).
    """
    import numba

    keyed = source if nrt else source + "\n# compiled without numba's runtime\n"
    digest = hashlib.sha256(keyed.encode()).hexdigest()[:16]
    modname = f"_bikebot_compiled_{name}_{digest}"
    if modname in sys.modules:
        return sys.modules[modname]
    path = cache_dir() / f"{name}_{digest}.py"
    module = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with _cache_lock(path):
            _write_once(path, source)
        spec = importlib.util.spec_from_file_location(modname, path)
        module = importlib.util.module_from_spec(spec)
        sys.modules[modname] = module
        spec.loader.exec_module(module)
        cache = True
    except OSError:  # no writable cache: compile in memory
        module = types.ModuleType(modname)
        exec(compile(source, f"<bikebot_drake._compile {name}>", "exec"), module.__dict__)
        sys.modules[modname] = module
        cache = False
    for f in functions:
        fn = numba.njit(error_model="numpy", cache=cache, _nrt=nrt)(getattr(module, f))
        setattr(module, f, _locked_compile(fn, path) if cache else fn)
    return module

"""The import server that tests/test_layers.py tried and dropped (run as
``python -c <this file's text>``, not imported; `python
benchmarks/bench_suite.py imports --fork` times it against fresh
interpreters): it imports the third-party libraries the package builds on
and no module of the package, then, for each module name it reads on stdin,
forks one child that imports that module alone into a ``sys.modules``
without the package and reports what the import loaded (its first reply
lists any ``bikebot_drake`` or matplotlib module it has loaded itself).

It does not pay: the children cost more CPU than fresh interpreters, not
less. The third-party imports it saves are a small part of a module's
import (pydrake's own start is cheap; the package's modules instantiate
Drake templates at import), and with about 1900 modules in ``sys.modules``
every pydrake template lookup (``inspect.stack()``, which scans
``sys.modules`` for each frame) is several times slower
(docs/testing.md, "Cutting the suite's CPU", second session).

Protocol: one line in (a module name), one JSON line out:
``{"returncode": int, "stdout": str, "stderr": str}``.
"""

import json
import os
import sys
import tempfile

# The package's third-party imports (what its modules import at their top),
# never matplotlib: the test checks that modules below viz do not load it.
PRELOAD = (
    "numpy",
    "scipy.linalg",
    "scipy.integrate",
    "scipy.optimize",
    "scipy.special",
    "yaml",
    "numba",
    "dask",
    "distributed",
    "tqdm",
    "sympy",
    "pydrake.autodiffutils",
    "pydrake.common.containers",
    "pydrake.common.value",
    "pydrake.common.yaml",
    "pydrake.forwarddiff",
    "pydrake.geometry",
    "pydrake.math",
    "pydrake.solvers",
    "pydrake.symbolic",
    "pydrake.systems.analysis",
    "pydrake.systems.framework",
    "pydrake.systems.primitives",
    "pydrake.systems.scalar_conversion",
)
REPORT = (
    "import sys\n"
    "print(sorted({'matplotlib' if m.startswith('matplotlib') else m for m in sys.modules "
    "if m.split('.')[0] == 'matplotlib' or m.startswith('bikebot_drake.viz')}))"
)


def _forbidden() -> list[str]:
    return sorted(m for m in sys.modules if m.split(".")[0] in ("matplotlib", "bikebot_drake"))


def _child(module: str, out_fd: int, err_fd: int) -> None:
    """In the forked child: its stdout/stderr go to two files, then the
    import, as ``python -c "import sys, MODULE; <REPORT>"`` would run it."""
    sys.stdout.flush()
    sys.stderr.flush()
    os.dup2(out_fd, 1)
    os.dup2(err_fd, 2)
    sys.stdin = open(os.devnull)  # noqa: SIM115 (the child ends with the interpreter)
    code = compile(f"import sys, {module}\n{REPORT}", "<string>", "exec")
    exec(code, {"__name__": "__main__"})  # an exception ends the child with status 1 and its traceback
    sys.exit(0)


def main() -> None:
    for name in PRELOAD:
        __import__(name)
    print(json.dumps({"ready": _forbidden()}), flush=True)
    for line in sys.stdin:
        module = line.strip()
        if not module:
            continue
        with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
            pid = os.fork()
            if pid == 0:
                _child(module, out.fileno(), err.fileno())
            _, status = os.waitpid(pid, 0)
            out.seek(0)
            err.seek(0)
            reply = {
                "returncode": os.waitstatus_to_exitcode(status),
                "stdout": out.read().decode(errors="replace"),
                "stderr": err.read().decode(errors="replace"),
            }
        print(json.dumps(reply), flush=True)


main()

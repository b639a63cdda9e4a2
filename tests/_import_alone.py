"""An import server for tests/test_layers.py (run as ``python -c <this
file's text>``, not imported): it imports the third-party libraries the
package builds on and no module of the package, then, for each module name
it reads on stdin, forks one child that imports that module alone into the
fresh ``sys.modules`` of the package and reports what the import loaded.

Each child starts from an interpreter in which no ``bikebot_drake`` module
and no matplotlib module is loaded (the server checks that before it
serves), so an import cycle inside the package fails in it as in a fresh
interpreter, and a module that loads matplotlib or the viz layer shows it.
What it saves is the 85 imports of pydrake, numpy, scipy, numba and dask
(docs/testing.md, "Cutting the suite's CPU"). The child then ends as an
interpreter does (``sys.exit``: atexit handlers, non-daemon threads joined,
stdio flushed), and its exit status and output are what the test sees.

Protocol: one line in (a module name), one JSON line out:
``{"returncode": int, "stdout": str, "stderr": str}``; the first line out is
``{"ready": [modules that must not be loaded but are]}``.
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

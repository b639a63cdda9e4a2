"""The package's layers (docs/architecture.md): every module imports on its
own in a fresh interpreter, no module below viz loads matplotlib or viz when
imported, and viz leaves the choice of matplotlib's backend to the user."""

import atexit
import functools
import json
import os
import pkgutil
import select
import signal
import subprocess
import sys
from pathlib import Path

import pytest

import bikebot_drake

ROOT = Path(__file__).resolve().parents[1]
MODULES = ["bikebot_drake"] + sorted(
    m.name
    for m in pkgutil.walk_packages(bikebot_drake.__path__, "bikebot_drake.")
    if not m.name.endswith(".__main__")  # runs the command when imported
)
#: The layers on top: they may import viz (and so matplotlib).
TOP = ("bikebot_drake.viz", "bikebot_drake.cli")
BELOW_VIZ = [m for m in MODULES if not any(m == t or m.startswith(t + ".") for t in TOP)]
VIZ = [m for m in MODULES if m.startswith("bikebot_drake.viz.")]


def _run(code: str, backend: str | None = None) -> str:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    if backend is not None:
        env["MPLBACKEND"] = backend
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=ROOT, timeout=300
    )
    assert out.returncode == 0, out.stderr
    return out.stdout.strip()


def test_the_layers_are_all_found():
    for layer in ("plant", "controllers", "analysis", "scenarios"):
        assert any(m.startswith(f"bikebot_drake.{layer}.") for m in BELOW_VIZ), layer
    assert {"bikebot_drake.viz.common", "bikebot_drake.viz.diagrams", "bikebot_drake.viz.animation"} <= set(
        VIZ
    )
    for gone in ("bikebot_drake.plotting", "bikebot_drake.diagrams", "bikebot_drake.animation"):
        assert gone not in MODULES


class _ImportServer:
    """One server per test process (tests/_import_alone.py): it has imported
    pydrake, numpy, scipy, numba and dask but no module of the package and
    not matplotlib, and forks one child per module, which imports that
    module alone as a fresh interpreter would."""

    def __init__(self):
        env = dict(os.environ, PYTHONPATH=str(ROOT))
        code = (Path(__file__).parent / "_import_alone.py").read_text()
        self.proc = subprocess.Popen(
            [sys.executable, "-c", code],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            env=env,
            cwd=ROOT,
            text=True,
            start_new_session=True,  # a process group: a hung child is killed with the server
        )
        atexit.register(self.close)
        ready = json.loads(self.proc.stdout.readline())
        assert ready == {"ready": []}, f"the import server has loaded {ready}"

    def close(self):
        if self.proc.poll() is None:
            self.proc.stdin.close()
            self.proc.wait(timeout=60)

    def run(self, module: str, timeout: float = 300.0) -> dict:
        """The child's exit status and output; an import that does not end
        within ``timeout`` s fails the test (as the fresh interpreter's did)."""
        self.proc.stdin.write(module + "\n")
        self.proc.stdin.flush()
        if not select.select([self.proc.stdout], [], [], timeout)[0]:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait()
            _server.cache_clear()
            pytest.fail(f"import {module} did not end within {timeout:.0f} s")
        return json.loads(self.proc.stdout.readline())


@functools.cache
def _server() -> _ImportServer:
    return _ImportServer()


@functools.cache
def _import_alone(module: str) -> str:
    """``import {module}`` alone, in a child of the import server (failing
    on a non-zero exit); prints the matplotlib and viz modules that import
    loaded. One child per module serves both tests below: printing
    sys.modules after the import changes nothing in the import itself."""
    out = _server().run(module)
    assert out["returncode"] == 0, out["stderr"]
    return out["stdout"].strip()


def _per_module(modules):
    """Parameters that keep a module's two tests on one pytest-xdist worker
    (`make test`: -n 2 --dist loadgroup), where they share
    _import_alone."""
    return [pytest.param(m, marks=pytest.mark.xdist_group(f"import {m}")) for m in modules]


@pytest.mark.parametrize("module", _per_module(MODULES))
def test_every_module_imports_alone_in_a_fresh_interpreter(module):
    """A cycle between modules shows as an ImportError when the cycle is
    entered from the wrong end; each module alone enters it from its own."""
    _import_alone(module)


@pytest.mark.parametrize("module", _per_module(BELOW_VIZ))
def test_modules_below_viz_load_neither_matplotlib_nor_viz(module):
    loaded = _import_alone(module)
    assert loaded == "[]", f"importing {module} loads {loaded}"


def test_viz_does_not_choose_the_backend():
    """The user's backend stays: "ps" is one no figure module would pick."""
    imports = "; ".join(f"import {m}" for m in VIZ)
    backend = _run(f"{imports}; import matplotlib; print(matplotlib.get_backend())", backend="ps")
    assert backend.lower() == "ps"

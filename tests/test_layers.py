"""The package's layers (docs/architecture.md): every module imports on its
own in a fresh interpreter, no module below viz loads matplotlib or viz when
imported, and viz leaves the choice of matplotlib's backend to the user."""

import functools
import os
import pkgutil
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


@functools.cache
def _import_alone(module: str) -> tuple[str, str]:
    """``import {module}`` in a fresh interpreter (failing on a non-zero
    exit); returns the matplotlib and viz modules that import loaded, and
    the scipy subpackages it loaded. One interpreter per module serves the
    three tests below: printing sys.modules after the import changes nothing
    in the import itself."""
    out = _run(
        f"import sys, {module}\n"
        "print(sorted({'matplotlib' if m.startswith('matplotlib') else m for m in sys.modules "
        "if m.split('.')[0] == 'matplotlib' or m.startswith('bikebot_drake.viz')}))\n"
        "print(sorted({'.'.join(m.split('.')[:2]) for m in sys.modules "
        "if m.startswith('scipy.') and not m.split('.')[1].startswith('_')}))"
    )
    viz, scipy = out.splitlines()
    return viz, scipy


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
    loaded, _ = _import_alone(module)
    assert loaded == "[]", f"importing {module} loads {loaded}"


@pytest.mark.parametrize("module", _per_module(MODULES))
def test_no_module_loads_scipy_when_imported(module):
    """scipy.optimize and scipy.linalg are imported inside the functions that
    call them (brentq, expm, solve_continuous_lyapunov): at module level they
    were 0.3-0.4 s of CPU in every fresh interpreter that imported the
    controllers, i.e. every command, Dask worker and notebook kernel
    (docs/performance.md, `make test`)."""
    _, loaded = _import_alone(module)
    assert loaded == "[]", f"importing {module} loads {loaded}"


def test_viz_does_not_choose_the_backend():
    """The user's backend stays: "ps" is one no figure module would pick."""
    imports = "; ".join(f"import {m}" for m in VIZ)
    backend = _run(f"{imports}; import matplotlib; print(matplotlib.get_backend())", backend="ps")
    assert backend.lower() == "ps"

"""The notebooks run (shortened) and stay what they claim to be: committed
without outputs, importing only the package (and numpy, matplotlib and
IPython's display), with no functions of their own."""

import ast
import os
from pathlib import Path

import pytest

# All on one pytest-xdist worker (`make test`: --dist loadgroup), so that only
# that worker imports nbformat (1.2 s CPU; imported inside the tests, not here):
# docs/testing.md, "Cutting the suite's CPU".
pytestmark = pytest.mark.xdist_group("notebooks")

NOTEBOOKS = sorted((Path(__file__).parent.parent / "notebooks").glob("*.ipynb"))
ALLOWED_IMPORTS = {"bikebot_drake", "numpy", "matplotlib", "IPython", "math", "warnings"}


def test_the_six_notebooks_exist():
    assert [p.name for p in NOTEBOOKS] == [
        "01_model.ipynb",
        "02_tracking.ipynb",
        "03_c_vs_cbar.ipynb",
        "04_gyro.ipynb",
        "05_analysis.ipynb",
        "06_whipple.ipynb",
    ]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_is_committed_clean_and_imports_only_the_package(path):
    import nbformat

    nb = nbformat.read(path, as_version=4)
    for cell in nb.cells:
        if cell.cell_type != "code":
            continue
        assert cell.outputs == [] and cell.execution_count is None, f"{path.name}: outputs not cleared"
        tree = ast.parse(cell.source)
        for node in ast.walk(tree):
            if isinstance(node, ast.Import | ast.ImportFrom):
                modules = [a.name for a in node.names] if isinstance(node, ast.Import) else [node.module]
                for m in modules:
                    assert m.split(".")[0] in ALLOWED_IMPORTS, f"{path.name} imports {m}"
            assert not isinstance(node, ast.FunctionDef | ast.ClassDef), (
                f"{path.name} defines {node.name}: logic belongs in the package"
            )


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_runs(path, tmp_path, monkeypatch):
    import nbformat
    from nbclient import NotebookClient

    monkeypatch.setenv("BIKEBOT_NOTEBOOK_QUICK", "1")
    monkeypatch.setenv("BIKEBOT_NOTEBOOK_OUT", str(tmp_path))
    monkeypatch.setenv("MPLBACKEND", "Agg")
    monkeypatch.setenv(
        "PYTHONPATH", os.pathsep.join([str(path.parent.parent), os.environ.get("PYTHONPATH", "")])
    )
    nb = nbformat.read(path, as_version=4)
    NotebookClient(
        nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}
    ).execute()
    figures = list(tmp_path.rglob("*.png"))
    assert figures, f"{path.name} saved no figure"
    for png in figures:  # every figure also as vector graphics
        assert png.with_suffix(".pdf").exists() and png.with_suffix(".svg").exists()


def test_figures_go_to_the_project_out_folder_whatever_the_working_directory(tmp_path, monkeypatch):
    from bikebot_drake import notebook

    root = Path(__file__).resolve().parent.parent
    monkeypatch.delenv(notebook.OUT_ENV, raising=False)
    monkeypatch.chdir(tmp_path)  # as `jupyter execute notebooks/x.ipynb` or JupyterLab in notebooks/
    probe = notebook.figure_dir("test_probe")
    try:
        assert probe == root / "out" / "notebooks" / "test_probe" and probe.is_dir()
        assert not (tmp_path / "out").exists()
    finally:
        probe.rmdir()
    monkeypatch.setenv(notebook.OUT_ENV, "figs")  # an explicit folder, relative to the working directory
    assert notebook.figure_dir("n").resolve() == (tmp_path / "figs" / "n").resolve()


def test_installed_outside_a_checkout_the_figures_go_under_the_working_directory(tmp_path, monkeypatch):
    from bikebot_drake import notebook

    site = tmp_path / "site-packages" / "bikebot_drake"
    site.mkdir(parents=True)
    monkeypatch.setattr(notebook, "__file__", str(site / "notebook.py"))
    monkeypatch.chdir(tmp_path)
    assert notebook.project_root() == tmp_path

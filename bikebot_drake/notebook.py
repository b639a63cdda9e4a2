"""Small helpers the notebooks share (and nothing the package needs).

The notebooks in notebooks/ import only from the package. Under test they run
shortened: the test sets ``BIKEBOT_NOTEBOOK_QUICK=1``, and each notebook asks
:func:`quick` how long to run. Figures go to ``out/notebooks/`` of the
project (the checkout holding this package; the working directory when the
package is installed elsewhere), or to ``BIKEBOT_NOTEBOOK_OUT``, as PNG, PDF
and SVG through :func:`bikebot_drake.viz.common.save_figure`. So
``jupyter execute notebooks/01_model.ipynb``, JupyterLab (which runs a
notebook in its own folder) and ``make notebooks`` all write to the same
place.
"""

from __future__ import annotations

import os
from pathlib import Path

QUICK_ENV = "BIKEBOT_NOTEBOOK_QUICK"
OUT_ENV = "BIKEBOT_NOTEBOOK_OUT"


def quick() -> bool:
    """True when the notebooks should run shortened (under test)."""
    return os.environ.get(QUICK_ENV, "").strip() not in ("", "0", "false", "no")


def pick(full, shortened):
    """``shortened`` under test, ``full`` otherwise."""
    return shortened if quick() else full


def project_root() -> Path:
    """The checkout this package was imported from (the folder whose
    pyproject.toml names bikebot-drake), or the working directory when the
    package is installed outside a checkout."""
    here = Path(__file__).resolve().parent.parent
    pyproject = here / "pyproject.toml"
    if pyproject.is_file() and 'name = "bikebot-drake"' in pyproject.read_text():
        return here
    return Path.cwd()


def figure_dir(name: str) -> Path:
    """Folder for a notebook's figures, created: ``$BIKEBOT_NOTEBOOK_OUT/<name>``
    when set (a relative one from the working directory), else
    ``<project root>/out/notebooks/<name>`` whatever the working directory."""
    base = os.environ.get(OUT_ENV, "").strip()
    out = (Path(base) if base else project_root() / "out" / "notebooks") / name
    out.mkdir(parents=True, exist_ok=True)
    return out


def params_table_markdown(params=None) -> str:
    """The parameters as a Markdown table (name, value, unit, meaning)."""
    from bikebot_drake.params import BikebotParams, describe

    p = BikebotParams() if params is None else params
    rows = ["| name | value | unit | meaning |", "|---|---|---|---|"]
    for name, unit, doc, _ in describe():
        rows.append(f"| `{name}` | {getattr(p, name):.6g} | {unit} | {doc} |")
    return "\n".join(rows)

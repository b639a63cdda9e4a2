"""Small helpers the notebooks share (and nothing the package needs).

The notebooks in notebooks/ import only from the package. Under test they run
shortened: the test sets ``BIKEBOT_NOTEBOOK_QUICK=1``, and each notebook asks
:func:`quick` how long to run. Figures go to ``out/notebooks/`` (or
``BIKEBOT_NOTEBOOK_OUT``) as PNG, PDF and SVG through
:func:`bikebot_drake.viz.common.save_figure`.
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


def figure_dir(name: str) -> Path:
    """Folder for a notebook's figures: <out>/<name>/, created."""
    out = Path(os.environ.get(OUT_ENV, "out/notebooks")) / name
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

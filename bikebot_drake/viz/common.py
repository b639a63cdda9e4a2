"""What the figure modules share: saving a figure, and the finishing touches
and panels more than one figure draws the same way.

The package never chooses matplotlib's backend: pyplot picks its default (a
non-interactive one when there is no display), and the tests and notebooks
under test set ``MPLBACKEND=Agg``.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

#: The formats :func:`save_figure` writes, in order.
FIGURE_FORMATS = ("png", "pdf", "svg")


def save_figure(fig, path_stem) -> list[Path]:
    """Save ``fig`` as PNG, PDF and SVG (150 dpi, tight box) next to
    ``path_stem`` (its suffix is replaced), creating the folder, and close
    it. Returns the paths in :data:`FIGURE_FORMATS` order."""
    stem = Path(path_stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    paths = []
    for ext in FIGURE_FORMATS:
        path = stem.with_suffix(f".{ext}")
        fig.savefig(path, dpi=150, bbox_inches="tight")
        paths.append(path)
    plt.close(fig)
    return paths


def arc_length(x, y) -> np.ndarray:
    """Distance travelled along the path (x, y) (m), from 0 at the first sample."""
    return np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(x), np.diff(y)))])


def path_axes(ax) -> None:
    """Label ``ax`` as the XY plane of frame N seen from above: Z is down, so
    Y (to the right of X) is drawn downwards."""
    ax.set_xlabel("X (m)")
    ax.set_ylabel("Y (m), positive to the right")
    ax.invert_yaxis()


def twin_legend(ax, ax2, **kwargs) -> None:
    """One legend on ``ax`` for the curves of ``ax`` and its twin ``ax2``."""
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, **kwargs)


def finish_grid(fig, axs, title: str):
    """Grid every panel of ``axs``, put ``title`` above them and lay the
    figure out; returns ``fig``."""
    for a in np.ravel(axs):
        a.grid(alpha=0.3)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig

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
from matplotlib.transforms import offset_copy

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
    Y (to the right of X) is drawn downwards; one metre is as long on both
    axes (a circle stays round)."""
    ax.set_xlabel("X (m)")
    ax.set_ylabel("Y (m), positive to the right")
    if not ax.yaxis_inverted():
        ax.invert_yaxis()
    ax.set_aspect("equal", adjustable="datalim")


#: Points between the bottom of an axes and the top of its legend: below the
#: tick labels and the x label, so that a legend never covers the data.
LEGEND_GAP_PT = 34


def legend_below(ax, *twins, ncol: int | None = None, fontsize: float = 8, gap_pt: float = LEGEND_GAP_PT):
    """One legend for the curves of ``ax`` (and its twin axes ``twins``),
    outside the axes, centred under its x label; none when nothing is
    labelled. ``gap_pt``: the space left for the tick labels and the x label
    (points; 12 for an axes whose x axis is unlabelled)."""
    handles, labels = [], []
    for a in (ax, *twins):
        h, lab = a.get_legend_handles_labels()
        handles += h
        labels += lab
    if not handles:
        return None
    anchor = offset_copy(ax.transAxes, fig=ax.figure, y=-gap_pt, units="points")
    return ax.legend(
        handles,
        labels,
        loc="upper center",
        bbox_to_anchor=(0.5, 0.0),
        bbox_transform=anchor,
        ncol=ncol or min(len(handles), 2),
        fontsize=fontsize,
        frameon=False,
    )


def break_where(mask, *series):
    """``series`` with NaN where ``mask`` is false, so that a line drawn
    through them stops there instead of joining the two sides with a straight
    segment (matplotlib breaks a line at NaN)."""
    mask = np.asarray(mask, dtype=bool)
    return tuple(np.where(mask, np.asarray(s, dtype=float), np.nan) for s in series)


def finish_grid(fig, axs, title: str):
    """Grid every panel of ``axs``, put ``title`` above them and lay the
    figure out; returns ``fig``."""
    for a in np.ravel(axs):
        a.grid(alpha=0.3)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig

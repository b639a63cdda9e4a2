"""Every kind of figure the commands draw, looked at as a reviewer would:
each panel holds finite data, a path is drawn with one metre as long on both
axes, and no legend covers a plotted point (issue 15). The figures come
from the commands themselves, run in-process with tiny settings; the saving
is replaced by drawing, so that the check sees the laid-out figure."""

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.collections import Collection
from matplotlib.image import AxesImage
from matplotlib.patches import Patch

from bikebot_drake.cli import main

# command -> argv (tiny settings; the sweeps in-process, no Dask cluster)
COMMANDS = {
    "open-loop": ["open-loop", "--duration", "0.5"],
    "simulate line": ["simulate", "--scenario", "line", "--duration", "1.5", "--transient", "0.5"],
    "simulate stationary": ["simulate", "--scenario", "stationary", "--duration", "2", "--transient", "0",
                            "--set", "omega_s=314.16"],
    "simulate circle Cbar": ["simulate", "--scenario", "circle", "--controller", "Cbar", "--duration", "1.5",
                             "--transient", "0.5"],
    "simulate rider": ["simulate", "--model", "rider", "--duration", "1", "--transient", "0"],
    "gains": ["gains", "--n", "3"],
    "eigs": ["eigs", "--speeds", "1:2:1", "--quiet", "--scheduler", "in-process"],
    "roa": ["roa", "--speeds", "2.0", "--grid", "3", "--horizon", "0.5", "--check", "0",
            "--scheduler", "in-process"],
    "compare": ["compare", "--scenario", "line", "--scenario", "circle-R6", "--seeds", "2",
                "--duration", "1.5", "--set", "transient=0.5", "--scheduler", "in-process"],
    "roa whipple": ["roa", "--model", "whipple", "--speeds", "1.0", "--grid", "3", "--horizon", "0.3",
                    "--scheduler", "in-process"],
    "campaign": ["campaign", "--fault", "delay", "--values", "0,0.02", "--runs", "1", "--duration", "1.5",
                 "--set", "transient=0.5",
                 "--scenario", "line", "--scheduler", "in-process"],
}  # fmt: skip


@pytest.fixture(scope="module")
def figures(tmp_path_factory):
    """command -> {figure stem: the drawn figure}, of every command above."""
    from bikebot_drake.viz import common, roa

    drawn = {}

    def draw(fig, stem):
        fig.canvas.draw()
        drawn.setdefault(current, {})[Path(stem).name] = fig
        return [Path(stem).with_suffix(f".{ext}") for ext in common.FIGURE_FORMATS]

    mp = pytest.MonkeyPatch()
    mp.setattr(common, "save_figure", draw)
    mp.setattr(roa, "save_figure", draw)
    out = tmp_path_factory.mktemp("figures")
    try:
        for current, argv in COMMANDS.items():  # noqa: B007 (read by draw)
            code = main([*argv, "--out", str(out / current.replace(" ", "_"))])
            assert code == 0, current
        yield drawn
    finally:
        mp.undo()
        plt.close("all")


def _data_points(ax) -> np.ndarray:
    """The display coordinates of the data drawn in ``ax``: lines and
    collections in data coordinates (not reference lines such as axhline,
    which span the axes), image corners; finite points only."""
    pts = []
    for line in ax.get_lines():
        if line.get_transform() == ax.transData and line.get_visible():
            xy = np.column_stack([np.asarray(line.get_xdata(), float), np.asarray(line.get_ydata(), float)])
            pts.append(ax.transData.transform(xy[np.all(np.isfinite(xy), axis=1)]))
    for c in ax.collections:
        offsets = np.asarray(c.get_offsets(), float)
        if offsets.size and c.get_offset_transform() == ax.transData:
            pts.append(ax.transData.transform(offsets[np.all(np.isfinite(offsets), axis=1)]))
        for path in c.get_paths():
            v = np.asarray(path.vertices, float)
            if v.size and c.get_transform() == ax.transData:
                pts.append(ax.transData.transform(v[np.all(np.isfinite(v), axis=1)]))
    return np.concatenate(pts) if pts else np.empty((0, 2))


def _holds_data(ax) -> bool:
    for line in ax.get_lines():
        if line.get_transform() == ax.transData:
            xy = np.column_stack([np.asarray(line.get_xdata(), float), np.asarray(line.get_ydata(), float)])
            if np.all(np.isfinite(xy), axis=1).any():
                return True
    for artist in ax.collections + ax.images + ax.patches:
        if isinstance(artist, AxesImage) and np.isfinite(np.asarray(artist.get_array(), float)).any():
            return True
        if isinstance(artist, Collection) and (
            np.isfinite(np.asarray(artist.get_offsets(), float)).all(axis=-1).any()
            or any(np.isfinite(p.vertices).all() for p in artist.get_paths())
        ):
            return True
        if isinstance(artist, Patch) and artist.get_transform() != ax.transAxes and artist is not ax.patch:
            return True
    return False


def _panels(fig):
    """The panels of ``fig``: its axes, without twins (they share a panel
    with the axes they are drawn over) and without colour bars."""
    panels = []
    for ax in fig.axes:
        if any(ax.bbox.bounds == other.bbox.bounds for other in panels):
            continue
        if getattr(ax, "_colorbar", None) is not None or ax.get_label() == "<colorbar>":
            continue
        panels.append(ax)
    return panels


def _all(figures):
    return [(cmd, stem, fig) for cmd, figs in figures.items() for stem, fig in figs.items()]


def test_every_command_draws_its_figures(figures):
    assert set(figures) == set(COMMANDS)
    # a gyro run draws the gyro figure and the tracking figure
    assert set(figures["simulate stationary"]) == {"gyro", "tracking"}
    assert set(figures["simulate circle Cbar"]) == {"gyro", "tracking"}


def test_every_panel_holds_finite_data(figures):
    for cmd, stem, fig in _all(figures):
        for ax in _panels(fig):
            same_place = [a for a in fig.axes if a.bbox.bounds == ax.bbox.bounds]
            assert any(_holds_data(a) for a in same_place), f"{cmd}: {stem}: empty panel {ax.get_title()!r}"


def test_every_path_is_drawn_with_equal_aspect_and_y_to_the_right_downwards(figures):
    paths = 0
    for cmd, stem, fig in _all(figures):
        for ax in fig.axes:
            if ax.get_xlabel() == "X (m)":
                paths += 1
                assert ax.get_aspect() == 1.0, f"{cmd}: {stem}: {ax.get_title()!r}"
                assert ax.yaxis_inverted(), f"{cmd}: {stem}: {ax.get_title()!r} draws +Y up"
    assert paths == 4  # tracking (line, circle), gyro (circle), rider


def test_no_legend_covers_the_data(figures):
    legends = 0
    for cmd, stem, fig in _all(figures):
        for ax in fig.axes:
            legend = ax.get_legend()
            if legend is None:
                continue
            legends += 1
            box = legend.get_window_extent()
            for other in fig.axes:
                pts = _data_points(other)
                inside = (
                    (pts[:, 0] > box.x0) & (pts[:, 0] < box.x1) & (pts[:, 1] > box.y0) & (pts[:, 1] < box.y1)
                )
                assert not inside.any(), f"{cmd}: {stem}: the legend of {ax.get_title()!r} covers data"
    assert legends >= 20


def test_the_phase_portraits_are_in_degrees_without_scale_factors_and_broken_outside_the_gyro_modes(
    figures,
):
    gyro = figures["simulate stationary"]["gyro"]
    titles = [ax.get_title() for ax in gyro.axes]
    assert "Roll phase portrait (Fig. 10)" in titles and "Pivot phase portrait (Fig. 10)" in titles
    labels = " ".join(ax.get_xlabel() + ax.get_ylabel() for ax in gyro.axes)
    assert "/ 10" not in labels and "10 deg/s" not in labels
    # the stationary run never moves: no path, no speed, no v1*/v2*
    assert all(ax.get_xlabel() != "X (m)" for ax in gyro.axes)
    legend_texts = [t.get_text() for ax in gyro.axes if ax.get_legend() for t in ax.get_legend().texts]
    assert legend_texts and not [t for t in legend_texts if "v1*" in t or "speed" in t]
    # an "8"-like C-bar run stays in the moving mode: no phase portrait, no paper figure of Fig. 10/11
    eight = figures["simulate circle Cbar"]["gyro"]
    assert not [ax for ax in eight.axes if "phase" in ax.get_title()]
    assert not [ax for ax in eight.axes if "Fig." in ax.get_title()]
    tracking = figures["simulate line"]["tracking"]
    rate = [ax for ax in tracking.axes if ax.get_title() == "Steering rate"]
    assert rate and rate[0].get_ylabel().endswith("(deg/s)")

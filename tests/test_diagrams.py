"""Rendered diagram graphs: the committed ones are not stale, and rendering
works (or degrades to DOT) with and without Graphviz."""

import re
import shutil
from pathlib import Path

import pytest
from pydrake.systems.framework import LeafSystem_

from bikebot_drake.cli import main
from bikebot_drake.viz import diagrams

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("name", sorted(diagrams.CONFIGS))
def test_committed_diagram_is_up_to_date(name):
    committed = (ROOT / "diagrams" / f"{name}.dot").read_text()
    assert committed == diagrams.dot_source(name), "diagrams/ is stale: run `make diagrams`"


@pytest.mark.parametrize("name", sorted(diagrams.CONFIGS))
@pytest.mark.parametrize("width", sorted(diagrams.WIDTHS))
def test_committed_paper_diagram_is_up_to_date(name, width):
    committed = (ROOT / "diagrams" / f"{diagrams.paper_stem(name, width)}.dot").read_text()
    assert committed == diagrams.paper_dot_source(name, width), "diagrams/ is stale: run `make diagrams`"


def test_renaming_a_port_makes_the_committed_diagrams_stale(monkeypatch):
    # Rename the plant's "derived" output as it is declared; nothing connects
    # to it by name, so the diagram still builds, with a different DOT.
    declare = LeafSystem_[float].DeclareVectorOutputPort

    def renamed(self, name, *args, **kwargs):
        return declare(self, "derived_renamed" if name == "derived" else name, *args, **kwargs)

    assert diagrams.stale(ROOT / "diagrams") == []
    monkeypatch.setattr(LeafSystem_[float], "DeclareVectorOutputPort", renamed)
    assert "derived_renamed" in diagrams.dot_source("C")
    # The Drake graphs show the port; the paper graphs name no such signal.
    assert diagrams.stale(ROOT / "diagrams") == list(diagrams.CONFIGS)


@pytest.mark.parametrize(
    "name, systems",
    [
        ("C", ("trajectory", "sensors", "eic_controller", "plant")),
        ("Cbar", ("trajectory", "sensors", "eic_controller", "gyro_controller", "mode_moving", "plant")),
        ("switching", ("trajectory", "sensors", "eic_controller", "gyro_controller", "supervisor", "plant")),
    ],
)
def test_legend_maps_each_system_to_its_fig2_block(name, systems):
    dot = diagrams.dot_source(name)
    legend = dot[dot.index("legend [") : dot.index("</TABLE>", dot.index("legend ["))]
    listed = [s for s in diagrams.FIG2_BLOCKS if f"<B>{s}</B>" in legend]
    assert listed == list(systems)
    assert f"name={systems[0]}" in dot and f"config {name}" in dot
    if "supervisor" not in systems:
        assert "name=supervisor" not in dot


def test_depth_zero_hides_the_subsystems():
    shallow, deep = diagrams.dot_source("C", depth=0), diagrams.dot_source("C", depth=1)
    assert "name=eic_controller" in deep and "name=eic_controller" not in shallow


def test_dot_source_is_the_same_whatever_was_built_before():
    first = diagrams.dot_source("C")
    diagrams.dot_source("C", depth=0)  # builds more systems, shifting Drake's ids
    assert diagrams.dot_source("C") == first
    for name in ("trajectory", "eic_controller", "plant", "sensors", "actuation", "diagnostics"):
        assert name in first


def test_render_without_graphviz_writes_dot_and_says_how_to_install(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(shutil, "which", lambda exe: None)
    assert main(["diagram", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "C.dot").exists() and not (tmp_path / "C.svg").exists()
    assert "apt-get install graphviz" in capsys.readouterr().out


@pytest.mark.skipif(shutil.which("dot") is None, reason="Graphviz not installed")
def test_render_with_graphviz(tmp_path):
    paths = diagrams.render("C", tmp_path, ("svg", "png"))
    assert [p.suffix for p in paths] == [".dot", ".svg", ".png"]
    assert "eic_controller" in (tmp_path / "C.svg").read_text()


def test_bad_diagram_requests_raise():
    with pytest.raises(ValueError, match="unknown diagram config 'D'"):
        diagrams.dot_source("D")
    with pytest.raises(ValueError, match="diagram depth must be >= 0, got -1"):
        diagrams.dot_source("C", depth=-1)
    with pytest.raises(ValueError, match="unknown diagram format 'jpg'"):
        diagrams.render("C", "/tmp", ("jpg",))
    with pytest.raises(ValueError, match="unknown diagram style 'fig'"):
        diagrams.render("C", "/tmp", ("svg",), style="fig")
    with pytest.raises(ValueError, match="unknown diagram width 'triple'"):
        diagrams.paper_dot_source("C", "triple")


R_D = diagrams.PAPER_SIGNALS["trajectory", "reference"]
X = diagrams.PAPER_SIGNALS["plant", "state"]
X_HAT = diagrams.PAPER_SIGNALS["sensors", "measured_state"]
U_EIC = diagrams.PAPER_SIGNALS["eic_controller", "actuation"]
U_GYRO = diagrams.PAPER_SIGNALS["gyro_controller", "actuation"]
PHI_E = diagrams.PAPER_SIGNALS["eic_controller", "diagnostics"]
SIGMA = diagrams.PAPER_SIGNALS["supervisor", "mode"]
_GYRO_IN = [
    ("trajectory", "gyro_controller", R_D),
    ("eic_controller", "gyro_controller", U_EIC),
    ("eic_controller", "gyro_controller", PHI_E),
    ("gyro_controller", "plant", U_GYRO),
]


@pytest.mark.parametrize(
    "name, blocks, edges",
    [
        (
            "C",
            ["trajectory", "plant", "eic_controller", "sensors"],
            [
                ("trajectory", "eic_controller", R_D),
                ("plant", "sensors", X),
                ("eic_controller", "plant", U_EIC),
                ("sensors", "eic_controller", X_HAT),
            ],
        ),
        (
            "Cbar",
            ["trajectory", "plant", "eic_controller", "sensors", "gyro_controller", "mode_moving"],
            [
                ("trajectory", "eic_controller", R_D),
                *_GYRO_IN[:1],
                ("plant", "sensors", X),
                *_GYRO_IN[1:],
                ("sensors", "eic_controller", X_HAT),
                ("sensors", "gyro_controller", X_HAT),
                ("mode_moving", "gyro_controller", SIGMA),
            ],
        ),
        (
            "switching",
            ["trajectory", "plant", "eic_controller", "sensors", "gyro_controller", "supervisor"],
            [
                ("trajectory", "eic_controller", R_D),
                *_GYRO_IN[:1],
                ("plant", "sensors", X),
                *_GYRO_IN[1:],
                ("sensors", "eic_controller", X_HAT),
                ("sensors", "gyro_controller", X_HAT),
                ("sensors", "supervisor", X_HAT),
                ("supervisor", "gyro_controller", SIGMA),
            ],
        ),
    ],
)
def test_paper_graph_has_the_paper_blocks_and_labelled_signals(name, blocks, edges):
    got_blocks, got_edges = diagrams.paper_graph(name)
    assert got_blocks == blocks  # no logger, no Drake-only block
    assert sorted(got_edges) == sorted(edges)
    dot = diagrams.paper_dot_source(name)
    assert "_log" not in dot and "VectorLogSink" not in dot
    title = "EIC controller C̄" if name != "C" else "EIC controller C<"
    assert title in dot


def test_paper_graph_without_sensors_feeds_the_state_straight_back():
    blocks, edges = diagrams.paper_graph("switching", sensors=False)
    assert "sensors" not in blocks
    assert ("plant", "supervisor", X) in edges and ("plant", "eic_controller", X) in edges
    assert not any(X_HAT == label for *_, label in edges)


def test_a_system_without_a_paper_name_is_an_error(monkeypatch):
    monkeypatch.delitem(diagrams.PAPER_BLOCKS, "supervisor")
    with pytest.raises(ValueError, match="system 'supervisor' of config switching has no paper name"):
        diagrams.paper_graph("switching")
    monkeypatch.undo()
    monkeypatch.delitem(diagrams.PAPER_SIGNALS, ("supervisor", "mode"))
    with pytest.raises(ValueError, match="signal supervisor.mode of config switching has no symbol"):
        diagrams.paper_graph("switching")


def _svg_size(path):
    """(width in pt, the scale Graphviz applied to fit ``size``) of an SVG."""
    head = path.read_text()
    width = float(re.search(r'<svg width="([\d.]+)pt"', head).group(1))
    scale = float(re.search(r'class="graph" transform="scale\(([\d.]+)', head).group(1))
    return width, scale


@pytest.mark.skipif(shutil.which("dot") is None, reason="Graphviz not installed")
@pytest.mark.parametrize("name", ["C", "switching"])
@pytest.mark.parametrize("width, inches", [("single", 3.5), ("double", 7.0)])
def test_paper_diagram_fits_its_column_at_a_readable_font(tmp_path, name, width, inches):
    assert (
        main(["diagram", "--style", "paper", "--width", width, "--config", name, "--out", str(tmp_path)]) == 0
    )
    stem = diagrams.paper_stem(name, width)
    pdf = (tmp_path / f"{stem}.pdf").read_bytes()
    assert pdf.startswith(b"%PDF")
    # cairo's creation date is fixed, so `make diagrams` leaves the PDF of an
    # unchanged graph unchanged
    assert b"/CreationDate (D:19700101000000" in pdf
    points, scale = _svg_size(tmp_path / f"{stem}.svg")
    assert points <= inches * 72
    # Not shrunk to fit: the 8 pt font is printed at 8 pt.
    assert (
        scale == 1.0 and f'font-size="{diagrams.PAPER_FONT_PT:.2f}"' in (tmp_path / f"{stem}.svg").read_text()
    )


def test_drake_style_hides_the_loggers_unless_asked():
    hidden, shown = diagrams.dot_source("C"), diagrams.dot_source("C", loggers=True)
    assert "VectorLogSink" not in hidden and "name=state_log" in shown
    assert hidden.count("->") == shown.count("->") - 4  # state, reference, actuation, diagnostics
    # No box or label on the Diagram's cluster for edges to cross; the title names it.
    assert "name=bikebot_closed_loop" not in hidden and "Diagram bikebot_closed_loop" in hidden

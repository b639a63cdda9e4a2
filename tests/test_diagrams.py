"""Rendered diagram graphs: the committed ones are not stale, and rendering
works (or degrades to DOT) with and without Graphviz."""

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


def test_renaming_a_port_makes_the_committed_diagrams_stale(monkeypatch):
    # Rename the plant's "derived" output as it is declared; nothing connects
    # to it by name, so the diagram still builds, with a different DOT.
    declare = LeafSystem_[float].DeclareVectorOutputPort

    def renamed(self, name, *args, **kwargs):
        return declare(self, "derived_renamed" if name == "derived" else name, *args, **kwargs)

    assert diagrams.stale(ROOT / "diagrams") == []
    monkeypatch.setattr(LeafSystem_[float], "DeclareVectorOutputPort", renamed)
    assert "derived_renamed" in diagrams.dot_source("C")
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

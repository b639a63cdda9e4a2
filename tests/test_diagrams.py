"""Rendered diagram graphs: the committed ones are not stale, and rendering
works (or degrades to DOT) with and without Graphviz."""

import shutil
from pathlib import Path

import pytest

from bikebot_drake import diagrams
from bikebot_drake.cli import main

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("name", sorted(diagrams.CONFIGS))
def test_committed_diagram_is_up_to_date(name):
    committed = (ROOT / "diagrams" / f"{name}.dot").read_text()
    assert committed == diagrams.dot_source(name), "diagrams/ is stale: run `make diagrams`"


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
    with pytest.raises(ValueError, match="unknown diagram config 'Cbar'"):
        diagrams.dot_source("Cbar")
    with pytest.raises(ValueError, match="unknown diagram format 'jpg'"):
        diagrams.render("C", "/tmp", ("jpg",))

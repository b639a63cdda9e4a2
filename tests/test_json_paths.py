"""The JSON files the commands write name no absolute path: a figure is
named relative to the JSON's own folder (cli._common.path_in_json), so a
JSON copied into docs/figures/ with its figure stays right and does not
carry the temporary folder it was made in (docs/figures/compare_factors.json
named /tmp/fs10/compare_factors.png)."""

import functools
import json
import os
from pathlib import Path

import pytest

from bikebot_drake.cli import main
from bikebot_drake.cli._common import figures_relative, path_in_json

ROOT = Path(__file__).resolve().parents[1]


def _strings(node):
    if isinstance(node, dict):
        for v in node.values():
            yield from _strings(v)
    elif isinstance(node, list):
        for v in node:
            yield from _strings(v)
    elif isinstance(node, str):
        yield node


def _figures(node, key=""):
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _figures(v, k)
    elif isinstance(node, list):
        for v in node:
            yield from _figures(v, key)
    elif isinstance(node, str) and key.endswith("figure"):
        yield node


def _check_json(json_path: Path, tmp_path: Path, expected_figures: int):
    data = json.loads(json_path.read_text())
    for s in _strings(data):
        assert not os.path.isabs(s) and str(tmp_path) not in s, s
    figures = list(_figures(data))
    assert len(figures) == expected_figures
    for f in figures:  # each names a file that is there, from the JSON's folder
        assert (json_path.parent / f).is_file(), f


def test_path_in_json_is_relative_to_the_json_folder(tmp_path):
    fig = tmp_path / "a" / "fig.png"
    assert path_in_json(fig, tmp_path / "a" / "r.json") == "fig.png"
    assert path_in_json(fig, tmp_path / "b" / "c" / "r.json") == "../../a/fig.png"
    rec = {"figure": str(fig), "rows": [{"figure": str(fig), "n": 1}], "theorem1_figure": str(fig), "x": "/k"}
    got = figures_relative(rec, tmp_path / "r.json")
    assert got == {"figure": "a/fig.png", "rows": [{"figure": "a/fig.png", "n": 1}],
                   "theorem1_figure": "a/fig.png", "x": "/k"}  # fmt: skip
    assert rec["figure"] == str(fig)  # a copy: the record itself is left alone


def test_a_campaign_with_absolute_folders_writes_no_absolute_path(tmp_path):
    json_path = tmp_path / "sub" / "c.json"
    code = main(["campaign", "--fault", "delay", "--values", "0", "--runs", "1", "--scenario", "line",
                 "--duration", "0.5", "--set", "transient=0", "--out", str(tmp_path / "out"),
                 "--json", str(json_path), "--scheduler", "in-process"])  # fmt: skip
    assert code == 0
    _check_json(json_path, tmp_path, expected_figures=1)


def test_compare_and_its_factor_sweep_write_no_absolute_path(tmp_path, monkeypatch):
    """The compare command's two JSONs (the summary at --json, the factor
    sweep in --out). The sweep is cut to the paper's setting, whose runs are
    the comparison's own (read back from the store): the writing is under
    test, not the sweep."""
    from bikebot_drake.scenarios import compare as cmp

    monkeypatch.setattr(cmp, "factor_sweep", functools.partial(cmp.factor_sweep, factors=("paper",)))
    out, summary = tmp_path / "out", tmp_path / "elsewhere" / "s.json"
    code = main(["compare", "--scenario", "line", "--seeds", "1", "--duration", "0.5",
                 "--set", "transient=0", "--factors", "--out", str(out), "--json", str(summary),
                 "--scheduler", "in-process"])  # fmt: skip
    assert code == 0
    _check_json(summary, tmp_path, expected_figures=4)  # the line's, the summary, Theorem 1, Lemma 1
    _check_json(out / "compare_factors.json", tmp_path, expected_figures=1)


@pytest.mark.parametrize("path", sorted((ROOT / "docs" / "figures").glob("*.json")), ids=lambda p: p.name)
def test_the_docs_json_copies_name_no_absolute_path(path):
    for s in _strings(json.loads(path.read_text())):
        assert not os.path.isabs(s), f"{path.name}: {s}"


# The figures a docs JSON names that were not copied into docs/figures/ with
# it (docs/gyro.md says which were): the comparison's per-scenario panels.
NOT_COPIED = {
    "compare_c_cbar.json": {
        "compare_line.png",
        "compare_circle_R4.png",
        "compare_circle_R6.png",
        "compare_figure8_R6.png",
    }
}


@pytest.mark.parametrize("path", sorted((ROOT / "docs" / "figures").glob("*.json")), ids=lambda p: p.name)
def test_the_docs_json_copies_name_their_figures_from_their_own_folder(path):
    # a figure named from the folder the command ran in ("docs/figures/x.png",
    # "out/compare/x.png") is wrong once the JSON sits in docs/figures/
    missing = {f for f in _figures(json.loads(path.read_text())) if f and not (path.parent / f).is_file()}
    assert missing == NOT_COPIED.get(path.name, set()), f"{path.name}: {sorted(missing)}"

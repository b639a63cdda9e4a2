"""The README's parameter table and quick start stay true to the code."""

import math
import re
from pathlib import Path

from bikebot_drake.params import BikebotParams, units

README = (Path(__file__).resolve().parents[1] / "README.md").read_text()


def test_parameter_table_lists_every_field_with_its_default_and_unit():
    rows = dict(
        (m.group(1), (float(m.group(2)), m.group(3).strip()))
        for m in re.finditer(r"^\| `(\w+)` \| ([-0-9.e]+)[^|]*\| ([^|]+)\|", README, re.M)
    )
    p = BikebotParams().to_dict()
    assert set(rows) == set(p)
    for name, (value, unit) in rows.items():
        assert math.isclose(value, p[name], rel_tol=1e-5), name
        assert unit == units()[name], name


def test_quick_start_is_the_two_commands():
    block = README.split("## Quick start", 1)[1].split("```sh", 1)[1].split("```", 1)[0]
    assert block.split("\n") == ["", "make demo", "make test", ""]


def test_every_relative_link_and_figure_in_the_docs_exists():
    root = Path(__file__).parent.parent
    pages = [root / "README.md", *sorted((root / "docs").glob("*.md"))]
    missing = []
    for page in pages:
        text = page.read_text()
        targets = re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", text)  # [text](target) and ![alt](target)
        targets += re.findall(r"`((?:notebooks|docs/figures)/[\w./-]+\.(?:ipynb|png|pdf|svg))`", text)
        for target in targets:
            if "://" in target or target.startswith("mailto:"):
                continue
            if not ((page.parent / target).exists() or (root / target).exists()):
                missing.append(f"{page.name}: {target}")
    assert missing == []

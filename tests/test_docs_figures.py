"""The registry of tools/docs_figures.py against the docs: every anchor of a
quoted figure is found exactly once (a doc edit that removes or rewrites a
quoted number is caught here), and the checker notices what it must. The
re-measurement itself (`make docs-figures`) is not run here: it takes minutes."""

import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def df():
    spec = importlib.util.spec_from_file_location("docs_figures", ROOT / "tools" / "docs_figures.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["docs_figures"] = mod  # dataclasses look their module up there
    spec.loader.exec_module(mod)
    return mod


def test_every_anchor_is_found_once_with_one_key_per_quoted_number(df):
    assert df.anchor_problems() == []


def test_the_registry_covers_the_docs_the_issue_names(df):
    quoted = {e.doc for e in df.REGISTRY if isinstance(e, df.Quote)}
    assert {"docs/gyro.md", "docs/roa.md", "docs/tracking.md"} <= quoted
    # and the docs with run figures registered since (issue 16, second round)
    assert {"docs/whipple.md", "docs/gains.md", "docs/equations.md", "README.md"} <= quoted
    excluded = {e.doc for e in df.REGISTRY if isinstance(e, df.Excluded)}
    assert "docs/distributed.md" in excluded  # its figures are timings only
    for e in df.REGISTRY:
        assert e.why.strip(), e  # every tolerance and every exclusion says why


def test_a_changed_number_or_a_removed_sentence_is_reported(df):
    quote = next(e for e in df.REGISTRY if isinstance(e, df.Quote) and e.doc == "docs/gyro.md")
    text = (ROOT / quote.doc).read_text()
    number = df._numbers(quote.anchor)[-1]
    edited = text.replace(quote.anchor, quote.anchor.replace(number, number + "1"))
    problems = df.anchor_problems([quote], read=lambda doc: edited)
    assert len(problems) == 1 and "not found" in problems[0]
    removed = text.replace(quote.anchor, "")
    assert df.anchor_problems([quote], read=lambda doc: removed)
    # an anchor found twice is ambiguous
    twice = text + "\n" + quote.anchor
    assert "found 2 times" in df.anchor_problems([quote], read=lambda doc: twice)[0]


def test_anchor_matching_ignores_line_breaks(df):
    quote = df.Quote("x.md", "falls at 13.95 s", "f8_v26", ("fell_at_s",))
    assert df.anchor_problems([quote], read=lambda doc: "it\nfalls  at\n13.95 s.") == []


def test_quoted_numbers_and_tolerances(df):
    assert df._numbers("| 5 deg | 1.93 | - | - |") == ["5", "1.93", "-", "-"]
    assert df._numbers("at t = 18.29 s (1.21 m/s), moving -> transition") == ["18.29", "1.21"]
    assert df.tolerance("1.057", "digits") == pytest.approx(0.0005)
    assert df.tolerance("69", "digits") == pytest.approx(0.5)
    assert df.tolerance("0.80", "5%") == pytest.approx(0.04)
    assert df.tolerance("13.95", 0.005) == 0.005


def test_a_stale_figure_fails_the_check(df, monkeypatch):
    quote = df.Quote("docs/gyro.md", "**falls at 13.95 s**", "fake", ("fell_at_s",), 0.005, "an event time")
    lines = []
    monkeypatch.setattr(df, "REGISTRY", [quote])
    monkeypatch.setitem(df.MEASUREMENTS, "fake", df.Measurement("fake", lambda: {"fell_at_s": 13.95}))
    assert df.check(log=lines.append) == 0
    monkeypatch.setitem(df.MEASUREMENTS, "fake", df.Measurement("fake", lambda: {"fell_at_s": 13.97}))
    assert df.check(log=lines.append) == 1
    assert any(line.startswith("STALE") and "13.97" in line for line in lines)


def test_bad_doc_option_exits_2_with_one_line(df, capsys):
    with pytest.raises(SystemExit) as exc:
        df.main(["--doc", "docs/nope.md"])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--doc" in err[0] and "docs/nope.md" in err[0]


def test_a_quoted_bound_fails_only_when_exceeded(df, monkeypatch):
    quote = df.Quote("docs/gains.md", "the bike falls within 2 s of a 0.3 m offset start", "fake",
                     ("fell_at_s", None), "upper", "a bound")  # fmt: skip
    monkeypatch.setattr(df, "REGISTRY", [quote])
    lines = []
    for value, status in ((1.55, 0), (2.0, 0), (2.01, 1)):
        monkeypatch.setitem(df.MEASUREMENTS, "fake", df.Measurement("fake", lambda v=value: {"fell_at_s": v}))
        assert df.check(log=lines.append) == status, value
    assert lines[-2].startswith("STALE") and "2.01" in lines[-2]
    # a run that did not fall has no fall time: stale, not passed
    monkeypatch.setitem(df.MEASUREMENTS, "fake", df.Measurement("fake", lambda: {"fell_at_s": None}))
    assert df.check(log=lines.append) == 1


def test_the_demo_parser_reads_the_summary_the_readme_shows(df):
    """The demo's figures are parsed from its output: on the README's copy of
    that output (and the flywheel line in the demo's format) every figure
    the README quotes from the summary is read back as quoted."""
    readme = (ROOT / "README.md").read_text()
    block = readme.split("`make demo` (`bikebot demo --out out`) prints, for example:")[1].split("```")[1]
    flywheel = (
        "== 2. switching (Fig. 11), flywheel at 314.2 rad/s (11.31 N m s; Table 1: 5.65; "
        "the 2 deg orbit needs 10.70)"
    )
    got = df.parse_demo(flywheel + "\n" + block)
    summary = [
        e for e in df.REGISTRY if isinstance(e, df.Quote) and e.measure == "demo" and e.anchor[:1] in 's"'
    ]
    assert len(summary) == 2
    for quote in summary:
        for text, key in zip(df._numbers(quote.anchor), quote.keys, strict=True):
            if key is not None:
                assert got[key] == float(text), (key, text)
    assert got["switch2_v"] == 0.0 and got["H"] == 11.31 and "fall_time_s" not in got


def test_the_third_round_registers_robustness_linearization_cbar_and_testing(df):
    quoted = {e.doc for e in df.REGISTRY if isinstance(e, df.Quote)}
    assert {"docs/robustness.md", "docs/linearization.md", "docs/testing.md"} <= quoted
    cbar = [e for e in df.REGISTRY if isinstance(e, df.Quote) and e.measure == "cbar_linearization"]
    assert any("-13.7 +- 4.2j" in e.anchor for e in cbar)


def test_each_campaign_row_key_sits_on_a_number_of_its_kind(df):
    """The campaign rows' keys are laid out by _campaign_row: on the doc's
    own rows every "k/n" key falls on a count, every interval key on a
    number in [0, 1] with lo <= hi, every mean on a number below its peak,
    and "survives up to" on one of the row's values (a misaligned layout
    with the right count would compare a CI with a mean)."""
    rows = [e for e in df.REGISTRY if isinstance(e, df.Quote) and e.measure.startswith("camp_")]
    assert len(rows) >= 15
    for e in rows:
        got = {k: float(t) for t, k in zip(df._numbers(e.anchor), e.keys, strict=True) if k is not None}
        runs = 1 if e.measure == "camp_spin_stat" else 8
        for k, v in got.items():
            kind, _, value = k.partition("_")
            if kind == "runs":
                assert v == runs, (e.anchor, k)
            elif kind == "ok":
                assert v == int(v) and 0 <= v <= runs, (e.anchor, k)
            elif kind in ("lo", "hi"):
                assert 0 <= v <= 1, (e.anchor, k)
                assert got.get("lo_" + value, 0) <= got.get("hi_" + value, 1)
            elif kind == "mean" and "peak_" + value in got:
                assert v < got["peak_" + value], (e.anchor, k)
        if "survives_up_to" in got and e.measure != "camp_spin_stat":
            values = [float(t) for t in df._numbers(e.anchor.split("|")[2])]
            assert got["survives_up_to"] in values, e.anchor


def test_the_campaign_measurement_reads_the_json_the_command_writes(df, monkeypatch):
    import json
    import subprocess

    def fake_cli(*args):
        results = [
            {"value": 20.0, "runs": 8, "successes": 8, "ci95": [0.68, 1.0],
             "position_error_mean_m": 0.75, "position_error_max_m": 1.2},
            {"value": 22.5, "runs": 8, "successes": 0, "ci95": [0.0, 0.32],
             "position_error_mean_m": None, "position_error_max_m": None},
        ]  # fmt: skip
        Path(args[args.index("--json") + 1]).write_text(
            json.dumps({"results": results, "survives_up_to": 20.0})
        )
        assert "--scheduler" in args and args[args.index("--scheduler") + 1] == "in-process"
        return subprocess.CompletedProcess(args, 0, "", "")

    monkeypatch.setattr(df, "_cli", fake_cli)
    m = df.campaign("--fault", "gust", "--values", "20,22.5")
    assert (m["ok_20"], m["runs_20"], m["mean_20"], m["peak_20"]) == (8, 8, 0.75, 1.2)
    assert (m["ok_22.5"], m["lo_22.5"], m["hi_22.5"], m["mean_22.5"]) == (0, 0.0, 0.32, None)
    assert m["survives_up_to"] == 20.0 and m["first_fall"] == 22.5
    monkeypatch.setattr(df, "_cli", lambda *a: subprocess.CompletedProcess(a, 2, "", "error: --values"))
    with pytest.raises(RuntimeError, match="exited 2: error: --values"):
        df.campaign("--fault", "gust", "--values", "x")


def test_registry_counts_count_keys_that_are_not_none(df, monkeypatch):
    monkeypatch.setattr(
        df,
        "REGISTRY",
        [df.Quote("a.md", "1 2 3", "m", ("x", None, "y")), df.Quote("a.md", "4", "m", ("z",)),
         df.Excluded("a.md", "5", "why")],
    )  # fmt: skip
    assert df.registry_counts() == {"quotes": 2, "numbers": 3, "exclusions": 1}

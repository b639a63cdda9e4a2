"""tests/conftest.py's longest-first order of xdist's work units (docs/testing.md,
"Cutting the suite's CPU"): a group's tests stay together and in their order,
the units go out by their known seconds, longest first, and the tests it does
not know keep their collection order at the end."""

import json

import conftest
import pytest


class _Item:
    def __init__(self, nodeid, group=None):
        self.nodeid = nodeid
        self._marker = None if group is None else pytest.mark.xdist_group(group).mark

    def get_closest_marker(self, name):
        return self._marker if name == "xdist_group" else None


def test_units_go_out_longest_first_with_each_group_whole(tmp_path, monkeypatch):
    seconds = {"a::one": 1.0, "b::g1": 2.0, "b::g2": 2.5, "c::long": 4.0, "d::mid": 3.0}
    path = tmp_path / "durations.json"
    path.write_text(json.dumps(seconds))
    monkeypatch.setattr(conftest, "DURATIONS", path)
    items = [
        _Item("a::one"),
        _Item("b::g1", "b"),
        _Item("x::unknown1"),
        _Item("c::long"),
        _Item("b::g2@b", "b"),  # xdist's loadgroup suffix is not part of the key
        _Item("d::mid"),
        _Item("x::unknown2"),
    ]
    conftest._longest_first(items)
    # the group b (4.5 s) first, its two tests in their order, then 4, 3, 1 s, then the unknown
    assert [i.nodeid for i in items] == [
        "b::g1",
        "b::g2@b",
        "c::long",
        "d::mid",
        "a::one",
        "x::unknown1",
        "x::unknown2",
    ]


def test_without_the_file_the_order_stays(tmp_path, monkeypatch):
    monkeypatch.setattr(conftest, "DURATIONS", tmp_path / "missing.json")
    items = [_Item("b::x"), _Item("a::y")]
    conftest._longest_first(items)
    assert [i.nodeid for i in items] == ["b::x", "a::y"]


def test_the_durations_file_keeps_test_ids_with_spaces(tmp_path):
    # benchmarks/bench_suite.py durations: a --durations=0 line is "SECONDSs PHASE NODEID", and a
    # parametrize id made of a message holds spaces (test_open_loop_and_cli's bad options: they
    # were left out, so xdist handed them out last, as tests of 0 s)
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_suite.py"
    spec = importlib.util.spec_from_file_location("bench_suite_under_test", path)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    spaced = "tests/t.py::test_bad[argv0-m_b must be > 0, got -3.0]"
    report = tmp_path / "report.txt"
    report.write_text(
        "============================= slowest durations =============================\n"
        f"0.80s call     {spaced}\n"
        f"0.10s setup    {spaced}\n"
        "3.00s call     tests/t.py::test_long\n"
        "0.05s call     tests/t.py::test_short\n"
        "(12 durations < 0.005s hidden.)\n"
    )
    kept = bench.durations(report, tmp_path / "durations.json")
    assert kept == {"tests/t.py::test_long": 3.0, spaced: 0.9}
    assert list(kept) == ["tests/t.py::test_long", spaced]  # longest first
    assert json.loads((tmp_path / "durations.json").read_text()) == kept

import json
import os
from pathlib import Path

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")

import matplotlib  # noqa: E402

matplotlib.use("Agg")

#: Seconds per test (setup + call + teardown) from a `--durations=0` run,
#: written by `benchmarks/bench_suite.py durations`; only the order in which
#: pytest-xdist hands tests out depends on it (below), never what they assert.
DURATIONS = Path(__file__).with_name("durations.json")


def _group(item) -> str:
    marker = item.get_closest_marker("xdist_group")
    if marker is None:
        return item.nodeid
    return marker.args[0] if marker.args else marker.kwargs.get("name", "default")


def _longest_first(items) -> None:
    """Sort the work units (an xdist group, or a test alone) by their known
    seconds, longest first, keeping each group's tests in their order: the
    scheduler hands the next unit to whichever worker runs short, so the
    long ones start early and the two workers end within a short test of
    each other (docs/testing.md, "Cutting the suite's CPU"). Tests not in
    DURATIONS count 0 s and keep their collection order at the end."""
    try:
        seconds = json.loads(DURATIONS.read_text())
    except (OSError, ValueError):
        return
    total: dict[str, float] = {}
    first: dict[str, int] = {}
    for i, item in enumerate(items):
        g = _group(item)
        total[g] = total.get(g, 0.0) + seconds.get(item.nodeid.split("@", 1)[0], 0.0)
        first.setdefault(g, i)
    items.sort(key=lambda item: (-total[_group(item)], first[_group(item)]))


def pytest_collection_modifyitems(config, items):
    """Under pytest-xdist (`make test`: -n 2 --dist loadgroup), keep
    the tests of a module that share one of its module- or class-scoped
    fixtures (a closed-loop run, a Dask cluster, a Meshcat server) on one
    worker, so that the fixture is built once, as in a serial run; every
    other test goes to whichever worker is free. Then, on xdist's workers
    only, the longest work units first (_longest_first). Without xdist
    nothing changes."""
    if not config.pluginmanager.hasplugin("xdist"):
        return
    import pytest

    for item in items:
        info = getattr(item, "_fixtureinfo", None)
        if info is None:
            continue
        module = item.nodeid.split("::", 1)[0]
        shared = any(
            d.scope in ("module", "class") and d.baseid.split("::", 1)[0] == module
            for defs in info.name2fixturedefs.values()
            for d in defs
        )
        if shared:
            item.add_marker(pytest.mark.xdist_group(module))
    if hasattr(config, "workerinput"):
        _longest_first(items)


class RecordedBar:
    """A stand-in for ``tqdm.tqdm`` that records its arguments (``kwargs``;
    each also an attribute, tqdm's default where not given), the count of
    its updates (``n``) and whether it was closed. No real bar: its monitor
    thread made mutmut's forked runs spin until their CPU limit
    (docs/testing.md)."""

    DEFAULTS = {"total": None, "desc": None, "unit": "it", "leave": True, "bar_format": None}

    def __init__(self, made, **kwargs):
        self.kwargs, self.n, self.closed = kwargs, 0, False
        made.append(self)

    def __getattr__(self, name):
        if name in RecordedBar.DEFAULTS:
            return self.kwargs.get(name, RecordedBar.DEFAULTS[name])
        raise AttributeError(name)

    def update(self, n=1):
        self.n += n

    def close(self):
        self.closed = True

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


@pytest.fixture
def tqdm_bars(monkeypatch):
    """The bars made through ``tqdm.tqdm`` during the test (RecordedBar)."""
    import tqdm

    made = []
    monkeypatch.setattr(tqdm, "tqdm", lambda **kwargs: RecordedBar(made, **kwargs))
    return made

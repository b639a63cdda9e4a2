import os

os.environ.setdefault("MPLBACKEND", "Agg")

import matplotlib  # noqa: E402

matplotlib.use("Agg")


def pytest_collection_modifyitems(config, items):
    """Under pytest-xdist (`make test`: -n 2 --dist loadgroup), keep
    the tests of a module that share one of its module- or class-scoped
    fixtures (a closed-loop run, a Dask cluster, a Meshcat server) on one
    worker, so that the fixture is built once, as in a serial run; every
    other test goes to whichever worker is free. Without xdist nothing
    changes."""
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

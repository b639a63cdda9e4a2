"""Benchmark (not a test): the CPU of chosen tests of the suite, here and in
another checkout timed in the same run, alternating.

    PYTHONPATH=$PWD .venv/bin/python benchmarks/bench_tests.py --root OTHER_CHECKOUT [NODE_ID ...]

Each test id runs in its own ``pytest -q -n 0`` process (so the figure
includes that process's imports and numba's cache loads, as an xdist
worker's first test does), once for this checkout and once for --root,
alternating, each with PYTHONPATH and the working directory on its
checkout; the CPU is user + sys of the child (getrusage). Prints each
test's CPU on both and the ratio, and the totals. Asserts nothing; on a
loaded machine compare the ratios, not the seconds.
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: The long closed-loop tests of the profile of the suite (docs/performance.md).
DEFAULT_TESTS = (
    "tests/test_gyro_controller.py::test_switching_goes_stationary_moving_stationary_within_limits",
    "tests/test_whipple_switching.py::test_whipple_switching_follows_the_supervisor",
    "tests/test_cli_exit_status.py::test_a_completed_command_exits_0[simulate --model rider]",
    "tests/test_rider_cli.py",
    "tests/test_compile.py::test_compiled_eic_law_agrees_with_eic_control",
)


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def node_cpu(root: Path, node: str) -> tuple[float, bool]:
    """(CPU s, passed) of ``pytest node`` in a fresh process on ``root``."""
    env = dict(os.environ, PYTHONPATH=str(root), MPLBACKEND="Agg")
    before = _children_cpu()
    out = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-x", "-n", "0", "-p", "no:cacheprovider", node],
        env=env,
        cwd=root,
        capture_output=True,
        text=True,
    )
    return _children_cpu() - before, out.returncode == 0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("tests", nargs="*", default=list(DEFAULT_TESTS), help="pytest node ids")
    ap.add_argument("--root", type=Path, required=True, help="the other checkout, timed in the same run")
    args = ap.parse_args(argv)
    other = args.root.resolve()
    total = {ROOT: 0.0, other: 0.0}
    for node in args.tests:
        cpu = {}
        for root in (ROOT, other):
            cpu[root], ok = node_cpu(root, node)
            total[root] += cpu[root]
            if not ok:
                print(f"  {node} failed on {root}")
        print(
            f"{node}: here {cpu[ROOT]:.1f} s CPU, {other} {cpu[other]:.1f} s, "
            f"ratio {cpu[ROOT] / cpu[other]:.2f}"
        )
    print(
        f"total: here {total[ROOT]:.1f} s CPU, {other} {total[other]:.1f} s, "
        f"ratio {total[ROOT] / total[other]:.2f}"
    )


if __name__ == "__main__":
    main()

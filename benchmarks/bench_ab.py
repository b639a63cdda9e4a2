"""Benchmark (not a test): the 60 s "8" of issue 12 on two checkouts, timed
in alternating processes, and the ratio of their CPU times with a CI.

    PYTHONPATH=$PWD .venv/bin/python benchmarks/bench_ab.py --root OTHER_CHECKOUT [--processes 4]

Each process (``--child``, with ``PYTHONPATH`` on one checkout) runs
:func:`bench_speed.figure8` (the R = 6 m "8" at 2.1 m/s, paper-like
sensors, after a 0.05 s run that loads numba's cache) ``--runs`` times and
prints the CPU seconds of each run. The processes alternate between
``--root`` (the baseline) and this checkout, one at a time, so both see the
same load; every run of every process counts. Prints each tree's runs, the
real-time factors (simulated s / CPU s), and the ratio here / baseline of
the mean CPU with a 95 % CI (Welch's t on the two samples of runs, the
ratio's interval by the delta method). CPU process times: another job on
the machine inflates them too (shared caches and cores), which is why only
the ratio of interleaved runs is compared. Asserts nothing.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import os
import statistics
import subprocess
import sys
import warnings
from pathlib import Path

HERE = Path(__file__).resolve().parent


def _bench_speed():
    spec = importlib.util.spec_from_file_location("bench_speed", HERE / "bench_speed.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def child(duration: float, runs: int) -> None:
    warnings.simplefilter("ignore")
    figure8 = _bench_speed().figure8
    print(json.dumps([figure8(duration)[0] for _ in range(runs)]))


def _process(root: Path, duration: float, runs: int) -> list[float]:
    env = {**os.environ, "PYTHONPATH": str(root)}
    args = [sys.executable, str(Path(__file__).resolve()), "--child", "--duration", str(duration)]
    out = subprocess.run([*args, "--runs", str(runs)], env=env, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def ratio_ci(base: list[float], new: list[float]) -> tuple[float, float, float]:
    """mean(new) / mean(base) and its 95 % interval (delta method, Welch's t)."""
    mb, mn = statistics.fmean(base), statistics.fmean(new)
    r = mn / mb
    vb = statistics.variance(base) / len(base) if len(base) > 1 else 0.0
    vn = statistics.variance(new) / len(new) if len(new) > 1 else 0.0
    se = r * math.sqrt(vn / mn**2 + vb / mb**2)
    from scipy.stats import t as student

    dof = (vb + vn) ** 2 / (vb**2 / max(len(base) - 1, 1) + vn**2 / max(len(new) - 1, 1)) if vb + vn else 1
    q = float(student.ppf(0.975, dof))
    return r, r - q * se, r + q * se


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", type=Path, help="the baseline checkout (its PYTHONPATH)")
    ap.add_argument("--processes", type=int, default=4, help="processes per checkout, alternating")
    ap.add_argument("--runs", type=int, default=2, help="timed runs per process")
    ap.add_argument("--duration", type=float, default=60.0, help="s simulated per run")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    for name in ("processes", "runs"):
        if getattr(args, name) < 1:
            ap.error(f"--{name} must be >= 1, got {getattr(args, name)}")
    if not args.duration > 0:
        ap.error(f"--duration must be > 0 s, got {args.duration}")
    if args.child:
        child(args.duration, args.runs)
        return
    if args.root is None or not (args.root / "bikebot_drake").is_dir():
        ap.error(f"--root must be a checkout with bikebot_drake/, got {args.root}")
    here = HERE.parent
    times = {"base": [], "here": []}
    for i in range(args.processes):
        for key, root in (("base", args.root), ("here", here)):
            cpu = _process(root, args.duration, args.runs)
            times[key] += cpu
            print(f"process {i + 1} {key} ({root}): " + ", ".join(f"{c:.3f}" for c in cpu) + " s CPU")
    for key, cpu in times.items():
        rtf = [args.duration / c for c in cpu]
        print(
            f"{key}: mean {statistics.fmean(cpu):.3f} s CPU (min {min(cpu):.3f}, max {max(cpu):.3f}); "
            f"RTF {min(rtf):.1f}-{max(rtf):.1f}, mean {args.duration / statistics.fmean(cpu):.1f}"
        )
    r, lo, hi = ratio_ci(times["base"], times["here"])
    print(
        f"CPU here / base = {r:.3f} (95 % CI {lo:.3f}-{hi:.3f}; "
        f"{len(times['here'])} and {len(times['base'])} runs)"
    )


if __name__ == "__main__":
    main()

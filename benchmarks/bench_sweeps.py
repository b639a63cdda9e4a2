"""Benchmark (not a test): campaign throughput (runs per minute) on the
sweep engine, in this process against a LocalCluster of 1 and of 2 workers.

    PYTHONPATH=$PWD python benchmarks/bench_sweeps.py [--runs 4] [--duration 10]

Each mode runs the same campaign (actuation delay 0, 10, 20 ms on the R = 4 m
"8" at 2.1 m/s, paper sensors, --runs seeded runs per value) into a fresh
store, and prints wall time, runs per minute and the load average (the
machine is shared: wall time depends on the load). The LocalCluster's time
includes its start and each worker's first import of Drake. Asserts nothing.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time


def main(argv=None):
    from bikebot_drake.scenarios.campaign import run_campaign
    from bikebot_drake.simulation import SimulationConfig

    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--runs", type=int, default=4)
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--values", default="0,0.01,0.02")
    args = ap.parse_args(argv)
    values = [float(v) for v in args.values.split(",")]
    base = SimulationConfig(
        scenario="figure8", radius=4.0, speed=2.1, duration=args.duration, sensors="paper"
    )
    n = len(values) * args.runs
    for name, kw in (
        ("one process (--scheduler in-process)", dict(scheduler="in-process")),
        ("LocalCluster, 1 worker", dict(workers=1)),
        ("LocalCluster, 2 workers", dict(workers=2)),
    ):
        load = os.getloadavg()[0]
        with tempfile.TemporaryDirectory() as out:
            w = time.perf_counter()
            run_campaign(
                out, fault="delay", values=values, runs=args.runs, base=base, announce=lambda _: None, **kw
            )
            wall = time.perf_counter() - w
        print(
            f"{name:38s} {n} runs in {wall:6.1f} s = {60 * n / wall:5.1f} runs/min (load before {load:.2f})"
        )


if __name__ == "__main__":
    main()

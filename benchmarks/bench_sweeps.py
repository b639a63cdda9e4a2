"""Benchmark (not a test): campaign throughput (runs per minute) on the
sweep engine, in this process against a LocalCluster of 1 and of 2 workers.

    PYTHONPATH=$PWD python benchmarks/bench_sweeps.py [--runs 4] [--duration 10]

Each mode runs the same campaign (actuation delay 0, 10, 20 ms on the R = 4 m
"8" at 2.1 m/s, paper sensors, --runs seeded runs per value) into a fresh
store, and prints wall time, runs per minute and the load average (the
machine is shared: wall time depends on the load). The LocalCluster's time
includes its start and each worker's first import of Drake. Asserts nothing.

It also prints the CPU time each mode took, this process and every process
it started (the nannies and workers, counted once they have exited:
``getrusage(RUSAGE_CHILDREN)``), as runs per CPU-minute and as the ratio to
the one-process mode timed in the same run: on a loaded machine the wall
times say how much of the machine the sweep got, the CPU times what the
engine costs. The 1 -> 2 worker speed-up is printed from the wall times.
"""

from __future__ import annotations

import argparse
import os
import resource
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
    walls, cpus = {}, {}
    for name, kw in (
        ("one process (--scheduler in-process)", dict(scheduler="in-process")),
        ("LocalCluster, 1 worker", dict(workers=1)),
        ("LocalCluster, 2 workers", dict(workers=2)),
    ):
        load = os.getloadavg()[0]
        with tempfile.TemporaryDirectory() as out:
            c, w = _cpu(), time.perf_counter()
            run_campaign(
                out, fault="delay", values=values, runs=args.runs, base=base, announce=lambda _: None, **kw
            )
            wall, cpu = time.perf_counter() - w, _cpu() - c
        walls[name], cpus[name] = wall, cpu
        ratio = cpu / next(iter(cpus.values()))
        print(
            f"{name:38s} {n} runs in {wall:6.1f} s = {60 * n / wall:5.1f} runs/min (load before {load:.2f}); "
            f"CPU {cpu:6.1f} s = {60 * n / cpu:5.1f} runs/CPU-min, {ratio:.2f}x the one process's CPU"
        )
    one, two = walls["LocalCluster, 1 worker"], walls["LocalCluster, 2 workers"]
    print(f"1 -> 2 workers: wall {one:.1f} s -> {two:.1f} s, speed-up {one / two:.2f}")


def _cpu() -> float:
    """s of CPU, this process and its exited (waited-for) children."""
    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


if __name__ == "__main__":
    main()

"""Benchmark (not a test): the default region-of-attraction study (41 x 41
grid, 16 speeds 0.2:3.2:0.2, 10 s horizon) with the batched sweep, and the
same initial conditions through a loop of Drake Simulator runs on a subset,
measured in the same run.

    PYTHONPATH=$PWD python benchmarks/bench_roa.py [--jobs 2] [--subset 6]

Prints wall and CPU times, the batch and Drake cost per initial condition,
their ratio and the agreement on the subset, and the machine's load average
(the machine is shared: wall time depends on the load, CPU time much less).
Asserts nothing.
"""

from __future__ import annotations

import argparse
import os
import resource
import tempfile
import time


def _cpu():
    s, c = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return s.ru_utime + s.ru_stime + c.ru_utime + c.ru_stime


def main(argv=None):
    from bikebot_drake.analysis import roa
    from bikebot_drake.analysis.roa_study import parse_speeds, run_roa_study

    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--subset", type=int, default=6, help="initial conditions through Drake (EIC, 2 m/s)")
    ap.add_argument("--grid", type=int, default=41)
    ap.add_argument("--horizon", type=float, default=10.0)
    ap.add_argument("--speeds", default="0.2:3.2:0.2")
    args = ap.parse_args(argv)

    print(f"load average before: {os.getloadavg()[0]:.2f} (2 cores)")
    speeds = parse_speeds(args.speeds)
    with tempfile.TemporaryDirectory() as out:
        w, c = time.perf_counter(), _cpu()
        s = run_roa_study(
            out, speeds=speeds, grid=args.grid, horizon=args.horizon, jobs=args.jobs, check=0, progress=False
        )
        wall, cpu = time.perf_counter() - w, _cpu() - c
    n_items = sum(r["eic_runnable"] for r in s["speeds"]) + 1
    n_ic = n_items * args.grid**2
    print(
        f"default study ({args.grid}x{args.grid}, {len(speeds)} speeds -> {n_items} regions, "
        f"{args.horizon:g} s, --jobs {args.jobs}): wall {wall:.1f} s, CPU {cpu:.1f} s, "
        f"{n_ic} initial conditions; v1* = {s['v1_star_mps']}, v2* = {s['v2_star_mps']}"
    )
    cfg = roa.RoaConfig(speed=2.0, grid=args.grid, horizon=args.horizon)
    a = roa.agreement(cfg, args.subset, seed=5)
    # the batch's cost per initial condition in the study itself (a batch of
    # a few is dominated by its fixed cost per sample)
    batch_per_ic = wall / n_ic
    print(
        f"Drake loop: {a['n']} initial conditions (EIC, 2 m/s, {args.horizon:g} s): "
        f"{a['drake_s_per_ic']:.2f} s each; batched study: {batch_per_ic * 1e3:.2f} ms each (wall) -> "
        f"{a['drake_s_per_ic'] / batch_per_ic:.0f}x faster per initial condition; "
        f"agreement on the subset {a['agree']}/{a['n']}"
    )
    print(f"load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()

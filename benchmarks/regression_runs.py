"""Record the closed-loop runs a refactor must not change, to compare two commits.

    python benchmarks/regression_runs.py out/runs_new.npz
    python benchmarks/regression_runs.py --compare out/runs_old.npz out/runs_new.npz

Runs six riderless scenarios (circle; C-bar "8" with paper-like sensors;
stationary and switching on the demo's flywheel, so the supervisor switches;
the continuous-time line and stationary), two
rider runs (passive trunk, Eq. 10 trunk) and issue 12's benchmark run (the
60 s "8", controller C, paper-like sensors), and saves their logged states
and their numeric metrics (the wall-clock ones left out). ``--compare``
prints the largest state difference of each run (0.0 means bit-identical)
and the largest relative difference of its metrics, naming the metric.
Issue 11's refactor (pure laws, SampledLaw, the one run without
ApplySimulatorConfig) gave 0.0 against the loop it replaced, with
the same BEM method.
"""

from __future__ import annotations

import argparse
import warnings

import numpy as np

from bikebot_drake import BikebotParams, RiderConfig, SimulationConfig, run

#: The demo's flywheel (twice Table 1's speed): Table 1's cannot hold the orbit.
GYRO = BikebotParams().replace(omega_s=2 * BikebotParams().omega_s)
RIDERLESS = [
    dict(scenario="circle", duration=12),
    dict(scenario="figure8", duration=12, controller="Cbar", sensors="paper"),
    dict(scenario="stationary", duration=8, params=GYRO),
    dict(scenario="switching", speed=2.0, params=GYRO),
    dict(scenario="line", duration=6, period=None),
    dict(scenario="stationary", duration=4, period=None, params=GYRO),
]
RIDER = [dict(duration=10.0, trunk="passive", transient=2.0), dict(duration=10.0, trunk="eic", transient=2.0)]
#: Issue 12's benchmark run (benchmarks/bench_speed.py's figure8), recorded after the others
#: so that run0-run7 keep their names in older records.
BENCHMARK = [dict(scenario="figure8", radius=6.0, speed=2.1, duration=60.0, sensors="paper")]
#: Metrics that measure the machine, not the run.
CLOCK_METRICS = ("wall_time_s", "real_time_factor")


def _numeric_metrics(metrics: dict) -> dict:
    return {
        k: float(v)
        for k, v in metrics.items()
        if k not in CLOCK_METRICS and isinstance(v, (int, float)) and not isinstance(v, bool)
    }


def record(path: str) -> None:
    warnings.simplefilter("ignore")  # the gyro scenarios warn of their orbit design
    out = {}
    configs = [SimulationConfig(**c) for c in RIDERLESS] + [RiderConfig(**c) for c in RIDER]
    configs += [SimulationConfig(**c) for c in BENCHMARK]
    for i, cfg in enumerate(configs):
        r = run(config=cfg)
        out[f"run{i}"] = r.series["state"]
        metrics = _numeric_metrics(r.metrics)
        out[f"run{i}_metric_names"] = np.array(list(metrics))
        out[f"run{i}_metrics"] = np.array(list(metrics.values()))
        print(f"run{i}: {type(cfg).__name__} {r.metrics['end_cause']}, {r.t[-1]:.2f} s simulated")
    np.savez(path, **out)


def _relative(a: float, b: float) -> float:
    """|a - b| relative to the larger; 0 when equal (inf and inf, NaN and NaN too)."""
    if a == b or (np.isnan(a) and np.isnan(b)):
        return 0.0
    return float(abs(a - b) / max(abs(a), abs(b)))


def compare(a_path: str, b_path: str) -> None:
    a, b = np.load(a_path), np.load(b_path)
    for k in a:
        if "_metric" in k:
            continue
        if k not in b:
            print(f"{k}: only in {a_path}")
            continue
        same_shape = a[k].shape == b[k].shape
        diff = float(np.abs(a[k] - b[k]).max()) if same_shape else float("nan")
        line = f"{k}: max |state difference| = {diff:.3g}" + ("" if same_shape else " (lengths differ)")
        if f"{k}_metrics" in a and f"{k}_metrics" in b:
            ma, mb = ({str(n): v for n, v in zip(r[f"{k}_metric_names"], r[f"{k}_metrics"], strict=True)
                       if n not in CLOCK_METRICS} for r in (a, b))  # fmt: skip
            rel = {n: _relative(ma[n], mb[n]) for n in ma if n in mb}
            worst = max(rel, key=rel.get, default=None)
            differ = sorted(set(ma) ^ set(mb))
            if worst is not None:
                line += f"; metrics: max relative difference {rel[worst]:.3g} ({worst})"
            if differ:
                line += f"; metrics in one record only: {', '.join(differ)}"
        print(line)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("paths", nargs="+", help="output .npz, or two .npz with --compare")
    parser.add_argument("--compare", action="store_true")
    args = parser.parse_args()
    if args.compare:
        if len(args.paths) != 2:
            parser.error("--compare needs two .npz files")
        compare(*args.paths)
    else:
        record(args.paths[0])

"""Record the closed-loop runs a refactor must not change, to compare two commits.

    python benchmarks/regression_runs.py out/runs_new.npz
    python benchmarks/regression_runs.py --compare out/runs_old.npz out/runs_new.npz

Runs six riderless scenarios (circle; C-bar "8" with paper-like sensors;
stationary and switching on the demo's flywheel, so the supervisor switches;
the continuous-time line and stationary) and two
rider runs (passive trunk, Eq. 10 trunk), and saves their logged states.
``--compare`` prints the largest state difference of each run: 0.0 means
bit-identical. Issue 11's refactor (pure laws, SampledLaw, the one run
without ApplySimulatorConfig) gave 0.0 against the loop it replaced, with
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


def record(path: str) -> None:
    warnings.simplefilter("ignore")  # the gyro scenarios warn of their orbit design
    out = {}
    configs = [SimulationConfig(**c) for c in RIDERLESS] + [RiderConfig(**c) for c in RIDER]
    for i, cfg in enumerate(configs):
        r = run(config=cfg)
        out[f"run{i}"] = r.series["state"]
        print(f"run{i}: {type(cfg).__name__} {r.metrics['end_cause']}, {r.t[-1]:.2f} s simulated")
    np.savez(path, **out)


def compare(a_path: str, b_path: str) -> None:
    a, b = np.load(a_path), np.load(b_path)
    for k in a:
        same_shape = a[k].shape == b[k].shape
        diff = float(np.abs(a[k] - b[k]).max()) if same_shape else float("nan")
        print(f"{k}: max |state difference| = {diff:.3g}" + ("" if same_shape else " (lengths differ)"))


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

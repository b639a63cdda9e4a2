"""Benchmark (not a test): CPU time of Whipple closed-loop runs on the
compiled float path against the generic numpy path (BIKEBOT_COMPILE=off)
and the kinematic plant, timed in the same process, runs interleaved:

    python benchmarks/whipple_speed.py [--duration 5] [--repeat 3]

Prints CPU seconds per run (the median over the repeats), the ratios, and
the largest state difference between the compiled and the generic runs;
asserts nothing. The first compiled run's tracing and numba compilation
(or loading from the cache) is done before the timing.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np

from bikebot_drake.loop.run import run
from bikebot_drake.params import BikebotParams
from bikebot_drake.simulation import SimulationConfig
from bikebot_drake.whipple_simulation import WhippleConfig

GYRO = BikebotParams().replace(omega_s=314.16)  # docs/whipple.md's gyro setting


def _scenarios(duration):
    return {
        "circle C": {"scenario": "circle", "radius": 6.0, "speed": 2.1},
        "figure8 Cbar": {"scenario": "figure8", "radius": 6.0, "speed": 2.1, "controller": "Cbar"},
        "stationary": {"scenario": "stationary", "params": GYRO},
    }, {"duration": duration, "transient": min(1.0, duration / 2)}


def _timed(config, compile_setting):
    os.environ["BIKEBOT_COMPILE"] = compile_setting
    t = time.process_time()
    r = run(config=config)
    return time.process_time() - t, r


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=5.0, help="s simulated per run")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    scenarios, common = _scenarios(args.duration)
    before = os.environ.get("BIKEBOT_COMPILE")
    try:
        for label, kw in scenarios.items():
            whipple, kinematic = WhippleConfig(**kw, **common), SimulationConfig(**kw, **common)
            _timed(whipple, "auto")  # compile or load from the cache
            times = {"compiled": [], "generic": [], "kinematic": []}
            for _ in range(args.repeat):
                t, fast = _timed(whipple, "auto")
                times["compiled"].append(t)
                t, slow = _timed(whipple, "off")
                times["generic"].append(t)
                times["kinematic"].append(_timed(kinematic, "auto")[0])
            med = {k: statistics.median(v) for k, v in times.items()}
            names = whipple.series_names()["state"]
            a = np.vstack([fast.get(n) for n in names])
            b = np.vstack([slow.get(n) for n in names])
            diff = float(np.max(np.abs(a - b))) if a.shape == b.shape else float("nan")
            print(
                f"{label}, {args.duration:g} s, {args.repeat} repeats: CPU s per run compiled "
                f"{med['compiled']:.3f}, generic {med['generic']:.3f}, kinematic {med['kinematic']:.3f}; "
                f"generic / compiled {med['generic'] / med['compiled']:.1f}, "
                f"compiled / kinematic {med['compiled'] / med['kinematic']:.1f}; "
                f"max |state compiled - generic| {diff:.1e}"
            )
    finally:
        if before is None:
            os.environ.pop("BIKEBOT_COMPILE", None)
        else:
            os.environ["BIKEBOT_COMPILE"] = before
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

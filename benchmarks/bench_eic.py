"""Benchmark (not a test): real-time factor of a 60 s "8" run with the EIC
controller at 100 Hz, and the time per controller update.

    .venv/bin/python benchmarks/bench_eic.py [--duration 60] [--repeat 200]

Prints figures; asserts nothing.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from bikebot_drake.controllers.eic_laws import EicGains, eic_control
from bikebot_drake.loop.run import run
from bikebot_drake.params import BikebotParams
from bikebot_drake.simulation import SimulationConfig


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--repeat", type=int, default=200)
    args = ap.parse_args(argv)

    for sensors in ("ideal", "paper"):
        cfg = SimulationConfig(
            scenario="figure8", radius=6.0, speed=2.1, duration=args.duration, sensors=sensors
        )
        r = run(config=cfg)
        m = r.metrics
        print(
            f'"8" R = 6 m, v = 2.1 m/s, {args.duration:g} s, 100 Hz, {sensors} sensors: '
            f"wall {m['wall_time_s']:.2f} s, real-time factor {m['real_time_factor']:.1f} ({m['end_cause']})"
        )

    p, g = BikebotParams(), EicGains()
    cfg = SimulationConfig(scenario="figure8", radius=6.0, speed=2.1)
    x = cfg.initial_state()
    ref = cfg.trajectory().reference_vector(0.0)
    guess = float(x[6])
    times = []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        eic_control(p, g, x, ref, guess=guess)
        times.append(time.perf_counter() - t0)
    print(
        f"eic_control (3 BEM solves, warm start): median {1e3 * statistics.median(times):.3f} ms, "
        f"p90 {1e3 * float(np.percentile(times, 90)):.3f} ms per update over {args.repeat} calls"
    )


if __name__ == "__main__":
    main()

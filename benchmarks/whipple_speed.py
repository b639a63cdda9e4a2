"""Benchmark (not a test): CPU time of Whipple closed-loop runs, three paths
of the Whipple plant and servo timed in one process, runs interleaved:

    python benchmarks/whipple_speed.py [--duration 3] [--repeat 2]

- "before": the generic numpy path with the dependent speeds taken from the
  whole generated ``mass_forcing`` (mass matrix and forcing) as before the
  generated ``velocity_constraints`` existed (restated here as the baseline);
- "generic": the generic numpy path (the Whipple's compiled functions off);
- "compiled": the plant's dynamics, its derived output and the servo law
  traced and compiled (bikebot_drake._compile), the default;
- "kinematic": the riderless plant on the same scenario.

The laws, trajectory and supervisor run as usual (their own compiled paths
on) in all four. Prints CPU seconds per run (median over the repeats), the
ratios, and the largest state difference of "compiled" and "before" against
"generic"; asserts nothing. The compiled functions are traced and compiled
(or loaded from numba's cache) before the timing.
"""

from __future__ import annotations

import argparse
import contextlib
import statistics
import time

import numpy as np

from bikebot_drake.controllers import steer_servo
from bikebot_drake.loop.run import run
from bikebot_drake.params import BikebotParams
from bikebot_drake.plant import whipple
from bikebot_drake.plant import whipple_generated as gen
from bikebot_drake.simulation import SimulationConfig
from bikebot_drake.whipple_simulation import WhippleConfig

GYRO = BikebotParams().replace(omega_s=314.16)  # docs/whipple.md's gyro setting


def _dependent_speeds_before(k, q, u_ind):
    """The dependent speeds as computed before: M's bottom rows from the
    whole mass_forcing (at zero dependent speeds and inputs)."""
    zero = {n: 0 * u_ind[0] for n in whipple.gen_speed_names()}
    zero.update(dict(zip(("roll_rate", "wheel_rate", "steer_rate"), u_ind, strict=True)))
    M, _ = gen.mass_forcing(k, q, zero, {"rear_torque": 0, "steer_torque": 0, "pivot_rate": 0})
    a = [[M[3 + i, 3 + j] for j in range(3)] for i in range(3)]
    rhs = [-sum(M[3 + i, j] * u_ind[j] for j in range(3)) for i in range(3)]
    return whipple._solve3(a, rhs)


@contextlib.contextmanager
def _path(name):
    """Select the Whipple path ("compiled", "generic", "before")."""
    saved = (
        whipple.WhippleModel.compiled_dynamics,
        whipple.WhippleModel.derived,
        steer_servo.WhippleServoLaw._compiled,
        whipple.dependent_speeds,
    )
    if name != "compiled":
        whipple.WhippleModel.compiled_dynamics = lambda self: None
        whipple.WhippleModel.derived = whipple.WhippleModel._derived
        steer_servo.WhippleServoLaw._compiled = lambda self: False
    if name == "before":
        whipple.dependent_speeds = _dependent_speeds_before
    try:
        yield
    finally:
        (
            whipple.WhippleModel.compiled_dynamics,
            whipple.WhippleModel.derived,
            steer_servo.WhippleServoLaw._compiled,
            whipple.dependent_speeds,
        ) = saved


def _timed(config, path="compiled"):
    with _path(path):
        t = time.process_time()
        r = run(config=config)
        return time.process_time() - t, r


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=3.0, help="s simulated per run")
    ap.add_argument("--repeat", type=int, default=2)
    args = ap.parse_args(argv)
    common = {"duration": args.duration, "transient": min(1.0, args.duration / 2)}
    scenarios = {
        "circle C": {"scenario": "circle", "radius": 6.0, "speed": 2.1},
        "figure8 Cbar": {"scenario": "figure8", "radius": 6.0, "speed": 2.1, "controller": "Cbar"},
        "stationary": {"scenario": "stationary", "params": GYRO},
    }
    paths = ("compiled", "generic", "before")
    for label, kw in scenarios.items():
        config, kinematic = WhippleConfig(**kw, **common), SimulationConfig(**kw, **common)
        _timed(config)  # compile or load from the cache
        times = {p: [] for p in (*paths, "kinematic")}
        results = {}
        for _ in range(args.repeat):
            for p in paths:
                t, results[p] = _timed(config, p)
                times[p].append(t)
            times["kinematic"].append(_timed(kinematic)[0])
        med = {k: statistics.median(v) for k, v in times.items()}
        states = {
            p: np.vstack([r.get(n) for n in config.series_names()["state"]]) for p, r in results.items()
        }
        diff = {p: float(np.max(np.abs(states[p] - states["generic"]))) for p in ("compiled", "before")}
        print(
            f"{label}, {args.duration:g} s, median of {args.repeat}: CPU s per run "
            + ", ".join(f"{p} {med[p]:.3f}" for p in times)
            + f"; before / compiled {med['before'] / med['compiled']:.1f}, "
            f"before / generic {med['before'] / med['generic']:.2f}, "
            f"compiled / kinematic {med['compiled'] / med['kinematic']:.1f}; max |state - generic's| "
            f"compiled {diff['compiled']:.1e}, before {diff['before']:.1e}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

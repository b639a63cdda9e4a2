"""Benchmark (not a test): where the CPU of the 60 s "8" goes, outside the
compiled equations (issue 12, docs/performance.md).

    PYTHONPATH=$PWD .venv/bin/python benchmarks/bench_glue.py [--parts callbacks,steps,blas]

- ``callbacks``: the R = 6 m "8" at 2.1 m/s with paper-like sensors, each
  Python callback Drake makes (plant derivative, controller update, held
  output ports, sensors, reference, monitor) and the run's metrics wrapped
  by ``time.process_time``, in ms of CPU per simulated second; "rest" is
  the run's CPU outside them (Drake's stepping, events, loggers, the
  diagram's build). The wrappers add about 1 us a call, so the parts are
  above an unwrapped run's.
- ``steps``: the same run (20 s) with ideal and with paper-like sensors:
  Drake's integrator statistics (steps, derivative evaluations, steps
  shrunk by the error control) and the steps per controller period, the
  steps shorter than 0.1 ms among them.
- ``blas``: the CPU of one call of a few small linear-algebra functions and
  the CPU the process spends in the 0.3 s after it while its main thread
  sleeps (OpenBLAS worker threads spinning): run with and without
  OPENBLAS_NUM_THREADS=1 to see the threads' share.

CPU process times; the machine's other load inflates them too, so compare
checkouts by running this with PYTHONPATH on each, alternating. Prints
figures; asserts nothing.
"""

from __future__ import annotations

import argparse
import collections
import time
import warnings

import numpy as np


def _config(duration: float, sensors: str = "paper"):
    from bikebot_drake.simulation import SimulationConfig

    return SimulationConfig(scenario="figure8", radius=6.0, speed=2.1, duration=duration, sensors=sensors)


def part_callbacks(duration: float) -> None:
    from pydrake.systems.analysis import Simulator

    from bikebot_drake.controllers.law import SampledLaw_
    from bikebot_drake.loop.run import run
    from bikebot_drake.plant.model import PlantSystem_
    from bikebot_drake.sensors import Sensors
    from bikebot_drake.simulation import SimulationConfig
    from bikebot_drake.trajectories.source import TrajectorySource

    cpu, calls = collections.defaultdict(float), collections.Counter()

    def timed(fn, key):
        def wrapper(*args, **kwargs):
            t0 = time.process_time()
            try:
                return fn(*args, **kwargs)
            finally:
                cpu[key] += time.process_time() - t0
                calls[key] += 1

        return wrapper

    # before the systems are built: they register their bound methods as callbacks
    # the held output ports' calc functions, as SampledLaw_ declares them (since 2026-12-15
    # the float ports no longer call _held, so they are wrapped where they are declared)
    declare = SampledLaw_[float].DeclareVectorOutputPort

    def declare_timed(self, name, size, calc, *args, **kwargs):
        return declare(self, name, size, timed(calc, "held output ports"), *args, **kwargs)

    SampledLaw_[float].DeclareVectorOutputPort = declare_timed
    for cls, name, key in (
        (PlantSystem_[float], "DoCalcTimeDerivatives", "plant derivative"),
        (SampledLaw_[float], "_update", "controller update"),
        (Sensors, "_update", "sensors"),
        (TrajectorySource, "_calc", "reference"),
        (SimulationConfig, "metrics", "metrics (once a run)"),
    ):
        setattr(cls, name, timed(getattr(cls, name), key))
    set_monitor = Simulator.set_monitor
    Simulator.set_monitor = lambda self, monitor: set_monitor(self, timed(monitor, "monitor"))
    cfg = _config(duration)
    run(config=cfg.replace(duration=0.05))  # numba's cache, first calls
    cpu.clear()
    calls.clear()
    t0 = time.process_time()
    run(config=cfg)
    total = time.process_time() - t0
    print(f'-- the "8", {duration:g} s, paper-like sensors: ms of CPU per simulated second')
    for key in cpu:
        print(
            f"{key:22s} {cpu[key] / duration * 1e3:6.2f} ms  ({calls[key] / duration:5.0f} calls/s, "
            f"{cpu[key] / calls[key] * 1e6:8.1f} us a call)"
        )
    print(f"{'rest':22s} {(total - sum(cpu.values())) / duration * 1e3:6.2f} ms")
    print(
        f"total {total:.3f} s CPU, {total / duration * 1e3:.2f} ms per simulated second, "
        f"RTF {duration / total:.1f}"
    )


def part_steps(duration: float) -> None:
    from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
    from pydrake.systems.framework import EventStatus

    from bikebot_drake.loop.build import build_diagram

    print(f'-- the "8", {duration:g} s: integrator steps')
    for sensors in ("ideal", "paper"):
        cfg = _config(duration, sensors)
        diagram, _ = build_diagram(cfg)
        sim = Simulator(diagram)
        ApplySimulatorConfig(cfg.integrator.simulator_config(cfg.period), sim)
        times = []
        sim.set_monitor(lambda c, times=times: (times.append(c.get_time()), EventStatus.Succeeded())[1])
        sim.Initialize()
        sim.AdvanceTo(duration)
        ig = sim.get_integrator()
        t = np.array(times)
        ends, h = t[1:][np.diff(t) > 0], np.diff(t)[np.diff(t) > 0]
        per_period = np.bincount(np.floor(ends / cfg.period - 1e-9).astype(int))
        print(
            f"{sensors}: {type(ig).__name__}, accuracy {cfg.integrator.accuracy:g}, max step "
            f"{cfg.period:g} s; {ig.get_num_steps_taken()} steps, "
            f"{ig.get_num_derivative_evaluations()} derivatives, "
            f"{ig.get_num_step_shrinkages_from_error_control()} steps shrunk by the error control; "
            f"steps per period {per_period.mean():.2f} (periods with 1, 2, 3+ steps: "
            f"{(per_period == 1).sum()}, {(per_period == 2).sum()}, {(per_period >= 3).sum()}); "
            f"steps < 0.1 ms: {(h < 1e-4).sum()}; median step {np.median(h) * 1e3:.2f} ms"
        )


def part_blas() -> None:
    import scipy.linalg as sl

    from bikebot_drake.analysis import theorem1
    from bikebot_drake.controllers.eic_laws import EicGains

    A = theorem1.error_system(EicGains())[0]
    B = np.eye(6) + 0.01 * A
    cases = {
        "scipy.linalg.expm (6x6)": lambda: sl.expm(A * 0.01),
        "scipy.linalg.solve (6x6)": lambda: sl.solve(B, B),
        "numpy.linalg.solve (6x6)": lambda: np.linalg.solve(B, B),
    }
    if hasattr(theorem1, "_expm"):  # since 2026-12-15
        cases["theorem1._expm (6x6)"] = lambda: theorem1._expm(A * 0.01)
    print("-- one call, then 0.3 s asleep (ms CPU of the process)")
    for name, fn in cases.items():
        time.sleep(0.4)
        t0 = time.process_time()
        fn()
        t1 = time.process_time()
        time.sleep(0.3)
        t2 = time.process_time()
        print(f"{name}: the call {1e3 * (t1 - t0):.2f} ms, asleep after it {1e3 * (t2 - t1):.1f} ms")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--parts", default="callbacks,steps,blas", help="comma-separated: callbacks, steps, blas")
    ap.add_argument("--duration", type=float, default=60.0, help="s simulated in callbacks (steps: a third)")
    args = ap.parse_args(argv)
    parts = args.parts.split(",")
    unknown = sorted(set(parts) - {"callbacks", "steps", "blas"})
    if unknown:
        ap.error(f"--parts: unknown part(s) {', '.join(unknown)}; choose from callbacks, steps, blas")
    if not args.duration > 0:
        ap.error(f"--duration must be > 0 s, got {args.duration}")
    warnings.simplefilter("ignore")
    if "blas" in parts:
        part_blas()
    if "steps" in parts:
        part_steps(args.duration / 3)
    if "callbacks" in parts:
        part_callbacks(args.duration)


if __name__ == "__main__":
    main()

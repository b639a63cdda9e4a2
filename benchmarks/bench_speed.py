"""Benchmark (not a test) of the compiled float path (issue 12).

    PYTHONPATH=. .venv/bin/python benchmarks/bench_speed.py [--duration 60] [--repeat 2000]

Times, in one run, each figure with the compiled path (BIKEBOT_COMPILE=auto)
and with the generic numpy path (BIKEBOT_COMPILE=off), interleaved, and
prints both and their ratio:

1. one plant derivative called from Drake (BikebotPlant.CalcTimeDerivatives);
2. one controller update (EicLaw on float inputs: the "8"'s first sample);
3. the R = 6 m "8" at 2.1 m/s with paper-like sensors (real-time factor);
4. the baseline of issue 12: a plain numpy scalar loop of the same closed
   loop with ideal sensors (100 Hz hold, 10 RK4 substeps per period), which
   calls the package's equation functions (eq.plant_dynamics, eic_control)
   directly, without Drake; the "8"'s CPU time is given as a ratio to it.

CPU times are process times (the machine's other load does not count);
medians over the repeats. Prints figures; asserts nothing.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import os
import statistics
import time
import warnings

import numpy as np


def _with_backend(backend: str, fn):
    old = os.environ.get("BIKEBOT_COMPILE")
    os.environ["BIKEBOT_COMPILE"] = backend
    try:
        return fn()
    finally:
        if old is None:
            os.environ.pop("BIKEBOT_COMPILE")
        else:
            os.environ["BIKEBOT_COMPILE"] = old


def _per_call(fn, repeat: int) -> float:
    """Median CPU seconds per call over 5 batches of ``repeat`` calls."""
    fn()  # compile, fill caches
    batches = []
    for _ in range(5):
        t0 = time.process_time()
        for _ in range(repeat):
            fn()
        batches.append((time.process_time() - t0) / repeat)
    return statistics.median(batches)


def plant_derivative(repeat: int) -> float:
    from bikebot_drake.plant.bikebot import BikebotPlant
    from bikebot_drake.simulation import SimulationConfig

    x0 = SimulationConfig(scenario="figure8", radius=6.0, speed=2.1).initial_state()
    plant = BikebotPlant()
    context = plant.CreateDefaultContext()
    context.SetContinuousState(x0)
    plant.get_input_port(0).FixValue(context, [0.1, -0.2, 0.0])
    derivatives = plant.AllocateTimeDerivatives()
    return _per_call(lambda: plant.CalcTimeDerivatives(context, derivatives), repeat)


def controller_update(repeat: int) -> float:
    from bikebot_drake.controllers.eic import EicLaw
    from bikebot_drake.simulation import SimulationConfig

    cfg = SimulationConfig(scenario="figure8", radius=6.0, speed=2.1)
    x0 = cfg.initial_state()
    inputs = {"state": x0, "reference": cfg.trajectory().reference_vector(0.0)}
    law = EicLaw()
    memory = np.array([x0[6], 1.0])  # warm, as every sample after the first
    return _per_call(lambda: law(0.0, inputs, memory), repeat)


def controller_update_flat(repeat: int) -> float:
    """controller_update through ``EicLaw.held_sample``, the flat float
    sample SampledLaw_ holds in a Drake run (since 2026-12-15)."""
    from bikebot_drake.controllers.eic import EicLaw
    from bikebot_drake.simulation import SimulationConfig

    cfg = SimulationConfig(scenario="figure8", radius=6.0, speed=2.1)
    x0 = cfg.initial_state()
    inputs = {"state": x0, "reference": cfg.trajectory().reference_vector(0.0)}
    law = EicLaw()
    if not hasattr(law, "held_sample"):  # a checkout before it
        return float("nan")
    memory = np.array([x0[6], 1.0])
    return _per_call(lambda: law.held_sample(0.0, inputs, memory), repeat)


def controller_update_python_newton(repeat: int) -> float:
    """controller_update with the BEM Newton loop run in Python on floats
    (the law's compiled loop switched off; before 2026-12-15 the only way)."""
    from bikebot_drake.controllers.eic import EicLaw
    from bikebot_drake.simulation import SimulationConfig

    cfg = SimulationConfig(scenario="figure8", radius=6.0, speed=2.1)
    x0 = cfg.initial_state()
    inputs = {"state": x0, "reference": cfg.trajectory().reference_vector(0.0)}
    law = EicLaw()
    memory = np.array([x0[6], 1.0])
    law(0.0, inputs, memory)  # builds law._compiled
    law._compiled.newton = None
    return _per_call(lambda: law(0.0, inputs, memory), repeat)


def part_generic(repeat: int) -> None:
    """The generic (numpy) path, where ``_math.where`` and ``stack`` are
    called per operation: one GyroLaw.control on a 300-wide batch (the
    gyro certificate's field) and the generic RoA batch of the gyro (41 x 41,
    2 s). Run with PYTHONPATH at another commit for a before/after."""
    from bikebot_drake.analysis import roa

    law, inputs = _gyro_inputs()
    rng = np.random.default_rng(0)
    n = 300
    x = np.repeat(inputs["state"][:, None], n, axis=1) + rng.normal(0, 0.02, (9, n))
    ref = np.repeat(inputs["reference"][:, None], n, axis=1)
    ctl = law.control
    eic_u, eic_d = np.zeros((3, n)), np.zeros((len(inputs["eic_diagnostics"]), n))
    mode = np.zeros(n)  # STATIONARY
    zeros = np.zeros(n)
    per = _per_call(lambda: ctl(x, ref, eic_u, eic_d, mode, zeros, zeros, zeros), max(repeat // 10, 5))
    cfg = roa.RoaConfig(speed=0.0, controller="gyro", grid=41, horizon=2.0)
    x0 = roa.initial_states(cfg, *cfg.grid_states())
    t0 = time.process_time()
    roa.simulate_batch(cfg, x0, compiled=False)
    batch = time.process_time() - t0
    print(
        f"generic: GyroLaw.control on {n} states {per * 1e6:.0f} us; gyro RoA batch 41x41, 2 s: {batch:.2f} s"
    )


def _gyro_inputs():
    """A GyroLaw (the demo's flywheel, C-bar) and the float inputs of one
    stationary sample: released at 2 deg, the pivot off centre."""
    from bikebot_drake.controllers.eic_laws import DIAGNOSTIC_NAMES
    from bikebot_drake.controllers.gyro import GyroLaw
    from bikebot_drake.params import BikebotParams
    from bikebot_drake.simulation import SimulationConfig

    params = BikebotParams().replace(omega_s=2 * BikebotParams().omega_s)
    cfg = SimulationConfig(scenario="stationary", params=params)
    x0 = cfg.initial_state()
    x0[8] = 0.05
    inputs = {
        "state": x0,
        "reference": cfg.trajectory().reference_vector(0.5),
        "eic_actuation": np.zeros(3),
        "eic_diagnostics": np.zeros(len(DIAGNOSTIC_NAMES)),
        "mode": np.array([0.0, 0.0, 0.0]),
    }
    return GyroLaw(params=params, moving_law="Cbar"), inputs


def gyro_update(repeat: int) -> float:
    """CPU s of one GyroLaw sample on float inputs (the stationary mode)."""
    law, inputs = _gyro_inputs()
    memory = np.array([0.01])
    return _per_call(lambda: law(0.5, inputs, memory), repeat)


def supervisor_update(repeat: int, compiled: bool = True) -> float:
    """CPU s of one SupervisorLaw sample on float inputs (the stationary
    mode at rest, no switch), compiled or generic (the generic one with the
    law's compiled function switched off, so that only the law differs)."""
    from bikebot_drake.controllers.supervisor import SupervisorLaw

    law, inputs = SupervisorLaw(), {"state": _gyro_inputs()[1]["state"]}
    if not compiled:
        law._compiled = False  # the generic step on this law only
    memory = law.initial_memory()
    return _per_call(lambda: law(0.5, inputs, memory), repeat)


def part_supervisor(n_law: int) -> None:
    """The supervisor's update compiled and generic, in the same run."""
    fast, slow = supervisor_update(n_law) * 1e6, supervisor_update(n_law, compiled=False) * 1e6
    print(
        f"supervisor update (SupervisorLaw, float): compiled {fast:.2f} us, generic {slow:.2f} us, "
        f"generic/compiled {slow / fast:.1f}x"
    )


def gyro_scenario(scenario: str, repeats: int = 2) -> tuple[float, float]:
    """(CPU s, real-time factor by CPU, the faster of ``repeats`` runs) of
    ``bikebot simulate --scenario stationary`` (8 s) or a switching run (the
    line's speed profile at 2 m/s), on the demo's flywheel."""
    from bikebot_drake.loop.run import run
    from bikebot_drake.params import BikebotParams
    from bikebot_drake.simulation import SimulationConfig

    params = BikebotParams().replace(omega_s=2 * BikebotParams().omega_s)
    extra = {"duration": 8.0} if scenario == "stationary" else {"speed": 2.0}
    cfg = SimulationConfig(scenario=scenario, params=params, **extra)
    run(config=cfg.replace(scenario="stationary", duration=0.05))  # compile, fill caches
    best = None
    for _ in range(repeats):
        t0 = time.process_time()
        r = run(config=cfg)
        cpu = time.process_time() - t0
        best = cpu if best is None else min(best, cpu)
    return best, r.metrics["sim_time_s"] / best


def figure8(duration: float) -> tuple[float, float]:
    """(CPU s, real-time factor by CPU) of the "8" with paper-like sensors."""
    from bikebot_drake.loop.run import run
    from bikebot_drake.simulation import SimulationConfig

    cfg = SimulationConfig(scenario="figure8", radius=6.0, speed=2.1, duration=duration, sensors="paper")
    run(config=cfg.replace(duration=0.05))  # compile, fill caches
    t0 = time.process_time()
    r = run(config=cfg)
    cpu = time.process_time() - t0
    assert r.metrics["end_cause"] == "duration reached", r.metrics["end_cause"]
    return cpu, duration / cpu


def plain_loop(duration: float) -> float:
    """CPU s of the plain numpy loop: 100 Hz EIC hold, 10 RK4 substeps."""
    from bikebot_drake.controllers.eic_laws import EicGains, eic_control
    from bikebot_drake.params import BikebotParams
    from bikebot_drake.plant import equations as eq
    from bikebot_drake.simulation import SimulationConfig

    p, g = BikebotParams(), EicGains()
    cfg = SimulationConfig(scenario="figure8", radius=6.0, speed=2.1)
    traj = cfg.trajectory()
    x = cfg.initial_state().astype(float)
    period, sub = 0.01, 10
    h = period / sub
    guess = None
    t0 = time.process_time()
    for k in range(round(duration / period)):
        t = k * period
        u, d = eic_control(p, g, x, traj.reference_vector(t), guess=guess, time=t)
        guess = d["roll_e"]
        for _ in range(sub):
            k1 = eq.plant_dynamics(p, x, u)
            k2 = eq.plant_dynamics(p, x + 0.5 * h * k1, u)
            k3 = eq.plant_dynamics(p, x + 0.5 * h * k2, u)
            k4 = eq.plant_dynamics(p, x + h * k3, u)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return time.process_time() - t0


def part_gyro(n_law: int) -> None:
    """The gyro law's update compiled and generic (the generic one with the
    law's compiled function switched off, so that only the law differs),
    the supervisor's (both), and the CPU real-time factor of the
    stationary and switching runs (run with PYTHONPATH at another commit
    for the before/after: there the gyro law is generic)."""

    def generic_gyro():
        law, inputs = _gyro_inputs()
        law._compiled = False  # the generic control on this law only
        memory = np.array([0.01])
        return _per_call(lambda: law(0.5, inputs, memory), n_law)

    fast, slow = gyro_update(n_law) * 1e6, generic_gyro() * 1e6
    print(
        f"controller update (GyroLaw, float, stationary): compiled {fast:.2f} us, generic {slow:.2f} us, "
        f"generic/compiled {slow / fast:.1f}x; target <= 50 us (compiled is {fast / 50:.2f}x the target)"
    )
    part_supervisor(n_law)
    for scenario in ("stationary", "switching"):
        cpu, rtf = gyro_scenario(scenario)
        print(f"{scenario} (demo flywheel): RTF {rtf:.1f} by CPU ({cpu:.2f} s CPU, the faster of 2 runs)")


def reference_sample(repeat: int, compiled: bool = True) -> float:
    """CPU s of one TrajectorySource output of the switching run's speed
    profile (in its ramp up), compiled or generic (the source's compiled
    function switched off)."""
    from bikebot_drake.trajectories import SpeedProfileLine, TrajectorySource

    source = TrajectorySource(SpeedProfileLine(speed=2.0))
    context = source.CreateDefaultContext()
    port = source.get_output_port()
    if not compiled:
        source._fast = False  # the generic reference_vector on this source only
    times = itertools.cycle(np.linspace(15.0, 21.0, 997))

    def sample():
        context.SetTime(next(times))  # a new time: the port's cache is out of date
        port.Eval(context)

    return _per_call(sample, repeat)


def part_reference(n_law: int) -> None:
    """The speed profile's reference sample compiled and generic, and the
    switching run (demo flywheel, 57 s) with the profile compiled and with
    it generic (``SpeedProfileLine.compiles`` off), in the same run. With
    PYTHONPATH at a commit where the profile does not compile, both are the
    generic profile of that commit."""
    from bikebot_drake.trajectories import SpeedProfileLine

    fast, slow = reference_sample(n_law) * 1e6, reference_sample(n_law, compiled=False) * 1e6
    print(
        f"reference sample (SpeedProfileLine, TrajectorySource): compiled {fast:.2f} us, "
        f"generic {slow:.2f} us, generic/compiled {slow / fast:.1f}x"
    )
    cpu_fast, rtf_fast = gyro_scenario("switching")
    compiles = SpeedProfileLine.compiles
    SpeedProfileLine.compiles = False
    try:
        cpu_slow, rtf_slow = gyro_scenario("switching")
    finally:
        SpeedProfileLine.compiles = compiles
    print(
        f"switching (demo flywheel, 57 s): profile compiled RTF {rtf_fast:.1f} by CPU ({cpu_fast:.2f} s), "
        f"profile generic RTF {rtf_slow:.1f} ({cpu_slow:.2f} s), generic/compiled {cpu_slow / cpu_fast:.2f}x "
        "(each the faster of 2 runs)"
    )


def part_rider(n_law: int) -> None:
    """The rider's EIC law update compiled and generic (the generic one
    with the law's compiled function switched off) at the first sample of
    the rider run (warm start from the state's roll and trunk), and the CPU
    real-time factor of the rider run with the Eq. (10) trunk (10 s)."""
    from bikebot_drake.loop.run import run
    from bikebot_drake.rider.eic import RiderEicLaw
    from bikebot_drake.rider.scenarios import RiderConfig

    cfg = RiderConfig(duration=10.0, trunk="eic", transient=2.0)
    run(config=dataclasses.replace(cfg, duration=0.05))  # compile, fill caches
    x0 = cfg.initial_state().astype(float)
    ref = np.asarray(cfg.trajectory().reference_vector(0.0), float)
    inputs = {"state": x0, "reference": ref, "trunk_torque": np.zeros(1)}
    cold = np.array([x0[6], x0[9], 1.0])

    def update(compiled):
        law = RiderEicLaw(params=cfg.params)
        if not compiled:
            law._compiled = False  # the generic law on this law only
        memory = law(0.0, inputs, cold)[1]  # warm: the root, as every sample after the first
        return _per_call(lambda: law(0.0, inputs, memory), n_law)

    fast, slow = update(True) * 1e6, update(False) * 1e6
    print(
        f"controller update (RiderEicLaw, float): compiled {fast:.2f} us, generic {slow:.2f} us, "
        f"generic/compiled {slow / fast:.1f}x; target <= 50 us (compiled is {fast / 50:.2f}x the target)"
    )
    from bikebot_drake.rider.plant import RiderModel

    def best_run():
        best = None
        for _ in range(2):
            t0 = time.process_time()
            run(config=cfg)
            cpu = time.process_time() - t0
            best = cpu if best is None else min(best, cpu)
        return best

    best = best_run()
    compiles = RiderModel.compiles
    RiderModel.compiles = False  # the rider's plant generic, the rest as it is
    try:
        generic_plant = best_run()
    finally:
        RiderModel.compiles = compiles
    print(
        f"rider run (Eq. 10 trunk, 10 s): RTF {10.0 / best:.1f} by CPU ({best:.2f} s CPU, "
        f"the faster of 2 runs); with the rider's plant generic {generic_plant:.2f} s CPU "
        f"(ratio {generic_plant / best:.2f}x)"
    )


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0, help="s simulated in the '8' runs")
    ap.add_argument("--repeat", type=int, default=2000, help="calls per batch in the per-call timings")
    ap.add_argument(
        "--parts",
        default="eic,gyro,rider,figure8",
        help="comma-separated: eic (plant derivative, EIC update), gyro (gyro and supervisor "
        "updates, the stationary and switching runs' RTF), supervisor (its update alone), "
        "rider (its EIC update, its run's RTF), reference (the speed profile's sample and the "
        "switching run, the profile compiled and generic), generic (a batched GyroLaw.control and "
        "the gyro's generic RoA batch), "
        "figure8 (the '8' and the plain loop)",
    )
    args = ap.parse_args(argv)
    parts = args.parts.split(",")
    warnings.simplefilter("ignore")
    from bikebot_drake import _compile

    print(f"compiled backend: {_compile.backend()}; CPU (process) times, medians of 5 batches")
    n_law = max(args.repeat // 10, 20)
    if "gyro" in parts:
        part_gyro(n_law)
    elif "supervisor" in parts:
        part_supervisor(n_law)
    if "rider" in parts:
        part_rider(n_law)
    if "reference" in parts:
        part_reference(n_law)
    if "generic" in parts:
        part_generic(n_law)
    if "eic" not in parts:
        rows = []
    else:
        rows = [
            ("plant derivative from Drake", lambda: plant_derivative(args.repeat), 1e6, "us", 10.0),
            ("controller update (EicLaw, float)", lambda: controller_update(n_law), 1e6, "us", 50.0),
        ]
        fast = _with_backend("auto", lambda: controller_update(n_law))
        loop = _with_backend("auto", lambda: controller_update_python_newton(n_law))
        flat = _with_backend("auto", lambda: controller_update_flat(n_law))
        print(
            f"controller update (EicLaw, float): Newton loop compiled {fast * 1e6:.2f} us, "
            f"in Python {loop * 1e6:.2f} us, ratio {loop / fast:.2f}x; "
            f"the flat sample a Drake run holds (held_sample) {flat * 1e6:.2f} us"
        )
    for name, fn, scale, unit, target in rows:
        fast = _with_backend("auto", fn) * scale
        slow = _with_backend("off", fn) * scale
        print(
            f"{name}: compiled {fast:.2f} {unit}, generic {slow:.2f} {unit}, "
            f"generic/compiled {slow / fast:.1f}x; target <= {target:g} {unit} "
            f"(compiled is {fast / target:.2f}x the target)"
        )
    if "figure8" not in parts:
        return
    cpu_fast, rtf_fast = _with_backend("auto", lambda: figure8(args.duration))
    cpu_slow, rtf_slow = _with_backend("off", lambda: figure8(args.duration))
    cpu_plain = plain_loop(args.duration)
    print(
        f'"8" R = 6 m, 2.1 m/s, {args.duration:g} s, paper-like sensors: compiled RTF {rtf_fast:.1f} '
        f"({cpu_fast:.2f} s CPU), generic RTF {rtf_slow:.1f} ({cpu_slow:.2f} s CPU), "
        f"generic/compiled {cpu_slow / cpu_fast:.1f}x; target RTF >= 80 "
        f"(compiled reaches {rtf_fast / 80:.2f}x of it)"
    )
    print(
        f"plain numpy loop (ideal sensors, no Drake): {cpu_plain:.2f} s CPU; "
        f'compiled "8" / plain loop = {cpu_fast / cpu_plain:.2f} (target <= 0.2), '
        f"generic / plain = {cpu_slow / cpu_plain:.2f}"
    )


if __name__ == "__main__":
    main()

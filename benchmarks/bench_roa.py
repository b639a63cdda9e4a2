"""Benchmark (not a test): the region-of-attraction batch, compiled and
generic, and the default study (41 x 41 grid, 16 speeds 0.2:3.2:0.2, 10 s
horizon, --check 2), each figure beside a baseline timed in the same run.

    PYTHONPATH=$PWD python benchmarks/bench_roa.py [--jobs 2] [--parts kernel,pieces,many,items,study,drake]

Parts:

- ``kernel``: CPU per element-step (one element through one RK4 step of
  the hold, with its share of the 100 Hz law) of the compiled batch
  (analysis/roa_compiled.py) and of the generic numpy batch, on the same
  41 x 41 grids (EIC at 2 m/s and 0.6 m/s, the gyro), one process, one core;
- ``pieces``: CPU per call of the kernel's compiled pieces (plant, EIC
  pieces, the Newton loop, one RK4 step with its stop checks);
- ``many``: 10^4 random releases at 2 m/s (EIC) and of the gyro, 1
  simulated second, one core, compiled against generic;
- ``items``: the kernel's CPU for each region of the study, one core;
- ``study``: the default study with --jobs workers, wall and CPU (its
  worker processes included), with and without its figures;
- ``drake``: the batch against Drake Simulator runs of the same initial
  conditions, per initial condition.

CPU times are of this process (and its children for the study); the
machine is shared, so wall times depend on the load (printed before and
after). Asserts nothing.
"""

from __future__ import annotations

import argparse
import os
import resource
import tempfile
import time

import numpy as np


def _cpu():
    s, c = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return s.ru_utime + s.ru_stime + c.ru_utime + c.ru_stime


def _element_steps(cfg, x0, deferred=False):
    """Element-steps the batch runs from x0 (the kernel counts the samples),
    and with ``deferred`` how many elements the kernel hands back to the
    generic batch."""
    from bikebot_drake.analysis import roa_compiled

    _, status, _, _, samples = roa_compiled.simulate_compiled(cfg, x0)
    n = int(samples.sum()) * cfg.substeps
    return (n, int((status == roa_compiled.DEFERRED).sum())) if deferred else n


def _timed(fn, *args, **kwargs):
    t = time.process_time()
    out = fn(*args, **kwargs)
    return out, time.process_time() - t


def part_kernel(grid: int, horizon: float, generic_horizon: float):
    from bikebot_drake.analysis import roa

    print(
        f"-- per element-step, one core ({grid}x{grid}; generic over {generic_horizon:g} s, "
        f"compiled over that and {horizon:g} s)"
    )
    for ctl, v in (("eic", 2.0), ("eic", 0.6), ("gyro", 0.0)):
        short = roa.RoaConfig(speed=v, controller=ctl, grid=grid, horizon=generic_horizon)
        x0 = roa.initial_states(short, *short.grid_states())
        roa.simulate_batch(short, x0[:, :2], compiled=True)  # compile / load the kernel
        n_short = _element_steps(short, x0)
        _, c_short = _timed(roa.simulate_batch, short, x0, compiled=True)
        _, g_short = _timed(roa.simulate_batch, short, x0, compiled=False)
        full = short.replace(horizon=horizon)
        n_full = _element_steps(full, x0)
        _, c_full = _timed(roa.simulate_batch, full, x0, compiled=True)
        cs, gs, cf = (1e6 * t / n for t, n in ((c_short, n_short), (g_short, n_short), (c_full, n_full)))
        print(
            f"{ctl} {v:g} m/s: generic {gs:.2f} us, compiled {cs:.3f} us ({n_short} element-steps) -> "
            f"{gs / cs:.1f}x; compiled over {horizon:g} s {cf:.3f} us ({n_full} element-steps, "
            f"{c_full:.2f} s CPU); target <= 1.3 us: {cf / 1.3:.2f} of it"
        )


def part_pieces(n: int = 200_000):
    """CPU per call of the kernel's pieces (EIC, 2 m/s), each called n times
    from a numba loop on inputs that change every call (so nothing is
    hoisted out of the loop)."""
    import numba

    from bikebot_drake import _compile
    from bikebot_drake.analysis import roa, roa_compiled

    cfg = roa.RoaConfig(speed=2.0)
    m, p_names = roa_compiled.kernel_module(cfg)
    pv = _compile.record_values(cfg.params, p_names)
    gv = _compile.record_values(cfg.gains, roa_compiled._gain_names())
    x = roa.initial_states(cfg, [0.05], [0.1])[:, 0].copy()
    ref = roa_compiled.reference_table(cfg, 1)[0]
    plant, root_args, at_root, newton = (
        m.RiderlessModel_dynamics,
        m.eic_root_args,
        m.eic_at_root,
        m.bem_newton_loop,
    )
    rk4_step = m._step

    @numba.njit
    def loop(which, x0, ref, gv, pv, n):
        x, out, s = x0.copy(), np.empty(9), 0.0
        u = np.array([0.1, 0.2, 0.0])
        k1, k2, k3, k4, xs = np.empty(9), np.empty(9), np.empty(9), np.empty(9), np.empty(9)
        f, v, w, ue, pw = root_args(x0, ref, gv, pv)
        root = newton(0.0, (v, w, ue, pw, pv), pv)[0]
        for i in range(n):
            for k in range(9):
                x[k] = x0[k] + 1e-9 * i
            if which == 0:
                plant(x, u, pv, out)
                s += out[7]
            elif which == 1:
                s += root_args(x, ref, gv, pv)[1]
            elif which == 2:  # from the previous sample's root, one sample (0.01 s) on
                s += newton(root + 1e-4 * (i % 3), (v + 1e-9 * i, w, ue, pw, pv), pv)[0]
            elif which == 3:
                s += at_root(x, ref, (root,), gv, pv)[1]
            else:
                rk4_step(x, u, 0.005, pv, pv[0] * 0 + 0.5, 1.5, k1, k2, k3, k4, xs)
                s += x[7]
        return s

    print(f"-- the kernel's pieces (EIC, 2 m/s; {n} calls each, one core)")
    for which, name in enumerate(
        ("plant derivative", "eic_root_args", "Newton loop (warm)", "eic_at_root", "RK4 step")
    ):
        loop(which, x, ref, gv, pv, 10)
        _, t = _timed(loop, which, x, ref, gv, pv, n)
        print(f"{name}: {1e6 * t / n:.3f} us")


def part_many(n: int):
    from bikebot_drake.analysis import roa

    print(f"-- {n} trajectories of 1 simulated second, one core")
    for ctl, v in (("eic", 2.0), ("gyro", 0.0)):
        cfg = roa.RoaConfig(speed=v, controller=ctl, horizon=1.0)
        rng = np.random.default_rng(0)
        x0 = roa.initial_states(
            cfg,
            rng.uniform(-cfg.roll_max, cfg.roll_max, n),
            rng.uniform(-cfg.roll_rate_max, cfg.roll_rate_max, n),
        )
        roa.simulate_batch(cfg, x0[:, :2], compiled=True)
        c, tc = _timed(roa.simulate_batch, cfg, x0, compiled=True)
        g, tg = _timed(roa.simulate_batch, cfg, x0, compiled=False)
        same = bool(np.array_equal(c.recovered, g.recovered) and np.array_equal(c.fell, g.fell))
        print(
            f"{ctl} {v:g} m/s: compiled {tc:.2f} s CPU, generic {tg:.2f} s CPU -> {tg / tc:.1f}x; "
            f"target <= 1 s: {tc:.2f} of it; outcomes alike: {same}; fell {int(c.fell.sum())}/{n}"
        )


def part_items(speeds_text: str, grid: int, horizon: float):
    """The kernel's CPU per item of the study, one process, one core."""
    from bikebot_drake.analysis import roa
    from bikebot_drake.analysis.roa_study import parse_speeds, study_items

    items = study_items(parse_speeds(speeds_text), grid=grid, horizon=horizon)
    print(f"-- the study's regions through the kernel, one core ({grid}x{grid}, {horizon:g} s)")
    total = steps = 0
    for cfg in items:
        x0 = roa.initial_states(cfg, *cfg.grid_states())
        roa.simulate_batch(cfg, x0[:, :1], compiled=True)
        n, deferred = _element_steps(cfg, x0, deferred=True)
        _, t = _timed(roa.simulate_batch, cfg, x0, compiled=True)
        total, steps = total + t, steps + n
        print(f"{cfg.controller} {cfg.speed:g} m/s: {t:.2f} s CPU, {n} element-steps, {deferred} deferred")
    print(f"all {len(items)}: {total:.1f} s CPU, {steps} element-steps, {1e6 * total / steps:.3f} us each")


def part_study(speeds_text: str, grid: int, horizon: float, jobs: int, check: int):
    from bikebot_drake.analysis.roa_study import parse_speeds, run_roa_study

    speeds = parse_speeds(speeds_text)
    print(
        f"-- the study: --speeds {speeds_text} --grid {grid} --horizon {horizon:g} --check {check} "
        f"--jobs {jobs}"
    )
    for figures in (False, True):
        with tempfile.TemporaryDirectory() as out:
            w, c = time.perf_counter(), _cpu()
            s = run_roa_study(
                out, speeds=speeds, grid=grid, horizon=horizon, jobs=jobs, check=check, progress=False,
                figures=figures, announce=lambda *_: None,
            )  # fmt: skip
            wall, cpu = time.perf_counter() - w, _cpu() - c
        n_items = sum(r["eic_runnable"] for r in s["speeds"]) + 1
        print(
            f"figures {'on ' if figures else 'off'}: wall {wall:.1f} s, CPU {cpu:.1f} s (workers included), "
            f"{n_items} regions, {n_items * grid**2} initial conditions; v1* = {s['v1_star_mps']}, "
            f"v2* = {s['v2_star_mps']}; target <= 20 s wall on 2 cores"
        )


def part_drake(subset: int, grid: int, horizon: float):
    from bikebot_drake.analysis import roa

    cfg = roa.RoaConfig(speed=2.0, grid=grid, horizon=horizon)
    x0 = roa.initial_states(cfg, *cfg.grid_states())
    _, t_batch = _timed(lambda: roa.simulate_batch(cfg, x0))
    a = roa.agreement(cfg, subset, seed=5)
    per_ic = t_batch / x0.shape[1]
    print(
        f"-- Drake loop: {a['n']} initial conditions (EIC, 2 m/s, {horizon:g} s): "
        f"{a['drake_s_per_ic']:.2f} s each (wall); the batch {per_ic * 1e3:.3f} ms each "
        f"(CPU, {grid}x{grid}) -> "
        f"{a['drake_s_per_ic'] / per_ic:.0f}x; agreement {a['agree']}/{a['n']}"
    )


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--parts", default="kernel,pieces,many,items,study,drake")
    ap.add_argument("--subset", type=int, default=6, help="initial conditions through Drake (EIC, 2 m/s)")
    ap.add_argument("--grid", type=int, default=41)
    ap.add_argument("--horizon", type=float, default=10.0)
    ap.add_argument(
        "--generic-horizon", type=float, default=2.0, help="s, the generic batch's (slow) baseline"
    )
    ap.add_argument("--many", type=int, default=10**4)
    ap.add_argument("--speeds", default="0.2:3.2:0.2")
    ap.add_argument("--check", type=int, default=2)
    args = ap.parse_args(argv)
    parts = args.parts.split(",")
    print(f"load average before: {os.getloadavg()[0]:.2f} (2 cores)")
    if "kernel" in parts:
        part_kernel(args.grid, args.horizon, args.generic_horizon)
    if "pieces" in parts:
        part_pieces()
    if "many" in parts:
        part_many(args.many)
    if "items" in parts:
        part_items(args.speeds, args.grid, args.horizon)
    if "study" in parts:
        part_study(args.speeds, args.grid, args.horizon, args.jobs, args.check)
    if "drake" in parts:
        part_drake(args.subset, args.grid, args.horizon)
    print(f"load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()

"""The analysis commands: ``params``, ``gains``, ``linearize``, ``eigs``,
``orbit-feasibility``, ``roa``, ``study``, ``compare`` and ``campaign``."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

from bikebot_drake import config
from bikebot_drake.cli._common import (
    CliError,
    add_engine_options,
    add_params_options,
    check_transient,
    check_writable,
    figures_relative,
    params_from,
    positive,
    positive_int_type,
    save_run_config,
    write_json,
)
from bikebot_drake.params import describe

# -- params ---------------------------------------------------------------------


def add_params(sub):
    pa = sub.add_parser("params", help="print the parameter table or save it (JSON with units, or YAML)")
    pa.add_argument("--json", help="write the parameters here (.json: JSON with units; else YAML)")
    add_params_options(pa)
    return pa


def params(args) -> int:
    check_writable(args.json)
    p = params_from(args)
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        p.save(args.json)
        print(f"wrote {args.json}")
        return 0
    values = p.to_dict()
    for name, unit, doc, _ in describe():
        print(f"{name:15s} {values[name]:12.6g}  {unit:8s} {doc}")
    return 0


# -- gains ----------------------------------------------------------------------


def add_gains(sub):
    ga = sub.add_parser("gains", help="map of roll gains (a0, a1) that stabilise straight-line motion")
    ga.add_argument("--speed", type=float, default=2.1, help="m/s (default 2.1)")
    ga.add_argument("--period", type=float, default=0.01, help="controller period for the sampled map, s")
    ga.add_argument(
        "--n", type=positive_int_type("--n", 2), default=25, help="grid points per axis, >= 2 (default 25)"
    )
    ga.add_argument(
        "--out", default="out/figures", help="output folder (default out/figures; the docs use docs/figures)"
    )
    add_params_options(ga)
    return ga


def gains(args) -> int:
    import numpy as np

    from bikebot_drake.analysis.linearization import gain_stability_map, linearize_line
    from bikebot_drake.controllers import EicGains

    positive(args.period, "--period", "seconds")
    p = params_from(args)
    out = Path(args.out)
    save_run_config(out / "gain_map.config.yaml", speed=args.speed, period=args.period, n=args.n, params=p)
    a0s = np.logspace(0, 3.3, args.n)
    a1s = np.logspace(0, 2.6, args.n)
    cont = gain_stability_map(a0s, a1s, speed=args.speed, period=None, params=p)
    samp = gain_stability_map(a0s, a1s, speed=args.speed, period=args.period, params=p)
    marks = [("defaults (a0=180, a1=25)", (180, 25), "o"), ("printed (a0=25, a1=180)", (25, 180), "X")]
    # matplotlib (0.45 s) only now: a refused option exits before it (docs/performance.md)
    from bikebot_drake.viz.analysis import plot_gain_map
    from bikebot_drake.viz.common import save_figure

    fig = plot_gain_map(a0s, a1s, cont, samp, speed=args.speed, period=args.period, marks=marks)
    paths = save_figure(fig, out / "gain_map")
    for name, g in (("defaults", EicGains()), ("printed", EicGains.paper())):
        for period in (None, args.period):
            lin = linearize_line(p, g, speed=args.speed, period=period)
            eigs = ", ".join(
                f"{e.real:.3g}{e.imag:+.3g}j" for e in sorted(lin.eigenvalues, key=lambda e: e.real)
            )
            kind = "continuous" if period is None else f"{1 / period:g} Hz"
            print(f"{name:9s} {kind:10s} stable={lin.stable}: {eigs}")
    print(f"wrote {paths[0]} (also .pdf, .svg)")
    return 0


# -- linearize and eigs ---------------------------------------------------------


def _add_linear_options(li, *, period_default: str) -> None:
    li.add_argument("--gains", help="EIC gains, e.g. a0=180,a1=25,b0=3,b1=6,b2=10")
    li.add_argument("--period", default=period_default, help="controller period in s, or 'none' (continuous)")
    li.add_argument("--eps-d", type=float, help="C-bar's dead band eps_d, rad/s^2 (0: the gyro always acts)")
    li.add_argument(
        "--v-min", type=float, default=0.5, help="lowest speed C and C-bar run at, m/s (default 0.5)"
    )
    add_params_options(li)


def add_linearize(sub):
    li = sub.add_parser(
        "linearize",
        help="linearize an equilibrium (upright standstill or straight line) and print its eigenvalues",
    )
    li.add_argument("--speed", type=float, required=True, help="m/s (0: the upright standstill)")
    li.add_argument("--controller", default="C", choices=["open", "C", "Cbar", "gyro"])
    li.add_argument("--json", help="write eigenvalues, A, B, K and names/units here")
    _add_linear_options(li, period_default="none")
    return li


def add_eigs(sub):
    ei = sub.add_parser(
        "eigs",
        help="eigenvalues against speed, open and closed loop, continuous and sampled (figures, JSON, CSV)",
    )
    ei.add_argument("--speeds", default="0.2:4:0.1", help="start:stop:step in m/s (default 0.2:4:0.1)")
    ei.add_argument("--out", default="out/eigs", help="output folder (default out/eigs)")
    ei.add_argument("--quiet", action="store_true", help="no progress bar")
    ei.add_argument(
        "--model",
        default="bikebot",
        choices=["bikebot", "whipple"],
        help="bikebot: the riderless plant's loops (default); whipple: the uncontrolled Whipple bicycle",
    )
    ei.add_argument(
        "--bicycle",
        default="benchmark",
        choices=["benchmark", "bikebot"],
        help="with --model whipple: Meijaard 2007's benchmark (default) or the bikebot of Table 1",
    )
    ei.add_argument(
        "--json", help="with --model whipple: write speeds, eigenvalues, weave/capsize speeds here"
    )
    _add_linear_options(ei, period_default="0.01")
    add_engine_options(ei)
    return ei


def _whipple_eigs(args) -> int:
    from bikebot_drake.analysis import eigs as eigs_
    from bikebot_drake.analysis import whipple_eigs
    from bikebot_drake.plant.whipple import BICYCLES
    from bikebot_drake.viz.analysis import plot_whipple_eigs
    from bikebot_drake.viz.common import save_figure

    speeds = eigs_.parse_speed_range(args.speeds)
    wp = BICYCLES[args.bicycle]() if args.bicycle == "benchmark" else BICYCLES["bikebot"](params_from(args))
    sweep = whipple_eigs.eigen_sweep(params=wp, speeds=speeds)
    out = Path(args.out)
    fig_paths = save_figure(
        plot_whipple_eigs(sweep, title=f"Whipple bicycle: {args.bicycle}"), out / "whipple_eigs"
    )
    if args.json:
        write_json(args.json, json.dumps(sweep.to_json(), indent=1) + "\n")
    weave, capsize = (
        "-" if not math.isfinite(v) else f"{v:.6f} m/s"
        for v in (sweep.weave_speed_mps, sweep.capsize_speed_mps)
    )
    print(f"{args.bicycle}: weave speed {weave}, capsize speed {capsize}")
    print(f"wrote {fig_paths[0]} (also .pdf, .svg)" + (f", {args.json}" if args.json else ""))
    return 0


def _linear_inputs(args):
    from bikebot_drake.controllers import EicGains

    p = params_from(args)
    g = EicGains()
    if args.gains:
        items = [item for item in args.gains.split(",") if item.strip()]
        names = list(config.field_types(EicGains))
        for item in items:
            name, sep, _ = item.partition("=")
            if not sep or not name.strip():
                raise CliError(
                    f"--gains {args.gains!r}: expected NAME=VALUE items (a0=180,a1=25), got {item!r}"
                )
            if name.strip() not in names:
                raise CliError(f"--gains: unknown gain {name.strip()!r}; gains are {names}")
        try:
            g = config.apply_overrides(g, items)
        except ValueError as e:
            raise CliError(f"--gains {args.gains!r}: {str(e).replace('--set ', '')}") from None
    if args.eps_d is not None:
        p = p.replace(eps_d=args.eps_d)
    period = None if args.period.lower() == "none" else positive(args.period, "--period", "seconds or 'none'")
    return p, g, period


def linearize(args) -> int:
    from bikebot_drake.analysis import eigs

    check_writable(args.json)
    p, g, period = _linear_inputs(args)
    if args.speed < 0:
        raise CliError(f"--speed must be >= 0 m/s, got {args.speed:g}")
    rec = eigs.linearization_record(
        p, g, speed=args.speed, controller=args.controller, period=period, v_min=args.v_min
    )
    kind = "continuous" if period is None else f"sampled every {period:g} s"
    print(f"{args.controller} at {args.speed:g} m/s ({kind}, {rec['method']}): stable={rec['stable']}")
    print("eigenvalues (1/s): " + ", ".join(f"{re:.4g}{im:+.4g}j" for re, im in rec["eigenvalues"]))
    lr = rec["linear_range"]
    if lr["binding"]:
        roll = math.degrees(lr["roll_max_rad"][lr["binding"]])
        print(f"linear range: the {lr['binding']} limit binds at {roll:.3g} deg of initial roll")
    if args.json:
        write_json(args.json, json.dumps(rec, indent=1) + "\n")
        print(f"wrote {args.json}")
    return 0


def _stability_words(sweep, name: str, kind: str) -> str:
    """How the loop ``name`` fares over the sweep, in words: stable above a
    speed, at every speed it runs, neutral (a mode on the imaginary axis, so
    never asymptotically stable), or unstable throughout."""
    b = sweep.boundaries[name][kind]
    if b is not None:
        return f"{kind} stable above {b:.3f} m/s"
    runs = [
        (v, st, gr)
        for v, st, gr in zip(sweep.speeds, sweep.stable[name][kind], sweep.growth[name][kind], strict=True)
        if st is not None
    ]  # noqa: E501
    if not runs:
        return f"{kind}: does not run at these speeds"
    if all(st for _, st, _ in runs):
        return f"{kind} stable at every swept speed from {runs[0][0]:g} m/s"
    growth = max(gr for _, st, gr in runs if not st)
    if growth < 1e-3:
        return f"{kind} neutral (a mode with Re = 0, max Re {growth:.1e} 1/s): never asymptotically stable"
    return f"{kind} unstable at every swept speed (max Re {growth:.3g} 1/s)"


def eigs(args) -> int:
    if args.model == "whipple":
        return _whipple_eigs(args)
    if args.json:
        raise CliError("--json is for --model whipple; the riderless sweep writes its JSON into --out")
    from tqdm import tqdm

    from bikebot_drake.analysis import eigs as eigs_

    p, g, period = _linear_inputs(args)
    speeds = eigs_.parse_speed_range(args.speeds)
    if period is None:
        raise CliError("--period: eigs compares continuous and sampled loops; give a period in seconds")
    out = Path(args.out)
    speed_list = [float(v) for v in speeds]
    save_run_config(
        out / "config.yaml", speeds=speed_list, period=period, v_min=args.v_min, gains=g, params=p
    )
    with tqdm(total=2 * len(speeds) * len(eigs_.SWEEP_LOOPS), desc="eigs", disable=args.quiet) as bar:
        sweep = eigs_.eig_sweep(
            speeds, p, g, period=period, v_min=args.v_min, progress=bar.update, workers=args.workers,
            scheduler=args.scheduler, store_dir=out / "runs", fresh=args.fresh,
        )  # fmt: skip
    paths = eigs_.write_sweep(sweep, out)
    # matplotlib (0.45 s) only now: a refused option exits before it (docs/performance.md)
    from bikebot_drake.viz.analysis import plot_eig_sweep
    from bikebot_drake.viz.common import save_figure

    fig_paths = save_figure(plot_eig_sweep(sweep), out / "eigs")
    for name, kinds in sweep.boundaries.items():
        print(f"{name:10s} " + "; ".join(_stability_words(sweep, name, k) for k in kinds))
    print(f"wrote {fig_paths[0]} (also .pdf, .svg), {paths['json']}, {paths['csv']}")
    return 0


# -- orbit-feasibility ----------------------------------------------------------


def add_orbit_feasibility(sub):
    of = sub.add_parser("orbit-feasibility", help="which stationary roll orbits the gyro can hold (Eq. 21)")
    of.add_argument("--b", type=float, default=1.0, help="orbit parameter b of Eq. (30), m/s^2 (default 1)")
    of.add_argument(
        "--amplitude-deg", type=float, default=2.0, help="orbit to check, deg (default 2, Fig. 10)"
    )
    of.add_argument(
        "--out", default="out/figures", help="output folder (default out/figures; the docs use docs/figures)"
    )
    add_params_options(of)
    return of


def orbit_feasibility(args) -> int:
    from bikebot_drake.controllers.gyro_laws import (
        OrbitGains,
        max_orbit_amplitude,
        momentum_for_orbit,
        orbit_requirements,
    )

    p = params_from(args)
    g = OrbitGains(b=args.b, amplitude=math.radians(args.amplitude_deg))
    out = Path(args.out)
    save_run_config(out / "orbit_feasibility.config.yaml", orbit=g, params=p)
    H = p.I_z * p.omega_s
    A = max_orbit_amplitude(p, g)
    req = orbit_requirements(p, g)
    need = momentum_for_orbit(p, g)
    print(f"flywheel momentum I_z omega_s = {H:.3f} N m s, orbit b = {g.b:g} m/s^2")
    print(f"largest holdable roll amplitude: {math.degrees(A):.3f} deg")
    if req.feasible:
        print(
            f"orbit of {args.amplitude_deg:g} deg: feasible; "
            f"pivot up to {math.degrees(req.pivot_max):.1f} deg, "
            f"rate {req.pivot_rate_max:.2f} rad/s, acceleration {req.pivot_accel_max:.2f} rad/s^2"
        )
    else:
        print(
            f"orbit of {args.amplitude_deg:g} deg: NOT feasible (needs |sin phi_w| up to "
            f"{req.sin_pivot_max:.2f}, pivot rate {req.pivot_rate_max:.3g} rad/s)"
        )
    print(
        f"momentum needed for {args.amplitude_deg:g} deg within Eq. (21): {need:.2f} N m s "
        f"({need / H:.2f} x this flywheel; omega_s = {need / p.I_z * 60 / (2 * math.pi):.0f} rpm at this I_z)"
    )
    s50 = math.sin(math.radians(50.0))
    H50 = req.sin_pivot_max * H / s50 if math.isfinite(req.sin_pivot_max) else float("nan")
    print(f"momentum for the pivot swing of +-50 deg that Sec. 4.2 reports at this orbit: {H50:.2f} N m s")
    # matplotlib (0.45 s) only now: a refused option exits before it (docs/performance.md)
    from bikebot_drake.viz.common import save_figure
    from bikebot_drake.viz.gyro import plot_orbit_feasibility

    paths = save_figure(plot_orbit_feasibility(p, paper_amplitude=g.amplitude), out / "orbit_feasibility")
    print(f"wrote {paths[0]} (also .pdf, .svg)")
    return 0


# -- roa ------------------------------------------------------------------------


def add_roa(sub):
    ro = sub.add_parser("roa", help="regions of attraction against speed and the switching speeds v1*, v2*")
    ro.add_argument("--speeds", default="0.2:3.2:0.2", help="m/s, START:STOP:STEP or a comma list")
    ro.add_argument(
        "--grid", type=int, help="points per axis of each region (>= 3; default 41, 5 with --model whipple)"
    )
    ro.add_argument(
        "--horizon",
        type=float,
        help="s, horizon of the recovery criterion (default 10, 3 with --model whipple)",
    )
    ro.add_argument(
        "--model",
        default="bikebot",
        choices=["bikebot", "whipple"],
        help="whipple: the same laws on the Whipple bicycle, a coarse grid through the Drake diagram "
        "(+-4 deg, +-10 deg/s), beside the kinematic batch on that grid (docs/whipple.md)",
    )
    add_engine_options(ro, workers_flag="--jobs")
    ro.add_argument("--check", type=int, default=2, help="initial states per speed rerun in Drake (0: none)")
    ro.add_argument(
        "--sos",
        action="store_true",
        help="also certify each item's region by SOS (docs/roa.md, SOS certificates)",
    )
    ro.add_argument(
        "--sos-model",
        default="taylor",
        help="--sos: taylor (default: the loop's own law code as a Taylor model with a rigorous remainder, "
        "a certificate of the continuous loop) or fitted (a least-squares fit: NOT a certificate)",
    )
    ro.add_argument("--sos-samples", type=int, default=10_000, help="--sos: states simulated inside each set")
    ro.add_argument(
        "--sos-iterations",
        type=int,
        default=None,
        help="--sos: V steps of the alternation (default 0 for taylor, 1 for fitted)",
    )
    ro.add_argument(
        "--sos-seed", type=int, default=0, help="--sos: seed of the Taylor directions and samples"
    )
    ro.add_argument(
        "--sos-remainder-form",
        default="quartic",
        help="--sos taylor: the remainder's SOS term, quartic (default), quadratic or V",
    )
    ro.add_argument(
        "--sos-extra-orders",
        type=int,
        default=2,
        help="--sos taylor: bound the remainder through the Taylor polynomial of degree 3 + N (0 to 6)",
    )
    ro.add_argument(
        "--sos-level-max",
        type=float,
        default=1.0,
        help="--sos taylor: largest level of V (normalised on the Taylor cubic, 1) tried",
    )
    ro.add_argument(
        "--sos-weights",
        default="auto",
        help="--sos taylor: the remainder split per coordinate: auto (default: on with the quartic form and "
        "--sos-extra-orders >= 1), on or off",
    )
    ro.add_argument(
        "--sos-split",
        default="yaw,speed,accel,steer:1",
        help="--sos taylor: cut the interval remainder's direction box at 0 in these error coordinates, "
        "NAMES:N (N: 2N pieces each; names along, cross, yaw, speed, accel, steer, roll, roll_rate), "
        "or none (default yaw,speed,accel,steer:1, 16 pieces)",
    )
    ro.add_argument(
        "--sos-scenario",
        type=int,
        default=0,
        help="--sos fitted: states of the full-state scenario estimate (0: none)",
    )
    ro.add_argument(
        "--full-state",
        type=int,
        default=0,
        metavar="N",
        help="also estimate each region on the full state: the largest scale r of a shape at which all of N "
        "fresh states per tested level recover, with the scenario bound (docs/roa.md; 0: none)",
    )
    ro.add_argument(
        "--confidence",
        type=float,
        default=0.999,
        help="--full-state: confidence 1 - beta of the bound (default 0.999)",
    )
    ro.add_argument(
        "--full-state-shape",
        default="box",
        help="--full-state: box (default: the Taylor model's scale per coordinate) or certificate (the SOS "
        "certificate's set; needs --sos)",
    )
    ro.add_argument(
        "--full-state-max",
        type=float,
        default=None,
        help="--full-state: top of the search, a multiple of the shape (default 4 for box, 1000 for "
        "certificate)",
    )
    ro.add_argument(
        "--full-state-steps",
        type=int,
        default=10,
        help="--full-state: bisection steps below the top (default 10)",
    )
    ro.add_argument("--full-state-seed", type=int, default=0, help="--full-state: seed of the states")
    ro.add_argument("--margin-deg", type=float, default=1.0, help="v1*: roll margin on the orbit (deg)")
    ro.add_argument("--switch-roll-deg", type=float, default=0.5, help="v2*: switch state's roll box (deg)")
    ro.add_argument("--switch-rate-deg-s", type=float, default=1.0, help="v2*: its roll-rate box (deg/s)")
    ro.add_argument("--orbit-deg", type=float, default=1.0, help="stationary orbit amplitude (deg)")
    ro.add_argument("--steer-limit-deg", type=float, default=20.0, help="steering limit of tau_s (deg)")
    ro.add_argument(
        "--torque-ratio",
        type=float,
        default=1.0,
        help="v2*: tau_s / (I_z omega_s u_w^max) below which the steering's balance torque counts as "
        "negligible beside the gyro's (default 1)",
    )
    ro.add_argument("--out", default="out/roa", help="output folder (items are kept; rerun resumes)")
    ro.add_argument("--json", help="summary JSON (default OUT/roa.json)")
    add_params_options(ro)
    return ro


def roa(args) -> int:
    from bikebot_drake._io import write_atomic
    from bikebot_drake.analysis import roa_study
    from bikebot_drake.analysis.switching_speeds import SwitchCriteria

    check_writable(args.json)
    speeds = roa_study.parse_speeds(args.speeds)
    crit = SwitchCriteria(
        margin_roll=math.radians(args.margin_deg),
        switch_roll=math.radians(args.switch_roll_deg),
        switch_rate=math.radians(args.switch_rate_deg_s),
        orbit_amplitude=math.radians(args.orbit_deg),
        steer_limit=math.radians(args.steer_limit_deg),
        torque_ratio=args.torque_ratio,
    )
    p = params_from(args)
    certify = False
    if args.sos:
        from bikebot_drake.analysis.roa_study import SosSettings

        try:
            certify = SosSettings(
                model=args.sos_model, samples=args.sos_samples, iterations=args.sos_iterations,
                seed=args.sos_seed, remainder_form=args.sos_remainder_form,
                extra_orders=args.sos_extra_orders, level_max=args.sos_level_max, scenario=args.sos_scenario,
                weights=args.sos_weights, split=args.sos_split,
            )  # fmt: skip
        except ValueError as e:
            raise CliError(str(e)) from None
    full_state = None
    if args.full_state < 0:
        raise CliError(
            f"--full-state {args.full_state!r}: must be an integer >= 0 (states per level; 0: none)"
        )
    if args.full_state:
        from bikebot_drake.analysis.full_state import FullStateSettings, check_certified

        try:
            full_state = FullStateSettings(
                samples=args.full_state, confidence=args.confidence, shape=args.full_state_shape,
                r_max=args.full_state_max, steps=args.full_state_steps, seed=args.full_state_seed,
            )  # fmt: skip
            check_certified(full_state, args.sos)
        except ValueError as e:
            raise CliError(str(e)) from None
    out = Path(args.out)
    if args.model == "whipple":
        if full_state is not None:
            raise CliError("--full-state applies to --model bikebot only (the batch of the kinematic plant)")
        return _whipple_roa(args, speeds, crit, p, out)
    args.grid = 41 if args.grid is None else args.grid
    args.horizon = 10.0 if args.horizon is None else args.horizon
    save_run_config(
        out / "config.yaml", speeds=[float(v) for v in speeds], grid=args.grid, horizon=args.horizon,
        check=args.check, sos=certify.to_dict() if certify else False, criteria=crit, params=p,
        **({"full_state": full_state.to_dict()} if full_state else {}),
    )  # fmt: skip
    s = roa_study.run_roa_study(
        out, speeds=speeds, grid=args.grid, horizon=args.horizon, jobs=args.workers,
        scheduler=args.scheduler, fresh=args.fresh, check=args.check, certify=certify, criteria=crit,
        params=p, progress=sys.stderr.isatty(), full_state=full_state,
        report=(lambda line: print(line, file=sys.stderr, flush=True)) if args.sos or full_state else None,
    )  # fmt: skip
    json_path = Path(args.json or out / "roa.json")
    write_atomic(json_path, json.dumps(s, indent=2) + "\n")
    fmt = lambda v: "none" if v is None else f"{v:.2f} m/s"  # noqa: E731
    a = s["agreement"]
    alike = f"{a['agree']}/{a['n']} alike" if a["n"] else "not checked"
    print(
        f"v1* = {fmt(s['v1_star_mps'])} (paper 1.2), v2* = {fmt(s['v2_star_mps'])} (paper 1.9); "
        f"batch vs Drake: {alike}; wrote {json_path}"
    )
    return 0


def _whipple_roa(args, speeds, crit, p, out) -> int:
    from bikebot_drake._io import write_atomic
    from bikebot_drake.analysis.whipple_roa import whipple_roa_study

    grid = 5 if args.grid is None else args.grid
    horizon = 3.0 if args.horizon is None else args.horizon
    if grid < 3:
        raise CliError(f"--grid must be an integer >= 3, got {grid}")
    if not (math.isfinite(horizon) and horizon > 0):
        raise CliError(f"--horizon must be > 0 s, got {horizon:g}")
    if args.sos:
        raise CliError("--sos applies to --model bikebot only (the certificates are of the kinematic plant)")
    from bikebot_drake.controllers import V_MIN

    for v in speeds:  # the Whipple study has no standstill stand-in for slow speeds: each is an EIC region
        if v < V_MIN or v > p.v_max:
            raise CliError(
                f"--speeds: {v:g} m/s is outside the EIC's range [{V_MIN:g}, v_max = {p.v_max:g}] m/s "
                "(--model whipple runs controller C at every speed given)"
            )
    save_run_config(
        out / "config.yaml", model="whipple", speeds=[float(v) for v in speeds], grid=grid, horizon=horizon,
        criteria=crit, params=p,
    )  # fmt: skip
    s = whipple_roa_study(
        speeds=speeds, grid=grid, horizon=horizon, params=p, criteria=crit, jobs=args.workers,
        scheduler=args.scheduler, store_dir=out / "rows", fresh=args.fresh, progress=sys.stderr.isatty(),
    )  # fmt: skip
    json_path = Path(args.json or out / "roa_whipple.json")
    write_atomic(json_path, json.dumps(s, indent=2) + "\n")
    from bikebot_drake.viz.common import save_figure
    from bikebot_drake.viz.whipple import plot_whipple_roa

    figure = save_figure(plot_whipple_roa(s), out / "whipple_roa")[0]
    fmt = lambda v: "none" if v is None else f"{v:.2f} m/s"  # noqa: E731
    for name in ("kinematic", "whipple"):
        m = s[name]
        fr = ", ".join(f"{v:g}: {f:.2f}" for v, f in zip(s["speeds_mps"], m["fraction"], strict=True))
        print(
            f"{name}: recovered fraction by speed {{{fr}}}, gyro {m['gyro_fraction']:.2f}; "
            f"v1* = {fmt(m['v1_star_mps'])}, v2* = {fmt(m['v2_star_mps'])}"
        )
    print(f"wrote {json_path}, {figure} (also .pdf, .svg)")
    return 0


# -- study and compare ----------------------------------------------------------


def add_study(sub):
    st = sub.add_parser("study", help="the paper's tracking study (Figs. 6-7); resumable")
    st.add_argument(
        "--out", default="out/tracking_study", help="output folder (runs are kept; rerun resumes)"
    )
    st.add_argument("--duration", type=float, default=60.0, help="s per run (default 60)")
    st.add_argument(
        "--seeds", type=positive_int_type("--seeds"), default=4, help="seeded runs per condition (default 4)"
    )
    add_engine_options(st)
    return st


def study(args) -> int:
    from bikebot_drake.scenarios import tracking_study as ts
    from bikebot_drake.simulation import SimulationConfig
    from bikebot_drake.viz.common import save_figure
    from bikebot_drake.viz.tracking import plot_study

    out = Path(args.out)
    configs = ts.study_configs(duration=args.duration, seeds=args.seeds)
    save_run_config(
        out / "config.yaml", duration=args.duration, seeds=args.seeds, shapes=ts.SHAPES, speeds=ts.SPEEDS,
        sensor_modes=("ideal", "paper"), base=SimulationConfig(),
    )  # fmt: skip
    records = ts.run_study(
        out, configs=configs, workers=args.workers, scheduler=args.scheduler, fresh=args.fresh,
        progress=sys.stderr.isatty(),
    )  # fmt: skip
    rows = ts.summarize(records)
    (out / "summary.json").write_text(json.dumps(rows, indent=2) + "\n")
    (out / "summary.md").write_text(ts.markdown_table(rows))
    for sensors in ("ideal", "paper"):
        save_figure(plot_study(rows, sensors), out / f"fig7_{sensors}")
    print(ts.markdown_table(rows))
    print(f"wrote {out / 'summary.md'}, {out / 'summary.json'}, {out}/fig7_ideal.png, {out}/fig7_paper.png")
    return 0


def add_compare(sub):
    co = sub.add_parser(
        "compare", help="controller C against C-bar, paired by seed, on the paper's trajectories (Figs. 8-9)"
    )
    co.add_argument(
        "--scenario",
        action="append",
        metavar="NAME",
        help="line, circle-R4, circle-R6, figure8-R4, figure8-R6, or all (default; repeatable)",
    )
    co.add_argument("--seeds", type=int, default=10, help="paired seeds per scenario (default 10)")
    co.add_argument("--seed", type=int, default=0, help="first seed (default 0)")
    co.add_argument("--speed", type=float, default=2.1, help="m/s (default 2.1)")
    co.add_argument("--duration", type=float, default=40.0, help="s (default 40)")
    co.add_argument("--sensors", default="paper", choices=["ideal", "paper"])
    co.add_argument(
        "--factors",
        action="store_true",
        help="also the factor sweep (gamma_w^max, eps_d, sensors, flywheel momentum, one at a time) on "
        "the scenarios given, written to OUT/compare_factors.json and its figure",
    )
    co.add_argument("--out", default="out/compare", help="output folder (runs are kept; rerun resumes)")
    co.add_argument("--json", help="summary JSON (default OUT/compare_c_cbar.json)")
    add_engine_options(co)
    add_params_options(co, what="a config field")
    return co


def compare(args) -> int:
    from bikebot_drake._io import write_atomic
    from bikebot_drake.analysis.theorem1 import linear_disturbance_gains
    from bikebot_drake.cli._common import build_config
    from bikebot_drake.scenarios import compare as cmp
    from bikebot_drake.simulation import SimulationConfig

    cases = cmp.parse_cases(args.scenario)
    if args.seeds < 1 or args.seed < 0:
        raise CliError(f"--seeds must be >= 1 and --seed >= 0, got --seeds {args.seeds}, --seed {args.seed}")
    fields = dict(speed=args.speed, duration=args.duration, sensors=args.sensors)
    base = build_config(SimulationConfig, args, fields=fields)  # validates speed, duration, --set
    set_keys = {item.partition("=")[0].strip() for item in args.set or []}
    check_transient(base, given=bool(set_keys & {"transient"}), option="--set transient=S")
    check_writable(args.json)
    out = Path(args.out)
    seeds = list(range(args.seed, args.seed + args.seeds))
    save_run_config(out / "config.yaml", cases=[list(c) for c in cases], seeds=seeds, factors=args.factors,
                    base=base)  # fmt: skip
    # matplotlib (0.45 s) only now: a refused option exits before it (docs/performance.md)
    from bikebot_drake.viz.claims import (
        plot_compare_summary,
        plot_factor_sweep,
        plot_linear_gap,
        plot_theorem1,
    )
    from bikebot_drake.viz.common import save_figure

    engine = dict(store_dir=out / "runs", workers=args.workers, scheduler=args.scheduler, fresh=args.fresh,
                  progress=sys.stderr.isatty())  # fmt: skip
    rows = cmp.compare_c_cbar(
        speed=base.speed, duration=base.duration, sensors=base.sensors, seeds=seeds, base=base,
        figure_dir=out, cases=cases, **engine,
    )  # fmt: skip
    linear = linear_disturbance_gains(base.params, base.gains, speed=base.speed)
    summary = {
        "speed_mps": base.speed,
        "duration_s": base.duration,
        "transient_s": base.transient,
        "sensors": base.sensors,
        "seeds": seeds,
        "ci_method": cmp.CI_METHOD,
        "scenarios": {r["name"]: r for r in rows},
        "lemma1_linearization": _without_curves(linear),
    }
    summary["figure"] = str(save_figure(plot_compare_summary(rows), out / "compare_summary")[0])
    records = [{"label": f"{r['name']}\n{label}", **r[name]} for r in rows
               for name, label in (("C", "C"), ("Cbar", "C-bar"))]  # fmt: skip
    summary["theorem1_figure"] = str(save_figure(plot_theorem1(records), out / "theorem1_bounds")[0])
    summary["linearization_figure"] = str(
        save_figure(plot_linear_gap(linear), out / "lemma1_linearization")[0]
    )
    json_path = Path(args.json or out / "compare_c_cbar.json")
    json_path.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(json_path, json.dumps(figures_relative(summary, json_path), indent=2) + "\n")
    (out / "compare_c_cbar.md").write_text(cmp.markdown_table(rows))
    print(cmp.markdown_table(rows))
    wrote = [
        str(json_path),
        str(out / "compare_c_cbar.md"),
        summary["figure"],
        summary["theorem1_figure"],
        summary["linearization_figure"],
    ]
    if args.factors:
        sweep = cmp.factor_sweep(cases=cases, seeds=seeds, speed=base.speed, duration=base.duration,
                                 sensors=base.sensors, base=base, **engine)  # fmt: skip
        sweep["figure"] = str(save_figure(plot_factor_sweep(sweep), out / "compare_factors")[0])
        factors_json = out / "compare_factors.json"
        write_atomic(factors_json, json.dumps(figures_relative(sweep, factors_json), indent=2) + "\n")
        print(cmp.factor_table(sweep))
        wrote += [str(out / "compare_factors.json"), sweep["figure"]]
    print("wrote " + ", ".join(wrote) + " (figures also .pdf, .svg)")
    return 0


def _without_curves(linear: dict) -> dict:
    """The linearization record without its frequency responses (they are in the figure)."""
    out = {k: v for k, v in linear.items() if k != "frequencies_rad_s"}
    out["loops"] = {
        name: {k: ({kk: vv for kk, vv in v.items() if kk != "magnitude_m"} if isinstance(v, dict) else v)
               for k, v in rec.items()}
        for name, rec in linear["loops"].items()
    }  # fmt: skip
    return out


# -- campaign -------------------------------------------------------------------


def add_campaign(sub):
    from bikebot_drake.scenarios.campaign import FAULT_VALUES, FAULTS
    from bikebot_drake.simulation import SCENARIOS

    ca = sub.add_parser("campaign", help="robustness campaign: success rate against one fault's values")
    ca.add_argument(
        "--fault",
        required=True,
        choices=FAULTS,
        metavar="NAME",
        help="; ".join(f"{k}: {v}" for k, v in FAULT_VALUES.items() if not k.startswith("mismatch:"))
        + "; mismatch:PARAM (PARAM one of m_b, h_b, J_b, l, l_t, I_z, omega_s): the controllers' value "
        "over the plant's",
    )
    ca.add_argument("--values", required=True, help="comma list, e.g. 0,0.02,0.04 (delay, s) or 0.8,1,1.2")
    ca.add_argument(
        "--runs", type=positive_int_type("--runs"), default=4, help="seeded runs per value (default 4)"
    )
    ca.add_argument("--scenario", default="figure8", choices=SCENARIOS)
    ca.add_argument("--radius", type=float, help="m (circle, figure8)")
    ca.add_argument("--speed", type=float, default=2.1, help="m/s (default 2.1)")
    ca.add_argument("--duration", type=float, default=30.0, help="s per run (default 30)")
    ca.add_argument("--sensors", default="paper", choices=["ideal", "paper"])
    ca.add_argument("--controller", default="C", choices=["C", "Cbar"])
    ca.add_argument("--out", default="out/campaign", help="output folder (runs are kept; rerun resumes)")
    ca.add_argument(
        "--json", help="summary JSON, its figure beside it (default OUT/campaign_<fault>.json and .png)"
    )
    add_engine_options(ca)
    add_params_options(ca, what="a config field")
    return ca


def campaign(args) -> int:
    from bikebot_drake._io import write_atomic
    from bikebot_drake.cli._common import build_config
    from bikebot_drake.scenarios import campaign as cp
    from bikebot_drake.simulation import SimulationConfig

    try:
        values = [float(t) for t in args.values.split(",") if t.strip()]
    except ValueError:
        raise CliError(f"--values {args.values!r}: expected a comma list of numbers") from None
    if not values:
        raise CliError(f"--values {args.values!r}: no values")
    repeated = sorted({v for v in values if values.count(v) > 1})
    if repeated:
        raise CliError(f"--values {args.values!r}: {repeated[0]:g} is given more than once")
    check_writable(args.json)
    fields = dict(scenario=args.scenario, radius=args.radius, speed=args.speed, duration=args.duration,
                  sensors=args.sensors, controller=args.controller)  # fmt: skip
    base = build_config(SimulationConfig, args, fields=fields)
    set_keys = {item.partition("=")[0].strip() for item in args.set or []}
    check_transient(base, given=bool(set_keys & {"transient"}), option="--set transient=S")
    out = Path(args.out)
    save_run_config(out / "config.yaml", fault=args.fault, values=values, runs=args.runs, base=base)
    s = cp.run_campaign(
        out, fault=args.fault, values=values, runs=args.runs, base=base, workers=args.workers,
        scheduler=args.scheduler, fresh=args.fresh, progress=sys.stderr.isatty(),
    )  # fmt: skip
    json_path = Path(args.json or out / f"campaign_{args.fault.replace(':', '_')}.json")
    # matplotlib (0.45 s) only now: a refused option exits before it (docs/performance.md)
    from bikebot_drake.viz.common import save_figure
    from bikebot_drake.viz.robustness import plot_campaign

    s["figure"] = str(save_figure(plot_campaign(s), json_path.with_suffix(""))[0])  # beside the JSON
    json_path.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(json_path, json.dumps(figures_relative(s, json_path), indent=2) + "\n")
    for r in s["results"]:
        lo, hi = r["ci95"]
        print(f"{r['fault']} = {r['value']:g}: {r['successes']}/{r['runs']} ok, "
              f"success rate {r['success_rate']:.2f} (95 % CI {lo:.2f}-{hi:.2f})")  # fmt: skip
    print(f"survives up to {s['survives_up_to']}; wrote {json_path}, {s['figure']} (also .pdf, .svg)")
    return 0

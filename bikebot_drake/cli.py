"""The ``bikebot`` command. It parses arguments and calls the package; the
work itself lives in the package's functions.

    bikebot demo [--out DIR]
    bikebot open-loop [--roll0-deg D] [--speed V] [--steer-deg D]
                      [--duration T] [--set NAME=VALUE ...] [--params FILE]
                      [--out DIR] [--json FILE]
    bikebot params [--set NAME=VALUE ...] [--params FILE] [--json FILE]
    bikebot linearize --speed V [--controller {open,C,Cbar,gyro}] [--gains a0=..,a1=..]
                      [--period S|none] [--eps-d E] [--json FILE]
    bikebot eigs [--speeds 0.2:4:0.1] [--period S] [--out DIR]
    bikebot animate [simulate's options] [--result DIR] [--fps N] [--out FILE.html]
    bikebot simulate [--scenario {line,circle,figure8,figure8-smooth}]
                     [--radius R] [--speed V] [--duration T] [--controller C]
                     [--sensors {ideal,paper}] [--seed N] [--period S|none]
                     [--set NAME=VALUE ...] [--params FILE] [--out DIR] [--json FILE]
                     [--model {bike,rider}] [--trunk {passive,eic,replay}] [--trunk-series CSV]

A bad option value exits with status 2 and a one-line message.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from bikebot_drake.params import BikebotParams, describe


class CliError(Exception):
    """A user error, reported in one line."""


def _split_sets(items):
    """--set NAME=VALUE items as a dict of floats."""
    changes = {}
    for item in items or []:
        name, sep, value = item.partition("=")
        if not sep:
            raise CliError(f"--set expects NAME=VALUE, got {item!r}")
        try:
            changes[name.strip()] = float(value)
        except ValueError:
            raise CliError(f"--set {name}: {value!r} is not a number") from None
    return changes


def _params(args, changes=None) -> BikebotParams:
    p = BikebotParams()
    if getattr(args, "params", None):
        path = Path(args.params)
        if not path.is_file():
            raise CliError(f"--params: no such file {str(path)!r}")
        try:
            p = BikebotParams.load(path)
        except json.JSONDecodeError as e:
            raise CliError(f"--params: {path} is not valid JSON ({e.msg}, line {e.lineno})") from None
    if changes is None:
        changes = _split_sets(getattr(args, "set", None))
    return p.replace(**changes) if changes else p


#: --set names of the orbital law and the supervisor (the rest are BikebotParams or EicGains).
ORBIT_SET_NAMES = {
    "orbit_b": "b",
    "orbit_amplitude_deg": "amplitude",
    "energy_rate": "energy_rate",
    "centering_rate": "centering_rate",
    "kappa_1": "kappa_1",
    "kappa_2": "kappa_2",
}
SWITCH_SET_NAMES = {"v1": "v1", "v2": "v2", "transition": "transition"}


def _orbit_and_switch(changes: dict):
    """Pop the orbit and supervisor settings out of --set changes."""
    import math

    from bikebot_drake.controllers.gyro_laws import OrbitGains
    from bikebot_drake.controllers.supervisor import SwitchConfig

    orbit = {ORBIT_SET_NAMES[k]: changes.pop(k) for k in list(changes) if k in ORBIT_SET_NAMES}
    if "amplitude" in orbit:
        orbit["amplitude"] = math.radians(orbit["amplitude"])
    switch = {SWITCH_SET_NAMES[k]: changes.pop(k) for k in list(changes) if k in SWITCH_SET_NAMES}
    return OrbitGains(**orbit), SwitchConfig(**switch)


def _cmd_open_loop(args) -> int:
    from bikebot_drake.scenarios.open_loop import OpenLoopConfig, save_open_loop, simulate_open_loop

    config = OpenLoopConfig(
        roll0=math.radians(args.roll0_deg),
        speed0=args.speed,
        steer0=math.radians(args.steer_deg),
        duration=args.duration,
        params=_params(args),
    )
    result = simulate_open_loop(config)
    paths = save_open_loop(result, args.out)
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(paths["json"].read_text())
    m = result.metrics
    if m["fell"]:
        pred = m["predicted_fall_time_s"]
        extra = f" (linearised prediction {pred:.3f} s)" if pred is not None else ""
        print(f"open loop: released at {args.roll0_deg:g} deg, fell at t = {m['fall_time_s']:.3f} s{extra}")
    else:
        print(f"open loop: did not fall within {config.duration:g} s ({m['end_cause']})")
    print(f"roll eigenvalues at upright standstill: +-{m['roll_eigenvalue_per_s']:.3f} 1/s")
    print(f"wrote {paths['png']} (also .pdf, .svg), {paths['series']}, {paths['json']}")
    return 0


def _cmd_simulate_rider(args) -> int:
    """``simulate --model rider``: the bikebot-rider "8" (and controller C riderless on it)."""
    import dataclasses

    from bikebot_drake.controllers import EicGains
    from bikebot_drake.rider.scenarios import RiderConfig, run_rider_scenario

    if args.scenario != "figure8":
        raise CliError(
            f"--model rider runs the '8' only (--scenario figure8), got --scenario {args.scenario}"
        )
    changes = _split_sets(args.set)
    gain_names = {f.name for f in dataclasses.fields(EicGains)}
    config = RiderConfig(
        radius=args.radius,
        speed=args.speed,
        duration=args.duration,
        trunk=args.trunk,
        series_csv=args.trunk_series,
        gains=EicGains().replace(**{k: v for k, v in changes.items() if k in gain_names}),
        params=_params(args, {k: v for k, v in changes.items() if k not in gain_names}),
        transient=args.transient,
    )
    out = run_rider_scenario(config, args.out, compare=not args.no_compare)
    for name in ("rider", "riderless"):
        m = out[name]
        if m is None:
            continue
        line = f"{name}: {m['end_cause']} at t = {m['sim_time_s']:.2f} s"
        if m["position_error_mean_m"] is not None:
            line += (
                f"; position error mean {m['position_error_mean_m']:.3f} m, "
                f"max {m['position_error_max_m']:.3f} m"
                f"; roll - BEM max {m['roll_error_max_deg']:.2f} deg, mean {m['roll_error_mean_deg']:.2f} deg"
            )
            if name == "rider":
                line += (
                    f"; trunk - BEM max {m['trunk_error_max_deg']:.2f} deg, "
                    f"mean {m['trunk_error_mean_deg']:.2f} deg"
                )
        print(line)
    print(f"wrote {out['paths'][0]} (also .pdf, .svg), {out['paths'][-1]}")
    return 0 if out["rider"]["completed"] else 1


def _cmd_simulate(args) -> int:
    import dataclasses
    import math

    from bikebot_drake.controllers import EicGains
    from bikebot_drake.simulation import SimulationConfig, simulate
    from bikebot_drake.viz.common import save_figure
    from bikebot_drake.viz.gyro import plot_gyro_run
    from bikebot_drake.viz.tracking import plot_tracking

    if getattr(args, "model", "bike") == "rider":
        return _cmd_simulate_rider(args)
    changes = _split_sets(args.set)
    gain_names = {f.name for f in dataclasses.fields(EicGains)}
    gains = EicGains().replace(**{k: changes.pop(k) for k in list(changes) if k in gain_names})
    orbit, switch = _orbit_and_switch(changes)
    params = _params(args, changes)
    if args.period.lower() == "none":
        period = None
    else:
        try:
            period = float(args.period)
        except ValueError:
            raise CliError(f"--period: {args.period!r} is neither a number of seconds nor 'none'") from None
    config = SimulationConfig(
        scenario=args.scenario,
        radius=args.radius,
        speed=args.speed,
        duration=args.duration,
        controller=args.controller,
        gains=gains,
        period=period,
        sensors=args.sensors,
        seed=args.seed,
        params=params,
        transient=args.transient,
        orbit=orbit,
        switch=switch,
        roll0=math.radians(args.roll0_deg),
    )
    result = simulate(config)
    paths = result.save(args.out)
    fig_paths = save_figure(plot_tracking(result), Path(args.out) / "tracking")
    if config.uses_gyro:
        fig_paths = save_figure(plot_gyro_run(result), Path(args.out) / "gyro") + fig_paths
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(paths["json"].read_text())
    m = result.metrics
    curved = config.scenario in ("circle", "figure8", "figure8-smooth")
    shape = f"{config.scenario} R={config.radius:g} m" if curved else config.scenario
    print(
        f"{shape} v={config.speed:g} m/s: {m['end_cause']} "
        f"at t = {m['sim_time_s']:.2f} s (real-time factor {m['real_time_factor']:.1f})"
    )
    if m["position_error_mean_m"] is not None:
        print(
            f"after {config.transient:g} s: position error mean {m['position_error_mean_m']:.4f} m, "
            f"std {m['position_error_std_m']:.4f} m, max {m['position_error_max_m']:.4f} m; "
            f"roll error max {m['roll_error_max_deg']:.3f} deg; steering max {m['steer_max_deg']:.1f} deg"
        )
    if config.uses_gyro:
        switches = (
            ", ".join(
                f"{s['from']}->{s['to']} at {s['time_s']:.2f} s ({s['speed_mps']:.2f} m/s)"
                for s in m["switches"]
            )
            or "none"
        )
        amp = m["orbit_amplitude_deg"]
        print(
            f"switches: {switches}; pivot max {m['pivot_max_deg']:.1f} deg; orbit amplitude "
            + ("-" if amp is None else f"{amp:.2f} deg")
            + ("" if m["orbit_energy_error"] is None else f", |E - E_d| / E_d {m['orbit_energy_error']:.3f}")
        )
        for problem in m["orbit_problems"]:
            print(f"note: {problem}")
    print(f"wrote {fig_paths[0]} (also .pdf, .svg), {paths['series']}, {paths['json']}")
    return 0 if m["completed"] else 1


def _cmd_study(args) -> int:
    from bikebot_drake.scenarios import tracking_study as ts
    from bikebot_drake.viz.common import save_figure
    from bikebot_drake.viz.tracking import plot_study

    if args.seeds < 1 or args.workers < 1:
        raise CliError("--seeds and --workers must be >= 1")
    configs = ts.study_configs(duration=args.duration, seeds=args.seeds)
    records = ts.run_study(args.out, configs=configs, workers=args.workers)
    rows = ts.summarize(records)
    out = Path(args.out)
    (out / "summary.json").write_text(json.dumps(rows, indent=2) + "\n")
    (out / "summary.md").write_text(ts.markdown_table(rows))
    for sensors in ("ideal", "paper"):
        save_figure(plot_study(rows, sensors), out / f"fig7_{sensors}")
    print(ts.markdown_table(rows))
    print(f"wrote {out / 'summary.md'}, {out / 'summary.json'}, {out}/fig7_ideal.png, {out}/fig7_paper.png")
    return 0


def _cmd_gains(args) -> int:
    import numpy as np

    from bikebot_drake.analysis.linearization import gain_stability_map, linearize_line
    from bikebot_drake.controllers import EicGains
    from bikebot_drake.viz.analysis import plot_gain_map
    from bikebot_drake.viz.common import save_figure

    params = _params(args)
    a0s = np.logspace(0, 3.3, args.n)
    a1s = np.logspace(0, 2.6, args.n)
    cont = gain_stability_map(a0s, a1s, speed=args.speed, period=None, params=params)
    samp = gain_stability_map(a0s, a1s, speed=args.speed, period=args.period, params=params)
    marks = [("defaults (a0=180, a1=25)", (180, 25), "o"), ("printed (a0=25, a1=180)", (25, 180), "X")]
    fig = plot_gain_map(a0s, a1s, cont, samp, speed=args.speed, period=args.period, marks=marks)
    paths = save_figure(fig, Path(args.out) / "gain_map")
    for name, g in (("defaults", EicGains()), ("printed", EicGains.paper())):
        for period in (None, args.period):
            lin = linearize_line(params, g, speed=args.speed, period=period)
            eigs = ", ".join(
                f"{e.real:.3g}{e.imag:+.3g}j" for e in sorted(lin.eigenvalues, key=lambda e: e.real)
            )
            kind = "continuous" if period is None else f"{1 / period:g} Hz"
            print(f"{name:9s} {kind:10s} stable={lin.stable}: {eigs}")
    print(f"wrote {paths[0]} (also .pdf, .svg)")
    return 0


def _cmd_linearize_eigs(args) -> int:
    """`bikebot linearize` (one equilibrium) and `bikebot eigs` (a sweep against speed)."""
    import dataclasses

    from bikebot_drake.analysis import eigs
    from bikebot_drake.controllers import EicGains

    params = _params(args)
    gains = EicGains()
    if args.gains:
        names = {f.name for f in dataclasses.fields(EicGains)}
        changes = _split_sets(args.gains.split(","))
        unknown = sorted(set(changes) - names)
        if unknown:
            raise CliError(f"--gains: unknown gain {unknown[0]!r}; gains are {sorted(names)}")
        gains = gains.replace(**changes)
    if args.eps_d is not None:
        params = params.replace(eps_d=args.eps_d)
    period = (
        None if args.period.lower() == "none" else _positive(args.period, "--period", "seconds or 'none'")
    )
    if args.command == "linearize":
        if args.speed < 0:
            raise CliError(f"--speed must be >= 0 m/s, got {args.speed:g}")
        rec = eigs.linearization_record(
            params, gains, speed=args.speed, controller=args.controller, period=period, v_min=args.v_min
        )
        kind = "continuous" if period is None else f"sampled every {period:g} s"
        print(f"{args.controller} at {args.speed:g} m/s ({kind}, {rec['method']}): stable={rec['stable']}")
        print("eigenvalues (1/s): " + ", ".join(f"{re:.4g}{im:+.4g}j" for re, im in rec["eigenvalues"]))
        lr = rec["linear_range"]
        if lr["binding"]:
            roll = math.degrees(lr["roll_max_rad"][lr["binding"]])
            print(f"linear range: the {lr['binding']} limit binds at {roll:.3g} deg of initial roll")
        if args.json:
            Path(args.json).parent.mkdir(parents=True, exist_ok=True)
            Path(args.json).write_text(json.dumps(rec, indent=1) + "\n")
            print(f"wrote {args.json}")
        return 0
    from tqdm import tqdm

    from bikebot_drake.viz.analysis import plot_eig_sweep
    from bikebot_drake.viz.common import save_figure

    speeds = eigs.parse_speed_range(args.speeds)
    if period is None:
        raise CliError("--period: eigs compares continuous and sampled loops; give a period in seconds")
    with tqdm(total=2 * len(speeds) * len(eigs.SWEEP_LOOPS), desc="eigs", disable=args.quiet) as bar:
        sweep = eigs.eig_sweep(speeds, params, gains, period=period, v_min=args.v_min, progress=bar.update)
    paths = eigs.write_sweep(sweep, args.out)
    fig_paths = save_figure(plot_eig_sweep(sweep), Path(args.out) / "eigs")
    for name, kinds in sweep.boundaries.items():
        print(
            f"{name:10s} "
            + "; ".join(f"{k} stable above {'-' if b is None else f'{b:.3f} m/s'}" for k, b in kinds.items())
        )
    print(f"wrote {fig_paths[0]} (also .pdf, .svg), {paths['json']}, {paths['csv']}")
    return 0


def _positive(text, option, what) -> float:
    try:
        value = float(text)
    except ValueError:
        raise CliError(f"{option}: {text!r} is not {what}") from None
    if not (math.isfinite(value) and value > 0):
        raise CliError(f"{option} must be > 0, got {text!r}")
    return value


def _cmd_demo(args) -> int:
    """The headline job (README quick start), everything into --out:

    1. the open-loop fall at standstill (the bike is an inverted pendulum);
    2. the switching scenario (Fig. 11: at rest on the gyro, accelerate to
       2 m/s, cruise on the steering, decelerate back to the gyro) with the
       flywheel at twice Table 1's speed (3000 rpm, 11.3 N m s): Table 1's
       falls, and the 10.7 N m s that just hold Fig. 10's 2 deg orbit leave
       no margin for the release (docs/gyro.md). With its 3D animation;
    3. the paper's "8" (R = 6 m, 2.1 m/s, paper-like sensors, 100 Hz) under
       controller C-bar (Fig. 6 in manner);
    4. the closed-loop diagrams of C, C-bar and the switching robot.
    It ends with a summary of the metrics and the files it wrote."""
    from bikebot_drake.controllers.gyro_laws import OrbitGains, momentum_for_orbit, orbit_requirements
    from bikebot_drake.params import BikebotParams
    from bikebot_drake.simulation import SimulationResult
    from bikebot_drake.viz.animation import write_html
    from bikebot_drake.viz.diagrams import CONFIGS, render

    out = Path(args.out)
    parse = _parser().parse_args
    p = BikebotParams()
    omega_s = 2 * p.omega_s
    need = momentum_for_orbit(p, OrbitGains())
    assert orbit_requirements(p.replace(omega_s=omega_s), OrbitGains()).feasible
    print("== 1. open-loop fall")
    _cmd_open_loop(parse(["open-loop", "--roll0-deg", "1", "--duration", "3", "--out", str(out)]))
    print(
        f"== 2. switching (Fig. 11), flywheel at {omega_s:.1f} rad/s ({p.I_z * omega_s:.2f} N m s; "
        f"Table 1: {p.I_z * p.omega_s:.2f}; the 2 deg orbit needs {need:.2f})"
    )
    _cmd_simulate(
        parse(
            ["simulate", "--scenario", "switching", "--speed", "2", "--set", f"omega_s={omega_s:.6g}"]
            + ["--out", str(out / "switching")]
        )
    )
    switching = SimulationResult.load(out / "switching")
    html = write_html(switching, out / "switching" / "run.html")
    print(f"wrote {html} (3D animation, opens offline)")
    print('== 3. the "8" under C-bar (Fig. 6)')
    duration = "15" if args.quick else "60"
    _cmd_simulate(
        parse(
            ["simulate", "--scenario", "figure8", "--radius", "6", "--speed", "2.1", "--duration", duration]
            + ["--controller", "Cbar", "--sensors", "paper", "--out", str(out / "figure8_cbar")]
        )
    )
    eight = SimulationResult.load(out / "figure8_cbar")
    print("== 4. diagrams")
    diagram_paths = [path for name in CONFIGS for path in render(name, out / "diagrams")]
    files = {
        "open-loop fall": out / "open_loop_fall.png",
        "switching figure (Fig. 11)": out / "switching" / "gyro.png",
        "switching animation": html,
        "switching series and metrics": out / "switching" / "result.json",
        '"8" under C-bar (Fig. 6)': out / "figure8_cbar" / "tracking.png",
        '"8" series and metrics': out / "figure8_cbar" / "result.json",
        **{f"diagram {path.stem} ({path.suffix[1:]})": path for path in diagram_paths},
    }
    sm, em = switching.metrics, eight.metrics
    moving = switching.get("mode").round() == 1
    moving_error = float(switching.position_error()[moving].max()) if moving.any() else float("nan")
    print("== summary")
    print(
        "switching: "
        + ", ".join(
            f"{s['from']}->{s['to']} at {s['time_s']:.2f} s ({s['speed_mps']:.2f} m/s)"
            for s in sm["switches"]
        )
        + f"; fell: {sm['fell']}; moving-phase position error max {moving_error:.3f} m (paper: 0.4 m);"
        + f" pivot max {sm['pivot_max_deg']:.1f} deg, limits respected: {sm['pivot_limits_respected']}"
    )
    print(
        f'"8" under C-bar: {em["end_cause"]}; position error mean {em["position_error_mean_m"]:.3f} m, '
        f"max {em['position_error_max_m']:.3f} m after {eight.config.transient:g} s (paper: below 0.8 m)"
    )
    missing = [str(path) for path in files.values() if not Path(path).is_file()]
    for label, path in files.items():
        print(f"  {label:32s} {path}")
    if missing:
        raise CliError("the demo did not write " + ", ".join(missing))
    return 0


def _cmd_orbit_feasibility(args) -> int:
    import math

    from bikebot_drake.controllers.gyro_laws import (
        OrbitGains,
        max_orbit_amplitude,
        momentum_for_orbit,
        orbit_requirements,
    )
    from bikebot_drake.viz.common import save_figure
    from bikebot_drake.viz.gyro import plot_orbit_feasibility

    p = _params(args)
    g = OrbitGains(b=args.b, amplitude=math.radians(args.amplitude_deg))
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
    paths = save_figure(
        plot_orbit_feasibility(p, paper_amplitude=g.amplitude), Path(args.out) / "orbit_feasibility"
    )
    print(f"wrote {paths[0]} (also .pdf, .svg)")
    return 0


def _cmd_diagram(args) -> int:
    import shutil

    from bikebot_drake.viz.diagrams import render

    formats = [f.strip() for f in args.format.split(",") if f.strip()]
    paths = render(args.config, args.out, formats, args.depth)
    if shutil.which("dot") is None:
        print(
            "Graphviz 'dot' not found: wrote the .dot file only; "
            "install it with: sudo apt-get install graphviz"
        )
    print("wrote " + ", ".join(str(p) for p in paths))
    return 0


def _cmd_animate(args) -> int:
    from bikebot_drake.simulation import SimulationResult
    from bikebot_drake.viz.animation import network_references, write_html

    if not args.fps > 0:  # before a simulation that may take minutes
        raise CliError(f"--fps must be > 0 frames/s, got {args.fps:g}")
    code = 0
    if args.result:
        if not (Path(args.result) / "result.json").is_file():
            raise CliError(f"--result: no saved run in {args.result!r} (expected result.json, series.npz)")
        result = SimulationResult.load(args.result)
    else:  # simulate exactly as `bikebot simulate` does, next to the HTML file
        ns = argparse.Namespace(**{**vars(args), "out": str(Path(args.out).with_suffix("")) + "_data"})
        code = _cmd_simulate(ns)
        result = SimulationResult.load(ns.out)
    path = write_html(result, args.out, fps=args.fps)
    remote = network_references(path.read_text())
    print(f"wrote {path} ({path.stat().st_size / 1e6:.1f} MB, {result.t[-1]:.1f} s of motion)")
    if remote:
        print("note: the page loads " + ", ".join(remote) + " from the network")
    return code


def _cmd_compare(args) -> int:
    from bikebot_drake.scenarios.compare import compare_c_cbar, markdown_table

    out = Path(args.out)
    rows = compare_c_cbar(
        speed=args.speed, duration=args.duration, sensors=args.sensors, seed=args.seed, figure_dir=out
    )
    out.mkdir(parents=True, exist_ok=True)
    (out / "compare_c_cbar.json").write_text(json.dumps(rows, indent=2) + "\n")
    (out / "compare_c_cbar.md").write_text(markdown_table(rows))
    print(markdown_table(rows))
    figures = ", ".join(Path(r["figure"]).name for r in rows)
    print(f"wrote {out / 'compare_c_cbar.md'}, {out / 'compare_c_cbar.json'}, {figures} (also .pdf, .svg)")
    return 0


def _cmd_roa(args) -> int:
    import math

    from bikebot_drake.analysis import roa_study
    from bikebot_drake.analysis.switching_speeds import SwitchCriteria

    speeds = roa_study.parse_speeds(args.speeds)
    crit = SwitchCriteria(
        margin_roll=math.radians(args.margin_deg),
        switch_roll=math.radians(args.switch_roll_deg),
        switch_rate=math.radians(args.switch_rate_deg_s),
        orbit_amplitude=math.radians(args.orbit_deg),
        steer_limit=math.radians(args.steer_limit_deg),
    )
    s = roa_study.run_roa_study(
        args.out, speeds=speeds, grid=args.grid, horizon=args.horizon, jobs=args.jobs, check=args.check,
        certify=args.sos, criteria=crit, params=_params(args),
    )  # fmt: skip
    text = json.dumps(s, indent=2) + "\n"
    roa_study.write_atomic(Path(args.json or Path(args.out) / "roa.json"), text)
    fmt = lambda v: "none" if v is None else f"{v:.2f} m/s"  # noqa: E731
    a = s["agreement"]
    alike = f"{a['agree']}/{a['n']} alike" if a["n"] else "not checked"
    print(
        f"v1* = {fmt(s['v1_star_mps'])} (paper 1.2), v2* = {fmt(s['v2_star_mps'])} (paper 1.9); "
        f"batch vs Drake: {alike}; wrote {args.json or Path(args.out) / 'roa.json'}"
    )
    return 0


def _cmd_params(args) -> int:
    p = _params(args)
    if args.json:
        p.save(args.json)
        print(f"wrote {args.json}")
        return 0
    values = p.to_dict()
    for name, unit, doc, _ in describe():
        print(f"{name:15s} {values[name]:12.6g}  {unit:8s} {doc}")
    return 0


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="bikebot", description="Gyro-balanced bikebot in Drake")
    sub = ap.add_subparsers(dest="command", required=True)

    def add_params_options(sp):
        sp.add_argument(
            "--set",
            action="append",
            metavar="NAME=VALUE",
            help="override a parameter or gain (SI units), repeatable, e.g. --set omega_s=300; "
            "also the orbital law's orbit_b, orbit_amplitude_deg, energy_rate, centering_rate, "
            "kappa_1, kappa_2 and the supervisor's v1, v2, transition",
        )
        sp.add_argument("--params", metavar="FILE", help="parameters JSON (from `bikebot params --json`)")

    demo = sub.add_parser("demo", help="run the most complete job the project has")
    demo.add_argument("--out", default="out", help="output folder (default out/)")
    demo.add_argument("--quick", action="store_true", help='a 15 s "8" instead of 60 s (for tests)')

    ol = sub.add_parser("open-loop", help="release the bike with no actuation")
    ol.add_argument("--roll0-deg", type=float, default=1.0, help="initial roll, deg (default 1)")
    ol.add_argument("--speed", type=float, default=0.0, help="initial speed, m/s (default 0)")
    ol.add_argument("--steer-deg", type=float, default=0.0, help="initial steering angle, deg")
    ol.add_argument("--duration", type=float, default=3.0, help="s (default 3)")
    ol.add_argument("--out", default="out", help="output folder (default out/)")
    ol.add_argument("--json", help="also write the metrics JSON here")
    add_params_options(ol)

    si = sub.add_parser("simulate", help="run a closed-loop tracking scenario")
    si.add_argument(
        "--scenario",
        default="circle",
        choices=["line", "circle", "figure8", "figure8-smooth", "stationary", "switching"],
    )
    si.add_argument("--radius", type=float, default=6.0, help="m (default 6)")
    si.add_argument("--speed", type=float, default=2.1, help="m/s (default 2.1)")
    si.add_argument("--duration", type=float, default=60.0, help="s (default 60)")
    si.add_argument(
        "--controller",
        default="C",
        choices=["C", "Cbar"],
        help="moving-mode law: C (Eq. 15) or Cbar (gyro-enhanced, Eq. 24)",
    )
    si.add_argument("--sensors", default="ideal", choices=["ideal", "paper"])
    si.add_argument("--seed", type=int, default=0)
    si.add_argument("--period", default="0.01", help="controller period in s, or 'none' (continuous)")
    si.add_argument("--transient", type=float, default=10.0, help="s excluded from the metrics (default 10)")
    si.add_argument(
        "--roll0-deg",
        type=float,
        default=-1.2,
        help="initial roll of the stationary and switching scenarios, deg (default -1.2, Fig. 10)",
    )
    si.add_argument("--out", default="out/simulate", help="output folder")
    si.add_argument("--json", help="also write the result JSON (config and metrics) here")
    si.add_argument(
        "--model", default="bike", choices=["bike", "rider"], help="bike, or bikebot-rider (Eqs. 3-4)"
    )
    si.add_argument(
        "--trunk",
        default="passive",
        choices=["passive", "eic", "replay"],
        help="rider's trunk torque: PD law, Eq. (10), or --trunk-series replayed (with the PD law)",
    )
    si.add_argument(
        "--trunk-series", metavar="CSV", help="trunk torque to replay: t_s,tau_h_Nm with a header"
    )
    si.add_argument("--no-compare", action="store_true", help="rider model: skip the riderless run of C")
    add_params_options(si)
    si.set_defaults(set=None)

    st = sub.add_parser("study", help="the paper's tracking study (Figs. 6-7); resumable")
    st.add_argument(
        "--out", default="out/tracking_study", help="output folder (runs are kept; rerun resumes)"
    )
    st.add_argument("--duration", type=float, default=60.0, help="s per run (default 60)")
    st.add_argument("--seeds", type=int, default=4, help="seeded runs per condition (default 4)")
    st.add_argument("--workers", type=int, default=2, help="processes (default 2)")

    ga = sub.add_parser("gains", help="map of roll gains (a0, a1) that stabilise straight-line motion")
    ga.add_argument("--speed", type=float, default=2.1, help="m/s (default 2.1)")
    ga.add_argument("--period", type=float, default=0.01, help="controller period for the sampled map, s")
    ga.add_argument("--n", type=int, default=25, help="grid points per axis (default 25)")
    ga.add_argument("--out", default="docs/figures", help="output folder (default docs/figures)")
    add_params_options(ga)

    for name, help_ in (
        (
            "linearize",
            "linearize an equilibrium (upright standstill or straight line) and print its eigenvalues",
        ),
        (
            "eigs",
            "eigenvalues against speed, open and closed loop, continuous and sampled (figures, JSON, CSV)",
        ),
    ):
        li = sub.add_parser(name, help=help_)
        if name == "linearize":
            li.add_argument("--speed", type=float, required=True, help="m/s (0: the upright standstill)")
            li.add_argument("--controller", default="C", choices=["open", "C", "Cbar", "gyro"])
            li.add_argument("--json", help="write eigenvalues, A, B, K and names/units here")
        else:
            li.add_argument(
                "--speeds", default="0.2:4:0.1", help="start:stop:step in m/s (default 0.2:4:0.1)"
            )
            li.add_argument("--out", default="out/eigs", help="output folder (default out/eigs)")
            li.add_argument("--quiet", action="store_true", help="no progress bar")
        li.add_argument("--gains", help="EIC gains, e.g. a0=180,a1=25,b0=3,b1=6,b2=10")
        li.add_argument(
            "--period",
            default="0.01" if name == "eigs" else "none",
            help="controller period in s, or 'none' (continuous)",
        )
        li.add_argument(
            "--eps-d", type=float, help="C-bar's dead band eps_d, rad/s^2 (0: the gyro always acts)"
        )
        li.add_argument(
            "--v-min", type=float, default=0.5, help="lowest speed C and C-bar run at, m/s (default 0.5)"
        )
        add_params_options(li)

    of = sub.add_parser("orbit-feasibility", help="which stationary roll orbits the gyro can hold (Eq. 21)")
    of.add_argument("--b", type=float, default=1.0, help="orbit parameter b of Eq. (30), m/s^2 (default 1)")
    of.add_argument(
        "--amplitude-deg", type=float, default=2.0, help="orbit to check, deg (default 2, Fig. 10)"
    )
    of.add_argument("--out", default="docs/figures", help="output folder (default docs/figures)")
    add_params_options(of)

    dg = sub.add_parser("diagram", help="render the closed-loop diagram with Graphviz")
    dg.add_argument(
        "--config",
        default="C",
        choices=["C", "Cbar", "switching"],
        help="C: EIC controller; Cbar: with the gyrobalancer; switching: with the supervisor (default C)",
    )
    dg.add_argument("--out", default="diagrams", help="output folder (default diagrams/)")
    dg.add_argument("--format", default="svg,png", help="comma-separated: svg, png, pdf (default svg,png)")
    dg.add_argument("--depth", type=int, default=1, help="subsystem depth to expand (default 1)")

    an = sub.add_parser(
        "animate",
        parents=[si],
        add_help=False,
        conflict_handler="resolve",
        help="3D animation of a run (Meshcat), as one HTML file that plays offline",
    )
    an.add_argument("--out", default="out/run.html", help="HTML file (default out/run.html)")
    an.add_argument("--result", help="animate a run saved by `bikebot simulate --out DIR` instead")
    an.add_argument("--fps", type=float, default=30.0, help="animation frames per s (default 30)")

    co = sub.add_parser("compare", help="controller C against C-bar on the line and circles (Figs. 8-9)")
    co.add_argument("--speed", type=float, default=2.6, help="m/s (default 2.6)")
    co.add_argument("--duration", type=float, default=40.0, help="s (default 40)")
    co.add_argument("--sensors", default="paper", choices=["ideal", "paper"])
    co.add_argument("--seed", type=int, default=0)
    co.add_argument("--out", default="out/compare", help="output folder")

    ro = sub.add_parser("roa", help="regions of attraction against speed and the switching speeds v1*, v2*")
    ro.add_argument("--speeds", default="0.2:3.2:0.2", help="m/s, START:STOP:STEP or a comma list")
    ro.add_argument("--grid", type=int, default=41, help="points per axis of each region (>= 3)")
    ro.add_argument("--horizon", type=float, default=10.0, help="s, horizon of the recovery criterion")
    ro.add_argument("--jobs", type=int, default=2, help="processes over the speeds")
    ro.add_argument("--check", type=int, default=2, help="initial states per speed rerun in Drake (0: none)")
    ro.add_argument("--sos", action="store_true", help="also attempt SOS certificates (slow; docs/roa.md)")
    ro.add_argument("--margin-deg", type=float, default=1.0, help="v1*: roll margin on the orbit (deg)")
    ro.add_argument("--switch-roll-deg", type=float, default=0.5, help="v2*: switch state's roll box (deg)")
    ro.add_argument("--switch-rate-deg-s", type=float, default=1.0, help="v2*: its roll-rate box (deg/s)")
    ro.add_argument("--orbit-deg", type=float, default=1.0, help="stationary orbit amplitude (deg)")
    ro.add_argument("--steer-limit-deg", type=float, default=20.0, help="steering limit of tau_s (deg)")
    ro.add_argument("--out", default="out/roa", help="output folder (items are kept; rerun resumes)")
    ro.add_argument("--json", help="summary JSON (default OUT/roa.json)")
    add_params_options(ro)

    pa = sub.add_parser("params", help="print the parameter table or save it as JSON")
    pa.add_argument("--json", help="write the parameters to this JSON file")
    add_params_options(pa)
    return ap


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    try:
        if args.command == "demo":
            return _cmd_demo(args)
        if args.command == "open-loop":
            return _cmd_open_loop(args)
        if args.command == "simulate":
            return _cmd_simulate(args)
        if args.command == "study":
            return _cmd_study(args)
        if args.command == "gains":
            return _cmd_gains(args)
        if args.command in ("linearize", "eigs"):
            return _cmd_linearize_eigs(args)
        if args.command == "orbit-feasibility":
            return _cmd_orbit_feasibility(args)
        if args.command == "diagram":
            return _cmd_diagram(args)
        if args.command == "animate":
            return _cmd_animate(args)
        if args.command == "compare":
            return _cmd_compare(args)
        if args.command == "roa":
            return _cmd_roa(args)
        return _cmd_params(args)
    except (CliError, ValueError) as e:
        print(f"bikebot {args.command}: error: {e}", file=sys.stderr)
        return 2
    except OSError as e:
        print(f"bikebot {args.command}: error: {e.strerror}: {e.filename}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

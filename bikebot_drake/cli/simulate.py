"""``bikebot simulate``, ``bikebot open-loop`` and ``bikebot animate``."""

from __future__ import annotations

import math
import warnings
from pathlib import Path

from bikebot_drake.cli._common import (
    NULL,
    CliError,
    add_params_options,
    build_config,
    check_transient,
    check_writable,
    input_file,
    not_utf8,
    period_arg,
    save_run_config,
    write_json,
)

SCENARIO_CHOICES = ["line", "circle", "figure8", "figure8-smooth", "stationary", "switching"]
#: What ``simulate --model rider`` runs when neither --config nor an option
#: says otherwise (RiderConfig's own defaults are the R = 3 m "8").
RIDER_CLI_DEFAULTS = {"radius": 6.0, "speed": 2.1, "duration": 60.0}


# -- open-loop ----------------------------------------------------------------


def add_open_loop(sub):
    ol = sub.add_parser("open-loop", help="release the bike with no actuation")
    ol.add_argument("--config", metavar="FILE", help="OpenLoopConfig, YAML or JSON; options apply on top")
    ol.add_argument("--roll0-deg", type=float, help="initial roll, deg (default 1)")
    ol.add_argument("--speed", type=float, help="initial speed, m/s (default 0)")
    ol.add_argument("--steer-deg", type=float, help="initial steering angle, deg (default 0)")
    ol.add_argument("--duration", type=float, help="s (default 3)")
    ol.add_argument("--out", default="out", help="output folder (default out/)")
    ol.add_argument("--json", help="also write the metrics JSON here")
    add_params_options(ol)
    return ol


def _deg(value):
    return None if value is None else math.radians(value)


def run_open_loop(config, out, json_path=None) -> int:
    """Simulate, save (beside open_loop_fall.*: open_loop_fall.config.yaml)
    and print the summary of one open-loop run."""
    from bikebot_drake.loop.run import run
    from bikebot_drake.scenarios.open_loop import save_open_loop

    save_run_config(Path(out) / "open_loop_fall.config.yaml", config)
    result = run(config=config)
    paths = save_open_loop(result, out)
    if json_path:
        write_json(json_path, paths["json"].read_text())
    m = result.metrics
    if m["fell"]:
        pred = m["predicted_fall_time_s"]
        extra = f" (linearised prediction {pred:.3f} s)" if pred is not None else ""
        roll0 = math.degrees(config.roll0)
        print(f"open loop: released at {roll0:g} deg, fell at t = {m['fall_time_s']:.3f} s{extra}")
    else:
        print(f"open loop: did not fall within {config.duration:g} s ({m['end_cause']})")
    print(f"roll eigenvalues at upright standstill: +-{m['roll_eigenvalue_per_s']:.3f} 1/s")
    print(f"wrote {paths['png']} (also .pdf, .svg), {paths['series']}, {paths['json']}")
    return 0


def open_loop(args) -> int:
    from bikebot_drake.scenarios.open_loop import OpenLoopConfig

    check_writable(args.json)
    fields = {
        "roll0": _deg(args.roll0_deg),
        "speed0": args.speed,
        "steer0": _deg(args.steer_deg),
        "duration": args.duration,
    }
    return run_open_loop(build_config(OpenLoopConfig, args, fields=fields), args.out, args.json)


# -- simulate -------------------------------------------------------------------


def add_run_options(parser) -> None:
    """The options that describe one closed-loop run (simulate and animate).
    Unset options keep the --config file's value, else SimulationConfig's
    default (RiderConfig's with --model rider, but R = 6 m, 2.1 m/s, 60 s)."""
    parser.add_argument(
        "--config", metavar="FILE", help="SimulationConfig (RiderConfig with --model rider), YAML or JSON"
    )
    parser.add_argument("--scenario", choices=SCENARIO_CHOICES, help="default circle")
    parser.add_argument("--radius", type=float, help="m (default 6)")
    parser.add_argument("--speed", type=float, help="m/s (default 2.1)")
    parser.add_argument("--duration", type=float, help="s (default 60)")
    parser.add_argument(
        "--controller",
        choices=["C", "Cbar"],
        help="moving-mode law: C (Eq. 15, the default) or Cbar (gyro-enhanced, Eq. 24)",
    )
    parser.add_argument("--sensors", choices=["ideal", "paper"], help="default ideal")
    parser.add_argument("--seed", type=int, help="default 0")
    parser.add_argument("--period", help="controller period in s, or 'none' (continuous); default 0.01")
    parser.add_argument("--transient", type=float, help="s excluded from the metrics (default 10)")
    parser.add_argument(
        "--roll0-deg",
        type=float,
        help="initial roll of the stationary and switching scenarios, deg (default -1.2, Fig. 10)",
    )
    parser.add_argument(
        "--model",
        default="bike",
        choices=["bike", "rider", "whipple"],
        help="bike, bikebot-rider (Eqs. 3-4), or the Whipple bicycle behind steer and drive servos "
        "(docs/whipple.md; servo settings by --set servo.bandwidth=...)",
    )
    parser.add_argument(
        "--bicycle",
        choices=["bikebot", "benchmark"],
        help="with --model whipple: the bikebot of Table 1 (default) or Meijaard 2007's benchmark "
        "(no flywheel: controller C, tracking scenarios)",
    )
    parser.add_argument(
        "--trunk",
        choices=["passive", "eic", "replay"],
        help="rider's trunk torque: PD law (passive, the default), Eq. (10), or --trunk-series "
        "replayed (with the PD law)",
    )
    parser.add_argument(
        "--trunk-series",
        metavar="CSV",
        help="with --trunk replay: the trunk torque, t_s,tau_h_Nm with a header",
    )
    parser.add_argument("--no-compare", action="store_true", help="rider model: skip the riderless run of C")
    parser.add_argument(
        "--path-following",
        action="store_true",
        default=None,
        help="play the reference on a suspended clock that slows when the balance equilibrium is not "
        "feasible for the steering or the cross-track error grows (docs/tracking.md; settings: "
        "--set path_following.NAME=VALUE)",
    )
    parser.add_argument("--json", help="also write the result JSON (config and metrics) here")
    add_params_options(parser, what="a parameter, gain or setting (SI units)")


def add_simulate(sub):
    si = sub.add_parser("simulate", help="run a closed-loop tracking scenario")
    add_run_options(si)
    si.add_argument("--out", default="out/simulate", help="output folder (default out/simulate)")
    si.add_argument(
        "--meshcat",
        action="store_true",
        help="bike model: show the run in the browser through Meshcat (in real time once a browser "
        "is connected), record it and write OUT/meshcat.html",
    )
    return si


def simulation_config(args):
    """The SimulationConfig (WhippleConfig with --model whipple) that
    ``simulate``'s options describe."""
    from bikebot_drake.simulation import SimulationConfig
    from bikebot_drake.whipple_simulation import WhippleConfig

    for option, value in (("--trunk", args.trunk), ("--trunk-series", args.trunk_series)):
        if value is not None:
            raise CliError(f"{option} applies to --model rider only")
    whipple = getattr(args, "model", "bike") == "whipple"
    bicycle = getattr(args, "bicycle", None)
    if bicycle is not None and not whipple:
        raise CliError(f"--bicycle applies to --model whipple only, got --bicycle {bicycle}")
    fields = {
        "scenario": args.scenario,
        "radius": args.radius,
        "speed": args.speed,
        "duration": args.duration,
        "controller": args.controller,
        "sensors": args.sensors,
        "seed": args.seed,
        "period": period_arg(args.period),
        "transient": args.transient,
        "roll0": _deg(args.roll0_deg),
        "path_following": {"enabled": True} if args.path_following else None,
    }
    if whipple:
        cfg = build_config(WhippleConfig, args, fields={**fields, "bicycle": bicycle})
    else:
        cfg = build_config(SimulationConfig, args, fields=fields)
    check_transient(cfg, given=args.transient is not None)
    return cfg


def rider_config(args):
    """The RiderConfig that ``simulate --model rider``'s options describe."""
    from bikebot_drake.rider.scenarios import RiderConfig

    if args.scenario not in (None, "figure8"):
        raise CliError(
            f"--model rider runs the '8' only (--scenario figure8), got --scenario {args.scenario}"
        )
    for option, value in (
        ("--bicycle", args.bicycle),
        ("--controller", args.controller),
        ("--sensors", args.sensors),
        ("--seed", args.seed),
        ("--roll0-deg", args.roll0_deg),
        ("--path-following", args.path_following),
    ):
        if value is not None:
            raise CliError(f"{option} applies to --model bike only")
    period = period_arg(args.period)
    if period is NULL:  # RiderConfig.period is a number: the rider's laws run sampled only
        raise CliError(
            f"--period: the rider model runs sampled only (a number of seconds), got {args.period!r}"
        )
    base = None if args.config else RiderConfig(**RIDER_CLI_DEFAULTS)
    trunk = args.trunk or (base.trunk if base is not None else None)  # None: --config's, read below
    if args.trunk_series is not None and trunk not in (None, "replay"):  # the file would never be read
        raise CliError(f"--trunk-series is replayed with --trunk replay only, got --trunk {trunk}")
    fields = {
        "radius": args.radius,
        "speed": args.speed,
        "duration": args.duration,
        "trunk": args.trunk,
        "series_csv": args.trunk_series,
        "period": period,
        "transient": args.transient,
    }
    cfg = build_config(RiderConfig, args, base=base, fields=fields)
    check_transient(cfg, given=args.transient is not None)
    # a series with a trunk from --config other than replay: RiderConfig refuses it, naming both fields
    if cfg.trunk == "replay" and cfg.series_csv:
        trunk_series(cfg.series_csv)  # a bad file is named now, before the riderless run
    return cfg


def trunk_series(path):
    """The trunk torque series of --trunk-series, a bad file a CliError naming it."""
    from bikebot_drake.rider.trunk import TrunkTorqueSeries

    path = input_file(path, "--trunk-series")
    try:
        return TrunkTorqueSeries.load_csv(path)
    except UnicodeDecodeError as e:
        raise CliError(f"--trunk-series: {path}: {not_utf8(e)}") from None
    except ValueError as e:
        why = str(e).removeprefix("TrunkTorqueSeries: ")
        raise CliError(f"--trunk-series: {why if str(path) in why else f'{path}: {why}'}") from None


def _progress_bar(config, desc: str):
    """A tqdm bar over the simulated seconds of ``config``'s run, and the
    callback that moves it (run's ``progress``)."""
    from tqdm import tqdm

    bar = tqdm(total=round(config.run_duration, 3), desc=desc, unit="sim s", leave=False,
               bar_format="{desc}: {n:.0f}/{total:.0f} s simulated [{elapsed}<{remaining}]")  # fmt: skip

    def update(t):
        if t - bar.n >= 1.0 or t >= bar.total:
            bar.update(t - bar.n)

    return bar, update


def run_simulation(config, out, json_path=None, *, progress: str | None = None, observe=None) -> int:
    """Simulate ``config``, write config.yaml, the series, the metrics and
    the figures to ``out``, print the summary; 0 if the run completed.
    ``progress``: a label, to show a progress bar on stderr during the run;
    ``observe``: called with (t, plant state) after each step (a live view)."""
    from bikebot_drake.loop.run import run
    from bikebot_drake.viz.common import save_figure
    from bikebot_drake.viz.gyro import plot_gyro_run
    from bikebot_drake.viz.tracking import plot_tracking

    out = Path(out)
    check_writable(json_path)
    save_run_config(out / "config.yaml", config)
    with warnings.catch_warnings(record=True) as caught:  # the config's own warnings, printed below
        warnings.simplefilter("always")
        if progress is None:
            result = run(config=config, observe=observe)
        else:
            bar, update = _progress_bar(config, progress)
            with bar:
                result = run(config=config, progress=update, observe=observe)
    paths = result.save(out)
    fig_paths = save_figure(plot_tracking(result), out / "tracking")
    if config.uses_gyro:
        fig_paths = save_figure(plot_gyro_run(result), out / "gyro") + fig_paths
    if json_path:
        write_json(json_path, paths["json"].read_text())
    m = result.metrics
    curved = config.scenario in ("circle", "figure8", "figure8-smooth")
    shape = f"{config.scenario} R={config.radius:g} m" if curved else config.scenario
    standstill = config.scenario == "stationary"  # no speed, no path: the bike stays where it is
    print(
        f"{shape}{'' if standstill else f' v={config.speed:g} m/s'}: {m['end_cause']} "
        f"at t = {m['sim_time_s']:.2f} s (real-time factor {m['real_time_factor']:.1f})"
    )
    if m.get("model") == "whipple":
        print(
            f"Whipple ({m['bicycle']}): steer torque peak {m['steer_torque_peak_Nm']:.2f} N m (demand "
            f"{m['steer_torque_demand_peak_Nm']:.2f})"
        )
    if m.get("model") == "whipple" and m["steer_torque_max_Nm"] is not None:
        print(
            f"after {config.transient:g} s: steer torque max {m['steer_torque_max_Nm']:.2f} N m, saturated "
            f"{100 * m['steer_torque_saturated_fraction']:.1f} % of samples; servo error max "
            f"{m['steer_servo_error_max_deg']:.2f} deg; rear torque max {m['rear_torque_max_Nm']:.2f} N m"
        )
    if m["position_error_mean_m"] is not None and not standstill:
        print(
            f"after {config.transient:g} s: position error mean {m['position_error_mean_m']:.4f} m, "
            f"std {m['position_error_std_m']:.4f} m, max {m['position_error_max_m']:.4f} m; "
            f"roll error max {m['roll_error_max_deg']:.3f} deg; steering max {m['steer_max_deg']:.1f} deg"
        )
    if config.path_following.enabled:
        print(
            f"path following: time lost {m['time_lost_s']:.2f} s against the nominal schedule "
            f"(nominal time reached {m['nominal_time_reached_s']:.2f} s); slowest progress rate "
            f"{m['progress_rate_min']:.3f}"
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
    for w in caught:  # once each, and not those already printed as notes
        text = str(w.message)
        if not any(problem in text for problem in m.get("orbit_problems") or []):
            print(f"note: {text}")
    print(f"wrote {fig_paths[0]} (also .pdf, .svg), {paths['series']}, {paths['json']}")
    return 0 if m["completed"] else 1


def run_rider(config, out, json_path=None, *, compare: bool = True) -> int:
    """The bikebot-rider "8" (and controller C riderless on it), written to
    ``out`` with its config.yaml; 0 if the rider run completed."""
    from bikebot_drake.rider.scenarios import run_rider_scenario

    out = Path(out)
    check_writable(json_path)
    save_run_config(out / "config.yaml", config)
    res = run_rider_scenario(config, out, compare=compare)
    if json_path:
        write_json(json_path, Path(res["paths"][-1]).read_text())
    for name in ("rider", "riderless"):
        m = res[name]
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
    print(f"wrote {res['paths'][0]} (also .pdf, .svg), {res['paths'][-1]}")
    return 0 if res["rider"]["completed"] else 1


def simulate(args) -> int:
    if args.model == "rider":
        if args.meshcat:
            raise CliError("--meshcat shows the riderless bike only (--model bike)")
        return run_rider(rider_config(args), args.out, args.json, compare=not args.no_compare)
    if args.meshcat:
        if args.model != "bike":
            raise CliError(f"--meshcat shows the kinematic bike (--model bike), not --model {args.model}")
        return simulate_in_meshcat(simulation_config(args), Path(args.out), args.json)
    return run_simulation(simulation_config(args), args.out, args.json)


def simulate_in_meshcat(config, out: Path, json_path=None, wait_s: float = 30.0) -> int:
    """The run of ``config`` in a Meshcat server: shown live as it is
    simulated, held to real time, when a browser is connected (waiting
    ``wait_s`` for one when the terminal is interactive; otherwise the run
    goes at full speed), then recorded for the viewer's Animations control
    and saved as ``out/meshcat.html``; interactively, the server stays
    until Enter. Returns run_simulation's status.

    The Meshcat is destroyed here, on the thread that made it, before
    returning: the run leaves it in a reference cycle, and Drake aborts the
    process when a Meshcat is destroyed on another thread (which Python's
    cyclic collector may pick, e.g. a Dask client's event loop later in the
    same process)."""
    import gc

    try:
        return _simulate_in_meshcat(config, out, json_path, wait_s)
    finally:
        gc.collect()  # the cycle that holds the Meshcat, collected on this thread


def _simulate_in_meshcat(config, out: Path, json_path, wait_s: float) -> int:
    import sys
    import time

    from pydrake.geometry import Meshcat

    from bikebot_drake.loop.run import Result
    from bikebot_drake.viz.animation import LiveView, animate

    meshcat = Meshcat()
    interactive = sys.stdin.isatty()
    print(f"Meshcat at {meshcat.web_url()}: open it to watch the run")
    deadline = time.monotonic() + (wait_s if interactive else 0.0)
    while meshcat.GetNumActiveConnections() == 0 and time.monotonic() < deadline:
        time.sleep(0.1)
    view = LiveView(meshcat, config) if meshcat.GetNumActiveConnections() else None
    code = run_simulation(config, out, json_path, observe=view)
    result = Result.load(out)
    animate(result, meshcat=meshcat)  # the recording: the viewer's Animations control replays it
    path = out / "meshcat.html"
    path.write_text(meshcat.StaticHtml())
    print(f"wrote {path} (the recorded run, plays offline)")
    if interactive:
        input("Meshcat server running; press Enter to stop it ")
    return code


# -- animate --------------------------------------------------------------------


def add_animate(sub):
    an = sub.add_parser(
        "animate", help="3D animation of a run (Meshcat), as one HTML file that plays offline"
    )
    add_run_options(an)
    an.add_argument(
        "--out", default="out/run.html", help="HTML file (default out/run.html); the run goes to OUT_data/"
    )
    an.add_argument("--result", help="animate a run saved by `bikebot simulate --out DIR` instead")
    an.add_argument("--fps", type=float, default=30.0, help="animation frames per s, 1 to 240 (default 30)")
    return an


def animate(args) -> int:
    from bikebot_drake.loop.run import Result
    from bikebot_drake.viz.animation import check_fps, network_references, write_html

    try:  # before a simulation that may take minutes
        check_fps(args.fps)
    except ValueError as e:
        raise CliError(f"--{e}") from None
    if args.model != "bike":
        raise CliError("animate shows the riderless bike only (--model bike)")
    code = 0
    if args.result:
        if not (Path(args.result) / "result.json").is_file():
            raise CliError(f"--result: no saved run in {args.result!r} (expected result.json, series.npz)")
        result = Result.load(args.result)
    else:  # simulate exactly as `bikebot simulate` does, next to the HTML file
        data_dir = Path(str(Path(args.out).with_suffix("")) + "_data")
        code = run_simulation(simulation_config(args), data_dir, args.json)
        result = Result.load(data_dir)
    path = write_html(result, args.out, fps=args.fps)
    remote = network_references(path.read_text())
    print(f"wrote {path} ({path.stat().st_size / 1e6:.1f} MB, {result.t[-1]:.1f} s of motion)")
    if remote:
        print("note: the page loads " + ", ".join(remote) + " from the network")
    return code

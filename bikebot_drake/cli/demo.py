"""``bikebot demo``: the headline job (README quick start)."""

from __future__ import annotations

import logging
import math
from pathlib import Path

from bikebot_drake.cli._common import CliError
from bikebot_drake.cli.simulate import run_open_loop, run_simulation


def add_demo(sub):
    demo = sub.add_parser("demo", help="run the most complete job the project has")
    demo.add_argument("--out", default="out", help="output folder (default out/)")
    demo.add_argument("--quick", action="store_true", help='a 15 s "8" instead of 60 s (for tests)')
    return demo


def demo(args) -> int:
    """Everything into --out:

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
    from bikebot_drake.loop.run import Result
    from bikebot_drake.params import BikebotParams
    from bikebot_drake.scenarios.open_loop import OpenLoopConfig
    from bikebot_drake.simulation import SimulationConfig
    from bikebot_drake.viz.animation import write_html
    from bikebot_drake.viz.diagrams import CONFIGS, render

    out = Path(args.out)
    p = BikebotParams()
    # Rounded to 6 digits (314.159 rad/s), the value the README's demo numbers were measured at.
    omega_s = float(f"{2 * p.omega_s:.6g}")
    need = momentum_for_orbit(p, OrbitGains())
    if not orbit_requirements(p.replace(omega_s=omega_s), OrbitGains()).feasible:
        raise CliError(f"the demo's flywheel ({omega_s:g} rad/s) cannot hold the 2 deg orbit")
    print("== 1. open-loop fall")
    run_open_loop(OpenLoopConfig(roll0=math.radians(1.0), duration=3.0), out)
    print(
        f"== 2. switching (Fig. 11), flywheel at {omega_s:.1f} rad/s ({p.I_z * omega_s:.2f} N m s; "
        f"Table 1: {p.I_z * p.omega_s:.2f}; the 2 deg orbit needs {need:.2f})"
    )
    switching_cfg = SimulationConfig(scenario="switching", speed=2.0, params=p.replace(omega_s=omega_s))
    run_simulation(switching_cfg, out / "switching", progress="switching")
    switching = Result.load(out / "switching")
    # Meshcat logs the address of its server, which stops when the demo ends: not worth a line
    drake_log = logging.getLogger("drake")
    level = drake_log.level
    drake_log.setLevel(logging.WARNING)
    try:
        html = write_html(switching, out / "switching" / "run.html")
    finally:
        drake_log.setLevel(level)
    print(f"wrote {html} (3D animation, opens offline)")
    print('== 3. the "8" under C-bar (Fig. 6)')
    eight_cfg = SimulationConfig(
        scenario="figure8",
        radius=6.0,
        speed=2.1,
        duration=15.0 if args.quick else 60.0,
        controller="Cbar",
        sensors="paper",
    )
    run_simulation(eight_cfg, out / "figure8_cbar", progress='"8"')
    eight = Result.load(out / "figure8_cbar")
    print("== 4. diagrams")
    diagram_paths = [path for name in CONFIGS for path in render(name, out / "diagrams")]
    files = {
        "open-loop fall": out / "open_loop_fall.png",
        "switching figure (Fig. 11)": out / "switching" / "gyro.png",
        "switching tracking figure": out / "switching" / "tracking.png",
        "switching animation": html,
        "switching series and metrics": out / "switching" / "result.json",
        "switching config": out / "switching" / "config.yaml",
        '"8" under C-bar (Fig. 6)': out / "figure8_cbar" / "tracking.png",
        '"8" gyro figure (C-bar)': out / "figure8_cbar" / "gyro.png",
        '"8" series and metrics': out / "figure8_cbar" / "result.json",
        '"8" config': out / "figure8_cbar" / "config.yaml",
        "open-loop series and metrics": out / "open_loop_fall.json",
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

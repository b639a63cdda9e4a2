"""``bikebot handover``: the gyro's region of attraction at the hand-over,
as a function of the pivot angle and rate at the switch, with the hand-over
states of switching runs on it (docs/gyro.md, issue 13 part 3)."""

from __future__ import annotations

import json
import math
from pathlib import Path

from bikebot_drake.cli._common import (
    CliError,
    add_params_options,
    build_config,
    check_writable,
    figures_relative,
    positive,
    positive_int_type,
    save_run_config,
)


def _floats(text: str, option: str, unit: str) -> list[float]:
    try:
        values = [float(t) for t in text.split(",") if t.strip()]
    except ValueError:
        raise CliError(f"{option} {text!r}: expected a comma list of numbers ({unit})") from None
    if not values or not all(math.isfinite(v) for v in values):
        raise CliError(f"{option} {text!r}: expected a non-empty comma list of finite numbers ({unit})")
    return values


def add_handover(sub):
    ho = sub.add_parser(
        "handover",
        help="the gyro's region of attraction against the pivot angle and rate at the switch, with the "
        "hand-over states of switching runs",
    )
    ho.add_argument("--pivots-deg", default="-40,-20,0,20,40", help="pivot angles of the regions (deg)")
    ho.add_argument("--pivot-rates", default="-1,0,1", help="held pivot rates of the regions (rad/s)")
    ho.add_argument("--grid", type=positive_int_type("--grid", 3), default=41, help="points per axis (>= 3)")
    ho.add_argument("--horizon", default="10", help="s, horizon of the recovery criterion (default 10)")
    ho.add_argument("--controllers", default="C,Cbar", help="moving laws of the switching runs (C, Cbar)")
    ho.add_argument(
        "--seeds",
        type=positive_int_type("--seeds", 0),
        default=1,
        help="seeded switching runs per law (0: none)",
    )
    ho.add_argument("--speed", default="2", help="m/s, cruise speed of the switching runs (default 2)")
    ho.add_argument(
        "--sensors", default="ideal", help="sensors of the switching runs: ideal, paper or both (ideal,paper)"
    )
    ho.add_argument("--out", default="out/handover", help="output folder")
    ho.add_argument("--json", help="summary JSON (default OUT/handover.json)")
    add_params_options(ho, what="a config field of the switching runs (params too: the regions use them)")
    return ho


def handover(args) -> int:
    from bikebot_drake._io import write_atomic
    from bikebot_drake.analysis.handover import handover_study
    from bikebot_drake.analysis.roa import RoaConfig
    from bikebot_drake.simulation import SimulationConfig

    check_writable(args.json)
    pivots = _floats(args.pivots_deg, "--pivots-deg", "deg")
    rates = _floats(args.pivot_rates, "--pivot-rates", "rad/s")
    horizon = positive(args.horizon, "--horizon", "a number of seconds")
    controllers = [c.strip() for c in args.controllers.split(",") if c.strip()]
    bad = [c for c in controllers if c not in ("C", "Cbar")]
    if bad or not controllers:
        raise CliError(f"--controllers {args.controllers!r}: expected a comma list of C, Cbar")
    speed = positive(args.speed, "--speed", "a speed in m/s")
    sensors = [x.strip() for x in args.sensors.split(",") if x.strip()]
    if not sensors or any(x not in ("ideal", "paper") for x in sensors):
        raise CliError(f"--sensors {args.sensors!r}: expected ideal, paper or ideal,paper")
    base = build_config(SimulationConfig, args, fields=dict(scenario="switching", speed=speed))
    p = base.params
    too_far = [v for v in pivots if abs(math.radians(v)) > p.phi_w_max]
    if too_far:
        raise CliError(
            f"--pivots-deg: {too_far[0]:g} deg is beyond phi_w^max = {math.degrees(p.phi_w_max):g} deg"
        )
    too_fast = [v for v in rates if abs(v) > p.u_w_max]
    if too_fast:
        raise CliError(f"--pivot-rates: {too_fast[0]:g} rad/s is beyond u_w^max = {p.u_w_max:g} rad/s")
    cfg = RoaConfig(speed=0.0, controller="gyro", grid=args.grid, horizon=horizon, params=p)
    runs = {f"{c}, {x} sensors, seed {s}": base.replace(controller=c, sensors=x, seed=s)
            for x in sensors for c in controllers for s in range(args.seeds)}  # fmt: skip
    out = Path(args.out)
    save_run_config(out / "config.yaml", roa=cfg, switching=base, pivots_deg=pivots, pivot_rates=rates,
                    controllers=controllers, sensors=sensors, seeds=args.seeds)  # fmt: skip
    study = handover_study(cfg, runs, pivots_deg=pivots, pivot_rates=rates)
    # matplotlib (0.45 s) only now: a refused option exits before it (docs/performance.md)
    from bikebot_drake.viz.common import save_figure
    from bikebot_drake.viz.switching_speeds import plot_handover_regions

    study["figure"] = str(save_figure(plot_handover_regions(study), out / "handover_roa")[0])
    json_path = Path(args.json or out / "handover.json")
    json_path.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(json_path, json.dumps(figures_relative(study, json_path), indent=2) + "\n")
    print(f"gyro region at standstill, I_z omega_s = {study['momentum_N_m_s']:.3f} N m s (deg x deg/s):")
    for r in study["regions"]:
        print(f"  pivot {r['pivot_deg']:+6.1f} deg, held rate {r['pivot_rate_rad_s']:+5.2f} rad/s: "
              f"{r['area_deg2_per_s']:6.1f}")  # fmt: skip
    for label, rec in study["runs"].items():
        print(f"{label} ({rec['end_cause']}):")
        for h in rec["handovers"]:
            said = "" if "recovers" not in h else ("  recovers" if h["recovers"] else "  does NOT recover")
            print(f"  {h['from']}->{h['to']} at {h['time_s']:.2f} s: roll {h['roll_deg']:+.2f} deg, "
                  f"{h['roll_rate_deg_s']:+.2f} deg/s, pivot {h['pivot_deg']:+.1f} deg, "
                  f"{h['pivot_rate_rad_s']:+.3f} rad/s, steer {h['steer_deg']:+.1f} deg, "
                  f"{h['speed_mps']:.2f} m/s{said}")  # fmt: skip
    print(f"wrote {json_path}, {study['figure']} (also .pdf, .svg)")
    return 0

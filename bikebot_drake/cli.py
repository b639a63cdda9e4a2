"""The ``bikebot`` command. It parses arguments and calls the package; the
work itself lives in the package's functions.

    bikebot demo [--out DIR]
    bikebot open-loop [--roll0-deg D] [--speed V] [--steer-deg D]
                      [--duration T] [--set NAME=VALUE ...] [--params FILE]
                      [--out DIR] [--json FILE]
    bikebot params [--set NAME=VALUE ...] [--params FILE] [--json FILE]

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


def _params(args) -> BikebotParams:
    p = BikebotParams()
    if getattr(args, "params", None):
        path = Path(args.params)
        if not path.is_file():
            raise CliError(f"--params: no such file {str(path)!r}")
        try:
            p = BikebotParams.load(path)
        except json.JSONDecodeError as e:
            raise CliError(f"--params: {path} is not valid JSON ({e.msg}, line {e.lineno})") from None
    changes = {}
    for item in getattr(args, "set", None) or []:
        name, sep, value = item.partition("=")
        if not sep:
            raise CliError(f"--set expects NAME=VALUE, got {item!r}")
        try:
            changes[name.strip()] = float(value)
        except ValueError:
            raise CliError(f"--set {name}: {value!r} is not a number") from None
    return p.replace(**changes) if changes else p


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
            help="override a parameter (SI units), repeatable, e.g. --set omega_s=300",
        )
        sp.add_argument("--params", metavar="FILE", help="parameters JSON (from `bikebot params --json`)")

    demo = sub.add_parser("demo", help="run the most complete job the project has")
    demo.add_argument("--out", default="out", help="output folder (default out/)")

    ol = sub.add_parser("open-loop", help="release the bike with no actuation")
    ol.add_argument("--roll0-deg", type=float, default=1.0, help="initial roll, deg (default 1)")
    ol.add_argument("--speed", type=float, default=0.0, help="initial speed, m/s (default 0)")
    ol.add_argument("--steer-deg", type=float, default=0.0, help="initial steering angle, deg")
    ol.add_argument("--duration", type=float, default=3.0, help="s (default 3)")
    ol.add_argument("--out", default="out", help="output folder (default out/)")
    ol.add_argument("--json", help="also write the metrics JSON here")
    add_params_options(ol)

    pa = sub.add_parser("params", help="print the parameter table or save it as JSON")
    pa.add_argument("--json", help="write the parameters to this JSON file")
    add_params_options(pa)
    return ap


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    try:
        if args.command == "demo":
            args.roll0_deg, args.speed, args.steer_deg, args.duration, args.json = 1.0, 0.0, 0.0, 3.0, None
            return _cmd_open_loop(args)
        if args.command == "open-loop":
            return _cmd_open_loop(args)
        return _cmd_params(args)
    except (CliError, ValueError) as e:
        print(f"bikebot {args.command}: error: {e}", file=sys.stderr)
        return 2
    except OSError as e:
        print(f"bikebot {args.command}: error: {e.strerror}: {e.filename}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

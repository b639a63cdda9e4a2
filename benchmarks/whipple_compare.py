"""The kinematic plant against the Whipple bicycle on the paper's scenarios,
a steer-servo bandwidth sweep and a speed sweep (docs/whipple.md):

    python benchmarks/whipple_compare.py --out out/whipple/compare [--workers 2] [--fresh] [--quick]

runs on the sweep engine (a local Dask cluster of --workers processes, or
the cluster at --scheduler) and writes out/whipple/compare/whipple_compare.json
(the table), rows/ (the result store: one JSON per item, keyed by the hash
of its full config; a rerun reuses a row only when its stored config equals
the requested one) and whipple_compare.png/.pdf/.svg.
"""

from __future__ import annotations

import argparse
import sys

from bikebot_drake.cli._common import add_engine_options
from bikebot_drake.scenarios.whipple_compare import (
    bandwidth_items,
    compare_whipple,
    paper_items,
    speed_items,
)
from bikebot_drake.sweeps.engine import check_engine


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/whipple/compare")

    def error(message):  # one line, exit 2, as the bikebot commands
        print(f"whipple_compare.py: error: {message}", file=sys.stderr)
        raise SystemExit(2)

    ap.error = error
    add_engine_options(ap, workers_flag="--workers")
    ap.add_argument("--quick", action="store_true", help="2 s runs of the line and the 8 only (a smoke test)")
    args = ap.parse_args(argv)
    try:
        check_engine(args.workers, args.scheduler)
    except ValueError as e:
        ap.error(str(e))
    if args.quick:
        items = [
            it for it in paper_items(duration=2.0, transient=1.0) if it["label"] in ("line C", "figure8 C")
        ]
    else:
        items = paper_items() + bandwidth_items() + speed_items()
    try:
        table = compare_whipple(
            out_dir=args.out, items=items, workers=args.workers, scheduler=args.scheduler, fresh=args.fresh,
            progress=sys.stderr.isatty(),
        )  # fmt: skip
    except KeyboardInterrupt:
        print("interrupted: the finished rows are kept in the store; rerun to resume", file=sys.stderr)
        return 130
    from bikebot_drake.viz.common import save_figure
    from bikebot_drake.viz.whipple import plot_whipple_compare

    paths = save_figure(plot_whipple_compare(table), f"{args.out}/whipple_compare")
    print(f"wrote {args.out}/whipple_compare.json, {paths[0]} (also .pdf, .svg)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

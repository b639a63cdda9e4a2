"""The kinematic plant against the Whipple bicycle on the paper's scenarios,
a steer-servo bandwidth sweep and a speed sweep (docs/whipple.md):

    python benchmarks/whipple_compare.py --out out/whipple/compare [--workers 2] [--quick]

writes out/whipple/compare/whipple_compare.json (the table), rows/ (one
JSON per item; an existing one is reused) and whipple_compare.png/.pdf/.svg.
"""

from __future__ import annotations

import argparse

from bikebot_drake.scenarios.whipple_compare import (
    bandwidth_items,
    compare_whipple,
    paper_items,
    speed_items,
)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/whipple/compare")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--quick", action="store_true", help="2 s runs of the line and the 8 only (a smoke test)")
    args = ap.parse_args(argv)
    if args.quick:
        items = [
            it for it in paper_items(duration=2.0, transient=1.0) if it["label"] in ("line C", "figure8 C")
        ]
    else:
        items = paper_items() + bandwidth_items() + speed_items()
    table = compare_whipple(out_dir=args.out, items=items, workers=args.workers)
    from bikebot_drake.viz.common import save_figure
    from bikebot_drake.viz.whipple import plot_whipple_compare

    paths = save_figure(plot_whipple_compare(table), f"{args.out}/whipple_compare")
    print(f"wrote {args.out}/whipple_compare.json, {paths[0]} (also .pdf, .svg)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

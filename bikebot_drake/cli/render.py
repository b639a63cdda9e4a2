"""``bikebot diagram``: the closed-loop diagrams, rendered with Graphviz."""

from __future__ import annotations


def add_diagram(sub):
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
    return dg


def diagram(args) -> int:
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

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
    dg.add_argument(
        "--style",
        default="drake",
        choices=["drake", "paper"],
        help="drake: Drake's graph of the Diagram (<config>.*); paper: a block diagram in the manner "
        "of the paper's Fig. 2, paper names and signal symbols (<config>_paper_<width>.*) (default drake)",
    )
    dg.add_argument(
        "--width",
        default="single",
        choices=["single", "double"],
        help="paper style: fit a single (3.5 in) or double (7 in) journal column at 8 pt (default single)",
    )
    dg.add_argument("--no-sensors", action="store_true", help="paper style: leave the sensors block out")
    dg.add_argument("--loggers", action="store_true", help="drake style: show the logger sinks too")
    dg.add_argument("--out", default="diagrams", help="output folder (default diagrams/)")
    dg.add_argument(
        "--format",
        default=None,
        help="comma-separated: svg, png, pdf (default svg,png; svg,pdf for --style paper)",
    )
    dg.add_argument("--depth", type=int, default=1, help="drake style: subsystem depth to expand (default 1)")
    return dg


def diagram(args) -> int:
    import shutil

    from bikebot_drake.viz.diagrams import render

    spec = args.format or ("svg,pdf" if args.style == "paper" else "svg,png")
    formats = [f.strip() for f in spec.split(",") if f.strip()]
    paths = render(
        args.config,
        args.out,
        formats,
        args.depth,
        style=args.style,
        width=args.width,
        sensors=not args.no_sensors,
        loggers=args.loggers,
    )
    if shutil.which("dot") is None:
        print(
            "Graphviz 'dot' not found: wrote the .dot file only; "
            "install it with: sudo apt-get install graphviz"
        )
    print("wrote " + ", ".join(str(p) for p in paths))
    return 0

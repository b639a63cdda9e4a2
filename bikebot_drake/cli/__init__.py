"""The ``bikebot`` command: it parses arguments and calls the package; the
work itself lives in the package's functions. One module per command group:

    simulate.py  simulate, open-loop, animate
    analysis.py  params, gains, linearize, eigs, orbit-feasibility, roa, study, compare, campaign
    handover.py  handover
    render.py    diagram
    demo.py      demo

    bikebot simulate [--config FILE.yaml] [--scenario ...] [--set KEY=VALUE ...] [--out DIR] [--json FILE]
    bikebot --version

Every run writes its full config (config.yaml, or STEM.config.yaml beside a
figure STEM.png) with its results; ``--set`` takes dotted keys
(``gains.a0=180``) or their short names (``a0=180``), see
:mod:`bikebot_drake.config`. A bad option value exits with status 2 and a
one-line message; Ctrl-C exits with status 130 and one line, keeping what
the command had finished.
"""

from __future__ import annotations

import argparse
import os
import sys

from bikebot_drake import __version__
from bikebot_drake.cli import analysis, demo, handover, render, simulate
from bikebot_drake.cli._common import CliError

#: command -> (function adding its parser to the subparsers, function running it)
COMMANDS = {
    "demo": (demo.add_demo, demo.demo),
    "open-loop": (simulate.add_open_loop, simulate.open_loop),
    "simulate": (simulate.add_simulate, simulate.simulate),
    "animate": (simulate.add_animate, simulate.animate),
    "study": (analysis.add_study, analysis.study),
    "compare": (analysis.add_compare, analysis.compare),
    "gains": (analysis.add_gains, analysis.gains),
    "linearize": (analysis.add_linearize, analysis.linearize),
    "eigs": (analysis.add_eigs, analysis.eigs),
    "orbit-feasibility": (analysis.add_orbit_feasibility, analysis.orbit_feasibility),
    "roa": (analysis.add_roa, analysis.roa),
    "handover": (handover.add_handover, handover.handover),
    "campaign": (analysis.add_campaign, analysis.campaign),
    "params": (analysis.add_params, analysis.params),
    "diagram": (render.add_diagram, render.diagram),
}

#: Exit status of a command ended by Ctrl-C (128 + SIGINT), as a shell reports it.
EXIT_INTERRUPTED = 130


class UsageError(Exception):
    """A malformed command line (argparse's error), reported in one line."""

    def __init__(self, prog: str, message: str):
        super().__init__(message)
        self.prog = prog


class _Parser(argparse.ArgumentParser):
    """argparse's parser, its errors one line (no usage block) for main."""

    def error(self, message):
        raise UsageError(self.prog, f"{message} (see {self.prog} --help)")


def parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="bikebot", description="Gyro-balanced bikebot in Drake")
    ap.add_argument("--version", action="version", version=f"bikebot {__version__}")
    sub = ap.add_subparsers(dest="command", required=True)
    for add, _ in COMMANDS.values():
        add(sub)
    return ap


def main(argv=None) -> int:
    try:
        args = parser().parse_args(argv)
    except UsageError as e:
        print(f"{e.prog}: error: {e}", file=sys.stderr)
        return 2
    _, run = COMMANDS[args.command]
    try:
        return run(args)
    except KeyboardInterrupt:
        print(f"bikebot {args.command}: interrupted; finished results are kept", file=sys.stderr)
        return EXIT_INTERRUPTED
    except (CliError, ValueError) as e:
        print(f"bikebot {args.command}: error: {e}", file=sys.stderr)
        return 2
    except OSError as e:
        print(f"bikebot {args.command}: error: {e.strerror}: {e.filename}", file=sys.stderr)
        return 2


def entry() -> None:
    """The ``bikebot`` console script: :func:`main`, and its status as the
    process's. After Ctrl-C the process ends at once (``os._exit``, output
    flushed): everything finished is on disk already (the result store
    writes each item atomically as it arrives, and a sweep's workers are
    killed), and the interpreter's own shutdown (distributed's, Drake's and
    multiprocessing's exit hooks) can take more than a second on a loaded
    machine, past the 2 s a Ctrl-C is allowed."""
    status = main()
    if status == EXIT_INTERRUPTED:
        import multiprocessing.util

        multiprocessing.util._exit_function()  # children reaped, semaphores released
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(status)
    sys.exit(status)


__all__ = ["COMMANDS", "CliError", "entry", "main", "parser"]

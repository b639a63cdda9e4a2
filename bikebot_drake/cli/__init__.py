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
import importlib
import os
import signal
import sys

from bikebot_drake import __version__


def _lazy(module: str, name: str):
    """``bikebot_drake.cli.<module>.<name>``, imported when first called.
    The command modules (numpy, yaml, the package) are imported by
    :func:`main` after its Ctrl-C handler is in place, so that a Ctrl-C
    during those imports ends the command with its one line too; before
    that, only the interpreter's start and this module's few lines run."""

    def call(*args, **kwargs):
        return getattr(importlib.import_module(f"bikebot_drake.cli.{module}"), name)(*args, **kwargs)

    call.__name__ = call.__qualname__ = name
    call.__doc__ = f"bikebot_drake.cli.{module}.{name}, imported on first call."
    return call


#: command -> (function adding its parser to the subparsers, function running it)
COMMANDS = {
    command: (_lazy(module, add), _lazy(module, run))
    for command, module, add, run in (
        ("demo", "demo", "add_demo", "demo"),
        ("open-loop", "simulate", "add_open_loop", "open_loop"),
        ("simulate", "simulate", "add_simulate", "simulate"),
        ("animate", "simulate", "add_animate", "animate"),
        ("study", "analysis", "add_study", "study"),
        ("compare", "analysis", "add_compare", "compare"),
        ("gains", "analysis", "add_gains", "gains"),
        ("linearize", "analysis", "add_linearize", "linearize"),
        ("eigs", "analysis", "add_eigs", "eigs"),
        ("orbit-feasibility", "analysis", "add_orbit_feasibility", "orbit_feasibility"),
        ("roa", "analysis", "add_roa", "roa"),
        ("handover", "handover", "add_handover", "handover"),
        ("campaign", "analysis", "add_campaign", "campaign"),
        ("params", "analysis", "add_params", "params"),
        ("diagram", "render", "add_diagram", "diagram"),
    )
}


def __getattr__(name):
    # CliError lives in _common (numpy and the package's config): imported on first use
    if name == "CliError":
        from bikebot_drake.cli._common import CliError

        return CliError
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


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


#: While a command runs: the stderr kept for its one line after a Ctrl-C
#: (fd 2 itself then points to /dev/null), and the command's name.
_run_state = {"stderr": None, "command": None}


def main(argv=None, *, _exiting: bool = False) -> int:
    """Run one command; its exit status (0; 2 bad input; 130 Ctrl-C, with
    one line on stderr).

    While it runs, SIGINT (when not ignored) goes to :func:`_on_sigint`,
    and any exception it causes ends the command as interrupted: Drake,
    for one, turns a KeyboardInterrupt during its import into an
    ImportError. ``_exiting`` (the console script): fd 2 is left on
    /dev/null after a Ctrl-C, for the rest of the process's short life."""
    import threading

    handler = signal.getsignal(signal.SIGINT)
    ours = handler is signal.default_int_handler and threading.current_thread() is threading.main_thread()
    _run_state.update(stderr=None, command=None)
    if ours:
        signal.signal(signal.SIGINT, _on_sigint)
    try:
        try:
            status = _main(argv)
        except BaseException:
            if _run_state["stderr"] is None:
                raise
        if _run_state["stderr"] is not None:
            name = " ".join(filter(None, ("bikebot", _run_state["command"])))
            os.write(_run_state["stderr"], f"{name}: interrupted; finished results are kept\n".encode())
            status = EXIT_INTERRUPTED
        return status
    finally:
        if ours:
            signal.signal(signal.SIGINT, handler)
        kept = _run_state["stderr"]
        if kept is not None and not _exiting:
            os.dup2(kept, 2)
            os.close(kept)


def _on_sigint(signum, frame):
    """Ctrl-C: from this moment nothing but the command's one line reaches
    stderr, then KeyboardInterrupt as Python's own handler raises it. A
    sweep's clean-up (the Dask client's loop thread closing its comms, its
    killed workers, garbage-collected coroutines) and Drake (interrupted
    in its import, it logs from C++) can otherwise write a log, a warning
    or an ignored exception with its traceback, from any thread, while the
    command unwinds; so fd 2 itself goes to /dev/null, and :func:`main`
    writes the one line to the stderr kept aside."""
    if _run_state["stderr"] is None:
        sys.stderr.flush()
        _run_state["stderr"] = os.dup(2)
        null = os.open(os.devnull, os.O_WRONLY)
        os.dup2(null, 2)
        os.close(null)
    raise KeyboardInterrupt


def _main(argv) -> int:
    from bikebot_drake.cli._common import CliError

    try:
        args = parser().parse_args(argv)
    except UsageError as e:
        print(f"{e.prog}: error: {e}", file=sys.stderr)
        return 2
    _run_state["command"] = args.command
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
    status = main(_exiting=True)
    if status == EXIT_INTERRUPTED:
        import multiprocessing.util

        sys.stdout.flush()
        sys.stderr.flush()
        # the one line is out: nothing else of this process reaches stderr
        null = os.open(os.devnull, os.O_WRONLY)
        os.dup2(null, 2)
        multiprocessing.util._exit_function()  # children reaped, semaphores released
        sys.stdout.flush()
        os._exit(status)
    sys.exit(status)


__all__ = ["COMMANDS", "CliError", "entry", "main", "parser"]

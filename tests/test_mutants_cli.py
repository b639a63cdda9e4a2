"""The ``bikebot`` command's exit paths in cli/__init__.py, each forced by a
stand-in command (no simulation): 2 and one line for a malformed command
line, a CliError, a ValueError or an OSError; 130 and one line for Ctrl-C,
raised in the command or delivered as a real SIGINT to this process; the
Ctrl-C handler in place only while a command runs, and only where Python's
own handler was (not where SIGINT is ignored, not off the main thread).
Fast, so that mutation testing of the module can select them
(tools/mutation.py); tests/test_cli_exit_status.py runs the real commands."""

from __future__ import annotations

import os
import signal
import threading

import pytest

from bikebot_drake import cli
from bikebot_drake.cli import EXIT_INTERRUPTED, main


@pytest.fixture(autouse=True)
def python_sigint_handler():
    """Python's own SIGINT handler, as in a terminal: a shell starts a
    background job (the suite, or mutmut) with SIGINT ignored, and main
    leaves an ignored SIGINT alone (tested below)."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)


def _stand_in(monkeypatch, command, run):
    add, _ = cli.COMMANDS[command]
    monkeypatch.setitem(cli.COMMANDS, command, (add, run))


def _raises(exc):
    def run(args):
        raise exc

    return run


def test_a_completed_command_returns_its_own_status(monkeypatch, capsys):
    seen = {}

    def run(args):
        seen["args"] = args
        return 1

    _stand_in(monkeypatch, "linearize", run)
    assert main(["linearize", "--speed", "2.5"]) == 1
    assert seen["args"].command == "linearize" and seen["args"].speed == 2.5
    assert capsys.readouterr().err == ""


@pytest.mark.parametrize(
    "argv, line",
    [
        (["no-such-command"], "bikebot: error: argument command: invalid choice: 'no-such-command'"),
        ([], "bikebot: error: the following arguments are required: command"),
        (["linearize", "--speed", "fast"], "bikebot linearize: error: argument --speed: invalid float value"),
        (["simulate", "--nonsense"], "bikebot: error: unrecognized arguments: --nonsense"),
    ],
)
def test_a_malformed_command_line_exits_2_with_one_line(argv, line, capsys):
    assert main(argv) == 2
    captured = capsys.readouterr()
    err = captured.err.strip()
    assert len(err.splitlines()) == 1 and err.startswith(line), err
    prog = line.split(": error")[0]
    assert err.endswith(f"(see {prog} --help)") and "usage:" not in captured.out + captured.err


@pytest.mark.parametrize(
    "exc, text",
    [
        (cli.CliError("--speed: too fast"), "bikebot params: error: --speed: too fast"),
        (ValueError("speed must be > 0"), "bikebot params: error: speed must be > 0"),
        (
            FileNotFoundError(2, "No such file or directory", "/x/y.json"),
            "bikebot params: error: No such file or directory: /x/y.json",
        ),
        (
            PermissionError(13, "Permission denied", "/root/z"),
            "bikebot params: error: Permission denied: /root/z",
        ),
        (KeyboardInterrupt(), "bikebot params: interrupted; finished results are kept"),
    ],
)
def test_each_error_of_a_command_gives_its_status_and_one_line(exc, text, monkeypatch, capsys):
    _stand_in(monkeypatch, "params", _raises(exc))
    status = main(["params"])
    assert status == (EXIT_INTERRUPTED if isinstance(exc, KeyboardInterrupt) else 2)
    captured = capsys.readouterr()
    assert captured.err.strip() == text and captured.out == ""


def test_another_exception_is_not_hidden(monkeypatch):
    _stand_in(monkeypatch, "params", _raises(RuntimeError("a bug")))
    with pytest.raises(RuntimeError, match="a bug"):
        main(["params"])
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def _open_fds():
    return sorted(os.listdir("/proc/self/fd"))


def test_a_real_sigint_ends_the_command_with_130_and_its_one_line(monkeypatch, capfd):
    """SIGINT while the command runs: fd 2 goes to /dev/null (whatever else
    the command writes to stderr is lost, its own "interrupted" print too),
    the one line goes to the stderr kept aside, and fd 2, Python's handler
    and the process's open files are as before."""
    import sys

    during = {}

    def run(args):
        during["handler"] = signal.getsignal(signal.SIGINT)
        try:
            os.kill(os.getpid(), signal.SIGINT)
            for _ in range(10**6):  # the handler runs between bytecodes
                pass
            raise AssertionError("SIGINT did not interrupt the command")
        finally:
            os.write(2, b"noise after the Ctrl-C\n")  # fd 2: /dev/null by now

    _stand_in(monkeypatch, "eigs", run)
    # sys.stderr on fd 2 itself, as in a terminal (capfd's own would bypass fd 2)
    monkeypatch.setattr(sys, "stderr", open(2, "w", closefd=False))  # noqa: SIM115
    capfd.readouterr()
    fds = _open_fds()
    assert main(["eigs"]) == EXIT_INTERRUPTED
    assert during["handler"] is cli._on_sigint
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    assert _open_fds() == fds
    os.write(2, b"fd 2 is back\n")
    err = capfd.readouterr().err
    assert err == "bikebot eigs: interrupted; finished results are kept\nfd 2 is back\n"
    # a second command in the same process starts afresh
    _stand_in(monkeypatch, "eigs", lambda args: 0)
    assert main(["eigs"]) == 0 and cli._run_state == {"stderr": None, "command": "eigs"}


def test_a_sigint_before_the_command_is_known_names_only_bikebot(monkeypatch, capfd):
    """Ctrl-C while the parsers are built (the command modules' imports)."""
    import sys

    _stand_in(monkeypatch, "eigs", lambda args: 0)
    assert main(["eigs"]) == 0  # a finished command before: its name is not kept

    def add(sub):
        os.kill(os.getpid(), signal.SIGINT)
        for _ in range(10**6):
            pass

    monkeypatch.setitem(cli.COMMANDS, "params", (add, lambda args: 0))
    monkeypatch.setattr(sys, "stderr", open(2, "w", closefd=False))  # noqa: SIM115
    capfd.readouterr()
    assert main(["eigs"]) == EXIT_INTERRUPTED
    assert capfd.readouterr().err == "bikebot: interrupted; finished results are kept\n"


@pytest.mark.parametrize("status", [0, 1, 2, EXIT_INTERRUPTED])
def test_the_console_script_exits_with_the_status_and_at_once_after_ctrl_c(status, monkeypatch):
    """``entry``: sys.exit(status); after Ctrl-C, os._exit(130) once the
    children are reaped, with stderr on /dev/null from then on."""
    import multiprocessing.util

    calls = []

    class ExitedError(Exception):
        pass

    def fake_exit(code):
        calls.append(("os._exit", code, os.path.realpath("/proc/self/fd/2")))
        raise ExitedError

    monkeypatch.setattr(cli, "main", lambda _exiting=False: calls.append(("main", _exiting)) or status)
    monkeypatch.setattr(os, "_exit", fake_exit)
    monkeypatch.setattr(multiprocessing.util, "_exit_function", lambda: calls.append(("reaped",)))
    saved = os.dup(2)
    try:
        with pytest.raises(ExitedError if status == EXIT_INTERRUPTED else SystemExit) as info:
            cli.entry()
    finally:
        os.dup2(saved, 2)
        os.close(saved)
    if status == EXIT_INTERRUPTED:
        assert calls == [("main", True), ("reaped",), ("os._exit", 130, os.devnull)]
    else:
        assert info.value.code == status and calls == [("main", True)]


def test_a_lazy_command_imports_its_module_and_forwards_the_arguments():
    call = cli._lazy("_common", "positive")
    assert call.__name__ == call.__qualname__ == "positive"
    assert call.__doc__ == "bikebot_drake.cli._common.positive, imported on first call."
    assert call("2.5", "--speed", what="a number") == 2.5
    with pytest.raises(cli.CliError, match="--speed: 'x' is not a number"):
        call("x", "--speed", what="a number")


def test_with_sigint_ignored_the_handler_is_left_alone(monkeypatch, capsys):
    seen = []
    _stand_in(monkeypatch, "params", lambda args: seen.append(signal.getsignal(signal.SIGINT)) or 0)
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        assert main(["params"]) == 0
        assert seen == [signal.SIG_IGN] and signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, previous)


def test_off_the_main_thread_a_command_runs_without_the_handler(monkeypatch, capsys):
    seen, result = [], {}
    _stand_in(monkeypatch, "params", lambda args: seen.append(signal.getsignal(signal.SIGINT)) or 0)
    thread = threading.Thread(target=lambda: result.setdefault("status", main(["params"])))
    thread.start()
    thread.join()
    assert result == {"status": 0} and seen == [signal.default_int_handler]


def test_version_and_the_lazy_names(capsys):
    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0 and capsys.readouterr().out.strip() == f"bikebot {cli.__version__}"
    from bikebot_drake.cli._common import CliError

    assert cli.CliError is CliError
    with pytest.raises(AttributeError, match="module 'bikebot_drake.cli' has no attribute 'nope'"):
        cli.nope  # noqa: B018
    add, run = cli.COMMANDS["open-loop"]
    assert (add.__name__, run.__name__) == ("add_open_loop", "open_loop")
    assert run.__doc__ == "bikebot_drake.cli.simulate.open_loop, imported on first call."
    # every command's parser is its own subparser, named as the table says
    sub = next(a for a in cli.parser()._actions if a.dest == "command")
    assert sorted(sub.choices) == sorted(cli.COMMANDS)
    for name, p in sub.choices.items():
        assert p.prog == f"bikebot {name}"

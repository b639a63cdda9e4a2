"""Start a `bikebot` command, and interrupt it as Ctrl-C does, for the tests
that a sweep stops within 2 s with exit 130 and one line."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _sigint_as_at_a_terminal() -> None:
    """In the child: SIGINT back to its default. A shell starts background
    jobs (`pytest ... &`, some CI runners) with SIGINT ignored, children
    inherit that, and a Python started with SIGINT ignored installs no
    KeyboardInterrupt handler: the command would never see the Ctrl-C the
    test sends, while a user at a terminal always delivers it."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def start(argv) -> subprocess.Popen:
    """`bikebot ARGV` in a subprocess, on this checkout's package, with
    SIGINT delivered as at a terminal (:func:`_sigint_as_at_a_terminal`)."""
    env = dict(os.environ, PYTHONPATH=str(ROOT), MPLBACKEND="Agg")
    return subprocess.Popen(
        [sys.executable, "-m", "bikebot_drake.cli", *argv],
        cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        preexec_fn=_sigint_as_at_a_terminal,
    )  # fmt: skip


def wait_until(proc: subprocess.Popen, ready, timeout: float) -> None:
    """Poll ``ready()`` until it holds, the command ends, or ``timeout`` s pass."""
    deadline = time.time() + timeout
    while time.time() < deadline and not ready() and proc.poll() is None:
        time.sleep(0.05)


def interrupt(proc: subprocess.Popen) -> str:
    """SIGINT the running command; assert it exits 130 within 2 s with one
    line on stderr and no traceback. Returns its stdout."""
    assert proc.poll() is None, "the command must still be running when interrupted"
    proc.send_signal(signal.SIGINT)
    start_ = time.time()
    try:
        rc = proc.wait(timeout=2.0)
    except subprocess.TimeoutExpired:
        proc.kill()
        raise
    assert time.time() - start_ < 2.0 and rc == 130
    err = proc.stderr.read()
    assert "Traceback" not in err, err  # shown: a rare traceback under load is not yet explained
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "interrupted" in lines[0], err
    return proc.stdout.read()

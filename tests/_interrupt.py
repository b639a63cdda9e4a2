"""Start a `bikebot` command, and interrupt it as Ctrl-C does, for the tests
that a sweep stops within 2 s with exit 130 and one line.

``python -m _interrupt --out DIR`` (tests/ on the path) is the ``bikebot``
console script (``cli.entry``) running one more command, a light sweep on
the real engine (a 2-worker LocalCluster) whose tasks only sleep, which
marks each moment of its life in DIR: "start" (the command runs; Drake is
imported next with --drake, then Dask, and the cluster starts), "up" (the cluster is up), one
file per stored item, "closed" (the engine has closed the cluster; the
summary is being written), "summary.json" (done). A test can Ctrl-C it at
each moment in a second or two instead of a Drake sweep's minute.
"""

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


def start(argv, module: str = "bikebot_drake.cli") -> subprocess.Popen:
    """`bikebot ARGV` (or ``python -m MODULE ARGV``) in a subprocess, on this
    checkout's package, with SIGINT delivered as at a terminal
    (:func:`_sigint_as_at_a_terminal`)."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), str(ROOT / "tests")]), MPLBACKEND="Agg")
    return subprocess.Popen(
        [sys.executable, "-m", module, *argv],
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
    assert "Traceback" not in err, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "interrupted" in lines[0], err
    return proc.stdout.read()


# --- the light sweep ------------------------------------------------------------

ITEMS, NAP_S = 6, 0.3


def nap(seconds: float) -> float:
    """The light sweep's task."""
    time.sleep(seconds)
    return seconds


def _mark(out: Path, name: str, text: str = "") -> None:
    from bikebot_drake._io import write_atomic

    write_atomic(out / name, text)


def _add_nap_sweep(sub) -> None:
    ap = sub.add_parser("nap-sweep")
    ap.add_argument("--out", required=True)
    ap.add_argument("--drake", action="store_true", help="import Drake first, as a sweep's command does")


def _nap_sweep(args) -> int:
    from bikebot_drake.sweeps.engine import run_tasks

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    _mark(out, "start")
    if args.drake:
        import pydrake.systems.framework  # noqa: F401

    def announce(line):
        print(line, flush=True)
        _mark(out, "up")

    done = []

    def keep(key, value):
        done.append(key)
        _mark(out, f"{key}.json", f'{{"result": {value}}}')

    todo = [(f"item{i}", NAP_S) for i in range(ITEMS)]
    try:
        run_tasks(nap, todo, on_result=keep, workers=2, announce=announce)
    except KeyboardInterrupt:
        _mark(out, "summary.partial.json", f'{{"done": {len(done)}}}')
        raise
    _mark(out, "closed")
    time.sleep(1.0)  # the summary of a real sweep takes a moment
    _mark(out, "summary.json", f'{{"done": {len(done)}}}')
    return 0


if __name__ == "__main__":
    from bikebot_drake import cli

    cli.COMMANDS["nap-sweep"] = (_add_nap_sweep, _nap_sweep)
    sys.argv[1:1] = ["nap-sweep"]
    cli.entry()

"""File and process-pool helpers shared by the resumable studies."""

from __future__ import annotations

import json
import os
import signal
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path


def write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` so that a reader sees the old file or the
    whole new one, never a part (same-folder temporary file + os.replace)."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def read_json_or_none(path: Path):
    """The JSON in ``path``, or None when it is missing or not valid JSON
    (a file left half-written by an older version counts as not done)."""
    try:
        return json.loads(Path(path).read_text())
    except (FileNotFoundError, json.JSONDecodeError):
        return None


def _ignore_sigint() -> None:
    # Ctrl-C reaches the whole process group; the parent alone handles it,
    # so that workers die quietly instead of each printing a traceback.
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def pool_map_unordered(fn, arg_tuples, workers: int):
    """Yield fn(*args) for each tuple of ``arg_tuples`` as worker processes
    finish them (any order).

    If the caller stops early (an exception, Ctrl-C's KeyboardInterrupt),
    pending jobs are cancelled and the workers terminated at once instead
    of being waited for: a study stops within a second, keeping the items
    it has already written.
    """
    pool = ProcessPoolExecutor(workers, initializer=_ignore_sigint)
    done = False
    try:
        futures = [pool.submit(fn, *args) for args in arg_tuples]
        for fut in as_completed(futures):
            yield fut.result()
        done = True
    finally:
        if done:
            pool.shutdown(wait=True)
        else:
            # No public API before Python 3.14's terminate_workers().
            procs = dict(getattr(pool, "_processes", None) or {})
            pool.shutdown(wait=False, cancel_futures=True)
            for proc in procs.values():
                if proc.is_alive():
                    proc.terminate()
            for proc in procs.values():
                proc.join(timeout=1.0)

"""The one engine of every sweep: Dask distributed.

By default a sweep starts a :class:`distributed.LocalCluster` of worker
processes on this machine (one thread each: a Drake simulation holds the
GIL), listening on 127.0.0.1 only, dashboard included; ``scheduler`` names
a running cluster instead (``tcp://host:8786``, or ``tls://...`` with the
security settings of Dask's config, docs/distributed.md). Tasks receive
their config as data and build their own diagram (pydrake systems do not
pickle); the results come back here and are stored as each finishes, so a
stopped sweep keeps everything finished, and a worker that dies has its
task rescheduled by the scheduler.

``scheduler="in-process"`` runs the items one after another in this
process without Dask: for a debugger, a profiler, and as the one-process
reference of the throughput figures.
"""

from __future__ import annotations

import contextlib
import logging
import os
import signal
from collections.abc import Callable, Iterable

#: The ``scheduler`` value that runs the items in this process, without Dask.
IN_PROCESS = "in-process"


def check_engine(workers: int, scheduler: str | None) -> None:
    """Raises ValueError for a worker count < 1 or an empty scheduler address."""
    if not (isinstance(workers, int) and workers >= 1):
        raise ValueError(f"--jobs/--workers must be an integer >= 1, got {workers!r}")
    if scheduler is not None and not scheduler.strip():
        raise ValueError("--scheduler: empty address (e.g. tcp://host:8786, or 'in-process')")


@contextlib.contextmanager
def dask_client(*, workers: int = 2, scheduler: str | None = None, announce: Callable[[str], None] = print):
    """A Dask Client: of a new LocalCluster (``workers`` processes, one
    thread each, scheduler and dashboard on 127.0.0.1) or of the running
    cluster at ``scheduler``. ``announce`` gets one line with the dashboard
    address. Closed on exit; on an exception (Ctrl-C) it is closed at once,
    without waiting for the running tasks."""
    from distributed import Client, LocalCluster
    from distributed.deploy.spec import SpecCluster

    cluster = client = None
    before = set(SpecCluster._instances)
    try:
        # Ctrl-C can land while the cluster starts (its nannies spawn worker
        # processes for a second or more on a loaded machine): the start-up
        # is inside the try, so that case is cleaned up like a running sweep.
        if scheduler is None:
            cluster = LocalCluster(
                n_workers=workers,
                threads_per_worker=1,
                processes=True,
                host="127.0.0.1",
                dashboard_address="127.0.0.1:0",  # a free port: several sweeps may run at once
                # the workers' own "distributed" log: CRITICAL only. Their
                # ERROR lines are comm failures at shutdown (a heartbeat to a
                # scheduler that has closed, with its traceback), written to
                # the stderr they inherited, which the Ctrl-C handler of this
                # process cannot silence (a task's own error reaches the
                # client through its future).
                silence_logs=logging.CRITICAL,
            )
            client = Client(cluster)
            where = f"local cluster of {workers} worker process{'es' * (workers != 1)}"
        else:
            client = Client(scheduler, timeout="10s")
            where = f"cluster at {scheduler}"
        announce(f"dask: {where}, dashboard {client.dashboard_link}")
        yield client
        # The graceful close is inside the try too: Ctrl-C can land while it
        # waits for the workers to exit (a second or more on a loaded machine).
        client.close()
        if cluster is not None:
            cluster.close()
    except BaseException:
        _abort(client, set(SpecCluster._instances) - before, local=scheduler is None)
        raise


def _abort(client, clusters, *, local: bool) -> None:
    """Quiet and quick, on an exception (Ctrl-C): the local workers are
    killed, not drained (their tasks' results are not needed; what finished
    is stored already), then the client and the clusters this sweep started
    are closed with short timeouts. Those clusters are also taken off
    distributed's exit hook, which would otherwise retry the close of a
    half-started cluster at exit and print its traceback. Ctrl-C is
    ignored meanwhile (in the main thread): a second one would stop the
    clean-up half-way and leave workers running."""
    import threading

    quiet_dask_logs()
    in_main = threading.current_thread() is threading.main_thread()
    old = signal.signal(signal.SIGINT, signal.SIG_IGN) if in_main else None
    try:
        _close_now(client, clusters, local=local)
    finally:
        if in_main:
            signal.signal(signal.SIGINT, old)


def quiet_dask_logs() -> None:
    """Silence every logger of Dask and what it runs on, for good: after an
    abort, the client's event loop thread goes on closing comms for a
    moment, and what it logs (a closed stream, a cancelled callback, each
    with its traceback) is noise. Setting "distributed" alone is not
    enough: Dask's logging config gives "distributed.client",
    "distributed.gc", "tornado.application" and "bokeh" their own levels
    and stream handlers."""
    roots = ("distributed", "tornado", "asyncio", "bokeh")
    names = [n for n in logging.root.manager.loggerDict if n.split(".")[0] in roots]
    for name in (*roots, *names):
        logging.getLogger(name).setLevel(logging.CRITICAL + 1)


def _close_now(client, clusters, *, local: bool) -> None:
    import multiprocessing

    from distributed.deploy.spec import SpecCluster

    if local:
        for cluster in clusters:
            _kill_workers(cluster)
        # worker processes a nanny was still starting are not in its list yet
        for child in multiprocessing.active_children():
            with contextlib.suppress(Exception):
                os.kill(child.pid, signal.SIGKILL)
    if client is not None:
        with contextlib.suppress(Exception):
            client.close(timeout=0.5)
    for cluster in clusters:
        with contextlib.suppress(Exception):
            cluster.close(timeout=0.5)
        SpecCluster._instances.discard(cluster)


def _kill_workers(cluster) -> None:
    """Kill the local cluster's worker processes now: a graceful close would
    wait for the running task (a Drake simulation cannot be interrupted), and
    their nannies are told first not to start new ones."""
    for nanny in list(cluster.workers.values()):
        with contextlib.suppress(Exception):
            nanny.close_gracefully(reason="sweep interrupted")
            if nanny.pid:
                os.kill(nanny.pid, signal.SIGKILL)


def run_tasks(
    task: Callable,
    todo: Iterable[tuple[str, object]],
    *,
    on_result: Callable[[str, object], None],
    workers: int = 2,
    scheduler: str | None = None,
    total: int | None = None,
    desc: str = "sweep",
    unit: str = "item",
    progress: bool = False,
    announce: Callable[[str], None] = print,
) -> None:
    """Run ``task(payload)`` for each ``(key, payload)`` of ``todo`` on the
    engine and call ``on_result(key, value)`` here as each finishes (any
    order).

    Args:
        task: a module-level function (workers import it by name), taking
            plain data and returning plain data.
        todo: (key, payload) pairs; the payload travels to the worker.
        on_result: stores a finished item (runs in this process).
        workers: processes of the local cluster (ignored with ``scheduler``).
        scheduler: address of a running Dask scheduler, :data:`IN_PROCESS`,
            or None for a local cluster.
        total: items of the whole sweep, for the progress bar (default:
            len(todo)); the ones not in ``todo`` count as done.
        progress: show a tqdm bar on stderr that follows the futures.
        announce: gets the one line naming the cluster and its dashboard.

    Raises:
        KeyboardInterrupt: Ctrl-C; the cluster is shut down at once and the
            finished items have been passed to ``on_result``.
    """
    from tqdm import tqdm

    check_engine(workers, scheduler)
    todo = list(todo)
    total = len(todo) if total is None else total
    bar = tqdm(total=total, initial=total - len(todo), desc=desc, unit=unit, disable=not progress)
    try:
        if not todo:
            return
        if scheduler == IN_PROCESS:
            for key, payload in todo:
                on_result(key, task(payload))
                bar.update()
            return
        from distributed import as_completed

        with dask_client(workers=workers, scheduler=scheduler, announce=announce) as client:
            futures = {client.submit(task, payload, pure=False): key for key, payload in todo}
            for fut in as_completed(futures):
                on_result(futures[fut], fut.result())
                bar.update()
    finally:
        bar.close()

"""The sweep engine's contract (bikebot_drake.sweeps.engine, its docstrings)
checked without a cluster, where mutation testing found it unchecked
(docs/testing.md, Scores). ``distributed`` is replaced by a stand-in module
that records what the engine asks of it, so each test costs milliseconds;
the real LocalCluster is tested in tests/test_distributed.py (localhost
only, a killed worker, Ctrl-C within 2 s). Checked here: the option errors
name the option and value; the in-process scheduler runs each item once,
here, in order; the Dask path submits every item impure and stores each
result under its key; the local cluster is the documented one (one thread
a process, 127.0.0.1, a free dashboard port, the workers' logs silenced);
a graceful close on success and the abort on an exception (workers killed,
short timeouts, Ctrl-C ignored meanwhile and restored, only this sweep's
clusters touched, the exception re-raised)."""

import logging
import multiprocessing
import signal
import sys
import threading
import types

import pytest

from bikebot_drake.sweeps import engine

# ---------------------------------------------------------------- stand-ins


class FakeClient:
    def __init__(self, address, timeout=None, log=None):
        self.address, self.timeout, self.log = address, timeout, log
        self.dashboard_link = "http://127.0.0.1:4242/status"
        self.closes = []
        self.submitted = []

    def close(self, timeout=None):
        self.closes.append(timeout)
        if self.log is not None:
            self.log.append(("client.close", timeout))

    def submit(self, fn, payload, pure=True):
        self.submitted.append((fn, payload, pure))
        return FakeFuture(fn(payload))


class FakeFuture:
    def __init__(self, value):
        self.value = value

    def result(self):
        return self.value


class FakeNanny:
    def __init__(self, pid, log, fail=False):
        self.pid, self.log, self.fail = pid, log, fail

    def close_gracefully(self, reason=None):
        self.log.append(("close_gracefully", self.pid, reason))
        if self.fail:
            raise RuntimeError("comm closed")


class FakeSpecCluster:
    _instances: set = set()


class FakeLocalCluster(FakeSpecCluster):
    def __init__(self, log=None, fail_close=False, **kwargs):
        self.kwargs, self.log, self.fail_close = kwargs, log, fail_close
        self.workers = {}
        self.closes = []
        FakeSpecCluster._instances.add(self)

    def close(self, timeout=None):
        self.closes.append(timeout)
        if self.log is not None:
            self.log.append(("cluster.close", timeout))
        if self.fail_close:
            raise RuntimeError("half-started")


@pytest.fixture
def fake_dask(monkeypatch):
    """A ``distributed`` module of stand-ins; yields a namespace with the
    clients and clusters it made, the order of calls and the signals sent."""
    ns = types.SimpleNamespace(clients=[], clusters=[], log=[], kills=[], children=[])
    FakeSpecCluster._instances = set()

    def client(address, timeout=None):
        c = FakeClient(address, timeout, ns.log)
        ns.clients.append(c)
        return c

    def local_cluster(**kwargs):
        c = FakeLocalCluster(ns.log, **kwargs)
        ns.clusters.append(c)
        return c

    dist = types.ModuleType("distributed")
    dist.Client = client
    dist.LocalCluster = local_cluster
    dist.as_completed = lambda futures: list(futures)[::-1]  # finished in another order
    deploy = types.ModuleType("distributed.deploy")
    spec = types.ModuleType("distributed.deploy.spec")
    spec.SpecCluster = FakeSpecCluster
    dist.deploy, deploy.spec = deploy, spec
    monkeypatch.setitem(sys.modules, "distributed", dist)
    monkeypatch.setitem(sys.modules, "distributed.deploy", deploy)
    monkeypatch.setitem(sys.modules, "distributed.deploy.spec", spec)
    monkeypatch.setattr(engine.os, "kill", lambda pid, sig: ns.kills.append((pid, sig)))
    monkeypatch.setattr(multiprocessing, "active_children", lambda: list(ns.children))
    yield ns
    FakeSpecCluster._instances = set()


@pytest.fixture
def keep_log_levels():
    """Restores every logger's level that quiet_dask_logs may change."""
    manager = logging.root.manager
    before = {n: lg.level for n, lg in manager.loggerDict.items() if isinstance(lg, logging.Logger)}
    roots = {n: logging.getLogger(n).level for n in ("distributed", "tornado", "asyncio", "bokeh")}
    yield
    for n, level in {**before, **roots}.items():
        logging.getLogger(n).setLevel(level)


def square(x):
    return x * x


# ------------------------------------------------------------- check_engine


@pytest.mark.parametrize("workers", [0, -1, 1.5, "2", None])
def test_a_bad_worker_count_is_refused_naming_the_option_and_value(workers):
    with pytest.raises(ValueError) as err:
        engine.check_engine(workers, None)
    assert str(err.value) == f"--jobs/--workers must be an integer >= 1, got {workers!r}"


@pytest.mark.parametrize("scheduler", ["", "  ", "\t"])
def test_an_empty_scheduler_address_is_refused_naming_the_option(scheduler):
    with pytest.raises(ValueError) as err:
        engine.check_engine(1, scheduler)
    assert str(err.value) == "--scheduler: empty address (e.g. tcp://host:8786, or 'in-process')"


@pytest.mark.parametrize(("workers", "scheduler"), [(1, None), (3, "tcp://h:8786"), (1, engine.IN_PROCESS)])
def test_good_engine_options_pass(workers, scheduler):
    assert engine.check_engine(workers, scheduler) is None


# ------------------------------------------------------- run_tasks, in-process


def test_in_process_runs_each_item_once_here_in_order(tqdm_bars, monkeypatch):
    monkeypatch.setattr(engine, "dask_client", lambda **kw: pytest.fail("no Dask in-process"))
    got = []
    engine.run_tasks(
        square,
        iter([("a", 2), ("b", 3), ("c", 4)]),  # any iterable
        on_result=lambda k, v: got.append((k, v, threading.current_thread() is threading.main_thread())),
        scheduler=engine.IN_PROCESS,
        total=5,
        desc="roa",
        unit="point",
        announce=pytest.fail,
    )
    assert got == [("a", 4, True), ("b", 9, True), ("c", 16, True)]
    (b,) = tqdm_bars
    # the items not in todo count as done; the bar is off unless asked for
    assert b.kwargs == {"total": 5, "initial": 2, "desc": "roa", "unit": "point", "disable": True}
    assert b.n == 3 and b.closed


def test_the_bar_defaults_to_the_todo_and_shows_when_asked(tqdm_bars):
    engine.run_tasks(
        square, [("a", 1)], on_result=lambda k, v: None, scheduler=engine.IN_PROCESS, progress=True
    )
    (b,) = tqdm_bars
    assert b.kwargs == {"total": 1, "initial": 0, "desc": "sweep", "unit": "item", "disable": False}
    assert b.n == 1 and b.closed


def test_nothing_to_do_starts_no_engine_and_closes_the_bar(tqdm_bars, monkeypatch):
    monkeypatch.setattr(engine, "dask_client", lambda **kw: pytest.fail("no cluster for nothing"))
    engine.run_tasks(square, [], on_result=pytest.fail, total=4)
    (b,) = tqdm_bars
    assert b.kwargs["total"] == b.kwargs["initial"] == 4 and b.n == 0 and b.closed


def test_bad_engine_options_are_refused_before_anything_runs(tqdm_bars):
    with pytest.raises(ValueError, match="--jobs/--workers"):
        engine.run_tasks(
            pytest.fail, [("a", 1)], on_result=pytest.fail, workers=0, scheduler=engine.IN_PROCESS
        )
    with pytest.raises(ValueError, match="--scheduler"):
        engine.run_tasks(pytest.fail, [("a", 1)], on_result=pytest.fail, scheduler=" ")
    assert tqdm_bars == []


def test_an_error_of_a_task_closes_the_bar_keeping_the_finished_items(tqdm_bars):
    got = []

    def task(x):
        if x == 3:
            raise KeyboardInterrupt
        return x

    with pytest.raises(KeyboardInterrupt):
        engine.run_tasks(
            task,
            [("a", 1), ("b", 3), ("c", 5)],
            on_result=lambda k, v: got.append(k),
            scheduler=engine.IN_PROCESS,
        )
    assert got == ["a"] and tqdm_bars[0].n == 1 and tqdm_bars[0].closed


# ------------------------------------------------------- run_tasks, on Dask


def test_on_dask_every_item_is_submitted_impure_and_stored_under_its_key(fake_dask, tqdm_bars):
    got = {}
    lines = []
    engine.run_tasks(
        square,
        [("a", 2), ("b", 3), ("c", 5)],
        on_result=lambda k, v: got.__setitem__(k, v),
        workers=3,
        announce=lines.append,
        progress=True,
    )
    assert got == {"a": 4, "b": 9, "c": 25}  # each result under its own key, in any order
    (client,) = fake_dask.clients
    # pure=False: equal payloads (two seeds of one config) are separate runs
    assert client.submitted == [(square, 2, False), (square, 3, False), (square, 5, False)]
    (cluster,) = fake_dask.clusters
    assert cluster.kwargs["n_workers"] == 3
    assert lines == ["dask: local cluster of 3 worker processes, dashboard http://127.0.0.1:4242/status"]
    assert tqdm_bars[0].n == 3 and tqdm_bars[0].closed


def test_on_dask_a_scheduler_address_is_used_as_given(fake_dask, tqdm_bars):
    lines = []
    engine.run_tasks(
        square, [("a", 2)], on_result=lambda k, v: None, scheduler="tcp://h:8786", announce=lines.append
    )
    (client,) = fake_dask.clients
    assert client.address == "tcp://h:8786" and fake_dask.clusters == []
    assert lines == ["dask: cluster at tcp://h:8786, dashboard http://127.0.0.1:4242/status"]


# ---------------------------------------------------------------- dask_client


def test_the_local_cluster_is_one_thread_a_process_on_localhost(fake_dask):
    lines = []
    with engine.dask_client(workers=1, announce=lines.append) as client:
        (cluster,) = fake_dask.clusters
        assert client.address is cluster  # the client of that cluster
        assert fake_dask.log == []  # nothing closed while in use
    assert cluster.kwargs == {
        "n_workers": 1,
        "threads_per_worker": 1,
        "processes": True,
        "host": "127.0.0.1",
        "dashboard_address": "127.0.0.1:0",
        "silence_logs": logging.CRITICAL,
    }
    assert lines == ["dask: local cluster of 1 worker process, dashboard http://127.0.0.1:4242/status"]
    # a graceful close: the client, then the cluster, without short timeouts
    assert fake_dask.log == [("client.close", None), ("cluster.close", None)]
    assert fake_dask.kills == []


def test_the_defaults_are_two_local_workers_announced_by_print(fake_dask, capsys):
    with engine.dask_client():
        pass
    assert fake_dask.clusters[0].kwargs["n_workers"] == 2
    assert (
        capsys.readouterr().out
        == "dask: local cluster of 2 worker processes, dashboard http://127.0.0.1:4242/status\n"
    )


def test_a_running_cluster_is_reached_with_a_10_s_timeout_and_not_closed(fake_dask):
    with engine.dask_client(workers=5, scheduler="tls://h:8786", announce=lambda line: None) as client:
        assert client.address == "tls://h:8786" and client.timeout == "10s"
    assert fake_dask.clusters == [] and fake_dask.log == [("client.close", None)]


def test_an_exception_aborts_only_this_sweeps_cluster_and_is_re_raised(fake_dask, keep_log_levels):
    other = FakeLocalCluster()  # another sweep's cluster in this process: left alone
    with pytest.raises(KeyboardInterrupt):
        with engine.dask_client(workers=2, announce=lambda line: None):
            cluster = fake_dask.clusters[0]
            cluster.workers = {"w1": FakeNanny(101, fake_dask.log), "w2": FakeNanny(102, fake_dask.log)}
            raise KeyboardInterrupt
    assert fake_dask.kills == [(101, signal.SIGKILL), (102, signal.SIGKILL)]
    assert ("client.close", 0.5) in fake_dask.log and ("cluster.close", 0.5) in fake_dask.log
    assert ("client.close", None) not in fake_dask.log  # no graceful close after the error
    assert other.closes == [] and FakeSpecCluster._instances == {other}


def test_an_exception_while_the_cluster_starts_is_cleaned_up(fake_dask, monkeypatch, keep_log_levels):
    def half_started(address, timeout=None):
        raise KeyboardInterrupt  # Ctrl-C while the client connects

    monkeypatch.setattr(sys.modules["distributed"], "Client", half_started)
    with pytest.raises(KeyboardInterrupt):
        with engine.dask_client(workers=2, announce=pytest.fail):
            pytest.fail("not reached")
    (cluster,) = fake_dask.clusters
    assert cluster.closes == [0.5] and FakeSpecCluster._instances == set()


def test_an_exception_on_a_remote_cluster_kills_nothing_here(fake_dask, keep_log_levels):
    fake_dask.children = [types.SimpleNamespace(pid=7)]
    with pytest.raises(RuntimeError, match="boom"):
        with engine.dask_client(scheduler="tcp://h:1", announce=lambda line: None):
            raise RuntimeError("boom")
    assert fake_dask.kills == [] and fake_dask.log == [("client.close", 0.5)]


# ------------------------------------------------------- the abort, in parts


def test_abort_ignores_ctrl_c_meanwhile_and_restores_the_handler(fake_dask, monkeypatch, keep_log_levels):
    seen = []

    def handler(signum, frame):
        pass

    monkeypatch.setattr(
        engine,
        "_close_now",
        lambda client, clusters, local: seen.append(
            (signal.getsignal(signal.SIGINT), client, clusters, local)
        ),
    )
    old = signal.signal(signal.SIGINT, handler)
    try:
        engine._abort("C", {"K"}, local=False)
        assert signal.getsignal(signal.SIGINT) is handler
    finally:
        signal.signal(signal.SIGINT, old)
    assert seen == [(signal.SIG_IGN, "C", {"K"}, False)]


def test_abort_restores_the_handler_when_the_close_fails(monkeypatch, keep_log_levels):
    def fails(client, clusters, local):
        raise RuntimeError("close failed")

    monkeypatch.setattr(engine, "_close_now", fails)
    before = signal.getsignal(signal.SIGINT)
    with pytest.raises(RuntimeError):
        engine._abort(None, set(), local=True)
    assert signal.getsignal(signal.SIGINT) is before


def test_abort_off_the_main_thread_leaves_the_signal_alone(monkeypatch, keep_log_levels):
    seen = []
    monkeypatch.setattr(engine, "_close_now", lambda client, clusters, local: seen.append(local))
    monkeypatch.setattr(signal, "signal", lambda *a: pytest.fail("signal.signal off the main thread"))
    t = threading.Thread(target=engine._abort, args=(None, set()), kwargs={"local": True})
    t.start()
    t.join()
    assert seen == [True]


def test_abort_silences_dasks_loggers(monkeypatch, keep_log_levels):
    monkeypatch.setattr(engine, "_close_now", lambda client, clusters, local: None)
    engine._abort(None, set(), local=True)
    assert logging.getLogger("distributed").level == logging.CRITICAL + 1


def test_quiet_dask_logs_silences_dask_and_its_children_only(keep_log_levels):
    names = ["distributed.client", "tornado.application", "asyncio", "bokeh.server", "bikebot_drake.sweeps"]
    for n in names:
        logging.getLogger(n).setLevel(logging.INFO)
    engine.quiet_dask_logs()
    levels = {n: logging.getLogger(n).level for n in names}
    assert levels == {
        "distributed.client": logging.CRITICAL + 1,
        "tornado.application": logging.CRITICAL + 1,
        "asyncio": logging.CRITICAL + 1,
        "bokeh.server": logging.CRITICAL + 1,
        "bikebot_drake.sweeps": logging.INFO,  # not a root of Dask's
    }
    for root in ("distributed", "tornado", "asyncio", "bokeh"):
        assert logging.getLogger(root).level == logging.CRITICAL + 1
    # a critical line of a child is no longer emitted
    assert not logging.getLogger("distributed.client").isEnabledFor(logging.CRITICAL)


def test_close_now_kills_local_workers_and_starting_children_then_closes(fake_dask):
    a, b = FakeLocalCluster(fake_dask.log), FakeLocalCluster(fake_dask.log, fail_close=True)
    a.workers = {"w": FakeNanny(11, fake_dask.log)}
    b.workers = {"x": FakeNanny(12, fake_dask.log, fail=True), "y": FakeNanny(13, fake_dask.log)}
    fake_dask.children = [types.SimpleNamespace(pid=21), types.SimpleNamespace(pid=22)]
    client = FakeClient("tcp://x", log=fake_dask.log)
    engine._close_now(client, [a, b], local=True)
    # a nanny that fails to close is not killed, and the others still are
    assert fake_dask.kills == [
        (11, signal.SIGKILL),
        (13, signal.SIGKILL),
        (21, signal.SIGKILL),
        (22, signal.SIGKILL),
    ]
    assert ("close_gracefully", 11, "sweep interrupted") in fake_dask.log
    assert client.closes == [0.5] and a.closes == [0.5] and b.closes == [0.5]
    assert FakeSpecCluster._instances == set()  # off distributed's exit hook, even the one whose close failed


def test_close_now_of_a_remote_cluster_kills_nothing(fake_dask):
    c = FakeLocalCluster(fake_dask.log)
    c.workers = {"w": FakeNanny(11, fake_dask.log)}
    fake_dask.children = [types.SimpleNamespace(pid=21)]
    engine._close_now(None, [c], local=False)  # no client yet: nothing to close
    assert fake_dask.kills == [] and c.closes == [0.5] and FakeSpecCluster._instances == set()


def test_close_now_goes_on_when_the_client_close_or_a_kill_fails(fake_dask, monkeypatch):
    def kill(pid, sig):
        fake_dask.kills.append(pid)
        raise ProcessLookupError(pid)

    monkeypatch.setattr(engine.os, "kill", kill)
    fake_dask.children = [types.SimpleNamespace(pid=31), types.SimpleNamespace(pid=32)]
    client = FakeClient("tcp://x")
    client.close = lambda timeout=None: (_ for _ in ()).throw(RuntimeError("closed"))
    c = FakeLocalCluster(fake_dask.log)
    engine._close_now(client, [c], local=True)
    assert fake_dask.kills == [31, 32] and c.closes == [0.5]


def test_kill_workers_skips_a_nanny_without_a_process(fake_dask):
    c = FakeLocalCluster(fake_dask.log)
    c.workers = {
        "w": FakeNanny(None, fake_dask.log),
        "v": FakeNanny(0, fake_dask.log),
        "u": FakeNanny(5, fake_dask.log),
    }
    engine._kill_workers(c)
    assert fake_dask.kills == [(5, signal.SIGKILL)]
    assert [e[1] for e in fake_dask.log if e[0] == "close_gracefully"] == [None, 0, 5]

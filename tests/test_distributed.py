"""The sweep engine on a real Dask LocalCluster of 2 workers and the result
store (bikebot_drake.sweeps): a killed worker loses no item, a changed config
recomputes its items, misshapen item files are recomputed with a note,
Ctrl-C ends a sweep within 2 s, and the local cluster listens on 127.0.0.1."""

import json
import os
import signal
import threading
import time
from pathlib import Path

import _interrupt as interrupting
import numpy as np
import psutil
import pytest

from bikebot_drake.scenarios import tracking_study as ts
from bikebot_drake.sensors import SensorConfig
from bikebot_drake.simulation import SimulationConfig
from bikebot_drake.sweeps.engine import dask_client
from bikebot_drake.sweeps.store import MODEL_VERSION, ResultStore

ROOT = Path(__file__).resolve().parents[1]


def _line_runs(n, duration):
    return [
        SimulationConfig(scenario="line", speed=2.1, duration=duration, transient=0.5, seed=s)
        for s in range(n)
    ]


@pytest.fixture(scope="module")
def cluster():
    """The engine's own local cluster (2 workers), shared by the tests here;
    yields (client, scheduler address, the dashboard line)."""
    lines = []
    with dask_client(workers=2, announce=lines.append) as client:
        yield client, client.scheduler.address, lines[0]


def test_the_local_cluster_listens_on_localhost_only(cluster):
    client, address, line = cluster
    assert address.startswith("tcp://127.0.0.1:")
    assert "dashboard http://127.0.0.1:" in line
    me = psutil.Process()
    listening = [
        c.laddr.ip
        for p in (me, *me.children(recursive=True))
        for c in p.net_connections(kind="inet")
        if c.status == psutil.CONN_LISTEN
    ]
    assert listening and set(listening) == {"127.0.0.1"}, listening


def test_a_killed_worker_loses_no_item(cluster, tmp_path):
    client, address, _ = cluster
    configs = _line_runs(6, duration=3.0)
    runs = tmp_path / "runs"
    killed = []

    def kill_one_worker_after_the_first_run():
        deadline = time.time() + 60
        while time.time() < deadline and not list(runs.glob("*.json")):
            time.sleep(0.02)
        pid = next(iter(client.run(os.getpid).values()))
        os.kill(pid, signal.SIGKILL)
        killed.append(pid)

    killer = threading.Thread(target=kill_one_worker_after_the_first_run, daemon=True)
    killer.start()
    records = ts.run_study(tmp_path, configs=configs, scheduler=address, progress=False)
    killer.join(timeout=5)
    assert killed, "the worker was not killed during the sweep"
    assert not psutil.pid_exists(killed[0]) or psutil.Process(killed[0]).status() == psutil.STATUS_ZOMBIE
    assert len(records) == 6 and len(list(runs.glob("*.json"))) == 6
    assert [r["config"]["seed"] for r in records] == list(range(6))
    assert all(r["metrics"]["completed"] and r["metrics"]["sim_time_s"] == 3.0 for r in records)


def test_a_changed_duration_recomputes_the_stale_runs(cluster, tmp_path):
    """The issue's bug: --duration 12 then --duration 20 reported the 12 s runs."""
    _, address, _ = cluster
    short = ts.run_study(tmp_path, configs=_line_runs(2, 1.0), scheduler=address, progress=False)
    assert [r["metrics"]["sim_time_s"] for r in short] == [1.0, 1.0]
    longer = ts.run_study(tmp_path, configs=_line_runs(2, 1.5), scheduler=address, progress=False)
    assert [r["config"]["duration"] for r in longer] == [1.5, 1.5]
    assert [r["metrics"]["sim_time_s"] for r in longer] == [1.5, 1.5]
    # the same config again is read back, not rerun
    stamps = {p: p.stat().st_mtime_ns for p in (tmp_path / "runs").glob("*.json")}
    assert ts.run_study(tmp_path, configs=_line_runs(2, 1.5), scheduler=address, progress=False) == longer
    assert {p: p.stat().st_mtime_ns for p in stamps} == stamps
    # --fresh recomputes even a matching run
    first = tmp_path / "runs" / f"{ts.run_key(_line_runs(1, 1.5)[0])}.json"
    ts.run_study(tmp_path, configs=_line_runs(1, 1.5), scheduler=address, fresh=True, progress=False)
    assert first.stat().st_mtime_ns != stamps[first]


@pytest.mark.parametrize(
    ("content", "why"),
    [
        (b"[1,2]", "not an item record"),
        (b'{"agreement": 5}', "not an item record"),
        (b"{}", "not an item record"),
        (b'{"config": {', "not valid JSON"),
        (b"\xff\xfe{}", "not UTF-8"),
        ("RESULT", "misshapen result"),
    ],
)
def test_a_misshapen_item_is_recomputed_with_a_note(tmp_path, content, why):
    notes = []
    store = ResultStore(tmp_path, note=notes.append)
    cfg = _line_runs(1, 1.0)[0]
    key = store.key("run", cfg)
    store.put(key, cfg, {"samples": 1, "completed": True, "fell": False})
    assert store.get(key, cfg, check=ts._check_metrics)["result"]["samples"] == 1
    if content == "RESULT":  # valid JSON, a valid record, but the wrong result inside
        rec = json.loads(store.path(key).read_text())
        store.path(key).write_text(json.dumps({**rec, "result": [1, 2]}))
    else:
        store.path(key).write_bytes(content)
    assert store.get(key, cfg, check=ts._check_metrics) is None
    assert len(notes) == 1 and str(store.path(key)) in notes[0] and why in notes[0], notes


def test_the_store_keys_on_the_whole_config_and_the_model_version(tmp_path):
    cfg = _line_runs(1, 1.0)[0]
    store = ResultStore(tmp_path, note=pytest.fail)
    assert store.key("run", cfg) != store.key("run", cfg.replace(duration=2.0))
    assert store.key("run", cfg) != store.key("run", cfg.replace(params=cfg.params.replace(m_b=30.0)))
    other = ResultStore(tmp_path, note=pytest.fail, model_version=MODEL_VERSION + "+1")
    assert other.key("run", cfg) != store.key("run", cfg)
    key = store.key("run", cfg)
    store.put(key, cfg, {"x": 1})
    # a file under the right name holding another config is stale, not reused
    assert store.get(key, cfg.replace(duration=2.0)) is None
    assert ResultStore(tmp_path, fresh=True).get(key, cfg) is None
    assert store.get(key, cfg)["result"] == {"x": 1}
    assert not list(Path(tmp_path).glob(".*.tmp"))


def test_sigint_ends_a_study_within_2_s_with_130_keeping_the_finished_runs(tmp_path):
    out = tmp_path / "study"
    proc = interrupting.start(
        ["study", "--duration", "3", "--seeds", "1", "--workers", "2", "--out", str(out)]
    )
    runs = out / "runs"
    # the workers' start (Drake's import, numba's compile) took 70 s at load 17
    interrupting.wait_until(proc, lambda: len(list(runs.glob("*.json"))) >= 2, timeout=300)
    assert "dashboard http://127.0.0.1:" in interrupting.interrupt(proc)
    done = list(runs.glob("*.json"))
    assert 2 <= len(done) < 30 and not list(runs.glob(".*.tmp"))
    partial = json.loads((out / "summary.partial.json").read_text())
    assert sum(row["runs"] for row in partial) == len(done)
    assert not (out / "summary.json").exists()  # it did not pretend to finish
    for path in done:
        assert json.loads(path.read_text())["result"]["completed"] is True


#: (the light sweep's mark to wait for, then s to wait, import Drake first):
#: Drake's import, Dask's import and the cluster's start, tasks being
#: submitted, the first result stored, the last (the client and cluster
#: closing), the summary being written.
SIGINT_MOMENTS = [
    ("start", 0.0, True),
    ("start", 0.3, False),
    ("up", 0.0, False),
    ("item0.json", 0.0, False),
    (f"item{interrupting.ITEMS - 1}.json", 0.0, False),
    ("closed", 0.0, False),
]


def test_sigint_at_each_moment_of_a_sweep_ends_it_with_130_and_one_line(tmp_path):
    """The console script running a light sweep on a real LocalCluster
    (tests/_interrupt.py: its tasks sleep), Ctrl-C'd at each moment of its
    life: every time exit 130 within 2 s, one line on stderr, no traceback
    (interrupting.interrupt), no summary, and every item stored whole."""
    for i, (mark, wait_s, drake) in enumerate(SIGINT_MOMENTS):
        out = tmp_path / str(i)
        proc = interrupting.start(["--out", str(out), *["--drake"] * drake], module="_interrupt")
        interrupting.wait_until(proc, (out / mark).exists, timeout=120)
        time.sleep(wait_s)
        assert (out / mark).exists(), mark
        interrupting.interrupt(proc)
        assert not (out / "summary.json").exists(), mark
        items = list(out.glob("item*.json"))
        assert all(json.loads(p.read_text())["result"] == interrupting.NAP_S for p in items)
        if (out / "up").exists() and not (out / "closed").exists():  # interrupted inside the sweep
            assert json.loads((out / "summary.partial.json").read_text())["done"] == len(items), mark


@pytest.mark.skipif(not Path("/proc/self/maps").exists(), reason="reads /proc/PID/maps")
def test_sigint_while_a_command_imports_drake_ends_it_with_130_and_one_line(tmp_path):
    """Ctrl-C once Drake's library is loaded and pydrake's import goes on
    (a second or more of template instantiation; 5-7 s at load 12-17):
    ``import bikebot_drake`` imported Drake before the command's handler
    existed, and pydrake turns the KeyboardInterrupt into an ImportError
    (a traceback, exit 1)."""
    out = tmp_path / "study"
    proc = interrupting.start(
        ["study", "--duration", "3", "--seeds", "1", "--workers", "2", "--out", str(out)]
    )
    maps = Path(f"/proc/{proc.pid}/maps")

    def drake_loaded():
        try:
            return "libdrake" in maps.read_text()
        except OSError:
            return False

    interrupting.wait_until(proc, drake_loaded, timeout=120)
    assert drake_loaded()
    interrupting.interrupt(proc)


# --- robustness campaigns ------------------------------------------------------


@pytest.mark.parametrize(
    ("k", "n", "low", "high"),
    [(0, 4, 0.0, 0.4899), (4, 4, 0.5101, 1.0), (2, 4, 0.1500, 0.8500), (9, 10, 0.5958, 0.9821)],
)
def test_wilson_interval(k, n, low, high):
    from bikebot_drake.scenarios.campaign import wilson_interval

    assert wilson_interval(k, n) == pytest.approx((low, high), abs=1e-4)


@pytest.mark.parametrize("delay", [0.01, 0.0125, 0.02])
def test_the_plant_gets_the_controllers_actuation_exactly_the_delay_later(delay):
    """In the closed loop itself: the actuation out of the delay line at t
    equals the controllers' (into the line) at t - delay, sampled every
    0.5 ms on the "8", and not at t - delay - 10 ms (what a line of
    delay / period steps gave)."""
    from pydrake.systems.analysis import Simulator

    from bikebot_drake.loop.build import build_diagram
    from bikebot_drake.loop.faults import Faults

    cfg = SimulationConfig(scenario="figure8", radius=6.0, speed=2.1, duration=0.5)
    diagram, _ = build_diagram(cfg, Faults(delay=delay))
    line = next(s for s in diagram.GetSystems() if s.get_name() == "actuation_delay")
    sim = Simulator(diagram)
    ctx = line.GetMyContextFromRoot(sim.get_mutable_context())
    ts = np.arange(0.1003, 0.4, 0.0005)
    u, y = [], []
    for t in ts:
        sim.AdvanceTo(t)
        u.append(line.get_input_port().Eval(ctx).copy())
        y.append(line.get_output_port().Eval(ctx).copy())
    u, y = np.array(u), np.array(y)
    late = ts > 0.1003 + delay + 0.011

    def shifted(s):
        return np.array([np.interp(ts[late] - s, ts, u[:, j], left=np.nan) for j in range(u.shape[1])]).T

    # u is held (piecewise constant), so interp at a sample time of u's own grid is exact
    assert np.abs(u[:, 0]).max() > 0 and np.ptp(u[:, 0]) > 0  # the signal moves
    assert np.allclose(y[late], shifted(delay), atol=1e-12)
    assert not np.allclose(y[late], shifted(delay + 0.01), atol=1e-6)


def test_faults_are_systems_of_the_diagram_not_patches():
    from bikebot_drake.loop.build import build_diagram
    from bikebot_drake.loop.faults import Faults

    cfg = _line_runs(1, 1.0)[0]
    names = lambda d: {s.get_name() for s in d.GetSystems()}  # noqa: E731
    assert "actuation_delay" not in names(build_diagram(cfg)[0])
    diagram, h = build_diagram(cfg, Faults(delay=0.03))
    delay = next(s for s in diagram.GetSystems() if s.get_name() == "actuation_delay")
    assert type(delay).__name__ == "DiscreteTimeDelay"
    assert Faults(mismatch_param="J_b", mismatch_scale=1.2).controller_params(
        cfg.params
    ).J_b == pytest.approx(1.2 * cfg.params.J_b)
    with pytest.raises(ValueError, match="not a multiple of the period"):
        build_diagram(cfg, Faults(delay=0.01234))
    # every family is a system of the diagram (or a parameter of one)
    every = Faults(roll_bias=0.01, gps_dropout=1.0, steer_rate_scale=0.5, pivot_stuck_at=2.0, noise_scale=3)
    diagram, h = build_diagram(cfg.replace(sensors="paper", controller="Cbar"), every)
    assert {"roll_bias", "biased_measurement", "gps_dropout", "steer_rate_limit", "stuck_pivot"} <= names(
        diagram
    )
    assert h["sensors"].config.roll_sigma == pytest.approx(3 * SensorConfig().roll_sigma)
    with pytest.raises(ValueError, match="ideal sensors"):
        build_diagram(cfg, Faults(noise_scale=3))


def test_the_fault_systems_act_as_named():
    from bikebot_drake.loop.faults import GpsDropout, StuckPivot

    lost = GpsDropout(start=1.0, duration=0.5, period=0.01)
    ctx = lost.CreateDefaultContext()
    x = np.arange(9.0)
    lost.get_input_port().FixValue(ctx, x)
    ctx.SetDiscreteState(np.array([-1.0, -2.0]))
    for t, xy in ((0.5, [0.0, 1.0]), (1.2, [-1.0, -2.0]), (1.5, [0.0, 1.0])):
        ctx.SetTime(t)
        np.testing.assert_array_equal(lost.get_output_port().Eval(ctx)[:2], xy)
    stuck = StuckPivot(at=2.0)
    ctx = stuck.CreateDefaultContext()
    stuck.get_input_port().FixValue(ctx, np.array([1.0, 2.0, 3.0]))
    np.testing.assert_array_equal(stuck.get_output_port().Eval(ctx), [1.0, 2.0, 3.0])
    ctx.SetTime(2.0)
    np.testing.assert_array_equal(stuck.get_output_port().Eval(ctx), [1.0, 2.0, 0.0])


def test_a_campaign_on_the_cluster_reports_success_rates_and_resumes(cluster, tmp_path):
    from bikebot_drake.scenarios.campaign import run_campaign

    _, address, _ = cluster
    base = SimulationConfig(scenario="line", speed=2.1, duration=1.0, transient=0.5, sensors="ideal")
    kw = dict(fault="delay", values=[0.0, 0.02], runs=2, base=base, scheduler=address)
    s = run_campaign(tmp_path, **kw)
    assert [r["value"] for r in s["results"]] == [0.0, 0.02]
    for r in s["results"]:
        assert r["runs"] == 2 and 0 <= r["success_rate"] <= 1
        assert r["ci95"][0] <= r["success_rate"] <= r["ci95"][1]
    assert s["results"][0]["success_rate"] == 1.0 and s["survives_up_to"] is not None
    stamps = {p: p.stat().st_mtime_ns for p in (tmp_path / "runs").glob("*.json")}
    assert len(stamps) == 4
    assert run_campaign(tmp_path, **kw) == s
    assert {p: p.stat().st_mtime_ns for p in stamps} == stamps


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (["--fault", "delay", "--values", "fast"], "comma list of numbers"),
        (["--fault", "delay", "--values", "0.01234"], "not a multiple of the period"),
        (["--fault", "delay", "--values", "0", "--runs", "0"], "--runs"),
        (["--fault", "noise", "--values", "3", "--sensors", "ideal"], "--sensors paper"),
        (["--fault", "steer_rate_limit", "--values", "1.5"], "steer_rate_scale"),
        (["--fault", "delay", "--values", "0", "--workers", "0"], "--workers: must be >= 1"),
    ],
)
def test_campaign_bad_input_exits_2_with_one_line(args, match, tmp_path, capsys):
    from bikebot_drake.cli import main

    assert main(["campaign", *args, "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and match in err, err


def test_eigs_on_the_cluster_equal_the_in_process_sweep_and_resume_from_the_store(cluster, tmp_path):
    from bikebot_drake.analysis.eigs import eig_sweep

    _, address, _ = cluster
    kw = dict(speeds=[0.3, 1.0, 2.5], period=0.01, loops=(("open", "open", None), ("C", "C", None)))
    here = eig_sweep(**kw)
    there = eig_sweep(**kw, scheduler=address, store_dir=tmp_path)
    for name in ("open", "C"):
        for kind in ("continuous", "sampled"):
            assert there.stable[name][kind] == here.stable[name][kind]
            assert there.boundaries[name][kind] == here.boundaries[name][kind]
            for a, b in zip(there.eigenvalues[name][kind], here.eigenvalues[name][kind], strict=True):
                assert (a is None) == (b is None)
                if a is not None:
                    np.testing.assert_array_equal(np.sort_complex(a), np.sort_complex(b))
    stamps = {p: p.stat().st_mtime_ns for p in tmp_path.glob("*.json")}
    assert len(stamps) == 4  # one item per loop and kind
    again = eig_sweep(**kw, scheduler="no-such-scheduler-is-contacted", store_dir=tmp_path)
    assert again.stable == there.stable and {p: p.stat().st_mtime_ns for p in stamps} == stamps


def test_a_workers_error_log_stays_off_the_terminal():
    """The local cluster's workers write to the stderr they inherited, which
    the Ctrl-C handler of the command cannot point elsewhere; a worker's
    "distributed" ERROR log (a heartbeat to a scheduler that has gone, with
    its traceback: seen once after Ctrl-C in CI) must not reach it, while a
    CRITICAL one still does."""
    import subprocess
    import sys

    probe = (
        "import logging\n"
        "from bikebot_drake.sweeps.engine import dask_client\n"
        "def emit():\n"
        "    import logging\n"
        "    logging.getLogger('distributed.worker').error('AN ERROR LINE')\n"
        "    logging.getLogger('distributed.worker').critical('A CRITICAL LINE')\n"
        "    return 1\n"
        "if __name__ == '__main__':\n"
        "    with dask_client(workers=1, announce=lambda line: None) as client:\n"
        "        assert client.submit(emit).result() == 1\n"
    )
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=180)
    assert done.returncode == 0, done.stderr
    assert "AN ERROR LINE" not in done.stderr and "A CRITICAL LINE" in done.stderr, done.stderr

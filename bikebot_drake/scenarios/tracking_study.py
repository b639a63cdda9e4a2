"""The paper's tracking study (Sec. 4.2, Figs. 6-7).

Line, circle and "8" with radii 4 and 6 m at 1.7, 2.1 and 2.6 m/s, four
seeded runs each from a perturbed start, with ideal and paper-like sensors.
The runs are Dask tasks (:mod:`bikebot_drake.sweeps.engine`); each run's
metrics are stored, keyed by its full config, as soon as it finishes
(:mod:`bikebot_drake.sweeps.store`), so an interrupted study loses nothing
it finished and resumes where it stopped, and a changed config (a longer
duration, say) is run again instead of read back.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from bikebot_drake._io import write_atomic
from bikebot_drake.loop.run import run
from bikebot_drake.simulation import SimulationConfig
from bikebot_drake.sweeps.engine import run_tasks
from bikebot_drake.sweeps.store import ResultStore, config_data, config_hash

SHAPES = (("line", None), ("circle", 4.0), ("circle", 6.0), ("figure8", 4.0), ("figure8", 6.0))
SPEEDS = (1.7, 2.1, 2.6)


def run_label(cfg: SimulationConfig) -> str:
    """The readable part of a run's key: scenario, radius, speed, sensors, seed."""
    radius = "" if cfg.scenario == "line" else f"_R{cfg.radius:g}"
    return f"{cfg.scenario}{radius}_v{cfg.speed:g}_{cfg.sensors}_seed{cfg.seed}"


def run_key(cfg: SimulationConfig) -> str:
    """The run's key in the store: its label and the hash of its full config
    (duration, parameters, gains, sensors...), so a changed config is a new run."""
    return f"{run_label(cfg)}-{config_hash(config_data(cfg))}"


def study_configs(
    *,
    duration: float = 60.0,
    seeds: int = 4,
    sensor_modes=("ideal", "paper"),
    base: SimulationConfig | None = None,
) -> list[SimulationConfig]:
    """The runs of the study, in a fixed order."""
    base = SimulationConfig() if base is None else base
    out = []
    for scenario, radius in SHAPES:
        for speed in SPEEDS:
            for sensors in sensor_modes:
                for seed in range(seeds):
                    out.append(
                        base.replace(
                            scenario=scenario,
                            radius=radius or base.radius,
                            speed=speed,
                            sensors=sensors,
                            seed=seed,
                            duration=duration,
                        )
                    )
    return out


#: The metrics a stored run must have to be reused.
_METRICS = ("samples", "completed", "fell")


def _check_metrics(metrics) -> None:
    for name in _METRICS:
        metrics[name]  # noqa: B018 -- KeyError/TypeError: a misshapen record


def run_one(cfg_dict: dict) -> dict:
    """One run's metrics (a task: the config arrives as data and the run
    builds its own diagram)."""
    return run(config=SimulationConfig.from_dict(cfg_dict)).metrics


def run_study(
    out_dir,
    *,
    configs=None,
    workers: int = 2,
    scheduler: str | None = None,
    fresh: bool = False,
    progress: bool = True,
    announce=print,
) -> list[dict]:
    """Run (or resume) the study; return one record per run, in the order of
    ``configs``.

    Args:
        out_dir: folder; each run is stored as runs/<label>-<hash>.json
            (:class:`bikebot_drake.sweeps.store.ResultStore`).
        configs: list of SimulationConfig (default :func:`study_configs`()).
        workers: processes of the local Dask cluster.
        scheduler: a running Dask scheduler's address, or "in-process"
            (:mod:`bikebot_drake.sweeps.engine`).
        fresh: ignore the stored runs.
        progress: show a progress bar (tqdm).
        announce: gets the line naming the cluster and its dashboard.

    Returns:
        dicts with "key", "config" (the run's full config as data) and
        "metrics".

    Raises:
        KeyboardInterrupt: Ctrl-C, after storing every finished run and
            writing summary.partial.json of them.
    """
    configs = study_configs() if configs is None else configs
    store = ResultStore(Path(out_dir) / "runs", fresh=fresh)
    records = {}
    for c in configs:
        rec = store.get(run_key(c), c, check=_check_metrics)
        if rec is not None:
            records[rec["key"]] = rec
    todo = {run_key(c): c for c in configs if run_key(c) not in records}

    def keep(key, metrics):
        records[key] = store.put(key, todo[key], metrics)

    try:
        run_tasks(
            run_one, [(k, c.to_dict()) for k, c in todo.items()], on_result=keep, workers=workers,
            scheduler=scheduler, total=len(configs), desc="tracking study", unit="run", progress=progress,
            announce=announce,
        )  # fmt: skip
    except KeyboardInterrupt:
        done = [_record(records[run_key(c)]) for c in configs if run_key(c) in records]
        write_atomic(Path(out_dir) / "summary.partial.json", json.dumps(summarize(done), indent=2) + "\n")
        raise
    return [_record(records[run_key(c)]) for c in configs]


def _record(rec: dict) -> dict:
    return {"key": rec["key"], "config": rec["config"], "metrics": rec["result"]}


def _pooled(means, stds, ns):
    means, stds, ns = map(np.asarray, (means, stds, ns))
    n = ns.sum()
    mean = float((means * ns).sum() / n)
    var = float(((stds**2 + means**2) * ns).sum() / n - mean**2)
    return mean, math.sqrt(max(var, 0.0))


def summarize(records: list[dict]) -> list[dict]:
    """One row per (scenario, radius, speed, sensors): the position and roll
    errors after the transient, pooled over the seeds (mean, std), the worst
    run's maximum, and how many runs completed or fell."""
    groups: dict = {}
    for rec in records:
        c = rec["config"]
        key = (c["scenario"], None if c["scenario"] == "line" else c["radius"], c["speed"], c["sensors"])
        groups.setdefault(key, []).append(rec["metrics"])
    rows = []
    for (scenario, radius, speed, sensors), ms in groups.items():
        ok = [m for m in ms if m["samples"]]
        row = {
            "scenario": scenario,
            "radius_m": radius,
            "speed_mps": speed,
            "sensors": sensors,
            "runs": len(ms),
            "completed": sum(m["completed"] for m in ms),
            "fell": sum(m["fell"] for m in ms),
        }
        if ok:
            row["position_error_mean_m"], row["position_error_std_m"] = _pooled(
                [m["position_error_mean_m"] for m in ok],
                [m["position_error_std_m"] for m in ok],
                [m["samples"] for m in ok],
            )
            row["roll_error_mean_deg"], row["roll_error_std_deg"] = _pooled(
                [m["roll_error_mean_deg"] for m in ok],
                [m["roll_error_std_deg"] for m in ok],
                [m["samples"] for m in ok],
            )
            row["position_error_max_m"] = max(m["position_error_max_m"] for m in ok)
            row["steer_max_deg"] = max(m["steer_max_deg"] for m in ok)
        rows.append(row)
    return rows


def markdown_table(rows: list[dict]) -> str:
    head = (
        "| trajectory | R (m) | v (m/s) | sensors | runs ok / fell | e_p mean +- std (m) | e_p max (m) "
        "| roll error mean +- std (deg) | steer max (deg) |\n|---|---|---|---|---|---|---|---|---|\n"
    )
    lines = []
    for r in rows:
        radius = "-" if r["radius_m"] is None else f"{r['radius_m']:g}"
        if "position_error_mean_m" in r:
            e = f"{r['position_error_mean_m']:.3f} +- {r['position_error_std_m']:.3f}"
            emax = f"{r['position_error_max_m']:.3f}"
            roll = f"{r['roll_error_mean_deg']:.2f} +- {r['roll_error_std_deg']:.2f}"
            steer = f"{r['steer_max_deg']:.1f}"
        else:
            e = emax = roll = steer = "-"
        lines.append(
            f"| {r['scenario']} | {radius} | {r['speed_mps']:g} | {r['sensors']} | "
            f"{r['completed']}/{r['runs']} ok, {r['fell']} fell | {e} | {emax} | {roll} | {steer} |"
        )
    return head + "\n".join(lines) + "\n"

"""The paper's tracking study (Sec. 4.2, Figs. 6-7).

Line, circle and "8" with radii 4 and 6 m at 1.7, 2.1 and 2.6 m/s, four
seeded runs each from a perturbed start, with ideal and paper-like sensors.
Each run's metrics are written to its own JSON file as soon as it finishes,
so an interrupted study loses nothing it finished and resumes where it
stopped.
"""

from __future__ import annotations

import json
import math
from contextlib import closing
from pathlib import Path

import numpy as np

from bikebot_drake._io import pool_map_unordered, read_json_or_none, write_atomic
from bikebot_drake.loop.run import run
from bikebot_drake.simulation import SimulationConfig

SHAPES = (("line", None), ("circle", 4.0), ("circle", 6.0), ("figure8", 4.0), ("figure8", 6.0))
SPEEDS = (1.7, 2.1, 2.6)


def run_key(cfg: SimulationConfig) -> str:
    radius = "" if cfg.scenario == "line" else f"_R{cfg.radius:g}"
    return f"{cfg.scenario}{radius}_v{cfg.speed:g}_{cfg.sensors}_seed{cfg.seed}"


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


def _run_one(cfg_dict: dict) -> dict:
    cfg = SimulationConfig.from_dict(cfg_dict)
    result = run(config=cfg)
    return {"key": run_key(cfg), "config": cfg.to_dict(), "metrics": result.metrics}


def run_study(out_dir, *, configs=None, workers: int = 2, progress: bool = True) -> list[dict]:
    """Run (or resume) the study; return one record per run.

    Args:
        out_dir: folder; each run is stored as runs/<key>.json.
        configs: list of SimulationConfig (default :func:`study_configs`()).
        workers: processes (each run is one Drake simulation; the configs are
            data, so they travel to the workers as dicts).
        progress: show a progress bar (tqdm).
    """
    from tqdm import tqdm

    runs_dir = Path(out_dir) / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    configs = study_configs() if configs is None else configs
    todo = [c for c in configs if read_json_or_none(runs_dir / f"{run_key(c)}.json") is None]
    bar = tqdm(
        total=len(configs),
        initial=len(configs) - len(todo),
        desc="tracking study",
        unit="run",
        disable=not progress,
    )
    try:
        if workers <= 1:
            for c in todo:
                rec = _run_one(c.to_dict())
                write_atomic(runs_dir / f"{rec['key']}.json", json.dumps(rec, indent=1))
                bar.update()
        else:
            with closing(pool_map_unordered(_run_one, [(c.to_dict(),) for c in todo], workers)) as results:
                for rec in results:
                    write_atomic(runs_dir / f"{rec['key']}.json", json.dumps(rec, indent=1))
                    bar.update()
    finally:
        bar.close()
    return [json.loads((runs_dir / f"{run_key(c)}.json").read_text()) for c in configs]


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

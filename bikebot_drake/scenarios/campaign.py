"""Robustness campaigns (``bikebot campaign``): one fault axis, several
values, seeded runs per value, on the Dask engine with the result store.

A run succeeds when it goes its whole duration without a fall (or a
controller or integrator failure). Each value's success rate comes with a
Wilson 95 % interval; the boundary is the largest value (in the order
given) up to which every value succeeded in every run.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from bikebot_drake import config
from bikebot_drake._io import write_atomic
from bikebot_drake.loop.faults import MISMATCH_PARAMS, Faults
from bikebot_drake.loop.run import run
from bikebot_drake.simulation import SimulationConfig
from bikebot_drake.sweeps.engine import run_tasks
from bikebot_drake.sweeps.store import ResultStore

#: Fault axes and what their values are (:class:`bikebot_drake.loop.faults.Faults`).
FAULT_VALUES = {
    "delay": "actuation delay, s (a multiple of the controller period / 100)",
    **{f"mismatch:{n}": f"the controllers' {n} over the plant's (1: no mismatch)" for n in MISMATCH_PARAMS},
    "noise": "factor on every sensor noise sigma (paper sensors)",
    "roll_bias": "IMU roll bias, deg",
    "gps_dropout": "GPS fix lost for this long from t = 5 s, s",
    "steer_rate_limit": "steering motor's rate limit over steer_rate_max",
    "pivot_stuck": "time the pivot motor sticks, s",
    "gust": "roll impulse per gust, N m s (0.1 s, every 5 s from 5 s)",
    "spindown": "flywheel spin-down time constant, s (from t = 5 s)",
}
FAULTS = tuple(FAULT_VALUES)


def faults_of(fault: str, value: float) -> Faults:
    """The :class:`Faults` of one value of a fault axis (raises ValueError
    for an unknown fault or a value out of its range)."""
    if fault.startswith("mismatch:") and fault in FAULTS:
        return Faults(mismatch_param=fault.split(":", 1)[1], mismatch_scale=value)
    make = {
        "delay": lambda v: Faults(delay=v),
        "noise": lambda v: Faults(noise_scale=v),
        "roll_bias": lambda v: Faults(roll_bias=math.radians(v)),
        "gps_dropout": lambda v: Faults(gps_dropout=v),
        "steer_rate_limit": lambda v: Faults(steer_rate_scale=v),
        "pivot_stuck": lambda v: Faults(pivot_stuck_at=v),
        "gust": lambda v: Faults(gust_impulse=v),
        "spindown": lambda v: Faults(spindown_tau=v),
    }
    if fault not in make:
        raise ValueError(f"--fault {fault!r}: expected one of {', '.join(FAULTS)}")
    try:
        return make[fault](value)
    except ValueError as e:
        raise ValueError(f"--fault {fault} --values {value:g}: {e}") from None


def wilson_interval(successes: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion (95 % by default)."""
    if n == 0:
        return (0.0, 1.0)
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (max(0.0, centre - half), min(1.0, centre + half))


def run_fault(payload: dict) -> dict:
    """One run of a campaign (a task): its metrics."""
    cfg = SimulationConfig.from_dict(payload["config"])
    faults = config.from_data(Faults, payload["faults"])
    return run(config=cfg, faults=faults).metrics


def _check(metrics) -> None:
    metrics["completed"], metrics["fell"], metrics["samples"], metrics["end_cause"]  # noqa: B018


def run_campaign(
    out_dir,
    *,
    fault: str,
    values,
    runs: int = 4,
    base: SimulationConfig | None = None,
    workers: int = 2,
    scheduler: str | None = None,
    fresh: bool = False,
    progress: bool = False,
    announce=print,
) -> dict:
    """Run (or resume) a campaign; return its summary (what ``--json`` writes).

    Args:
        out_dir: folder; the runs are stored in runs/.
        fault: one of :data:`FAULTS`.
        values: the fault's values (s for "delay"; scales for "mismatch:*").
        runs: seeded runs per value (seeds 0..runs-1: the perturbed start and
            the sensor noise).
        base: the scenario (scenario, radius, speed, duration, sensors...).
        workers, scheduler, fresh, progress, announce: as for the other sweeps
            (:func:`bikebot_drake.sweeps.engine.run_tasks`).
    """
    if not (isinstance(runs, int) and runs >= 1):
        raise ValueError(f"--runs must be an integer >= 1, got {runs!r}")
    base = SimulationConfig() if base is None else base
    values = [float(v) for v in values]
    if not values:
        raise ValueError("--values: no values")
    if fault == "noise" and base.sensors != "paper":
        raise ValueError("--fault noise scales the paper sensors' noise: use --sensors paper")
    items = {}
    store = ResultStore(Path(out_dir) / "runs", fresh=fresh)
    for v in values:
        faults = faults_of(fault, v)
        faults.delay_line(base.period)  # a bad delay fails here, not in a worker
        for seed in range(runs):
            cfg = base.replace(seed=seed)
            item = {"sim": cfg, "faults": faults}
            items[store.key(f"{fault.replace(':', '_')}_{v:g}_seed{seed}", item)] = (
                v,
                seed,
                cfg,
                faults,
                item,
            )
    metrics = {}
    for key, (*_, item) in items.items():
        rec = store.get(key, item, check=_check)
        if rec is not None:
            metrics[key] = rec["result"]

    def keep(key, result):
        metrics[key] = store.put(key, items[key][4], result)["result"]

    todo = [
        (k, {"config": cfg.to_dict(), "faults": config.to_data(f)})
        for k, (_, _, cfg, f, _) in items.items()
        if k not in metrics
    ]
    try:
        run_tasks(
            run_fault, todo, on_result=keep, workers=workers, scheduler=scheduler, total=len(items),
            desc=f"campaign {fault}", unit="run", progress=progress, announce=announce,
        )  # fmt: skip
    except KeyboardInterrupt:
        partial = summarize(fault, values, items, metrics, base)
        write_atomic(Path(out_dir) / "campaign.partial.json", json.dumps(partial, indent=2) + "\n")
        raise
    return summarize(fault, values, items, metrics, base)


def _settings(fault: str) -> dict:
    """The fixed settings of a fault axis beside its value (its timing), for the JSON."""
    f = Faults()
    if fault == "gust":
        return {
            "pulse_duration_s": f.gust_duration,
            "first_pulse_s": f.gust_start,
            "pulse_interval_s": f.gust_interval,
            "direction": "alternating, the first toward +roll",
        }
    if fault == "spindown":
        return {"onset_s": f.spindown_start, "law": "omega_s exp(-(t - onset) / value)"}
    if fault == "gps_dropout":
        return {"onset_s": f.gps_dropout_start}
    return {}


def summarize(fault, values, items, metrics, base: SimulationConfig) -> dict:
    """The campaign's JSON: one entry per value with ``fault``, ``value``,
    ``runs``, ``success_rate``, ``ci95`` and the position-error statistics of
    the successful runs, and the survival boundary."""
    results = []
    for v in values:
        ms = [metrics[k] for k, (val, *_) in items.items() if val == v and k in metrics]
        ok = [m for m in ms if m["completed"] and not m["fell"]]
        errs = [m["position_error_mean_m"] for m in ok if m.get("position_error_mean_m") is not None]
        peaks = [m["position_error_max_m"] for m in ok if m.get("position_error_max_m") is not None]
        results.append(
            {
                "fault": fault,
                "value": v,
                "runs": len(ms),
                "successes": len(ok),
                "success_rate": len(ok) / len(ms) if ms else None,
                "ci95": list(wilson_interval(len(ok), len(ms))),
                "position_error_mean_m": sum(errs) / len(errs) if errs else None,
                "position_error_max_m": max(peaks) if peaks else None,
                "end_causes": sorted({m["end_cause"] for m in ms}),
            }
        )
    boundary = None
    for r in results:
        if r["success_rate"] != 1.0:
            break
        boundary = r["value"]
    return {
        "fault": fault,
        "scenario": {
            "scenario": base.scenario,
            "radius_m": base.radius if base.scenario in ("circle", "figure8", "figure8-smooth") else None,
            "speed_mps": None if base.scenario == "stationary" else base.speed,  # the standstill ignores it
            "duration_s": base.duration,
            "sensors": base.sensors,
            "controller": base.controller,
        },
        "fault_settings": _settings(fault),
        "results": results,
        "survives_up_to": boundary,
    }

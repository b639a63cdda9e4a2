"""Controller C against C-bar (Figs. 8-9): same start, same seed.

Theorem 1 says C-bar's error *bound* is no larger than C's; this study
reports, per scenario, whether the error itself is, with the integrated
(int |e_p| dt after the transient) and peak position errors.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bikebot_drake.loop.run import Result, run
from bikebot_drake.simulation import SimulationConfig
from bikebot_drake.sweeps.engine import run_tasks
from bikebot_drake.sweeps.store import ResultStore, config_data, config_hash

CASES = (("line", 6.0), ("circle", 6.0), ("circle", 4.0))


#: The logged groups a stored run keeps for the figure (plot_compare).
_FIGURE_GROUPS = ("state", "reference", "diagnostics")


def compare_run(cfg_dict: dict) -> dict:
    """One run of the comparison (a task): its numbers and the series the
    side-by-side figure draws."""
    cfg = SimulationConfig.from_dict(cfg_dict)
    r = run(config=cfg)
    mask = r.t >= cfg.transient
    e = r.position_error()
    numbers = {
        "integrated_error_m_s": float(np.trapezoid(e[mask], r.t[mask])) if mask.any() else None,
        "peak_error_m": float(e[mask].max()) if mask.any() else None,
        "mean_error_m": r.metrics["position_error_mean_m"],
        "end_cause": r.metrics["end_cause"],
        "pivot_max_deg": r.metrics.get("pivot_max_deg", 0.0),
        "gyro_active_fraction": float(np.mean(np.abs(r.get("u_w")) > 0)) if cfg.controller == "Cbar" else 0.0,
    }
    series = {g: r.series[g].tolist() for g in _FIGURE_GROUPS if g in r.series}
    return {"numbers": numbers, "metrics": r.metrics, "t": r.t.tolist(), "series": series}


def _check(result) -> None:
    result["numbers"]["end_cause"], result["metrics"]["end_cause"]  # noqa: B018
    if len(result["t"]) != len(result["series"]["state"][0]):
        raise ValueError("the series and the times differ in length")


def _result(cfg: SimulationConfig, stored: dict) -> Result:
    series = {g: np.array(v, float) for g, v in stored["series"].items()}
    return Result(cfg, np.array(stored["t"], float), series, cfg.series_names(), stored["metrics"])


def compare_c_cbar(
    *,
    speed: float = 2.6,
    duration: float = 40.0,
    sensors: str = "paper",
    seed: int = 0,
    base: SimulationConfig | None = None,
    figure_dir=None,
    cases=CASES,
    store_dir=None,
    workers: int = 2,
    scheduler: str | None = None,
    fresh: bool = False,
    progress: bool = False,
    announce=print,
) -> list[dict]:
    """Run each case of ``cases`` ((scenario, radius) pairs) under C and
    C-bar; return one row per case. With ``figure_dir``, also save each
    case's side-by-side figure (:func:`bikebot_drake.viz.tracking.plot_compare`) there as
    compare_<scenario>[_R<radius>].png/.pdf/.svg; the row's "figure" names it.

    The runs are tasks of the sweep engine (``workers``, ``scheduler``:
    :func:`bikebot_drake.sweeps.engine.run_tasks`) and, with ``store_dir``, are kept in the result store
    there (``fresh``: ignore it), so a rerun redraws without simulating.
    """
    base = SimulationConfig() if base is None else base
    configs = {}
    for scenario, radius in cases:
        cfg = base.replace(
            scenario=scenario, radius=radius, speed=speed, duration=duration, sensors=sensors, seed=seed
        )
        for name in ("C", "Cbar"):
            configs[(scenario, radius, name)] = cfg.replace(controller=name)
    store = None if store_dir is None else ResultStore(store_dir, fresh=fresh)
    keys = {k: config_hash(config_data(c)) for k, c in configs.items()}
    stored = {}
    if store is not None:
        keys = {k: store.key(f"{k[0]}_R{k[1]:g}_{k[2]}", c) for k, c in configs.items()}
        for k, c in configs.items():
            rec = store.get(keys[k], c, check=_check)
            if rec is not None:
                stored[k] = rec["result"]
    by_key = {v: k for k, v in keys.items()}

    def keep(key, result):
        k = by_key[key]
        stored[k] = result if store is None else store.put(key, configs[k], result)["result"]

    todo = [(keys[k], c.to_dict()) for k, c in configs.items() if k not in stored]
    run_tasks(
        compare_run, todo, on_result=keep, workers=workers, scheduler=scheduler, total=len(configs),
        desc="compare", unit="run", progress=progress, announce=announce,
    )  # fmt: skip
    rows = []
    for scenario, radius in cases:
        row = {
            "scenario": scenario,
            "radius_m": None if scenario == "line" else radius,
            "speed_mps": speed,
            "sensors": sensors,
            "seed": seed,
        }
        for name in ("C", "Cbar"):
            row[name] = dict(stored[(scenario, radius, name)]["numbers"])
        c, cb = row["C"], row["Cbar"]
        # only runs that both went the full length compare (a fall shortens the integral)
        both = c["end_cause"] == cb["end_cause"] == "duration reached" and c["peak_error_m"] is not None
        row["cbar_smaller_integrated"] = (
            cb["integrated_error_m_s"] < c["integrated_error_m_s"] if both else None
        )
        row["cbar_smaller_peak"] = cb["peak_error_m"] < c["peak_error_m"] if both else None
        if figure_dir is not None:
            from bikebot_drake.viz.common import save_figure
            from bikebot_drake.viz.tracking import plot_compare

            results = {
                name: _result(configs[(scenario, radius, name)], stored[(scenario, radius, name)])
                for name in ("C", "Cbar")
            }
            stem = "compare_" + scenario + ("" if scenario == "line" else f"_R{radius:g}")
            paths = save_figure(plot_compare(results["C"], results["Cbar"]), Path(figure_dir) / stem)
            row["figure"] = str(paths[0])
        rows.append(row)
    return rows


def markdown_table(rows: list[dict]) -> str:
    out = (
        "| trajectory | R (m) | v (m/s) | C: int e dt (m s) | C-bar: int e dt (m s) | C: peak (m) "
        "| C-bar: peak (m) | C-bar smaller? | C-bar gyro active | C-bar pivot max (deg) |\n"
        "|---|---|---|---|---|---|---|---|---|---|\n"
    )

    def num(v):
        return "-" if v is None else f"{v:.4f}"

    for r in rows:
        c, b = r["C"], r["Cbar"]
        radius = "-" if r["radius_m"] is None else f"{r['radius_m']:g}"
        if r["cbar_smaller_integrated"] is None:
            verdict = f"not comparable (C: {c['end_cause']}; C-bar: {b['end_cause']})"
        else:
            verdict = (
                "integrated "
                + ("yes" if r["cbar_smaller_integrated"] else "no")
                + ", peak "
                + ("yes" if r["cbar_smaller_peak"] else "no")
            )
        out += (
            f"| {r['scenario']} | {radius} | {r['speed_mps']:g} | {num(c['integrated_error_m_s'])} | "
            f"{num(b['integrated_error_m_s'])} | {num(c['peak_error_m'])} | {num(b['peak_error_m'])} | "
            f"{verdict} | {100 * b['gyro_active_fraction']:.0f} % | {b['pivot_max_deg']:.1f} |\n"
        )
    return out

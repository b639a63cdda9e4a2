"""Controller C against C-bar (Figs. 8-9): same start and seed, paired.

Theorem 1 says C-bar's error *bound* is no larger than C's; this study
measures whether the error itself is, per scenario, over several seeds.
Each seed sets the start perturbation and the sensor noise
(SimulationConfig.seed), and a seed's C and C-bar runs share both, so the
comparison is paired: per seed, the relative change of the integrated
error, (int |e_p| dt under C-bar - under C) / under C, after the transient;
per scenario, its mean over the seeds with a 95 % t-interval on those
paired relative changes (n - 1 degrees of freedom). A seed where either
run ends early (a fall) is left out of the pairs and listed.

:func:`factor_sweep` separates what C-bar's advantage depends on: the
pivot's acceleration limit gamma_w^max, the dead band eps_d, the sensors
and the flywheel's momentum, one at a time from the paper's setting.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from bikebot_drake.loop.run import Result, run
from bikebot_drake.params import BikebotParams
from bikebot_drake.simulation import SimulationConfig
from bikebot_drake.sweeps.engine import run_tasks
from bikebot_drake.sweeps.store import ResultStore, config_data, config_hash

CASES = (("line", 6.0), ("circle", 6.0), ("circle", 4.0))
#: Every trajectory the paper tracks (Sec. 4.2): the line, both circles, both "8"s.
PAPER_CASES = (("line", 6.0), ("circle", 4.0), ("circle", 6.0), ("figure8", 4.0), ("figure8", 6.0))
#: Parameters only the gyro law reads: C's runs ignore them, so one C run
#: serves every value of them (its config keeps Table 1's).
C_IGNORES = ("gamma_w_max", "eps_d")
CI_METHOD = "t-interval (95 %, n - 1 dof) on the per-seed paired relative changes (Cbar - C) / C"


def case_name(scenario: str, radius: float) -> str:
    """The name of a case: "line", or e.g. "circle-R4", "figure8-R6"."""
    return scenario if scenario == "line" else f"{scenario}-R{radius:g}"


#: name -> (scenario, radius) of the paper's cases (``bikebot compare --scenario NAME``).
CASE_NAMES = {case_name(s, r): (s, r) for s, r in PAPER_CASES}


def parse_cases(names) -> tuple:
    """(scenario, radius) pairs of case names (``all``: PAPER_CASES); raises
    ValueError naming the first unknown one."""
    names = list(names or ["all"])
    if "all" in names:
        return PAPER_CASES
    out = []
    for n in names:
        if n not in CASE_NAMES:
            raise ValueError(f"--scenario {n!r}: expected one of {', '.join(CASE_NAMES)} or all")
        if CASE_NAMES[n] not in out:
            out.append(CASE_NAMES[n])
    return tuple(out)


#: The logged groups a stored run keeps for the figure (plot_compare).
_FIGURE_GROUPS = ("state", "reference", "diagnostics")
#: Theorem 1's numbers a stored run keeps (simulation metrics, analysis/theorem1.py).
_THEOREM1_KEYS = ("theorem1_bound_m", "theorem1_holds", "theorem1_measured_sup_m", "theorem1_k0_m_s3",
                  "theorem1_bound_paper_m", "theorem1_bound_effective_m", "theorem1_l1_bound_m",
                  "theorem1_assumptions")  # fmt: skip


def compare_run(cfg_dict: dict) -> dict:
    """One run of the comparison (a task): its numbers and, when
    ``cfg_dict["keep_series"]`` (default true), the series the side-by-side
    figure draws."""
    cfg_dict = dict(cfg_dict)
    keep_series = cfg_dict.pop("keep_series", True)
    cfg = SimulationConfig.from_dict(cfg_dict)
    r = run(config=cfg)
    mask = r.t >= cfg.transient
    e = r.position_error()
    u_w = r.get("u_w") if cfg.controller == "Cbar" else None
    numbers = {
        "integrated_error_m_s": float(np.trapezoid(e[mask], r.t[mask])) if mask.any() else None,
        "peak_error_m": float(e[mask].max()) if mask.any() else None,
        "mean_error_m": r.metrics["position_error_mean_m"],
        "end_cause": r.metrics["end_cause"],
        "pivot_max_deg": r.metrics.get("pivot_max_deg", 0.0),
        "gyro_active_fraction": float(np.mean(np.abs(u_w) > 0)) if u_w is not None else 0.0,
        "pivot_rate_rms_rad_s": _rms(u_w, mask),
        "pivot_command_rms_rad_s": _rms(r.get("u_w_cmd") if u_w is not None else None, mask),
        **{k: r.metrics.get(k) for k in _THEOREM1_KEYS},
    }
    series = {g: r.series[g].tolist() for g in _FIGURE_GROUPS if g in r.series} if keep_series else {}
    return {
        "numbers": numbers,
        "metrics": r.metrics,
        "t": r.t.tolist() if keep_series else [],
        "series": series,
    }


def _rms(x, mask) -> float:
    """rms of x over mask (0 for no series or no samples), in x's unit."""
    return float(np.sqrt(np.mean(x[mask] ** 2))) if x is not None and mask.any() else 0.0


def _check(result) -> None:
    result["numbers"]["end_cause"], result["metrics"]["end_cause"]  # noqa: B018
    if result["series"] and len(result["t"]) != len(result["series"]["state"][0]):
        raise ValueError("the series and the times differ in length")


def _result(cfg: SimulationConfig, stored: dict) -> Result:
    series = {g: np.array(v, float) for g, v in stored["series"].items()}
    return Result(cfg, np.array(stored["t"], float), series, cfg.series_names(), stored["metrics"])


def t_interval(values, level: float = 0.95) -> tuple[float, float]:
    """The t-interval of the mean of ``values`` (n >= 2; (nan, nan) otherwise)."""
    from scipy import stats

    x = np.asarray(values, float)
    if len(x) < 2:
        return (math.nan, math.nan)
    half = stats.t.ppf(0.5 + level / 2, len(x) - 1) * x.std(ddof=1) / math.sqrt(len(x))
    return (float(x.mean() - half), float(x.mean() + half))


def _c_config(cfg: SimulationConfig) -> SimulationConfig:
    table1 = BikebotParams()
    params = cfg.params.replace(**{k: getattr(table1, k) for k in C_IGNORES})
    return cfg.replace(controller="C", params=params)


def compare_c_cbar(
    *,
    speed: float = 2.1,
    duration: float = 40.0,
    sensors: str = "paper",
    seed: int = 0,
    seeds=None,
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
    C-bar for each seed of ``seeds`` (default: ``seed`` alone); return one
    row per case.

    A row has the case (``name``, ``scenario``, ``radius_m``, ``speed_mps``,
    ``sensors``, ``seeds``), the numbers of the first seed's two runs under
    ``C`` and ``Cbar`` (and ``cbar_smaller_integrated``/``_peak`` for them),
    and over the seeds whose two runs both went the whole duration:
    ``integrated_error_C``, ``integrated_error_Cbar`` (means, m s),
    ``relative_change`` (mean of the paired relative changes) and its
    ``ci95`` (low, high; :data:`CI_METHOD`), ``n_pairs``, ``not_compared``
    (the seeds left out and why) and ``per_seed``.

    With ``figure_dir``, also save the first seed's side-by-side figure
    (:func:`bikebot_drake.viz.tracking.plot_compare`) there as
    compare_<scenario>[_R<radius>].png/.pdf/.svg; the row's "figure" names it.
    C's runs keep Table 1's values of :data:`C_IGNORES` (C does not read
    them), so one C run serves every value of them.

    The runs are tasks of the sweep engine (``workers``, ``scheduler``:
    :func:`bikebot_drake.sweeps.engine.run_tasks`) and, with ``store_dir``, are kept in the result store
    there (``fresh``: ignore it), so a rerun redraws without simulating.
    """
    base = SimulationConfig() if base is None else base
    seeds = [seed] if seeds is None else [int(s) for s in seeds]
    if not seeds:
        raise ValueError("seeds: no seeds")
    configs = {}
    for scenario, radius in cases:
        for sd in seeds:
            cfg = base.replace(
                scenario=scenario, radius=radius, speed=speed, duration=duration, sensors=sensors, seed=sd
            )
            configs[(scenario, radius, "C", sd)] = _c_config(cfg)
            configs[(scenario, radius, "Cbar", sd)] = cfg.replace(controller="Cbar")
    first = seeds[0]
    store = None if store_dir is None else ResultStore(store_dir, fresh=fresh)

    def item(k):  # what a run is keyed by: its config and whether it keeps its series
        return {"sim": configs[k], "keep_series": k[3] == first}

    keys = {k: config_hash({"sim": config_data(c), "keep_series": item(k)["keep_series"]})
            for k, c in configs.items()}  # fmt: skip
    stored = {}
    if store is not None:
        keys = {k: store.key(f"{case_name(k[0], k[1])}_{k[2]}_seed{k[3]}", item(k)) for k in configs}
        for k in configs:
            rec = store.get(keys[k], item(k), check=_check)
            if rec is not None:
                stored[k] = rec["result"]
    by_key = {v: k for k, v in keys.items()}

    def keep(key, result):
        k = by_key[key]
        stored[k] = result if store is None else store.put(key, item(k), result)["result"]

    todo = [(keys[k], {**c.to_dict(), "keep_series": item(k)["keep_series"]})
            for k, c in configs.items() if k not in stored]  # fmt: skip
    run_tasks(
        compare_run, todo, on_result=keep, workers=workers, scheduler=scheduler, total=len(configs),
        desc="compare", unit="run", progress=progress, announce=announce,
    )  # fmt: skip
    rows = []
    for scenario, radius in cases:
        row = {
            "name": case_name(scenario, radius),
            "scenario": scenario,
            "radius_m": None if scenario == "line" else radius,
            "speed_mps": speed,
            "sensors": sensors,
            "seed": first,
            "seeds": seeds,
        }
        for name in ("C", "Cbar"):
            row[name] = dict(stored[(scenario, radius, name, first)]["numbers"])
        c, cb = row["C"], row["Cbar"]
        both = _comparable(c, cb)
        row["cbar_smaller_integrated"] = (
            cb["integrated_error_m_s"] < c["integrated_error_m_s"] if both else None
        )
        row["cbar_smaller_peak"] = cb["peak_error_m"] < c["peak_error_m"] if both else None
        row.update(_paired(scenario, radius, seeds, stored))
        if figure_dir is not None:
            from bikebot_drake.viz.common import save_figure
            from bikebot_drake.viz.tracking import plot_compare

            results = {
                name: _result(
                    configs[(scenario, radius, name, first)], stored[(scenario, radius, name, first)]
                )
                for name in ("C", "Cbar")
            }
            stem = "compare_" + scenario + ("" if scenario == "line" else f"_R{radius:g}")
            paths = save_figure(plot_compare(results["C"], results["Cbar"]), Path(figure_dir) / stem)
            row["figure"] = str(paths[0])
        rows.append(row)
    return rows


def _comparable(c: dict, cb: dict) -> bool:
    """Only runs that both went the full length compare (a fall shortens the integral)."""
    return c["end_cause"] == cb["end_cause"] == "duration reached" and c["peak_error_m"] is not None


def _paired(scenario, radius, seeds, stored) -> dict:
    per_seed, left_out = [], []
    for sd in seeds:
        c = stored[(scenario, radius, "C", sd)]["numbers"]
        cb = stored[(scenario, radius, "Cbar", sd)]["numbers"]
        if not _comparable(c, cb):
            left_out.append({"seed": sd, "C": c["end_cause"], "Cbar": cb["end_cause"]})
            continue
        ic, icb = c["integrated_error_m_s"], cb["integrated_error_m_s"]
        per_seed.append({
            "seed": sd, "integrated_error_C": ic, "integrated_error_Cbar": icb,
            "relative_change": (icb - ic) / ic, "peak_error_C": c["peak_error_m"],
            "peak_error_Cbar": cb["peak_error_m"], "gyro_active_fraction": cb["gyro_active_fraction"],
            "pivot_rate_rms_rad_s": cb["pivot_rate_rms_rad_s"],
            "pivot_command_rms_rad_s": cb["pivot_command_rms_rad_s"],
            "theorem1_bound_C": c.get("theorem1_bound_m"), "theorem1_bound_Cbar": cb.get("theorem1_bound_m"),
            "theorem1_k0_C": c.get("theorem1_k0_m_s3"), "theorem1_k0_Cbar": cb.get("theorem1_k0_m_s3"),
            "theorem1_holds_C": c.get("theorem1_holds"), "theorem1_holds_Cbar": cb.get("theorem1_holds"),
        })  # fmt: skip

    def mean(key):
        vals = [p[key] for p in per_seed if p[key] is not None]
        return float(np.mean(vals)) if vals else None

    rel = [p["relative_change"] for p in per_seed]
    return {
        "n_pairs": len(per_seed),
        "integrated_error_C": mean("integrated_error_C"),
        "integrated_error_Cbar": mean("integrated_error_Cbar"),
        "relative_change": float(np.mean(rel)) if rel else None,
        "ci95": list(t_interval(rel)) if len(rel) >= 2 else None,
        "ci_method": CI_METHOD,
        "peak_error_C": mean("peak_error_C"),
        "peak_error_Cbar": mean("peak_error_Cbar"),
        "gyro_active_fraction": mean("gyro_active_fraction"),
        "theorem1_bound_C": mean("theorem1_bound_C"),
        "theorem1_bound_Cbar": mean("theorem1_bound_Cbar"),
        "theorem1_k0_smaller_under_Cbar": sum(
            p["theorem1_k0_Cbar"] <= p["theorem1_k0_C"]
            for p in per_seed
            if p["theorem1_k0_C"] is not None and p["theorem1_k0_Cbar"] is not None
        ),
        "theorem1_holds": {
            name: sum(bool(p[f"theorem1_holds_{name}"]) for p in per_seed) for name in ("C", "Cbar")
        },
        "not_compared": left_out,
        "per_seed": per_seed,
    }


#: The factor sweep: one change at a time from the paper's setting (Table 1,
#: Eq. 21's gamma_w^max = 6 rad/s^2, eps_d = 2 rad/s^2, paper-like sensors).
FACTORS = {
    "paper": ("the paper's setting", {}),
    "gamma_w_max=100": ("gamma_w^max = 100 rad/s^2", {"params.gamma_w_max": 100.0}),
    "eps_d=0": ("eps_d = 0", {"params.eps_d": 0.0}),
    "sensors=ideal": ("ideal sensors", {"sensors": "ideal"}),
    "omega_s=2x": ("flywheel momentum x 2", {"params.omega_s": 2.0}),
}


def _apply_factor(base: SimulationConfig, sensors: str, change: dict):
    p = base.params
    for k, v in change.items():
        if k == "params.omega_s":
            p = p.replace(omega_s=p.omega_s * v)
        elif k.startswith("params."):
            p = p.replace(**{k.split(".", 1)[1]: v})
    return base.replace(params=p), change.get("sensors", sensors)


def factor_sweep(
    *,
    factors=tuple(FACTORS),
    cases=(("figure8", 6.0), ("circle", 4.0)),
    seeds=range(8),
    speed: float = 2.1,
    duration: float = 30.0,
    sensors: str = "paper",
    base: SimulationConfig | None = None,
    store_dir=None,
    workers: int = 2,
    scheduler: str | None = None,
    fresh: bool = False,
    progress: bool = False,
    announce=print,
) -> dict:
    """C against C-bar under each setting of ``factors`` (names of
    :data:`FACTORS`), paired by seed as in :func:`compare_c_cbar`. Returns
    {"settings": {factor: label}, "rows": {factor: rows}} with the rows of
    :func:`compare_c_cbar` (without figures)."""
    base = SimulationConfig() if base is None else base
    unknown = [f for f in factors if f not in FACTORS]
    if unknown:
        raise ValueError(f"factor {unknown[0]!r}: expected one of {', '.join(FACTORS)}")
    out = {"settings": {}, "rows": {}}
    for f in factors:
        label, change = FACTORS[f]
        b, sens = _apply_factor(base, sensors, change)
        out["settings"][f] = label
        out["rows"][f] = compare_c_cbar(
            speed=speed, duration=duration, sensors=sens, seeds=list(seeds), base=b, cases=cases,
            store_dir=store_dir, workers=workers, scheduler=scheduler, fresh=fresh, progress=progress,
            announce=announce,
        )  # fmt: skip
    return out


def verdict(row: dict) -> str:
    """The conclusion a row supports: C-bar smaller / larger / no difference
    resolved (the 95 % interval of the relative change contains 0)."""
    ci = row.get("ci95")
    if not ci or any(v is None or not math.isfinite(v) for v in ci):
        return "not resolved (fewer than 2 pairs)"
    if ci[1] < 0:
        return "C-bar smaller"
    if ci[0] > 0:
        return "C-bar larger"
    return "no difference resolved"


def _pct(v) -> str:
    return "-" if v is None or not math.isfinite(v) else f"{100 * v:+.2f} %"


def markdown_table(rows: list[dict]) -> str:
    """One line per case: the paired means and the relative change with its
    95 % interval when the row has them (:func:`compare_c_cbar` with seeds),
    else the first seed's numbers."""
    out = (
        "| trajectory | R (m) | v (m/s) | pairs | C: int e dt (m s) | C-bar: int e dt (m s) "
        "| relative change (95 % CI) | C: peak (m) | C-bar: peak (m) | verdict | C-bar gyro active "
        "| C-bar pivot max (deg) |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|---|\n"
    )

    def num(v):
        return "-" if v is None else f"{v:.4f}"

    for r in rows:
        c, b = r["C"], r["Cbar"]
        radius = "-" if r["radius_m"] is None else f"{r['radius_m']:g}"
        if "n_pairs" in r:
            pairs = f"{r['n_pairs']}/{len(r['seeds'])}"
            ic, icb, pc, pcb = (r["integrated_error_C"], r["integrated_error_Cbar"], r["peak_error_C"],
                                r["peak_error_Cbar"])  # fmt: skip
            ci = r.get("ci95")
            change = _pct(r["relative_change"]) + (f" ({_pct(ci[0])}, {_pct(ci[1])})" if ci else "")
            said = verdict(r) if r["n_pairs"] else "not comparable (every seed: " + ", ".join(
                f"C {x['C']}, C-bar {x['Cbar']}" for x in r["not_compared"][:1]) + ")"  # fmt: skip
            active = r.get("gyro_active_fraction")
        else:
            pairs, ic, icb, pc, pcb = "1", c["integrated_error_m_s"], b["integrated_error_m_s"], \
                c["peak_error_m"], b["peak_error_m"]  # fmt: skip
            change = "-"
            if r["cbar_smaller_integrated"] is None:
                said = f"not comparable (C: {c['end_cause']}; C-bar: {b['end_cause']})"
            else:
                said = ("integrated " + ("yes" if r["cbar_smaller_integrated"] else "no") + ", peak "
                        + ("yes" if r["cbar_smaller_peak"] else "no"))  # fmt: skip
            active = b["gyro_active_fraction"]
        active = "-" if active is None else f"{100 * active:.0f} %"
        out += (
            f"| {r['scenario']} | {radius} | {r['speed_mps']:g} | {pairs} | {num(ic)} | {num(icb)} | "
            f"{change} | {num(pc)} | {num(pcb)} | {said} | {active} | {b['pivot_max_deg']:.1f} |\n"
        )
    return out


def factor_table(sweep: dict) -> str:
    """The factor sweep as markdown: one line per setting and case."""
    out = (
        "| setting | trajectory | pairs | relative change (95 % CI) | verdict | gyro active |\n"
        "|---|---|---|---|---|---|\n"
    )
    for f, rows in sweep["rows"].items():
        for r in rows:
            ci = r.get("ci95")
            change = _pct(r["relative_change"]) + (f" ({_pct(ci[0])}, {_pct(ci[1])})" if ci else "")
            active = r.get("gyro_active_fraction")
            out += (
                f"| {sweep['settings'][f]} | {r['name']} | {r['n_pairs']}/{len(r['seeds'])} | {change} | "
                f"{verdict(r)} | {'-' if active is None else f'{100 * active:.0f} %'} |\n"
            )
    return out

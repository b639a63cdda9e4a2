"""Regions of attraction and v1*, v2* on the Whipple bicycle: a coarse grid
through the Drake diagram.

The batched sweep of :mod:`bikebot_drake.analysis.roa` integrates the
kinematic plant's equations; the Whipple bicycle runs only in Drake, so
each grid point here is one :func:`~bikebot_drake.analysis.roa.simulate_drake`
run with ``model="whipple"`` (same laws, same criterion, the servo loops of
:mod:`bikebot_drake.controllers.steer_servo` between them and the plant).
The Drake runs go through the sweep engine (:mod:`bikebot_drake.sweeps`),
one task per grid row, each row kept in the result store under the hash of
its region's full config. The kinematic region of the same
:class:`RoaConfig` comes from the batch
(:func:`~bikebot_drake.analysis.roa.sampled_roa`), and
:func:`~bikebot_drake.analysis.switching_speeds.choose_switch_speeds` picks
v1* and v2* from either set of regions. v2* is the kinematic plant's
capacity-crossing speed (Eq. 12's steering torque) whenever the switch box
lies in the gyro's region, for both plants: only that condition is
measured on the Whipple bicycle.
"""

from __future__ import annotations

import math
import time

import numpy as np

from bikebot_drake.analysis.roa import RoaConfig, RoaResult, initial_states, sampled_roa, simulate_drake
from bikebot_drake.analysis.switching_speeds import SwitchCriteria, choose_switch_speeds
from bikebot_drake.params import BikebotParams


def row_task(payload: dict) -> list[bool]:
    """One task of the sweep engine: the grid row ``payload["row"]`` (one
    roll rate, every roll) of the region ``payload["roa"]`` (RoaConfig data)
    through the Drake diagram of the Whipple bicycle; whether each point
    recovers."""
    cfg = RoaConfig.from_dict(payload["roa"])
    roll, rate = cfg.grid_states()
    cols = range(payload["row"] * cfg.grid, (payload["row"] + 1) * cfg.grid)
    x0 = initial_states(cfg, roll[cols.start : cols.stop], rate[cols.start : cols.stop])
    return [bool(simulate_drake(cfg, x0[:, j], model="whipple")["recovered"]) for j in range(len(cols))]


def _row_config(cfg: RoaConfig, row: int) -> dict:
    """What a stored row depends on (its key and the config compared on resume)."""
    return {"model": "whipple", "roa": cfg.to_dict(), "row": row}


def _check_row(grid: int):
    def check(result) -> None:
        if not (
            isinstance(result, list) and len(result) == grid and all(isinstance(b, bool) for b in result)
        ):
            raise ValueError(f"a row of {grid} booleans expected")

    return check


def whipple_regions(
    cfgs,
    *,
    workers: int = 2,
    scheduler: str | None = None,
    store_dir=None,
    fresh: bool = False,
    progress: bool = False,
    announce=print,
    note=None,
) -> list[RoaResult]:
    """The sampled regions of ``cfgs`` (RoaConfigs) on the Whipple bicycle,
    one Drake run per grid point, on the sweep engine
    (:func:`bikebot_drake.sweeps.engine.run_tasks`: a local Dask cluster of
    ``workers`` processes, the cluster at ``scheduler``, or "in-process"),
    one task per grid row. With ``store_dir`` each row is kept in the result
    store (:class:`~bikebot_drake.sweeps.store.ResultStore`), keyed by its
    region's full config: a rerun reuses the rows of an unchanged config and
    recomputes those of a changed one (``fresh``: recompute all); ``note``
    gets the one-line note of a stored row that is unreadable or misshapen
    (default: stderr), which is recomputed."""
    from bikebot_drake.sweeps.engine import run_tasks
    from bikebot_drake.sweeps.store import ResultStore

    wall = time.perf_counter()
    cfgs = list(cfgs)
    store = None if store_dir is None else ResultStore(store_dir, fresh=fresh, note=note)
    items, done = {}, {}
    for i, cfg in enumerate(cfgs):
        label = f"whipple_{cfg.controller}_v{cfg.speed:.3f}"
        for row in range(cfg.grid):
            data = _row_config(cfg, row)
            key = f"{i}_{row}" if store is None else store.key(f"{label}_row{row:02d}", data)
            items[key] = (i, row, data)
            rec = None if store is None else store.get(key, data, check=_check_row(cfg.grid))
            if rec is not None:
                done[key] = rec["result"]

    def keep(key, result):
        done[key] = result if store is None else store.put(key, items[key][2], result)["result"]

    todo = [(k, data) for k, (_, _, data) in items.items() if k not in done]
    run_tasks(row_task, todo, on_result=keep, workers=workers, scheduler=scheduler, total=len(items),
              desc="whipple roa", unit="row", progress=progress, announce=announce)  # fmt: skip
    wall = time.perf_counter() - wall
    out = []
    for i, cfg in enumerate(cfgs):
        rows = [done[k] for k, (j, _, _) in items.items() if j == i]
        rec = np.array(rows, bool).reshape(cfg.grid, cfg.grid)
        rolls, rates = cfg.axes()
        cell = math.degrees(rolls[1] - rolls[0]) * math.degrees(rates[1] - rates[0])
        out.append(RoaResult(cfg, rolls, rates, rec, float(rec.sum() * cell), float(rec.mean()), wall))
    return out


def whipple_region(cfg: RoaConfig, jobs: int = 1, **engine) -> RoaResult:
    """The sampled region of ``cfg`` on the Whipple bicycle: in this process
    (``jobs`` = 1) or on a local Dask cluster of ``jobs`` workers; ``engine``
    as for :func:`whipple_regions`."""
    engine.setdefault("scheduler", "in-process" if jobs == 1 else None)
    return whipple_regions([cfg], workers=jobs, **engine)[0]


def whipple_roa_study(
    *,
    speeds,
    grid: int = 5,
    horizon: float = 3.0,
    roll_max: float = math.radians(4.0),
    roll_rate_max: float = math.radians(10.0),
    params: BikebotParams | None = None,
    criteria: SwitchCriteria | None = None,
    jobs: int = 2,
    scheduler: str | None = None,
    store_dir=None,
    fresh: bool = False,
    progress: bool = False,
    announce=print,
) -> dict:
    """The EIC's regions at ``speeds`` (m/s) and the gyro's at standstill,
    on both plants, on one coarse grid (``grid`` points per axis over
    +-roll_max rad and +-roll_rate_max rad/s, horizon s), and v1*, v2* from
    each. The Whipple regions run on the sweep engine (:func:`whipple_regions`:
    a local Dask cluster of ``jobs`` workers, the cluster at ``scheduler``, or
    "in-process") with their rows in the result store ``store_dir``.

    Returns:
        {"grid", "horizon_s", "roll_max_deg", "roll_rate_max_deg_s",
        "speeds_mps", "kinematic": {"fraction": [...], "gyro_fraction",
        "v1_star_mps", "v2_star_mps", ...}, "whipple": {...}} (fractions of
        the grid that recover, per speed).
    """
    p = BikebotParams() if params is None else params
    crit = SwitchCriteria() if criteria is None else criteria
    common = dict(grid=grid, horizon=horizon, roll_max=roll_max, roll_rate_max=roll_rate_max, params=p)
    eic = {float(v): RoaConfig(speed=float(v), controller="eic", **common) for v in speeds}
    gyro = RoaConfig(speed=0.0, controller="gyro", **common)
    out = {
        "grid": grid,
        "horizon_s": horizon,
        "roll_max_deg": math.degrees(roll_max),
        "roll_rate_max_deg_s": math.degrees(roll_rate_max),
        "speeds_mps": sorted(eic),
    }
    order = sorted(eic)
    whipple = whipple_regions(
        [eic[v] for v in order] + [gyro], workers=jobs, scheduler=scheduler, store_dir=store_dir,
        fresh=fresh, progress=progress, announce=announce,
    )  # fmt: skip
    results = {
        "kinematic": ({v: sampled_roa(eic[v]) for v in order}, sampled_roa(gyro)),
        "whipple": (dict(zip(order, whipple[:-1], strict=True)), whipple[-1]),
    }
    for name, (regions, g) in results.items():
        chosen = choose_switch_speeds(p, regions, g, crit)
        out[name] = {
            "fraction": [regions[v].fraction for v in order],
            "recovered": {f"{v:g}": regions[v].recovered.astype(int).tolist() for v in order},
            "gyro_fraction": g.fraction,
            "gyro_recovered": g.recovered.astype(int).tolist(),
            **chosen,
        }
    return out

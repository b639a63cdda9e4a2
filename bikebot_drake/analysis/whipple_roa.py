"""Regions of attraction and v1*, v2* on the Whipple bicycle: a coarse grid
through the Drake diagram.

The batched sweep of :mod:`bikebot_drake.analysis.roa` integrates the
kinematic plant's equations; the Whipple bicycle runs only in Drake, so
each grid point here is one :func:`~bikebot_drake.analysis.roa.simulate_drake`
run with ``model="whipple"`` (same laws, same criterion, the servo loops of
:mod:`bikebot_drake.controllers.steer_servo` between them and the plant).
The kinematic region of the same :class:`RoaConfig` comes from the batch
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
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from bikebot_drake.analysis.roa import RoaConfig, RoaResult, initial_states, sampled_roa, simulate_drake
from bikebot_drake.analysis.switching_speeds import SwitchCriteria, choose_switch_speeds
from bikebot_drake.params import BikebotParams


def _recovered(item) -> bool:
    cfg, x0 = item
    return bool(simulate_drake(cfg, x0, model="whipple")["recovered"])


def whipple_region(cfg: RoaConfig, jobs: int = 1) -> RoaResult:
    """The sampled region of ``cfg`` on the Whipple bicycle (one Drake run
    per grid point, ``jobs`` worker processes)."""
    wall = time.perf_counter()
    roll, rate = cfg.grid_states()
    x0 = initial_states(cfg, roll, rate)
    items = [(cfg, x0[:, i]) for i in range(x0.shape[1])]
    if jobs > 1:
        with ProcessPoolExecutor(jobs) as pool:
            rec = np.array(list(pool.map(_recovered, items)), bool)
    else:
        rec = np.array([_recovered(it) for it in items], bool)
    rec = rec.reshape(cfg.grid, cfg.grid)
    rolls, rates = cfg.axes()
    cell = math.degrees(rolls[1] - rolls[0]) * math.degrees(rates[1] - rates[0])
    return RoaResult(
        cfg, rolls, rates, rec, float(rec.sum() * cell), float(rec.mean()), time.perf_counter() - wall
    )


def whipple_roa_study(
    *,
    speeds,
    grid: int = 5,
    horizon: float = 3.0,
    roll_max: float = math.radians(4.0),
    roll_rate_max: float = math.radians(10.0),
    params: BikebotParams | None = None,
    criteria: SwitchCriteria | None = None,
    jobs: int = 1,
) -> dict:
    """The EIC's regions at ``speeds`` (m/s) and the gyro's at standstill,
    on both plants, on one coarse grid (``grid`` points per axis over
    +-roll_max rad and +-roll_rate_max rad/s, horizon s), and v1*, v2* from
    each.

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
    for name, region in (
        ("kinematic", lambda c: sampled_roa(c)),
        ("whipple", lambda c: whipple_region(c, jobs)),
    ):
        regions = {v: region(c) for v, c in eic.items()}
        g = region(gyro)
        chosen = choose_switch_speeds(p, regions, g, crit)
        out[name] = {
            "fraction": [regions[v].fraction for v in sorted(regions)],
            "recovered": {f"{v:g}": regions[v].recovered.astype(int).tolist() for v in sorted(regions)},
            "gyro_fraction": g.fraction,
            "gyro_recovered": g.recovered.astype(int).tolist(),
            **chosen,
        }
    return out

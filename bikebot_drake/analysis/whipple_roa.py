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


def plot_whipple_roa(study: dict):
    """Figure of a :func:`whipple_roa_study` (its JSON): the recovered
    fraction of the grid against speed on both plants with their v1* and
    v2*, and per speed the grid (roll deg x roll rate deg/s) coloured by
    which plant recovers."""
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap

    speeds = study["speeds_mps"]
    n = len(speeds) + 1
    cols = min(n, 5)
    rows = 1 + -(-n // cols)
    fig = plt.figure(figsize=(2.4 * cols, 2.6 * rows + 0.6))
    grid = fig.add_gridspec(rows, cols, height_ratios=[1.3] + [1] * (rows - 1))
    ax = fig.add_subplot(grid[0, :])
    style = {"kinematic": ("tab:blue", "-"), "whipple": ("tab:red", "--")}
    for name, (colour, ls) in style.items():
        m = study[name]
        ax.plot(speeds, m["fraction"], ls, marker="o", color=colour, label=f"{name} plant")
        for key, mark in (("v1_star_mps", "v1*"), ("v2_star_mps", "v2*")):
            if m[key] is not None:
                ax.axvline(m[key], color=colour, ls=ls, lw=1)
                ax.annotate(
                    f"{mark} {m[key]:.2f}", (m[key], 0.02 if name == "kinematic" else 0.12), color=colour
                )
    ax.set_xlabel("speed (m/s)")
    ax.set_ylabel("recovered fraction of the grid")
    ax.set_ylim(0, 1.05)
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left")
    ax.set_title(
        f"EIC regions, {study['grid']} x {study['grid']} grid over +-{study['roll_max_deg']:g} deg, "
        f"+-{study['roll_rate_max_deg_s']:g} deg/s, {study['horizon_s']:g} s horizon"
    )
    cmap = ListedColormap(["0.85", "tab:blue", "tab:red", "tab:purple"])  # neither / kin / whipple / both
    extent = [
        -study["roll_max_deg"],
        study["roll_max_deg"],
        -study["roll_rate_max_deg_s"],
        study["roll_rate_max_deg_s"],
    ]
    maps = [
        (
            f"{v:g} m/s (EIC)",
            study["kinematic"]["recovered"][f"{v:g}"],
            study["whipple"]["recovered"][f"{v:g}"],
        )
        for v in speeds
    ]
    maps.append(("0 m/s (gyro)", study["kinematic"]["gyro_recovered"], study["whipple"]["gyro_recovered"]))
    for i, (title, kin, whi) in enumerate(maps):
        a = fig.add_subplot(grid[1 + i // cols, i % cols])
        code = np.asarray(kin, int) + 2 * np.asarray(whi, int)
        a.imshow(code, origin="lower", extent=extent, aspect="auto", cmap=cmap, vmin=0, vmax=3)
        a.set_title(title, fontsize=9)
        a.tick_params(labelsize=7)
        if i % cols == 0:
            a.set_ylabel("roll rate (deg/s)", fontsize=8)
        if i // cols == rows - 2:
            a.set_xlabel("roll (deg)", fontsize=8)
    from matplotlib.patches import Patch

    labels = ["neither recovers", "kinematic only", "Whipple only", "both"]
    handles = [Patch(color=cmap(k), label=lab) for k, lab in enumerate(labels)]
    fig.legend(handles=handles, loc="lower center", ncol=4, fontsize=8)
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    return fig


def main(argv=None) -> int:
    """``python -m bikebot_drake.analysis.whipple_roa JSON OUT_STEM``: draw the
    figure of a ``bikebot roa --model whipple --json JSON`` study."""
    import argparse
    import json

    from bikebot_drake.viz.common import save_figure

    ap = argparse.ArgumentParser(description=main.__doc__.splitlines()[0])
    ap.add_argument("json", help="the study's JSON (bikebot roa --model whipple --json)")
    ap.add_argument("out", help="figure path without suffix (PNG, PDF, SVG)")
    args = ap.parse_args(argv)
    with open(args.json) as f:
        study = json.load(f)
    paths = save_figure(plot_whipple_roa(study), args.out)
    print(f"wrote {paths[0]} (also .pdf, .svg)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

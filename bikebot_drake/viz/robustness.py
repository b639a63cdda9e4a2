"""Robustness campaigns (``bikebot campaign``): the success rate against a
fault's values, with its Wilson 95 % interval, and the position error of
the runs that survived."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from bikebot_drake.scenarios.campaign import FAULT_VALUES
from bikebot_drake.viz.common import legend_below


def plot_campaign(summary: dict):
    """One fault axis of :func:`bikebot_drake.scenarios.campaign.run_campaign`'s
    summary: success rate (with ci95) and mean position error against the value."""
    rows = summary["results"]
    v = np.array([r["value"] for r in rows])
    rate = np.array([r["success_rate"] for r in rows], float)
    lo = np.array([r["ci95"][0] for r in rows])
    hi = np.array([r["ci95"][1] for r in rows])
    err = np.array(
        [np.nan if r["position_error_mean_m"] is None else r["position_error_mean_m"] for r in rows]
    )
    fig, (ax, ax_e) = plt.subplots(1, 2, figsize=(10, 3.8), sharex=True)
    ax.errorbar(v, rate, yerr=[rate - lo, hi - rate], fmt="o-", capsize=4, color="C0")
    ax.set_ylim(-0.05, 1.05)
    label = FAULT_VALUES.get(summary["fault"], summary["fault"])
    ax.set_xlabel(label, fontsize=8)
    ax.set_ylabel("success rate (no fall), 95 % Wilson CI")
    ax.grid(alpha=0.3)
    ax_e.plot(v, err, "s-", color="C3")
    ax_e.set_xlabel(label, fontsize=8)
    ax_e.set_ylabel("mean position error of the survivors (m)")
    # an error axis from zero (a 1 cm spread is not drawn as a cliff), with room above the largest
    # error so its marker is not cut by the frame
    top = np.nanmax(err) if np.isfinite(err).any() else 0.0
    ax_e.set_ylim(0, 1.15 * top if top > 0 else 1.0)
    none = np.isnan(err)
    if none.any():  # the values where no run survived, marked on the axis
        ax_e.plot(v[none], np.zeros(none.sum()), "x", color="0.4", clip_on=False, label="no survivor")
        legend_below(ax_e, ncol=1)
    ax_e.grid(alpha=0.3)
    if np.all(v > 0) and v.max() / v.min() > 30:  # e.g. spin-down time constants of 100-10000 s
        for a in (ax, ax_e):
            a.set_xscale("log")
            a.minorticks_off()
    if len(v) <= 8:  # the values themselves as ticks, short (0.02, not 0.0200), so they cannot collide
        for a in (ax, ax_e):
            a.set_xticks(v, [f"{x:g}" for x in v])
    sc = summary["scenario"]
    shape = sc["scenario"] if sc["radius_m"] is None else f"{sc['scenario']} R = {sc['radius_m']:g} m"
    n = max(r["runs"] for r in rows)
    speed = "" if sc["speed_mps"] is None else f", {sc['speed_mps']:g} m/s"
    fig.suptitle(
        f"{summary['fault']}: {shape}{speed}, {sc['duration_s']:g} s, controller "
        f"{sc['controller']}, {sc['sensors']} sensors, {n} runs per value",
        fontsize=10,
    )
    fig.tight_layout()
    return fig

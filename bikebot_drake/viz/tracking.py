"""Figures of the closed-loop tracking runs: one run in the manner of Fig. 6,
C against C-bar (Figs. 8-9) and the tracking study (Fig. 7). Every axis has
a label with units; every curve a legend entry."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Ellipse

from bikebot_drake.viz.common import LEGEND_GAP_PT, arc_length, finish_grid, legend_below, path_axes

#: Position errors the paper reports (m): Sec. 4.1 (Fig. 6: below 0.15 m on the
#: line, below 0.8 m on the circle and the "8") and Sec. 4.2 (Fig. 11: within 0.4 m).
PAPER_ERROR_BOUNDS_M = {"line": 0.15, "circle": 0.8, "figure8": 0.8, "switching": 0.4}


def plot_tracking(result, title: str | None = None):
    """A closed-loop run in the manner of Fig. 6: XY path against the
    reference, position error over time, roll and phi_b^e over arc length,
    and the control inputs (speed, steering angle, steering rate), each on
    its own axis and in its own unit. A run that never moves (the stationary
    scenario) has no path, error or inputs to show: its figure is the roll."""
    r, cfg = result, result.config
    x, y = r.get("x"), r.get("y")
    xd, yd = r.series["reference"][0], r.series["reference"][1]
    t = r.t
    m = r.metrics
    moves = float(np.max(np.abs(r.get("speed")))) > 1e-3
    if not moves:
        fig, ax = plt.subplots(figsize=(7, 4))
        ax.plot(t, np.degrees(r.get("roll")), lw=1.2, label=r"roll $\varphi_b$")
        ax.set_xlabel("time t (s)")
        ax.set_ylabel(r"roll $\varphi_b$ (deg)")
        ax.set_title("Roll at standstill (the bike does not move)")
        legend_below(ax)
        title = title or f"{cfg.scenario}, {cfg.sensors} sensors — {m.get('end_cause')}"
        return finish_grid(fig, [ax], title)
    fig, axs = plt.subplots(3, 2, figsize=(11, 11))
    ax = axs[0, 0]
    ax.plot(xd, yd, "k--", lw=1, label="reference $r_d$")
    ax.plot(x, y, lw=1.5, label="bikebot $r_{C_2}$")
    ax.plot(x[:1], y[:1], "o", color="C0", label="start")
    path_axes(ax)
    legend_below(ax, ncol=3)
    ax.set_title("Path (seen from above)")
    ax = axs[0, 1]
    err = r.position_error()
    ax.plot(t, err, lw=1.2, label=r"$\|e_p\|$")
    ax.axvline(cfg.transient, color="k", lw=0.8, ls=":", label=f"transient ({cfg.transient:g} s)")
    if m.get("position_error_mean_m") is not None:
        ax.axhline(
            m["position_error_mean_m"],
            color="C3",
            lw=0.8,
            label=f"mean after transient {m['position_error_mean_m']:.3f} m",
        )
    bound = PAPER_ERROR_BOUNDS_M.get(cfg.scenario)
    if bound is not None:
        ax.axhline(bound, color="k", lw=0.8, ls="--", label=f"paper: below {bound:g} m")
    ax.set_xlabel("time t (s)")
    ax.set_ylabel(r"position error $\|e_p\|$ (m)")
    if err.size and np.nanmin(err) > 0:
        ax.set_yscale("log")
    legend_below(ax, ncol=2)
    ax.set_title("Tracking error")
    ax = axs[1, 0]
    s = arc_length(x, y)
    ax.plot(s, np.degrees(r.get("roll")), lw=1.5, label=r"roll $\varphi_b$")
    ax.plot(s, np.degrees(r.get("roll_e")), "--", lw=1.2, label=r"BEM $\varphi_b^e$ (Eq. 13)")
    ax.set_xlabel("arc length (m)")
    ax.set_ylabel("angle (deg)")
    legend_below(ax)
    ax.set_title("Roll and balance equilibrium")
    ax = axs[1, 1]
    ax.plot(t, r.get("speed"), color="C2", lw=1.2, label="speed $v_r$")
    ax.set_xlabel("time t (s)")
    ax.set_ylabel("speed $v_r$ (m/s)")
    ax.set_title("Speed")
    ax = axs[2, 0]
    ax.plot(t, np.degrees(r.get("steer")), lw=1.2, label=r"steering $\phi$")
    steer_max = np.degrees(cfg.params.steer_max)
    ax.axhline(steer_max, color="k", lw=0.6, ls=":", label=f"limit ±{steer_max:g} deg")
    ax.axhline(-steer_max, color="k", lw=0.6, ls=":")
    ax.set_xlabel("time t (s)")
    ax.set_ylabel(r"steering $\phi$ (deg)")
    legend_below(ax)
    ax.set_title("Steering angle")
    ax = axs[2, 1]
    ax.plot(t, np.degrees(r.get("steer_rate")), lw=0.6, color="C1", label=r"steering rate $\dot\phi$")
    ax.set_xlabel("time t (s)")
    ax.set_ylabel(r"steering rate $\dot\phi$ (deg/s)")
    ax.set_title("Steering rate")
    if title is None:
        curved = cfg.scenario in ("circle", "figure8", "figure8-smooth")  # the others have no radius
        shape = f"{cfg.scenario}, R = {cfg.radius:g} m" if curved else cfg.scenario
        title = (
            f"{shape}, v = {cfg.speed:g} m/s, controller {cfg.controller}, "
            f"{cfg.sensors} sensors, seed {cfg.seed} — {m.get('end_cause')}"
        )
    return finish_grid(fig, axs, title)


def plot_compare(c_result, cbar_result, title: str | None = None):
    """Controller C against C-bar on the same start and seed (Figs. 8-9):
    position error, roll against its BEM, steering and pivot over time."""
    cfg = c_result.config
    fig, axs = plt.subplots(2, 2, figsize=(11, 8), sharex=True)
    runs = (("C", c_result, "C0"), ("C-bar", cbar_result, "C3"))
    for name, r, color in runs:
        axs[0, 0].plot(r.t, r.position_error(), color=color, lw=1.1, label=name)
        axs[0, 1].plot(
            r.t, np.degrees(r.get("roll")), color=color, lw=1.1, label=rf"{name}: roll $\varphi_b$"
        )
        axs[1, 0].plot(r.t, np.degrees(r.get("steer")), color=color, lw=1.1, label=name)
        axs[1, 1].plot(r.t, np.degrees(r.get("pivot")), color=color, lw=1.1, label=name)
    axs[0, 1].plot(
        c_result.t, np.degrees(c_result.get("roll_e")), "k--", lw=0.8, label=r"C: BEM $\varphi_b^e$"
    )
    for ax in axs.ravel():
        if cfg.transient < c_result.t[-1]:  # a mark past the run's end would only stretch the axis
            ax.axvline(cfg.transient, color="k", lw=0.6, ls=":", label=f"transient ({cfg.transient:g} s)")
        ax.grid(alpha=0.3)
    axs[0, 0].set_ylabel(r"position error $\|e_p\|$ (m)")
    axs[0, 0].set_title("Tracking error")
    axs[0, 1].set_ylabel("roll (deg)")
    axs[0, 1].set_title("Roll and balance equilibrium")
    axs[1, 0].set_ylabel(r"steering $\phi$ (deg)")
    axs[1, 0].set_title("Steering")
    axs[1, 1].set_ylabel(r"pivot $\varphi_w$ (deg)")
    axs[1, 1].set_title("Gyro pivot (C keeps it at zero)")
    for ax in axs[1]:
        ax.set_xlabel("time t (s)")
    for ax in axs.ravel():
        legend_below(ax, ncol=3, gap_pt=LEGEND_GAP_PT if ax in axs[1] else 14)
    if title is None:
        shape = cfg.scenario if cfg.scenario == "line" else f"{cfg.scenario} R = {cfg.radius:g} m"
        title = f"C against C-bar: {shape}, v = {cfg.speed:g} m/s, {cfg.sensors} sensors, seed {cfg.seed}"
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def plot_study(rows: list[dict], sensors: str = "paper"):
    """Fig. 7 in manner: for each trajectory type, one ellipse per (radius,
    speed), centred at the mean (||e_p||, |e_phi_b|), with one standard
    deviation as its axes. Runs that fell are marked in the title."""
    fig, axs = plt.subplots(1, 3, figsize=(13, 4.2))
    colors = {1.7: "C0", 2.1: "C1", 2.6: "C3"}
    markers = {None: "s", 4.0: "o", 6.0: "^"}
    for ax, scenario, title in zip(
        axs, ("line", "circle", "figure8"), ("straight line", "circle", '"8"'), strict=True
    ):
        fell = 0
        for r in rows:
            if r["scenario"] != scenario or r["sensors"] != sensors:
                continue
            fell += r["fell"]
            if "position_error_mean_m" not in r:
                continue
            c = colors[r["speed_mps"]]
            xy = (r["position_error_mean_m"], r["roll_error_mean_deg"])
            ax.add_patch(
                Ellipse(
                    xy,
                    2 * r["position_error_std_m"],
                    2 * r["roll_error_std_deg"],
                    facecolor=c,
                    alpha=0.25,
                    edgecolor=c,
                )
            )
            label = f"v = {r['speed_mps']:g} m/s" + (
                "" if r["radius_m"] is None else f", R = {r['radius_m']:g} m"
            )
            ax.plot(*xy, markers[r["radius_m"]], color=c, label=label)
        ax.set_xlabel(r"position error $\|e_p\|$ (m)")
        ax.set_ylabel(r"roll error $|\varphi_b - \varphi_b^e|$ (deg)")
        ax.set_title(f"{title} ({sensors} sensors)" + (f", {fell} runs fell" if fell else ""))
        ax.autoscale_view()
        ax.set_xlim(left=0)
        ax.set_ylim(bottom=0)
        ax.grid(alpha=0.3)
        # a study without this scenario: say so rather than draw an empty legend
        if not ax.get_legend_handles_labels()[0]:
            ax.text(0.5, 0.5, "no runs", transform=ax.transAxes, ha="center", va="center", color="0.4")
    for ax, scenario, label in zip(
        axs,
        ("line", "circle", "figure8"),
        ("paper: < 0.15 m", "paper: < 0.8 m at 2.1 m/s", "paper: < 0.8 m at 2.1 m/s"),
        strict=True,
    ):
        mark = PAPER_ERROR_BOUNDS_M[scenario]
        ax.axvline(mark, color="k", ls=":", lw=0.8, label=label)
        ax.set_xlim(0, max(ax.get_xlim()[1], 1.1 * mark))
        legend_below(ax, ncol=2, fontsize=7)
    fig.tight_layout()
    return fig

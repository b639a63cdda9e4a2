"""The kinematic plant against the Whipple bicycle (docs/whipple.md)."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from bikebot_drake.viz.common import legend_below


def _value(m, key):
    v = None if m is None else m.get(key)
    return np.nan if v is None else float(v)


def plot_whipple_compare(table: dict):
    """Three panels from :func:`bikebot_drake.scenarios.whipple_compare.compare_whipple`'s
    table: the paper's tracking scenarios (mean position error after the transient,
    both plants, a cross where a run fell), the Whipple's steer torque
    and servo error after the transient against the servo bandwidth (circle), and the position error
    against speed on the circle."""
    rows = table["rows"]
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.2))
    ax = axes[0]
    paper = [r for r in rows if r["group"] == "paper"]
    tracking = [r for r in paper if r["config"].get("scenario") not in ("stationary", "switching")]
    x = np.arange(len(tracking))
    for dx, plant, color in ((-0.2, "kinematic", "C0"), (0.2, "whipple", "C3")):
        vals = [_value(r.get(plant), "position_error_mean_m") for r in tracking]
        ax.bar(x + dx, np.nan_to_num(vals), 0.4, color=color, label=plant)
        for xi, r in zip(x, tracking, strict=True):
            if (r.get(plant) or {}).get("fell"):
                ax.plot(xi + dx, 0.0, "kx", ms=10)
    ax.set_xticks(x, [r["label"] for r in tracking], rotation=30, ha="right")
    ax.set_ylabel("position error mean after transient (m)")
    ax.set_title("paper's tracking scenarios (x: fell)")
    ax.legend()

    ax = axes[1]
    bw = [r for r in rows if r["group"] == "bandwidth"]
    bw += [r for r in paper if r["label"] == "circle C"]
    bw.sort(key=lambda r: r["servo"]["bandwidth"])
    if bw:
        b = [r["servo"]["bandwidth"] for r in bw]
        # each quantity on an axis of its own unit: servo error (deg) left,
        # steer torque (N m) right; the position error is written out
        ax.plot(b, [_value(r["whipple"], "steer_servo_error_max_deg") for r in bw], "s-", color="C1",
                label="servo error max (deg, left)")  # fmt: skip
        ax.set_ylabel("servo error max after transient (deg)")
        twin = ax.twinx()
        torque = [_value(r["whipple"], "steer_torque_max_Nm") for r in bw]
        twin.plot(b, torque, "o-", color="C0", label="steer torque max (N m, right)")
        twin.set_ylabel("steer torque max after transient (N m)")
        top = np.nanmax(torque) if np.isfinite(torque).any() else 1.0
        twin.set_ylim(0.0, 1.6 * top)  # the curve below the note
        held = [_value(r["whipple"], "position_error_mean_m") for r in bw if not r["whipple"].get("fell")]
        if held:
            lo, hi = f"{min(held):.3f}", f"{max(held):.3f}"
            span = lo if lo == hi else f"{lo}-{hi}"
            ax.text(0.98, 0.97, f"position error mean {span} m\nat every bandwidth that holds",
                    ha="right", va="top", fontsize=8, transform=ax.transAxes)  # fmt: skip
        for bi, r in zip(b, bw, strict=True):
            if r["whipple"].get("fell"):
                ax.axvline(bi, color="k", ls=":")
        ax.set_xscale("log")
        ax.set_xticks(b, [f"{v:g}" for v in b])
        ax.minorticks_off()
        legend_below(ax, twin)
    else:
        ax.text(0.5, 0.5, "no runs", ha="center", transform=ax.transAxes)
    ax.set_xlabel("steer servo bandwidth (rad/s)")
    ax.set_title("Whipple, circle R 6 m 2.1 m/s, C (dotted: fell)")

    ax = axes[2]
    sp = [r for r in rows if r["group"] == "speed"] + [r for r in paper if r["label"] == "circle C"]
    sp.sort(key=lambda r: r["config"]["speed"])
    if sp:
        v = [r["config"]["speed"] for r in sp]
        for plant, color in (("kinematic", "C0"), ("whipple", "C3")):
            ax.plot(
                v, [_value(r.get(plant), "position_error_mean_m") for r in sp], "o-", color=color, label=plant
            )
        ax.legend()
    else:
        ax.text(0.5, 0.5, "no runs", ha="center", transform=ax.transAxes)
    ax.set_xlabel("speed (m/s)")
    ax.set_ylabel("position error mean after transient (m)")
    ax.set_title("circle R 6 m, C")
    fig.tight_layout()
    return fig


def plot_whipple_roa(study: dict):
    """Figure of a :func:`whipple_roa_study` (its JSON): the recovered
    fraction of the grid against speed on both plants with their v1* and
    v2*, and per speed the grid (roll deg x roll rate deg/s) coloured by
    which plant recovers."""
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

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
    ax.legend(loc="lower right")  # the fractions rise to 1 with speed: the lower right is free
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
    labels = ["neither recovers", "kinematic only", "Whipple only", "both"]
    handles = [Patch(color=cmap(k), label=lab) for k, lab in enumerate(labels)]
    fig.legend(handles=handles, loc="lower center", ncol=4, fontsize=8)
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    return fig

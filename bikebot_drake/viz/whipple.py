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

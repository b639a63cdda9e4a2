"""The switching speeds against their criteria (docs/roa.md, issue 13.3)."""

from __future__ import annotations

import matplotlib.pyplot as plt
from matplotlib.ticker import NullFormatter


def plot_switching_criteria(summary: dict):
    """Two panels from the ``bikebot roa`` summary: (a) v1* against the roll
    margin on the stationary orbit (``v1_star_vs_margin``), (b) the v2*
    speed against the torque ratio tau_s / (I_z omega_s u_w^max), one curve
    per steering angle of tau_s (``v2_star_vs_ratio``); the chosen criteria
    and the paper's speeds are marked."""
    fig, (a, b) = plt.subplots(1, 2, figsize=(11.0, 4.2))
    rows = summary["v1_star_vs_margin"]
    ok = [r for r in rows if r["v1_star_mps"] is not None]
    a.step([r["margin_deg"] for r in ok], [r["v1_star_mps"] for r in ok], "o-", where="post", label="v1*")
    none = [r["margin_deg"] for r in rows if r["v1_star_mps"] is None]
    if none:
        a.plot(none, [0.0] * len(none), "x", color="C3", label="no grid speed qualifies")
    c1 = summary["v1_criterion"]
    a.axvline(c1["margin_deg"], color="gray", ls=":", label=f"chosen margin {c1['margin_deg']:g} deg")
    a.axhline(summary["paper_v1_star_mps"], color="k", ls="--", lw=1, label="paper 1.2 m/s")
    a.set_xlabel(f"roll margin on the {c1['orbit_amplitude_deg']:g} deg orbit (deg)")
    a.set_ylabel("v1* (m/s)")
    a.set_title("(a) v1*: stationary set inside the EIC region")
    a.grid(alpha=0.3)
    a.legend(fontsize=8)

    c2 = summary["v2_criterion"]
    curves = {}
    for r in summary["v2_star_vs_ratio"]:
        curves.setdefault(r["steer_limit_deg"], []).append(r)
    for steer, rs in curves.items():
        rs = [r for r in rs if r["v2_mps"] is not None]
        x, y = [r["torque_ratio"] for r in rs], [r["v2_mps"] for r in rs]
        b.plot(x, y, "o-", ms=3, label=rf"$\tau_s$ at {steer:g} deg")
    b.axvline(c2["torque_ratio"], color="gray", ls=":", label=f"chosen ratio {c2['torque_ratio']:g}")
    b.axhline(summary["paper_v2_star_mps"], color="k", ls="--", lw=1, label="paper 1.9 m/s")
    v2 = summary["v2_star_mps"]
    if v2 is not None:
        b.plot([c2["torque_ratio"]], [v2], "*", ms=12, color="C3", label=f"v2* = {v2:.2f} m/s")
    else:
        b.text(0.02, 0.04, "v2* = none: the switch state lies outside the gyro's region",
               transform=b.transAxes, fontsize=8)  # fmt: skip
    b.set_xscale("log")
    ratios = sorted({r["torque_ratio"] for r in summary["v2_star_vs_ratio"]})
    b.set_xticks(ratios, [f"{r:g}" for r in ratios])
    b.xaxis.set_minor_formatter(NullFormatter())
    b.set_xlabel(r"torque ratio $\tau_s / (I_z \omega_s u_w^{max})$ at the switch")
    b.set_ylabel("v2* (m/s)")
    b.set_title(r"(b) v2*: where $\tau_s$ falls to the ratio times the gyro's")
    b.grid(alpha=0.3, which="both")
    b.legend(fontsize=8)
    fig.tight_layout()
    return fig


def plot_handover_regions(study: dict):
    """The gyro's sampled region of attraction at standstill (roll, roll
    rate) for each pivot angle (columns) and held pivot rate (rows) of the
    ``bikebot handover`` JSON, with the hand-over states of its runs drawn
    on the panel of the nearest pivot angle and rate (filled: the state
    recovers when run from its own pivot angle and rate; cross: it does
    not)."""
    import numpy as np

    regions = study["regions"]
    pivots = sorted({r["pivot_deg"] for r in regions})
    rates = sorted({r["pivot_rate_rad_s"] for r in regions})
    rolls, roll_rates = np.array(study["rolls_deg"]), np.array(study["roll_rates_deg_s"])
    fig, axs = plt.subplots(len(rates), len(pivots), figsize=(2.6 * len(pivots) + 1, 2.3 * len(rates) + 1.2),
                            sharex=True, sharey=True, squeeze=False)  # fmt: skip
    for r in regions:
        ax = axs[rates.index(r["pivot_rate_rad_s"]), pivots.index(r["pivot_deg"])]
        ax.contourf(rolls, roll_rates, np.array(r["recovered"], float), levels=[0.5, 1.5], colors=["#9ecae1"])
        ax.contour(
            rolls, roll_rates, np.array(r["recovered"], float), levels=[0.5], colors=["C0"], linewidths=0.8
        )
        ax.set_title(f"pivot {r['pivot_deg']:+g} deg, {r['pivot_rate_rad_s']:+g} rad/s\n"
                     f"area {r['area_deg2_per_s']:.1f} deg x deg/s", fontsize=8)  # fmt: skip
        ax.grid(alpha=0.3)
    markers = {"moving->transition": "o", "transition->stationary": "s"}
    seen = set()
    for j, (label, rec) in enumerate(study["runs"].items()):
        for h in rec["handovers"]:
            kind = f"{h['from']}->{h['to']}"
            if kind not in markers:
                continue
            i = int(np.argmin([abs(v - h["pivot_rate_rad_s"]) for v in rates]))
            k = int(np.argmin([abs(v - h["pivot_deg"]) for v in pivots]))
            name = f"{label}: {kind}"
            ax = axs[i, k]
            ax.plot(h["roll_deg"], h["roll_rate_deg_s"], markers[kind] if h.get("recovers", True) else "x",
                    color=f"C{1 + j % 8}", mfc="none" if not h.get("recovers", True) else None, ms=6,
                    label=None if name in seen else f"{name} (pivot {h['pivot_deg']:+.0f} deg, "
                    f"{h['pivot_rate_rad_s']:+.2f} rad/s)")  # fmt: skip
            seen.add(name)
    for ax in axs[-1]:
        ax.set_xlabel("roll (deg)")
    for ax in axs[:, 0]:
        ax.set_ylabel("roll rate (deg/s)")
    handles, labels = [], []
    for ax in axs.ravel():
        h, lab = ax.get_legend_handles_labels()
        handles += h
        labels += lab
    if handles:
        fig.legend(handles, labels, loc="lower center", ncol=2, fontsize=7, frameon=False)
    fig.suptitle(f"The gyro's region of attraction at the hand-over (standstill, I_z omega_s = "
                 f"{study['momentum_N_m_s']:.2f} N m s, {study['horizon_s']:g} s horizon): shaded = recovers",
                 fontsize=9)  # fmt: skip
    fig.tight_layout(rect=(0, 0.04 + 0.02 * len(set(labels)), 1, 1))
    return fig

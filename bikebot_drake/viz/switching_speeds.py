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

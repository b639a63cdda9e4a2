"""Figures of the region-of-attraction study and Fig. 4."""

from __future__ import annotations

import math

import matplotlib.pyplot as plt
import numpy as np

from bikebot_drake.analysis.roa import RoaResult
from bikebot_drake.analysis.switching_speeds import steering_torque_curve
from bikebot_drake.params import BikebotParams
from bikebot_drake.plant import equations as eq
from bikebot_drake.viz.common import legend_below, save_figure

FIG4_STEERS_DEG = (5.0, 10.0, 20.0)


def plot_fig4(p: BikebotParams, speeds=None, steers_deg=FIG4_STEERS_DEG, v1=None, v2=None):
    """Fig. 4: tau_s of Sec. 3.4 against speed at steering angles of 5, 10
    and 20 deg, with the gyro's capacity I_z omega_s u_w^max."""
    speeds = np.linspace(0.0, 4.0, 401) if speeds is None else np.asarray(speeds)
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for s in steers_deg:
        ax.plot(speeds, steering_torque_curve(p, speeds, math.radians(s)), label=rf"$\phi$ = {s:g} deg")
    cap = float(eq.gyro_torque_capacity(p))
    ax.axhline(cap, color="k", ls="--", label=rf"gyro capacity $I_z \omega_s u_w^{{max}}$ = {cap:.1f} N m")
    for v, name in ((v1, "v1*"), (v2, "v2*")):
        if v is not None:
            ax.axvline(v, color="gray", ls=":", lw=1)
            ax.text(v, ax.get_ylim()[1] * 0.9, f" {name} = {v:.2f} m/s", fontsize=8)
    ax.set_xlabel("speed $v_r$ (m/s)")
    ax.set_ylabel(r"steering balance torque $\tau_s$ (N m)")
    ax.set_title(r"Fig. 4: $\tau_s$ of Sec. 3.4 (zero roll)")
    ax.grid(alpha=0.3)
    legend_below(ax, ncol=2)
    return fig


def plot_region_vs_speed(summary: dict):
    """Sampled region's area (deg x deg/s) of the EIC against speed, with the
    gyro's at standstill and v1*, v2* (and the paper's) marked."""
    rows = [r for r in summary["speeds"] if r["eic_runnable"] and r["area_deg2_per_s"] > 0]
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    ax.plot(
        [r["speed_mps"] for r in rows], [r["area_deg2_per_s"] for r in rows], "o-", label="EIC (C), sampled"
    )
    ax.plot([0.0], [summary["gyro_standstill"]["area_deg2_per_s"]], "s", color="C3", label="gyro, standstill")
    for key, ls, name in (
        ("v1_star_mps", "-", "v1*"),
        ("v2_star_mps", "--", "v2*"),
        ("paper_v1_star_mps", ":", "paper v1*"),
        ("paper_v2_star_mps", "-.", "paper v2*"),
    ):
        if summary.get(key) is not None:
            ax.axvline(summary[key], color="gray", ls=ls, lw=1, label=f"{name} = {summary[key]:.2f} m/s")
    ax.set_xlabel("speed (m/s)")
    ax.set_ylabel("region area (deg x deg/s)")
    ax.set_yscale("log")  # an empty region (area 0) is left out
    ax.set_title(
        f"sampled regions of attraction ({summary['grid']}x{summary['grid']}, T = {summary['horizon_s']:g} s)"
    )
    ax.grid(alpha=0.3)
    legend_below(ax, ncol=2, fontsize=7)
    return fig


def plot_maps(roas: list[RoaResult], certificates: list | None = None):
    """One map per item: recovered (green) and not (red) initial (roll,
    roll rate), with the certified ellipse {V <= rho} when there is one."""
    n = len(roas)
    cols = min(n, 5)
    rows = int(math.ceil(n / cols))
    fig, axs = plt.subplots(rows, cols, figsize=(3.0 * cols, 2.7 * rows), squeeze=False)
    for k, ax in enumerate(axs.ravel()):
        if k >= n:
            ax.axis("off")
            continue
        r = roas[k]
        # rasterized: 41 x 41 cells as vector paths cost seconds in PDF and SVG
        ax.pcolormesh(
            np.degrees(r.rolls), np.degrees(r.roll_rates), r.recovered.astype(float),
            cmap="RdYlGn", vmin=0, vmax=1, shading="nearest", rasterized=True,
        )  # fmt: skip
        cert = certificates[k] if certificates else None
        if cert and cert.get("rho") is not None and cert.get("boundary_deg") is not None:
            b = np.array(cert["boundary_deg"])
            ax.plot(b[0], b[1], "k-", lw=1.2, label="SOS {V <= rho}")
            sc = cert.get("scenario")
            if sc and sc.get("boundary_deg") is not None:
                b = np.array(sc["boundary_deg"])
                conf = 1 - sc["beta"]
                ax.plot(b[0], b[1], "k--", lw=1.0, label=f"scenario, 8-D, {conf:.1%} conf.")
            legend_below(ax, ncol=1, fontsize=6, gap_pt=26)
        what = "EIC" if r.config.controller == "eic" else "gyro"
        ax.set_title(f"{what}, v = {r.config.speed:g} m/s", fontsize=9)
        ax.set_xlabel("roll (deg)", fontsize=8)
        ax.set_ylabel("roll rate (deg/s)", fontsize=8)
        ax.tick_params(labelsize=7)
    fig.tight_layout()
    return fig


def plot_certificate(roa: RoaResult, cert: dict):
    """One item's sampled region (recovered green, not red) in the (roll,
    roll rate) slice with its SOS set: the whole slice, and a zoom to the
    set. A fitted model's set is drawn dashed and labelled not a certificate."""
    fig, axs = plt.subplots(1, 2, figsize=(9.6, 4.2))
    rigorous = bool(cert.get("is_certificate"))
    b = cert.get("boundary_deg")
    kind = cert.get("model_kind", "?")
    label = f"certified set ({kind})" if rigorous else f"{kind} model's set: NOT A CERTIFICATE"
    for k, ax in enumerate(axs):
        ax.pcolormesh(
            np.degrees(roa.rolls), np.degrees(roa.roll_rates), roa.recovered.astype(float),
            cmap="RdYlGn", vmin=0, vmax=1, shading="nearest", rasterized=True, alpha=0.8,
        )  # fmt: skip
        if b is not None:
            b = np.asarray(b)
            ax.fill(b[0], b[1], color="k" if rigorous else "none", alpha=0.25 if rigorous else 1.0)
            ax.plot(b[0], b[1], "k-" if rigorous else "k--", lw=1.2, label=label if k == 0 else None)
            if k == 1:
                wr, ww = np.abs(b[0]).max(), np.abs(b[1]).max()
                ax.set_xlim(-3 * wr, 3 * wr)
                ax.set_ylim(-3 * ww, 3 * ww)
        ax.set_xlabel("roll (deg)")
        ax.set_ylabel("roll rate (deg/s)")
        ax.grid(alpha=0.3)
    what = "EIC" if roa.config.controller == "eic" else "gyro"
    area = f"{roa.area_deg2_per_s:.4g} deg x deg/s"
    axs[0].set_title(f"{what}, v = {roa.config.speed:g} m/s: sampled region, {area}", fontsize=9)
    if b is None:
        axs[1].set_title(f"no certified set ({cert.get('note', 'none found')})"[:90], fontsize=8)
    else:
        frac = cert.get("certified_area_fraction")
        axs[1].set_title(
            f"zoom: roll half-width {cert.get('certified_roll_halfwidth_deg', float('nan')):.3g} deg, "
            f"area fraction {frac:.2g}" if frac is not None else "zoom", fontsize=9,
        )  # fmt: skip
        axs[0].plot([], [], " ", label=f"validation: {cert.get('validation_failures')} failures / "
                                       f"{cert.get('validation_samples')} states, 100 Hz loop")  # fmt: skip
    cmap = plt.get_cmap("RdYlGn")
    for value, what in ((1.0, "sampled: recovered"), (0.0, "sampled: fell or not converged at T")):
        axs[0].fill([], [], color=cmap(value), alpha=0.8, label=what)
    legend_below(axs[0], ncol=2, fontsize=7)
    fig.tight_layout()
    return fig


def save_study_figures(fig_dir, summary: dict, records: dict, p: BikebotParams) -> list:
    """Save the area-against-speed figure, the maps and Fig. 4; return paths."""
    paths = []
    paths += save_figure(plot_region_vs_speed(summary), f"{fig_dir}/roa_vs_speed")
    recs = sorted(records.values(), key=lambda r: (r["config"]["controller"] != "gyro", r["config"]["speed"]))
    roas = [RoaResult.from_dict(r["roa"]) for r in recs]
    paths += save_figure(plot_maps(roas, [r.get("certificate") for r in recs]), f"{fig_dir}/roa_maps")
    for r, roa in zip(recs, roas, strict=True):
        if r.get("certificate"):
            c = r["config"]
            stem = f"sos_{c['controller']}_{c['speed']:.2f}mps".replace(
                ".", "_"
            )  # no dot: save_figure's suffix
            paths += save_figure(plot_certificate(roa, r["certificate"]), f"{fig_dir}/{stem}")
    paths += save_figure(
        plot_fig4(p, v1=summary.get("v1_star_mps"), v2=summary.get("v2_star_mps")),
        f"{fig_dir}/fig4_steering_torque",
    )
    if "v1_star_vs_margin" in summary:
        from bikebot_drake.viz.switching_speeds import plot_switching_criteria

        paths += save_figure(plot_switching_criteria(summary), f"{fig_dir}/switching_criteria")
    return paths

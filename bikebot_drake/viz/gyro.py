"""Figures of the gyrobalancer: the gyro scenarios (Figs. 10-11) and which
orbits the flywheel can hold within Eq. (21)."""

from __future__ import annotations

import math

import matplotlib.pyplot as plt
import numpy as np

from bikebot_drake.controllers.gyro_laws import OrbitGains, max_orbit_amplitude, momentum_for_orbit
from bikebot_drake.viz.common import finish_grid, path_axes, twin_legend


def plot_gyro_run(result, title: str | None = None):
    """Gyro scenarios in the manner of Figs. 10-11: roll and speed, pivot and
    steering against time with the switch instants marked, the roll and pivot
    phase portraits, and the XY path."""
    r, cfg, m = result, result.config, result.metrics
    t = r.t
    fig, axs = plt.subplots(2, 2, figsize=(11, 8))
    switches = m.get("switches") or []

    def mark(ax):
        for k, s in enumerate(switches):
            ax.axvline(s["time_s"], color="k", lw=0.7, ls="--", label="switch" if k == 0 else None)

    ax = axs[0, 0]
    ax.plot(t, np.degrees(r.get("roll")), label=r"roll $\varphi_b$ (deg)")
    ax.set_xlabel("time t (s)")
    ax.set_ylabel(r"roll $\varphi_b$ (deg)")
    ax2 = ax.twinx()
    ax2.plot(t, r.get("speed"), color="C2", label="speed $v_r$ (m/s)")
    ax2.axhline(cfg.switch.v1, color="C2", lw=0.6, ls=":")
    ax2.axhline(cfg.switch.v2, color="C2", lw=0.6, ls="-.")
    ax2.set_ylabel(f"speed $v_r$ (m/s); v1* = {cfg.switch.v1:g}, v2* = {cfg.switch.v2:g}", color="C2")
    mark(ax)
    twin_legend(ax, ax2, fontsize=8, loc="upper left")
    ax.set_title("Roll and speed (Fig. 11a)")
    ax = axs[0, 1]
    ax.plot(t, np.degrees(r.get("pivot")), label=r"pivot $\varphi_w$")
    ax.plot(t, np.degrees(r.get("steer")), label=r"steering $\phi$")
    ax.axhline(np.degrees(cfg.params.phi_w_max), color="C0", lw=0.6, ls=":", label="pivot stop")
    mark(ax)
    ax.set_xlabel("time t (s)")
    ax.set_ylabel("angle (deg)")
    ax.legend(fontsize=8)
    ax.set_title("Pivot and steering (Fig. 11b)")
    ax = axs[1, 0]
    stationary = r.get("mode").round() != 1
    ax.plot(
        np.degrees(r.get("roll"))[stationary],
        np.degrees(r.get("roll_rate"))[stationary],
        lw=0.8,
        label="roll (gyro modes)",
    )
    ax.plot(
        np.degrees(r.get("pivot"))[stationary] / 10,
        np.degrees(r.get("pivot_rate"))[stationary] / 10,
        lw=0.8,
        label="pivot (angle and rate / 10)",
    )
    A = np.degrees(cfg.orbit.amplitude)
    ax.axvline(A, color="C3", lw=0.7, ls=":", label=f"requested orbit +-{A:g} deg")
    ax.axvline(-A, color="C3", lw=0.7, ls=":")
    ax.set_xlabel("angle (deg)")
    ax.set_ylabel("rate (deg/s)")
    ax.legend(fontsize=8)
    ax.set_title("Phase portraits (Fig. 10)")
    ax = axs[1, 1]
    ax.plot(r.series["reference"][0], r.series["reference"][1], "k--", lw=1, label="reference")
    ax.plot(r.get("x"), r.get("y"), lw=1.5, label="bikebot")
    for s in switches:
        ax.plot(
            s["state"]["x"],
            s["state"]["y"],
            "o",
            ms=6,
            label=f"{s['from']} -> {s['to']} at {s['time_s']:.1f} s",
        )
    path_axes(ax)
    ax.legend(fontsize=7)
    ax.set_title("Path (Fig. 11c)")
    if title is None:
        H = cfg.params.I_z * cfg.params.omega_s
        title = (
            f"{cfg.scenario}, controller {cfg.controller}, flywheel {H:.2f} N m s, b = {cfg.orbit.b:g}, "
            f"{cfg.sensors} sensors — {m.get('end_cause')}"
        )
    return finish_grid(fig, axs, title)


def plot_orbit_feasibility(p, bs=(0.5, 1.0, 2.0, 4.0), paper_amplitude=None, momenta=None):
    """Largest roll amplitude of the orbit O_b that the gyro can hold within
    Eq. (21), against flywheel momentum I_z omega_s, for several b; Table 1's
    momentum and the paper's orbit (Fig. 10) marked."""
    H0 = p.I_z * p.omega_s
    momenta = np.linspace(0.25 * H0, 4 * H0, 40) if momenta is None else momenta
    A_paper = math.radians(2.0) if paper_amplitude is None else paper_amplitude
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for b in bs:
        g = OrbitGains(b=b)
        amps = [math.degrees(max_orbit_amplitude(p.replace(omega_s=H / p.I_z), g, tol=1e-5)) for H in momenta]
        ax.plot(momenta, amps, lw=1.8, label=f"b = {b:g} m/s$^2$")
    H_need = momentum_for_orbit(p, OrbitGains(b=1.0), A_paper)
    ax.axvline(H0, color="k", ls="--", lw=1, label=f"Table 1: $I_z\\omega_s$ = {H0:.2f} N m s")
    ax.axhline(
        math.degrees(A_paper),
        color="C3",
        ls=":",
        lw=1,
        label=f"paper's orbit (Fig. 10): {math.degrees(A_paper):g} deg",
    )
    ax.plot(
        [H_need],
        [math.degrees(A_paper)],
        "o",
        color="C3",
        mec="k",
        label=f"needed at b = 1: {H_need:.1f} N m s",
    )
    ax.set_xlabel(r"flywheel momentum $I_z\omega_s$ (N m s)")
    ax.set_ylabel("largest holdable roll amplitude (deg)")
    ax.set_title(
        r"Orbits $\mathcal{O}_b$ the gyro can hold within Eq. (21) "
        f"($\\varphi_w^{{max}}$ = {math.degrees(p.phi_w_max):.0f} deg, "
        f"$u_w^{{max}}$ = {p.u_w_max:g} rad/s, $\\gamma_w^{{max}}$ = {p.gamma_w_max:g} rad/s$^2$)",
        fontsize=9,
    )
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig

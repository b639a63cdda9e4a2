"""Figures of the gyrobalancer: the gyro scenarios (Figs. 10-11) and which
orbits the flywheel can hold within Eq. (21)."""

from __future__ import annotations

import math

import matplotlib.pyplot as plt
import numpy as np

from bikebot_drake.controllers.gyro_laws import OrbitGains, max_orbit_amplitude, momentum_for_orbit
from bikebot_drake.controllers.supervisor import MOVING
from bikebot_drake.viz.common import break_where, finish_grid, legend_below, path_axes

#: Where the paper shows each gyro scenario's panels: the stationary orbit is
#: Fig. 10, the switching run Fig. 11 (its phase portraits in Fig. 10's manner).
_PAPER_FIGURES = {
    "stationary": {"roll": "Fig. 10", "angles": "Fig. 10", "phase": "Fig. 10"},
    "switching": {
        "roll": "Fig. 11a",
        "angles": "Fig. 11b",
        "phase": "in the manner of Fig. 10",
        "path": "Fig. 11c",
    },
}


def plot_gyro_run(result, title: str | None = None):
    """A run that uses the gyro, in the manner of Figs. 10-11: roll (and
    speed) and the pivot (and steering) against time with the switch instants
    marked, the roll and the pivot phase portraits over the samples in the
    gyro's modes (stationary, transition), and the XY path. Panels with
    nothing to show are left out: no phase portraits for a run that never
    leaves the moving mode (an "8" under C-bar), no speed or path for the
    stationary scenario; v1* and v2* are drawn only where the switch acts.
    Each figure number in a title is the paper's figure of that scenario."""
    r, cfg, m = result, result.config, result.metrics
    t = r.t
    refs = _PAPER_FIGURES.get(cfg.scenario, {})
    switches = m.get("switches") or []
    speed = r.get("speed")
    x, y = r.get("x"), r.get("y")
    moves = float(np.max(np.abs(speed))) > 1e-3
    travels = float(np.hypot(np.ptp(x), np.ptp(y))) > 0.05
    gyro_mode = np.round(r.get("mode")) != MOVING
    panels = ["roll", "angles"] + (["roll_phase", "pivot_phase"] if gyro_mode.any() else [])
    panels += ["path"] if travels else []
    # two panels a row; an odd last panel (the path) spans the row
    rows = [panels[i : i + 2] if i + 1 < len(panels) else [panels[i]] * 2 for i in range(0, len(panels), 2)]
    fig, ax_of = plt.subplot_mosaic(rows, figsize=(11, 4.1 * len(rows)))

    def titled(ax, text, key):
        ax.set_title(text + (f" ({refs[key]})" if key in refs else ""))

    def mark(ax):
        for k, s in enumerate(switches):
            ax.axvline(s["time_s"], color="k", lw=0.7, ls="--", label="mode switch" if k == 0 else None)

    ax = ax_of["roll"]
    ax.plot(t, np.degrees(r.get("roll")), label=r"roll $\varphi_b$ (deg)")
    ax.set_xlabel("time t (s)")
    ax.set_ylabel(r"roll $\varphi_b$ (deg)")
    mark(ax)
    twins = []
    if moves:
        ax2 = ax.twinx()
        twins.append(ax2)
        ax2.plot(t, speed, color="C2", label="speed $v_r$ (m/s)")
        if cfg.scenario == "switching":
            ax2.axhline(cfg.switch.v1, color="C2", lw=0.6, ls=":", label=f"v1* = {cfg.switch.v1:g} m/s")
            ax2.axhline(cfg.switch.v2, color="C2", lw=0.6, ls="-.", label=f"v2* = {cfg.switch.v2:g} m/s")
        ax2.set_ylabel("speed $v_r$ (m/s)", color="C2")
    legend_below(ax, *twins, ncol=3)
    titled(ax, "Roll and speed" if moves else "Roll", "roll")

    ax = ax_of["angles"]
    ax.plot(t, np.degrees(r.get("pivot")), label=r"pivot $\varphi_w$")
    if moves:
        ax.plot(t, np.degrees(r.get("steer")), label=r"steering $\phi$")
    stop = np.degrees(cfg.params.phi_w_max)
    ax.axhline(stop, color="C0", lw=0.6, ls=":", label=f"pivot stops ±{stop:g} deg")
    ax.axhline(-stop, color="C0", lw=0.6, ls=":")
    mark(ax)
    ax.set_xlabel("time t (s)")
    ax.set_ylabel("angle (deg)")
    legend_below(ax, ncol=4)
    titled(ax, "Pivot and steering" if moves else "Pivot", "angles")

    if "roll_phase" in ax_of:
        # NaN outside the gyro's modes: each stay in them is its own curve, with
        # no straight segment across the moving phase.
        roll, roll_rate, pivot, pivot_rate = break_where(
            gyro_mode,
            np.degrees(r.get("roll")),
            np.degrees(r.get("roll_rate")),
            np.degrees(r.get("pivot")),
            np.degrees(r.get("pivot_rate")),
        )
        ax = ax_of["roll_phase"]
        ax.plot(roll, roll_rate, lw=0.8, label="roll in the stationary and transition modes")
        A = np.degrees(cfg.orbit.amplitude)
        ax.axvline(A, color="C3", lw=0.7, ls=":", label=f"requested orbit ±{A:g} deg")
        ax.axvline(-A, color="C3", lw=0.7, ls=":")
        ax.set_xlabel(r"roll $\varphi_b$ (deg)")
        ax.set_ylabel(r"roll rate $\dot\varphi_b$ (deg/s)")
        legend_below(ax, ncol=1)
        titled(ax, "Roll phase portrait", "phase")
        ax = ax_of["pivot_phase"]
        ax.plot(pivot, pivot_rate, lw=0.8, color="C1", label="pivot in the stationary and transition modes")
        ax.set_xlabel(r"pivot $\varphi_w$ (deg)")
        ax.set_ylabel(r"pivot rate $\dot\varphi_w$ (deg/s)")
        legend_below(ax, ncol=1)
        titled(ax, "Pivot phase portrait", "phase")

    if "path" in ax_of:
        ax = ax_of["path"]
        ax.plot(r.series["reference"][0], r.series["reference"][1], "k--", lw=1, label="reference")
        ax.plot(x, y, lw=1.5, label="bikebot")
        for s in switches:
            ax.plot(
                s["state"]["x"],
                s["state"]["y"],
                "o",
                ms=6,
                label=f"{s['from']} -> {s['to']} at {s['time_s']:.1f} s",
            )
        path_axes(ax)
        legend_below(ax, ncol=2)
        titled(ax, "Path (seen from above)", "path")
    if title is None:
        H = cfg.params.I_z * cfg.params.omega_s
        title = (
            f"{cfg.scenario}, controller {cfg.controller}, flywheel {H:.2f} N m s, b = {cfg.orbit.b:g}, "
            f"{cfg.sensors} sensors — {m.get('end_cause')}"
        )
    return finish_grid(fig, [ax_of[k] for k in panels], title)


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
    legend_below(ax, ncol=2)
    fig.tight_layout()
    return fig

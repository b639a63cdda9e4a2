"""Figures. Every axis has a label with units; every curve a legend entry."""

from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg") if matplotlib.get_backend().lower() not in ("agg", "pdf", "svg") else None
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def plot_open_loop(result):
    """Roll against time for an open-loop release, with the linearised
    prediction phi_0 cosh(lambda t) and the fall angle marked."""
    from bikebot_drake.scenarios.open_loop import roll_eigenvalue

    cfg, m = result.config, result.metrics
    p = cfg.params
    t = result.t
    roll = np.degrees(result.get("roll"))
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(10, 3.8))
    ax.plot(t, roll, lw=2, label="BikebotPlant (Drake Simulator)")
    if cfg.speed0 == 0 and not any(cfg.actuation):
        lam = roll_eigenvalue(p)
        lin = math.degrees(cfg.roll0) * np.cosh(lam * t)
        ax.plot(t, lin, "--", label=rf"linearised $\varphi_0\cosh(\lambda t)$, $\lambda$={lam:.2f} 1/s")
    fall = math.degrees(p.roll_fall)
    ax.axhline(fall * np.sign(roll[-1] or 1), color="k", lw=0.8, ls=":", label=f"fall angle {fall:.0f} deg")
    if m["fall_time_s"] is not None:
        ax.axvline(m["fall_time_s"], color="C3", lw=0.8, label=f"fell at t = {m['fall_time_s']:.2f} s")
    ax.set_xlabel("time t (s)")
    ax.set_ylabel(r"roll $\varphi_b$ (deg)")
    ax.set_ylim(min(0, roll.min()) - 1, fall * 1.15)
    ax.set_title(f"Open-loop release at {math.degrees(cfg.roll0):.1f} deg, v = {cfg.speed0:g} m/s")
    ax.legend(fontsize=8, loc="upper left")
    ax.grid(alpha=0.3)
    ax2.plot(roll, np.degrees(result.get("roll_rate")), lw=2)
    ax2.set_xlabel(r"roll $\varphi_b$ (deg)")
    ax2.set_ylabel(r"roll rate $\dot\varphi_b$ (deg/s)")
    ax2.set_title("Phase portrait")
    ax2.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def _arc_length(x, y):
    return np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(x), np.diff(y)))])


#: Position errors the paper reports (m): Sec. 4.1 (Fig. 6: below 0.15 m on the
#: line, below 0.8 m on the circle and the "8") and Sec. 4.2 (Fig. 11: within 0.4 m).
PAPER_ERROR_BOUNDS_M = {"line": 0.15, "circle": 0.8, "figure8": 0.8, "switching": 0.4}


def plot_tracking(result, title: str | None = None):
    """A closed-loop run in the manner of Fig. 6: XY path against the
    reference, position error over time, roll and phi_b^e over arc length, and
    the control inputs (steering angle, speed, steering rate)."""
    r, cfg = result, result.config
    x, y = r.get("x"), r.get("y")
    xd, yd = r.series["reference"][0], r.series["reference"][1]
    t = r.t
    fig, axs = plt.subplots(2, 2, figsize=(11, 8))
    ax = axs[0, 0]
    ax.plot(xd, yd, "k--", lw=1, label="reference $r_d$")
    ax.plot(x, y, lw=1.5, label="bikebot $r_{C_2}$")
    ax.plot(x[:1], y[:1], "o", color="C0", label="start")
    ax.set_xlabel("X (m)")
    ax.set_ylabel("Y (m), positive to the right")
    ax.invert_yaxis()  # frame N has Z down: Y to the right of X when seen from above
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize=8)
    ax.set_title("Path (seen from above)")
    ax = axs[0, 1]
    ax.plot(t, r.position_error(), lw=1.2)
    ax.axvline(cfg.transient, color="k", lw=0.8, ls=":", label=f"transient ({cfg.transient:g} s)")
    m = r.metrics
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
    if r.position_error().size and np.nanmax(r.position_error()) > 0:
        ax.set_yscale("log")
    ax.legend(fontsize=8)
    ax.set_title("Tracking error")
    ax = axs[1, 0]
    s = _arc_length(x, y)
    ax.plot(s, np.degrees(r.get("roll")), lw=1.5, label=r"roll $\varphi_b$")
    ax.plot(s, np.degrees(r.get("roll_e")), "--", lw=1.2, label=r"BEM $\varphi_b^e$ (Eq. 13)")
    ax.set_xlabel("arc length (m)")
    ax.set_ylabel("angle (deg)")
    ax.legend(fontsize=8)
    ax.set_title("Roll and balance equilibrium")
    ax = axs[1, 1]
    ax.plot(t, np.degrees(r.get("steer")), lw=1.2, label=r"steering $\phi$ (deg)")
    ax.plot(
        t,
        np.degrees(r.get("steer_rate")) / 10,
        lw=0.8,
        alpha=0.7,
        label=r"steering rate $\dot\phi$ (10 deg/s)",
    )
    ax.set_xlabel("time t (s)")
    ax.set_ylabel("steering (deg), steering rate (10 deg/s)")
    ax2 = ax.twinx()
    ax2.plot(t, r.get("speed"), color="C2", lw=1.2, label="speed $v_r$ (m/s)")
    ax2.set_ylabel("speed $v_r$ (m/s)", color="C2")
    lines = ax.get_legend_handles_labels()
    lines2 = ax2.get_legend_handles_labels()
    ax.legend(lines[0] + lines2[0], lines[1] + lines2[1], fontsize=8, loc="upper right")
    ax.set_title("Control inputs")
    for a in axs.ravel():
        a.grid(alpha=0.3)
    if title is None:
        title = (
            f"{cfg.scenario}, R = {cfg.radius:g} m, v = {cfg.speed:g} m/s, controller {cfg.controller}, "
            f"{cfg.sensors} sensors, seed {cfg.seed} — {m.get('end_cause')}"
        )
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def save_figure(fig, path_stem) -> list:
    """Save as PNG, PDF and SVG; return the paths."""
    from pathlib import Path

    stem = Path(path_stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    paths = []
    for ext in ("png", "pdf", "svg"):
        path = stem.with_suffix(f".{ext}")
        fig.savefig(path, dpi=150, bbox_inches="tight")
        paths.append(path)
    plt.close(fig)
    return paths


def plot_gain_map(a0s, a1s, stable_continuous, stable_sampled, *, speed: float, period: float, marks=None):
    """Which roll gains (a0, a1) give a stable straight-line loop at ``speed``,
    continuous-time and sampled every ``period`` (zero-order hold)."""
    fig, axs = plt.subplots(1, 2, figsize=(11, 4.5), sharey=True)
    for ax, stable, title in zip(
        axs,
        (stable_continuous, stable_sampled),
        ("continuous-time controller", f"sampled at {1 / period:g} Hz (ZOH)"),
        strict=True,
    ):
        ax.pcolormesh(a0s, a1s, stable.astype(float), cmap="RdYlGn", vmin=0, vmax=1, shading="nearest")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel(r"$a_0$ (1/s$^2$)")
        ax.set_title(f"{title}, v = {speed:g} m/s\n(green: stable, red: unstable)")
        for label, (a0, a1), style in marks or []:
            ax.plot(a0, a1, style, ms=9, mec="k", label=label)
        if marks:
            ax.legend(fontsize=8, loc="lower right")
    axs[0].set_ylabel(r"$a_1$ (1/s)")
    fig.tight_layout()
    return fig


def plot_orbit_feasibility(p, bs=(0.5, 1.0, 2.0, 4.0), paper_amplitude=None, momenta=None):
    """Largest roll amplitude of the orbit O_b that the gyro can hold within
    Eq. (21), against flywheel momentum I_z omega_s, for several b; Table 1's
    momentum and the paper's orbit (Fig. 10) marked."""
    import math

    from bikebot_drake.controllers.gyro_laws import OrbitGains, max_orbit_amplitude, momentum_for_orbit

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
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, fontsize=8, loc="upper left")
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
    ax.set_xlabel("X (m)")
    ax.set_ylabel("Y (m), positive to the right")
    ax.invert_yaxis()
    ax.legend(fontsize=7)
    ax.set_title("Path (Fig. 11c)")
    for a in axs.ravel():
        a.grid(alpha=0.3)
    H = cfg.params.I_z * cfg.params.omega_s
    if title is None:
        title = (
            f"{cfg.scenario}, controller {cfg.controller}, flywheel {H:.2f} N m s, b = {cfg.orbit.b:g}, "
            f"{cfg.sensors} sensors — {m.get('end_cause')}"
        )
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def plot_compare(c_result, cbar_result, title: str | None = None):
    """Controller C against C-bar on the same start and seed (Figs. 8-9):
    position error, roll against its BEM, steering and pivot over time."""
    cfg = c_result.config
    fig, axs = plt.subplots(2, 2, figsize=(11, 7), sharex=True)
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
        ax.axvline(cfg.transient, color="k", lw=0.6, ls=":")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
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
    if title is None:
        shape = cfg.scenario if cfg.scenario == "line" else f"{cfg.scenario} R = {cfg.radius:g} m"
        title = f"C against C-bar: {shape}, v = {cfg.speed:g} m/s, {cfg.sensors} sensors, seed {cfg.seed}"
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig

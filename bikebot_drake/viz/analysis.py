"""Figures of the linear analyses: eigenvalues against speed, root loci and
the roll-gain stability map. Every axis has a label with units; saved with
:func:`bikebot_drake.viz.common.save_figure`."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from bikebot_drake.viz.common import legend_below

#: Display names of the swept loops.
LOOP_LABELS = {
    "open": "open loop (steering, pivot held)",
    "C": "C (Eq. 15)",
    "Cbar": r"$\bar C$ (Eq. 24), $\epsilon_d$ > 0 (= C at the equilibrium)",
    "Cbar_eps0": r"$\bar C$ with $\epsilon_d$ = 0 (gyro always on)",
    "gyro": r"gyro upright regulation (Eq. 31, $E_d$ = 0)",
}


def _real_parts(sweep, name, kind):
    xs, ys = [], []
    for v, eig in zip(sweep.speeds, sweep.eigenvalues[name][kind], strict=True):
        if eig is None:
            continue
        moving = eig[np.abs(eig) > 1e-9]
        xs.extend([v] * len(moving))
        ys.extend(moving.real)
    return np.array(xs), np.array(ys)


def plot_eig_sweep(sweep):
    """Real parts against speed (top) and root loci coloured by speed
    (bottom) of the loops in ``sweep`` (an :class:`~bikebot_drake.analysis.eigs.EigSweep`),
    continuous-time and sampled (ZOH, equivalent s = log(z) / T)."""
    hz = 1 / sweep.period
    fig, axs = plt.subplots(2, 3, figsize=(15, 9))
    panels = [
        (axs[0, 0], ["open", "gyro"], "open loop and the gyro at speed"),
        (axs[0, 1], ["C"], "controller C"),
        (axs[0, 2], ["Cbar_eps0"], r"$\bar C$, $\epsilon_d$ = 0 (speed-independent)"),
    ]
    for ax, names, title in panels:
        for i, name in enumerate(names):
            if name not in sweep.eigenvalues:
                continue
            for kind, marker, alpha in (("continuous", "o", 0.8), ("sampled", "x", 0.8)):
                x, y = _real_parts(sweep, name, kind)
                label = f"{LOOP_LABELS[name]}, {'continuous' if kind == 'continuous' else f'{hz:g} Hz ZOH'}"
                ax.scatter(
                    x,
                    y,
                    s=14,
                    marker=marker,
                    color=f"C{2 * i + (kind == 'sampled')}",
                    alpha=alpha,
                    label=label,
                )
            for kind, ls in (("continuous", "--"), ("sampled", ":")):
                b = sweep.boundaries[name][kind]
                if b is not None:
                    ax.axvline(b, color="k", ls=ls, lw=0.9, label=f"stable above {b:.3f} m/s ({kind})")
        ax.axhline(0, color="k", lw=0.6)
        if any(n in ("C", "Cbar_eps0") for n in names):
            ax.axvspan(
                sweep.speeds.min(), sweep.v_min, color="0.85", label=f"below v_min = {sweep.v_min:g} m/s"
            )
        ax.set_yscale("symlog", linthresh=1.0)
        ax.set_xlabel("speed v (m/s)")
        ax.set_ylabel(r"Re $\lambda$ (1/s, symlog)")
        ax.set_title(f"{title}: real parts (neutral modes omitted)", fontsize=10)
        legend_below(ax, ncol=1, fontsize=7)
        ax.grid(alpha=0.3)
    loci = [
        (axs[1, 0], "C", "continuous", "C, continuous"),
        (axs[1, 1], "C", "sampled", f"C, {hz:g} Hz (s = log z / T)"),
    ]
    for ax, name, kind, title in loci:
        pts = [
            (v, e)
            for v, eig in zip(sweep.speeds, sweep.eigenvalues[name][kind], strict=True)
            if eig is not None
            for e in eig
        ]
        if pts:
            v = np.array([q[0] for q in pts])
            e = np.array([q[1] for q in pts])
            sc = ax.scatter(e.real, e.imag, c=v, cmap="viridis", s=12)
            fig.colorbar(sc, ax=ax, label="speed v (m/s)")
        ax.axvline(0, color="k", lw=0.6)
        ax.set_xlim(-16, 4)
        ax.set_ylim(-16, 16)
        ax.set_xlabel(r"Re $\lambda$ (1/s)")
        ax.set_ylabel(r"Im $\lambda$ (rad/s)")
        ax.set_title(f"root locus against speed: {title}", fontsize=10)
        ax.grid(alpha=0.3)
    _plot_z_plane(fig, axs[1, 2], sweep)
    fig.tight_layout()
    return fig


def _plot_z_plane(fig, ax, sweep):
    """The sampled loops' z-plane eigenvalues with the unit circle."""
    T = sweep.period
    pts = [
        (v, np.exp(e * T))
        for v, eig in zip(sweep.speeds, sweep.eigenvalues["C"]["sampled"], strict=True)
        if eig is not None
        for e in eig
    ]
    v = np.array([q[0] for q in pts])
    z = np.array([q[1] for q in pts])
    sc = ax.scatter(z.real, z.imag, c=v, cmap="viridis", s=12, label="C")
    fig.colorbar(sc, ax=ax, label="speed v (m/s)")
    if "gyro" in sweep.eigenvalues:
        zg = np.exp(sweep.eigenvalues["gyro"]["sampled"][0] * T)
        inside = zg[np.abs(zg) <= 1.6]
        ax.scatter(inside.real, inside.imag, marker="x", color="C3", s=30, label="gyro regulation")
        for zo in zg[np.abs(zg) > 1.6]:
            ax.annotate(
                f"gyro: z = {zo.real:.2f}{zo.imag:+.2f}j (off axes)",
                xy=(-1.55, 0.0),
                xytext=(-1.5, 0.9),
                fontsize=8,
                arrowprops={"arrowstyle": "->", "color": "C3"},
                color="C3",
            )
    th = np.linspace(0, 2 * np.pi, 361)
    ax.plot(np.cos(th), np.sin(th), "k", lw=0.8, label="unit circle")
    ax.set_xlim(-1.6, 1.6)
    ax.set_ylim(-1.2, 1.2)
    ax.set_aspect("equal")
    ax.set_xlabel("Re z")
    ax.set_ylabel("Im z")
    ax.set_title(f"z-plane of the {1 / T:g} Hz loops (ZOH)", fontsize=10)
    legend_below(ax, ncol=1, fontsize=7)
    ax.grid(alpha=0.3)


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
            legend_below(ax, ncol=1)
    axs[0].set_ylabel(r"$a_1$ (1/s)")
    fig.tight_layout()
    return fig


def plot_whipple_eigs(sweep, *, title: str = "Whipple bicycle", published=None):
    """The benchmark's eigenvalues against speed (Meijaard 2007, Fig. 3):
    real parts (solid dots) and imaginary parts (grey) of the lean-steer
    eigenvalues, the self-stable band between the weave and capsize speeds
    shaded. ``sweep``: an :class:`~bikebot_drake.analysis.whipple_eigs.EigenSweep`;
    ``published``: optional {speed: [eigenvalues]} drawn as open circles."""
    fig, ax = plt.subplots(figsize=(8, 5.5))
    v = np.repeat(sweep.speeds_mps, sweep.eigenvalues.shape[1])
    e = sweep.eigenvalues.reshape(-1)
    ax.scatter(v, e.real, s=3, color="C0", label="real part")
    cplx = e.imag > 1e-9
    ax.scatter(v[cplx], e.imag[cplx], s=3, color="0.55", label="imaginary part (weave)")
    lo, hi = sweep.weave_speed_mps, sweep.capsize_speed_mps
    if np.isfinite(lo) and np.isfinite(hi):
        ax.axvspan(lo, hi, color="C2", alpha=0.15, label=f"self-stable: {lo:.4f} to {hi:.4f} m/s")
        for s, name in ((lo, "weave"), (hi, "capsize")):
            ax.axvline(s, color="C2", lw=0.8)
            ax.annotate(f"{name}\n{s:.4f} m/s", (s, 0), xytext=(4, 6), textcoords="offset points", fontsize=8)
    if published:
        pv, pe = zip(*[(s, x) for s, xs in published.items() for x in xs], strict=True)
        pe = np.array(pe)
        ax.scatter(pv, pe.real, s=40, facecolors="none", edgecolors="k", label="Meijaard 2007, Table 2")
        ax.scatter(np.array(pv)[pe.imag > 0], pe.imag[pe.imag > 0], s=40, facecolors="none", edgecolors="k")
    ax.axhline(0, color="k", lw=0.6)
    ax.set_ylim(-10, 10)
    ax.set_xlim(sweep.speeds_mps.min(), sweep.speeds_mps.max())
    ax.set_xlabel("forward speed v (m/s)")
    ax.set_ylabel("eigenvalue (1/s)")
    ax.set_title(title)
    legend_below(ax, ncol=2)
    ax.grid(alpha=0.3)
    return fig

"""The paper's claims, measured (issue 13): C against C-bar per scenario with
its confidence interval, the factor sweep, the linearized loops of C and of
C-bar with eps_d = 0, and Theorem 1's bound against the measured error."""

from __future__ import annotations

import math

import matplotlib.pyplot as plt
import numpy as np


def _interval(row):
    ci = row.get("ci95")
    mid = row.get("relative_change")
    if mid is None or not ci or not all(v is not None and math.isfinite(v) for v in ci):
        return None
    return 100 * mid, 100 * (mid - ci[0]), 100 * (ci[1] - mid)


def plot_compare_summary(rows: list[dict]):
    """Per scenario: the paired relative change of C-bar's integrated error
    against C's (%), its mean and 95 % interval, and each seed's value."""
    fig, ax = plt.subplots(figsize=(7.5, 3.6))
    for i, r in enumerate(rows):
        per = [100 * p["relative_change"] for p in r.get("per_seed", [])]
        ax.plot([i] * len(per), per, ".", color="0.6", ms=5, label="one seed" if i == 0 else None)
        iv = _interval(r)
        if iv is not None:
            ax.errorbar([i + 0.15], [iv[0]], yerr=[[iv[1]], [iv[2]]], fmt="o", color="C0", capsize=4,
                        label="mean, 95 % CI" if i == 0 else None)  # fmt: skip
        else:
            ax.annotate("no pairs", (i, 0), ha="center", va="bottom", fontsize=8, color="C3")
    ax.axhline(0, color="k", lw=0.8)
    ax.set_xticks(range(len(rows)), [f"{r['name']}\n{r['n_pairs']}/{len(r['seeds'])} pairs" for r in rows])
    ax.set_ylabel("C-bar vs C: change of int |e_p| dt (%)")
    r0 = rows[0] if rows else {}
    ax.set_title(f"C-bar against C, paired by seed ({r0.get('sensors', '')} sensors, "
                 f"{r0.get('speed_mps', 0):g} m/s): below 0 C-bar is better", fontsize=9)  # fmt: skip
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def plot_factor_sweep(sweep: dict):
    """One panel per scenario (three to a row): under each setting of the
    factor sweep, the paired relative change of C-bar's integrated error
    against C's (%), each seed's value (grey) and the mean with its 95 %
    interval; each panel has its own scale, the verdict is written beside
    each interval."""
    from bikebot_drake.scenarios.compare import verdict

    settings = list(sweep["rows"])
    names = [r["name"] for r in sweep["rows"][settings[0]]]
    ncols = min(3, len(names))
    nrows = -(-len(names) // ncols)
    size = (4.6 * ncols + 1.6, (0.55 * len(settings) + 1.4) * nrows)
    fig, axs = plt.subplots(nrows, ncols, figsize=size, squeeze=False, sharey=True)
    short = {"C-bar smaller": "smaller", "C-bar larger": "larger", "no difference resolved": "n.s."}
    for j, name in enumerate(names):
        ax = axs[j // ncols, j % ncols]
        for i, f in enumerate(settings):
            row = next(r for r in sweep["rows"][f] if r["name"] == name)
            per = [100 * p["relative_change"] for p in row.get("per_seed", [])]
            ax.plot(per, [i] * len(per), "|", color="0.55", ms=7, gid="seed")
            iv = _interval(row)
            if iv is not None:
                ax.errorbar([iv[0]], [i], xerr=[[iv[1]], [iv[2]]], fmt="o", color=f"C{i}", capsize=3, ms=4)
                said = short.get(verdict(row), verdict(row))
                ax.annotate(f"{iv[0]:+.2f} % ({said})", (iv[0], i), xytext=(0, 5), textcoords="offset points",
                            ha="center", fontsize=7)  # fmt: skip
            else:
                ax.annotate(f"{row['n_pairs']} pairs", (0, i), ha="center", fontsize=7, color="C3")
        ax.axvline(0, color="k", lw=0.8)
        ax.set_yticks(range(len(settings)), [sweep["settings"][f] for f in settings], fontsize=8)
        ax.set_ylim(len(settings) - 0.3, -0.6)  # the paper's setting on top
        ax.set_xlabel("C-bar vs C: change of int |e_p| dt (%)", fontsize=8)
        ax.set_title(name, fontsize=9)
        ax.grid(True, axis="x", alpha=0.3)
    for k in range(len(names), nrows * ncols):
        axs[k // ncols, k % ncols].axis("off")
    r0 = sweep["rows"][settings[0]][0]
    fig.suptitle(f"What C-bar's effect depends on, one factor at a time from the paper's setting "
                 f"({r0.get('speed_mps', 0):g} m/s; below 0 C-bar is better; grey: one seed)",
                 fontsize=10)  # fmt: skip
    fig.tight_layout()
    return fig


def plot_linear_gap(linear: dict):
    """The linearized straight-line loops of C and of C-bar with eps_d = 0:
    the gain from a steering-rate disturbance to e_p against frequency, and
    the eigenvalues."""
    w = np.asarray(linear["frequencies_rad_s"])
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(10, 3.8))
    labels = {"C": "C (Eq. 15)", "Cbar": "C-bar, eps_d = 0 (Eq. 24)"}
    for i, (name, rec) in enumerate(linear["loops"].items()):
        ax.loglog(w, rec["steer_rate"]["magnitude_m"], color=f"C{i}", label=labels.get(name, name))
        eig = np.array(rec["eigenvalues"])
        ax2.plot(eig[:, 0], eig[:, 1], "ox"[i], color=f"C{i}", ms=7, mfc="none", label=labels.get(name, name))
    ax.set_xlabel("frequency (rad/s)")
    ax.set_ylabel("|e_p| per rad/s of steering-rate disturbance (m)")
    ax.set_title(f"straight line at {linear['speed_mps']:g} m/s, linearized", fontsize=9)
    ax.legend(fontsize=8)
    ax.grid(True, which="both", alpha=0.3)
    ax2.axvline(0, color="k", lw=0.8)
    ax2.set_xlabel("Re (1/s)")
    ax2.set_ylabel("Im (1/s)")
    ax2.set_title("closed-loop eigenvalues", fontsize=9)
    ax2.legend(fontsize=8)
    ax2.grid(True, alpha=0.3)
    fig.tight_layout()
    return fig


def plot_theorem1(records: list[dict]):
    """Theorem 1 against the measured error: for each run (a dict with
    ``label`` and the ``theorem1_*`` metrics of ``bikebot simulate``), the
    measured sup of ||e_p|| after the transient and the bounds: the derived
    reading, (B3) as printed, the bound on the run's own residual and the
    impulse-response (L1) bound (log scale)."""
    fig, ax = plt.subplots(figsize=(max(6.0, 0.9 * len(records) + 2), 4.2))
    kinds = [
        ("theorem1_measured_sup_m", "measured sup ||e_p||", "k", "o"),
        ("theorem1_l1_bound_m", "L1 bound (k1 = 0)", "C2", "v"),
        ("theorem1_bound_m", "Theorem 1, derived reading, d_p of Eq. 19", "C0", "s"),
        ("theorem1_bound_effective_m", "Theorem 1, derived, on the run's residual", "C1", "D"),
        ("theorem1_bound_paper_m", "Theorem 1, (B3) as printed", "C3", "^"),
    ]
    x = np.arange(len(records))
    for j, (key, label, color, marker) in enumerate(kinds):
        vals = [r.get(key) for r in records]
        ok = [i for i, v in enumerate(vals) if v is not None and v > 0]
        ax.semilogy(x[ok] + 0.08 * (j - 2), [vals[i] for i in ok], marker, color=color, label=label, ms=6)
    for i, r in enumerate(records):
        if r.get("theorem1_holds") is False:
            ax.annotate("fails", (i, r["theorem1_bound_m"]), xytext=(0, -12), textcoords="offset points",
                        ha="center", fontsize=7, color="C3")  # fmt: skip
    ax.set_xticks(x, [r["label"] for r in records], fontsize=8)
    ax.set_ylabel("m (after the transient)")
    ax.set_title("Theorem 1's bound on ||e_p|| against the measured error", fontsize=10)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    ax.grid(True, which="both", axis="y", alpha=0.3)
    fig.tight_layout()
    return fig

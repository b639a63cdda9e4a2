"""The figure of the open-loop release (:mod:`bikebot_drake.scenarios.open_loop`)."""

from __future__ import annotations

import math

import matplotlib.pyplot as plt
import numpy as np

from bikebot_drake.scenarios.open_loop import roll_eigenvalue
from bikebot_drake.viz.common import legend_below


def plot_open_loop(result):
    """Roll against time for an open-loop release, with the linearised
    prediction phi_0 cosh(lambda t) and the fall angle marked."""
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
    legend_below(ax)
    ax.grid(alpha=0.3)
    ax2.plot(roll, np.degrees(result.get("roll_rate")), lw=2)
    ax2.set_xlabel(r"roll $\varphi_b$ (deg)")
    ax2.set_ylabel(r"roll rate $\dot\varphi_b$ (deg/s)")
    ax2.set_title("Phase portrait")
    ax2.grid(alpha=0.3)
    fig.tight_layout()
    return fig

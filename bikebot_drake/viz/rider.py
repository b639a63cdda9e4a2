"""The figure of the bikebot-rider run on the "8" (Figs. 5, 12 and 13 in
spirit; :mod:`bikebot_drake.rider.scenarios`)."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from bikebot_drake.viz.common import legend_below, path_axes


def plot_rider_comparison(rider, bike=None, title: str | None = None):
    """Path, roll and its BEM, trunk and its BEM, steering and speed, for the
    rider run and (if given) the riderless run of controller C."""
    fig, ax = plt.subplots(3, 2, figsize=(11, 11))
    t = rider.t
    a = ax[0, 0]
    a.plot(rider.get("x_d"), rider.get("y_d"), "k--", lw=1, label="reference")
    a.plot(rider.get("x"), rider.get("y"), label="with rider")
    if bike is not None:
        a.plot(bike.get("x"), bike.get("y"), label="riderless, C")
    path_axes(a)  # Y to the right of X, drawn downwards as in the tracking figures
    a.set_title("path (seen from above)")
    legend_below(a, ncol=3)
    a = ax[0, 1]
    e = np.hypot(rider.get("x") - rider.get("x_d"), rider.get("y") - rider.get("y_d"))
    a.plot(t, e, label="with rider")
    if bike is not None:
        a.plot(bike.t, bike.position_error(), label="riderless, C")
    a.set(xlabel="t (s)", ylabel="|e_p| (m)", title="position error")
    legend_below(a, ncol=3)
    a = ax[1, 0]
    a.plot(t, np.degrees(rider.get("roll")), label="phi_b (rider)")
    a.plot(t, np.degrees(rider.get("roll_e")), "--", label="BEM phi_b^e (rider)")
    if bike is not None:
        a.plot(bike.t, np.degrees(bike.get("roll")), alpha=0.7, label="phi_b (riderless)")
    a.set(xlabel="t (s)", ylabel="roll (deg)", title="bike roll and its BEM (Fig. 5c)")
    legend_below(a, ncol=3)
    a = ax[1, 1]
    a.plot(t, np.degrees(rider.get("trunk")), label="phi_h")
    a.plot(t, np.degrees(rider.get("trunk_e")), "--", label="BEM phi_h^e")
    a2 = a.twinx()
    a2.plot(t, rider.get("trunk_torque"), color="C3", alpha=0.4, lw=0.8, label="tau_h (N m)")
    a2.set_ylabel("tau_h (N m)")
    a.set(xlabel="t (s)", ylabel="trunk roll rel. to bike (deg)", title="trunk and its BEM (Fig. 5d)")
    legend_below(a, a2, ncol=3)
    a = ax[2, 0]
    a.plot(t, np.degrees(rider.get("steer")), label="with rider")
    if bike is not None:
        a.plot(bike.t, np.degrees(bike.get("steer")), label="riderless, C")
    a.set(xlabel="t (s)", ylabel="steering phi (deg)", title="steering (Fig. 5e)")
    legend_below(a, ncol=3)
    a = ax[2, 1]
    a.plot(t, rider.get("speed"), label="with rider")
    if bike is not None:
        a.plot(bike.t, bike.get("speed"), label="riderless, C")
    a.set(xlabel="t (s)", ylabel="v_r (m/s)", title="speed (Fig. 5f)")
    legend_below(a, ncol=3)
    c = rider.config
    fig.suptitle(title or f'"8" R = {c.radius:g} m, v = {c.speed:g} m/s, trunk: {c.trunk}', fontsize=10)
    fig.tight_layout()
    return fig

"""The gyro's hand-over (issue 13, part 3): its region of attraction as a
function of the pivot angle and rate at the switch, and the hand-over states
the switching scenario actually reaches.

The region is the sampled one of :mod:`bikebot_drake.analysis.roa` (the
gyro's upright regulation at standstill, the 100 Hz loop on a batch, the
same law objects and recovery criterion), released from every (roll, roll
rate) of its grid with the pivot at ``pivot`` and the pivot rate the gyro's
law holds (its memory, the rate it was applying before the hand-over) at
``pivot_rate``. The pivot rate matters through gamma_w^max: the law can
change the rate by at most gamma_w^max per second, so a pivot moving toward
its stop at the switch must first be braked.

A hand-over state is read off a switching run (``bikebot simulate
--scenario switching``) at each change of the supervisor's mode: the plant's
state at the first sample of the new mode, and the pivot rate applied at
the sample before (what the gyro law's memory holds when it takes over).
The gyro's law takes the balance at moving -> transition (its stationary
command acts in the transition, while the steering is returned to zero) and
keeps it at transition -> stationary; the region is computed at standstill
with the steering at zero, where the roll dynamics do not depend on the
speed, so it is exact for the second and, for the first, holds only as far
as the steering is already near zero (the JSON records the steering and
speed of each hand-over).
"""

from __future__ import annotations

import math

import numpy as np

from bikebot_drake.analysis.roa import (
    RoaConfig,
    RoaResult,
    initial_states,
    simulate_batch,
)
from bikebot_drake.plant.bikebot import BikebotState

#: Default pivot angles (deg) and pivot rates (rad/s) of the regions.
PIVOTS_DEG = (-40.0, -20.0, 0.0, 20.0, 40.0)
PIVOT_RATES = (-0.5, 0.0, 0.5)
#: The mode changes whose state the gyro's law takes over.
GYRO_HANDOVERS = (("moving", "transition"), ("transition", "stationary"))


def _check_cfg(cfg: RoaConfig) -> None:
    if cfg.controller != "gyro":
        raise ValueError(
            f"the hand-over region is the gyro's: RoaConfig.controller must be 'gyro', got {cfg.controller!r}"
        )


def handover_outcome(cfg: RoaConfig, roll, roll_rate, pivot, pivot_rate):
    """Run the gyro's sampled loop of ``cfg`` (:func:`~bikebot_drake.analysis.roa.simulate_batch`)
    from released states (roll rad, roll rate rad/s, pivot rad; broadcast
    together) with the law's held pivot rate at ``pivot_rate`` (rad/s);
    return its :class:`~bikebot_drake.analysis.roa.BatchOutcome`.

    The first sample is at t = period: the law starts from rest at t = 0 (as
    in the diagram), and reads the held rate from then on.

    Raises:
        ValueError: ``cfg`` is not the gyro's, or |pivot| is beyond
            phi_w^max, or |pivot_rate| beyond u_w^max.
    """
    _check_cfg(cfg)
    p = cfg.params
    roll, roll_rate, pivot, pivot_rate = np.broadcast_arrays(
        *(np.atleast_1d(np.asarray(v, float)) for v in (roll, roll_rate, pivot, pivot_rate))
    )
    if np.any(np.abs(pivot) > p.phi_w_max):
        raise ValueError(f"pivot: |phi_w| must be <= phi_w^max = {p.phi_w_max:g} rad")
    if np.any(np.abs(pivot_rate) > p.u_w_max):
        raise ValueError(f"pivot_rate: |u_w| must be <= u_w^max = {p.u_w_max:g} rad/s")
    x0 = initial_states(cfg, roll.ravel(), roll_rate.ravel())
    BikebotState(x0).pivot = pivot.ravel()
    return simulate_batch(cfg, x0, memory0=pivot_rate.ravel()[None, :], t0=cfg.period)


def gyro_region(cfg: RoaConfig, pivot: float = 0.0, pivot_rate: float = 0.0) -> RoaResult:
    """The gyro's sampled region of attraction on the grid of ``cfg`` (roll,
    roll rate) with the pivot at ``pivot`` (rad) and its held rate at
    ``pivot_rate`` (rad/s) at the release. At (0, 0) it is
    :func:`~bikebot_drake.analysis.roa.sampled_roa`'s region."""
    import time

    wall = time.perf_counter()
    roll, rate = cfg.grid_states()
    out = handover_outcome(cfg, roll, rate, pivot, pivot_rate)
    rec = out.recovered.reshape(cfg.grid, cfg.grid)
    rolls, rates = cfg.axes()
    cell = math.degrees(rolls[1] - rolls[0]) * math.degrees(rates[1] - rates[0])
    return RoaResult(
        cfg, rolls, rates, rec, float(rec.sum() * cell), float(rec.mean()), time.perf_counter() - wall
    )


def handover_states(result) -> list[dict]:
    """The hand-over states of a gyro run (a :class:`~bikebot_drake.loop.run.Result`):
    per change of the logged mode, its time (s), the modes, and the state
    there in units named in the keys: roll, roll rate, pivot, steering
    (deg, deg/s), speed (m/s) and the pivot rate applied at the sample
    before (rad/s)."""
    from bikebot_drake.controllers.supervisor import MODE_NAMES

    mode = result.get("mode").round().astype(int)
    u_w = result.get("pivot_rate")
    out = []
    for i in np.nonzero(np.diff(mode))[0] + 1:
        out.append({
            "time_s": float(result.t[i]),
            "from": MODE_NAMES[int(mode[i - 1])],
            "to": MODE_NAMES[int(mode[i])],
            "speed_mps": float(result.get("speed")[i]),
            "steer_deg": math.degrees(result.get("steer")[i]),
            "roll_deg": math.degrees(result.get("roll")[i]),
            "roll_rate_deg_s": math.degrees(result.get("roll_rate")[i]),
            "pivot_deg": math.degrees(result.get("pivot")[i]),
            "pivot_rate_rad_s": float(u_w[i - 1]),
        })  # fmt: skip
    return out


def handover_study(
    cfg: RoaConfig,
    runs: dict,
    *,
    pivots_deg=PIVOTS_DEG,
    pivot_rates=PIVOT_RATES,
) -> dict:
    """The regions of :func:`gyro_region` for each pivot angle (deg) and
    held pivot rate (rad/s), and the hand-over states of ``runs`` (label ->
    SimulationConfig of a switching run, run here) held against the region:
    each hand-over the gyro takes (:data:`GYRO_HANDOVERS`) is also run from
    its own (roll, roll rate, pivot, pivot rate) through the same batch
    loop, and ``recovers`` says whether it meets the recovery criterion.

    Returns the JSON of ``bikebot handover``: the grid axes (deg, deg/s),
    ``regions`` (pivot_deg, pivot_rate_rad_s, area_deg2_per_s, fraction,
    recovered map [i_rate][i_roll]) and ``runs`` (label -> end cause and
    the hand-over states).
    """
    from bikebot_drake.loop.run import run

    _check_cfg(cfg)
    regions = []
    for pr in pivot_rates:
        for pd in pivots_deg:
            r = gyro_region(cfg, math.radians(pd), float(pr))
            regions.append({
                "pivot_deg": float(pd), "pivot_rate_rad_s": float(pr), "area_deg2_per_s": r.area_deg2_per_s,
                "fraction": r.fraction, "recovered": r.recovered.astype(int).tolist(),
            })  # fmt: skip
    rolls, rates = cfg.axes()
    out_runs = {}
    for label, sim in runs.items():
        res = run(config=sim)
        states = handover_states(res)
        for s in states:
            if (s["from"], s["to"]) in GYRO_HANDOVERS:
                o = handover_outcome(cfg, math.radians(s["roll_deg"]), math.radians(s["roll_rate_deg_s"]),
                                     math.radians(s["pivot_deg"]), s["pivot_rate_rad_s"])  # fmt: skip
                s["recovers"] = bool(o.recovered[0])
        out_runs[label] = {
            "controller": sim.controller,
            "sensors": sim.sensors,
            "seed": sim.seed,
            "omega_s_rad_s": sim.params.omega_s,
            "end_cause": res.metrics["end_cause"],
            "handovers": states,
        }
    return {
        "omega_s_rad_s": cfg.params.omega_s,
        "momentum_N_m_s": cfg.params.I_z * cfg.params.omega_s,
        "grid": cfg.grid,
        "horizon_s": cfg.horizon,
        "period_s": cfg.period,
        "criterion": {
            "roll_tol_deg": math.degrees(cfg.roll_tol),
            "rate_tol_deg_s": math.degrees(cfg.rate_tol),
        },
        "rolls_deg": np.degrees(rolls).tolist(),
        "roll_rates_deg_s": np.degrees(rates).tolist(),
        "regions": regions,
        "runs": out_runs,
    }

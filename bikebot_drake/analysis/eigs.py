"""Eigenvalues against speed, stability boundaries, and how far the
linearization can be trusted (the linear range within the actuator limits).

Built on :func:`bikebot_drake.analysis.linearization.linearize_line`; the CLI
commands ``bikebot linearize`` and ``bikebot eigs`` call the functions here.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from bikebot_drake.analysis.linearization import (
    ACTUATION_NAMES,
    ACTUATION_UNITS,
    ERROR_STATE_NAMES,
    ERROR_STATE_UNITS,
    K_STEER,
    STEERING_CONTROLLERS,
    LineLinearization,
    _jacobian,
    line_equilibrium,
    line_reference,
    linearize_line,
    loop_laws,
)
from bikebot_drake.controllers.eic_laws import DIAGNOSTIC_NAMES, V_MIN, EicGains
from bikebot_drake.controllers.gyro_laws import OrbitGains, pivot_rate_bounds
from bikebot_drake.params import BikebotParams

#: The loops ``bikebot eigs`` sweeps: (name, controller, eps_d override).
#: C-bar with the paper's dead band is C exactly at the equilibrium (the
#: sweep checks it), so the figure shows C-bar with eps_d = 0 instead.
SWEEP_LOOPS = (
    ("open", "open", None),
    ("C", "C", None),
    ("Cbar", "Cbar", None),
    ("Cbar_eps0", "Cbar", 0.0),
    ("gyro", "gyro", None),
)


def parse_speed_range(text: str) -> np.ndarray:
    """Speeds (m/s) from "start:stop:step" (stop included when on the grid)
    or a single "v".

    Raises:
        ValueError: not numbers, a negative speed, step <= 0, or an empty or
            reversed range (stop < start).
    """
    parts = text.split(":")
    try:
        nums = [float(s) for s in parts]
    except ValueError:
        raise ValueError(f"speed range {text!r} is not start:stop:step in m/s") from None
    if len(nums) == 1:
        nums = [nums[0], nums[0], 1.0]
    if len(nums) != 3 or not all(math.isfinite(x) for x in nums):
        raise ValueError(f"speed range {text!r} is not start:stop:step in m/s")
    start, stop, step = nums
    if start < 0:
        raise ValueError(f"speed range {text!r}: speeds must be >= 0 m/s, got start {start:g}")
    if step <= 0:
        raise ValueError(f"speed range {text!r}: step must be > 0 m/s, got {step:g}")
    if stop < start:
        raise ValueError(f"speed range {text!r} is empty or reversed (stop {stop:g} < start {start:g})")
    n = int(math.floor((stop - start) / step + 1e-9)) + 1
    return np.round(start + step * np.arange(n), 12)


def _params_for(p: BikebotParams, eps_d):
    return p if eps_d is None else p.replace(eps_d=eps_d)


# ---------------------------------------------------------------------------
# Linear range
# ---------------------------------------------------------------------------


@dataclass
class LinearRange:
    """Peaks of the linear response to a roll perturbation, per radian of
    initial roll, and the largest initial roll (rad) for which each stays
    within its limit. ``None`` where the loop is unstable (the linear
    response grows without bound).

    peaks: {"steer": rad, "steer_rate": rad/s, "pivot": rad, "pivot_rate":
        rad/s, "pivot_accel": rad/s^2, "d_0": rad/s^2 (C-bar, eps_d > 0)} per rad.
    limits: the same keys: steer_max, steer_rate_max, phi_w_max, the pivot
        rate bound f_wc^+(0) of Eq. (21), gamma_w_max, and eps_d (the dead
        band below which C-bar acts as C).
    roll_max: {key: rad} the initial roll at which that peak reaches its limit.
    binding: the key with the smallest roll_max (the first limit to bite).
    """

    horizon: float
    peaks: dict | None
    limits: dict
    roll_max: dict | None
    binding: str | None


def linear_range(
    lin: LineLinearization,
    params: BikebotParams | None = None,
    gains: EicGains | None = None,
    *,
    horizon: float = 5.0,
    v_min: float = V_MIN,
) -> LinearRange:
    """How small an initial roll must be for the linear loop ``lin`` to keep
    inside the actuator limits over ``horizon`` s.

    The response z(t) to z(0) = e_roll is integrated exactly (matrix
    exponential on a 0.2 ms grid, or the sampled-data recursion), the
    actuation is u = K z, and the pivot acceleration is K_pivot z' (the
    change of the held rate per period, divided by T, when sampled).
    """
    p = BikebotParams() if params is None else params
    g = EicGains() if gains is None else gains
    lo, hi = pivot_rate_bounds(p, 0.0)
    limits = {
        "steer": p.steer_max,
        "steer_rate": p.steer_rate_max,
        "pivot": p.phi_w_max,
        "pivot_rate": float(min(hi, -lo)),
        "pivot_accel": p.gamma_w_max,
    }
    d0_row = None
    if lin.controller == "Cbar" and p.eps_d > 0:
        limits["d_0"] = p.eps_d
        ref = line_reference(lin.speed)
        eic = loop_laws(p, g, "C", v_min=v_min)[0]  # d_0 is the EIC law's diagnostic

        def d_0(z):
            out, _ = eic(0.0, {"state": z, "reference": ref}, eic.initial_memory())
            return np.array([out["diagnostics"][DIAGNOSTIC_NAMES.index("d_0")]])

        d0_row = _jacobian(d_0, line_equilibrium(lin.speed))[0]
    if not lin.stable and lin.max_growth > 1e-9:
        return LinearRange(horizon, None, limits, None, None)
    n = len(ERROR_STATE_NAMES)
    z = np.zeros(n)
    z[ERROR_STATE_NAMES.index("roll")] = 1.0
    if lin.period is None:
        from scipy.linalg import expm

        dt = 2e-4
        E = expm(lin.A * dt)
        steps = int(round(horizon / dt))
        Z = np.empty((steps + 1, n))
        Z[0] = z
        for k in range(steps):
            Z[k + 1] = E @ Z[k]
        U = Z @ lin.K.T
        accel = Z @ (lin.K[2] @ lin.A)
    else:
        steps = int(round(horizon / lin.period))
        m = len(lin.A_d)  # n, or n + 1 when the loop carries the held pivot rate
        Z = np.zeros((steps + 1, m))
        Z[0, :n] = z
        for k in range(steps):
            Z[k + 1] = lin.A_d @ Z[k]
        U = Z[:, :n] @ lin.K.T
        if m > n:  # the pivot rate u_k is the loop's own last row, held in the next state
            U[:, 2] = Z @ lin.A_d[n]
        Z = Z[:, :n]
        accel = np.diff(np.concatenate([[0.0], U[:, 2]])) / lin.period
    peaks = {
        "steer": float(np.abs(Z[:, 5]).max()),
        "steer_rate": float(np.abs(U[:, 1]).max()),
        "pivot": float(np.abs(Z[:, 8]).max()),
        "pivot_rate": float(np.abs(U[:, 2]).max()),
        "pivot_accel": float(np.abs(accel).max()),
    }
    if d0_row is not None:
        peaks["d_0"] = float(np.abs(Z @ d0_row).max())
    roll_max = {k: (limits[k] / v if v > 1e-12 else math.inf) for k, v in peaks.items()}
    binding = min(roll_max, key=roll_max.get)
    return LinearRange(horizon, peaks, limits, roll_max, binding)


# ---------------------------------------------------------------------------
# One linearization as a record (bikebot linearize --json)
# ---------------------------------------------------------------------------


def _pairs(values) -> list:
    return [[float(np.real(v)), float(np.imag(v))] for v in sorted(values, key=lambda e: (e.real, e.imag))]


def _finite(x):
    return None if x is None or not math.isfinite(x) else float(x)


def linearization_record(
    params: BikebotParams | None = None,
    gains: EicGains | None = None,
    *,
    speed: float,
    controller: str,
    period: float | None,
    orbit: OrbitGains | None = None,
    k_steer: float = K_STEER,
    v_min: float = V_MIN,
) -> dict:
    """Linearize and return a JSON-ready record: eigenvalues as [re, im]
    pairs (1/s; for a sampled loop the equivalent log(z) / T, and
    "z_eigenvalues" too), A, B, K, the state and input names and units, and
    the linear range (:func:`linear_range`)."""
    p = BikebotParams() if params is None else params
    g = EicGains() if gains is None else gains
    lin = linearize_line(
        p, g, speed=speed, controller=controller, period=period, orbit=orbit, k_steer=k_steer, v_min=v_min
    )
    rng = linear_range(lin, p, g, v_min=v_min)
    rec = {
        "speed_mps": float(speed),
        "controller": controller,
        "period_s": period,
        "method": lin.method,
        "equilibrium": "upright standstill" if speed == 0 else "straight line, tracking-error coordinates",
        "state_names": list(ERROR_STATE_NAMES),
        "state_units": list(ERROR_STATE_UNITS),
        "input_names": list(ACTUATION_NAMES),
        "input_units": list(ACTUATION_UNITS),
        "eigenvalues": _pairs(lin.eigenvalues),
        "eigenvalue_units": "1/s" if period is None else "1/s (log(z) / T of the sampled loop)",
        "z_eigenvalues": None if lin.z_eigenvalues is None else _pairs(lin.z_eigenvalues),
        "A": lin.A.tolist(),
        "A_note": "continuous-time closed loop dz/dt = A z + B w (w: additive actuation disturbance)",
        "B": lin.B.tolist(),
        "K": lin.K.tolist(),
        "A_d": None if lin.A_d is None else lin.A_d.tolist(),
        "stable": lin.stable,
        "max_growth_per_s": lin.max_growth,
        "neutral_modes": lin.neutral,
        "eps_d": p.eps_d,
        "gains": g.to_dict(),
        "linear_range": {
            "horizon_s": rng.horizon,
            "peaks_per_rad_roll": rng.peaks,
            "limits": rng.limits,
            "roll_max_rad": None
            if rng.roll_max is None
            else {k: _finite(v) for k, v in rng.roll_max.items()},
            "binding": rng.binding,
        },
    }
    return rec


# ---------------------------------------------------------------------------
# Sweep against speed (bikebot eigs)
# ---------------------------------------------------------------------------


@dataclass
class EigSweep:
    """Eigenvalues of each loop of :data:`SWEEP_LOOPS` against speed.

    eigenvalues[name][kind]: list over ``speeds`` of complex arrays (1/s;
        log(z) / T for kind "sampled"), or None where the loop cannot run
        (C and C-bar below v_min).
    stable[name][kind]: list of bool or None.
    boundaries[name][kind]: the speed (m/s) above which the loop is stable
        over the rest of the sweep (bisection to 1 mm/s), None if it is
        stable at every speed it runs or at none.
    """

    speeds: np.ndarray
    period: float
    v_min: float
    eigenvalues: dict = field(default_factory=dict)
    stable: dict = field(default_factory=dict)
    growth: dict = field(default_factory=dict)
    boundaries: dict = field(default_factory=dict)


def _lin(p, g, speed, controller, eps_d, period, v_min):
    return linearize_line(
        _params_for(p, eps_d), g, speed=float(speed), controller=controller, period=period, v_min=v_min
    )


def _boundary(p, g, controller, eps_d, period, v_min, speeds, stable) -> float | None:
    idx = [i for i, s in enumerate(stable) if s is not None]
    if not idx or all(stable[i] for i in idx) or not any(stable[i] for i in idx):
        return None
    last_bad = max(i for i in idx if not stable[i])
    if last_bad == idx[-1]:
        return None
    lo, hi = float(speeds[last_bad]), float(speeds[last_bad + 1])
    while hi - lo > 1e-3:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if _lin(p, g, mid, controller, eps_d, period, v_min).stable else (mid, hi)
    return hi


def eig_column(payload: dict) -> dict:
    """One task of :func:`eig_sweep` on the engine: one loop, continuous or
    sampled, at every speed, and its stability boundary. ``payload`` is plain
    data (params, gains, loop [name, controller, eps_d], period or None,
    v_min, speeds); so is the result (eigenvalues as sorted [re, im] pairs,
    None where a steering loop cannot run)."""
    from bikebot_drake import config

    p = config.from_data(BikebotParams, payload["params"])
    g = config.from_data(EicGains, payload["gains"])
    _, controller, eps_d = payload["loop"]
    T, v_min, speeds = payload["period"], payload["v_min"], np.asarray(payload["speeds"], float)
    eig, st, gr = [], [], []
    for v in speeds:
        if controller in STEERING_CONTROLLERS and v < v_min:
            for column in (eig, st, gr):
                column.append(None)
            continue
        lin = _lin(p, g, v, controller, eps_d, T, v_min)
        eig.append(_pairs(lin.eigenvalues))
        st.append(bool(lin.stable))
        gr.append(float(lin.max_growth))
    return {"eigenvalues": eig, "stable": st, "growth": gr,
            "boundary": _boundary(p, g, controller, eps_d, T, v_min, speeds, st)}  # fmt: skip


def _check_column(result) -> None:
    """Refuse a stored column whose lists differ in length or that lacks its
    boundary (a record eig_sweep would otherwise fail on half-way)."""
    lengths = {key: len(result[key]) for key in ("eigenvalues", "stable", "growth")}
    if len(set(lengths.values())) != 1:
        raise ValueError(
            "eigenvalues, stable and growth differ in length (one entry per speed each): "
            + ", ".join(f"{k} has {n}" for k, n in lengths.items())
        )
    boundary = result["boundary"]
    if boundary is not None and not (isinstance(boundary, (int, float)) and math.isfinite(boundary)):
        raise ValueError(f"boundary must be None or a speed in m/s, got {boundary!r}")


def eig_sweep(
    speeds,
    params: BikebotParams | None = None,
    gains: EicGains | None = None,
    *,
    period: float = 0.01,
    v_min: float = V_MIN,
    loops=SWEEP_LOOPS,
    progress=None,
    workers: int = 2,
    scheduler: str | None = "in-process",
    store_dir=None,
    fresh: bool = False,
    announce=print,
) -> EigSweep:
    """Linearize every loop of ``loops`` at every speed, continuous and
    sampled every ``period`` s (ZOH), on the sweep engine: one task
    (:func:`eig_column`) per loop and kind. ``scheduler`` and ``workers`` as
    for :func:`bikebot_drake.sweeps.engine.run_tasks` (default: in this
    process; None: a local Dask cluster of ``workers``); with ``store_dir``
    the columns are kept in the result store and a rerun of the same sweep
    reads them back (``fresh``: recompute). ``progress()`` is called once
    per speed of each finished column."""
    from bikebot_drake import config
    from bikebot_drake.sweeps.engine import run_tasks
    from bikebot_drake.sweeps.store import ResultStore

    p = BikebotParams() if params is None else params
    g = EicGains() if gains is None else gains
    if not (math.isfinite(period) and period > 0):
        raise ValueError(f"period must be > 0 s, got {period!r}")
    speeds = np.asarray(speeds, float)
    out = EigSweep(speeds, period, v_min)
    common = {"params": config.to_data(p), "gains": config.to_data(g), "v_min": float(v_min),
              "speeds": [float(v) for v in speeds]}  # fmt: skip
    store = None if store_dir is None else ResultStore(store_dir, fresh=fresh)
    items, done = {}, {}
    for name, controller, eps_d in loops:
        for kind, T in (("continuous", None), ("sampled", float(period))):
            payload = {**common, "loop": [name, controller, eps_d], "period": T}
            key = f"{name}_{kind}" if store is None else store.key(f"eigs_{name}_{kind}", payload)
            items[key] = (name, kind, payload)
            rec = None if store is None else store.get(key, payload, check=_check_column)
            if rec is not None:
                done[key] = rec["result"]

    def keep(key, result):
        done[key] = result if store is None else store.put(key, items[key][2], result)["result"]
        for _ in speeds:
            if progress is not None:
                progress()

    if progress is not None:
        for _ in range(len(done) * len(speeds)):
            progress()
    todo = [(k, payload) for k, (_, _, payload) in items.items() if k not in done]
    run_tasks(eig_column, todo, on_result=keep, workers=workers, scheduler=scheduler, total=len(items),
              desc="eigs", unit="column", progress=False, announce=announce)  # fmt: skip
    for key, (name, kind, _) in items.items():
        r = done[key]
        for d in (out.eigenvalues, out.stable, out.growth, out.boundaries):
            d.setdefault(name, {})
        out.eigenvalues[name][kind] = [
            None if e is None else np.array([complex(re, im) for re, im in e]) for e in r["eigenvalues"]
        ]
        out.stable[name][kind], out.growth[name][kind] = r["stable"], r["growth"]
        out.boundaries[name][kind] = r["boundary"]
    return out


def sweep_record(sweep: EigSweep) -> dict:
    """JSON-ready form of an EigSweep (eigenvalues as [re, im] pairs)."""
    series = {}
    for name in sweep.eigenvalues:
        series[name] = {
            kind: {
                "eigenvalues": [None if e is None else _pairs(e) for e in sweep.eigenvalues[name][kind]],
                "stable": sweep.stable[name][kind],
                "max_growth_per_s": sweep.growth[name][kind],
                "stable_above_mps": sweep.boundaries[name][kind],
            }
            for kind in ("continuous", "sampled")
        }
    return {
        "speeds_mps": sweep.speeds.tolist(),
        "period_s": sweep.period,
        "v_min_mps": sweep.v_min,
        "eigenvalue_units": "1/s (sampled: log(z) / T)",
        "loops": {name: {"controller": c, "eps_d": e} for name, c, e in SWEEP_LOOPS if name in series},
        "series": series,
    }


def write_sweep(sweep: EigSweep, out_dir) -> dict:
    """Write eigs.json and eigs.csv (one row per eigenvalue) to ``out_dir``.

    Raises:
        ValueError: a loop's eigenvalue or stability list is not one entry per
            speed (checked before anything is written).
    """
    n = len(sweep.speeds)
    for name, kinds in sweep.eigenvalues.items():
        for kind, per_speed in kinds.items():
            got = (len(per_speed), len(sweep.stable[name][kind]))
            if got != (n, n):
                raise ValueError(
                    f"sweep {name} {kind}: {got[0]} eigenvalue sets and {got[1]} stability flags "
                    f"for {n} speeds"
                )
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"json": out / "eigs.json", "csv": out / "eigs.csv"}
    paths["json"].write_text(json.dumps(sweep_record(sweep), indent=1) + "\n")
    with paths["csv"].open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["loop", "kind", "speed_mps", "index", "re_per_s", "im_per_s", "stable"])
        for name, kinds in sweep.eigenvalues.items():
            for kind, per_speed in kinds.items():
                for v, eig, st in zip(sweep.speeds, per_speed, sweep.stable[name][kind], strict=True):
                    if eig is None:
                        continue
                    for i, e in enumerate(sorted(eig, key=lambda e: (e.real, e.imag))):
                        w.writerow([name, kind, f"{v:g}", i, f"{e.real:.10g}", f"{e.imag:.10g}", int(st)])
    return paths

"""The region-of-attraction study over speed (``bikebot roa``): resumable,
parallel over speeds.

Items are the EIC's region at every grid speed the EIC can run at
(>= V_MIN) and the gyro's upright regulation at standstill. Each item is a
Dask task (:mod:`bikebot_drake.sweeps.engine`) that receives its config as
data and builds its own systems; its result is stored atomically, keyed by
its full config, as soon as it finishes (:mod:`bikebot_drake.sweeps.store`,
``<out>/items/<label>-<hash>.json``). A rerun reuses every item whose file
holds the same config, so an interrupted study resumes where it stopped and
loses nothing it finished, and a changed horizon or grid is recomputed.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np

from bikebot_drake._io import write_atomic
from bikebot_drake.analysis.roa import RoaConfig, RoaResult, agreement, sampled_roa
from bikebot_drake.analysis.switching_speeds import (
    SwitchCriteria,
    choose_switch_speeds,
    v1_against_margin,
    v2_against_ratio,
)
from bikebot_drake.controllers.eic_laws import V_MIN
from bikebot_drake.params import BikebotParams
from bikebot_drake.sweeps.engine import run_tasks
from bikebot_drake.sweeps.store import ResultStore

#: The criteria's values over which the JSON and the figure give v1* and v2*:
#: roll margins (deg), torque ratios tau_s / (I_z omega_s u_w^max) (1) and
#: steering angles (deg) of tau_s.
V1_MARGINS_DEG = tuple(0.5 * k for k in range(19))
V2_RATIOS = (0.25, 0.5, 0.75, 1.0, 1.5, 2.0, 3.0, 4.0)
V2_STEER_DEG = (5.0, 10.0, 20.0, 30.0, 40.0)
#: The paper's switching speeds (Sec. 4.2), m/s.
PAPER_V1, PAPER_V2 = 1.2, 1.9


def parse_speeds(text: str) -> np.ndarray:
    """ "START:STOP:STEP" (m/s, STOP included when on the grid) or a comma list.

    Raises:
        ValueError: malformed, empty or reversed range, a speed <= 0, or a
            speed given twice.
    """
    try:
        if ":" in text:
            start, stop, step = (float(t) for t in text.split(":"))
            if not (step > 0 and stop >= start):
                raise ValueError(f"--speeds {text!r}: empty or reversed range (need STOP >= START, STEP > 0)")
            n = int(math.floor((stop - start) / step + 1e-9)) + 1
            speeds = start + step * np.arange(n)
        else:
            speeds = np.array([float(t) for t in text.split(",") if t.strip()])
    except ValueError as e:
        if "--speeds" in str(e):
            raise
        raise ValueError(f"--speeds {text!r}: expected START:STOP:STEP or a comma list of m/s") from None
    if speeds.size == 0:
        raise ValueError(f"--speeds {text!r}: no speeds")
    speeds = np.round(speeds, 9)
    if not np.all(np.isfinite(speeds)) or np.any(speeds <= 0):
        raise ValueError(f"--speeds {text!r}: speeds must be finite and > 0 m/s")
    values, counts = np.unique(speeds, return_counts=True)
    if np.any(counts > 1):
        raise ValueError(f"--speeds {text!r}: {values[counts > 1][0]:g} m/s is given more than once")
    return speeds


def item_key(cfg: RoaConfig) -> str:
    return f"{cfg.controller}_v{cfg.speed:.3f}"


def study_items(
    speeds, *, grid: int, horizon: float, params: BikebotParams | None = None, **common
) -> list[RoaConfig]:
    """The RoaConfigs of the study, in order (raises ValueError for a speed
    the bike cannot run at, e.g. above v_max)."""
    p = BikebotParams() if params is None else params
    items = []
    for v in speeds:
        if v > p.v_max:
            raise ValueError(f"--speeds: {v:g} m/s is above the bike's v_max = {p.v_max:g} m/s")
        if v >= V_MIN:
            items.append(
                RoaConfig(speed=float(v), controller="eic", grid=grid, horizon=horizon, params=p, **common)
            )
    items.append(RoaConfig(speed=0.0, controller="gyro", grid=grid, horizon=horizon, params=p, **common))
    return items


#: What ``model`` of :class:`SosSettings` certifies: the EIC loop's Taylor model with its
#: rigorous remainder (a certificate of the continuous loop), or the least-squares fit
#: (no error bound: not a certificate).
SOS_MODELS = ("taylor", "fitted")
SOS_FORMS = ("quartic", "quadratic", "V")
#: The EIC certificate's error coordinates (:func:`~bikebot_drake.analysis.sos.eic_line_field`):
#: along- and cross-track error, yaw, speed error, acceleration, steering, roll, roll rate.
SOS_COORDINATES = ("along", "cross", "yaw", "speed", "accel", "steer", "roll", "roll_rate")


@dataclasses.dataclass(frozen=True)
class SosSettings:
    """Every setting of an item's SOS certificate (``bikebot roa --sos``), as
    data: it travels to the worker in the task's payload and is part of the
    item's store key, so a resumed run never reuses a certificate made under
    other settings.

    Args:
        model: "taylor" (default): :func:`~bikebot_drake.analysis.sos.rigorous_eic_certificate`,
            the Taylor model of the loop's own law code with a rigorous remainder bound;
            "fitted": :func:`~bikebot_drake.analysis.sos.certify_item` on a least-squares fit,
            which is not a certificate of the loop (labelled so in the JSON).
        samples: states (>= 1) sampled inside each certified set and run on the true
            100 Hz loop.
        iterations: V steps (>= 0) of the bilinear alternation; None: 0 for "taylor"
            (the Lyapunov P, the best measured, docs/roa.md), 1 for "fitted".
        seed: of the Taylor directions and the validation samples.
        remainder_form: "quartic", "quadratic" or "V", the remainder's SOS term
            (:func:`~bikebot_drake.analysis.sos.rigorous_margin_step`).
        extra_orders: (>= 0) the remainder through the Taylor polynomial of degree 3 + k.
        level_max: (> 0, of V = z'Pz normalised on the Taylor cubic) the largest level tried.
        scenario: "fitted" only: states of the full-state scenario estimate (0: none).
        weights: "auto" (default: on where it applies, the quartic form with
            extra_orders > 0), "on" or "off": the remainder split per coordinate
            (:func:`~bikebot_drake.analysis.sos.remainder_weights`).
        split: the interval remainder's direction box cut at 0 in these
            coordinates of the error (``"yaw,speed,accel,steer:1"``, the default:
            each of them cut into 2 x 1 pieces, 16 pieces in all; ``"none"``). Names
            from :data:`SOS_COORDINATES`; docs/roa.md (rows 7 and 9) measures them.
    """

    model: str = "taylor"
    samples: int = 10_000
    iterations: int | None = None
    seed: int = 0
    remainder_form: str = "quartic"
    extra_orders: int = 2
    level_max: float = 1.0
    scenario: int = 0
    weights: str = "auto"
    split: str = "yaw,speed,accel,steer:1"

    def __post_init__(self):
        def bad(option, value, why):
            raise ValueError(f"--sos-{option} {value!r}: {why}")

        if self.model not in SOS_MODELS:
            bad("model", self.model, f"must be one of {', '.join(SOS_MODELS)}")
        if not (isinstance(self.samples, int) and self.samples >= 1):
            bad("samples", self.samples, "must be an integer >= 1 (states)")
        if self.iterations is not None and not (isinstance(self.iterations, int) and self.iterations >= 0):
            bad("iterations", self.iterations, "must be an integer >= 0 (V steps)")
        if self.remainder_form not in SOS_FORMS:
            bad("remainder-form", self.remainder_form, f"must be one of {', '.join(SOS_FORMS)}")
        if not (isinstance(self.extra_orders, int) and 0 <= self.extra_orders <= 6):
            bad("extra-orders", self.extra_orders, "must be an integer from 0 to 6 (Taylor orders)")
        if not (
            isinstance(self.level_max, (int, float)) and math.isfinite(self.level_max) and self.level_max > 0
        ):
            bad("level-max", self.level_max, "must be a finite number > 0 (level of V)")
        if not (isinstance(self.scenario, int) and self.scenario >= 0):
            bad("scenario", self.scenario, "must be an integer >= 0 (states)")
        if self.scenario and self.model != "fitted":
            bad("scenario", self.scenario, "applies to --sos-model fitted only")
        if self.weights not in ("auto", "on", "off"):
            bad("weights", self.weights, "must be one of auto, on, off")
        if self.weights == "on" and not (self.remainder_form == "quartic" and self.extra_orders > 0):
            bad(
                "weights",
                self.weights,
                "applies to --sos-remainder-form quartic with --sos-extra-orders >= 1",
            )
        self.direction_split  # noqa: B018 (parses --sos-split, raising its one-line error)

    @property
    def use_weights(self) -> bool:
        applies = self.remainder_form == "quartic" and self.extra_orders > 0
        return self.weights == "on" or (self.weights == "auto" and applies)

    @property
    def direction_split(self):
        """``split`` as :func:`~bikebot_drake.analysis.sos.taylor_remainder_bound`
        takes it: ((coordinate indices), N), or None."""
        text = self.split.strip() if isinstance(self.split, str) else None
        if text == "none":
            return None
        names_ = ", ".join(SOS_COORDINATES)
        why = f"must be NAMES:N, NAMES a comma list of {names_} and N an integer 1 to 4, or none"
        names, sep, count = (text or "").partition(":")
        coords = [c.strip() for c in names.split(",")] if sep else []
        if not coords or any(c not in SOS_COORDINATES for c in coords) or len(set(coords)) != len(coords):
            raise ValueError(f"--sos-split {self.split!r}: {why}")
        try:
            n = int(count)
        except ValueError:
            n = 0
        if not 1 <= n <= 4:
            raise ValueError(f"--sos-split {self.split!r}: {why}")
        return tuple(SOS_COORDINATES.index(c) for c in coords), n

    @property
    def v_steps(self) -> int:
        return (0 if self.model == "taylor" else 1) if self.iterations is None else self.iterations

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def sos_settings(certify) -> SosSettings | None:
    """None (no certificate), or the SosSettings of ``certify``: True, a
    SosSettings, or a dict of its fields."""
    if certify is False or certify is None:
        return None
    if certify is True:
        return SosSettings()
    if isinstance(certify, SosSettings):
        return certify
    return SosSettings(**certify)


def _slice_boundary(P, level: float, scale, ij, n: int = 73) -> list:
    """The slice {z'Pz <= level, other states 0} in (deg, deg/s) as a closed polygon."""
    S = np.asarray(P, float)[np.ix_(ij, ij)]
    th = np.linspace(0, 2 * np.pi, n)
    c = np.array([np.cos(th), np.sin(th)])
    r = np.sqrt(level / np.einsum("im,ij,jm->m", c, S, c))
    return np.degrees(np.array([scale[ij[0]] * r * c[0], scale[ij[1]] * r * c[1]])).tolist()


def certify_study_item(cfg: RoaConfig, settings: SosSettings, region: RoaResult) -> dict:
    """The SOS certificate of one item under ``settings``, with the fields
    the study's JSON and figures read: model_kind, is_certificate,
    certified_roll_halfwidth_deg, certified_roll_rate_halfwidth_deg_s,
    certified_area_deg2_per_s, certified_area_fraction (of ``region``'s
    sampled area), certificate_seconds, validation_failures,
    validation_samples, the remainder settings, boundary_deg (the certified
    slice, for the figure) and rho (the certified level; None unless the
    certificate holds and no validation state failed)."""
    from bikebot_drake.analysis import sos

    if settings.model == "fitted":
        out = sos.certify_item(cfg, samples=settings.samples, seed=settings.seed, iterations=settings.v_steps,
                               region=region, scenario=settings.scenario)  # fmt: skip
        out.update(model_kind="fitted", is_certificate=False,
                   note="NOT A CERTIFICATE: a least-squares fit of the loop with no error bound; "
                        "the default --sos-model taylor certifies the loop itself")  # fmt: skip
        return out
    if cfg.controller == "gyro":
        from bikebot_drake.analysis import sos_gyro

        return sos_gyro.gyro_study_certificate(
            cfg, samples=settings.samples, seed=settings.seed, region=region
        )
    out = sos.rigorous_eic_certificate(
        cfg, iterations=settings.v_steps, samples=settings.samples, seed=settings.seed, region=region,
        level_max=settings.level_max, form=settings.remainder_form, extra_orders=settings.extra_orders,
        weights=settings.use_weights, direction_split=settings.direction_split,
    )  # fmt: skip
    out.update(model_kind="taylor+remainder", is_certificate=True, remainder_form=settings.remainder_form,
               remainder_extra_orders=settings.extra_orders, level_max=settings.level_max,
               v_steps=settings.v_steps)  # fmt: skip
    ok = out.get("certified") and out.get("validation_failures") == 0
    out["rho"] = float(out["level"]) if ok else None
    if out.get("certified"):
        ij, scale, s = (6, 7), np.asarray(out["scale"]), float(out["level"])
        S = np.asarray(out["P"])[np.ix_(ij, ij)]
        out["certified_area_deg2_per_s"] = (
            math.pi * s / math.sqrt(np.linalg.det(S)) * math.degrees(scale[6]) * math.degrees(scale[7])
        )
        out["boundary_deg"] = _slice_boundary(out["P"], s, scale, ij)
        a = region.area_deg2_per_s
        out["certified_area_fraction"] = out["certified_area_deg2_per_s"] / a if a > 0 else None
    else:
        out.setdefault("certified_roll_halfwidth_deg", None)
        out.setdefault("certified_area_fraction", None)
        out.setdefault("validation_failures", None)
        out.setdefault("validation_samples", None)
    return out


def run_item(payload: dict) -> dict:
    """Compute one item (a task: its config arrives as data, ``{"config":
    RoaConfig data, "check": n, "certify": False or SosSettings data}``);
    returns its result."""
    cfg = RoaConfig.from_dict(payload["config"])
    check, settings = payload["check"], sos_settings(payload["certify"])
    region = sampled_roa(cfg)
    out = {"roa": region.to_dict(), "agreement": None, "certificate": None}
    if check > 0:
        out["agreement"] = agreement(cfg, check, seed=int(round(cfg.speed * 1000)))
    if settings is not None:
        out["certificate"] = certify_study_item(cfg, settings, region)
    if payload.get("full_state"):
        from bikebot_drake.analysis import full_state

        fs = full_state.FullStateSettings(**payload["full_state"])
        out["full_state"] = full_state.study_estimate(cfg, fs, out["certificate"])
    return out


def _item_config(cfg: RoaConfig, check: int, certify: SosSettings | None, full_state=None) -> dict:
    """What an item's result depends on: the region's config, the number of
    agreement checks, every setting of its certificate (False: none) and,
    when asked, of its full-state estimate (a FullStateSettings; absent
    otherwise, so the keys of stores made without it stay the same)."""
    out = {"roa": cfg.to_dict(), "check": check, "certify": False if certify is None else certify.to_dict()}
    if full_state is not None:
        out["full_state"] = full_state.to_dict()
    return out


def _check_result(grid: int):
    def check(result: dict) -> None:
        roa = RoaResult.from_dict(result["roa"])
        if roa.recovered.shape != (grid, grid):
            raise ValueError(f"a {grid}x{grid} map expected, got shape {roa.recovered.shape}")
        float(roa.area_deg2_per_s)
        a = result["agreement"]
        if a is not None:
            int(a["n"]), int(a["agree"]), a["fraction"]
        if result["certificate"] is not None and not isinstance(result["certificate"], dict):
            raise TypeError("the certificate is not a mapping")

    return check


def run_roa_study(
    out_dir,
    *,
    speeds,
    grid: int = 41,
    horizon: float = 10.0,
    jobs: int = 2,
    scheduler: str | None = None,
    fresh: bool = False,
    check: int = 2,
    certify: bool | dict | SosSettings = False,
    full_state=None,
    criteria: SwitchCriteria | None = None,
    params: BikebotParams | None = None,
    progress: bool = True,
    figures: bool = True,
    announce=print,
    report=None,
) -> dict:
    """Run (or resume) the study and return its summary (also what
    ``--json`` writes).

    Args:
        out_dir: folder; items go to items/<label>-<hash>.json
            (:class:`bikebot_drake.sweeps.store.ResultStore`), figures to figures/.
        speeds: m/s, the grid of speeds.
        grid: points per axis of each region (>= 3).
        horizon: s, T of the recovery criterion (> 0).
        jobs: worker processes of the local Dask cluster (>= 1).
        scheduler: a running Dask scheduler's address, or "in-process"
            (:mod:`bikebot_drake.sweeps.engine`).
        fresh: ignore the stored items.
        check: random initial conditions per item also run through the Drake
            Simulator for the batch-versus-Drake agreement (0: none).
        certify: the SOS certificate of each item (docs/roa.md): False (none),
            True (the default :class:`SosSettings`), a SosSettings or a dict of
            its fields.
        full_state: None, or the FullStateSettings (or a dict of its fields) of
            each item's full-state scenario estimate
            (:mod:`bikebot_drake.analysis.full_state`).
        criteria: SwitchCriteria of v1*/v2*.
        announce: gets the line naming the cluster and its dashboard.
        report: called with one line per item as its result arrives (the
            certificate's figures when there is one); None: no lines.

    Raises:
        KeyboardInterrupt: Ctrl-C, after storing every finished item and
            writing roa.partial.json of them (roa.json is not written).
    """
    if not (isinstance(grid, int) and grid >= 3):
        raise ValueError(f"--grid must be an integer >= 3, got {grid!r}")
    if not (math.isfinite(horizon) and horizon > 0):
        raise ValueError(f"--horizon must be > 0 s, got {horizon!r}")
    if not (isinstance(jobs, int) and jobs >= 1):
        raise ValueError(f"--jobs must be an integer >= 1, got {jobs!r}")
    if check < 0:
        raise ValueError(f"--check must be >= 0, got {check!r}")
    crit = SwitchCriteria() if criteria is None else criteria
    p = BikebotParams() if params is None else params
    certify = sos_settings(certify)
    if full_state is not None:
        from bikebot_drake.analysis.full_state import FullStateSettings, check_certified

        if isinstance(full_state, dict):
            full_state = FullStateSettings(**full_state)
        check_certified(full_state, certify)
    items = study_items(speeds, grid=grid, horizon=horizon, params=p)
    out = Path(out_dir)
    store = ResultStore(out / "items", fresh=fresh)
    by_key = {store.key(item_key(c), _item_config(c, check, certify, full_state)): c for c in items}
    records = {}

    def keep(key, result):
        cfg = by_key[key]
        store.put(key, _item_config(cfg, check, certify, full_state), result)
        records[item_key(cfg)] = {"key": item_key(cfg), "config": cfg.to_dict(), **result}
        if report is not None:
            report(item_line(cfg, result))

    for key, cfg in by_key.items():
        rec = store.get(key, _item_config(cfg, check, certify, full_state), check=_check_result(grid))
        if rec is not None:
            records[item_key(cfg)] = {"key": item_key(cfg), "config": cfg.to_dict(), **rec["result"]}
            if report is not None:
                report(item_line(cfg, rec["result"]) + " (stored)")
    todo = [(k, c) for k, c in by_key.items() if item_key(c) not in records]
    # Largest batches first, so the last task is short.
    todo.sort(key=lambda kc: kc[1].controller != "eic")
    sent = False if certify is None else certify.to_dict()
    extra = {} if full_state is None else {"full_state": full_state.to_dict()}
    payloads = [(k, {"config": c.to_dict(), "check": check, "certify": sent, **extra}) for k, c in todo]
    try:
        run_tasks(
            run_item, payloads, on_result=keep, workers=jobs, scheduler=scheduler, total=len(items),
            desc="roa", unit="item", progress=progress, announce=announce,
        )  # fmt: skip
    except KeyboardInterrupt:
        partial = {
            "finished": len(records),
            "items": len(items),
            "done": [
                {"item": k, "speed_mps": r["config"]["speed"], **_item_row(r)}
                for k, r in sorted(records.items())
            ],
        }
        write_atomic(out / "roa.partial.json", json.dumps(partial, indent=2) + "\n")
        raise
    summary = summarize(speeds, items, records, crit, p)
    if figures:
        # viz sits above analysis: imported only when figures are asked for
        from bikebot_drake.viz.roa import save_study_figures

        paths = save_study_figures(out / "figures", summary, records, p)
        summary["figures"] = [str(Path(x).relative_to(out)) for x in paths]  # relative: same JSON anywhere
    return summary


def summarize(speeds, items, records: dict, crit: SwitchCriteria, p: BikebotParams) -> dict:
    """The study's JSON: v1*, v2* beside the paper's, per speed the EIC
    region's area, certified rho and agreement, the gyro region, and the
    agreement over all checked initial conditions. Deterministic in its
    inputs (no wall times), so a resumed study ends with the same JSON."""
    regions = {}
    per_speed = []
    n_check = n_agree = 0
    for v in speeds:
        key = item_key(RoaConfig(speed=float(v), controller="eic", params=p)) if v >= V_MIN else None
        rec = records.get(key) if key else None
        row = {"speed_mps": float(v), "eic_runnable": rec is not None}
        if rec is None:
            row["reason"] = f"below the EIC minimum speed {V_MIN:g} m/s: the gyro balances here"
            regions[float(v)] = None
        else:
            roa = RoaResult.from_dict(rec["roa"])
            regions[float(v)] = roa
            row.update(_item_row(rec))
        per_speed.append(row)
    gyro_rec = next(r for k, r in records.items() if k.startswith("gyro"))
    gyro = RoaResult.from_dict(gyro_rec["roa"])
    for rec in records.values():
        if rec.get("agreement"):
            n_check += rec["agreement"]["n"]
            n_agree += rec["agreement"]["agree"]
    choice = choose_switch_speeds(p, regions, gyro, crit)
    return {
        **choice,
        "paper_v1_star_mps": PAPER_V1,
        "paper_v2_star_mps": PAPER_V2,
        "criteria": {
            k: (v if k in ("orbit_b", "torque_ratio") else math.degrees(v))
            for k, v in dataclasses.asdict(crit).items()
        },
        "criteria_units": "deg, deg/s (switch_rate), m/s^2 (orbit_b), 1 (torque_ratio)",
        "v1_star_vs_margin": v1_against_margin(p, regions, crit, np.radians(V1_MARGINS_DEG)),
        "v2_star_vs_ratio": v2_against_ratio(p, V2_RATIOS, np.radians(V2_STEER_DEG)),
        "grid": items[0].grid,
        "horizon_s": items[0].horizon,
        "speeds": per_speed,
        "gyro_standstill": _item_row(gyro_rec),
        "agreement": {
            "n": n_check,
            "agree": n_agree,
            "fraction": (n_agree / n_check) if n_check else None,
        },
    }


def item_line(cfg: RoaConfig, result: dict) -> str:
    """One line on a finished item: its sampled area, its certificate's
    figures (or why there is none) and its full-state estimate's scale."""
    line = _certificate_line(cfg, result)
    fs = result.get("full_state")
    if not fs:
        return line
    if fs.get("scale") is None:
        return f"{line}; full state: none ({fs.get('note', '?')})"
    return (
        f"{line}; full state: r* = {fs['scale']:.3g} x {fs['shape']['name']} "
        f"(roll {fs['roll_halfwidth_deg']:.3g} deg), {fs['samples']} states per level, "
        f"eps {fs['eps']:.2g} at confidence {fs['confidence']:g}"
    )


def _certificate_line(cfg: RoaConfig, result: dict) -> str:
    what = "EIC" if cfg.controller == "eic" else "gyro"
    line = (
        f"roa: {what} at {cfg.speed:g} m/s: sampled area {result['roa']['area_deg2_per_s']:.4g} deg x deg/s"
    )
    cert = result.get("certificate")
    if not cert:
        return line
    kind = cert.get("model_kind", "?")
    label = "" if cert.get("is_certificate") else " (NOT A CERTIFICATE: fitted model)"
    if cert.get("certified_roll_halfwidth_deg") is None:
        why = cert.get("note") or "no certified level"
        return f"{line}; SOS [{kind}]{label}: none ({why}), {cert.get('certificate_seconds', 0):.0f} s"
    frac = cert.get("certified_area_fraction")
    return (
        f"{line}; SOS [{kind}]{label}: roll half-width {cert['certified_roll_halfwidth_deg']:.3g} deg, "
        f"area fraction {'n/a' if frac is None else f'{frac:.2g}'}, validation failures "
        f"{cert.get('validation_failures')}/{cert.get('validation_samples')}, "
        f"certificate {cert.get('certificate_seconds', 0):.0f} s"
    )


def _item_row(rec: dict) -> dict:
    cert = rec.get("certificate") or {}
    a = rec.get("agreement")
    rigorous = cert.get("is_certificate", False)
    return {
        "area_deg2_per_s": rec["roa"]["area_deg2_per_s"],
        "fraction_of_grid": rec["roa"]["fraction"],
        "certified_rho": cert.get("rho") if rigorous else None,
        **({"fitted_rho_not_a_certificate": cert.get("rho")} if cert and not rigorous else {}),
        "certificate": {k: v for k, v in cert.items() if k != "rho"} or None,
        "agreement": None if a is None else {"n": a["n"], "agree": a["agree"], "fraction": a["fraction"]},
        **_full_state_row(rec.get("full_state")),
    }


def _full_state_row(fs: dict | None) -> dict:
    """The row's keys of the item's full-state estimate (none without one)."""
    if fs is None:
        return {}
    keys = ("scale", "samples", "eps", "beta", "roll_halfwidth_deg", "roll_rate_halfwidth_deg_s")
    return {**{f"full_state_{k}": fs.get(k) for k in keys}, "full_state": fs}

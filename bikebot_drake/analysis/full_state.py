"""A statistical estimate of a loop's region of attraction on the full state
(issue 14): beside the SOS certificate's set and the sampled 2-D slice, the
largest scale r of a shape S such that every one of N states drawn uniform
in r S recovers on the true 100 Hz loop, with the guarantee of the
scenario approach.

The states live in the coordinates the certificate's set has: for the EIC
at a speed the 8 errors from the straight line (along- and cross-track
error m, yaw rad, speed error m/s, acceleration m/s^2, steering rad, roll
rad, roll rate rad/s; :func:`~bikebot_drake.analysis.sos.eic_line_field`),
for the gyro at standstill (roll rad, roll rate rad/s, pivot rad). Each
state runs through :func:`~bikebot_drake.analysis.roa.simulate_batch` (the
batch the sampled regions use, the law of the diagram held for its period)
under the same recovery criterion. The shapes S (:class:`Shape`):

- :func:`box_shape`: the box of stated half-widths per coordinate (default:
  the scale of the certificate's Taylor model);
- :func:`certificate_shape`: the certificate's own set, the ellipsoid
  {z'Pz <= level} of the EIC (x = scale z) or the gyro's
  Omega = {V <= c} inside its box; r S is that set scaled about the upright.

The states are drawn uniform in r S intersected with the plant's stops
(:func:`admissible`: |steer| <= 40 deg for the EIC, |pivot| <= 90 deg for
the gyro; a scaled set can reach past them, and the bike cannot be there).

The search (:func:`full_state_scale`) tests r = r_max, then bisects on
[0, r_max] ``steps`` times. Each tested level draws N fresh states (its own
random stream), and passes when all N recover; r* is the largest level that
passed. What holds (Campi and Garatti's scenario bound with one decision
variable and no failure, i.e. the binomial tail at zero): for one level r
fixed before its N states are drawn, if a state uniform in r S (within the
stops, throughout) fails with
probability p > eps, all N recover with probability (1 - p)^N < (1 - eps)^N.
With at most m = steps + 1 levels, each at confidence 1 - beta / m, the
union bound gives: **with confidence at least 1 - beta, every level that
passed, so r* too, has P(a state uniform in r* S fails) <= eps**, with
eps = 1 - (beta / m)^(1/N) <= ln(m / beta) / N. (Reusing one set of N
states across the bisection would make r* depend on them; fresh states per
level avoid that at the price of ln(m) in eps.) It says nothing about
states outside r* S, nor about a state that is not drawn from that
distribution: it is an estimate, not a certificate.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable

import numpy as np

#: The coordinates of each controller's set, with their units.
COORDINATES = {
    "eic": (("along", "m"), ("cross", "m"), ("yaw", "rad"), ("speed", "m/s"), ("accel", "m/s^2"),
            ("steer", "rad"), ("roll", "rad"), ("roll_rate", "rad/s")),
    "gyro": (("roll", "rad"), ("roll_rate", "rad/s"), ("pivot", "rad")),
}  # fmt: skip
SHAPES = ("box", "certificate")
#: Default top of the search, r_max, per shape: the box of the Taylor model's
#: scale (5 deg of roll, 20 deg/s for the EIC) and the certificate's set
#: (measured r* = 63 to 111 of it at 1 to 3 m/s, docs/roa.md).
R_MAX = {"box": 4.0, "certificate": 1000.0}


@dataclasses.dataclass(frozen=True)
class Shape:
    """The unit shape S on a controller's coordinates.

    Args:
        name: "box" or "certificate".
        controller: "eic" or "gyro" (:data:`COORDINATES`).
        sample: (m, rng) -> (n, m) states uniform in S, in the coordinates'
            units (m, rad, m/s, ...).
        halfwidths: per coordinate, in its units: the extent of S (box,
            ellipsoid: exact; the gyro's Omega: its box's, an upper bound).
        description: one line for the JSON.
    """

    name: str
    controller: str
    sample: Callable
    halfwidths: tuple
    description: str

    def to_dict(self) -> dict:
        names = COORDINATES[self.controller]
        h = {f"{k} ({u})": float(x) for (k, u), x in zip(names, self.halfwidths, strict=True)}
        return {"name": self.name, "description": self.description, "halfwidths": h}


def _taylor_scale(cfg) -> np.ndarray:
    from bikebot_drake.analysis import sos

    field = sos.gyro_standstill_field if cfg.controller == "gyro" else sos.eic_line_field
    return np.asarray(field(cfg)[1], float)


def box_shape(cfg, halfwidths=None) -> Shape:
    """The box |x_i| <= h_i on the coordinates of ``cfg.controller``
    (:data:`COORDINATES`, SI units: m, rad, m/s, m/s^2, rad/s). ``halfwidths``:
    one per coordinate, finite and > 0; default the scale of the
    certificate's Taylor model (EIC: 0.3 m, 0.3 m, 10 deg, 0.3 v m/s,
    0.5 m/s^2, 10 deg, 5 deg, 20 deg/s; gyro: 1 deg, 2 deg/s, 5 deg)."""
    names = COORDINATES[cfg.controller]
    h = _taylor_scale(cfg) if halfwidths is None else np.asarray(halfwidths, float)
    if h.shape != (len(names),) or not (np.all(np.isfinite(h)) and np.all(h > 0)):
        raise ValueError(
            f"halfwidths {np.asarray(halfwidths).tolist()!r}: must be {len(names)} finite numbers > 0 "
            f"({', '.join(f'{k} {u}' for k, u in names)})"
        )

    def sample(m, rng):
        return h[:, None] * rng.uniform(-1.0, 1.0, (h.size, m))

    what = "Taylor model's scale" if halfwidths is None else "given half-widths"
    return Shape("box", cfg.controller, sample, tuple(h.tolist()), f"box, the {what}")


def certificate_shape(cfg, certificate: dict) -> Shape:
    """The certified set of ``certificate`` (a certified result of
    :func:`~bikebot_drake.analysis.sos.rigorous_eic_certificate`, keys P,
    level, scale; or of :func:`~bikebot_drake.analysis.sos_gyro.gyro_certificate`,
    keys V_coefficients, V_monomials, level, box) as the shape S."""
    from bikebot_drake.analysis import sos, sos_gyro

    if not certificate or not certificate.get("certified"):
        raise ValueError("certificate: not certified, so it has no set to scale (use the box shape)")
    if cfg.controller == "eic":
        P, s, scale = (np.asarray(certificate[k], float) for k in ("P", "level", "scale"))
        h = scale * np.sqrt(s * np.diag(np.linalg.inv(P)))

        def sample(m, rng):
            return scale[:, None] * sos._sample_ellipsoid(P, float(s), m, rng)

        return Shape("certificate", "eic", sample, tuple(h.tolist()),
                     f"the certificate's ellipsoid z'Pz <= {float(s):.4g}, x = scale z")  # fmt: skip
    box = certificate["box"]
    field = sos_gyro.gyro_box_field(cfg, roll_halfwidth=math.radians(box["roll_halfwidth_deg"]),
                                    pivot_error_max=box["pivot_error_max_rad"])  # fmt: skip
    coef = np.asarray(certificate["V_coefficients"], float)
    mons = [tuple(m) for m in certificate["V_monomials"]]
    level = float(certificate["level"])
    h = np.abs(field.to_state(np.eye(3))).sum(axis=1)  # the box's extent in (roll, roll rate, pivot)

    def sample(m, rng):
        return field.to_state(sos_gyro.sample_set(coef, mons, level, m, rng))

    return Shape("certificate", "gyro", sample, tuple(h.tolist()),
                 f"the certificate's Omega = {{V <= {level:.4g}}} inside its box")  # fmt: skip


def admissible(cfg, X: np.ndarray) -> np.ndarray:
    """(m,) bool: the states X (n, m) the plant can be in, its angle within
    the mechanical stop (EIC: |steer| <= steer_max; gyro: |pivot| <=
    phi_w_max). A state past its fall angle or below the EIC's minimum speed
    is admissible: the loop fails there, and that counts."""
    p = cfg.params
    names = [k for k, _ in COORDINATES[cfg.controller]]
    which, limit = ("steer", p.steer_max) if cfg.controller == "eic" else ("pivot", p.phi_w_max)
    return np.abs(np.asarray(X)[names.index(which)]) <= limit


def _sample_admissible(cfg, shape: Shape, r: float, m: int, rng) -> tuple[np.ndarray, int]:
    """m states uniform in r S intersected with :func:`admissible` (rejection),
    and the number rejected."""
    out, got, rejected = [], 0, 0
    for _ in range(10_000):
        X = r * shape.sample(m, rng)
        ok = admissible(cfg, X)
        out.append(X[:, ok])
        got, rejected = got + int(ok.sum()), rejected + int((~ok).sum())
        if got >= m:
            return np.concatenate(out, axis=1)[:, :m], rejected
    raise ValueError(
        f"r {r!r}: the shape's states are almost all past the stops (admissible {got} of {got + rejected})"
    )


def zero_failure_eps(samples: int, beta: float) -> float:
    """The eps of N = ``samples`` i.i.d. states with no failure at confidence
    1 - beta: the p with (1 - p)^N = beta, the binomial tail at zero
    (Clopper-Pearson's upper bound for 0 of N). At most ln(1/beta) / N."""
    _check_int("samples", samples, 1)
    _check_beta("beta", beta)
    return -math.expm1(math.log(beta) / samples)


def samples_needed(eps: float, beta: float) -> int:
    """The least N with (1 - eps)^N <= beta (no failure among N: failure
    probability <= eps at confidence 1 - beta); N >= ln(1/beta) / eps suffices."""
    if not (isinstance(eps, (int, float)) and 0 < eps < 1):
        raise ValueError(f"eps {eps!r}: must be a number in (0, 1) (a probability)")
    _check_beta("beta", beta)
    return max(1, math.ceil(math.log(beta) / math.log1p(-eps) - 1e-12))


def _check_int(name, v, lo, hi=None):
    if not (isinstance(v, int) and not isinstance(v, bool) and v >= lo and (hi is None or v <= hi)):
        rng = f">= {lo}" if hi is None else f"from {lo} to {hi}"
        raise ValueError(f"{name} {v!r}: must be an integer {rng}")


def _check_beta(name, beta):
    if not (isinstance(beta, (int, float)) and 0 < beta < 1):
        raise ValueError(f"{name} {beta!r}: must be a number in (0, 1) (1 - confidence)")


def full_state_scale(cfg, shape: Shape, *, samples: int = 1000, beta: float = 1e-3,
                     r_max: float | None = None, steps: int = 10, seed: int = 0,
                     recovers=None) -> dict:  # fmt: skip
    """The largest scale r* in [0, r_max] of ``shape`` at which all of
    ``samples`` fresh states uniform in r S recover (module docstring: the
    search and the statement that holds).

    Args:
        cfg: the loop (analysis.roa.RoaConfig: its controller, speed, horizon, period).
        shape: S (:func:`box_shape`, :func:`certificate_shape`), for ``cfg.controller``.
        samples: N (>= 1) states per tested level.
        beta: 1 - confidence, in (0, 1).
        r_max: top of the search (> 0, dimensionless: a multiple of S);
            default :data:`R_MAX` of the shape.
        steps: bisection steps (0 to 30) after r_max fails; r* is resolved to
            r_max / 2^steps.
        seed: of the states (level k draws from the stream (seed, k)).
        recovers: (n, m) states in the coordinates' units -> (m,) bool;
            default the true 100 Hz loop (simulate_batch from
            sos._plant_states of them) under the sampled regions' criterion.

    Returns:
        a dict: scale (r*), r_max, steps, samples (per level), beta,
        confidence, levels_max (m = steps + 1), eps (= 1 - (beta/m)^(1/N)),
        statement, levels (each r, failures), simulated (states run),
        roll_halfwidth_deg and roll_rate_halfwidth_deg_s (r* times S's
        extents), shape (its halfwidths at r = 1, with units), seconds (wall)
        and cpu_seconds.
    """
    _check_int("samples", samples, 1)
    _check_beta("beta", beta)
    _check_int("steps", steps, 0, 30)
    _check_int("seed", seed, 0)
    if not isinstance(shape, Shape) or shape.controller != cfg.controller:
        raise ValueError(
            f"shape {getattr(shape, 'name', shape)!r}: must be a Shape of the {cfg.controller} loop"
        )
    r_max = R_MAX[shape.name] if r_max is None else r_max
    if not (isinstance(r_max, (int, float)) and math.isfinite(r_max) and r_max > 0):
        raise ValueError(f"r_max {r_max!r}: must be a finite number > 0 (a multiple of the shape)")
    if recovers is None:
        from bikebot_drake.analysis import sos
        from bikebot_drake.analysis.roa import simulate_batch

        def recovers(X):
            return simulate_batch(cfg, sos._plant_states(cfg, X)).recovered

    wall, cpu = time.perf_counter(), time.process_time()
    m = steps + 1
    levels = []

    def passes(r):
        X, rejected = _sample_admissible(cfg, shape, r, samples, np.random.default_rng([seed, len(levels)]))
        k = int(np.count_nonzero(~np.asarray(recovers(X), bool)))
        levels.append({"r": float(r), "failures": k, "rejected_past_stops": rejected})
        return k == 0

    if passes(float(r_max)):
        best = float(r_max)
    else:
        lo, hi = 0.0, float(r_max)
        for _ in range(steps):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if passes(mid) else (lo, mid)
        best = lo
    eps = zero_failure_eps(samples, beta / m)
    names = [k for k, _ in COORDINATES[cfg.controller]]
    h = np.asarray(shape.halfwidths)
    return {
        "scale": best, "r_max": float(r_max), "steps": steps, "samples": samples, "beta": beta,
        "confidence": 1.0 - beta, "levels_max": m, "eps": eps, "seed": seed,
        "statement": (
            f"with confidence >= {1 - beta:g} (union bound over <= {m} levels, each {samples} fresh "
            f"states, none failing at the levels that passed), a state uniform in {best:.4g} x S "
            "(within the mechanical stop) fails "
            f"with probability <= {eps:.3g}" if best > 0 else "no level passed: no statement"
        ),
        "levels": levels, "simulated": samples * len(levels),
        "roll_halfwidth_deg": math.degrees(best * h[names.index("roll")]),
        "roll_rate_halfwidth_deg_s": math.degrees(best * h[names.index("roll_rate")]),
        "shape": shape.to_dict(), "seconds": time.perf_counter() - wall,
        "cpu_seconds": time.process_time() - cpu,
    }  # fmt: skip


@dataclasses.dataclass(frozen=True)
class FullStateSettings:
    """``bikebot roa --full-state N`` as data (it travels in the task's
    payload and is part of the item's store key).

    Args:
        samples: N states per tested level (``--full-state``, >= 1).
        confidence: 1 - beta (``--confidence``, in (0, 1)).
        shape: "box" (the Taylor model's scale) or "certificate" (the SOS
            certificate's set: needs ``--sos``) (``--full-state-shape``).
        r_max: top of the search, a multiple of S (``--full-state-max``, > 0;
            None: :data:`R_MAX`).
        steps: bisection steps (``--full-state-steps``, 0 to 30).
        seed: of the states (``--full-state-seed``, >= 0).
    """

    samples: int = 1000
    confidence: float = 0.999
    shape: str = "box"
    r_max: float | None = None
    steps: int = 10
    seed: int = 0

    def __post_init__(self):
        def bad(option, value, why):
            raise ValueError(f"--{option} {value!r}: {why}")

        if not (isinstance(self.samples, int) and self.samples >= 1):
            bad("full-state", self.samples, "must be an integer >= 1 (states per level)")
        c = self.confidence
        if not (isinstance(c, (int, float)) and 0 < c < 1):
            bad("confidence", c, "must be a number in (0, 1) (1 - beta)")
        if self.shape not in SHAPES:
            bad("full-state-shape", self.shape, f"must be one of {', '.join(SHAPES)}")
        r = self.r_max
        if r is not None and not (isinstance(r, (int, float)) and math.isfinite(r) and r > 0):
            bad("full-state-max", r, "must be a finite number > 0 (a multiple of the shape)")
        if not (isinstance(self.steps, int) and 0 <= self.steps <= 30):
            bad("full-state-steps", self.steps, "must be an integer from 0 to 30")
        if not (isinstance(self.seed, int) and self.seed >= 0):
            bad("full-state-seed", self.seed, "must be an integer >= 0")

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def check_certified(settings: FullStateSettings, certify) -> None:
    """Refuse the certificate's shape for a study without a certificate
    (``certify``: the study's SOS settings, or whether ``--sos`` was given)."""
    if settings.shape == "certificate" and not certify:
        raise ValueError("--full-state-shape 'certificate': needs --sos (the certificate's set)")


def study_estimate(cfg, settings: FullStateSettings, certificate: dict | None) -> dict:
    """The estimate of one study item under ``settings``: on the box, or on
    ``certificate``'s set (a note instead when it certified nothing)."""
    if settings.shape == "certificate":
        if not (certificate and certificate.get("certified")):
            return {"scale": None, "note": "no certified set to scale (the certificate failed)"}
        shape = certificate_shape(cfg, certificate)
    else:
        shape = box_shape(cfg)
    beta = float(f"{1.0 - settings.confidence:.12g}")  # 1 - 0.999 without its rounding's tail
    return full_state_scale(cfg, shape, samples=settings.samples, beta=beta,
                            r_max=settings.r_max, steps=settings.steps, seed=settings.seed)  # fmt: skip

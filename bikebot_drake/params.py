"""Physical parameters of the bikebot, its gyrobalancer and its actuators.

All quantities are SI: kg, m, s, rad. The defaults are the paper's Table 1
and Sec. 4.1 (Table 1's "l_r" is the steering trail ``l_t`` of Eq. (12);
see ../shared/paper/READING-NOTES.md). Degrees and rpm appear only in
docstrings and in the README's table, never in the numbers.

Example:
    >>> p = BikebotParams(omega_s=300.0)        # override by keyword
    >>> p = p.replace(u_w_max=4.0)              # or copy with changes
    >>> BikebotParams.from_json(p.to_json()) == p
    True
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

from bikebot_drake import config as config_io

_DEG = math.pi / 180.0
_RPM = 2.0 * math.pi / 60.0


def _f(default: float, unit: str, doc: str, rule: str):
    """A dataclass field that carries its unit, meaning and validity rule."""
    return field(default=default, metadata={"unit": unit, "doc": doc, "rule": rule})


@dataclass(frozen=True)
class BikebotParams(config_io.Record):
    """Parameters of the riderless bikebot with gyrobalancer (and the rider's
    trunk, used by the rider model).

    Field names follow the paper's symbols in snake case. Every field is SI.
    Validity rules (checked at construction, ValueError names the field):
    ``positive`` means finite and > 0; ``nonnegative`` means finite and >= 0
    (zero is a legitimate limit: ``m_h = 0`` is the riderless bike,
    ``I_z = 0`` or ``omega_s = 0`` a bike without gyroscope, ``l_t = 0`` a
    fork without trail); ``angle`` fields have their own open intervals.

    Note on Table 1's gyro limits: braking from u_w^max at gamma_w^max takes
    (u_w^max)^2 / (2 gamma_w^max) = 3 rad of pivot travel, nearly the whole
    range 2 phi_w^max = 3.14 rad, so the bound f_wc of Eq. (21) lets the
    pivot reach 6 rad/s only within about 8 deg of the far stop: the
    acceleration limit, not the rate limit, sets the usable pivot rate.
    """

    # --- Table 1: the bikebot ---------------------------------------------
    m_b: float = _f(51.0, "kg", "bikebot mass", "positive")
    J_b: float = _f(2.5, "kg m^2", "bikebot roll inertia about the x axis through G", "positive")
    h_b: float = _f(0.64, "m", "height of the mass center G above the ground", "positive")
    l_b: float = _f(0.27, "m", "distance of G ahead of the rear contact C2", "positive")
    l: float = _f(1.1, "m", "wheelbase", "positive")
    l_t: float = _f(0.06, "m", "steering trail (Table 1's l_r)", "nonnegative")
    eps: float = _f(20.0 * _DEG, "rad", "caster angle (20 deg)", "caster")
    g: float = _f(9.8, "m/s^2", "gravitational acceleration", "positive")
    # --- Table 1: the gyrobalancer ----------------------------------------
    I_z: float = _f(0.036, "kg m^2", "flywheel spin inertia", "nonnegative")
    omega_s: float = _f(1500.0 * _RPM, "rad/s", "flywheel spin rate (1500 rpm)", "nonnegative")
    # --- Table 1: the rider's trunk (used by the rider model only) --------
    m_h: float = _f(35.0, "kg", "rider trunk mass", "nonnegative")
    h_h: float = _f(0.30, "m", "trunk length from seat S to trunk mass H", "positive")
    h_s: float = _f(0.85, "m", "seat height", "positive")
    l_s: float = _f(0.32, "m", "seat distance ahead of C2", "positive")
    # --- Eq. (21) and Sec. 4.1: gyrobalancer limits -----------------------
    phi_w_max: float = _f(math.pi / 2, "rad", "pivot angle limit (90 deg)", "pivot_limit")
    u_w_max: float = _f(6.0, "rad/s", "pivot rate limit", "positive")
    gamma_w_max: float = _f(6.0, "rad/s^2", "pivot acceleration limit", "positive")
    eps_d: float = _f(2.0, "rad/s^2", "dead band on d_0 of Eq. (22) (0: the gyro always acts)", "nonnegative")
    # --- Actuators and operating envelope (the project's choices) ---------
    steer_max: float = _f(40.0 * _DEG, "rad", "steering angle limit (40 deg; mechanical stop)", "steer_limit")
    steer_rate_max: float = _f(6.0, "rad/s", "steering rate limit of the steering motor", "positive")
    v_max: float = _f(5.0, "m/s", "largest speed a reference may ask for", "positive")
    roll_fall: float = _f(
        30.0 * _DEG, "rad", "roll beyond which the bike counts as fallen (30 deg)", "roll_limit"
    )

    def __post_init__(self):
        for f in dataclasses.fields(self):
            _check(f.name, getattr(self, f.name), f.metadata["rule"])

    # -- copies and records -------------------------------------------------
    def replace(self, **changes) -> BikebotParams:
        """A copy with some fields changed (validated like the constructor).

        Raises:
            ValueError: a name is not a field, or a value is not physical.
        """
        return replace_checked(self, changes)

    def to_json(self) -> str:
        return json.dumps({"units": units(), "values": self.to_dict()}, indent=2, sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> BikebotParams:
        """Inverse of :meth:`to_json`; also accepts a bare {field: value}
        object, and YAML (a superset of JSON)."""
        data = config_io.parse_text(text, "BikebotParams")
        if not isinstance(data, dict):
            raise ValueError("BikebotParams JSON must be an object")
        if "units" in data and not isinstance(data.get("values"), dict):
            raise ValueError(
                "BikebotParams: a 'units' table but no 'values' mapping (the file of "
                "`bikebot params --json` has both; a bare {name: value} mapping also works)"
            )
        return cls.from_dict(data["values"] if isinstance(data.get("values"), dict) else data)

    def save(self, path) -> None:
        """JSON with units (``path`` ending in .json), else YAML."""
        if Path(path).suffix == ".json":
            Path(path).write_text(self.to_json() + "\n")
        else:
            config_io.save(self, path)

    @classmethod
    def load(cls, path) -> BikebotParams:
        return cls.from_json(Path(path).read_text())


def replace_checked(obj, changes: dict):
    """dataclasses.replace that names an unknown field in a ValueError."""
    names = {f.name for f in dataclasses.fields(obj)}
    unknown = sorted(set(changes) - names)
    if unknown:
        raise ValueError(f"{type(obj).__name__} has no field {unknown[0]!r}; fields are {sorted(names)}")
    return dataclasses.replace(obj, **changes)


def units() -> dict:
    """Map of field name to its SI unit."""
    return {f.name: f.metadata["unit"] for f in dataclasses.fields(BikebotParams)}


def describe() -> list[tuple[str, str, str, float]]:
    """(name, unit, meaning, default) rows, for tables in docs and notebooks."""
    return [
        (f.name, f.metadata["unit"], f.metadata["doc"], f.default) for f in dataclasses.fields(BikebotParams)
    ]


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def check_positive(obj, names, unit: str = "") -> None:
    """The check of every settings dataclass's strictly positive fields: a
    ValueError naming ``Class.field`` and the value for the first of
    ``names`` that is not a finite number > 0 (a bool is not a number)."""
    unit = f" {unit}" if unit else ""
    for name in names:
        v = getattr(obj, name)
        if not (_is_number(v) and math.isfinite(v) and v > 0):
            raise ValueError(f"{type(obj).__name__}.{name} must be a finite number > 0{unit}, got {v!r}")


_RULES = {
    "positive": (lambda v: v > 0, "must be > 0"),
    "nonnegative": (lambda v: v >= 0, "must be >= 0"),
    "caster": (lambda v: -math.pi / 2 < v < math.pi / 2, "must lie in (-pi/2, pi/2) rad"),
    "pivot_limit": (lambda v: 0 < v < math.pi, "must lie in (0, pi) rad"),
    "steer_limit": (lambda v: 0 < v < math.pi / 2, "must lie in (0, pi/2) rad"),
    "roll_limit": (lambda v: 0 < v < math.pi / 2, "must lie in (0, pi/2) rad"),
}


def _check(name: str, value, rule: str) -> None:
    if not _is_number(value):
        raise ValueError(f"BikebotParams.{name} must be a real number, got {value!r}")
    if not math.isfinite(value):
        raise ValueError(f"BikebotParams.{name} must be finite, got {value!r}")
    ok, text = _RULES[rule]
    if not ok(value):
        raise ValueError(f"BikebotParams.{name} {text}, got {value!r}")

"""What the command modules share: the one-line error, option groups
(built by functions, so each command gets its own copy) and the files every
run writes beside its results."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import yaml

from bikebot_drake import config
from bikebot_drake.params import BikebotParams


class CliError(Exception):
    """A user error, reported in one line."""


def add_params_options(parser, *, what: str = "a parameter (SI units)") -> None:
    """--set (repeatable dotted overrides) and --params FILE."""
    parser.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help=f"override {what}, repeatable: a dotted key (params.I_z=0.2, gains.a0=180, "
        "switch.v1=1.3) or its short name (I_z=0.2, a0=180, v1=1.3; also orbit_b, "
        "orbit_amplitude_deg, energy_rate, centering_rate, kappa_1, kappa_2, v2, transition)",
    )
    parser.add_argument(
        "--params", metavar="FILE", help="parameters, YAML or JSON (from `bikebot params --json`)"
    )


def load_params(path) -> BikebotParams:
    path = Path(path)
    if not path.is_file():
        raise CliError(f"--params: no such file {str(path)!r}")
    try:
        return BikebotParams.load(path)
    except ValueError as e:
        raise CliError(f"--params: {path}: {e}") from None


def params_from(args) -> BikebotParams:
    """BikebotParams of --params FILE (or Table 1) with --set on top (keys
    NAME or params.NAME)."""
    p = load_params(args.params) if getattr(args, "params", None) else BikebotParams()
    return config.apply_overrides(p, getattr(args, "set", None), prefix="params")


def add_engine_options(parser, *, workers_flag: str = "--workers", default: int = 2) -> None:
    """The sweep engine's options (bikebot_drake.sweeps): the local cluster's
    size, a running cluster's address, and --fresh."""
    parser.add_argument(
        workers_flag,
        dest="workers",
        type=int,
        default=default,
        help=f"worker processes of the local Dask cluster (default {default})",
    )
    parser.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="a running Dask scheduler (tcp://host:8786, tls://...; docs/distributed.md) instead of a "
        "local cluster, or 'in-process' (no Dask: one item after another in this process)",
    )
    parser.add_argument("--fresh", action="store_true", help="ignore the stored items and recompute all")


#: A command-line value that sets a field to None (e.g. ``--period none``).
NULL = object()


def build_config(cls, args, *, base=None, fields: dict | None = None):
    """A cls config: ``base`` (or --config FILE, or cls()), then the
    command-line ``fields`` given (None: not given), then --params FILE,
    then --set; all of it validated at once, so that the order of the
    options does not matter."""
    if base is None:
        base = config.load(cls, args.config) if getattr(args, "config", None) else cls()
    data = {k: None if v is NULL else v for k, v in (fields or {}).items() if v is not None}
    if getattr(args, "params", None):
        data["params"] = config.to_data(load_params(args.params))
    for key, value in config.overrides_data(cls, getattr(args, "set", None)).items():
        if isinstance(value, dict) and isinstance(data.get(key), dict):
            data[key] = {**data[key], **value}
        else:
            data[key] = value
    return config.from_data(cls, data, base=base)


def period_arg(text: str | None, option: str = "--period"):
    """A controller period in s from a number > 0, or NULL from 'none'
    (continuous); None when the option was not given."""
    if text is None:
        return None
    if text.strip().lower() == "none":
        return NULL
    try:
        float(text)
    except ValueError:
        raise CliError(f"{option}: {text!r} is neither a number of seconds nor 'none'") from None
    return positive(text, option, "a number")


def positive(text, option, what) -> float:
    try:
        value = float(text)
    except ValueError:
        raise CliError(f"{option}: {text!r} is not {what}") from None
    if not (math.isfinite(value) and value > 0):
        raise CliError(f"{option} must be > 0, got {text!r}")
    return value


def write_json(path, text: str) -> None:
    """Write ``--json FILE`` (its folder created)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)


def save_run_config(path, obj=None, **sections) -> Path:
    """Write the full config of a run: a config dataclass (``obj``), or a
    mapping of settings whose dataclass values are written field by field."""
    if obj is not None:
        return config.save(obj, path)
    data = {
        k: config.to_data(v) if dataclasses.is_dataclass(v) else (list(v) if isinstance(v, tuple) else v)
        for k, v in sections.items()
    }
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(json.loads(json.dumps(data)), sort_keys=False))
    return path

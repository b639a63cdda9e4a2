"""What the command modules share: the one-line error, option groups
(built by functions, so each command gets its own copy) and the files every
run writes beside its results."""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import sys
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


def input_file(path, option: str) -> Path:
    """``path`` as an existing, readable regular file, else a CliError
    naming ``option`` and the path."""
    path = Path(path)
    if path.is_dir():
        raise CliError(f"{option}: {str(path)!r} is a directory, not a file")
    if not path.is_file():
        raise CliError(f"{option}: no such file {str(path)!r}")
    if not os.access(path, os.R_OK):
        raise CliError(f"{option}: {str(path)!r} is not readable")
    return path


def not_utf8(e: UnicodeDecodeError) -> str:
    """The one-line reason of a file that is not text."""
    return f"not UTF-8 text (byte 0x{e.object[e.start]:02x} at offset {e.start}): is it the right file?"


def load_params(path) -> BikebotParams:
    path = input_file(path, "--params")
    try:
        return BikebotParams.load(path)
    except UnicodeDecodeError as e:
        raise CliError(f"--params: {path}: {not_utf8(e)}") from None
    except ValueError as e:
        raise CliError(f"--params: {path}: {e}") from None


def params_from(args) -> BikebotParams:
    """BikebotParams of --params FILE (or Table 1) with --set on top (keys
    NAME or params.NAME)."""
    p = load_params(args.params) if getattr(args, "params", None) else BikebotParams()
    return config.apply_overrides(p, getattr(args, "set", None), prefix="params")


def workers_type(flag: str):
    """An argparse type for a local cluster's size: an integer >= 1, capped
    (with a note on stderr) at the CPUs of this machine, above which the
    workers only compete for them."""

    def parse(text: str) -> int:
        try:
            n = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a whole number of worker processes") from None
        if n < 1:
            raise argparse.ArgumentTypeError(f"must be >= 1 worker process, got {text!r}")
        cpus = os.cpu_count() or 1
        if n > cpus:
            print(f"note: {flag} {n} capped at {cpus}, the CPUs of this machine", file=sys.stderr)
            n = cpus
        return n

    return parse


def positive_int_type(flag: str, minimum: int = 1):
    """An argparse type: an integer >= ``minimum`` (argparse names ``flag``
    and the value when it is not)."""

    def parse(text: str) -> int:
        try:
            n = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
        if n < minimum:
            raise argparse.ArgumentTypeError(f"must be >= {minimum}, got {text!r}")
        return n

    return parse


def check_writable(path, option: str = "--json") -> None:
    """Fail now, before a run that may take minutes, if ``path`` cannot be
    written: its folder is made and the file opened for appending (and
    removed again if it did not exist)."""
    if path is None:
        return
    path = Path(path)
    if path.is_dir():
        raise CliError(f"{option}: {str(path)!r} is a directory, not a file")
    existed = path.exists()
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path, "a"):
            pass
    except OSError as e:
        raise CliError(f"{option}: cannot write {str(path)!r}: {e.strerror}") from None
    if not existed:
        path.unlink()


def add_engine_options(parser, *, workers_flag: str = "--workers", default: int = 2) -> None:
    """The sweep engine's options (bikebot_drake.sweeps): the local cluster's
    size, a running cluster's address, and --fresh."""
    parser.add_argument(
        workers_flag,
        dest="workers",
        type=workers_type(workers_flag),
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
    if base is None and getattr(args, "config", None):
        path = Path(args.config)
        if path.is_dir():
            raise CliError(f"--config: {args.config!r} is a directory, not a file")
        try:
            base = config.load(cls, path)
        except UnicodeDecodeError as e:
            raise CliError(f"--config: {path}: {not_utf8(e)}") from None
    if base is None:
        base = cls()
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


def check_transient(cfg, given: bool = True, option: str = "--transient") -> None:
    """Reject a run whose metrics window (after ``transient``) is empty;
    ``given``: whether ``option`` was on the command line."""
    if cfg.transient >= cfg.duration:
        default = "" if given else f" (the default; set it with {option})"
        raise CliError(
            f"--transient {cfg.transient:g} s{default} must be shorter than --duration {cfg.duration:g} s: "
            "the metrics are taken after the transient"
        )


def path_in_json(path, json_path) -> str:
    """How a JSON written to ``json_path`` names a file it refers to (a
    figure): relative to the JSON's own folder, so that the JSON names no
    absolute path (a temporary or home folder) and stays right when the
    folder is copied or moved with it (docs/figures/)."""
    return Path(os.path.relpath(Path(path).resolve(), Path(json_path).resolve().parent)).as_posix()


def figures_relative(record, json_path):
    """A copy of ``record`` whose figure paths (string values of keys ending
    in "figure", at any depth) are :func:`path_in_json` for ``json_path``."""
    if isinstance(record, dict):
        return {
            k: path_in_json(v, json_path)
            if k.endswith("figure") and isinstance(v, str)
            else figures_relative(v, json_path)
            for k, v in record.items()
        }
    if isinstance(record, list):
        return [figures_relative(v, json_path) for v in record]
    return record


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

"""Configs as data: load, save and override the project's frozen dataclasses
(SimulationConfig, RiderConfig, OpenLoopConfig, RoaConfig, BikebotParams
and the gains and settings nested in them).

    cfg = load(SimulationConfig, "scenario.yaml")          # YAML or JSON
    cfg = apply_overrides(cfg, ["gains.a0=180", "v1=1.3"])  # dotted or alias
    save(cfg, "out/run/config.yaml")
    assert load(SimulationConfig, "out/run/config.yaml") == cfg

Drake's ``yaml_load_typed`` reads the document into the config's defaults,
so a file need only name what differs (as in Drake's
examples/hardware_sim). It sets attributes in place and takes field types
as objects, while the configs here are frozen and written with postponed
annotations; so each config class gets a mutable mirror (same names,
resolved types), Drake loads into the mirror, and the frozen config is
rebuilt from it through its constructor, whose ``__post_init__`` validates
every value and names the field in its ValueError.

Saving writes every field, ``null`` included: ``yaml_dump_typed`` leaves out
an optional field that is None, and a loader that keeps defaults would then
read ``period: None`` (continuous control) back as the default 0.01 s.

Unknown keys and values of the wrong type raise :class:`ConfigError` (a
ValueError) with one line that names the dotted key.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import types
import typing
from pathlib import Path

import yaml


class ConfigError(ValueError):
    """A config key or value that does not fit the schema (one line)."""


# ---------------------------------------------------------------------------
# Schemas: resolved field types and the mutable mirrors Drake loads into
# ---------------------------------------------------------------------------


def _optional_of(tp):
    """T when tp is ``T | None``, else None."""
    if typing.get_origin(tp) in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if len(args) == 1 and len(typing.get_args(tp)) == 2:
            return args[0]
    return None


def _is_tuple(tp) -> bool:
    return tp is tuple or typing.get_origin(tp) is tuple


@functools.cache
def field_types(cls) -> dict:
    """{field name: resolved type} of a config dataclass."""
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f"{cls!r} is not a dataclass")
    hints = typing.get_type_hints(cls)
    return {f.name: hints[f.name] for f in dataclasses.fields(cls)}


def _mirror_type(tp):
    inner = _optional_of(tp)
    if inner is not None:
        return _mirror_type(inner) | None
    if dataclasses.is_dataclass(tp):
        return _mirror(tp)
    if _is_tuple(tp):
        return list[float]
    return tp


_NEUTRAL = {float: 0.0, int: 0, str: "", bool: False}


def _mirror_default(f, tp):
    if f.default is not dataclasses.MISSING:
        value = f.default
    elif f.default_factory is not dataclasses.MISSING:
        value = f.default_factory()
    elif dataclasses.is_dataclass(tp):
        return dataclasses.field(default_factory=_mirror(tp))
    else:  # a required field (TrunkLaw's gains): any value of its type
        value = _NEUTRAL.get(tp)
    return dataclasses.field(default_factory=functools.partial(_thaw_value, value))


@functools.cache
def _mirror(cls):
    """A mutable dataclass with cls's fields, resolved types and defaults."""
    types_ = field_types(cls)
    fields = [
        (f.name, _mirror_type(types_[f.name]), _mirror_default(f, types_[f.name]))
        for f in dataclasses.fields(cls)
    ]
    return dataclasses.make_dataclass(f"{cls.__name__}Yaml", fields)


def _thaw_value(value):
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return _thaw(value)
    if isinstance(value, tuple):
        return list(value)
    return value


def _thaw(obj):
    """The frozen config as its mirror."""
    return _mirror(type(obj))(**{f.name: _thaw_value(getattr(obj, f.name)) for f in dataclasses.fields(obj)})


def _freeze(cls, mirror):
    """The frozen config from its mirror, validated by cls's constructor."""
    kwargs = {}
    for name, tp in field_types(cls).items():
        value = getattr(mirror, name)
        inner = _optional_of(tp) or tp
        if value is not None and dataclasses.is_dataclass(inner):
            value = _freeze(inner, value)
        elif value is not None and _is_tuple(inner):
            value = tuple(value)
        kwargs[name] = value
    return cls(**kwargs)


# ---------------------------------------------------------------------------
# Plain data (nested dicts) and checking it against a schema
# ---------------------------------------------------------------------------


class Record:
    """Mixin of the frozen config dataclasses: ``to_dict`` and ``from_dict``
    through this module, so the YAML/JSON schema is the dataclass itself.
    ``from_dict`` keeps the defaults for missing keys and raises ValueError
    naming an unknown key or a value of the wrong type."""

    def to_dict(self) -> dict:
        return to_data(self)

    @classmethod
    def from_dict(cls, data: dict):
        return from_data(cls, data)


def to_data(obj) -> dict:
    """The config as nested dicts of plain values (tuples as lists), every
    field included; ``json.dumps`` and YAML take it as is."""
    out = {}
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        if dataclasses.is_dataclass(v):
            v = to_data(v)
        elif isinstance(v, tuple):
            v = list(v)
        out[f.name] = v
    return out


def _type_name(tp) -> str:
    inner = _optional_of(tp)
    if inner is not None:
        return f"{_type_name(inner)} or null"
    if _is_tuple(tp):
        return "a list of numbers"
    if dataclasses.is_dataclass(tp):
        return f"a mapping of {tp.__name__} fields"
    return {float: "a number", int: "an integer", str: "a string", bool: "true or false"}.get(tp, str(tp))


def _number(v) -> bool:
    if isinstance(v, bool):
        return False
    if isinstance(v, (int, float)):
        return True
    if isinstance(v, str):  # Drake's loader parses "1e-3" (a YAML 1.1 string)
        try:
            float(v)
        except ValueError:
            return False
        return True
    return False


def _fits(v, tp) -> bool:
    inner = _optional_of(tp)
    if inner is not None:
        return v is None or _fits(v, inner)
    if tp is float:
        return _number(v)
    if tp is int:
        return not isinstance(v, bool) and (isinstance(v, int) or (isinstance(v, float) and v.is_integer()))
    if tp is str:
        return isinstance(v, str)
    if tp is bool:
        return isinstance(v, bool)
    if _is_tuple(tp):
        return isinstance(v, list) and all(_number(x) for x in v)
    return True


def check_data(cls, data, where: str = "") -> None:
    """Raise ConfigError naming the first key of ``data`` (nested dicts)
    that cls has no field for, or whose value has the wrong type."""
    if not isinstance(data, dict):
        what = where.rstrip(".") or cls.__name__
        raise ConfigError(f"{what}: expected a mapping of {cls.__name__} fields, got {data!r}")
    types_ = field_types(cls)
    for key, value in data.items():
        path = f"{where}{key}"
        if key not in types_:
            raise ConfigError(
                f"unknown key {path!r}: {cls.__name__} has no field {key!r}; fields are {list(types_)}"
            )
        tp = types_[key]
        inner = _optional_of(tp) or tp
        if dataclasses.is_dataclass(inner):
            if value is None and inner is not tp:
                continue
            check_data(inner, value, f"{path}.")
        elif not _fits(value, tp):
            raise ConfigError(f"{path}: expected {_type_name(tp)}, got {value!r}")


def from_data(cls, data: dict, *, base=None):
    """A cls config from nested dicts: ``base`` (default ``cls()``) with the
    fields ``data`` names replaced; the result is rebuilt through the
    constructors, so every level's ``__post_init__`` validates it.

    Raises:
        ConfigError: an unknown key or a value of the wrong type.
        ValueError: a value the config's validation rejects.
    """
    check_data(cls, data)
    base = cls() if base is None else base
    # Drake reads a document; dump the (checked) data back to one.
    text = yaml.safe_dump(_plain(data), sort_keys=False)
    # Drake imported here, not at module level: the ``bikebot`` command
    # imports this module before its Ctrl-C handler exists (bikebot_drake/__init__.py).
    from pydrake.common.yaml import yaml_load_typed

    try:
        mirror = yaml_load_typed(schema=_mirror(cls), data=text, defaults=_thaw(base))
    except (RuntimeError, ValueError) as e:  # check_data should have caught it
        raise ConfigError(f"{cls.__name__}: {e}") from None
    return _freeze(cls, mirror)


def _plain(v):
    """Numpy scalars and tuples as plain values, for yaml.safe_dump."""
    if isinstance(v, dict):
        return {k: _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    if hasattr(v, "item") and not isinstance(v, (str, bytes)):
        return v.item()
    return v


# ---------------------------------------------------------------------------
# Files
# ---------------------------------------------------------------------------


def dumps(obj, *, fmt: str = "yaml") -> str:
    """The full config as YAML (or JSON with ``fmt="json"``)."""
    data = to_data(obj)
    if fmt == "json":
        return json.dumps(data, indent=2) + "\n"
    return f"# {type(obj).__name__}\n" + yaml.safe_dump(data, sort_keys=False)


def parse_text(text: str, where: str):
    """YAML or JSON text (JSON is YAML) as plain data; a syntax error is one
    ConfigError naming ``where`` and the line."""
    from pydrake.common.yaml import yaml_load  # inside, as in from_data

    try:
        return yaml_load(data=text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        line = f" at line {mark.line + 1}" if mark is not None else ""
        raise ConfigError(f"{where}: not valid JSON or YAML{line}") from None


def loads(cls, text: str, *, base=None, where: str = "config"):
    """Parse YAML or JSON text into a cls config (see :func:`from_data`)."""
    data = parse_text(text, where)
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: expected a mapping of {cls.__name__} fields, got {type(data).__name__}")
    return from_data(cls, data, base=base)


def load(cls, path, *, base=None):
    """Read a cls config from a YAML or JSON file (missing keys keep
    ``base``'s values, default ``cls()``)."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"no such config file {str(path)!r}")
    return loads(cls, path.read_text(), base=base, where=str(path))


def save(obj, path) -> Path:
    """Write the full config to ``path``: JSON if it ends in .json, else YAML."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(dumps(obj, fmt="json" if path.suffix == ".json" else "yaml"))
    return path


# ---------------------------------------------------------------------------
# Dotted overrides and their short aliases
# ---------------------------------------------------------------------------

#: Short --set names of the orbital law and the supervisor: (dotted path,
#: conversion of the given value). Every BikebotParams field NAME is also
#: short for ``params.NAME`` and every EicGains field for ``gains.NAME``
#: (see :func:`aliases`).
EXTRA_ALIASES = {
    "orbit_b": ("orbit.b", None),
    "orbit_amplitude_deg": ("orbit.amplitude", math.radians),
    "energy_rate": ("orbit.energy_rate", None),
    "centering_rate": ("orbit.centering_rate", None),
    "kappa_1": ("orbit.kappa_1", None),
    "kappa_2": ("orbit.kappa_2", None),
    "v1": ("switch.v1", None),
    "v2": ("switch.v2", None),
    "transition": ("switch.transition", None),
}


def aliases(cls) -> dict:
    """{short name: (dotted path, conversion or None)} that apply to cls:
    the fields of its ``params`` and ``gains`` by their own names, and
    EXTRA_ALIASES whose target cls has."""
    types_ = field_types(cls)
    out = {}
    for group in ("params", "gains"):
        tp = types_.get(group)
        if tp is not None and dataclasses.is_dataclass(tp):
            out.update({name: (f"{group}.{name}", None) for name in field_types(tp)})
    for name, (path, conv) in EXTRA_ALIASES.items():
        if path.split(".", 1)[0] in types_:
            out[name] = (path, conv)
    return {k: v for k, v in out.items() if k not in types_}  # a top-level field wins


def _short_names(cls) -> str:
    types_ = field_types(cls)
    groups = [f"{g} ({types_[g].__name__})" for g in ("params", "gains") if g in types_]
    extra = [name for name, (path, _) in EXTRA_ALIASES.items() if path.split(".", 1)[0] in types_]
    text = f"{cls.__name__}'s fields are {list(types_)}"
    if groups:
        text += "; short names are the fields of " + " and ".join(groups)
    if extra:
        text += ", and " + ", ".join(extra)
    return text


def _leaf_type(cls, path: str, key: str):
    tp = cls
    for part in path.split("."):
        inner = _optional_of(tp) or tp
        if not dataclasses.is_dataclass(inner):
            raise ConfigError(f"--set {key}: {path!r} goes below a value, not a mapping")
        types_ = field_types(inner)
        if part not in types_:
            raise ConfigError(
                f"--set {key}: unknown key {path!r}: {inner.__name__} has no field {part!r}; "
                f"fields are {list(types_)}"
            )
        tp = types_[part]
    return tp


def _parse_value(text: str, tp, key: str):
    inner = _optional_of(tp)
    if inner is not None:
        if text.strip().lower() in ("none", "null", "~"):
            return None
        tp = inner
    if dataclasses.is_dataclass(tp):
        raise ConfigError(
            f"--set {key}: {key} is a mapping of {tp.__name__} fields; set one, e.g. {key}.NAME=VALUE"
        )
    if tp is float or tp is int:
        try:
            value = float(text)
        except ValueError:
            raise ConfigError(f"--set {key}: {text!r} is not a number") from None
        if tp is int:
            if not value.is_integer():
                raise ConfigError(f"--set {key}: {text!r} is not an integer")
            return int(value)
        return value
    if tp is bool:
        if text.strip().lower() not in ("true", "false"):
            raise ConfigError(f"--set {key}: {text!r} is not true or false")
        return text.strip().lower() == "true"
    if _is_tuple(tp):
        try:
            return [float(x) for x in text.split(",")]
        except ValueError:
            raise ConfigError(f"--set {key}: {text!r} is not a comma-separated list of numbers") from None
    return text


def split_sets(items) -> list[tuple[str, str]]:
    """``NAME=VALUE`` strings as (name, value text) pairs."""
    pairs = []
    for item in items or []:
        name, sep, value = item.partition("=")
        if not sep or not name.strip():
            raise ConfigError(f"--set expects NAME=VALUE, got {item!r}")
        pairs.append((name.strip(), value.strip()))
    return pairs


def overrides_data(cls, items, *, prefix: str | None = None) -> dict:
    """``--set`` items as the nested dict :func:`from_data` takes.

    Args:
        cls: the config class the keys are relative to.
        items: ``KEY=VALUE`` strings; KEY is a dotted path
            (``gains.a0``), a top-level field, or an alias (:func:`aliases`).
        prefix: a name the keys may start with that stands for cls itself,
            e.g. "params" when cls is BikebotParams (``params.I_z``).
    """
    table = aliases(cls)
    data: dict = {}
    for key, text in split_sets(items):
        path, conv = key, None
        if prefix and path.startswith(prefix + "."):
            path = path[len(prefix) + 1 :]
        elif "." not in path and path in table:
            path, conv = table[path]
        elif "." not in path and path not in field_types(cls):
            raise ConfigError(f"--set {key}: unknown key {key!r}: {_short_names(cls)}")
        tp = _leaf_type(cls, path, key)
        value = _parse_value(text, tp, key)
        if conv is not None and value is not None:
            value = conv(value)
        node = data
        *parents, leaf = path.split(".")
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    return data


def apply_overrides(obj, items, *, prefix: str | None = None):
    """obj with the ``--set`` items applied, validated like a constructor
    call; see :func:`overrides_data` and :func:`from_data`."""
    data = overrides_data(type(obj), items, prefix=prefix)
    return from_data(type(obj), data, base=obj) if data else obj

"""The one result store of every sweep (``bikebot roa``, ``study``,
``compare``, ``campaign``).

An item is stored as ``<folder>/<label>-<hash>.json``, where the hash is of
the item's full config (:func:`bikebot_drake.config.to_data` of it, every
field: parameters, gains, scenario, seed, horizon, duration...) and of
:data:`MODEL_VERSION`. A rerun reuses an item only when the file's stored
config equals the requested one, so a changed duration, gain or model
version recomputes the item instead of trusting a stale file. A file that
cannot be read, is not UTF-8, is not JSON or has the wrong shape is
recomputed, with a one-line note naming it. Writes are atomic
(:func:`bikebot_drake._io.write_atomic`): a reader sees no half-written item.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import sys
from collections.abc import Callable
from pathlib import Path

from bikebot_drake import __version__, config
from bikebot_drake._io import write_atomic

#: Part of every item's key: bump it when a change to the equations, laws or
#: integrator changes results, so that items computed before are recomputed.
#: model 2: the actuation delay is what it says (the line held one period more).
MODEL_VERSION = f"bikebot-drake {__version__} model 2"


def config_data(cfg) -> dict:
    """A config (a dataclass, or a dict of them and plain values) as plain
    JSON data, as it is stored and compared."""
    if dataclasses.is_dataclass(cfg):
        cfg = config.to_data(cfg)
    elif isinstance(cfg, dict):
        cfg = {k: config.to_data(v) if dataclasses.is_dataclass(v) else v for k, v in cfg.items()}
    return json.loads(json.dumps(cfg))


def config_hash(data: dict, model_version: str = MODEL_VERSION) -> str:
    """16 hex digits of the SHA-256 of the config data and the model version."""
    text = json.dumps({"model_version": model_version, "config": data}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


class ResultStore:
    """Items of one sweep in one folder, keyed by the hash of their config.

    Args:
        folder: where the item files go (created).
        fresh: ignore what is stored (every item is recomputed; the new
            results overwrite the old files).
        note: called with a one-line message for each file that is recomputed
            because it is unreadable or misshapen (default: print to stderr).
        model_version: the version string in every key.
    """

    def __init__(
        self,
        folder,
        *,
        fresh: bool = False,
        note: Callable[[str], None] | None = None,
        model_version: str = MODEL_VERSION,
    ):
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.fresh = fresh
        self.model_version = model_version
        self._note = note or (lambda line: print(line, file=sys.stderr))

    def key(self, label: str, cfg) -> str:
        """``<label>-<hash of the config>``: readable, and unique per config."""
        return f"{label}-{config_hash(config_data(cfg), self.model_version)}"

    def path(self, key: str) -> Path:
        return self.folder / f"{key}.json"

    def get(self, key: str, cfg, check: Callable[[dict], object] | None = None) -> dict | None:
        """The stored record of ``key`` when its config equals ``cfg`` and
        ``check(record)`` accepts it (raises nothing); None otherwise (and a
        note when a file is there but unusable)."""
        if self.fresh:
            return None
        path = self.path(key)
        try:
            rec = json.loads(path.read_bytes().decode("utf-8"))
        except FileNotFoundError:
            return None
        except OSError as e:
            return self._bad(path, f"unreadable ({e.strerror})")
        except UnicodeDecodeError:
            return self._bad(path, "not UTF-8")
        except json.JSONDecodeError:
            return self._bad(path, "not valid JSON")
        if not (isinstance(rec, dict) and isinstance(rec.get("config"), dict) and "result" in rec):
            return self._bad(path, "not an item record (needs config and result)")
        if rec.get("model_version") != self.model_version or rec["config"] != config_data(cfg):
            return None  # another config or model: a stale item, recomputed without fuss
        if check is not None:
            try:
                check(rec["result"])
            except (AttributeError, KeyError, TypeError, ValueError, IndexError) as e:
                return self._bad(path, f"misshapen result ({type(e).__name__}: {e})")
        return rec

    def put(self, key: str, cfg, result) -> dict:
        """Store ``result`` (JSON data) under ``key`` atomically; return the record."""
        rec = {"key": key, "model_version": self.model_version, "config": config_data(cfg), "result": result}
        write_atomic(self.path(key), json.dumps(rec, indent=1))
        return rec

    def _bad(self, path: Path, why: str):
        self._note(f"note: {path}: {why}; recomputing it")
        return None

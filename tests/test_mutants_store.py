"""The result store's contract (bikebot_drake.sweeps.store, its docstring)
checked where mutation testing found it unchecked (docs/testing.md, Scores):
the key is the SHA-256 of the documented text, written out here; configs as
dataclasses, dicts of them or plain data give the same stored data; a record
is reused only when its config and model version are equal; each unusable
file is recomputed with one note naming it and why; writes are atomic and
the default note goes to stderr. No simulation: a small dataclass stands in
for a sweep's config."""

import dataclasses
import hashlib
import json
import os

import pytest

from bikebot_drake.sweeps import store as st
from bikebot_drake.sweeps.store import MODEL_VERSION, ResultStore, config_data, config_hash


@dataclasses.dataclass(frozen=True)
class Inner:
    gain: float = 2.0
    names: tuple = ("a", "b")


@dataclasses.dataclass(frozen=True)
class Cfg:
    speed: float = 1.5
    seed: int = 3
    inner: Inner = Inner()


def _sha16(text: str) -> str:
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


def test_config_data_of_a_dataclass_is_its_fields_as_plain_json():
    assert config_data(Cfg()) == {"speed": 1.5, "seed": 3, "inner": {"gain": 2.0, "names": ["a", "b"]}}


def test_config_data_of_a_dict_converts_its_dataclass_values_and_keeps_the_rest():
    data = config_data({"run": Cfg(seed=7), "grid": (1, 2), "label": "x"})
    assert data == {"run": config_data(Cfg(seed=7)), "grid": [1, 2], "label": "x"}
    # plain data goes through JSON unchanged, tuples become lists
    assert config_data([1, (2, 3)]) == [1, [2, 3]]


def test_config_hash_is_16_hex_digits_of_the_sha256_of_the_sorted_json():
    data = {"b": 1, "a": [1.5, "x"]}
    text = json.dumps({"model_version": "m 1", "config": data}, sort_keys=True)
    assert config_hash(data, "m 1") == _sha16(text)
    # the default model version is the module's
    assert config_hash(data) == config_hash(data, MODEL_VERSION) != config_hash(data, "m 1")
    # key order does not matter (sorted keys), values do
    assert config_hash({"a": [1.5, "x"], "b": 1}, "m 1") == config_hash(data, "m 1")
    assert config_hash({"b": 2, "a": [1.5, "x"]}, "m 1") != config_hash(data, "m 1")


def test_model_version_names_the_package_version():
    from bikebot_drake import __version__

    assert MODEL_VERSION.startswith(f"bikebot-drake {__version__} model ")


def test_the_key_is_the_label_and_the_hash_of_the_config_and_model(tmp_path):
    store = ResultStore(tmp_path / "new" / "items", model_version="m 2", note=pytest.fail)
    assert store.folder.is_dir()  # created, with its parents
    cfg = Cfg()
    assert store.key("run", cfg) == f"run-{config_hash(config_data(cfg), 'm 2')}"
    assert store.path("run-x") == tmp_path / "new" / "items" / "run-x.json"
    # a folder that exists already is fine
    assert ResultStore(tmp_path / "new" / "items").folder == store.folder


def test_put_writes_the_record_atomically_and_get_reads_it_back(tmp_path):
    store = ResultStore(tmp_path, model_version="m 2", note=pytest.fail)
    cfg = Cfg()
    key = store.key("run", cfg)
    rec = store.put(key, cfg, {"x": [1, 2]})
    assert rec == {"key": key, "model_version": "m 2", "config": config_data(cfg), "result": {"x": [1, 2]}}
    assert json.loads(store.path(key).read_text()) == rec
    assert os.listdir(tmp_path) == [f"{key}.json"]  # no temporary file left
    assert store.get(key, cfg) == rec
    assert store.get(key, cfg, check=lambda result: result["x"][1]) == rec
    # a missing item is None, without a note
    assert store.get("other", cfg) is None


def test_a_record_is_reused_only_for_an_equal_config_and_model_version(tmp_path):
    notes = []
    store = ResultStore(tmp_path, model_version="m 2", note=notes.append)
    cfg = Cfg()
    key = store.key("run", cfg)
    store.put(key, cfg, 1)
    assert store.get(key, Cfg(seed=4)) is None
    assert store.get(key, Cfg(inner=Inner(gain=2.5))) is None
    assert ResultStore(tmp_path, model_version="m 3", note=notes.append).get(key, cfg) is None
    assert ResultStore(tmp_path, model_version="m 2", fresh=True, note=notes.append).get(key, cfg) is None
    assert store.get(key, cfg)["result"] == 1
    # a record without its model version is stale too
    rec = json.loads(store.path(key).read_text())
    del rec["model_version"]
    store.path(key).write_text(json.dumps(rec))
    assert store.get(key, cfg) is None
    assert notes == []  # stale is not unusable: no note


@pytest.mark.parametrize(
    ("content", "why"),
    [
        (b"[1, 2]", "not an item record (needs config and result)"),
        (b'{"config": [], "result": 1}', "not an item record (needs config and result)"),
        (b'{"config": {}}', "not an item record (needs config and result)"),
        (b'{"result": 1}', "not an item record (needs config and result)"),
        (b'{"config": {', "not valid JSON"),
        (b"\xff\xfe{}", "not UTF-8"),
    ],
)
def test_an_unusable_file_is_recomputed_with_one_note_naming_it(tmp_path, content, why):
    notes = []
    store = ResultStore(tmp_path, note=notes.append)
    store.path("k").write_bytes(content)
    assert store.get("k", Cfg()) is None
    assert notes == [f"note: {store.path('k')}: {why}; recomputing it"]


def test_a_null_result_is_still_a_record(tmp_path):
    store = ResultStore(tmp_path, model_version="m", note=pytest.fail)
    path = store.path("k")
    path.write_text(json.dumps({"model_version": "m", "config": config_data(Cfg()), "result": None}))
    assert store.get("k", Cfg())["result"] is None


def test_an_unreadable_file_is_recomputed_with_the_reason(tmp_path):
    notes = []
    store = ResultStore(tmp_path, note=notes.append)
    store.path("k").mkdir()  # a folder where the file should be: IsADirectoryError
    assert store.get("k", Cfg()) is None
    assert notes == [f"note: {store.path('k')}: unreadable (Is a directory); recomputing it"]


@pytest.mark.parametrize("error", [AttributeError, KeyError, TypeError, ValueError, IndexError])
def test_a_result_the_check_refuses_is_recomputed_with_its_error(tmp_path, error):
    notes = []
    store = ResultStore(tmp_path, note=notes.append)
    cfg = Cfg()
    store.put("k", cfg, {"x": 1})

    def check(result):
        assert result == {"x": 1}  # the check gets the stored result
        raise error("bad field x")

    assert store.get("k", cfg, check=check) is None
    msg = str(error("bad field x"))
    assert notes == [f"note: {store.path('k')}: misshapen result ({error.__name__}: {msg}); recomputing it"]


def test_other_errors_of_the_check_are_not_swallowed(tmp_path):
    store = ResultStore(tmp_path, note=pytest.fail)
    store.put("k", Cfg(), 1)

    def check(result):
        raise RuntimeError("a bug, not a misshapen file")

    with pytest.raises(RuntimeError, match="a bug"):
        store.get("k", Cfg(), check=check)


def test_the_default_note_is_one_line_on_stderr(tmp_path, capsys):
    store = ResultStore(tmp_path)
    store.path("k").write_bytes(b"{")
    assert store.get("k", Cfg()) is None
    out, err = capsys.readouterr()
    assert out == "" and err == f"note: {store.path('k')}: not valid JSON; recomputing it\n"


def test_put_overwrites_through_write_atomic(tmp_path, monkeypatch):
    calls = []
    monkeypatch.setattr(st, "write_atomic", lambda path, text: calls.append((path, json.loads(text))))
    store = ResultStore(tmp_path, model_version="m")
    rec = store.put("k", Cfg(), [1])
    assert calls == [(store.path("k"), rec)]

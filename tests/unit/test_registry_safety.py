"""Issue 12: the model registry never writes into nor deletes anyone else's files (local folder and S3)."""

from __future__ import annotations

import pytest

from shared.errors import NotFound, StoreError
from training.registry import LOG, MODEL, RECORD, ModelRecord, ModelRegistry


def _put(reg: ModelRegistry, key: str, data: bytes) -> None:
    path = f"{reg._base.rstrip('/')}/{key}"
    if reg.local:
        reg.fs.makedirs(path.rsplit("/", 1)[0], exist_ok=True)
    reg.fs.pipe_file(path, data)
    reg.fs.invalidate_cache()


def _has(reg: ModelRegistry, key: str) -> bool:
    reg.fs.invalidate_cache()
    return reg.fs.exists(f"{reg._base.rstrip('/')}/{key}")


def test_a_folder_with_a_users_file_is_never_written_into(store_url_factory):
    reg = ModelRegistry(store_url_factory("models"))
    _put(reg, "docs/cv.txt", b"mine")
    with pytest.raises(StoreError, match=r"holds files that are not a depthgrasp model \(cv.txt\)"):
        reg.save_record(ModelRecord(id="docs", arch="lite"))
    with pytest.raises(StoreError):
        reg.write_bytes("docs", LOG, b"epoch\n")
    assert not _has(reg, f"docs/{RECORD}") and not _has(reg, f"docs/{LOG}") and _has(reg, "docs/cv.txt")
    _put(reg, f"mine/{LOG}", b"my own data")  # a user's file that happens to have the registry's name
    with pytest.raises(StoreError, match=r"\(log.csv\)"):
        reg.save_record(ModelRecord(id="mine", arch="lite"))
    assert reg.fs.cat_file(f"{reg._base.rstrip('/')}/mine/{LOG}") == b"my own data"
    reg.save_record(ModelRecord(id="fresh", arch="lite"))  # a new folder is fine
    reg.write_bytes("fresh", LOG, b"epoch\n")
    assert reg.get("fresh").arch == "lite"


def test_remove_deletes_only_the_registrys_files(store_url_factory):
    reg = ModelRegistry(store_url_factory("models"))
    reg.save_record(ModelRecord(id="m1", arch="lite"))
    reg.write_bytes("m1", MODEL, b"weights")
    reg.write_bytes("m1", LOG, b"epoch\n")
    _put(reg, "m1/notes.txt", b"a user's note")
    out = reg.remove("m1")
    assert out["removed"] == 3 and out["kept"] == ["notes.txt"]
    assert _has(reg, "m1/notes.txt") and not _has(reg, f"m1/{MODEL}")
    with pytest.raises(NotFound):
        reg.remove("m1")
    reg.save_record(ModelRecord(id="m2", arch="lite"))
    assert reg.remove("m2")["kept"] == []
    if reg.local:
        assert not _has(reg, "m2")


def test_remove_refuses_a_folder_without_a_readable_record(store_url_factory):
    reg = ModelRegistry(store_url_factory("models"))
    _put(reg, f"broken/{RECORD}", b"{not json")
    _put(reg, f"broken/{MODEL}", b"weights")
    with pytest.raises(StoreError, match="corrupt"):
        reg.remove("broken")
    assert _has(reg, f"broken/{MODEL}")
    _put(reg, "thesis/thesis.txt", b"x")
    with pytest.raises(NotFound):
        reg.remove("thesis")
    assert _has(reg, "thesis/thesis.txt")

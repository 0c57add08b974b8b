"""Issue 12, data safety: a store is created or replaced only where it provably is one of ours, removing one
deletes only the keys the schema names, and damaged shards are found and invalidated (local and S3)."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from shared.errors import NotFound, StoreError
from shared.store import remove_store, schema, writer
from shared.store.location import StoreLocation
from shared.store.safety import inspect_target
from shared.store.verify import damaged_shards, invalidate_damaged_shards, verify_store
from tests.unit.test_store import H, W, _attrs, _make, _shard_arrays


def _fs_put(url: str, key: str, data: bytes) -> None:
    loc = StoreLocation.parse(url)
    fs = loc.filesystem()
    path = loc.join(key)
    if loc.kind == "local":
        os.makedirs(os.path.dirname(path), exist_ok=True)
    fs.pipe_file(path, data)
    if loc.kind != "local":
        fs.invalidate_cache(loc.root)


def _fs_exists(url: str, key: str) -> bool:
    loc = StoreLocation.parse(url)
    fs = loc.filesystem()
    if loc.kind != "local":
        fs.invalidate_cache(loc.root)
    return fs.exists(loc.join(key))


def _full_store(url: str):
    loc = _make(url, n=16)
    rng = np.random.default_rng(0)
    writer.write_shard(loc, 0, _shard_arrays(rng, 8))
    writer.write_shard(loc, 1, _shard_arrays(rng, 8))
    writer.finalize(loc)
    return loc


def test_a_users_folder_is_refused_with_or_without_overwrite(store_url_factory):
    url = store_url_factory("thesis")
    _fs_put(url, "thesis.txt", b"three years of work")
    for overwrite in (False, True):
        with pytest.raises(StoreError, match="not a depthgrasp sample store.*thesis.txt"):
            writer.create_store_arrays(StoreLocation.parse(url), _attrs(16, 8), H, W, overwrite=overwrite)
    assert _fs_exists(url, "thesis.txt")
    assert not _fs_exists(url, "zarr.json")  # nothing mixed in either
    with pytest.raises(StoreError, match="nothing was deleted"):
        remove_store(url)
    assert _fs_exists(url, "thesis.txt")


def test_a_foreign_zarr_group_is_refused(store_url_factory):
    url = store_url_factory("foreign")
    _fs_put(url, "zarr.json", json.dumps({"zarr_format": 3, "node_type": "group", "attributes": {}}).encode())
    _fs_put(url, "notes.txt", b"mine")
    assert inspect_target(StoreLocation.parse(url)).kind == "foreign"
    for overwrite in (False, True):
        with pytest.raises(StoreError, match="without the depthgrasp store attributes"):
            writer.create_store_arrays(StoreLocation.parse(url), _attrs(16, 8), H, W, overwrite=overwrite)
    with pytest.raises(StoreError):
        remove_store(url)
    assert _fs_exists(url, "notes.txt") and _fs_exists(url, "zarr.json")


def test_overwrite_and_remove_delete_only_the_schema_keys(store_url_factory):
    url = store_url_factory("ours")
    _full_store(url)
    _fs_put(url, "notes.txt", b"a user's file inside the store")
    _fs_put(url, "depth/README", b"and one inside an array folder")
    assert inspect_target(StoreLocation.parse(url)).kind == "store"
    with pytest.raises(StoreError, match="already holds a sample store"):
        _make(url, n=16)
    writer.create_store_arrays(StoreLocation.parse(url), _attrs(24, 8), H, W, overwrite=True)  # a new store
    assert _fs_exists(url, "notes.txt") and _fs_exists(url, "depth/README")
    assert not _fs_exists(url, schema.marker_key(0))
    report = verify_store(url)
    assert report.num_samples == 24 and report.complete_shards == 0
    out = remove_store(url)
    assert out["removed"] > 0 and "notes.txt" in out["kept"]
    assert _fs_exists(url, "notes.txt") and _fs_exists(url, "depth/README")
    assert not _fs_exists(url, "zarr.json") and not _fs_exists(url, "grasp/zarr.json")
    with pytest.raises(NotFound):
        remove_store(store_url_factory("never-made"))


def test_remove_store_leaves_nothing_behind_and_never_follows_links(tmp_path):
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "precious.txt").write_text("keep")
    url = str(tmp_path / "s.zarr")
    _full_store(url)
    os.symlink(outside, tmp_path / "s.zarr" / "planning" / "offsets" / "c" / "link")
    os.symlink(outside, tmp_path / "s.zarr" / "shards" / "000099.json")
    out = remove_store(url)
    assert out["kept"] == [] and not (tmp_path / "s.zarr").exists()
    assert (outside / "precious.txt").read_text() == "keep"


def test_interrupted_creation_and_legacy_stores_are_provable(tmp_path):
    interrupted = tmp_path / "interrupted"
    interrupted.mkdir()
    (interrupted / "zarr.json").write_text(json.dumps(
        {"zarr_format": 3, "node_type": "group",
         "attributes": {schema.FORMAT_ATTR: schema.FORMAT_NAME, "schema_version": schema.SCHEMA_VERSION}}))
    assert inspect_target(StoreLocation.parse(str(interrupted))).kind == "store"
    legacy = {"schema_version": 1, "created": True, "generator": {}, "num_samples": 8, "shard_size": 8}
    assert schema.is_sample_store(legacy)
    assert not schema.is_sample_store({**legacy, "created": False})
    assert not schema.is_sample_store({**legacy, "schema_version": 2})
    assert not schema.is_sample_store(None)


def test_damaged_shards_are_found_and_invalidated(store_url_factory):
    url = store_url_factory("damaged")
    loc = _full_store(url)
    assert damaged_shards(url) == {}
    fs = loc.filesystem()
    chunk = loc.join("depth/c/1/0/0")
    data = bytearray(fs.cat_file(chunk))
    data[len(data) // 2] ^= 0xFF
    fs.pipe_file(chunk, bytes(data))
    fs.rm_file(loc.join("penalty/c/0"))  # a deleted chunk file reads back as zeros
    found = damaged_shards(url)
    assert sorted(found) == [0, 1], found
    assert "digest" in found[0]
    assert sorted(invalidate_damaged_shards(url)) == [0, 1]
    assert writer.completed_shards(loc, 2) == []
    assert invalidate_damaged_shards(url) == {}


def test_markers_are_written_atomically_and_their_temporary_names_belong_to_the_store(tmp_path):
    from shared.fileio import temporary_sibling

    loc = StoreLocation.parse(str(tmp_path / "m.zarr"))
    writer.write_marker(loc, 3, {"count": 4, "digest": "00ff00ff"})
    assert os.listdir(loc.join(schema.MARKER_PREFIX)) == ["000003.json"]  # no temporary file left
    assert writer.read_marker(loc, 3) == {"count": 4, "digest": "00ff00ff"}
    tmp = temporary_sibling(loc.join(schema.marker_key(3))).name
    assert schema.is_marker_name(tmp) and schema.is_marker_name("000003.json.tmp123")
    assert not schema.is_marker_name(".notes.txt") and not schema.is_marker_name("000003.json.bak")
    # a store's verify and the digest it checks agree with the in-place CRC of the writer
    data = {"a": np.arange(12, dtype=np.float32).reshape(3, 4), "b": np.zeros(0, dtype=np.int32)}
    import zlib

    want = zlib.crc32(data["a"].tobytes())
    assert writer.shard_digest(data) == f"{want:08x}"

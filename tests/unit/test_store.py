"""Sample store: schema codec, pre-sized writer, markers, reader, verify; local directory and SeaweedFS S3."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from shared.errors import InvalidInput, NotFound, StoreError
from shared.geometry.pose import make_pose, pose_to_pos_rpy, random_rotation
from shared.store import schema, writer
from shared.store.location import S3Settings, StoreLocation
from shared.store.reader import SampleStore
from shared.store.verify import verify_store

H = W = 24


@given(arrays(np.float32, (4, 5), elements=st.floats(0.0, 6.5, width=32)))
@settings(max_examples=60, deadline=None)
def test_depth_codec_round_trip_within_half_a_count(depth):
    counts = schema.encode_depth(depth)
    assert counts.dtype == np.uint16
    back = schema.decode_depth(counts)
    assert back.dtype == np.float32
    valid = depth >= schema.DEPTH_UNIT / 2 + 1e-9
    assert np.all(np.abs(back[valid] - depth[valid]) <= schema.DEPTH_UNIT / 2 + 1e-6)
    assert np.all(back[depth < schema.DEPTH_UNIT / 2 - 1e-9] == 0)


def test_depth_codec_invalid_values_become_zero():
    d = np.array([0.0, np.nan, np.inf, -1.0, 7.0, 0.42], dtype=np.float32)
    assert schema.encode_depth(d).tolist() == [0, 0, 0, 0, 0, 4200]


def test_store_url_parsing():
    assert StoreLocation.parse("s3://bucket/a/b/").root == "bucket/a/b"
    assert StoreLocation.parse("s3://bucket/a").bucket == "bucket"
    assert StoreLocation.parse("relative/dir").kind == "local"
    for bad in ("", "s3://", "gs://bucket/x"):
        with pytest.raises(InvalidInput):
            StoreLocation.parse(bad)


def test_s3_settings_from_environment(monkeypatch):
    monkeypatch.setenv("DEPTHGRASP_S3_ENDPOINT", "http://127.0.0.1:9")
    monkeypatch.setenv("DEPTHGRASP_S3_KEY", "k")
    monkeypatch.setenv("DEPTHGRASP_S3_REGION", "eu-west-1")
    opts = S3Settings().storage_options()
    assert opts["key"] == "k"
    assert opts["client_kwargs"] == {"endpoint_url": "http://127.0.0.1:9", "region_name": "eu-west-1"}


def _shard_arrays(rng, count):
    depth = np.zeros((count, H, W), dtype=np.uint16)
    depth[:, 5:15, 6:18] = rng.integers(3500, 4800, (count, 10, 12))
    gp = make_pose(random_rotation(rng, count), rng.uniform(-0.1, 0.5, (count, 3)))
    return {
        schema.DEPTH: depth,
        schema.GRASP: pose_to_pos_rpy(gp).astype(np.float32),
        schema.GRASP_POSE: gp.astype(np.float32),
        schema.OBJECT_INDEX: rng.integers(0, 2, count).astype(np.int32),
        schema.OBJECT_POSE: make_pose(random_rotation(rng, count),
                                      rng.uniform(0, 1, (count, 3))).astype(np.float32),
        schema.PENALTY: rng.uniform(0, 5, count).astype(np.float32),
    }


def _attrs(n, size):
    return {"num_samples": n, "shard_size": size, "camera": {"width": W, "height": H, "fx": 30.0, "fy": 30.0,
            "cx": 11.5, "cy": 11.5}, "hand": "panda", "phi": np.eye(4).tolist(), "theta": 0.04, "omega": 0.2,
            "objects": [{"index": 0, "id": "a", "name": "a", "source": "user"},
                        {"index": 1, "id": "b", "name": "b", "source": "user"}],
            "generator": {}, "seed": 0}


def _make(url, n=20, size=8):
    loc = StoreLocation.parse(url)
    planning = {"grasp_pose": np.tile(np.eye(4), (3, 1, 1)), "offsets": np.array([0, 1, 3])}
    writer.create_store_arrays(loc, _attrs(n, size), H, W, planning=planning)
    return loc


def test_write_read_verify_round_trip(store_url_factory):
    url = store_url_factory("roundtrip")
    loc = _make(url)
    rng = np.random.default_rng(0)
    written = {}
    for i, count in enumerate((8, 8, 4)):  # the last shard is short
        written[i] = _shard_arrays(rng, count)
        writer.write_shard(loc, i, written[i])
    assert writer.finalize(loc)["finalized"]
    store = SampleStore(url)
    assert (store.num_samples, store.shard_size, store.num_shards) == (20, 8, 3)
    assert store.completed_shards() == [0, 1, 2]
    for i in range(3):
        got = store.read_shard(i)
        assert got[schema.DEPTH].dtype == np.float32
        np.testing.assert_array_equal(got[schema.DEPTH], schema.decode_depth(written[i][schema.DEPTH]))
        for name in schema.REQUIRED_ARRAYS[1:]:
            np.testing.assert_array_equal(got[name], written[i][name])
    picked = store.read([17, 2, 9, 2])
    np.testing.assert_array_equal(picked[schema.PENALTY], np.concatenate(
        [written[2][schema.PENALTY][1:2], written[0][schema.PENALTY][2:3], written[1][schema.PENALTY][1:2],
         written[0][schema.PENALTY][2:3]]))
    np.testing.assert_array_equal(store.planned_grasps(1), np.tile(np.eye(4), (2, 1, 1)))
    report = verify_store(url, expect_samples=20)
    assert report.ok, report.problems
    assert not verify_store(url, expect_samples=21).ok


def test_verify_reports_incomplete_and_half_written_shards(store_url_factory):
    url = store_url_factory("incomplete")
    loc = _make(url)
    rng = np.random.default_rng(1)
    writer.write_shard(loc, 0, _shard_arrays(rng, 8))
    # a killed task: arrays of shard 1 written, no marker
    half = _shard_arrays(rng, 8)
    import zarr

    g = zarr.open_group(loc.zarr_store(), mode="r+")
    g[schema.DEPTH][8:16] = half[schema.DEPTH]
    report = verify_store(url)
    assert not report.ok
    assert any("shard 1" in p and "incomplete" in p for p in report.problems)
    assert any("shard 2" in p for p in report.problems)
    assert report.verified_samples == 8
    assert not writer.finalize(loc)["finalized"]
    # the retry rewrites the whole shard
    writer.write_shard(loc, 1, half)
    writer.write_shard(loc, 2, _shard_arrays(rng, 4))
    assert verify_store(url, expect_samples=20).ok


def test_verify_detects_corruption_and_bad_labels(store_url_factory):
    url = store_url_factory("corrupt")
    loc = _make(url, n=16)
    rng = np.random.default_rng(2)
    a0, a1 = _shard_arrays(rng, 8), _shard_arrays(rng, 8)
    a1[schema.GRASP_POSE][3, :3, :3] *= 2.0  # not a rotation: the label does not decode
    writer.write_shard(loc, 0, a0)
    writer.write_shard(loc, 1, a1)
    import zarr

    g = zarr.open_group(loc.zarr_store(), mode="r+")
    g[schema.PENALTY][2] = 99.0  # changed after the marker was written
    problems = verify_store(url).problems
    assert any("shard 0" in p and "digest" in p for p in problems)
    assert any("sample 11" in p and "grasp_pose" in p for p in problems)


def test_write_shard_rejects_bad_input(tmp_path):
    loc = _make(str(tmp_path / "bad.zarr"))
    rng = np.random.default_rng(3)
    with pytest.raises(StoreError, match="out of range"):
        writer.write_shard(loc, 3, _shard_arrays(rng, 8))
    with pytest.raises(StoreError, match="shape"):
        writer.write_shard(loc, 0, _shard_arrays(rng, 7))
    arrays = _shard_arrays(rng, 8)
    del arrays[schema.PENALTY]
    with pytest.raises(StoreError, match="missing"):
        writer.write_shard(loc, 0, arrays)
    with pytest.raises(StoreError):  # created twice
        _make(str(tmp_path / "bad.zarr"))


def test_reader_errors(tmp_path):
    with pytest.raises(NotFound):
        SampleStore(tmp_path / "nothing")
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "zarr.json").write_text("{not json")
    with pytest.raises(StoreError):
        SampleStore(tmp_path / "junk")
    loc = _make(str(tmp_path / "s.zarr"))
    store = SampleStore(loc.url)
    with pytest.raises(NotFound):
        store.read_shard(3)
    with pytest.raises(NotFound):
        store.read([20])
    assert not verify_store(str(tmp_path / "nothing")).ok


def test_location_errors(tmp_path):
    f = tmp_path / "file.txt"
    f.write_text("x")
    with pytest.raises(InvalidInput, match="is a file"):
        StoreLocation.parse(str(f))

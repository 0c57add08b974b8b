"""The typed store attributes (``shared.store.schema.StoreAttrs``): one model reads and writes the root
attributes of every sample store; old stores still read, foreign or damaged ones raise StoreError."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from shared.errors import StoreError
from shared.store import schema, writer
from shared.store.location import StoreLocation
from shared.store.reader import SampleStore
from shared.store.schema import ObjectRecord, StoreAttrs, StoreHeader
from tests.unit.test_store import H, W, _attrs, _make

#: the root attributes of a store as ``depthgrasp generate`` writes them (every key the format names)
GENERATED = {
    "format": schema.FORMAT_NAME, "schema_version": 1, "num_samples": 20, "shard_size": 8, "num_shards": 3,
    "camera": {"width": W, "height": H, "fx": 30.0, "fy": 30.0, "cx": 11.5, "cy": 11.5},
    "depth_unit": schema.DEPTH_UNIT, "hand": "panda", "phi": np.eye(4).tolist(), "theta": 0.04, "omega": 0.2,
    "objects": [{"index": 0, "id": "a", "name": "a", "source": "user", "split": "gen", "path": "a.stl",
                 "scale": 1.0, "num_grasps": 3},
                {"index": 1, "id": "b", "name": "b", "source": "user", "split": "gen", "path": "b.stl",
                 "scale": 0.001, "num_grasps": None}],
    "generator": {"objects": "a,b", "samples_per_object": 10, "shard_size": 8}, "seed": 7, "k_best": 1,
    "plan_cache": "/cache/grasps", "planning_complete": False, "created": True,
    "shard_status": ["complete", "pending", "pending"], "finalized": False, "run_id": "ds-1",
    "run": {"id": "ds-1", "status": "done", "samples": 20},
}

#: a store made before the ``format`` attribute, planning and runs existed (its proof: created + spec)
OLD = {"schema_version": 1, "num_samples": 4, "shard_size": 4, "created": True,
       "generator": {"objects": "a", "samples_per_object": 4}, "seed": 0, "hand": "panda",
       "objects": [{"index": 0, "id": "a", "name": "a", "source": "user"}], "num_shards": 1,
       "shard_status": ["complete"], "finalized": True}


def test_every_format_key_is_a_typed_field():
    fields = set(StoreAttrs.model_fields)
    assert set(schema.ATTR_KEYS) <= fields
    assert set(GENERATED) <= fields


def test_round_trip_keeps_every_key_and_value():
    attrs = StoreAttrs.from_attrs(GENERATED)
    assert attrs.to_attrs() == GENERATED
    assert StoreAttrs.from_attrs(attrs.to_attrs()) == attrs
    assert json.loads(json.dumps(attrs.to_attrs())) == GENERATED
    assert (attrs.num_samples, attrs.shard_size, attrs.shards, attrs.k_best) == (20, 8, 3, 1)
    assert attrs.objects[1] == ObjectRecord(index=1, id="b", name="b", source="user", split="gen",
                                            path="b.stl", scale=0.001)
    assert attrs.run is not None and attrs.run.status == "done" and attrs.generated
    assert attrs.intrinsics().width == W
    with pytest.raises(ValidationError, match="frozen"):
        attrs.num_samples = 3  # type: ignore[misc]


def test_an_old_store_reads_with_the_defaults_and_writes_no_new_key():
    attrs = StoreAttrs.from_attrs(OLD, "old.zarr")
    assert attrs.planning_complete and attrs.created and attrs.generated and attrs.run_id is None
    assert attrs.k_best == 1 and attrs.depth_unit == schema.DEPTH_UNIT and attrs.plan_cache is None
    assert attrs.to_attrs() == OLD  # same on-disk keys: nothing added
    assert attrs.replace(finalized=False).to_attrs(["finalized"]) == {"finalized": False}


def test_the_test_suites_hand_made_store_attributes_read():
    attrs = StoreAttrs.from_attrs({**_attrs(20, 8), "format": schema.FORMAT_NAME, "schema_version": 1})
    assert attrs.shards == 3 and [o.id for o in attrs.objects] == ["a", "b"]
    assert not attrs.created and attrs.generator == {}


@pytest.mark.parametrize("raw, message", [
    (None, "no group attributes"),
    ({}, "not a depthgrasp sample store"),
    ({"foo": 1, "num_samples": 3}, "not a depthgrasp sample store"),
    ({"format": "someone-elses-format", "schema_version": 1, "num_samples": 3, "shard_size": 1},
     "not a depthgrasp sample store"),
    ({**GENERATED, "schema_version": 2}, "schema version 2"),
    ({**OLD, "created": False}, "not a depthgrasp sample store"),  # an old store is proven by `created`
])
def test_a_foreign_store_is_rejected(raw, message):
    with pytest.raises(StoreError, match=message):
        StoreAttrs.from_attrs(raw, "x.zarr")


@pytest.mark.parametrize("change, key", [
    ({"num_samples": "many"}, "num_samples"),
    ({"shard_size": 0}, "shard_size"),
    ({"objects": [{"index": 0, "name": "no id", "source": "user"}]}, "objects.0.id"),
    ({"shard_status": ["done"]}, "shard_status.0"),
    ({"phi": "identity"}, "phi"),
])
def test_a_bad_value_names_its_key(change, key):
    with pytest.raises(StoreError, match=f"x.zarr has bad sample store attributes: {key}"):
        StoreAttrs.from_attrs({**GENERATED, **change}, "x.zarr")


def test_a_missing_required_key_is_a_store_error():
    raw = {k: v for k, v in GENERATED.items() if k != "num_samples"}
    with pytest.raises(StoreError, match="num_samples: Field required"):
        StoreAttrs.from_attrs(raw)


def test_replace_validates_and_refuses_unknown_fields():
    attrs = StoreAttrs.from_attrs(GENERATED)
    assert attrs.replace(objects=[o.model_copy(update={"num_grasps": 5}) for o in attrs.objects]
                         ).objects[1].num_grasps == 5
    with pytest.raises(ValueError):
        attrs.replace(shard_size=0)
    with pytest.raises(ValueError, match="no field"):
        attrs.replace(sharde_size=4)
    with pytest.raises(ValueError, match="not set"):
        StoreAttrs.from_attrs(OLD).to_attrs(["run"])


def test_unknown_keys_are_kept():
    raw = {**OLD, "note": {"by": "a user"}}
    assert StoreAttrs.from_attrs(raw).to_attrs() == raw


def test_the_header_reads_any_group():
    assert StoreHeader.from_attrs({"run_id": "other"}) == StoreHeader(run_id="other", is_store=False)
    partial = StoreHeader.from_attrs({"format": schema.FORMAT_NAME, "schema_version": 1})  # interrupted
    assert partial.is_store and not partial.created and partial.run_id is None
    assert StoreHeader.from_attrs(GENERATED).run_id == "ds-1"


_FIELDS = set(StoreAttrs.model_fields)
_json_leaf = st.none() | st.booleans() | st.integers(-10, 10) | st.text(max_size=5)
_objects = st.lists(st.fixed_dictionaries(
    {"id": st.text(min_size=1, max_size=6), "name": st.text(max_size=6),
     "source": st.sampled_from(["user", "ycb"])},
    optional={"split": st.sampled_from(["train", "test"]), "path": st.text(max_size=8),
              "scale": st.floats(1e-4, 10), "num_grasps": st.none() | st.integers(0, 500)}), max_size=4)


@settings(max_examples=60, deadline=None)
@given(n=st.integers(0, 10_000), size=st.integers(1, 4096), objects=_objects,
       optional=st.fixed_dictionaries({}, optional={
           "k_best": st.integers(1, 8), "planning_complete": st.booleans(), "finalized": st.booleans(),
           "run_id": st.text(min_size=1, max_size=8), "seed": st.integers(0, 2**31), "theta": st.floats(0, 1),
           "hand": st.text(max_size=8), "plan_cache": st.text(max_size=8)}),
       extra=st.dictionaries(st.text(min_size=1, max_size=5).filter(lambda k: k not in _FIELDS), _json_leaf,
                             max_size=3))
def test_any_valid_attribute_dict_round_trips(n, size, objects, optional, extra):
    raw = {**extra, "format": schema.FORMAT_NAME, "schema_version": 1, "num_samples": n, "shard_size": size,
           "objects": [{"index": i, **o} for i, o in enumerate(objects)], **optional}
    attrs = StoreAttrs.from_attrs(raw)
    assert attrs.to_attrs() == raw
    assert attrs.shards == schema.num_shards_for(n, size)


def test_the_writer_validates_before_writing_anything(tmp_path):
    url = str(tmp_path / "bad.zarr")
    with pytest.raises(StoreError, match="shard_size"):
        writer.create_store_arrays(StoreLocation.parse(url), {**_attrs(20, 8), "shard_size": 0}, H, W)
    assert not (tmp_path / "bad.zarr").exists()


def test_stores_written_and_read_through_the_model(tmp_path):
    loc = _make(str(tmp_path / "s.zarr"))
    store = SampleStore(loc)
    assert store.meta.shards == 3 and store.meta.shard_status == ["pending"] * 3
    assert store.objects == _attrs(20, 8)["objects"]  # the stored dicts, unchanged
    assert store.attrs["num_shards"] == 3 and store.attrs[schema.FORMAT_ATTR] == schema.FORMAT_NAME


def test_an_old_store_on_disk_opens_and_a_foreign_one_is_refused(tmp_path):
    loc = _make(str(tmp_path / "old.zarr"))
    meta = tmp_path / "old.zarr" / schema.ROOT_METADATA
    doc = json.loads(meta.read_text())
    attrs = doc["attributes"]
    del attrs[schema.FORMAT_ATTR]
    doc["attributes"] = {**attrs, "created": True, "generator": {"objects": "a,b"}}
    meta.write_text(json.dumps(doc))
    old = SampleStore(loc)
    assert old.meta.created and old.meta.format is None and old.num_samples == 20
    doc["attributes"] = {"their": "attributes"}
    meta.write_text(json.dumps(doc))
    with pytest.raises(StoreError, match="not a depthgrasp sample store"):
        SampleStore(loc)

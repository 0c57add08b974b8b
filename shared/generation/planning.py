"""Planned grasps of a store's objects: planned on demand through the plan cache, written to ``planning``.

A store created by :func:`shared.generation.coordinator.prepare_store` records its objects and the plan cache
URL (``StoreAttrs.plan_cache``) but not yet their grasps, so that rendering can start while later objects are
still being planned. :func:`store_object_grasps` gives the grasps of one object (read from the cache, planned
and cached when missing: the same deterministic call as the coordinator's); :func:`write_planning` copies
every object's grasps into the store's ``planning`` group once they are all known.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from shared.errors import InvalidInput
from shared.generation.spec import DatasetSpec
from shared.progress import Progress
from shared.store import schema
from shared.store.location import StoreLocation
from shared.store.schema import ObjectRecord, StoreAttrs

_OBJECTS: dict[str, tuple] = {}  # object id -> (ObjectModel, hull vertices (n, 3))


def object_of(record: ObjectRecord | Mapping[str, Any]):
    """(ObjectModel, hull vertices (n, 3) m) of an ``objects`` record (or its stored dict): by catalogue id,
    else its file."""
    if not isinstance(record, ObjectRecord):
        record = ObjectRecord.model_validate(dict(record))
    hit = _OBJECTS.get(record.id)
    if hit is None:
        from shared.errors import NotFound
        from shared.objects.catalogue import Catalogue, ObjectEntry

        catalogue = Catalogue()
        try:
            entry = catalogue.get(record.id)
        except NotFound:  # an ad-hoc folder object: load it from the recorded file
            if record.path is None:
                raise
            entry = ObjectEntry(id=record.id, name=record.name, source=record.source,
                                split=record.split or "test", path=record.path,
                                scale=1.0 if record.scale is None else record.scale)
        obj = catalogue.load(entry)
        hull = np.asarray(obj.mesh.convex_hull.vertices, dtype=float)
        hit = _OBJECTS[record.id] = (obj, hull)
    return hit


def plan_poses(obj, spec: DatasetSpec, cache_url: str | None = None,
               progress: Progress | None = None) -> np.ndarray:
    """Planned grasps ``T_obj_gcp`` (n, 4, 4) float64 of ``obj`` for ``spec`` (through the plan cache);
    ``progress(found, wanted)`` (:mod:`shared.progress`) while planning (not on a cache hit)."""
    from shared.grasping.cache import planned_grasps
    from shared.hands import load_hand

    grasps = planned_grasps(obj, load_hand(spec.hand), spec.planner, spec.grasps_per_object, spec.seed,
                            config=spec.planner_config or None, cache_url=cache_url, progress=progress)
    poses = np.asarray([g.pose for g in grasps], dtype=np.float64).reshape(-1, 4, 4)
    if len(poses) == 0:
        raise InvalidInput(f"the planner found no grasp for object {obj.name!r} ({obj.id}); "
                           "remove it from the selection")
    return poses


def store_spec(attrs: StoreAttrs) -> DatasetSpec:
    """The :class:`DatasetSpec` a generated store was made from (its ``generator`` attribute)."""
    if attrs.generator is None:
        from shared.errors import StoreError

        raise StoreError("the store records no generator spec: it was not made by depthgrasp generate")
    return DatasetSpec.from_json_dict(attrs.generator)


def store_object_grasps(attrs: StoreAttrs, object_index: int, progress: Progress | None = None) -> np.ndarray:
    """Grasps ``T_obj_gcp`` (n, 4, 4) of object ``object_index`` of the store with attributes ``attrs``;
    ``progress(found, wanted)`` while planning (:mod:`shared.progress`; not on a cache hit)."""
    objects = attrs.objects
    if not 0 <= object_index < len(objects):
        raise InvalidInput(f"object index {object_index} out of range: the store has {len(objects)} objects")
    obj, _ = object_of(objects[object_index])
    return plan_poses(obj, store_spec(attrs), attrs.plan_cache, progress)


def write_planning(location: StoreLocation, poses: list[np.ndarray]) -> StoreAttrs:
    """Write the ``planning`` group (every object's grasps, in object order) and ``num_grasps``; new attrs."""
    group = schema.open_group(location, "r+")
    offsets = np.concatenate([[0], np.cumsum([len(p) for p in poses])]).astype(np.int64)
    data = {schema.PLANNING_GRASP_POSE: np.ascontiguousarray(np.concatenate(poses), dtype=np.float64),
            schema.PLANNING_OFFSETS: offsets}
    sub = group.require_group(schema.PLANNING_GROUP)
    for name, values in data.items():
        arr = sub.create_array(name, shape=values.shape, dtype=values.dtype, chunks=values.shape,
                               compressors=schema.label_compressors(), fill_value=0, overwrite=True)
        arr[...] = values
    attrs = StoreAttrs.read(group, location.url)
    objects = [o.model_copy(update={"num_grasps": int(len(p))})
               for o, p in zip(attrs.objects, poses, strict=True)]
    new = attrs.replace(objects=objects, planning_complete=True)
    new.write(group, ("objects", "planning_complete"))
    return new


def complete_planning(location: StoreLocation, attrs: StoreAttrs) -> StoreAttrs:
    """Plan (or read) every object of the store and write its ``planning`` group unless already there."""
    if attrs.planning_complete:
        return attrs
    poses = [store_object_grasps(attrs, i) for i in range(len(attrs.objects))]
    return write_planning(location, poses)

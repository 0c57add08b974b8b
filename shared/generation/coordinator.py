"""The coordinator: resolve objects, plan (cached) their grasps, create the pre-sized store, write its attrs.

The planned grasps of every object are copied into the store's ``planning`` group, so that shard tasks need
only the store URL (and the object catalogue for the meshes).
"""

from __future__ import annotations

import numpy as np

from shared.errors import InvalidInput, StoreError
from shared.generation.spec import DatasetSpec
from shared.store import schema
from shared.store.location import StoreLocation
from shared.store.writer import create_store_arrays

#: grasp planning is delegated to shared.grasping.cache (cached under DEPTHGRASP_HOME)


def resolve_objects(spec: DatasetSpec) -> list:
    """Catalogue entries selected by ``spec.objects`` (``NotFound`` / ``InvalidInput`` on bad specs)."""
    from shared.objects.catalogue import Catalogue

    entries = Catalogue().select(spec.objects)
    if not entries:
        raise InvalidInput(f"the object selection {spec.objects!r} matches no object")
    return list(entries)


def plan_grasps(obj, hand, spec: DatasetSpec) -> np.ndarray:
    """Planned grasps ``T_obj_gcp`` (n, 4, 4) of ``obj`` for ``hand`` (planned once, cached on disk)."""
    from shared.grasping.cache import planned_grasps

    grasps = planned_grasps(obj, hand, spec.planner, spec.grasps_per_object, spec.seed,
                            config=spec.planner_config or None)
    return np.asarray([g.pose for g in grasps], dtype=float).reshape(-1, 4, 4)


def create_store(spec: DatasetSpec, url: str, overwrite: bool = False, progress=None) -> dict:
    """Create the store for ``spec`` at ``url`` and return its attributes.

    An existing complete store made from the same spec is kept (resume); one made from another spec raises
    :class:`StoreError` unless ``overwrite``. ``progress(done, total, name)`` is called after each object.
    """
    import zarr

    from shared.hands import load_hand
    from shared.objects.catalogue import Catalogue

    location = StoreLocation.parse(url)
    if location.exists() and not overwrite:
        try:
            attrs = dict(zarr.open_group(location.zarr_store(read_only=True), mode="r",
                                         use_consolidated=False).attrs)
        except Exception as exc:
            raise StoreError(f"{location.url} exists but is not a readable sample store: {exc}") from exc
        if attrs.get("created"):
            if attrs.get("generator") != spec.to_json_dict():
                raise StoreError(f"{location.url} already holds a dataset made from another spec "
                                 "(use another --out, or overwrite it)")
            return attrs
        overwrite = True  # the coordinator itself was interrupted: start again
    hand = load_hand(spec.hand)
    catalogue = Catalogue()
    entries = resolve_objects(spec)
    poses, objects = [], []
    for i, entry in enumerate(entries):
        obj = catalogue.load(entry)
        grasps = plan_grasps(obj, hand, spec)
        if len(grasps) == 0:
            raise InvalidInput(f"the planner found no grasp for object {obj.name!r} ({obj.id}); "
                               "remove it from the selection")
        poses.append(grasps)
        objects.append({"index": i, "id": obj.id, "name": obj.name, "source": obj.source,
                        "split": entry.split, "path": str(entry.path), "scale": entry.scale,
                        "num_grasps": int(len(grasps))})
        if progress is not None:
            progress(i + 1, len(entries), obj.name)
    offsets = np.concatenate([[0], np.cumsum([len(p) for p in poses])]).astype(np.int64)
    cam = spec.camera
    num_samples = len(entries) * spec.samples_per_object
    attrs = {
        "schema_version": schema.SCHEMA_VERSION,
        "num_samples": num_samples,
        "shard_size": spec.shard_size,
        "camera": cam.model_dump(mode="json"),
        "depth_unit": schema.DEPTH_UNIT,
        "hand": spec.hand,
        "phi": spec.phi,
        "theta": spec.theta,
        "omega": spec.omega,
        "objects": objects,
        "generator": spec.to_json_dict(),
        "seed": spec.seed,
        "k_best": spec.k_best,
    }
    create_store_arrays(location, attrs, cam.height, cam.width,
                        planning={schema.PLANNING_GRASP_POSE: np.concatenate(poses),
                                  schema.PLANNING_OFFSETS: offsets},
                        k_best=spec.k_best, overwrite=overwrite)
    group = zarr.open_group(location.zarr_store(), mode="r+", use_consolidated=False)
    group.attrs["created"] = True  # written last: a store without it is rebuilt by the next run
    return dict(group.attrs)


def pending_shards(url: str) -> list[int]:
    """Shards of the created store at ``url`` without a completion marker (what a fan-out must still run)."""
    from shared.store.writer import completed_shards

    location = StoreLocation.parse(url)
    import zarr

    attrs = zarr.open_group(location.zarr_store(read_only=True), mode="r", use_consolidated=False).attrs
    num_shards = schema.num_shards_for(int(attrs["num_samples"]), int(attrs["shard_size"]))
    done = set(completed_shards(location, num_shards))
    return [i for i in range(num_shards) if i not in done]


def finalize_store(url: str) -> dict:
    """After every shard task ran: record shard status, consolidate metadata (see ``writer.finalize``)."""
    from shared.store.writer import finalize

    return finalize(StoreLocation.parse(url))

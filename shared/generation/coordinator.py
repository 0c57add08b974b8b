"""The coordinator: resolve objects, create the pre-sized store, plan (cached) grasps, finalize.

Two orders, one set of functions:

* :func:`create_store` (``depthgrasp generate``): :func:`prepare_store`, then every object planned in this
  process, then the ``planning`` group written; shards follow.
* the generation service (:mod:`shared.generation.runs`): :func:`prepare_store` only; each object is planned
  by its own task (:func:`shared.generation.planning.store_object_grasps`, through the shared plan cache) and
  its shards render as soon as it is planned; :func:`finalize_store` writes the ``planning`` group at the end.

Either way a shard reads the same float64 grasps (the plan cache returns exactly what planning returned), so
the arrays are bit-identical whatever the order, the worker count and a cold or warm cache.
"""

from __future__ import annotations

from shared.errors import InvalidInput, StoreError
from shared.generation.planning import complete_planning, object_of, plan_poses, write_planning
from shared.generation.spec import DatasetSpec
from shared.store import schema
from shared.store.location import StoreLocation
from shared.store.writer import create_store_arrays


def resolve_objects(spec: DatasetSpec) -> list:
    """Catalogue entries selected by ``spec.objects`` (``NotFound`` / ``InvalidInput`` on bad specs)."""
    from shared.objects.catalogue import Catalogue

    entries = Catalogue().select(spec.objects)
    if not entries:
        raise InvalidInput(f"the object selection {spec.objects!r} matches no object")
    return list(entries)


def plan_grasps(obj, hand, spec: DatasetSpec, cache_url: str | None = None):
    """Planned grasps ``T_obj_gcp`` (n, 4, 4) of ``obj`` for ``spec`` (planned once, cached).

    ``hand`` is accepted for compatibility; the hand used is ``spec.hand``.
    """
    return plan_poses(obj, spec, cache_url)


def _read_attrs(location: StoreLocation) -> dict:
    try:
        return dict(schema.open_group(location).attrs)
    except Exception as exc:
        raise StoreError(f"{location.url} exists but is not a readable sample store: {exc}") from exc


def prepare_store(spec: DatasetSpec, url: str | StoreLocation, overwrite: bool = False,
                  plan_cache: str | None = None, extra_attrs: dict | None = None) -> dict:
    """Create the pre-sized store for ``spec`` at ``url`` (objects recorded, grasps not yet planned).

    An existing created store made from the same spec is kept (resume) and its attributes returned; one made
    from another spec raises :class:`StoreError` unless ``overwrite``. ``plan_cache``: the plan cache URL the
    store's tasks use (None: the default, see :func:`shared.grasping.cache.default_cache_url`).
    ``extra_attrs`` (for example the run id) are stored with the attributes.
    """
    from shared.grasping.cache import default_cache_url
    from shared.hands import load_hand

    location = StoreLocation.of(url)
    if location.exists() and not overwrite:
        attrs = _read_attrs(location)
        if attrs.get("created"):
            if attrs.get("generator") != spec.to_json_dict():
                raise StoreError(f"{location.url} already holds a dataset made from another spec "
                                 "(use another --out, or overwrite it)")
            return attrs
        overwrite = True  # the coordinator itself was interrupted: start again
    load_hand(spec.hand)  # an unknown hand fails here, before anything is written
    entries = resolve_objects(spec)
    objects = [{"index": i, "id": e.id, "name": e.name, "source": e.source, "split": e.split,
                "path": str(e.path), "scale": e.scale, "num_grasps": None} for i, e in enumerate(entries)]
    cam = spec.camera
    attrs = {
        "schema_version": schema.SCHEMA_VERSION,
        "num_samples": len(entries) * spec.samples_per_object,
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
        "plan_cache": StoreLocation.parse(plan_cache or default_cache_url()).url,
        "planning_complete": False,
        **(extra_attrs or {}),
    }
    group = create_store_arrays(location, attrs, cam.height, cam.width, planning=None, k_best=spec.k_best,
                                overwrite=overwrite)
    group.attrs["created"] = True  # written last: a store without it is rebuilt by the next run
    return dict(group.attrs)


def create_store(spec: DatasetSpec, url: str | StoreLocation, overwrite: bool = False, progress=None,
                 plan_cache: str | None = None) -> dict:
    """Create the store for ``spec`` at ``url``, plan every object here and write its ``planning`` group.

    Resume and overwrite as :func:`prepare_store`. ``progress(event)`` (may be None) gets
    ``{"event": "planning", "object": name, "index": i, "objects": n, "found": k, "wanted": m}`` while object
    ``i`` (0-based) is planned (``found`` of ``wanted`` grasps; none on a plan-cache hit) and
    ``{"event": "planned", "object": name, "index": i, "objects": n, "grasps": k}`` after each object.
    """
    location = StoreLocation.of(url)
    attrs = prepare_store(spec, location, overwrite=overwrite, plan_cache=plan_cache)
    if attrs.get("planning_complete", True):
        return attrs
    poses, n = [], len(attrs["objects"])
    for i, record in enumerate(attrs["objects"]):
        obj, _ = object_of(record)
        poses.append(plan_poses(obj, spec, attrs["plan_cache"], _planning_report(progress, obj.name, i, n)))
        if progress is not None:
            progress({"event": "planned", "object": obj.name, "index": i, "objects": n,
                      "grasps": len(poses[-1])})
    return write_planning(location, poses)


def _planning_report(progress, name: str, index: int, objects: int):
    """The planner's ``(found, wanted)`` callback as a ``planning`` event of :func:`create_store`."""
    if progress is None:
        return None
    return lambda found, wanted: progress({"event": "planning", "object": name, "index": index,
                                           "objects": objects, "found": found, "wanted": wanted})


def num_shards_of(attrs: dict) -> int:
    return schema.num_shards_for(int(attrs["num_samples"]), int(attrs["shard_size"]))


def shard_objects(attrs: dict, shard_index: int) -> range:
    """Indices of the objects whose samples shard ``shard_index`` holds (samples are object-major)."""
    n, size = int(attrs["num_samples"]), int(attrs["shard_size"])
    spo = int(attrs["generator"]["samples_per_object"])
    start, stop = schema.shard_bounds(shard_index, size, n)
    return range(start // spo, (stop - 1) // spo + 1)


def shards_by_last_object(attrs: dict) -> list[list[int]]:
    """For each object ``i``: the shards whose last object is ``i`` (renderable once ``i`` is planned)."""
    owners: list[list[int]] = [[] for _ in attrs["objects"]]
    for s in range(num_shards_of(attrs)):
        owners[shard_objects(attrs, s)[-1]].append(s)
    return owners


def pending_shards(url: str | StoreLocation) -> list[int]:
    """Shards of the created store at ``url`` without a completion marker (what a fan-out must still run)."""
    from shared.store.writer import completed_shards

    location = StoreLocation.of(url)
    num_shards = num_shards_of(_read_attrs(location))
    done = set(completed_shards(location, num_shards))
    return [i for i in range(num_shards) if i not in done]


def finalize_store(url: str | StoreLocation) -> dict:
    """After every shard task ran: write ``planning`` if still missing, record shard status, consolidate."""
    from shared.store.writer import finalize

    location = StoreLocation.of(url)
    complete_planning(location, _read_attrs(location))
    return finalize(location)

"""The coordinator: resolve objects, create the pre-sized store, plan (cached) grasps, finalize.

Two orders, one set of functions:

* :func:`build_store` (``depthgrasp generate``; :func:`create_store` returns its attributes as a dict):
  :func:`prepare_store`, then every object planned in this process, then the ``planning`` group written;
  shards follow.
* the generation service (:mod:`shared.generation.runs`): :func:`prepare_store` only; each object is planned
  by its own task (:func:`shared.generation.planning.store_object_grasps`, through the shared plan cache) and
  its shards render as soon as it is planned; :func:`finalize_store` writes the ``planning`` group at the end.

Either way a shard reads the same float64 grasps (the plan cache returns exactly what planning returned), so
the arrays are bit-identical whatever the order, the worker count and a cold or warm cache.
"""

from __future__ import annotations

from shared.errors import InvalidInput, StoreError
from shared.generation.planning import complete_planning, object_of, plan_poses, store_spec, write_planning
from shared.generation.spec import DatasetSpec
from shared.progress import Progress, report
from shared.store import schema
from shared.store.location import StoreLocation
from shared.store.schema import ObjectRecord, StoreAttrs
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


def _open(location: StoreLocation):
    try:
        return schema.open_group(location)
    except Exception as exc:
        raise StoreError(f"{location.url} exists but is not a readable sample store: {exc}") from exc


def read_attrs(url: str | StoreLocation) -> StoreAttrs:
    """The typed attributes of the store at ``url`` (:class:`StoreError`: unreadable, foreign or bad)."""
    location = StoreLocation.of(url)
    return StoreAttrs.read(_open(location), location.url)


def _existing(location: StoreLocation) -> StoreAttrs | None:
    """The attributes of the store already at ``location``; None when they do not make a sample store (its
    creation was interrupted, or it is something else: :mod:`shared.store.safety` decides what to do)."""
    group = _open(location)
    try:
        return StoreAttrs.read(group, location.url)
    except StoreError:
        return None


def _new_attrs(spec: DatasetSpec, entries: list, plan_cache: str, run_id: str | None) -> StoreAttrs:
    """The attributes of a new store for ``spec`` over catalogue ``entries`` (grasps not yet planned)."""
    objects = [ObjectRecord(index=i, id=e.id, name=e.name, source=e.source, split=e.split, path=str(e.path),
                            scale=e.scale, num_grasps=None) for i, e in enumerate(entries)]
    fields = {"schema_version": schema.SCHEMA_VERSION, "num_samples": len(entries) * spec.samples_per_object,
              "shard_size": spec.shard_size, "camera": spec.camera.model_dump(mode="json"),
              "depth_unit": schema.DEPTH_UNIT, "hand": spec.hand, "phi": spec.phi, "theta": spec.theta,
              "omega": spec.omega, "objects": objects, "generator": spec.to_json_dict(), "seed": spec.seed,
              "k_best": spec.k_best, "plan_cache": plan_cache, "planning_complete": False}
    if run_id is not None:  # the key exists only in a run's store
        fields["run_id"] = run_id
    return StoreAttrs.model_validate(fields)


def prepare_store(spec: DatasetSpec, url: str | StoreLocation, overwrite: bool = False,
                  plan_cache: str | None = None, run_id: str | None = None) -> StoreAttrs:
    """Create the pre-sized store for ``spec`` at ``url`` (objects recorded, grasps not yet planned).

    An existing created store made from the same spec is kept (resume) and its attributes returned; one made
    from another spec raises :class:`StoreError` unless ``overwrite``. ``plan_cache``: the plan cache URL the
    store's tasks use (None: the default, see :func:`shared.grasping.cache.default_cache_url`).
    ``run_id``: the generation run that makes the store (recorded as its ``run_id`` attribute).
    """
    from shared.grasping.cache import default_cache_url
    from shared.hands import load_hand

    location = StoreLocation.of(url)
    if location.exists() and not overwrite:
        existing = _existing(location)
        if existing is not None and existing.created:
            if existing.generator != spec.to_json_dict():
                raise StoreError(f"{location.url} already holds a dataset made from another spec "
                                 "(use another --out, or overwrite it)")
            return existing
        overwrite = True  # the coordinator itself was interrupted: start again
    load_hand(spec.hand)  # an unknown hand fails here, before anything is written
    cache = StoreLocation.parse(plan_cache or default_cache_url()).url
    attrs = _new_attrs(spec, resolve_objects(spec), cache, run_id)
    cam = spec.camera
    group = create_store_arrays(location, attrs, cam.height, cam.width, planning=None, k_best=spec.k_best,
                                overwrite=overwrite)
    created = StoreAttrs.read(group, location.url).replace(created=True)
    created.write(group, ("created",))  # written last: a store without it is rebuilt by the next run
    return created


def build_store(spec: DatasetSpec, url: str | StoreLocation, overwrite: bool = False,
                progress: Progress | None = None, plan_cache: str | None = None) -> StoreAttrs:
    """Create the store for ``spec`` at ``url``, plan every object here and write its ``planning`` group;
    its attributes.

    Resume and overwrite as :func:`prepare_store`. ``progress`` (:mod:`shared.progress`, may be None):
    ``progress(found, wanted, stage="planning", object=name, index=i, objects=n)`` while object ``i``
    (0-based) is planned (none on a plan-cache hit), ``progress(i + 1, n, stage="planned", object=name,
    index=i, grasps=k)`` after each object.
    """
    location = StoreLocation.of(url)
    attrs = prepare_store(spec, location, overwrite=overwrite, plan_cache=plan_cache)
    if attrs.planning_complete:
        return attrs
    poses, n = [], len(attrs.objects)
    for i, record in enumerate(attrs.objects):
        obj, _ = object_of(record)
        poses.append(plan_poses(obj, spec, attrs.plan_cache, _planning_report(progress, obj.name, i, n)))
        report(progress, i + 1, n, stage="planned", object=obj.name, index=i, grasps=len(poses[-1]))
    return write_planning(location, poses)


def create_store(spec: DatasetSpec, url: str | StoreLocation, overwrite: bool = False,
                 progress: Progress | None = None, plan_cache: str | None = None) -> dict:
    """:func:`build_store`, returning the attributes as written (a plain dict, the on-disk keys)."""
    return build_store(spec, url, overwrite, progress, plan_cache).to_attrs()


def _planning_report(progress: Progress | None, name: str, index: int, objects: int) -> Progress | None:
    """The planner's ``(found, wanted)`` reports as :func:`build_store`'s ``planning`` stage."""
    if progress is None:
        return None

    def planning(found: int, wanted: int, /, **_info) -> None:
        progress(found, wanted, stage="planning", object=name, index=index, objects=objects)

    return planning


def num_shards_of(attrs: StoreAttrs) -> int:
    return attrs.shards


def objects_of_shard(num_samples: int, shard_size: int, samples_per_object: int, shard_index: int) -> range:
    """Indices of the objects whose samples shard ``shard_index`` holds (samples are object-major)."""
    start, stop = schema.shard_bounds(shard_index, shard_size, num_samples)
    return range(start // samples_per_object, (stop - 1) // samples_per_object + 1)


def shard_objects(attrs: StoreAttrs, shard_index: int) -> range:
    """Indices of the objects whose samples shard ``shard_index`` of the store holds."""
    return objects_of_shard(attrs.num_samples, attrs.shard_size, store_spec(attrs).samples_per_object,
                            shard_index)


def shards_by_last_object(attrs: StoreAttrs) -> list[list[int]]:
    """For each object ``i``: the shards whose last object is ``i`` (renderable once ``i`` is planned)."""
    spo = store_spec(attrs).samples_per_object
    owners: list[list[int]] = [[] for _ in attrs.objects]
    for s in range(attrs.shards):
        owners[objects_of_shard(attrs.num_samples, attrs.shard_size, spo, s)[-1]].append(s)
    return owners


def pending_shards(url: str | StoreLocation) -> list[int]:
    """Shards of the created store at ``url`` without a completion marker (what a fan-out must still run)."""
    from shared.store.writer import completed_shards

    location = StoreLocation.of(url)
    num_shards = read_attrs(location).shards
    done = set(completed_shards(location, num_shards))
    return [i for i in range(num_shards) if i not in done]


def finalize_store(url: str | StoreLocation) -> dict:
    """After every shard task ran: write ``planning`` if still missing, record shard status, consolidate."""
    from shared.store.writer import finalize

    location = StoreLocation.of(url)
    complete_planning(location, read_attrs(location))
    return finalize(location)

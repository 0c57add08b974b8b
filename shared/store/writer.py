"""Writing a sample store: pre-sized creation (coordinator), whole-shard writes (tasks), markers, finalize.

Concurrency model (zarr-python issue #3682: concurrent partial writes to one shard lose data): the coordinator
creates every array pre-sized before any task runs; a task writes all samples of ONE shard in one assignment
per array, then its completion marker. Two deliveries of the same task write identical bytes (generation is
deterministic), so a duplicate delivery is harmless. Metadata is consolidated only by :func:`finalize`.
"""

from __future__ import annotations

import json
import zlib
from collections.abc import Mapping
from typing import Any

import numpy as np

from shared.errors import StoreError
from shared.store import schema
from shared.store.location import StoreLocation


def create_store_arrays(
    location: StoreLocation,
    attrs: schema.StoreAttrs | Mapping[str, Any],
    height: int,
    width: int,
    planning: Mapping[str, np.ndarray] | None = None,
    k_best: int = 1,
    overwrite: bool = False,
):
    """Create the group, every pre-sized root array, the ``planning`` sub-group and the attributes.

    ``attrs``: the store's attributes (a :class:`shared.store.schema.StoreAttrs`, or its raw dict), at least
    ``num_samples`` and ``shard_size``; ``format``, ``schema_version``, ``depth_unit``, ``num_shards``,
    ``shard_status`` and ``finalized`` are filled in (a bad value raises :class:`StoreError` before anything
    is written). Returns the zarr group. Only an empty location
    is written, or, with ``overwrite``, one that provably holds a sample store (whose own keys are deleted
    first, nothing else); anything else raises :class:`StoreError` (:mod:`shared.store.safety`).
    """
    import zarr

    from shared.store.safety import prepare_target

    full = _full_attrs(location, attrs)
    num_samples, shard_size = full.num_samples, full.shard_size
    state = prepare_target(location, overwrite)
    leftovers = state.kind == "store"  # a user's file inside the old store stays: append beside it
    store = location.zarr_store()
    try:  # never mode "w": zarr would delete the whole tree
        group = zarr.open_group(store, mode="a" if leftovers else "w-", zarr_format=3,
                                attributes={schema.FORMAT_ATTR: schema.FORMAT_NAME,
                                            "schema_version": schema.SCHEMA_VERSION})
    except (FileExistsError, zarr.errors.ContainsGroupError, zarr.errors.ContainsArrayError) as exc:
        raise StoreError(f"{location.url} already holds data; choose another location or overwrite") from exc
    except OSError as exc:  # missing bucket, read-only folder, ...
        raise StoreError(f"cannot create a store at {location.url}: {exc}") from exc
    for name, spec in schema.array_layout(num_samples, height, width, shard_size, k_best).items():
        group.create_array(
            name,
            shape=spec["shape"],
            dtype=spec["dtype"],
            chunks=spec["chunks"],
            shards=spec["shards"],
            compressors=schema.depth_compressors() if name == schema.DEPTH else schema.label_compressors(),
            fill_value=0,
        )
    if planning is not None:
        sub = group.create_group(schema.PLANNING_GROUP)
        for name, data in planning.items():
            data = np.ascontiguousarray(data)
            arr = sub.create_array(name, shape=data.shape, dtype=data.dtype, chunks=data.shape or (1,),
                                   compressors=schema.label_compressors(), fill_value=0)
            arr[...] = data
    full.write(group)
    return group


def _full_attrs(location: StoreLocation, attrs: schema.StoreAttrs | Mapping[str, Any]) -> schema.StoreAttrs:
    """``attrs`` validated, with the keys the writer owns filled in (defaults kept where given)."""
    given = attrs.to_attrs() if isinstance(attrs, schema.StoreAttrs) else dict(attrs)
    defaults = {"schema_version": schema.SCHEMA_VERSION, "depth_unit": schema.DEPTH_UNIT}
    base = schema.StoreAttrs.from_attrs({**defaults, **given, schema.FORMAT_ATTR: schema.FORMAT_NAME},
                                        location.url)
    num_shards = schema.num_shards_for(base.num_samples, base.shard_size)
    return base.replace(num_shards=num_shards, shard_status=["pending"] * num_shards, finalized=False)


def shard_digest(arrays: Mapping[str, np.ndarray]) -> str:
    """CRC32 (hex) over the arrays of one shard, in name order, as stored (read in place, no copy)."""
    crc = 0
    for name in sorted(arrays):
        data = np.ascontiguousarray(arrays[name])
        crc = zlib.crc32(data.reshape(-1).data.cast("B") if data.size else b"", crc)
    return f"{crc:08x}"


def write_shard(location: StoreLocation, shard_index: int, arrays: Mapping[str, np.ndarray],
                extra: Mapping[str, Any] | None = None) -> dict:
    """Write every array of one shard (whole-shard assignments), then its completion marker; returns it.

    ``arrays`` maps array names to the shard's samples in storage dtype (``depth`` already uint16).
    """
    group = schema.open_group(location, "r+")
    attrs = schema.StoreAttrs.read(group, location.url)
    n, size = attrs.num_samples, attrs.shard_size
    start, stop = schema.shard_bounds(shard_index, size, n)
    if start >= n or shard_index < 0:
        raise StoreError(f"shard {shard_index} is out of range (store has {schema.num_shards_for(n, size)})")
    missing = set(schema.REQUIRED_ARRAYS) - set(arrays)
    if missing:
        raise StoreError(f"shard {shard_index}: arrays missing from the write: {sorted(missing)}")
    stored = {}  # each array's metadata is read once
    for name, data in arrays.items():
        try:
            arr = group[name]
        except KeyError:
            raise StoreError(f"store has no array {name!r}") from None
        data = stored[name] = np.asarray(data, dtype=arr.dtype)
        if data.shape != (stop - start,) + tuple(arr.shape[1:]):
            raise StoreError(f"shard {shard_index}: {name} has shape {data.shape}, expected "
                             f"{(stop - start,) + tuple(arr.shape[1:])}")
        arr[start:stop] = data
    marker = {"shard": shard_index, "start": start, "stop": stop, "count": stop - start,
              "digest": shard_digest(stored)}
    if extra:
        marker.update(extra)
    write_marker(location, shard_index, marker)
    return marker


def write_marker(location: StoreLocation, shard_index: int, marker: Mapping[str, Any]) -> None:
    """Write the completion marker of a shard (atomic rename locally, a single PUT on S3)."""
    path = location.join(schema.marker_key(shard_index))
    payload = json.dumps(dict(marker), sort_keys=True).encode()
    if location.kind == "local":
        import os

        from shared.fileio import atomic_write_bytes

        os.makedirs(location.join(schema.MARKER_PREFIX), exist_ok=True)
        atomic_write_bytes(path, payload)
    else:
        location.filesystem().pipe_file(path, payload)


def remove_marker(location: StoreLocation, shard_index: int) -> None:
    """Delete shard ``shard_index``'s completion marker (the shard is pending again); no-op if absent."""
    fs = location.filesystem()
    try:
        fs.rm_file(location.join(schema.marker_key(shard_index)))
    except FileNotFoundError:
        pass
    if location.kind != "local":
        fs.invalidate_cache(location.join(schema.MARKER_PREFIX))


def read_marker(location: StoreLocation, shard_index: int, fs=None) -> dict | None:
    """The marker of a shard, or None if the shard is not complete."""
    fs = fs or location.filesystem()
    path = location.join(schema.marker_key(shard_index))
    try:
        return json.loads(fs.cat_file(path))
    except FileNotFoundError:
        return None
    except (ValueError, UnicodeDecodeError):
        return None


def completed_shards(location: StoreLocation, num_shards: int) -> list[int]:
    """Indices of shards whose completion marker exists."""
    fs = location.filesystem()
    try:
        names = fs.ls(location.join(schema.MARKER_PREFIX), detail=False)
    except FileNotFoundError:
        return []
    done = []
    for name in names:
        stem = str(name).rsplit("/", 1)[-1]
        if stem.endswith(".json") and stem[:-5].isdigit():
            i = int(stem[:-5])
            if 0 <= i < num_shards:
                done.append(i)
    return sorted(done)


def finalize(location: StoreLocation) -> dict:
    """Record per-shard status in the attributes and consolidate metadata once every shard is complete.

    Returns ``{"complete": int, "num_shards": int, "finalized": bool}``; an incomplete store is not
    consolidated.
    """
    import zarr

    group = schema.open_group(location, "r+")
    attrs = schema.StoreAttrs.read(group, location.url)
    num_shards = attrs.shards
    done = set(completed_shards(location, num_shards))
    status = ["complete" if i in done else "pending" for i in range(num_shards)]
    finalized = len(done) == num_shards
    attrs.replace(shard_status=status, finalized=finalized).write(group, ("shard_status", "finalized"))
    if finalized:
        import warnings

        with warnings.catch_warnings():  # the marker folder and the v3 consolidated-metadata extension warn
            warnings.simplefilter("ignore")
            zarr.consolidate_metadata(location.zarr_store())
    return {"complete": len(done), "num_shards": num_shards, "finalized": finalized}

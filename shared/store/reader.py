"""Reading a sample store: :class:`SampleStore` (used by training, verify, preview and info)."""

from __future__ import annotations

import os
from functools import cached_property
from typing import Any

import numpy as np

from shared.errors import NotFound, StoreError
from shared.store import schema
from shared.store.location import StoreLocation
from shared.store.writer import completed_shards, read_marker


class SampleStore:
    """Read-only view of a store at ``url`` (local directory or ``s3://bucket/prefix``).

    Open one per process (fsspec/s3fs are not fork-safe). Arrays are read whole chunks at a time;
    ``depth`` is decoded to float32 metres (0 = invalid).
    """

    def __init__(self, url: str | os.PathLike | StoreLocation):

        self.location = StoreLocation.of(url)
        self.url = self.location.url
        if not self.location.exists():
            raise NotFound(f"no sample store at {self.url}")
        try:
            self.group = schema.open_group(self.location, consolidated=True)
        except Exception as exc:  # zarr raises several types for broken metadata
            raise StoreError(f"cannot open sample store {self.url}: {exc}") from exc
        #: the typed attributes (StoreError here: a foreign store, another version, a bad value)
        self.meta = schema.StoreAttrs.from_attrs(self.attrs, self.url)
        missing = [n for n in schema.REQUIRED_ARRAYS if n not in self.array_names]
        if missing:
            raise StoreError(f"{self.url}: arrays missing: {missing}")

    @cached_property
    def attrs(self) -> dict[str, Any]:
        """The raw group attributes (a plain dict copy); the library reads the typed :attr:`meta`."""
        return dict(self.group.attrs)

    @cached_property
    def array_names(self) -> list[str]:
        return sorted(self.group.array_keys())

    @property
    def num_samples(self) -> int:
        return self.meta.num_samples

    @property
    def shard_size(self) -> int:
        return self.meta.shard_size

    @property
    def num_shards(self) -> int:
        return schema.num_shards_for(self.num_samples, self.shard_size)

    @property
    def objects(self) -> list[dict]:
        """The object list as stored: dicts with index, id, name, source (:attr:`meta` ``.objects`` typed)."""
        return [o.model_dump(mode="json", exclude_unset=True) for o in self.meta.objects]

    @cached_property
    def camera(self):
        """The store's :class:`shared.geometry.camera.CameraIntrinsics`."""
        return self.meta.intrinsics()

    def array(self, name: str):
        """The raw zarr array ``name``."""
        if name not in self.array_names:
            raise NotFound(f"{self.url} has no array {name!r}")
        return self.group[name]

    def shard_bounds(self, shard_index: int) -> tuple[int, int]:
        if not 0 <= shard_index < self.num_shards:
            raise NotFound(f"shard {shard_index} out of range: {self.url} has {self.num_shards} shards")
        return schema.shard_bounds(shard_index, self.shard_size, self.num_samples)

    def completed_shards(self) -> list[int]:
        """Shards whose completion marker exists."""
        return completed_shards(self.location, self.num_shards)

    def marker(self, shard_index: int) -> dict | None:
        return read_marker(self.location, shard_index)

    def read_shard(self, shard_index: int, names: tuple[str, ...] | None = None,
                   raw_depth: bool = False) -> dict:
        """All samples of one shard: ``{name: array}``; ``depth`` (n, H, W) float32 m unless ``raw_depth``."""
        start, stop = self.shard_bounds(shard_index)
        return self._read_slice(slice(start, stop), names, raw_depth)

    def read(self, indices, names: tuple[str, ...] | None = None, raw_depth: bool = False) -> dict:
        """Samples at ``indices`` (int sequence, any order): ``{name: array}``, leading axis in that order."""
        idx = np.asarray(indices, dtype=np.int64).reshape(-1)
        if idx.size and (idx.min() < 0 or idx.max() >= self.num_samples):
            raise NotFound(f"sample index out of range [0, {self.num_samples})")
        out: dict[str, np.ndarray] = {}
        for name in names or self._default_names():
            arr = self.array(name)
            if idx.size == 0:
                data = np.zeros((0,) + tuple(arr.shape[1:]), dtype=arr.dtype)
            else:
                order = np.argsort(idx, kind="stable")
                uniq, inverse = np.unique(idx[order], return_inverse=True)
                data = np.empty((idx.size,) + tuple(arr.shape[1:]), dtype=arr.dtype)
                data[order] = arr.get_orthogonal_selection((uniq,) + (slice(None),) * (arr.ndim - 1))[inverse]
            out[name] = self._decode(name, data, raw_depth)
        return out

    def _default_names(self) -> list[str]:
        return [n for n in self.array_names]

    def _read_slice(self, sel: slice, names, raw_depth: bool) -> dict:
        out = {}
        for name in names or self._default_names():
            out[name] = self._decode(name, self.array(name)[sel], raw_depth)
        return out

    @staticmethod
    def _decode(name: str, data: np.ndarray, raw_depth: bool) -> np.ndarray:
        if name == schema.DEPTH and not raw_depth:
            return schema.decode_depth(data)
        return np.asarray(data)

    def planned_grasps(self, object_index: int) -> np.ndarray:
        """Planned grasps ``T_obj_gcp`` (n, 4, 4) of object ``object_index`` (from the ``planning`` group)."""
        try:
            sub = self.group[schema.PLANNING_GROUP]
        except KeyError as exc:
            raise NotFound(f"{self.url} has no planning group") from exc
        offsets = np.asarray(sub[schema.PLANNING_OFFSETS][...])
        if not 0 <= object_index < len(offsets) - 1:
            raise NotFound(f"object index {object_index} out of range")
        lo, hi = int(offsets[object_index]), int(offsets[object_index + 1])
        return np.asarray(sub[schema.PLANNING_GRASP_POSE][lo:hi])

    def summary(self) -> dict:
        """A JSON-able summary (used by ``store info``)."""
        done = self.completed_shards()
        a = self.meta
        return {
            "url": self.url,
            "schema_version": a.schema_version,
            "num_samples": self.num_samples,
            "shard_size": self.shard_size,
            "num_shards": self.num_shards,
            "complete_shards": len(done),
            "complete_samples": int(sum(np.diff(self.shard_bounds(i))[0] for i in done)),
            "finalized": a.finalized,
            "camera": a.camera,
            "depth_unit": a.depth_unit,
            "hand": a.hand,
            "theta": a.theta,
            "omega": a.omega,
            "phi": a.phi,
            "seed": a.seed,
            "num_objects": len(self.objects),
            "objects": self.objects,
            "arrays": {n: {"shape": list(self.array(n).shape), "dtype": str(self.array(n).dtype)}
                       for n in self.array_names},
        }

    def __repr__(self) -> str:
        return f"SampleStore({self.url!r}, num_samples={self.num_samples}, shard_size={self.shard_size})"

"""The on-disk format of a depthgrasp sample store: ONE module used by the writer and every reader.

A store is a Zarr v3 group. Arrays at the root (names are part of the format):

============== ================= ======= ==================================================================
name           shape             dtype   meaning
============== ================= ======= ==================================================================
depth          (N, H, W)         uint16  depth in units of :data:`DEPTH_UNIT` (0.1 mm); 0 = invalid
grasp          (N, 6)            float32 label GCP in the camera optical frame: x, y, z (m), roll, pitch,
                                         yaw (rad, extrinsic X-Y-Z, ``shared.geometry.pose``)
grasp_pose     (N, 4, 4)         float32 the same label as ``T_cam_gcp``
object_index   (N,)              int32   index into the ``objects`` attribute
object_pose    (N, 4, 4)         float32 ``T_cam_obj`` of the rendered object
penalty        (N,)              float32 penalty of the label (``shared.samples.selection``)
============== ================= ======= ==================================================================

Optional (when ``k_best > 1``): ``kbest_grasp_pose`` (N, K, 4, 4) float32 and ``kbest_penalty`` (N, K)
float32, sorted by penalty, padded with NaN when an object has fewer than K grasps.

Sharding: ``depth`` uses the Zarr sharding codec, one shard = ``shard_size`` samples, one inner chunk per
:data:`DEPTH_INNER_CHUNK` samples (zstd; ``gcd(16, shard_size)`` as the sharding codec needs a divisor);
the label arrays use one chunk per shard. One generation task writes one whole shard of every array in one
assignment, then writes the completion marker
``shards/NNNNNN.json`` (a plain object next to the arrays) last.

The coordinator stores the planned grasps of every object in the sub-group ``planning``:
``planning/grasp_pose`` (G, 4, 4) float64 ``T_obj_gcp`` and ``planning/offsets`` (num_objects + 1,) int64,
so workers need nothing but the store URL and the object catalogue.

Group attributes, read and written through ONE typed model, :class:`StoreAttrs` (``StoreAttrs.read(group)``,
``attrs.to_attrs()``, ``attrs.replace(...).write(group, fields)``; :class:`StoreHeader` reads the identifying
keys of any group, even a half-created one). Always there (:data:`ATTR_KEYS`):
``schema_version``, ``num_samples``, ``shard_size``, ``num_shards``, ``camera`` (``CameraIntrinsics``
fields), ``depth_unit`` (metres per count), ``hand``, ``phi`` (4x4 nested list, ``T_cam_phi``), ``theta``
(m), ``omega`` (rad), ``objects`` (list of :class:`ObjectRecord`: index, id, name, source, and from the
coordinator split, path, scale, num_grasps), ``generator`` (the ``DatasetSpec`` as JSON), ``seed``,
``shard_status`` (``"pending"``/``"complete"`` per shard, written by finalize; the markers are authoritative
before finalize). Written by the coordinator or later: ``finalized`` (bool), ``k_best``, ``plan_cache`` (the
plan cache URL its tasks use), ``planning_complete`` (False until the ``planning`` group is written; absent
in stores planned at creation), ``created`` (bool), ``run_id`` (the generation run that made it) and ``run``
({id, status, samples} once that run is done). Keys the model does not name are kept as they are.
``format`` (:data:`FORMAT_NAME`) and ``schema_version`` are written when the group is created, before any
array, and ``created`` once the coordinator is done: they prove that a location is a depthgrasp store.

Ownership (what may ever be deleted): only a location that :func:`is_sample_store` proves to be a store, and
in it only the keys this module names (:data:`OWNED_ARRAYS`, :data:`OWNED_GROUPS`, the completion markers
of :func:`is_marker_name`). Anything else found there (a user's file) is never touched;
see :mod:`shared.store.safety`.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Mapping
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from shared.errors import StoreError

SCHEMA_VERSION = 1
DEPTH_UNIT = 1e-4  # metres per uint16 count (0.1 mm)
DEPTH_MAX = 65535 * DEPTH_UNIT  # 6.5535 m, the largest encodable depth
#: samples per inner chunk of the depth shard: 16 measured best (bench/results/generation.md): 1-sample chunks
#: decode at ~1,000-1,700 samples/s per core (per-chunk overhead), 16 at ~4,000+, same size on disk
DEPTH_INNER_CHUNK = 16

DEPTH = "depth"
GRASP = "grasp"
GRASP_POSE = "grasp_pose"
OBJECT_INDEX = "object_index"
OBJECT_POSE = "object_pose"
PENALTY = "penalty"
KBEST_GRASP_POSE = "kbest_grasp_pose"
KBEST_PENALTY = "kbest_penalty"

PLANNING_GROUP = "planning"
PLANNING_GRASP_POSE = "grasp_pose"
PLANNING_OFFSETS = "offsets"

MARKER_PREFIX = "shards"
ROOT_METADATA = "zarr.json"  # Zarr v3 group / array metadata document
CHUNK_PREFIX = "c"  # Zarr v3 default chunk key encoding: NAME/c/i/j/k
FORMAT_ATTR = "format"
FORMAT_NAME = "depthgrasp-sample-store"
#: a marker or its temporary file (``shared.fileio``: ``.NAME.PID-XXXXXXXX.tmp``; older: ``NAME.tmpPID``)
_MARKER_NAME = re.compile(r"^(\d{6}\.json(\.tmp\d+)?|\.\d{6}\.json\.\d+-[0-9a-f]{8}\.tmp)$")

REQUIRED_ARRAYS = (DEPTH, GRASP, GRASP_POSE, OBJECT_INDEX, OBJECT_POSE, PENALTY)
ATTR_KEYS = (
    "schema_version",
    "num_samples",
    "shard_size",
    "num_shards",
    "camera",
    "depth_unit",
    "hand",
    "phi",
    "theta",
    "omega",
    "objects",
    "generator",
    "seed",
    "shard_status",
)


#: every array path (relative to the store root) a store may hold, in deletion order
OWNED_ARRAYS = (DEPTH, GRASP, GRASP_POSE, OBJECT_INDEX, OBJECT_POSE, PENALTY, KBEST_GRASP_POSE, KBEST_PENALTY,
                f"{PLANNING_GROUP}/{PLANNING_GRASP_POSE}", f"{PLANNING_GROUP}/{PLANNING_OFFSETS}")
#: every group path (relative to the store root; "" = the root), deleted after their arrays, root last
OWNED_GROUPS = (PLANNING_GROUP, "")


def is_sample_store(attrs: Mapping[str, Any] | None) -> bool:
    """True when root group attributes ``attrs`` prove the group is a depthgrasp sample store.

    Proof: ``format == FORMAT_NAME`` and our ``schema_version`` (written before any array, so an interrupted
    creation is provable too), or, for stores made before ``format`` existed, ``created`` together with
    ``schema_version``, ``num_samples``, ``shard_size`` and the ``generator`` spec.
    """
    if not isinstance(attrs, Mapping) or attrs.get("schema_version") != SCHEMA_VERSION:
        return False
    if attrs.get(FORMAT_ATTR) == FORMAT_NAME:
        return True
    return (attrs.get("created") is True and isinstance(attrs.get("generator"), dict)
            and isinstance(attrs.get("num_samples"), int) and isinstance(attrs.get("shard_size"), int))


class ObjectRecord(BaseModel):
    """One entry of the ``objects`` attribute: the object behind ``object_index == index``.

    ``id``, ``name``, ``source``: as in the catalogue; ``split``, ``path`` (its mesh file) and ``scale``
    (metres per mesh unit) let a worker load an object that is not in its own catalogue; ``num_grasps``: the
    grasps planned for it (None until planned). Stores written by hand or by older versions may lack the
    optional fields.
    """

    model_config = ConfigDict(frozen=True, extra="allow")

    index: int = Field(ge=0)
    id: str
    name: str
    source: str
    split: str | None = None
    path: str | None = None
    scale: float | None = None
    num_grasps: int | None = None


class RunMark(BaseModel):
    """The ``run`` attribute: the generation run that completed the store, its end status and samples."""

    model_config = ConfigDict(frozen=True, extra="allow")

    id: str
    status: str
    samples: int = Field(ge=0)


class StoreHeader(BaseModel):
    """The attributes that say what a group is, readable at every stage of a store's creation (an
    interrupted one holds only ``format`` and ``schema_version``) and on any group: who made it, whether the
    coordinator finished, whether it is a sample store at all (:attr:`is_store`)."""

    model_config = ConfigDict(frozen=True, extra="ignore")

    format: str | None = None
    schema_version: int | None = None
    created: bool = False
    run_id: str | None = None
    is_store: bool = False

    @classmethod
    def from_attrs(cls, attrs: Mapping[str, Any] | None, where: str = "the store") -> StoreHeader:
        """The header of raw root attributes ``attrs`` (any group's); :class:`StoreError` when a header key
        has a bad value."""
        raw = dict(attrs) if isinstance(attrs, Mapping) else {}
        try:
            return cls.model_validate({**raw, "is_store": is_sample_store(raw)})
        except ValidationError as exc:
            raise StoreError(f"{where} has bad sample store attributes: {_problems(exc)}") from None

    @classmethod
    def read(cls, group: Any, where: str | None = None) -> StoreHeader:
        """The header of an open zarr ``group``."""
        return cls.from_attrs(dict(group.attrs), where or "the store")


class StoreAttrs(BaseModel):
    """The root group attributes of a sample store, typed (frozen; see the module docstring for each key).

    :meth:`from_attrs` validates a raw attribute dict (a foreign or damaged one raises
    :class:`shared.errors.StoreError`); :meth:`to_attrs` gives back the dict to write, with the same on-disk
    keys: only the keys that were read or set (a store that lacked ``k_best`` still lacks it), plus any key
    the model does not name. :meth:`replace` returns a validated copy with some fields changed.
    """

    model_config = ConfigDict(frozen=True, extra="allow")

    format: str | None = None
    schema_version: int
    num_samples: int = Field(ge=0)
    shard_size: int = Field(ge=1)
    num_shards: int | None = Field(default=None, ge=0)
    camera: dict[str, Any] | None = None
    depth_unit: float = DEPTH_UNIT
    hand: str | None = None
    phi: list[list[float]] | None = None
    theta: float | None = None
    omega: float | None = None
    objects: tuple[ObjectRecord, ...] = ()
    generator: dict[str, Any] | None = None
    seed: int | None = None
    k_best: int = Field(default=1, ge=1)
    plan_cache: str | None = None
    #: absent in stores planned at creation: planned
    planning_complete: bool = True
    created: bool = False
    shard_status: list[Literal["pending", "complete"]] | None = None
    finalized: bool = False
    run_id: str | None = None
    run: RunMark | None = None

    @classmethod
    def from_attrs(cls, attrs: Mapping[str, Any] | None, where: str = "the store") -> StoreAttrs:
        """The typed attributes of raw root attributes ``attrs`` of the store at ``where`` (for messages).

        Raises :class:`StoreError` when ``attrs`` do not prove a depthgrasp sample store
        (:func:`is_sample_store`: a foreign group, another schema version) or a key has a bad value.
        """
        if not isinstance(attrs, Mapping):
            raise StoreError(f"{where} is not a depthgrasp sample store: it has no group attributes")
        version = attrs.get("schema_version")
        if version is not None and version != SCHEMA_VERSION:
            raise StoreError(f"{where}: schema version {version!r}, this depthgrasp reads {SCHEMA_VERSION}")
        if not is_sample_store(attrs):
            raise StoreError(f"{where} is not a depthgrasp sample store: its attributes have no "
                             f"{FORMAT_ATTR}={FORMAT_NAME!r} and schema_version {SCHEMA_VERSION}")
        try:
            return cls.model_validate(dict(attrs))
        except ValidationError as exc:
            raise StoreError(f"{where} has bad sample store attributes: {_problems(exc)}") from None

    @classmethod
    def read(cls, group: Any, where: str | None = None) -> StoreAttrs:
        """The typed attributes of an open zarr ``group`` (see :func:`open_group`)."""
        return cls.from_attrs(dict(group.attrs), where or "the store")

    def to_attrs(self, fields: Iterable[str] | None = None) -> dict[str, Any]:
        """The JSON-able attribute dict to write: every key read or set (or only ``fields``)."""
        out = self.model_dump(mode="json", exclude_unset=True)
        if fields is not None:
            wanted = set(fields)
            unknown = wanted - set(out)
            if unknown:
                raise ValueError(f"not set on these attributes: {sorted(unknown)}")
            out = {k: v for k, v in out.items() if k in wanted}
        return out

    def replace(self, **changes: Any) -> StoreAttrs:
        """A validated copy with ``changes`` (field name -> value; models or plain values)."""
        plain = {k: _plain(v) for k, v in changes.items()}
        unknown = set(plain) - set(type(self).model_fields)
        if unknown:
            raise ValueError(f"StoreAttrs has no field {sorted(unknown)}")
        return type(self).model_validate({**self.to_attrs(), **plain})

    def write(self, group: Any, fields: Iterable[str] | None = None) -> None:
        """Write these attributes (or only ``fields``) into the zarr ``group`` (opened ``"r+"``)."""
        group.attrs.update(self.to_attrs(fields))

    @property
    def shards(self) -> int:
        """Number of shards (``num_shards`` when recorded, else from ``num_samples`` and ``shard_size``)."""
        return self.num_shards if self.num_shards is not None else num_shards_for(self.num_samples,
                                                                                   self.shard_size)

    def intrinsics(self) -> Any:
        """The camera as :class:`shared.geometry.camera.CameraIntrinsics` (StoreError when absent)."""
        from shared.geometry.camera import CameraIntrinsics

        if self.camera is None:
            raise StoreError("the store records no camera")
        return CameraIntrinsics(**self.camera)

    @property
    def generated(self) -> bool:
        """True for a store that ``depthgrasp generate`` (or the service) made: created, with its spec."""
        return self.created and isinstance(self.generator, dict)


def _problems(exc: ValidationError) -> str:
    """The first five problems of a validation error, as ``key: message``."""
    return "; ".join(f"{'.'.join(str(p) for p in e['loc']) or 'attributes'}: {e['msg']}"
                     for e in exc.errors()[:5])


def _plain(value: Any) -> Any:
    if isinstance(value, BaseModel):
        return value.model_dump(mode="json", exclude_unset=True)
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def is_marker_name(name: str) -> bool:
    """True for a file name inside ``shards/`` that the writer makes (``NNNNNN.json`` or its temp file)."""
    return bool(_MARKER_NAME.match(name))


def array_layout(num_samples: int, height: int, width: int, shard_size: int, k_best: int = 1) -> dict:
    """Shape, dtype, chunks and shards of every root array: ``{name: dict(shape, dtype, chunks, shards)}``."""
    n, s = num_samples, shard_size
    inner = math.gcd(DEPTH_INNER_CHUNK, s)
    layout = {
        DEPTH: dict(shape=(n, height, width), dtype="uint16", chunks=(inner, height, width),
                    shards=(s, height, width)),
        GRASP: dict(shape=(n, 6), dtype="float32", chunks=(s, 6), shards=None),
        GRASP_POSE: dict(shape=(n, 4, 4), dtype="float32", chunks=(s, 4, 4), shards=None),
        OBJECT_INDEX: dict(shape=(n,), dtype="int32", chunks=(s,), shards=None),
        OBJECT_POSE: dict(shape=(n, 4, 4), dtype="float32", chunks=(s, 4, 4), shards=None),
        PENALTY: dict(shape=(n,), dtype="float32", chunks=(s,), shards=None),
    }
    if k_best > 1:
        layout[KBEST_GRASP_POSE] = dict(shape=(n, k_best, 4, 4), dtype="float32", chunks=(s, k_best, 4, 4),
                                        shards=None)
        layout[KBEST_PENALTY] = dict(shape=(n, k_best), dtype="float32", chunks=(s, k_best), shards=None)
    return layout


def depth_compressors():
    """Codecs of the ``depth`` inner chunks (lossless): zstd level 3.

    Measured on rendered samples: as small as blosc-zstd with bit shuffle (about 2.4 KB per 200 x 200
    sample, mostly background zeros) and 2-3 times faster to write.
    """
    from zarr.codecs import ZstdCodec

    return [ZstdCodec(level=3)]


def label_compressors():
    """Codecs of the small label arrays (lossless)."""
    from zarr.codecs import ZstdCodec

    return [ZstdCodec(level=3)]


def encode_depth(depth_m: np.ndarray) -> np.ndarray:
    """Float depth (..., H, W) metres (0 / NaN / inf = invalid) -> uint16 counts of 0.1 mm, 0 = invalid.

    Depths beyond :data:`DEPTH_MAX` or below half a count become 0 (invalid); rounding is to the nearest
    count, so the round trip error is at most 0.05 mm.
    """
    d = np.asarray(depth_m, dtype=np.float64)
    counts = np.rint(np.where(np.isfinite(d), d, 0.0) / DEPTH_UNIT)
    counts = np.where((counts >= 1) & (counts <= 65535), counts, 0)
    return counts.astype(np.uint16)


def decode_depth(counts: np.ndarray) -> np.ndarray:
    """uint16 counts (..., H, W) -> float32 metres, 0 = invalid."""
    return np.multiply(counts, np.float32(DEPTH_UNIT), dtype=np.float32)


def marker_key(shard_index: int) -> str:
    """Key (relative to the store root) of shard ``shard_index``'s completion marker."""
    return f"{MARKER_PREFIX}/{shard_index:06d}.json"


def shard_bounds(shard_index: int, shard_size: int, num_samples: int) -> tuple[int, int]:
    """Sample range ``[start, stop)`` of a shard."""
    start = shard_index * shard_size
    return start, min(start + shard_size, num_samples)


def num_shards_for(num_samples: int, shard_size: int) -> int:
    return -(-num_samples // shard_size)


def open_group(location: Any, mode: Literal["r", "r+"] = "r", consolidated: bool = False) -> Any:
    """The zarr group of the store at ``location`` (a :class:`shared.store.location.StoreLocation`): the one
    place a store's group is opened.

    ``mode``: ``"r"`` (read only), ``"r+"`` (read and write; never ``"w"``: zarr would delete the whole tree).
    ``consolidated``: read the consolidated metadata of a finalized store (readers only; writers and a store
    still being written always read the live metadata).
    """
    import zarr

    if mode not in ("r", "r+"):
        raise ValueError(f"open_group mode must be 'r' or 'r+', got {mode!r}")
    return zarr.open_group(location.zarr_store(read_only=mode == "r"), mode=mode,
                           use_consolidated=None if consolidated and mode == "r" else False)


def open_store(url: str, mode: Literal["r", "r+"] = "r") -> Any:
    """The zarr group of the store at ``url`` (a path or ``s3://`` URL): :func:`open_group` of its parsed
    location, with the consolidated metadata when reading. Prefer :class:`shared.store.reader.SampleStore`
    for reading samples."""
    from shared.store.location import StoreLocation

    return open_group(StoreLocation.parse(url), mode, consolidated=mode == "r")

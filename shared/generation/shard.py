"""One generation task: render, label and write ONE whole shard of an existing store.

:func:`generate_shard` is a plain function of ``(url, shard_index)``, idempotent (a shard with a completion
marker is skipped; a half-written one is rewritten) and deterministic (the shard's random stream derives from
the dataset seed and the shard index only), so the same store comes out whatever the worker count or order.
Per-process caches: loaded objects and their hull vertices, the planned grasps of each store, the renderer.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from shared.errors import StoreError
from shared.generation.planning import object_of, store_object_grasps, store_spec
from shared.generation.spec import DatasetSpec, shard_seed_sequence
from shared.geometry.pose import pose_to_pos_rpy
from shared.progress import Progress, report
from shared.rendering import get_renderer
from shared.rendering.noise import apply_noise
from shared.rendering.views import render_view
from shared.samples.selection import grasps_in_camera, select_k_best
from shared.store import schema
from shared.store.location import StoreLocation
from shared.store.schema import ObjectRecord, StoreAttrs
from shared.store.writer import read_marker, write_shard


@dataclass(frozen=True)
class ShardResult:
    """Summary of one task: samples covered, whether it was already complete, wall and CPU time (s)."""

    shard_index: int
    start: int
    stop: int
    count: int
    skipped: bool
    seconds: float
    digest: str | None = None
    cpu_seconds: float = 0.0

    def to_dict(self) -> dict:
        return asdict(self)


_GRASPS: dict[tuple[str, int], np.ndarray] = {}  # (store url, object index) -> T_obj_gcp (n, 4, 4)
_RENDERERS: dict[tuple, object] = {}


def _object(record: ObjectRecord | Mapping[str, Any]):
    """(ObjectModel, hull vertices) of an ``objects`` attribute record (see ``planning.object_of``)."""
    return object_of(record)


def _renderer(spec: DatasetSpec):
    key = (spec.renderer, spec.camera)
    r = _RENDERERS.get(key)
    if r is None:
        r = _RENDERERS[key] = get_renderer(spec.renderer, spec.camera.intrinsics())
    return r


def _grasps(group, url: str, attrs: StoreAttrs, object_index: int) -> np.ndarray:
    """Grasps of one object: from the store's ``planning`` group, else (planning still running) the cache."""
    key = (url, object_index)
    g = _GRASPS.get(key)
    if g is None:
        if schema.PLANNING_GROUP in group and attrs.planning_complete:
            sub = group[schema.PLANNING_GROUP]
            offsets = np.asarray(sub[schema.PLANNING_OFFSETS][...])
            allg = np.asarray(sub[schema.PLANNING_GRASP_POSE][...])
            for i in range(len(offsets) - 1):
                _GRASPS[(url, i)] = allg[offsets[i] : offsets[i + 1]]
            g = _GRASPS[key]
        else:
            g = _GRASPS[key] = store_object_grasps(attrs, object_index)
    return g


def render_sample(obj, hull: np.ndarray, T_obj_grasps: np.ndarray, spec: DatasetSpec, renderer,
                  rng: np.random.Generator) -> dict:
    """One sample: random pose, depth (H, W) float32 m, label(s). Redraws views with too few pixels."""
    depth, T_cam_obj = render_view(obj, hull, renderer, spec.pose, rng, spec.table)
    depth = apply_noise(depth, spec.noise, rng)
    G = grasps_in_camera(T_cam_obj, T_obj_grasps)
    idx, pen = select_k_best(G, spec.k_best, spec.phi_matrix(), spec.theta, spec.omega)
    return {"depth": depth, "T_cam_obj": T_cam_obj, "T_cam_grasps": G[idx], "penalties": pen}


def generate_shard(url: str | StoreLocation, shard_index: int,
                   progress: Progress | None = None) -> ShardResult:
    """Generate and write shard ``shard_index`` of the store at ``url``; a no-op if it is complete.

    ``progress(done, count)`` (:mod:`shared.progress`, may be None) after each of the shard's ``count``
    samples is rendered.
    """
    t0, c0 = time.perf_counter(), time.process_time()
    location = StoreLocation.of(url)
    try:
        group = schema.open_group(location)
    except Exception as exc:
        raise StoreError(f"cannot open sample store {location.url}: {exc}") from exc
    attrs = StoreAttrs.read(group, location.url)
    if not attrs.created:
        raise StoreError(f"{location.url} is not a created sample store (run create_store first)")
    n, size, num_shards = attrs.num_samples, attrs.shard_size, attrs.shards
    if not 0 <= shard_index < num_shards:
        raise StoreError(f"shard {shard_index} out of range: the store has {num_shards} shards")
    start, stop = schema.shard_bounds(shard_index, size, n)
    marker = read_marker(location, shard_index)
    if marker is not None and marker.get("count") == stop - start:
        return ShardResult(shard_index, start, stop, stop - start, True, time.perf_counter() - t0,
                           marker.get("digest"), time.process_time() - c0)
    spec, objects = store_spec(attrs), attrs.objects
    renderer = _renderer(spec)
    rng = np.random.default_rng(shard_seed_sequence(spec.seed, shard_index))
    count, cam = stop - start, spec.camera
    depth = np.zeros((count, cam.height, cam.width), dtype=np.uint16)
    obj_index = np.zeros(count, dtype=np.int32)
    obj_pose = np.zeros((count, 4, 4), dtype=np.float64)
    grasp_pose = np.zeros((count, spec.k_best, 4, 4), dtype=np.float64)
    penalty = np.full((count, spec.k_best), np.nan, dtype=np.float64)
    for j in range(count):
        oi = (start + j) // spec.samples_per_object
        obj, hull = _object(objects[oi])
        sample = render_sample(obj, hull, _grasps(group, location.url, attrs, oi), spec, renderer, rng)
        depth[j] = schema.encode_depth(sample["depth"])
        obj_index[j] = oi
        obj_pose[j] = sample["T_cam_obj"]
        k = len(sample["penalties"])
        grasp_pose[j, :k] = sample["T_cam_grasps"]
        grasp_pose[j, k:] = np.nan
        penalty[j, :k] = sample["penalties"]
        report(progress, j + 1, count)
    arrays: dict[str, np.ndarray] = {
        schema.DEPTH: depth,
        schema.GRASP: pose_to_pos_rpy(grasp_pose[:, 0]).astype(np.float32),
        schema.GRASP_POSE: grasp_pose[:, 0].astype(np.float32),
        schema.OBJECT_INDEX: obj_index,
        schema.OBJECT_POSE: obj_pose.astype(np.float32),
        schema.PENALTY: penalty[:, 0].astype(np.float32),
    }
    if spec.k_best > 1:
        arrays[schema.KBEST_GRASP_POSE] = grasp_pose.astype(np.float32)
        arrays[schema.KBEST_PENALTY] = penalty.astype(np.float32)
    marker = write_shard(location, shard_index, arrays)
    return ShardResult(shard_index, start, stop, count, False, time.perf_counter() - t0, marker["digest"],
                       time.process_time() - c0)

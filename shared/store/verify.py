"""Checking a sample store end to end: completion, counts, shapes, digests and that every label decodes."""

from __future__ import annotations

import os
from collections.abc import Collection
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass, field

import numpy as np

from shared.errors import DepthgraspError
from shared.geometry.pose import not_rigid, pos_rpy_to_pose, pose_to_pos_rpy
from shared.store import schema
from shared.store.location import StoreLocation
from shared.store.writer import shard_digest

_RIGID_TOL = 1e-4


@dataclass
class VerifyReport:
    """Outcome of :func:`verify_store`; ``ok`` is False when ``problems`` is not empty."""

    url: str
    num_samples: int = 0
    num_shards: int = 0
    complete_shards: int = 0
    verified_samples: int = 0
    problems: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.problems

    def to_dict(self) -> dict:
        return {**asdict(self), "ok": self.ok}


def _rigid_problems(T: np.ndarray, what: str, start: int) -> list[str]:
    """At most five problems for the samples of ``T`` (n, 4, 4) that are not rigid transforms.

    Strict mode of :func:`not_rigid`: max |R^T R - I| <= ``_RIGID_TOL`` and a last row of exactly 0 0 0 1.
    """
    bad = not_rigid(T, _RIGID_TOL, rtol=0.0, row_atol=0.0)
    return [f"sample {start + i}: {what} is not a rigid transform" for i in np.nonzero(bad)[0][:5]]


def check_shard_arrays(data: dict, start: int, num_objects: int, camera_shape: tuple[int, int]) -> list[str]:
    """Problems of one shard's arrays (storage dtypes, depth raw uint16); sample numbers are global."""
    problems = []
    n = len(data[schema.PENALTY])
    for name in schema.REQUIRED_ARRAYS:
        if len(data[name]) != n:
            problems.append(f"{name} has {len(data[name])} samples in this shard, expected {n}")
    if data[schema.DEPTH].shape[1:] != camera_shape:
        problems.append(f"depth images are {data[schema.DEPTH].shape[1:]}, camera is {camera_shape}")
    empty = np.nonzero(~np.any(data[schema.DEPTH] > 0, axis=(1, 2)))[0]
    problems += [f"sample {start + i}: depth image has no valid pixel" for i in empty[:5]]
    gp = np.asarray(data[schema.GRASP_POSE], dtype=np.float64)
    problems += _rigid_problems(gp, "grasp_pose", start)
    problems += _rigid_problems(data[schema.OBJECT_POSE], "object_pose", start)
    g = np.asarray(data[schema.GRASP], dtype=np.float64)
    if not np.all(np.isfinite(g)):
        problems.append("grasp has non-finite values")
    elif not problems:
        back = pose_to_pos_rpy(gp)
        pos_err = np.abs(back[:, :3] - g[:, :3]).max(axis=1)
        ang = back[:, 3:] - g[:, 3:]
        ang_err = np.abs((ang + np.pi) % (2 * np.pi) - np.pi).max(axis=1)
        # rpy is ambiguous at pitch = +-90 deg: compare the poses they decode to instead
        mat_err = np.abs(pos_rpy_to_pose(g)[:, :3, :3] - gp[:, :3, :3]).max(axis=(1, 2))
        bad = np.nonzero((pos_err > 1e-5) | ((ang_err > 1e-3) & (mat_err > 1e-3)))[0]
        problems += [f"sample {start + i}: grasp does not match grasp_pose" for i in bad[:5]]
    oi = np.asarray(data[schema.OBJECT_INDEX])
    bad = np.nonzero((oi < 0) | (oi >= num_objects))[0]
    problems += [f"sample {start + i}: object_index {oi[i]} out of range" for i in bad[:5]]
    pen = np.asarray(data[schema.PENALTY])
    bad = np.nonzero(~np.isfinite(pen) | (pen < 0))[0]
    problems += [f"sample {start + i}: penalty {pen[i]} is not a finite non-negative number" for i in bad[:5]]
    return problems


def verify_store(url: str | StoreLocation, expect_samples: int | None = None, threads: int | None = None,
                 checked: Collection[int] = ()) -> VerifyReport:
    """Verify every shard of the store at ``url``; never raises for a bad store (problems are reported).

    ``threads``: shards checked at once (None: one per core, at most 8). ``checked``: shards that
    :func:`verify_shard` passed after they were written (the generation service's render tasks do it, in
    parallel with the rendering of other shards): of those only the marker is read again here.
    """
    from shared.store.reader import SampleStore

    report = VerifyReport(url=getattr(url, "url", str(url)))
    try:
        store = SampleStore(url)
    except DepthgraspError as exc:
        report.problems.append(exc.message)
        return report
    report.url = store.url
    a = store.attrs
    for key in schema.ATTR_KEYS:
        if key not in a:
            report.problems.append(f"attribute {key!r} is missing")
    report.num_samples, report.num_shards = store.num_samples, store.num_shards
    n = store.num_samples
    cam = store.camera
    for name in schema.REQUIRED_ARRAYS:
        arr = store.array(name)
        layout = schema.array_layout(n, cam.height, cam.width, store.shard_size)[name]
        if tuple(arr.shape) != tuple(layout["shape"]):
            report.problems.append(f"array {name} has shape {tuple(arr.shape)}, expected {layout['shape']}")
        if str(arr.dtype) != layout["dtype"]:
            report.problems.append(f"array {name} has dtype {arr.dtype}, expected {layout['dtype']}")
    if report.problems:
        return report
    done = set(store.completed_shards())
    report.complete_shards = len(done)

    def check(i: int) -> tuple[list[str], int]:
        start, stop = store.shard_bounds(i)
        if i not in done:
            return [f"shard {i} (samples {start}-{stop - 1}) is incomplete: no completion marker"], 0
        if i in checked:
            problems = _marker_problems(store, i)
        else:
            problems = verify_shard(store, i)
        return [f"shard {i}: {p}" for p in problems], 0 if problems else stop - start

    # shards in parallel threads (decoding, CRC and the numpy checks release the GIL), reported in order
    with ThreadPoolExecutor(max_workers=max(1, min(threads or os.cpu_count() or 1, 8))) as pool:
        for problems, verified in pool.map(check, range(store.num_shards)):
            report.problems += problems
            report.verified_samples += verified
    if expect_samples is not None and report.verified_samples != expect_samples:
        report.problems.append(f"{report.verified_samples} samples verified, expected {expect_samples}")
    return report


def verify_shard(store, shard_index: int) -> list[str]:
    """Problems of complete shard ``shard_index`` of ``store`` (a ``SampleStore``): its marker's count, that
    every chunk decodes, the data against the marker's digest, then :func:`check_shard_arrays`."""
    problem, data = _read_checked(store, shard_index)
    if problem is not None or data is None:
        return [problem or "cannot read"]
    cam = store.camera
    return check_shard_arrays(data, store.shard_bounds(shard_index)[0], len(store.objects),
                              (cam.height, cam.width))


def _marker_problems(store, shard_index: int) -> list[str]:
    start, stop = store.shard_bounds(shard_index)
    marker = store.marker(shard_index) or {}
    if marker.get("count") != stop - start or not marker.get("digest"):
        return [f"marker counts {marker.get('count')} samples, expected {stop - start}"]
    return []


def _read_checked(store, shard_index: int) -> tuple[str | None, dict | None]:
    """``(problem, data)`` of a complete shard: its marker count, that it decodes, its digest.

    ``problem`` is None and ``data`` the raw arrays when the shard is intact.
    """
    start, stop = store.shard_bounds(shard_index)
    marker = store.marker(shard_index) or {}
    if marker.get("count") != stop - start:
        return f"marker counts {marker.get('count')} samples, expected {stop - start}", None
    try:
        data = store.read_shard(shard_index, raw_depth=True)
    except Exception as exc:  # a chunk that does not decode (truncated, flipped bytes)
        return f"cannot read: {exc}", None
    if marker.get("digest") and shard_digest(data) != marker["digest"]:
        return "data does not match the digest written with it (corrupted or missing chunk files)", None
    return None, data


def damaged_shards(url: str | StoreLocation, shards: Collection[int] | None = None) -> dict[int, str]:
    """``{shard index: problem}`` of the complete shards of ``url`` (or of ``shards``) that fail their check.

    A complete shard is one with a completion marker; it is damaged when its marker count is wrong, a chunk
    does not decode (truncated, flipped) or the data does not match the marker's digest (a chunk file
    deleted reads as zeros). Reads every checked shard once (about as long as one pass of training).
    """
    from shared.store.reader import SampleStore

    store = SampleStore(url)
    done = set(store.completed_shards())
    wanted = sorted(done if shards is None else done & {int(i) for i in shards})
    out = {}
    for i in wanted:
        problem, _ = _read_checked(store, i)
        if problem is not None:
            out[i] = problem
    return out


def invalidate_damaged_shards(url: str | StoreLocation) -> dict[int, str]:
    """Delete the completion markers of the damaged shards of ``url`` so that a rerun regenerates them.

    Returns ``{shard index: problem}`` of the shards invalidated (empty for an intact store or no store).
    """
    from shared.store.writer import remove_marker

    location = StoreLocation.of(url)
    if not location.exists():
        return {}
    damaged = damaged_shards(location)
    for i in damaged:
        remove_marker(location, i)
    return damaged

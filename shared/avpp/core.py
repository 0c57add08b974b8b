"""Approach Vector Post-Processing (paper section III-F).

Every valid depth pixel becomes a small primitive in the camera frame; the open
hand is placed at the inferred grasp ``T_cam_gcp``; while it collides with the
primitives it is moved back along the GCP's negative Z axis (the inverted
approach direction). Two methods:

* ``"iterative"``: the paper's loop, shift by ``step`` metres and re-test until free
  (or ``max_shift`` is passed);
* ``"exact"``: the smallest collision-free shift from the union of per-(point, link)
  collision intervals (see :mod:`shared.avpp.shift`).

Links are tested as their convex hulls (:mod:`shared.avpp.hulls`), a conservative
approximation of the hand's collision meshes.
"""

from __future__ import annotations

import time
import weakref
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from shared.avpp.hulls import Halfspaces, hand_hulls
from shared.avpp.shift import IntervalHull, Primitive, collides_at, smallest_free_shift
from shared.errors import InvalidInput
from shared.geometry.camera import CameraIntrinsics

Method = Literal["exact", "iterative"]
_CLEARANCE = 1e-5  # metres added to an exact boundary shift so the primitives are strictly outside
_EZ = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class AvppConfig:
    """AVPP settings: ``method``, iterative ``step`` and ``max_shift`` (metres), ``primitive`` type."""

    method: Method = "exact"
    step: float = 0.005
    max_shift: float = 0.5
    primitive: Primitive = "cube"
    table_clearance: float = 0.001

    def __post_init__(self) -> None:
        if self.method not in ("exact", "iterative"):
            raise InvalidInput(f"AVPP method must be 'exact' or 'iterative', got {self.method!r}")
        if self.primitive not in ("cube", "sphere"):
            raise InvalidInput(f"AVPP primitive must be 'cube' or 'sphere', got {self.primitive!r}")
        if not (np.isfinite(self.step) and 1e-5 <= self.step <= 0.1):
            raise InvalidInput(f"AVPP step must be between 1e-5 and 0.1 m, got {self.step}")
        if not (np.isfinite(self.max_shift) and 0 < self.max_shift <= 5.0):
            raise InvalidInput(f"AVPP max_shift must be in (0, 5] m, got {self.max_shift}")
        if not (np.isfinite(self.table_clearance) and 0 <= self.table_clearance <= 0.05):
            raise InvalidInput(f"AVPP table_clearance must be in [0, 0.05] m, got {self.table_clearance}")


@dataclass(frozen=True)
class AvppResult:
    """Outcome of AVPP: ``T_cam_gcp`` (4, 4) after the shift, ``shift_m`` metres along -Z_gcp,
    ``applied`` (a shift was needed), ``collision_free`` at the result, ``method``, ``iterations``."""

    method: str
    shift_m: float
    applied: bool
    collision_free: bool
    T_cam_gcp: np.ndarray
    iterations: int = 0
    num_points: int = 0
    elapsed_ms: float = 0.0
    extra: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"method": self.method, "shift_m": self.shift_m, "applied": self.applied,
                "collision_free": self.collision_free, "iterations": self.iterations,
                "obstacles": self.extra.get("obstacles", ["object depth points"]),
                "limited_by": self.extra.get("limited_by"),
                "table_clearance_m": self.extra.get("table_clearance_m"),
                "approach_tilt_deg": self.extra.get("approach_tilt_deg"),
                "reason": self.extra.get("reason")}


def depth_primitives(depth: np.ndarray, camera: CameraIntrinsics) -> tuple[np.ndarray, np.ndarray]:
    """Valid pixels of ``depth`` (H, W) metres -> points (n, 3) float32 camera frame, half-sizes (n,) metres.

    A pixel at depth ``z`` covers ``z / fx`` x ``z / fy`` metres; its primitive's
    half-size is half the larger side. Same points as ``camera.backproject`` (in float32).
    """
    depth = np.asarray(depth)
    if depth.shape != (camera.height, camera.width):
        h, w = depth.shape[:2] if depth.ndim >= 2 else (0, 0)
        raise InvalidInput(f"depth is {w} x {h}, camera is {camera.width} x {camera.height}")
    v, u = np.nonzero(np.isfinite(depth) & (depth > 0))
    z = depth[v, u].astype(np.float32)
    points = np.empty((z.size, 3), np.float32)
    points[:, 0] = (u.astype(np.float32) - np.float32(camera.cx)) * (z / np.float32(camera.fx))
    points[:, 1] = (v.astype(np.float32) - np.float32(camera.cy)) * (z / np.float32(camera.fy))
    points[:, 2] = z
    half = z * np.float32(0.5 / min(camera.fx, camera.fy))
    return points, half


def shifted_pose(T_cam_gcp: np.ndarray, shift: float) -> np.ndarray:
    """``T_cam_gcp`` (4, 4) translated by ``-shift`` metres along its own Z axis."""
    T = np.array(T_cam_gcp, dtype=float)
    T[:3, 3] -= shift * T[:3, 2]
    return T


def placed_hulls(hand, T_cam_gcp: np.ndarray, q: np.ndarray | None = None) -> list[Halfspaces]:
    """Convex hull of every collision shape of ``hand`` (open unless ``q``), GCP at ``T_cam_gcp`` (4, 4)."""
    q = hand.open_config() if q is None else q
    poses = hand.link_poses(np.asarray(T_cam_gcp, dtype=float), q)
    return [hull.transformed(poses[name]) for name, hull in hand_hulls(hand) if name in poses]


_gcp_cache: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def gcp_interval_hulls(hand) -> list[IntervalHull]:
    """The open hand's hulls in its GCP frame, prepared for shifts along -Z (cached per hand)."""
    try:
        cached = _gcp_cache.get(hand)
    except TypeError:
        cached = None
    if cached is None:
        cached = [IntervalHull.build(h, _EZ) for h in placed_hulls(hand, np.eye(4))]
        try:
            _gcp_cache[hand] = cached
        except TypeError:
            pass
    return cached


def table_interval(ihulls: list[IntervalHull], T: np.ndarray, plane: tuple[np.ndarray, float],
                   clearance: float) -> tuple[float, float, float, float]:
    """Shifts ``(lo, hi)`` (metres along -Z_gcp) at which the open hand's hulls reach below
    ``clearance`` above the plane ``normal . p + offset = 0`` (camera frame, normal to the camera's
    side), the hand's lowest height ``h0`` above the plane at shift 0 and ``rate``, the height gained
    per metre of shift: ``(lo, hi, h0, rate)``.

    Exact for the convex hulls: a hull is above a plane when its lowest vertex is. Moving by ``s``
    changes every height by ``-s (normal . z_gcp)``, so the collision set is one interval: ``(-inf,
    s0)`` when backing off raises the hand, ``(s0, inf)`` when it lowers it, all or nothing when level.
    """
    normal, offset = np.asarray(plane[0], dtype=float), float(plane[1])
    R, t = T[:3, :3], T[:3, 3]
    verts = np.concatenate([ih.hull.vertices for ih in ihulls])  # GCP frame
    h0 = float((verts @ (R.T @ normal)).min() + normal @ t + offset)
    rate = -float(normal @ R[:, 2])  # d height / d shift
    gap = h0 - clearance
    if abs(rate) < 1e-9:
        return (-np.inf, np.inf, h0, 0.0) if gap < 0 else (0.0, 0.0, h0, 0.0)
    s0 = -gap / rate
    return (-np.inf, s0, h0, rate) if rate > 0 else (s0, np.inf, h0, rate)


def avpp(
    hand,
    T_cam_gcp: np.ndarray,
    points: np.ndarray,
    method: Method = "exact",
    step: float = 0.005,
    half_sizes: float | np.ndarray = 0.0,
    config: AvppConfig | None = None,
    plane: tuple[np.ndarray, float] | None = None,
) -> AvppResult:
    """Move the open ``hand`` back from ``T_cam_gcp`` (4, 4, camera frame, metres) until free.

    ``points`` (n, 3) camera frame metres, ``half_sizes`` scalar or (n,) metres (the
    primitive half-size, see :func:`depth_primitives`; cubes are axis-aligned in the
    camera frame). ``config`` overrides ``method`` and ``step`` when given. The work is
    done in the GCP frame, where the shift direction is -Z and the hand's hulls are fixed.
    ``plane``: ``(normal (3,), offset)`` of a support plane ``normal . p + offset = 0`` (camera
    frame, normal towards the camera): an obstacle too; the hand must stay ``config.table_clearance``
    above it (:func:`table_interval`). ``collision_free`` is False when no shift up to
    ``config.max_shift`` frees the hand; ``extra["reason"]`` then says why.
    """
    t0 = time.perf_counter()
    cfg = config or AvppConfig(method=method, step=step)
    T = np.asarray(T_cam_gcp, dtype=float)
    if T.shape != (4, 4) or not np.isfinite(T).all():
        raise InvalidInput("grasp pose must be a finite 4 x 4 matrix")
    R = T[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-6):
        raise InvalidInput("grasp pose rotation must be orthonormal")
    points = np.asarray(points)
    if points.dtype not in (np.float32, np.float64):
        points = points.astype(np.float64)
    points = points.reshape(-1, 3)
    half = np.broadcast_to(np.asarray(half_sizes, dtype=np.float32), (points.shape[0],))
    ihulls = gcp_interval_hulls(hand)
    reach_factor = np.float32(np.sqrt(3.0) if cfg.primitive == "cube" else 1.0)
    Rf = R.astype(np.float32)
    tf = T[:3, 3].astype(np.float32)
    pts = points.astype(np.float32, copy=False)
    # broad phase 1: only points not beyond the hand's top along the GCP's Z can ever touch it
    z_top = max(float(ih.hi_xyz[2]) for ih in ihulls)
    z_gcp = (pts[:, 0] - tf[0]) * Rf[0, 2] + (pts[:, 1] - tf[1]) * Rf[1, 2] + (pts[:, 2] - tf[2]) * Rf[2, 2]
    near = np.flatnonzero(z_gcp <= z_top + half * reach_factor)
    d = pts[near] - tf
    half = half[near]
    # (m, 3) GCP frame: d @ R written out (no BLAS call for a 3 x 3 product)
    p_gcp = d[:, 0:1] * Rf[0] + d[:, 1:2] * Rf[1] + d[:, 2:3] * Rf[2]
    reach = half * reach_factor
    subsets = []
    for ih in ihulls:
        idx = ih.candidates(p_gcp, reach)
        subsets.append((ih, p_gcp[idx], half[idx]))

    table = None if plane is None else table_interval(ihulls, T, plane, cfg.table_clearance)
    if cfg.method == "exact":
        los, his = [], []
        for ih, pts, hs in subsets:
            lo, hi = ih.intervals(pts, hs, cfg.primitive, R)
            los.append(lo)
            his.append(hi)
        points_need = smallest_free_shift(np.concatenate(los).astype(float),
                                          np.concatenate(his).astype(float))
        if table is not None:
            los.append(np.array([table[0]]))
            his.append(np.array([table[1]]))
        lo = np.concatenate(los).astype(float)
        hi = np.concatenate(his).astype(float)
        initial = bool(((lo < 0) & (hi > 0)).any())
        shift = smallest_free_shift(lo, hi)
        if shift > 0:
            shift += _CLEARANCE
        free, iterations = bool(np.isfinite(shift) and shift <= cfg.max_shift), 0
    else:
        shift, iterations, free, initial = 0.0, 0, False, False

        def under_table(s: float) -> bool:
            return table is not None and table[0] < s < table[1]

        while True:
            hit = under_table(shift) or any(
                collides_at([ih.hull], p, s, _EZ, shift, cfg.primitive, R) for ih, p, s in subsets)
            if iterations == 0:
                initial = hit
            if not hit:
                free = True
                break
            if shift + cfg.step > cfg.max_shift + 1e-12:
                break
            iterations += 1
            shift = iterations * cfg.step
        points_need = 0.0
        if table is not None and shift > 0:
            pairs = [ih.intervals(p, s, cfg.primitive, R) for ih, p, s in subsets]
            los, his = [a for a, _ in pairs], [b for _, b in pairs]
            points_need = smallest_free_shift(np.concatenate(los).astype(float),
                                              np.concatenate(his).astype(float))
    extra = _explain(cfg, table, free, shift, points_need)
    if not np.isfinite(shift):
        shift = 0.0
    return AvppResult(
        method=cfg.method,
        shift_m=float(shift),
        applied=bool(initial),
        collision_free=bool(free),
        T_cam_gcp=shifted_pose(T, shift),
        iterations=iterations,
        num_points=int(points.shape[0]),
        elapsed_ms=(time.perf_counter() - t0) * 1e3,
        extra=extra,
    )


def _explain(cfg: AvppConfig, table, free: bool, shift: float, points_need: float) -> dict:
    """What AVPP resolved: its obstacles, which one set the shift (``points_need``: the shift the
    depth points alone need), the table clearance at the result, and a failure reason."""
    extra: dict = {"obstacles": ["object depth points"] + (["support plane"] if table is not None else []),
                   "points_shift_m": float(points_need)}
    table_need = 0.0
    if table is not None:
        lo, hi, h0, rate = table
        table_need = hi if lo <= 0 < hi else 0.0
        if np.isfinite(shift):
            extra["table_clearance_m"] = float(h0 + shift * rate)
    if not free:
        if not np.isfinite(shift) and table is not None and table[3] < 0:
            extra["reason"] = ("the open hand reaches into the support plane and backing off along the "
                               "approach axis only lowers it (the grasp approaches from below the table)")
        elif not np.isfinite(shift):
            extra["reason"] = "the open hand reaches into the support plane at every shift (level approach)"
        else:
            extra["reason"] = (f"no collision-free shift within max_shift {cfg.max_shift} m "
                               f"(the first free one is {shift:.3f} m)")
    tol = (_CLEARANCE if cfg.method == "exact" else cfg.step) + 1e-6
    if shift <= 0 and free:
        extra["limited_by"] = None
    elif not np.isfinite(shift):
        extra["limited_by"] = "support plane"
    elif max(table_need, points_need) < shift - tol:  # each alone would need less: their intervals overlap
        extra["limited_by"] = "object depth points and support plane"
    else:
        extra["limited_by"] = "support plane" if table_need >= points_need else "object depth points"
    return extra

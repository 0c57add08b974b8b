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
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from shared.avpp.hulls import Halfspaces, hand_hulls
from shared.avpp.shift import IntervalHull, Primitive, collides_at, smallest_free_shift
from shared.errors import InvalidInput
from shared.geometry.camera import CameraIntrinsics
from shared.geometry.pose import as_rigid
from shared.typed import ArrayF, ArrayLike, HandLike

Method = Literal["exact", "iterative"]
#: a support plane ``(normal (3,), offset)``: ``normal . p + offset = 0``, camera frame
Plane = tuple[ArrayLike, float]
#: the support plane's collision interval along the shift, ``(lo, hi, h0, rate)``: :func:`table_interval`
TableInterval = tuple[float, float, float, float]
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


#: the obstacles AVPP always avoids, and the support plane when one is given
POINTS, PLANE = "object depth points", "support plane"


@dataclass(frozen=True)
class AvppResult:
    """Outcome of AVPP: ``T_cam_gcp`` (4, 4) after the shift, ``shift_m`` metres along -Z_gcp,
    ``applied`` (a shift was needed), ``collision_free`` at the result, ``method``, ``iterations``.

    What resolved it: ``obstacles`` avoided, ``points_shift_m`` (the shift the depth points alone need),
    ``limited_by`` (the obstacle that set the shift, None without a shift), ``table_clearance_m`` (the
    hand's height above the support plane at the result, None without a plane), ``approach_tilt_deg``
    (set by :func:`shared.avpp.table.avpp_on_table`) and ``reason`` (why it failed, None when free).
    """

    method: str
    shift_m: float
    applied: bool
    collision_free: bool
    T_cam_gcp: ArrayF
    iterations: int = 0
    num_points: int = 0
    elapsed_ms: float = 0.0
    obstacles: tuple[str, ...] = (POINTS,)
    points_shift_m: float = 0.0
    limited_by: str | None = None
    table_clearance_m: float | None = None
    approach_tilt_deg: float | None = None
    reason: str | None = None

    def to_dict(self) -> dict[str, Any]:
        return {"method": self.method, "shift_m": self.shift_m, "applied": self.applied,
                "collision_free": self.collision_free, "iterations": self.iterations,
                "obstacles": list(self.obstacles), "limited_by": self.limited_by,
                "table_clearance_m": self.table_clearance_m, "approach_tilt_deg": self.approach_tilt_deg,
                "reason": self.reason}


def depth_primitives(depth: ArrayLike,
                     camera: CameraIntrinsics) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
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


def shifted_pose(T_cam_gcp: ArrayLike, shift: float) -> ArrayF:
    """``T_cam_gcp`` (4, 4) translated by ``-shift`` metres along its own Z axis."""
    T = np.array(T_cam_gcp, dtype=float)
    T[:3, 3] -= shift * T[:3, 2]
    return T


def placed_hulls(hand: HandLike, T_cam_gcp: ArrayLike, q: ArrayF | None = None) -> list[Halfspaces]:
    """Convex hull of every collision shape of ``hand`` (open unless ``q``), GCP at ``T_cam_gcp`` (4, 4)."""
    q = hand.open_config() if q is None else q
    poses = hand.link_poses(np.asarray(T_cam_gcp, dtype=float), q)
    return [hull.transformed(poses[name]) for name, hull in hand_hulls(hand) if name in poses]


_gcp_cache: weakref.WeakKeyDictionary[Any, list[IntervalHull]] = weakref.WeakKeyDictionary()


def gcp_interval_hulls(hand: HandLike) -> list[IntervalHull]:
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


def table_interval(ihulls: list[IntervalHull], T: ArrayF, plane: Plane, clearance: float) -> TableInterval:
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


#: per hull, the depth points (m, 3) in the GCP frame that may touch it and their half-sizes (m,)
Subsets = list[tuple[IntervalHull, NDArray[np.float32], NDArray[np.float32]]]


@dataclass(frozen=True)
class _Shift:
    """A method's answer: ``shift`` metres (inf: none), whether the hand was ``initial``-ly colliding,
    ``free`` within ``max_shift``, ``iterations`` (iterative), and the shift the points alone need."""

    shift: float
    initial: bool
    free: bool
    iterations: int
    points_need: float


def avpp(
    hand: HandLike,
    T_cam_gcp: ArrayLike,
    points: ArrayLike,
    *,
    half_sizes: float | ArrayLike = 0.0,
    config: AvppConfig | None = None,
    plane: Plane | None = None,
) -> AvppResult:
    """Move the open ``hand`` back from ``T_cam_gcp`` (4, 4, camera frame, metres) until free.

    ``points`` (n, 3) camera frame metres, ``half_sizes`` scalar or (n,) metres (the
    primitive half-size, see :func:`depth_primitives`; cubes are axis-aligned in the
    camera frame). ``config`` (default ``AvppConfig()``) gives the method, step and limits. The work
    is done in the GCP frame, where the shift direction is -Z and the hand's hulls are fixed.
    ``plane``: ``(normal (3,), offset)`` of a support plane ``normal . p + offset = 0`` (camera
    frame, normal towards the camera): an obstacle too; the hand must stay ``config.table_clearance``
    above it (:func:`table_interval`). ``collision_free`` is False when no shift up to
    ``config.max_shift`` frees the hand; ``reason`` then says why.
    """
    t0 = time.perf_counter()
    cfg = config or AvppConfig()
    T = as_rigid_grasp(T_cam_gcp)
    pts, half = _as_primitives(points, half_sizes)
    ihulls = gcp_interval_hulls(hand)
    subsets = near_points(ihulls, T, pts, half, cfg.primitive)
    table = None if plane is None else table_interval(ihulls, T, plane, cfg.table_clearance)
    found = (exact_shift if cfg.method == "exact" else iterative_shift)(subsets, T[:3, :3], table, cfg)
    shift = found.shift if np.isfinite(found.shift) else 0.0
    return AvppResult(
        method=cfg.method,
        shift_m=float(shift),
        applied=found.initial,
        collision_free=found.free,
        T_cam_gcp=shifted_pose(T, shift),
        iterations=found.iterations,
        num_points=int(pts.shape[0]),
        elapsed_ms=(time.perf_counter() - t0) * 1e3,
        **_explain(cfg, table, found),
    )


def as_rigid_grasp(T_cam_gcp: ArrayLike) -> ArrayF:
    """The grasp pose as a (4, 4) float rigid transform, else ``InvalidInput``."""
    return as_rigid(T_cam_gcp, "grasp pose", atol=1e-6)


def _as_primitives(points: ArrayLike,
                   half_sizes: float | ArrayLike) -> tuple[NDArray[Any], NDArray[np.float32]]:
    """``points`` as (n, 3) float (float32 kept) and ``half_sizes`` broadcast to (n,) float32."""
    pts = np.asarray(points)
    if pts.dtype not in (np.float32, np.float64):
        pts = pts.astype(np.float64)
    pts = pts.reshape(-1, 3)
    return pts, np.broadcast_to(np.asarray(half_sizes, dtype=np.float32), (pts.shape[0],))


def near_points(ihulls: list[IntervalHull], T: ArrayF, points: NDArray[Any], half: NDArray[np.float32],
                primitive: Primitive) -> Subsets:
    """Broad phase, in float32: per hull, the points (moved into the GCP frame) that a shift along -Z
    can bring into it."""
    reach_factor = np.float32(np.sqrt(3.0) if primitive == "cube" else 1.0)
    Rf = T[:3, :3].astype(np.float32)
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
    subsets: Subsets = []
    for ih in ihulls:
        idx = ih.candidates(p_gcp, reach)
        subsets.append((ih, p_gcp[idx], half[idx]))
    return subsets


def _points_need(subsets: Subsets, R: ArrayF,
                 primitive: Primitive) -> tuple[list[ArrayF], list[ArrayF], float]:
    """The collision intervals ``(lo, hi)`` of every (point, hull) and the smallest shift freeing them."""
    pairs = [ih.intervals(p, s, primitive, R) for ih, p, s in subsets]
    los, his = [a for a, _ in pairs], [b for _, b in pairs]
    need = smallest_free_shift(np.concatenate(los).astype(float), np.concatenate(his).astype(float))
    return los, his, need


def exact_shift(subsets: Subsets, R: ArrayF, table: TableInterval | None, cfg: AvppConfig) -> _Shift:
    """The smallest collision-free shift from the union of the collision intervals (plus ``_CLEARANCE``)."""
    los, his, points_need = _points_need(subsets, R, cfg.primitive)
    if table is not None:
        los.append(np.array([table[0]]))
        his.append(np.array([table[1]]))
    lo = np.concatenate(los).astype(float)
    hi = np.concatenate(his).astype(float)
    initial = bool(((lo < 0) & (hi > 0)).any())
    shift = smallest_free_shift(lo, hi)
    if shift > 0:
        shift += _CLEARANCE
    return _Shift(shift, initial, bool(np.isfinite(shift) and shift <= cfg.max_shift), 0, points_need)


def iterative_shift(subsets: Subsets, R: ArrayF, table: TableInterval | None, cfg: AvppConfig) -> _Shift:
    """The paper's loop: shift by ``cfg.step`` and re-test until free or past ``cfg.max_shift``."""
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
        points_need = _points_need(subsets, R, cfg.primitive)[2]
    return _Shift(shift, bool(initial), free, iterations, points_need)


def _explain(cfg: AvppConfig, table: TableInterval | None, found: _Shift) -> dict[str, Any]:
    """What AVPP resolved (the :class:`AvppResult` fields after ``elapsed_ms``): its obstacles, which one
    set the shift, the table clearance at the result, and a failure reason."""
    shift = found.shift
    out: dict[str, Any] = {"obstacles": (POINTS, PLANE) if table is not None else (POINTS,),
                           "points_shift_m": float(found.points_need)}
    if table is not None and np.isfinite(shift):
        out["table_clearance_m"] = float(table[2] + shift * table[3])
    if not found.free:
        out["reason"] = _failure_reason(cfg, table, shift)
    out["limited_by"] = _limited_by(cfg, table, found)
    return out


def _failure_reason(cfg: AvppConfig, table: TableInterval | None, shift: float) -> str:
    if not np.isfinite(shift) and table is not None and table[3] < 0:
        return ("the open hand reaches into the support plane and backing off along the "
                "approach axis only lowers it (the grasp approaches from below the table)")
    if not np.isfinite(shift):
        return "the open hand reaches into the support plane at every shift (level approach)"
    return (f"no collision-free shift within max_shift {cfg.max_shift} m "
            f"(the first free one is {shift:.3f} m)")


def _limited_by(cfg: AvppConfig, table: TableInterval | None, found: _Shift) -> str | None:
    """The obstacle that set the shift (None: no shift was needed)."""
    shift, points_need = found.shift, found.points_need
    table_need = 0.0
    if table is not None:
        lo, hi = table[0], table[1]
        table_need = hi if lo <= 0 < hi else 0.0
    tol = (_CLEARANCE if cfg.method == "exact" else cfg.step) + 1e-6
    if shift <= 0 and found.free:
        return None
    if not np.isfinite(shift):
        return PLANE
    if max(table_need, points_need) < shift - tol:  # each alone would need less: their intervals overlap
        return f"{POINTS} and {PLANE}"
    return PLANE if table_need >= points_need else POINTS

"""Collision intervals of depth primitives against convex links translated along a direction.

Setting: convex polytopes ``P_k = {x : N_k x <= b_k}`` and points ``p_i`` each
carrying a primitive of half-size ``h_i`` (a sphere of radius ``h_i`` or an
axis-aligned cube of half-side ``h_i``; the cube's axes are those of the frame the
points are given in). The hand is translated by ``-s d`` (``d`` unit; ``s >= 0``
metres). Primitive ``i`` overlaps the translated polytope ``k`` when, for every
face ``f``,

    N_f . (p_i + s d) <= b_f + g_if ,  i.e.  s (N_f . d) <= b_f + g_if - N_f . p_i = r_if ,

with the growth ``g_if = h_i k_f``, ``k_f = 1`` (sphere) or ``||N_f||_1`` (cube: its
support along ``N_f``). Growing every face is a conservative superset of the
exact Minkowski sum (it over-approximates around edges and corners), so a shift
found free here is free for the primitives. Each face bounds ``s`` from one side:
faces with ``a_f = N_f . d > 0`` give ``s <= r_if / a_f``, those with ``a_f < 0``
give ``s >= r_if / a_f``, and those parallel to ``d`` hold for every ``s`` or none.
The collision set of the pair is therefore one interval ``(lo_ik, hi_ik)``, and
the smallest collision-free shift is the smallest ``s >= 0`` outside the union of
all intervals: sort by ``lo``, sweep while ``lo`` is below the running maximum of
``hi``.

For speed, ``r_if / a_f`` is one matrix product ``[p_i, h_i, 1] @ M_k`` (float32)
with a per-hull matrix ``M_k`` (5, F) built once (:class:`IntervalHull`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from shared.avpp.hulls import Halfspaces

Primitive = Literal["cube", "sphere"]
_PARALLEL_EPS = 1e-9


def growth_factor(normals: np.ndarray, primitive: Primitive, R_cube: np.ndarray | None = None) -> np.ndarray:
    """``k_f`` (F,): face growth per unit primitive half-size.

    1 for spheres; ``||R_cube N_f||_1`` for cubes whose axes are the columns of ``R_cube^T``
    (``R_cube`` (3, 3) rotates the points' frame into the cubes' frame; None = same frame).
    """
    if primitive == "sphere":
        return np.ones(normals.shape[0])
    n = normals if R_cube is None else normals @ np.asarray(R_cube, dtype=float).T
    return np.abs(n).sum(axis=1)


@dataclass(frozen=True)
class IntervalHull:
    """A polytope prepared for interval queries along ``direction`` (3,).

    ``matrix`` (5, F) float32 maps ``[x, y, z, h, 1]`` to ``r_f / a_f`` (``r_f`` for parallel faces)
    for spheres (growth row = ``1 / a_f``; :meth:`matrix_for` swaps in the cube growth);
    ``upper`` / ``lower`` / ``parallel`` (F,) bool split the faces by the sign of ``a_f``;
    ``lo_xyz``, ``hi_xyz`` (3,) bound the polytope's vertices (broad phase).
    """

    hull: Halfspaces
    direction: np.ndarray
    normals: np.ndarray
    scale: np.ndarray
    matrix: np.ndarray
    upper: np.ndarray
    lower: np.ndarray
    parallel: np.ndarray
    lo_xyz: np.ndarray
    hi_xyz: np.ndarray

    @classmethod
    def build(cls, hull: Halfspaces, direction: np.ndarray) -> IntervalHull:
        d = np.asarray(direction, dtype=float)
        a = hull.normals @ d
        upper, lower = a > _PARALLEL_EPS, a < -_PARALLEL_EPS
        parallel = ~(upper | lower)
        scale = np.where(parallel, 1.0, a)
        M = np.vstack([-hull.normals.T / scale, 1.0 / scale, hull.offsets / scale]).astype(np.float32)
        # order the columns upper | lower | parallel so reductions work on contiguous slices
        order = np.concatenate([np.nonzero(upper)[0], np.nonzero(lower)[0], np.nonzero(parallel)[0]])
        n_up, n_lo = int(upper.sum()), int(lower.sum())
        F = len(a)
        up = np.zeros(F, bool)
        up[:n_up] = True
        lo = np.zeros(F, bool)
        lo[n_up:n_up + n_lo] = True
        return cls(hull, d, hull.normals[order], scale[order], np.ascontiguousarray(M[:, order]), up, lo,
                   ~(up | lo), hull.vertices.min(axis=0), hull.vertices.max(axis=0))

    def matrix_for(self, primitive: Primitive, R_cube: np.ndarray | None = None) -> np.ndarray:
        """The (5, F) float32 matrix with the growth row of ``primitive`` (see :func:`growth_factor`)."""
        if primitive == "sphere":
            return self.matrix
        M = self.matrix.copy()
        M[3] = growth_factor(self.normals, "cube", R_cube) / self.scale
        return M

    def candidates(self, points: np.ndarray, reach: np.ndarray | float) -> np.ndarray:
        """Indices of ``points`` (n, 3) that can touch the polytope for some shift ``s >= 0`` (broad phase).

        Requires ``direction`` to be a coordinate axis +Z (the GCP frame): points must lie
        in the grown x-y footprint of the polytope and not beyond its top along Z.
        """
        r = np.asarray(reach, dtype=points.dtype)
        x, y, z = points[:, 0], points[:, 1], points[:, 2]
        keep = (x >= self.lo_xyz[0] - r) & (x <= self.hi_xyz[0] + r)
        keep &= (y >= self.lo_xyz[1] - r) & (y <= self.hi_xyz[1] + r)
        keep &= z <= self.hi_xyz[2] + r
        return np.flatnonzero(keep)

    def intervals(
        self,
        points: np.ndarray,
        half: np.ndarray,
        primitive: Primitive = "cube",
        R_cube: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Non-empty collision intervals ``(lo, hi)`` (metres of shift) of ``points`` (m, 3), half-sizes (m,).

        ``R_cube`` (3, 3): rotation from the points' frame to the cubes' frame (None: the same).
        """
        m = points.shape[0]
        if m == 0:
            return np.empty(0, np.float32), np.empty(0, np.float32)
        MT = self.matrix_for(primitive, R_cube).T  # (F, 5)
        P = np.ascontiguousarray(points, dtype=np.float32).T  # (3, m)
        h = np.asarray(half, dtype=np.float32)
        # Q (F, m) = M^T [x, y, z, h, 1]^T, accumulated in place: no BLAS call (whose worker threads
        # spin and slow the reductions down on a busy 2-core machine) and contiguous row reductions.
        Q = MT[:, 0:1] * P[0]
        Q += MT[:, 1:2] * P[1]
        Q += MT[:, 2:3] * P[2]
        Q += MT[:, 3:4] * h
        Q += MT[:, 4:5]
        n_up, n_lo = int(self.upper.sum()), int(self.lower.sum())
        hi = Q[:n_up].min(axis=0) if n_up else np.full(m, np.inf, np.float32)
        lo = Q[n_up:n_up + n_lo].max(axis=0) if n_lo else np.full(m, -np.inf, np.float32)
        ok = lo < hi
        if n_up + n_lo < Q.shape[0]:
            ok &= (Q[n_up + n_lo:] >= 0).all(axis=0)
        return lo[ok], hi[ok]


def hull_intervals(
    hull: Halfspaces,
    points: np.ndarray,
    half: np.ndarray,
    direction: np.ndarray,
    primitive: Primitive = "cube",
) -> tuple[np.ndarray, np.ndarray]:
    """Collision intervals ``(lo, hi)`` of shifts for each of ``points`` (m, 3); empty ones dropped."""
    return IntervalHull.build(hull, direction).intervals(points, np.asarray(half, dtype=float), primitive)


def smallest_free_shift(lo: np.ndarray, hi: np.ndarray) -> float:
    """Smallest ``s >= 0`` outside every open interval ``(lo_j, hi_j)``; 0 when there are none."""
    keep = hi > 0
    lo, hi = lo[keep], hi[keep]
    if lo.size == 0:
        return 0.0
    order = np.argsort(lo, kind="stable")
    lo, hi = lo[order], hi[order]
    reach = np.maximum(np.maximum.accumulate(hi), 0.0)
    before = np.concatenate([[0.0], reach[:-1]])
    gap = np.nonzero(lo >= before)[0]
    return float(before[gap[0]]) if gap.size else float(reach[-1])


def collides_at(
    hulls: list[Halfspaces],
    points: np.ndarray,
    half: np.ndarray,
    direction: np.ndarray,
    shift: float,
    primitive: Primitive = "cube",
    R_cube: np.ndarray | None = None,
) -> bool:
    """True when some primitive overlaps some hull translated by ``-shift * direction``.

    A direct point-in-polytope test (the hull is moved, then every face checked).
    """
    P = np.ascontiguousarray(points, dtype=np.float32).T  # (3, m)
    h = np.broadcast_to(np.asarray(half, dtype=np.float32), (P.shape[1],))
    for hull in hulls:
        N = hull.normals.astype(np.float32)
        offsets = (hull.offsets - shift * (hull.normals @ direction)).astype(np.float32)
        k = growth_factor(hull.normals, primitive, R_cube).astype(np.float32)
        # r (F, m) = b_f + h_i k_f - N_f . p_i, accumulated elementwise (no BLAS threads)
        r = offsets[:, None] + k[:, None] * h
        r -= N[:, 0:1] * P[0]
        r -= N[:, 1:2] * P[1]
        r -= N[:, 2:3] * P[2]
        if (r > 0).all(axis=0).any():
            return True
    return False

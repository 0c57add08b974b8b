"""Vectorised ray casts and point queries against an object mesh, for hand closing and contacts.

trimesh's ray intersector without embree costs ~60 microseconds per ray; contacts need a few dozen
short rays per finger pad, so this module casts them directly: the candidate triangles are those
whose bounding box meets the bounding box of all ray segments (a cheap vectorised filter over
precomputed boxes), then a Moller-Trumbore test of every (ray, candidate) pair.

All coordinates are in the object frame, metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

_CACHE: dict[int, tuple[trimesh.Trimesh, MeshQuery]] = {}
_CACHE_SIZE = 64


@dataclass(frozen=True)
class MeshQuery:
    """Precomputed per-face data of a mesh (F faces, V vertices), object frame.

    ``v0, e1, e2`` (F, 3): first vertex and the two edge vectors; ``lo, hi`` (F, 3): face boxes;
    ``face_normals`` (F, 3) unit outward; ``vertices`` (V, 3) and ``vertex_normals`` (V, 3).
    """

    v0: np.ndarray
    e1: np.ndarray
    e2: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    face_normals: np.ndarray
    vertices: np.ndarray
    vertex_normals: np.ndarray

    @classmethod
    def from_mesh(cls, mesh: trimesh.Trimesh) -> MeshQuery:
        tri = np.asarray(mesh.triangles, dtype=float)
        return cls(
            v0=tri[:, 0].copy(),
            e1=tri[:, 1] - tri[:, 0],
            e2=tri[:, 2] - tri[:, 0],
            lo=tri.min(axis=1),
            hi=tri.max(axis=1),
            face_normals=np.asarray(mesh.face_normals, dtype=float),
            vertices=np.asarray(mesh.vertices, dtype=float),
            vertex_normals=np.asarray(mesh.vertex_normals, dtype=float),
        )

    def faces_in_box(self, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """Indices of faces whose box meets the axis-aligned box ``[lo, hi]`` (3,)."""
        m = (self.hi[:, 0] >= lo[0]) & (self.lo[:, 0] <= hi[0])
        m &= (self.hi[:, 1] >= lo[1]) & (self.lo[:, 1] <= hi[1])
        m &= (self.hi[:, 2] >= lo[2]) & (self.lo[:, 2] <= hi[2])
        return np.flatnonzero(m)


def mesh_query(mesh: trimesh.Trimesh) -> MeshQuery:
    """The :class:`MeshQuery` of ``mesh``, built once per mesh object (kept while the mesh lives here)."""
    key = id(mesh)
    hit = _CACHE.get(key)
    if hit is not None and hit[0] is mesh:
        return hit[1]
    if len(_CACHE) >= _CACHE_SIZE:
        _CACHE.pop(next(iter(_CACHE)))
    query = MeshQuery.from_mesh(mesh)
    _CACHE[key] = (mesh, query)
    return query


def cast_rays(
    query: MeshQuery,
    origins: np.ndarray,
    directions: np.ndarray,
    max_distance: float,
    facing: str = "front",
) -> tuple[np.ndarray, np.ndarray]:
    """First hits of rays against the mesh.

    Parameters
    ----------
    origins : (R, 3) float, metres
    directions : (R, 3) or (3,) float, unit
    max_distance : float, metres; hits farther along the ray are ignored
    facing : "front" (face normal against the ray, i.e. entering the object), "back" (leaving)
        or "any"

    Returns
    -------
    distance : (R,) float, metres along the ray, ``inf`` where nothing is hit
    face : (R,) int, face index of the hit, -1 where nothing is hit
    """
    o = np.asarray(origins, dtype=float).reshape(-1, 3)
    d = np.broadcast_to(np.asarray(directions, dtype=float), o.shape)
    R = len(o)
    dist = np.full(R, np.inf)
    face = np.full(R, -1, dtype=int)
    if R == 0:
        return dist, face
    ends = o + d * max_distance
    lo = np.minimum(o.min(axis=0), ends.min(axis=0)) - 1e-9
    hi = np.maximum(o.max(axis=0), ends.max(axis=0)) + 1e-9
    cand = query.faces_in_box(lo, hi)
    if cand.size == 0:
        return dist, face
    if facing != "any":
        dn = d @ query.face_normals[cand].T  # (R, K)
    chunk = max(1, 200_000 // max(R, 1))
    for start in range(0, cand.size, chunk):
        idx = cand[start : start + chunk]
        v0, e1, e2 = query.v0[idx], query.e1[idx], query.e2[idx]  # (K, 3)
        pvec = np.cross(d[:, None, :], e2[None, :, :])  # (R, K, 3)
        det = np.einsum("kj,rkj->rk", e1, pvec)
        ok = np.abs(det) > 1e-18
        inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
        tvec = o[:, None, :] - v0[None, :, :]
        u = np.einsum("rkj,rkj->rk", tvec, pvec) * inv
        qvec = np.cross(tvec, e1[None, :, :])
        v = np.einsum("rj,rkj->rk", d, qvec) * inv
        t = np.einsum("kj,rkj->rk", e2, qvec) * inv
        hit = ok & (u >= -1e-9) & (v >= -1e-9) & (u + v <= 1 + 1e-9) & (t >= 0) & (t <= max_distance)
        if facing == "front":
            hit &= dn[:, start : start + chunk] < 0
        elif facing == "back":
            hit &= dn[:, start : start + chunk] > 0
        t = np.where(hit, t, np.inf)
        j = np.argmin(t, axis=1)
        tj = t[np.arange(R), j]
        better = tj < dist
        dist[better] = tj[better]
        face[better] = idx[j[better]]
    return dist, face


def points_in_box_frame(
    points: np.ndarray, T_obj_frame: np.ndarray, lo: np.ndarray, hi: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Which ``points`` (n, 3, object frame) lie in the box ``[lo, hi]`` (3,) of frame ``T_obj_frame`` (4, 4).

    Returns ``(indices (k,), local (k, 3))``: the inside points and their coordinates in that frame.
    """
    R, t = T_obj_frame[:3, :3], T_obj_frame[:3, 3]
    # cheap world-box prefilter: the frame box's world AABB
    corners_half = (hi - lo) / 2
    centre = R @ ((hi + lo) / 2) + t
    ext = np.abs(R) @ corners_half
    P = points
    m = np.all((P >= centre - ext) & (P <= centre + ext), axis=1)
    idx = np.flatnonzero(m)
    if idx.size == 0:
        return idx, np.zeros((0, 3))
    local = (P[idx] - t) @ R
    inside = np.all((local >= lo) & (local <= hi), axis=1)
    return idx[inside], local[inside]

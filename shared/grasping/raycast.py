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


class CellIndex:
    """Uniform grid over items (faces or vertices) keyed by a reference point, for box queries.

    Each item goes into the cell of its reference point; a box query visits the cells of the box
    inflated by ``pad`` (the largest item half-extent), so it returns a superset of the items whose
    boxes meet the query box.
    """

    def __init__(self, points: np.ndarray, pad: float, cells: int = 24):
        self.lo = points.min(axis=0) - 1e-9
        span = np.maximum(points.max(axis=0) + 1e-9 - self.lo, 1e-9)
        self.size = float(span.max()) / cells
        self.shape = np.maximum(np.ceil(span / self.size).astype(int), 1)
        self.pad = float(pad)
        ijk = np.minimum(((points - self.lo) / self.size).astype(int), self.shape - 1)
        cell = np.ravel_multi_index(ijk.T, self.shape)
        self.order = np.argsort(cell, kind="stable")
        counts = np.bincount(cell, minlength=int(np.prod(self.shape)))
        self.start = np.concatenate([[0], np.cumsum(counts)])

    def candidates(self, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """Item indices in the cells meeting the box ``[lo, hi]`` (3,) inflated by ``pad``."""
        a = np.floor((lo - self.pad - self.lo) / self.size).astype(int)
        b = np.floor((hi + self.pad - self.lo) / self.size).astype(int)
        a = np.maximum(a, 0)
        b = np.minimum(b, self.shape - 1)
        if np.any(b < a):
            return np.zeros(0, dtype=int)
        i, j = np.meshgrid(np.arange(a[0], b[0] + 1), np.arange(a[1], b[1] + 1), indexing="ij")
        base = np.ravel_multi_index((i.ravel(), j.ravel(), np.full(i.size, a[2])), self.shape)
        first = self.start[base]
        last = self.start[base + (b[2] - a[2]) + 1]  # the k-run of one (i, j) column is contiguous
        lengths = last - first
        total = int(lengths.sum())
        if total == 0:
            return np.zeros(0, dtype=int)
        offsets = np.repeat(first - np.concatenate([[0], np.cumsum(lengths)[:-1]]), lengths)
        return self.order[np.arange(total) + offsets]


@dataclass(frozen=True)
class MeshQuery:
    """Precomputed per-face data of a mesh (F faces, V vertices), object frame.

    ``v0, e1, e2`` (F, 3): first vertex and the two edge vectors; ``lo, hi`` (F, 3): face boxes;
    ``face_normals`` (F, 3) unit outward; ``vertices`` (V, 3) and ``vertex_normals`` (V, 3);
    ``face_index`` / ``vertex_index``: grids for box queries.
    """

    v0: np.ndarray
    e1: np.ndarray
    e2: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    face_normals: np.ndarray
    vertices: np.ndarray
    vertex_normals: np.ndarray
    face_index: CellIndex
    vertex_index: CellIndex

    @classmethod
    def from_mesh(cls, mesh: trimesh.Trimesh) -> MeshQuery:
        tri = np.asarray(mesh.triangles, dtype=float)
        lo, hi = tri.min(axis=1), tri.max(axis=1)
        centre = 0.5 * (lo + hi)
        vertices = np.asarray(mesh.vertices, dtype=float)
        return cls(
            v0=tri[:, 0].copy(),
            e1=tri[:, 1] - tri[:, 0],
            e2=tri[:, 2] - tri[:, 0],
            lo=lo,
            hi=hi,
            face_normals=np.asarray(mesh.face_normals, dtype=float),
            vertices=vertices,
            vertex_normals=np.asarray(mesh.vertex_normals, dtype=float),
            face_index=CellIndex(centre, float((0.5 * (hi - lo)).max())),
            vertex_index=CellIndex(vertices, 0.0),
        )

    def faces_in_box(self, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """Indices of faces whose box meets the axis-aligned box ``[lo, hi]`` (3,)."""
        c = self.face_index.candidates(lo, hi)
        if c.size == 0:
            return c
        flo, fhi = self.lo[c], self.hi[c]
        m = np.all((fhi >= lo) & (flo <= hi), axis=1)
        return c[m]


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
        v0, e1, e2 = query.v0[idx].T, query.e1[idx].T, query.e2[idx].T  # (3, K)
        dx, dy, dz = d[:, 0:1], d[:, 1:2], d[:, 2:3]  # (R, 1)
        # pvec = d x e2, det = e1 . pvec  (R, K), written out: np.cross's axis handling dominates otherwise
        px = dy * e2[2] - dz * e2[1]
        py = dz * e2[0] - dx * e2[2]
        pz = dx * e2[1] - dy * e2[0]
        det = e1[0] * px + e1[1] * py + e1[2] * pz
        ok = np.abs(det) > 1e-18
        inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
        tx, ty, tz = o[:, 0:1] - v0[0], o[:, 1:2] - v0[1], o[:, 2:3] - v0[2]
        u = (tx * px + ty * py + tz * pz) * inv
        qx = ty * e1[2] - tz * e1[1]
        qy = tz * e1[0] - tx * e1[2]
        qz = tx * e1[1] - ty * e1[0]
        v = (dx * qx + dy * qy + dz * qz) * inv
        t = (e2[0] * qx + e2[1] * qy + e2[2] * qz) * inv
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


def cast_ray(
    query: MeshQuery,
    origin: np.ndarray,
    direction: np.ndarray,
    max_distance: float,
    facing: str = "front",
    segment: float = 0.02,
) -> tuple[float, int]:
    """First hit ``(distance, face)`` of one ray, cast in segments of ``segment`` metres so each
    segment's candidate box stays small (``(inf, -1)`` when nothing is hit)."""
    o = np.asarray(origin, dtype=float).reshape(1, 3)
    d = np.asarray(direction, dtype=float)
    start = 0.0
    while start < max_distance:
        length = min(segment, max_distance - start)
        dist, face = cast_rays(query, o + d * start, d, length, facing)
        if np.isfinite(dist[0]):
            return start + float(dist[0]), int(face[0])
        start += length
    return float("inf"), -1


def points_in_box_frame(
    query: MeshQuery, T_obj_frame: np.ndarray, lo: np.ndarray, hi: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Which mesh vertices lie in the box ``[lo, hi]`` (3,) of frame ``T_obj_frame`` (4, 4).

    Returns ``(indices (k,), local (k, 3))``: the inside vertices and their coordinates in that frame.
    """
    R, t = T_obj_frame[:3, :3], T_obj_frame[:3, 3]
    centre = R @ ((hi + lo) / 2) + t
    ext = np.abs(R) @ ((hi - lo) / 2)
    idx = query.vertex_index.candidates(centre - ext, centre + ext)
    if idx.size == 0:
        return idx, np.zeros((0, 3))
    local = (query.vertices[idx] - t) @ R
    inside = np.all((local >= lo) & (local <= hi), axis=1)
    return idx[inside], local[inside]

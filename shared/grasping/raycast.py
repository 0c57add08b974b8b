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

from shared.grasping.boxcull import copy_box_pairs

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
    ``face_index`` / ``vertex_index``: grids for box queries; ``centre`` (F, 3) face centroids and
    ``radius`` (F,) the largest centroid-corner distance.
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
    centre: np.ndarray
    radius: np.ndarray

    @classmethod
    def from_mesh(cls, mesh: trimesh.Trimesh) -> MeshQuery:
        tri = np.asarray(mesh.triangles, dtype=float)
        lo, hi = tri.min(axis=1), tri.max(axis=1)
        centre = 0.5 * (lo + hi)
        vertices = np.asarray(mesh.vertices, dtype=float)
        centroid = tri.mean(axis=1)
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
            centre=centroid,
            radius=np.linalg.norm(tri - centroid[:, None], axis=2).max(axis=1),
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


def dot3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a . b`` over the last axis (broadcast), written out so every element is computed with the
    same arithmetic whatever the array shapes (batched and one-by-one results agree bit for bit)."""
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1] + a[..., 2] * b[..., 2]


def to_frame(points: np.ndarray, R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Coordinates ``R^T (p - t)`` (..., 3) of ``points`` (..., 3) in the frame with rotation ``R``
    (..., 3, 3) and origin ``t`` (..., 3) (broadcast; elementwise arithmetic as :func:`dot3`)."""
    d = points - t
    return d[..., 0:1] * R[..., 0, :] + d[..., 1:2] * R[..., 1, :] + d[..., 2:3] * R[..., 2, :]


def facing_mask(d: np.ndarray, normals: np.ndarray, facing: str) -> np.ndarray | bool:
    """Which (ray direction ``d`` (..., 3), face normal (..., 3)) pairs count for ``facing``."""
    if facing == "any":
        return True
    dn = dot3(d, normals)
    return dn < 0 if facing == "front" else dn > 0


def ray_triangle_distance(o, d, v0, e1, e2, max_distance: float) -> np.ndarray:
    """Moller-Trumbore distance along rays ``o + s d`` (..., 3) to triangles ``v0, e1, e2`` (..., 3)
    (broadcast), ``inf`` where the segment ``[0, max_distance]`` misses. Elementwise arithmetic, so a
    (ray, triangle) pair gets the same bits whatever batch it is computed in."""
    dx, dy, dz = d[..., 0], d[..., 1], d[..., 2]
    ax, ay, az = e1[..., 0], e1[..., 1], e1[..., 2]
    bx, by, bz = e2[..., 0], e2[..., 1], e2[..., 2]
    # pvec = d x e2, det = e1 . pvec, written out: np.cross's axis handling dominates otherwise
    px = dy * bz - dz * by
    py = dz * bx - dx * bz
    pz = dx * by - dy * bx
    det = ax * px + ay * py + az * pz
    ok = np.abs(det) > 1e-18
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    tx, ty, tz = o[..., 0] - v0[..., 0], o[..., 1] - v0[..., 1], o[..., 2] - v0[..., 2]
    u = (tx * px + ty * py + tz * pz) * inv
    qx = ty * az - tz * ay
    qy = tz * ax - tx * az
    qz = tx * ay - ty * ax
    v = (dx * qx + dy * qy + dz * qz) * inv
    t = (bx * qx + by * qy + bz * qz) * inv
    hit = ok & (u >= -1e-9) & (v >= -1e-9) & (u + v <= 1 + 1e-9) & (t >= 0) & (t <= max_distance)
    return np.where(hit, t, np.inf)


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
    cand = np.sort(query.faces_in_box(lo, hi))  # face order: exact ties go to the lowest face index
    if cand.size == 0:
        return dist, face
    chunk = max(1, 200_000 // max(R, 1))
    for start in range(0, cand.size, chunk):
        idx = cand[start : start + chunk]
        t = ray_triangle_distance(
            o[:, None, :], d[:, None, :], query.v0[idx], query.e1[idx], query.e2[idx], max_distance
        )
        t = np.where(facing_mask(d[:, None, :], query.face_normals[idx], facing), t, np.inf)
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
    idx = np.sort(idx)  # vertex order, as the batched variant
    local = to_frame(query.vertices[idx], R, t)
    inside = np.all((local >= lo) & (local <= hi), axis=1)
    return idx[inside], local[inside]


def _union_candidates(index: CellIndex, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Sorted item indices of ``index`` in the cells meeting the union of boxes ``lo, hi`` (G, 3)."""
    return np.sort(index.candidates(lo.min(axis=0), hi.max(axis=0)))


def _extent(corners: tuple[np.ndarray, ...], axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Smallest and largest of ``corner . axis`` over the corners (each (P, 3)), per row (P,)."""
    h = [dot3(c, axis) for c in corners]
    return np.minimum(np.minimum(h[0], h[1]), h[2]), np.maximum(np.maximum(h[0], h[1]), h[2])


def _rays_in_boxes(ab: np.ndarray, gi: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, ...]:
    """(pair, ray) with ray ``r`` of group ``gi[p]`` inside box ``p``: ``lo[p] <= ab[gi[p], r] <= hi[p]``
    (``ab`` (G, R, 2), boxes (P, 2)). The rays of each group are sorted by their first coordinate, a
    ``searchsorted`` finds those in each box's first range, and the candidates are tested exactly."""
    G, R = ab.shape[:2]
    if len(gi) == 0:
        return gi, gi
    a = ab[..., 0]
    order = np.argsort(a, axis=1, kind="stable")
    amin = float(a.min())
    span = float(a.max()) - amin
    width = span + 1.0  # keys of different groups never overlap
    key = (np.arange(G)[:, None] * width + (np.take_along_axis(a, order, axis=1) - amin)).ravel()
    base = gi * width
    start = np.searchsorted(key, base + np.clip(lo[:, 0] - amin, 0.0, span), "left")
    end = np.searchsorted(key, base + np.clip(hi[:, 0] - amin, 0.0, span), "right")
    count = np.maximum(end - start, 0)
    pi = np.repeat(np.arange(len(gi)), count)
    pos = np.arange(int(count.sum())) - np.repeat(np.cumsum(count) - count - start, count)
    ri = order.ravel()[pos]
    x = ab[gi[pi], ri]
    ok = (x[:, 0] >= lo[pi, 0]) & (x[:, 0] <= hi[pi, 0]) & (x[:, 1] >= lo[pi, 1]) & (x[:, 1] <= hi[pi, 1])
    return pi[ok], ri[ok]


def cast_ray_groups(
    query: MeshQuery, origins: np.ndarray, directions: np.ndarray, max_distance: float, facing: str = "front"
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`cast_rays` for ``G`` groups of ``R`` rays at once, each group sharing one direction.

    ``origins`` (G, R, 3) metres, ``directions`` (G, 3) unit (object frame). Returns ``distance``
    (G, R) metres (``inf``: no hit) and ``face`` (G, R) (-1: no hit), equal bit for bit to
    ``cast_rays(query, origins[g], directions[g], max_distance, facing)`` for every group: every
    (ray, triangle) pair is computed by the same :func:`ray_triangle_distance`, and exact ties go to
    the lowest face index in both. Faces are culled per group by their centroid: within the face's
    radius of the box of the group's segments in the ray basis (:func:`copy_box_pairs`), then by the
    face's extent along and across the ray direction, then per ray (all conservative by 1e-7 m).
    """
    o = np.asarray(origins, dtype=float)
    d = np.asarray(directions, dtype=float)
    G, R = o.shape[:2]
    dist = np.full((G, R), np.inf)
    face = np.full((G, R), -1, dtype=int)
    if G == 0 or R == 0:
        return dist, face
    ends = o + d[:, None, :] * max_distance
    lo = np.minimum(o.min(axis=1), ends.min(axis=1)) - 1e-9  # (G, 3), as cast_rays
    hi = np.maximum(o.max(axis=1), ends.max(axis=1)) + 1e-9
    cand = _union_candidates(query.face_index, lo, hi)
    if cand.size == 0:
        return dist, face
    basis, o_l, olo, ohi = _group_frames(o, d, max_distance)
    tol = 1e-7
    gi, fi, tlo, thi = _culled_group_faces(query, cand, d, basis, olo, ohi, tol)
    if gi.size == 0:
        return dist, face
    pi, ri = _rays_in_boxes(o_l[..., :2], gi, tlo, thi)
    if pi.size == 0:
        return dist, face
    g, f = gi[pi], fi[pi]
    dd = d[g]
    t = ray_triangle_distance(o[g, ri], dd, query.v0[f], query.e1[f], query.e2[f], max_distance)
    t = np.where(facing_mask(dd, query.face_normals[f], facing), t, np.inf)
    _keep_nearest(dist, face, g, ri, f, t)
    return dist, face


def _group_frames(o: np.ndarray, d: np.ndarray, max_distance: float):
    """Per group a basis (G, 3, 3) with rows ``a, b, d`` (across, across, along the rays), the origins
    (G, R, 3) in it and the box ``olo``, ``ohi`` (G, 3) of the group's segments in it."""
    a = np.cross(d, np.eye(3)[np.argmin(np.abs(d), axis=1)])
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    basis = np.stack([a, np.cross(d, a), d], axis=1)  # (G, 3, 3) rows a, b, d
    o_l = np.einsum("grj,gij->gri", o, basis)  # (G, R, 3) ray origins in the group basis
    olo, ohi = o_l.min(axis=1), o_l.max(axis=1)
    ohi[:, 2] += max_distance
    return basis, o_l, olo, ohi


def _culled_group_faces(query: MeshQuery, cand: np.ndarray, d: np.ndarray, basis: np.ndarray,
                        olo: np.ndarray, ohi: np.ndarray, tol: float):
    """(group, face) pairs (P,) that may hit, with each face's extent ``tlo``, ``thi`` (P, 2) across its
    group's rays: centroid within its radius of the group's ray box, then the extent along the rays
    (the thinnest), then across them (all conservative by ``tol`` m)."""
    G = len(d)
    gi, ki, _ = copy_box_pairs(
        query.centre[cand], basis, np.zeros((G, 3)), olo - tol, ohi + tol, query.radius[cand] + tol
    )
    if gi.size == 0:
        return gi, cand[ki], np.zeros((0, 2)), np.zeros((0, 2))
    fi = cand[ki]
    v0 = query.v0[fi]
    corners = (v0, v0 + query.e1[fi], v0 + query.e2[fi])
    lo_d, hi_d = _extent(corners, d[gi])  # along the rays first: the thinnest extent
    keep = (hi_d + tol >= olo[gi, 2]) & (lo_d - tol <= ohi[gi, 2])
    gi, fi = gi[keep], fi[keep]
    corners = tuple(c[keep] for c in corners)
    lo_a, hi_a = _extent(corners, basis[gi, 0])  # across the rays
    lo_b, hi_b = _extent(corners, basis[gi, 1])
    tlo = np.stack([lo_a, lo_b], axis=1) - tol
    thi = np.stack([hi_a, hi_b], axis=1) + tol
    keep = np.all((thi >= olo[gi, :2]) & (tlo <= ohi[gi, :2]), axis=1)
    return gi[keep], fi[keep], tlo[keep], thi[keep]


def _keep_nearest(dist: np.ndarray, face: np.ndarray, g: np.ndarray, ri: np.ndarray, f: np.ndarray,
                  t: np.ndarray) -> None:
    """Write into ``dist``, ``face`` (G, R) the nearest finite hit ``t`` of each (group ``g``, ray ``ri``)
    pair, exact ties to the lowest face index ``f``."""
    R = dist.shape[1]
    hit = np.isfinite(t)
    g, ri, f, t = g[hit], ri[hit], f[hit], t[hit]
    key = g * R + ri
    order = np.lexsort((f, t, key))
    key, t, f = key[order], t[order], f[order]
    first = np.ones(len(key), dtype=bool)
    first[1:] = key[1:] != key[:-1]
    dist.reshape(-1)[key[first]] = t[first]
    face.reshape(-1)[key[first]] = f[first]


def points_in_boxes_frame(
    query: MeshQuery, T_obj_frame: np.ndarray, lo: np.ndarray, hi: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`points_in_box_frame` for ``G`` frames ``T_obj_frame`` (G, 4, 4) and one box ``[lo, hi]``.

    Returns ``(group (k,), indices (k,), local (k, 3))`` ordered by group then vertex index; per group
    the same vertices and the same local coordinates (bit for bit) as the one-frame function.
    """
    T = np.asarray(T_obj_frame, dtype=float)
    R, t = T[:, :3, :3], T[:, :3, 3]
    centre = np.einsum("gij,j->gi", R, (hi + lo) / 2) + t
    ext = np.einsum("gij,j->gi", np.abs(R), (hi - lo) / 2) + 1e-9
    cand = _union_candidates(query.vertex_index, centre - ext, centre + ext)
    if cand.size == 0:
        return np.zeros(0, dtype=int), cand, np.zeros((0, 3))
    gi, ki, local = copy_box_pairs(query.vertices[cand], np.swapaxes(R, 1, 2), t, lo, hi)
    order = np.lexsort((ki, gi))  # cand is sorted: group, then vertex order
    return gi[order], cand[ki[order]], local[order]

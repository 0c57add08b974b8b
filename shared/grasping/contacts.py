"""Contacts of a closed hand with an object: points, outward normals and links, object frame.

A finger that touches contributes, per pad of its contact links, the touching area found by rays
cast from a grid on the pad along the pad normal plus the mesh vertices inside the pad's thin
contact prism (gap <= ``contact_distance``). The area is reduced to at most ``max_patch_points``
extreme points (in the pad plane, along the diagonals, then the axes): for a flat patch those are its
polygon corners, whose wrench hull equals the whole patch's. A touching finger with no pad contact
(a finger side or tip touched) gets one contact: the nearest object point to its links (fcl
distance) with that face's normal.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shared.grasping.closing import ClosingResult
from shared.grasping.config import EvalConfig
from shared.grasping.raycast import (
    cast_ray_groups,
    cast_rays,
    dot3,
    mesh_query,
    points_in_box_frame,
    points_in_boxes_frame,
)

_EXTREME_DIRECTIONS = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1], [1, 0], [0, 1], [-1, 0], [0, -1]], float)


@dataclass(frozen=True)
class Contacts:
    """``points`` (n, 3) metres, ``normals`` (n, 3) unit outward object normals, ``links`` (n,) names."""

    points: np.ndarray
    normals: np.ndarray
    links: tuple[str, ...]

    def __len__(self) -> int:
        return len(self.points)

    @classmethod
    def empty(cls) -> Contacts:
        return cls(np.zeros((0, 3)), np.zeros((0, 3)), ())

    def to_list(self) -> list[dict]:
        """JSON-ready ``[{"point": [x, y, z], "normal": [...], "link": name}, ...]``."""
        return [
            {
                "point": [round(float(v), 6) for v in p],
                "normal": [round(float(v), 6) for v in n],
                "link": link,
            }
            for p, n, link in zip(self.points, self.normals, self.links, strict=True)
        ]

    @classmethod
    def from_list(cls, items: list[dict]) -> Contacts:
        if not items:
            return cls.empty()
        return cls(
            np.array([c["point"] for c in items], dtype=float),
            np.array([c["normal"] for c in items], dtype=float),
            tuple(str(c["link"]) for c in items),
        )


def reduce_patch(local_xy: np.ndarray, max_points: int) -> np.ndarray:
    """Indices (<= ``max_points``) of extreme points of a patch given in pad-plane coordinates (k, 2)."""
    if len(local_xy) <= 1:
        return np.arange(len(local_xy))
    centred = local_xy - local_xy.mean(axis=0)
    scores = centred @ _EXTREME_DIRECTIONS[: max(max_points, 1)].T  # (k, m)
    best = np.argmax(scores, axis=0)  # the extreme point of each direction
    far = np.linalg.norm(centred[best], axis=1) > 1e-6
    chosen: list[int] = []
    for i, ok in zip(best.tolist(), far.tolist(), strict=True):
        if ok and i not in chosen:
            chosen.append(i)
        if len(chosen) >= max_points:
            break
    if not chosen:
        chosen = [0]
    return np.array(chosen, dtype=int)


def _pad_rays(T: np.ndarray, size: np.ndarray, config: EvalConfig) -> tuple[np.ndarray, np.ndarray]:
    """Pad-frame ray origins ``local`` (g*g, 3) and object-frame origins (..., g*g, 3) of pads ``T``
    (..., 4, 4) of full extent ``size`` (2,) metres (elementwise ``R @ local + t``)."""
    sx, sy = size / 2
    g = config.pad_grid
    u, v = np.meshgrid(np.linspace(-sx, sx, g), np.linspace(-sy, sy, g))
    local = np.stack([u.ravel(), v.ravel(), np.full(u.size, -config.contact_distance)], axis=1)
    R, t = T[..., None, :3, :3], T[..., None, :3, 3]
    origins = local[:, 0:1] * R[..., :, 0] + local[:, 1:2] * R[..., :, 1] + local[:, 2:3] * R[..., :, 2] + t
    return local, origins


def _prism(size: np.ndarray, config: EvalConfig) -> tuple[np.ndarray, np.ndarray]:
    sx, sy = size / 2
    return np.array([-sx, -sy, -config.contact_distance]), np.array([sx, sy, config.contact_distance])


def _patch(query, z, local, origins, dist, face, idx, vloc, config) -> tuple[np.ndarray, np.ndarray]:
    """One pad's touching area from its ray hits (``dist``, ``face`` (R,)) and prism vertices
    (``idx`` (k,), pad-frame ``vloc`` (k, 3)); pad normal ``z`` (3,): (points (m, 3), normals (m, 3))."""
    hit = np.isfinite(dist)
    pts = [origins[hit] + dist[hit, None] * z]
    nrm = [query.face_normals[face[hit]]]
    xy = [local[hit, :2]]
    if idx.size:
        vn = query.vertex_normals[idx]
        facing = dot3(vn, z) < 0
        pts.append(query.vertices[idx[facing]])
        nrm.append(vn[facing])
        xy.append(vloc[facing, :2])
    points = np.concatenate(pts)
    normals = np.concatenate(nrm)
    if len(points) == 0:
        return points, normals
    keep = reduce_patch(np.concatenate(xy), config.max_patch_points)
    normals = normals[keep]
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    return points[keep], normals


def pad_contacts(query, pad, config: EvalConfig) -> tuple[np.ndarray, np.ndarray]:
    """Touching area of one pad (``shared.hands.Pad``, object frame): (points (k, 3), normals (k, 3))."""
    T = pad.T
    local, origins = _pad_rays(T, pad.size, config)
    z = T[:3, 2]
    dist, face = cast_rays(query, origins, z, 2 * config.contact_distance, facing="front")
    idx, vloc = points_in_box_frame(query, T, *_prism(pad.size, config))
    return _patch(query, z, local, origins, dist, face, idx, vloc, config)


def pad_contacts_batch(query, T: np.ndarray, size: np.ndarray, config: EvalConfig) -> list:
    """:func:`pad_contacts` of ``G`` pads of one size ``size`` (2,) at object-frame poses ``T``
    (G, 4, 4) at once: a list of ``G`` (points (k, 3), normals (k, 3)), bit for bit the same."""
    local, origins = _pad_rays(T, size, config)
    z = T[:, :3, 2]
    dist, face = cast_ray_groups(query, origins, z, 2 * config.contact_distance, facing="front")
    gi, idx, vloc = points_in_boxes_frame(query, T, *_prism(size, config))
    bounds = np.searchsorted(gi, np.arange(len(T) + 1))
    return [
        _patch(query, z[g], local, origins[g], dist[g], face[g], idx[a:b], vloc[a:b], config)
        for g, (a, b) in enumerate(zip(bounds[:-1], bounds[1:], strict=True))
    ]


def _nearest_contact(obj, hand, T, q, links, query) -> tuple[np.ndarray, np.ndarray, str] | None:
    import fcl

    obj_co = obj.collision_object()
    best = None
    request = fcl.DistanceRequest(enable_nearest_points=True)
    for link, co in hand.collision_objects(T, q, links=links):
        result = fcl.DistanceResult()
        d = fcl.distance(co, obj_co, request, result)
        if best is None or d < best[0]:
            best = (d, np.asarray(result.nearest_points[1], dtype=float), int(result.b2), link)
    if best is None or not (0 <= best[2] < len(query.face_normals)):
        return None
    return best[1][None, :], query.face_normals[best[2]][None, :], best[3]


def _gather(obj, hand, T, closing: ClosingResult, pads, patches, query) -> Contacts:
    """Contacts of one closed copy from its ``pads`` and their touching areas ``patches`` (pad index
    -> (points, normals), for the pads of touching fingers), in finger then pad order."""
    point_parts: list[np.ndarray] = []
    normal_parts: list[np.ndarray] = []
    links: list[str] = []
    for k, finger in enumerate(hand.fingers):
        if not closing.touching[k]:
            continue
        found = 0
        for j, pad in enumerate(pads):
            if pad.finger != finger.name:
                continue
            p, n = patches[j]
            point_parts.append(p)
            normal_parts.append(n)
            links.extend([pad.link] * len(p))
            found += len(p)
        if found == 0:
            near = _nearest_contact(
                obj, hand, T, closing.q, list(finger.contact_links) or list(finger.links), query
            )
            if near is not None:
                point_parts.append(near[0])
                normal_parts.append(near[1])
                links.append(near[2])
    if not point_parts:
        return Contacts.empty()
    points, normals = np.concatenate(point_parts), np.concatenate(normal_parts)
    keep = np.linalg.norm(normals, axis=1) > 0.5  # degenerate faces carry zero normals: no contact there
    if not keep.all():
        links = [x for x, k in zip(links, keep, strict=True) if k]
        points, normals = points[keep], normals[keep]
        if not len(points):
            return Contacts.empty()
    return Contacts(points, normals, tuple(links))


def _touching_pads(hand, closing: ClosingResult, pads) -> list[int]:
    touching = {f.name for k, f in enumerate(hand.fingers) if closing.touching[k]}
    return [j for j, pad in enumerate(pads) if pad.finger in touching]


def find_contacts(
    obj, hand, T_obj_gcp: np.ndarray, closing: ClosingResult, config: EvalConfig | None = None
) -> Contacts:
    """Contacts (object frame) of the closed hand described by ``closing`` at ``T_obj_gcp`` (4, 4)."""
    config = config or EvalConfig()
    if not closing.valid or not closing.touching.any():
        return Contacts.empty()
    query = mesh_query(obj.mesh)
    T = np.asarray(T_obj_gcp, dtype=float)
    pads = hand.pads(closing.q, T)
    patches = {j: pad_contacts(query, pads[j], config) for j in _touching_pads(hand, closing, pads)}
    return _gather(obj, hand, T, closing, pads, patches, query)


def find_contacts_batch(
    obj, hand, poses: np.ndarray, closings: list[ClosingResult], config: EvalConfig | None = None
) -> list[Contacts]:
    """:func:`find_contacts` of many closed copies (GCP poses ``poses`` (C, 4, 4), one
    :class:`ClosingResult` each) with the pad ray casts and prism vertex tests of all copies done
    together (:func:`pad_contacts_batch`); the same contacts as copy by copy, bit for bit."""
    config = config or EvalConfig()
    query = mesh_query(obj.mesh)
    poses = np.asarray(poses, dtype=float)
    live = [i for i, c in enumerate(closings) if c.valid and c.touching.any()]
    pads = {i: hand.pads(closings[i].q, poses[i]) for i in live}
    jobs: dict[int, list[int]] = {}
    for i in live:
        for j in _touching_pads(hand, closings[i], pads[i]):
            jobs.setdefault(j, []).append(i)
    patches: dict[int, dict] = {i: {} for i in live}
    for j, copies in jobs.items():
        T = np.stack([pads[i][j].T for i in copies])
        for i, res in zip(copies, pad_contacts_batch(query, T, pads[copies[0]][j].size, config), strict=True):
            patches[i][j] = res
    out = [Contacts.empty()] * len(closings)
    for i in live:
        out[i] = _gather(obj, hand, poses[i], closings[i], pads[i], patches[i], query)
    return out

"""First contact of a translating finger with an object mesh, for many GCP poses at once.

A *linear* finger (a prismatic parallel jaw such as the Panda's) closes by a pure translation: every
collision shape of its links sits at ``S0 @ [I, t * delta]``-like poses, ``S_t = S0 + t * delta`` in
translation (GCP frame, ``delta`` (3,) metres over the whole closing ``t`` in [0, 1]) with a fixed
rotation. For such a finger the closing fraction where it first touches the object can be predicted
without collision tests: in the *motion frame* of a shape (axes ``a, b`` across the motion, ``h``
along it, metres) the finger moves by ``s = t * |delta|`` along ``h``, so

* an object vertex ``p`` first meets a front-facing finger triangle (normal with ``h > 0``) whose
  projection on ``(a, b)`` holds ``p`` at ``s = h_p - h_triangle(a_p, b_p)``;
* a front finger vertex ``v`` first meets an object triangle whose projection holds it at
  ``s = h_triangle(a_v, b_v) - h_v``.

The smallest ``s >= 0`` over both is a real contact; edge-edge contacts are not enumerated, so the
prediction can be late (never early). The pairs are culled without a dense (points x copies) test
(:func:`shared.grasping.boxcull.copy_box_pairs`): a few points of the flat front first bound each
copy's travel (every event is a real contact), the object vertices are then taken only in the boxes
the front triangles sweep up to that travel, and the object faces only along each front vertex's path.
:mod:`shared.grasping.batch_closing` therefore confirms every prediction with the same fcl collision
tests as :func:`shared.grasping.closing.close_hand`.

Frames: object frame = world; poses ``T_obj_gcp`` (C, 4, 4) of C copies.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shared.grasping.boxcull import copy_box_pairs

_EPS = 1e-12
_TOL = 1e-9  # metres: box tests are widened by this, so they never drop a pair the exact test keeps


@dataclass(frozen=True)
class LinearFinger:
    """Finger ``index`` whose shapes (indices ``shapes`` into ``hand.shapes``) translate while it closes.

    S0 : (m, 4, 4) GCP-frame shape poses at ``t = 0`` (the other fingers open)
    delta : (3,) GCP-frame translation of every shape from ``t = 0`` to ``t = 1``, metres
    meshes : the shapes' trimesh meshes (shape frame)
    """

    index: int
    links: tuple[str, ...]
    shapes: tuple[int, ...]
    S0: np.ndarray
    delta: np.ndarray
    meshes: tuple


def _finger_poses(hand, k: int, t: float, sel: list[int]) -> np.ndarray:
    t_vec = np.zeros(hand.num_fingers)
    t_vec[k] = t
    return hand.shape_poses_gcp(hand.config_at(t_vec))[sel]


def linear_fingers(hand) -> list[LinearFinger] | None:
    """The fingers of ``hand`` as :class:`LinearFinger` when every one closes by a pure translation
    (and no finger link carries another of its links, so no link keeps closing after a touch); else
    None (the hand needs the general closing of :func:`shared.grasping.closing.close_hand`)."""
    from shared.grasping.closing import _descendants

    out = []
    for k, finger in enumerate(hand.fingers):
        links = set(finger.links)
        if any(_descendants(hand, link) & links for link in links):
            return None
        sel = [i for i, s in enumerate(hand.shapes) if s.link in links]
        if not sel:
            return None
        S0, S1 = _finger_poses(hand, k, 0.0, sel), _finger_poses(hand, k, 1.0, sel)
        delta = S1[0, :3, 3] - S0[0, :3, 3]
        if np.linalg.norm(delta) < 1e-9:
            return None
        for t in (0.125, 0.5, 0.875):
            St = _finger_poses(hand, k, t, sel)
            if not (
                np.allclose(St[:, :3, :3], S0[:, :3, :3], atol=1e-12)
                and np.allclose(St[:, :3, 3], S0[:, :3, 3] + t * delta, atol=1e-12)
            ):
                return None
        meshes = tuple(hand.shapes[i].mesh for i in sel)
        out.append(LinearFinger(k, tuple(finger.links), tuple(sel), S0, delta, meshes))
    return out


def _motion_basis(m: np.ndarray) -> np.ndarray:
    """Rotation Q (3, 3) whose rows are ``a, b, h`` with ``h = m`` (unit (3,))."""
    helper = np.eye(3)[int(np.argmin(np.abs(m)))]
    a = np.cross(m, helper)
    a /= np.linalg.norm(a)
    return np.stack([a, np.cross(m, a), m])


def _barycentric_2d(tri: np.ndarray, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(u, v, inside)`` of 2-D points ``pts`` (..., 2) in triangles ``tri`` (..., 3, 2) (broadcast)."""
    e1 = tri[..., 1, :] - tri[..., 0, :]
    e2 = tri[..., 2, :] - tri[..., 0, :]
    d = pts - tri[..., 0, :]
    det = e1[..., 0] * e2[..., 1] - e1[..., 1] * e2[..., 0]
    ok = np.abs(det) > _EPS * _EPS
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    u = (d[..., 0] * e2[..., 1] - d[..., 1] * e2[..., 0]) * inv
    v = (e1[..., 0] * d[..., 1] - e1[..., 1] * d[..., 0]) * inv
    tol = 1e-9
    return u, v, ok & (u >= -tol) & (v >= -tol) & (u + v <= 1 + tol)


@dataclass(frozen=True)
class _ShapeFrame:
    """A finger shape in its motion frame: vertices ``V`` (n, 3), front triangles ``front`` (f, 3, 3),
    front vertices ``front_v`` (j, 3), ``probes`` (k, 3) (the centroids of the flat front triangles, see
    :func:`_front_groups`: points of the front surface), rotation ``Q`` (shape ->
    motion frame), travel ``L`` metres."""

    V: np.ndarray
    front: np.ndarray
    front_v: np.ndarray
    probes: np.ndarray
    Q: np.ndarray
    R0: np.ndarray
    t0: np.ndarray
    L: float


def _shape_frame(finger: LinearFinger, j: int) -> _ShapeFrame:
    R0, t0 = finger.S0[j, :3, :3], finger.S0[j, :3, 3]
    L = float(np.linalg.norm(finger.delta))
    Q = _motion_basis(R0.T @ finger.delta / L)
    mesh = finger.meshes[j]
    V = np.asarray(mesh.vertices, dtype=float) @ Q.T
    faces = np.asarray(mesh.faces)
    tri = V[faces]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    is_front = n[:, 2] > 1e-9 * np.linalg.norm(n, axis=1)
    front_v = V[np.unique(faces[is_front])]
    front = tri[is_front]
    h = front[:, :, 2]
    flat = h.max(axis=1) - h.min(axis=1) <= 0.25 * (h.max() - h.min()) if len(front) else np.zeros(0, bool)
    probes = front[flat].mean(axis=1)
    return _ShapeFrame(V, front, front_v, probes, Q, R0, t0, L)


def _copy_transforms(sf: _ShapeFrame, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per copy ``M`` (C, 3, 3) and ``o`` (C, 3): motion-frame coordinates are ``M @ (p - o)``."""
    RW = T[:, :3, :3] @ sf.R0
    o = T[:, :3, :3] @ sf.t0 + T[:, :3, 3]
    return sf.Q @ np.swapaxes(RW, 1, 2), o


def _swept_box(sf: _ShapeFrame, pad: float) -> tuple[np.ndarray, np.ndarray]:
    lo = sf.V.min(axis=0) - pad
    hi = sf.V.max(axis=0) + pad
    hi[2] += sf.L
    return lo, hi


def _box_corners(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    return np.stack(np.meshgrid(*zip(lo, hi, strict=True), indexing="ij"), -1).reshape(-1, 3)


def _union_box(M, o, lo, hi) -> tuple[np.ndarray, np.ndarray]:
    """Object-frame box (lo (3,), hi (3,)) around every copy's motion box ``[lo, hi]``."""
    world = np.einsum("cji,kj->cki", M, _box_corners(lo, hi)) + o[:, None, :]  # M^T y + o
    return world.min(axis=(0, 1)), world.max(axis=(0, 1))


def _to_motion(M, o, ci, points) -> np.ndarray:
    """Motion-frame coordinates (P, ..., 3) of object-frame ``points`` (P, ..., 3) of copies ``ci``."""
    d = points - o[ci].reshape((len(ci),) + (1,) * (points.ndim - 2) + (3,))
    return np.einsum("pij,p...j->p...i", M[ci], d)


def _front_groups(sf: _ShapeFrame) -> tuple[np.ndarray, np.ndarray]:
    """Front triangles split into ``flat`` ones (h extent at most a quarter of the whole front's), which
    share one box per copy, and the others (slanted side slivers), which get a box each."""
    h = sf.front[:, :, 2]
    ext = h.max(axis=1) - h.min(axis=1)
    flat = ext <= 0.25 * (h.max() - h.min())
    return np.flatnonzero(flat), np.flatnonzero(~flat)


def _swept_tri_boxes(tri: np.ndarray, L: float) -> tuple[np.ndarray, np.ndarray]:
    """Motion-frame boxes (lo, hi) (..., 3) swept by triangles ``tri`` (..., 3, 3) over a travel ``L``."""
    lo, hi = tri.min(axis=-2), tri.max(axis=-2)
    hi[..., 2] += L
    return lo, hi


def _vertex_pairs(sf: _ShapeFrame, points, M, o, travel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(copy, front triangle, motion coordinates) of the object ``points`` (object frame) in the box a
    front triangle sweeps over a travel of ``travel`` (C,) metres (conservative by ``_TOL``)."""
    flat, rest = _front_groups(sf)
    C = len(M)
    cis, tis, Ys = [], [], []
    if flat.size:
        lo, hi = _swept_tri_boxes(sf.front[flat].reshape(-1, 3), 0.0)
        hi = np.tile(hi, (C, 1))
        hi[:, 2] += travel
        ci, _, Y = copy_box_pairs(points, M, o, lo, hi, _TOL)
        tri2 = sf.front[flat, :, :2]
        tlo, thi = tri2.min(axis=1) - _TOL, tri2.max(axis=1) + _TOL  # (F, 2)
        a, b = Y[:, None, 0], Y[:, None, 1]
        pi, k = np.nonzero((a >= tlo[:, 0]) & (a <= thi[:, 0]) & (b >= tlo[:, 1]) & (b <= thi[:, 1]))
        cis.append(ci[pi])
        tis.append(flat[k])
        Ys.append(Y[pi])
    if rest.size:
        F = len(rest)
        lo, hi = _swept_tri_boxes(sf.front[rest], 0.0)  # (F, 3)
        hi = np.tile(hi, (C, 1))
        hi[:, 2] += np.repeat(travel, F)
        M_, o_ = np.repeat(M, F, axis=0), np.repeat(o, F, axis=0)
        bi, _, Y = copy_box_pairs(points, M_, o_, np.tile(lo, (C, 1)), hi, _TOL)
        cis.append(bi // F)
        tis.append(rest[bi % F])
        Ys.append(Y)
    return np.concatenate(cis), np.concatenate(tis), np.concatenate(Ys)


def _vertex_events(sf: _ShapeFrame, points, M, o, best: np.ndarray) -> None:
    """Object vertices ``points`` (object frame) meeting front finger triangles; the smallest travel per
    copy goes into ``best`` (C,) (only travels up to ``min(best, L)`` are looked for)."""
    if len(points) == 0 or len(sf.front) == 0:
        return
    ci, ti, p = _vertex_pairs(sf, points, M, o, np.minimum(best, sf.L))
    if ci.size == 0:
        return
    t = sf.front[ti]
    u, v, inside = _barycentric_2d(t[:, :, :2], p[:, :2])
    h = t[:, 0, 2] + u * (t[:, 1, 2] - t[:, 0, 2]) + v * (t[:, 2, 2] - t[:, 0, 2])
    s = p[:, 2] - h
    s = np.where(inside & (s >= 0), s, np.inf)
    np.minimum.at(best, ci, s)


def _face_events(sf: _ShapeFrame, fv, tri, centre, radius, M, o, best: np.ndarray) -> None:
    """Points ``fv`` (J, 3) of the finger's front surface (motion frame) meeting object triangles
    ``tri`` (F, 3, 3) (object frame; centroids ``centre`` (F, 3), bounding radii ``radius`` (F,)); the
    smallest travel per copy goes into ``best`` (C,). Every such meeting is a real contact, so ``best``
    stays an upper bound of the first.

    A point ``v`` meets a triangle at travel ``s`` in ``[0, min(best, L)]`` only if the triangle's
    centroid lies within its radius of the segment from ``v`` to ``v + s h``: one thin box per (copy,
    point), so only the faces along each point's path are tested."""
    J, C = len(fv), len(M)
    if J == 0 or len(tri) == 0:
        return
    lo = np.tile(fv, (C, 1))
    hi = lo.copy()
    hi[:, 2] += np.repeat(np.minimum(best, sf.L), J)
    MJ, oJ = np.repeat(M, J, axis=0), np.repeat(o, J, axis=0)
    bi, pi, _ = copy_box_pairs(centre, MJ, oJ, lo, hi, radius + _TOL)
    if bi.size == 0:
        return
    ci, ji = bi // J, bi % J
    t = _to_motion(M, o, ci, tri[pi])  # (P, 3, 3)
    u, v, inside = _barycentric_2d(t[:, :, :2], fv[ji, :2])
    h = t[:, 0, 2] + u * (t[:, 1, 2] - t[:, 0, 2]) + v * (t[:, 2, 2] - t[:, 0, 2])
    s = h - fv[ji, 2]
    s = np.where(inside & (s >= 0), s, np.inf)
    np.minimum.at(best, ci, s)


def predict_first_contact(query, mesh, finger: LinearFinger, T: np.ndarray) -> np.ndarray:
    """Predicted closing fraction (C,) at which ``finger`` first touches the object, for GCP poses
    ``T`` (C, 4, 4) (``inf`` when no contact is found within the closing). Never earlier than the true
    first contact of the surfaces; later when an edge-edge contact comes first."""
    C = len(T)
    best_all = np.full(C, np.inf)
    tri, centre, radius = np.asarray(mesh.triangles, dtype=float), query.centre, query.radius
    r_max = float(radius.max()) if len(radius) else 0.0
    for j in range(len(finger.shapes)):
        sf = _shape_frame(finger, j)
        M, o = _copy_transforms(sf, T)
        lo, hi = _swept_box(sf, 0.0)
        if len(sf.front):
            lo[2] = sf.front[:, :, 2].min()
        ulo, uhi = _union_box(M, o, lo, hi)
        best = np.full(C, np.inf)
        fidx = query.faces_in_box(ulo - r_max, uhi + r_max)
        faces = (tri[fidx], centre[fidx], radius[fidx])
        _face_events(sf, sf.probes, *faces, M, o, best)  # a few points first: they bound the travel
        _vertex_events(sf, query.vertices[query.vertex_index.candidates(ulo, uhi)], M, o, best)
        _face_events(sf, sf.front_v, *faces, M, o, best)
        best_all = np.minimum(best_all, best / sf.L)
    return best_all

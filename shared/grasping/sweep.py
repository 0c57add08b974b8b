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
prediction can be late (never early). :mod:`shared.grasping.batch_closing` therefore confirms every
prediction with the same fcl collision tests as :func:`shared.grasping.closing.close_hand`.

Frames: object frame = world; poses ``T_obj_gcp`` (C, 4, 4) of C copies.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

_EPS = 1e-12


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
    front vertices ``front_v`` (j, 3), rotation ``Q`` (shape -> motion frame), travel ``L`` metres."""

    V: np.ndarray
    front: np.ndarray
    front_v: np.ndarray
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
    return _ShapeFrame(V, tri[is_front], front_v, Q, R0, t0, L)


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


def _box_pairs(points: np.ndarray, M, o, lo, hi, pad=0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(copy, point) pairs whose object-frame ``points`` (V, 3) lie in that copy's motion box
    ``[lo - pad, hi + pad]`` (``pad`` scalar or (V,)): ``(ci (P,), pi (P,), coordinates (P, 3))``.

    Dense over (V, C): one matrix product per motion axis for all copies, then one ``nonzero``.
    """
    pad = np.broadcast_to(np.asarray(pad, dtype=float), (len(points),))[:, None]
    keep = None
    coords = []
    for k in (1, 0, 2):  # b first: the narrowest extent rejects most
        Yk = points @ M[:, k, :].T - np.einsum("ci,ci->c", M[:, k, :], o)  # (V, C)
        ok = (Yk >= lo[k] - pad) & (Yk <= hi[k] + pad)
        keep = ok if keep is None else keep & ok
        coords.append(Yk)
    pi, ci = np.nonzero(keep)
    Y = np.stack([coords[1][pi, ci], coords[0][pi, ci], coords[2][pi, ci]], axis=1)
    return ci, pi, Y


def _union_box(M, o, lo, hi) -> tuple[np.ndarray, np.ndarray]:
    """Object-frame box (lo (3,), hi (3,)) around every copy's motion box ``[lo, hi]``."""
    world = np.einsum("cji,kj->cki", M, _box_corners(lo, hi)) + o[:, None, :]  # M^T y + o
    return world.min(axis=(0, 1)), world.max(axis=(0, 1))


def _to_motion(M, o, ci, points) -> np.ndarray:
    """Motion-frame coordinates (P, ..., 3) of object-frame ``points`` (P, ..., 3) of copies ``ci``."""
    d = points - o[ci].reshape((len(ci),) + (1,) * (points.ndim - 2) + (3,))
    return np.einsum("pij,p...j->p...i", M[ci], d)


def _vertex_events(sf: _ShapeFrame, ci: np.ndarray, p: np.ndarray, best: np.ndarray) -> None:
    """Object vertices ``p`` (P, 3) (motion frame of copies ``ci``) meeting front finger triangles;
    the smallest travel per copy goes into ``best`` (C,)."""
    if ci.size == 0 or len(sf.front) == 0:
        return
    tri2 = sf.front[:, :, :2]
    tlo, thi = tri2.min(axis=1), tri2.max(axis=1)  # (F, 2)
    a, b = p[:, None, 0], p[:, None, 1]
    cand = (
        (a >= tlo[:, 0] - 1e-12)
        & (a <= thi[:, 0] + 1e-12)
        & (b >= tlo[:, 1] - 1e-12)
        & (b <= thi[:, 1] + 1e-12)
    )
    pi, ti = np.nonzero(cand)
    if pi.size == 0:
        return
    t = sf.front[ti]
    u, v, inside = _barycentric_2d(t[:, :, :2], p[pi, :2])
    h = t[:, 0, 2] + u * (t[:, 1, 2] - t[:, 0, 2]) + v * (t[:, 2, 2] - t[:, 0, 2])
    s = p[pi, 2] - h
    s = np.where(inside & (s >= 0), s, np.inf)
    np.minimum.at(best, ci[pi], s)


def _face_events(sf, tri_obj, M, o, ci, best) -> None:
    """Front finger vertices meeting object triangles ``tri_obj`` (P, 3, 3) (object frame) of copies
    ``ci`` (P,); the smallest travel per copy goes into ``best``."""
    if ci.size == 0 or len(sf.front_v) == 0:
        return
    tri = _to_motion(M, o, ci, tri_obj)  # (P, 3, 3)
    lo2, hi2 = tri[:, :, :2].min(axis=1), tri[:, :, :2].max(axis=1)
    fv = sf.front_v
    hit = np.all(
        (fv[None, :, :2] >= lo2[:, None] - 1e-12) & (fv[None, :, :2] <= hi2[:, None] + 1e-12), axis=2
    )
    pi, ji = np.nonzero(hit)
    if pi.size == 0:
        return
    t = tri[pi]
    u, v, inside = _barycentric_2d(t[:, :, :2], fv[ji, :2])
    h = t[:, 0, 2] + u * (t[:, 1, 2] - t[:, 0, 2]) + v * (t[:, 2, 2] - t[:, 0, 2])
    s = h - fv[ji, 2]
    s = np.where(inside & (s >= 0), s, np.inf)
    np.minimum.at(best, ci[pi], s)


def _face_spheres(mesh) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Triangles (F, 3, 3), centroids (F, 3) and bounding radii about them (F,) of ``mesh``."""
    tri = np.asarray(mesh.triangles, dtype=float)
    centre = tri.mean(axis=1)
    return tri, centre, np.linalg.norm(tri - centre[:, None], axis=2).max(axis=1)


def predict_first_contact(query, mesh, finger: LinearFinger, T: np.ndarray) -> np.ndarray:
    """Predicted closing fraction (C,) at which ``finger`` first touches the object, for GCP poses
    ``T`` (C, 4, 4) (``inf`` when no contact is found within the closing). Never earlier than the true
    first contact of the surfaces; later when an edge-edge contact comes first."""
    C = len(T)
    best_all = np.full(C, np.inf)
    tri, centre, radius = _face_spheres(mesh)
    r_max = float(radius.max()) if len(radius) else 0.0
    for j in range(len(finger.shapes)):
        sf = _shape_frame(finger, j)
        M, o = _copy_transforms(sf, T)
        lo, hi = _swept_box(sf, 0.0)
        if len(sf.front):
            lo[2] = sf.front[:, :, 2].min()
        ulo, uhi = _union_box(M, o, lo, hi)
        vidx = query.vertex_index.candidates(ulo, uhi)
        best = np.full(C, np.inf)
        ci, _, Y = _box_pairs(query.vertices[vidx], M, o, lo, hi)
        _vertex_events(sf, ci, Y, best)
        h_cap = sf.front_v[:, 2].max() if len(sf.front_v) else hi[2]
        fidx = query.faces_in_box(ulo - r_max, uhi + r_max)
        ci, fi, Y = _box_pairs(centre[fidx], M, o, lo, hi, radius[fidx])
        keep = Y[:, 2] - radius[fidx[fi]] <= np.minimum(h_cap + best, hi[2])[ci] + 1e-12
        _face_events(sf, tri[fidx[fi[keep]]], M, o, ci[keep], best)
        best_all = np.minimum(best_all, best / sf.L)
    return best_all

"""Face grasps: jaws closing along the normal of a flat visible face, for objects too wide to grasp from above

A parallel gripper approaching along the viewing ray can only close across the object's silhouette; a box
seen face-on, wider than the opening in both image directions, has no such grasp (the silhouette score of
:mod:`shared.policies.antipodal` rules every candidate out). Its faces still are: a box's visible face and
the hidden face opposite it are parallel, so jaws closing along the visible face's normal hold it when the
box is thinner than the opening along that normal.

:func:`face_grasps` finds the dominant flat faces of the object in a depth image (consensus of per-pixel
normals), and for each builds one GCP pose ``T`` (4, 4) in the camera's optical frame (metres):

* closing axis (GCP y) = the face's outward normal (towards the camera);
* approach (GCP z) = the viewing direction (camera +z) made perpendicular to the normal: as close to a top
  grasp as closing along the normal allows (for a face looking straight at the camera, an image-plane
  direction);
* position: the object's centroid (with ``on_face``: the face point nearest the face's mean) moved along the
  normal onto the face's plane, then ``inward_m`` into the object, so that the front jaw opens in front of the
  face and the back jaw reaches as deep behind it as the opening allows (with ``thin_inward_m``: only half the
  object's estimated thickness, so that the back jaw of a thin object closes on its hidden face, not in the
  air behind it); along the approach, at most ``reach_m`` beyond the object's nearest visible point, so that
  the palm stays outside a large object (the fingers are only so long)).

Each face also gets the object's visible extent along its normal (m), a lower bound of the object's
thickness there, and the spread of its normals (mean angle from the face's normal, degrees): a flat face has
almost none, a curved patch (a ball's, a can's side) several degrees. :func:`best_face_grasp` takes the face
with the smallest visible extent if the object is thin enough there for the opening: its extent for a flat
face, twice its extent for a curved one (the visible half of a round object is about half of it).
Nothing is random: the consensus samples normals at fixed, evenly spaced indices.

Each face also gets a **strip grasp** (:func:`strip_pose`): the approach along the face's inward normal,
the jaws closing across the face's narrow in-plane direction (the minor principal axis of its points),
centred on the face and ``strip_depth_m`` behind its plane. It suits a box seen on a narrow side (a slab,
a cereal box standing on its edge): the object is then too deep for a face grasp along that side's normal,
and an approach along the viewing ray closes across the thin side at the angle by which the side is
tilted from the image plane (on validation slabs where that failed, the thin axis sat 7-26 degrees out of
the image plane, and the closing axis as far off the box's axis: outside the friction cone once the pads
touch at opposite ends). ``widths`` holds the object's visible extent along each strip grasp's closing
axis; :func:`pick_strip_grasp` takes the most visible face narrow enough for the opening.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shared.geometry.pose import make_pose


@dataclass(frozen=True)
class FaceConfig:
    """``normal_step_px`` pixels between the points of the central differences, ``max_jump_m`` depth step
    that marks an edge (no normal there), ``face_tol_deg`` between a face's normals, ``min_face_share`` of
    the normals a face needs, at most ``max_faces`` faces, ``consensus_samples`` normals tried as face
    centres, ``inward_m`` from the face to the GCP (the panda: half its 80 mm opening less 10 mm for the
    finger), ``reach_m`` the most the GCP goes past the object's first visible point along the approach (the
    panda's palm is 37 mm behind the pad centre; the margin is for hidden parts of the object nearer to the
    hand than the visible ones, as a tilted box's far edge), ``max_extent_m`` the opening (a face
    whose estimated thickness exceeds it is never used), ``curved_spread_deg`` the spread of normals above
    which a face counts as curved; with ``balance_margin`` the GCP goes at least half the face's visible
    extent times it behind the face, so that the back jaw, behind a thick object, keeps the front jaw's
    clearance from the hidden face (the extent is a lower bound of the thickness, hence the margin);
    with ``max_spread_deg`` :func:`best_face_grasp` returns only a face whose normals spread at most that;
    with ``thin_inward_m`` the GCP goes only half the object's estimated thickness (:func:`face_thickness`)
    behind the face (at least ``thin_inward_m``, at most ``inward_m``), so that the back jaw of a thin
    object (a plate seen face-on, thinner than ``inward_m``) still reaches the hidden face instead of closing
    in the air behind it; with
    ``on_face`` the jaws are centred on a point of the face (:func:`face_pose`), not the object's centroid;
    with ``plane_fit`` a face's normal is that of the least-squares plane through its points
    (:func:`plane_normal`) instead of the mean of its pixel normals (which the rim pixels of a thin plate
    tilt), for its grasps and its extent, where the points lie within ``plane_max_rms_m`` (root mean
    square) of that plane (a normal cluster of an irregular object can gather parallel facets at different
    depths, whose common plane is tilted); with ``flat_radius_m`` too, a face whose points' radius of
    curvature (:func:`face_radius`) is at least that counts as flat whatever the spread of its normals (a
    thin plate's rim pixels spread them past ``curved_spread_deg`` in one view in ten, which doubled its
    estimated thickness and put the GCP behind it).
    Strip grasps (:func:`strip_pose`): the GCP ``strip_depth_m`` behind the face's plane along its inward
    normal; :func:`pick_strip_grasp` takes only faces whose strip width is at most ``strip_max_width_m``
    (the opening less a margin for the centring error; on a curved face at most ``strip_curved_max_width_m``,
    since a round object's visible width can be less than its width) and, with ``strip_max_spread_deg``,
    whose normals spread at most that."""

    normal_step_px: int = 3
    max_jump_m: float = 0.02
    face_tol_deg: float = 12.0
    min_face_share: float = 0.1
    max_faces: int = 3
    consensus_samples: int = 200
    inward_m: float = 0.03
    reach_m: float = 0.02
    max_extent_m: float = 0.08
    curved_spread_deg: float = 4.0
    balance_margin: float | None = None
    max_spread_deg: float | None = None
    thin_inward_m: float | None = None
    on_face: bool = False
    strip_depth_m: float = 0.02
    strip_max_width_m: float = 0.07
    strip_max_spread_deg: float | None = None
    strip_curved_max_width_m: float | None = None
    plane_fit: bool = False
    plane_max_rms_m: float | None = None
    flat_radius_m: float | None = None


@dataclass(frozen=True)
class FaceGrasps:
    """Per face (k of them, largest first): ``poses`` (k, 4, 4), unit ``normals`` (k, 3) towards the camera,
    ``shares`` (k,) of the object's normals, visible ``extents`` (k,) m along the normal and ``spreads``
    (k,) degrees, the mean angle of the face's normals from its normal; ``strips`` (k, 4, 4) the strip
    grasps (:func:`strip_pose`) and ``widths`` (k,) m the object's visible extent along their closing
    axes; ``radii`` (k,) m the faces' radii of curvature (:func:`face_radius`; ``inf`` where not
    measured). Poses in the camera's optical frame."""

    poses: np.ndarray
    normals: np.ndarray
    shares: np.ndarray
    extents: np.ndarray
    spreads: np.ndarray
    strips: np.ndarray
    widths: np.ndarray
    radii: np.ndarray


def object_box(depth: np.ndarray, pad: int) -> tuple[int, int, int, int] | None:
    """``(v0, v1, u0, u1)``: the rows and columns (end exclusive) of the object pixels' (depth > 0)
    bounding box in ``depth`` (H, W), grown by ``pad`` pixels and clipped to the image; None for no object.
    With ``pad`` = a normal's reach + 1, normals made on the box are the whole image's."""
    valid = np.asarray(depth) > 0
    rows, cols = np.flatnonzero(valid.any(axis=1)), np.flatnonzero(valid.any(axis=0))
    if not rows.size:
        return None
    h, w = valid.shape
    return (max(0, int(rows[0]) - pad), min(h, int(rows[-1]) + 1 + pad),
            max(0, int(cols[0]) - pad), min(w, int(cols[-1]) + 1 + pad))


def object_depth_normals(depth: np.ndarray, camera, step: int = 3
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`depth_normals` of ``depth`` (H, W) m computed on the object's bounding box grown by ``step``
    + 1 pixels (clipped to the image) with the cropped camera, pasted into (H, W) arrays: the same points,
    normals and ``defined`` at every pixel where the normal is defined (elsewhere points and normals are
    0; ``defined`` is False outside the box as on the whole image, a normal needing valid neighbours
    ``step`` away)."""
    depth = np.asarray(depth, dtype=float)
    h, w = depth.shape
    box = object_box(depth, int(step) + 1)
    if box is None:
        return depth_normals(depth, camera, step)
    v0, v1, u0, u1 = box
    X, n, ok = depth_normals(depth[v0:v1, u0:u1], camera.cropped(u0, v0, u1 - u0, v1 - v0), step)
    X_full, n_full, ok_full = np.zeros((h, w, 3)), np.zeros((h, w, 3)), np.zeros((h, w), dtype=bool)
    X_full[v0:v1, u0:u1], n_full[v0:v1, u0:u1], ok_full[v0:v1, u0:u1] = X, n, ok
    return X_full, n_full, ok_full


def depth_normals(depth: np.ndarray, camera, step: int = 3, max_jump_m: float = 0.02
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points (H, W, 3) m, unit normals (H, W, 3) facing the camera (n_z <= 0) and where they are defined
    (H, W) bool, of ``depth`` (H, W) m (0 = invalid) seen by ``camera``; central differences over ``step``
    pixels, undefined at the image border, next to invalid pixels and across depth jumps over
    ``max_jump_m``."""
    depth = np.asarray(depth, dtype=float)
    h, w = depth.shape
    v, u = np.mgrid[0:h, 0:w]
    X = np.stack([(u - camera.cx) * depth / camera.fx, (v - camera.cy) * depth / camera.fy, depth], axis=-1)
    du = np.zeros_like(X)
    dv = np.zeros_like(X)
    du[:, step:-step] = X[:, 2 * step:] - X[:, :-2 * step]
    dv[step:-step] = X[2 * step:] - X[:-2 * step]
    valid = depth > 0
    ok = np.zeros_like(valid)
    ok[step:-step, step:-step] = (valid[step:-step, 2 * step:] & valid[step:-step, :-2 * step]
                                  & valid[2 * step:, step:-step] & valid[:-2 * step, step:-step])
    ok &= valid & (np.abs(du[..., 2]) <= max_jump_m) & (np.abs(dv[..., 2]) <= max_jump_m)
    n = np.cross(dv, du)
    norm = np.linalg.norm(n, axis=-1, keepdims=True)
    ok &= norm[..., 0] > 1e-12
    n = np.where(norm > 1e-12, n / np.maximum(norm, 1e-12), 0.0)
    n = np.where(n[..., 2:3] > 0, -n, n)
    return X, n, ok


def dominant_faces(normals: np.ndarray, config: FaceConfig = FaceConfig()
                   ) -> list[tuple[np.ndarray, float, np.ndarray]]:
    """Faces of unit normals (n, 3), largest first: ``(mean normal (3,), share, members (n,) bool)``.

    Greedy consensus: among ``consensus_samples`` evenly spaced normals not yet assigned, the one with most
    normals within ``face_tol_deg`` is a face centre; its neighbours are the face; repeat on the rest.
    """
    normals = np.asarray(normals, dtype=float)
    total = len(normals)
    cos_tol = np.cos(np.deg2rad(config.face_tol_deg))
    left = np.ones(total, dtype=bool)
    faces = []
    for _ in range(config.max_faces):
        if left.sum() < max(config.min_face_share * total, 1):
            break
        idx = np.flatnonzero(left)
        sample = idx[np.linspace(0, len(idx) - 1, min(config.consensus_samples, len(idx))).astype(int)]
        counts = ((normals[sample] @ normals[idx].T) > cos_tol).sum(axis=1)
        centre = normals[sample[int(np.argmax(counts))]]
        members = left & ((normals @ centre) > cos_tol)
        if members.sum() < config.min_face_share * total:
            break
        mean = normals[members].mean(axis=0)
        faces.append((mean / np.linalg.norm(mean), float(members.sum() / total), members))
        left &= ~members
    return faces


def face_pose(normal: np.ndarray, face_points: np.ndarray, points: np.ndarray, inward_m: float,
              reach_m: float, on_face: bool = False) -> np.ndarray:
    """GCP pose (4, 4) closing along ``normal`` (3,) (unit, towards the camera) of a face whose points are
    ``face_points`` (m, 3), for an object whose points are ``points`` (n, 3); see the module doc. With
    ``on_face`` the jaws are centred on the face point nearest the face points' mean instead of the object
    points' centroid (which lies off a curved or hollow object)."""
    y = np.asarray(normal, dtype=float)
    view = np.array([0.0, 0.0, 1.0])
    a = view - (view @ y) * y
    if np.linalg.norm(a) < 0.2:  # the face looks at the camera: approach in the image plane
        a = np.cross(y, [1.0, 0.0, 0.0]) if abs(y[0]) < 0.9 else np.cross(y, [0.0, 1.0, 0.0])
    a = a / np.linalg.norm(a)
    if a[2] < 0:
        a = -a
    x = np.cross(y, a)
    anchor = points.mean(axis=0)  # where the jaws are centred, before moving onto the face's plane
    if on_face:
        mean = face_points.mean(axis=0)
        anchor = face_points[int(np.argmin(np.linalg.norm(face_points - mean, axis=1)))]
    at_face = anchor + ((face_points.mean(axis=0) - anchor) @ y) * y
    along = min(0.0, (points @ a).min() + reach_m - anchor @ a)
    return make_pose(np.stack([x, y, a], axis=1), at_face - inward_m * y + along * a)


def face_grasps(depth: np.ndarray, camera, config: FaceConfig = FaceConfig()) -> FaceGrasps:
    """The face grasps of the object in ``depth`` (H, W) m (only the object's pixels valid), see the module
    doc; empty arrays when no face has enough normals."""
    X, n, ok = depth_normals(depth, camera, config.normal_step_px, config.max_jump_m)
    points = X[np.asarray(depth) > 0]
    faces = dominant_faces(n[ok], config) if ok.any() else []
    if not faces or len(points) < 3:
        empty = np.zeros((0, 4, 4))
        return FaceGrasps(empty, np.zeros((0, 3)), np.zeros(0), np.zeros(0), np.zeros(0), empty, np.zeros(0),
                          np.zeros(0))
    face_points, face_normals = X[ok], n[ok]
    spreads = np.array([np.degrees(np.arccos(np.clip(face_normals[members] @ m, -1.0, 1.0))).mean()
                        for m, _, members in faces])  # about the mean normal: how curved the face is
    if config.plane_fit:
        faces = [(plane_normal(face_points[members], m, config.plane_max_rms_m), s, members)
                 for m, s, members in faces]
    normals = np.stack([m for m, _, _ in faces])
    radii = np.full(len(faces), np.inf)
    if config.plane_fit and config.flat_radius_m is not None:
        radii = np.array([face_radius(face_points[members], m) for m, _, members in faces])
    extents = np.ptp(points @ normals.T, axis=0)
    inward = np.full(len(faces), config.inward_m)
    if config.balance_margin is not None:  # the back jaw no nearer the hidden face than the front one
        inward = np.maximum(inward, 0.5 * config.balance_margin * extents)
    if config.thin_inward_m is not None:  # the GCP in the middle of a thin object, not behind it
        inward = np.minimum(inward, np.maximum(config.thin_inward_m, 0.5 * face_thickness(extents, spreads,
                                                                                            config, radii)))
    poses = [face_pose(m, face_points[members], points, float(d), config.reach_m, config.on_face)
             for (m, _, members), d in zip(faces, inward, strict=True)]
    strips = [strip_pose(m, face_points[members], points, config.strip_depth_m) for m, _, members in faces]
    return FaceGrasps(np.stack(poses), normals, np.array([s for _, s, _ in faces]), extents, spreads,
                      np.stack([T for T, _ in strips]), np.array([w for _, w in strips]), radii)


def plane_normal(points: np.ndarray, towards: np.ndarray, max_rms_m: float | None = None) -> np.ndarray:
    """Unit normal (3,) of the least-squares plane through ``points`` (m, 3) m, signed to agree with
    ``towards`` (3,) (a face's mean normal, towards the camera); ``towards`` itself when the points are
    fewer than three or lie about a line (their second singular value at most twice their third: no plane
    stands out) or, with ``max_rms_m``, lie further than that from the plane (root mean square, m)."""
    points = np.asarray(points, dtype=float)
    towards = np.asarray(towards, dtype=float)
    if len(points) < 3:
        return towards
    _, s, vt = np.linalg.svd(points - points.mean(axis=0), full_matrices=False)
    if len(s) < 3 or s[1] <= 2.0 * s[2]:
        return towards
    if max_rms_m is not None and s[2] / np.sqrt(len(points)) > max_rms_m:
        return towards
    normal = vt[2] / np.linalg.norm(vt[2])
    return normal if normal @ towards >= 0 else -normal


def strip_pose(normal: np.ndarray, face_points: np.ndarray, points: np.ndarray, depth_m: float
               ) -> tuple[np.ndarray, float]:
    """The strip grasp of a face (see the module doc): GCP pose (4, 4) in the camera frame with the approach
    (GCP z) along ``-normal`` (``normal`` (3,) unit, towards the camera), the closing axis (GCP y) along the
    minor principal axis of the face's points ``face_points`` (m, 3) m in the face's plane, centred across
    that axis on the object's points ``points`` (n, 3) m, along the face's major axis on the face's mean,
    and ``depth_m`` behind the face's plane; and the object's visible width (m) along the closing axis."""
    a = -np.asarray(normal, dtype=float)
    e1 = np.cross(a, [1.0, 0.0, 0.0]) if abs(a[0]) < 0.9 else np.cross(a, [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(a, e1)
    plane = np.stack([e1, e2], axis=1)  # (3, 2)
    mean = face_points.mean(axis=0)
    q = (face_points - mean) @ plane
    _, vectors = np.linalg.eigh(q.T @ q)
    y = plane @ vectors[:, 0]  # the minor axis (eigh sorts ascending)
    y /= np.linalg.norm(y)
    x = np.cross(y, a)
    along_y = points @ y
    centre = (x * (mean @ x) + y * 0.5 * (along_y.min() + along_y.max()) + a * (mean @ a + depth_m))
    return make_pose(np.stack([x, y, a], axis=1), centre), float(np.ptp(along_y))


def face_thickness(extents: np.ndarray, spreads: np.ndarray, config: FaceConfig = FaceConfig(),
                   radii: np.ndarray | None = None) -> np.ndarray:
    """The object's estimated thickness (k,) m along each face's normal: the visible extent (k,) m of a
    flat face, twice that of a curved one (normals spread (k,) over ``config.curved_spread_deg`` degrees
    and, with ``config.flat_radius_m`` and ``radii`` (k,) m, a radius of curvature under that; the visible
    half of a round object is about half of it)."""
    extents = np.asarray(extents, dtype=float)
    return np.where(curved_faces(spreads, config, radii), 2.0 * extents, extents)


def curved_faces(spreads: np.ndarray, config: FaceConfig = FaceConfig(), radii: np.ndarray | None = None
                 ) -> np.ndarray:
    """Which faces (k,) bool are curved: normals spread (k,) over ``config.curved_spread_deg`` degrees and,
    with ``config.flat_radius_m`` and ``radii`` (k,) m, a radius of curvature under that."""
    curved = np.asarray(spreads) > config.curved_spread_deg
    if config.flat_radius_m is not None and radii is not None:
        curved &= np.asarray(radii, dtype=float) < config.flat_radius_m
    return curved


def face_radius(points: np.ndarray, normal: np.ndarray) -> float:
    """The smallest radius of curvature (m) of a face: of the quadric ``w = a u^2 + b u v + c v^2 + d u + e v
    + f`` fitted by least squares to its points (m, 3) m, with ``w`` along the unit ``normal`` (3,) and
    ``u, v`` in the plane; ``inf`` for a plane or fewer than six points. A plate's face fits a plane to
    0.1 mm and its radius is metres; a can's side is its radius."""
    points = np.asarray(points, dtype=float)
    if len(points) < 6:
        return float("inf")
    normal = np.asarray(normal, dtype=float)
    e1 = np.cross(normal, [1.0, 0.0, 0.0] if abs(normal[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(normal, e1)
    q = points - points.mean(axis=0)
    u, v, w = q @ e1, q @ e2, q @ normal
    A = np.stack([u * u, u * v, v * v, u, v, np.ones_like(u)], axis=1)
    c, *_ = np.linalg.lstsq(A, w, rcond=None)
    kappa = float(np.abs(np.linalg.eigvalsh([[2.0 * c[0], c[1]], [c[1], 2.0 * c[2]]])).max())
    return 1.0 / kappa if kappa > 1e-12 else float("inf")


def best_face_grasp(depth: np.ndarray, camera, config: FaceConfig = FaceConfig()) -> np.ndarray | None:
    """The face grasp (4, 4) with the smallest visible extent along its normal, or None when there is no
    face or the object is estimated thicker than ``config.max_extent_m`` there (see the module doc)."""
    return pick_face_grasp(face_grasps(depth, camera, config), config)


def pick_face_grasp(grasps: FaceGrasps, config: FaceConfig = FaceConfig()) -> np.ndarray | None:
    """:func:`best_face_grasp`'s choice among ``grasps`` (the face grasps of one image): only
    ``max_extent_m``, ``curved_spread_deg`` and ``max_spread_deg`` of ``config`` count here."""
    if not len(grasps.extents):
        return None
    i = int(np.argmin(grasps.extents))
    thickness = float(face_thickness(grasps.extents[i:i + 1], grasps.spreads[i:i + 1], config,
                                     grasps.radii[i:i + 1])[0])
    too_curved = config.max_spread_deg is not None and grasps.spreads[i] > config.max_spread_deg
    return grasps.poses[i] if thickness <= config.max_extent_m and not too_curved else None


def eligible_strips(grasps: FaceGrasps, config: FaceConfig = FaceConfig()) -> np.ndarray:
    """The strip grasps (m, 4, 4) of the faces whose strip width is at most ``config.strip_max_width_m``
    (at most ``strip_curved_max_width_m`` for a curved face, :func:`curved_faces`; with
    ``strip_max_spread_deg``, only faces whose normals spread at most that), the most visible face first
    (largest share; ties: the face found first)."""
    limit = np.full(len(grasps.widths), config.strip_max_width_m)
    if config.strip_curved_max_width_m is not None:
        curved = curved_faces(grasps.spreads, config, grasps.radii)
        limit = np.where(curved, min(config.strip_max_width_m, config.strip_curved_max_width_m), limit)
    ok = grasps.widths <= limit
    if config.strip_max_spread_deg is not None:
        ok &= grasps.spreads <= config.strip_max_spread_deg
    idx = np.flatnonzero(ok)
    return grasps.strips[idx[np.argsort(-grasps.shares[idx], kind="stable")]]


def pick_strip_grasp(grasps: FaceGrasps, config: FaceConfig = FaceConfig()) -> np.ndarray | None:
    """The first of :func:`eligible_strips` (the most visible narrow face's strip grasp, (4, 4)), or None."""
    strips = eligible_strips(grasps, config)
    return strips[0] if len(strips) else None


def object_face_grasp(depth: np.ndarray, camera, config: FaceConfig = FaceConfig()) -> np.ndarray | None:
    """:func:`shared.policies.faces.best_face_grasp` of ``depth`` (h, w) m, from
    :func:`object_face_grasps`: the same pose, bit for bit, for a fraction of the pixels."""
    return pick_face_grasp(object_face_grasps(depth, camera, config), config)


def object_face_grasps(depth: np.ndarray, camera, config: FaceConfig = FaceConfig()) -> FaceGrasps:
    """:func:`shared.policies.faces.face_grasps` of ``depth`` (h, w) m computed on the object's
    bounding box grown by ``config.normal_step_px + 1`` pixels (clipped to the image) with the cropped
    camera: the same poses (camera frame), bit for bit, for a fraction of the pixels. A normal needs its
    neighbours ``normal_step_px`` away to be valid and is undefined at the image border, so with a margin
    of invalid pixels around the object every normal and point, and their order, is as on the whole
    image (tests/unit/test_ranking_fast.py)."""
    depth = np.asarray(depth)
    box = object_box(depth, int(config.normal_step_px) + 1)
    if box is None:
        return face_grasps(depth, camera, config)
    v0, v1, u0, u1 = box
    return face_grasps(depth[v0:v1, u0:u1], camera.cropped(u0, v0, u1 - u0, v1 - v0), config)

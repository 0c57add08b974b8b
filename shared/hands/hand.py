"""The :class:`Hand`: kinematics, closing motion and collision tests of an end-effector.

Frames: the *root* frame is the root link of the hand file; the *GCP* frame (grasp centre point) has
its Z axis along the approach direction (from the palm towards the object) and its origin where the
object's centre should be between the fingertips / pads. Every world-space method takes
``T_world_gcp`` (4, 4), the pose of the GCP frame in the world (or camera, or object) frame, and
returns results in that same frame.

A configuration ``q`` (n_joints,) holds one value per actuated joint (``Hand.joint_names``: radians
for revolute, metres for prismatic joints); mimic joints follow their master. ``q=None`` means the
open hand (``open_config()``).

Closing motion: finger ``f`` has closing joints ``j`` with coupled rates ``r_j``, open values ``o_j``
and closed values ``c_j``. Its closing fraction ``t`` in [0, 1] drives all of them at once::

    q_j(t) = o_j + sign(c_j - o_j) * min(r_j * t * S_f, |c_j - o_j|),   S_f = max_j |c_j - o_j| / r_j

so each joint moves at its rate and stops at its closed value; at ``t = 1`` every joint is closed.

Thread-safe: ``collides`` moves fcl objects that each thread owns (shared geometry); the caches
are filled idempotently. A ``Hand`` pickles as its description (for process pools).
"""

from __future__ import annotations

import threading
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeAlias, cast

import numpy as np
import trimesh
from numpy.typing import ArrayLike

from shared.errors import InvalidInput
from shared.geometry.pose import invert, pose_to_pos_quat
from shared.hands.description import HandDescription
from shared.hands.geometry import LinkShape, build_shapes, origin_to_pose
from shared.hands.kinematics import Chain

if TYPE_CHECKING:
    from shared.hands.description import JointSpec
    from shared.typed import FclObject

#: a joint configuration q (n_joints,), or None for the open hand
Config: TypeAlias = "ArrayLike | None"
#: link names, or None for every link
Links: TypeAlias = "Iterable[str] | None"


@dataclass(frozen=True)
class Finger:
    """One finger: closing ``joints`` (base to tip) with coupled ``rates``, ``open`` / ``closed`` joint
    values, its ``links`` (base to tip) and the ``contact_links`` that may touch the object."""

    name: str
    joints: tuple[str, ...]
    rates: tuple[float, ...]
    links: tuple[str, ...]
    contact_links: tuple[str, ...]
    open: tuple[float, ...]
    closed: tuple[float, ...]


@dataclass(frozen=True)
class Pad:
    """A planar rectangular contact pad of ``finger`` on ``link``.

    ``T`` (4, 4): pad frame (origin = pad centre, Z = inward normal pointing out of the finger surface
    towards the grasped object, X = pad width axis) in the frame asked for. ``size`` (2,) metres: full
    extent along pad X and pad Y.
    """

    finger: str
    link: str
    T: np.ndarray
    size: np.ndarray

    @property
    def center(self) -> np.ndarray:
        return self.T[:3, 3]

    @property
    def normal(self) -> np.ndarray:
        return self.T[:3, 2]


class Hand:
    """An end-effector built from a :class:`HandDescription` (see the module docstring for frames)."""

    def __init__(self, desc: HandDescription, base_dir: Path | None = None, source: str | None = None):
        self.description = desc
        self.source = source
        self.base_dir = base_dir
        self.name = desc.name
        self.chain = Chain.from_description(desc)
        self.joint_names: list[str] = list(self.chain.joint_names)
        self._index = {n: i for i, n in enumerate(self.joint_names)}
        self.fingers: list[Finger] = [
            Finger(f.name, f.joints, f.rates, f.links, f.contact_links, f.open, f.closed)
            for f in desc.fingers
        ]
        self.closing_joints: list[str] = [j for f in self.fingers for j in f.joints]
        self.contact_links: list[str] = [c for f in self.fingers for c in f.contact_links]
        self.preshape_joints: list[str] = [n for n in self.joint_names if n not in self.closing_joints]
        self.link_names: list[str] = list(self.chain.links)
        specs = {link.name: link.collision for link in desc.links}
        self.shapes: list[LinkShape] = [
            s for link in self.link_names for s in build_shapes(link, specs[link], base_dir)
        ]
        T_root_gcplink = self.chain.link_transforms(self._default_q())[desc.gcp.link]
        if desc.gcp.link != desc.root and any(j.type != "fixed" for j in self._path_joints(desc.gcp.link)):
            raise InvalidInput(f"hand {self.name}: the gcp link must be rigidly attached to the root link")
        self.T_root_gcp = T_root_gcplink @ origin_to_pose(desc.gcp.origin)
        self.T_gcp_root = invert(self.T_root_gcp)
        self._finger_idx = [np.array([self._index[j] for j in f.joints]) for f in self.fingers]
        self._finger_open = [np.array(f.open, dtype=float) for f in self.fingers]
        self._finger_span = [
            np.array(f.closed, dtype=float) - np.array(f.open, dtype=float) for f in self.fingers
        ]
        self._finger_rates = [np.array(f.rates, dtype=float) for f in self.fingers]
        self._finger_S = [
            float(np.max(np.abs(s) / r)) for s, r in zip(self._finger_span, self._finger_rates, strict=True)
        ]
        self._local = threading.local()  # per-thread fcl objects (collides moves them)
        self._pose_cache: dict[bytes, np.ndarray] = {}
        self._open_q = self.config_at(0.0)

    # ------------------------------------------------------------------ configurations
    @property
    def num_fingers(self) -> int:
        return len(self.fingers)

    @property
    def n_joints(self) -> int:
        return len(self.joint_names)

    def _path_joints(self, link: str) -> Iterator[JointSpec]:
        by_child = {j.child: j for j in self.chain.joints}
        while link in by_child:
            yield by_child[link]
            link = by_child[link].parent

    def _default_q(self) -> np.ndarray:
        q = np.clip(np.zeros(self.n_joints), self.chain.lower, self.chain.upper)
        for name, value in self.description.preshape.items():
            q[self._index[name]] = value
        return q

    def config_at(self, t: ArrayLike, preshape: dict[str, float] | None = None) -> np.ndarray:
        """Configuration q (n_joints,) for closing fraction ``t`` in [0, 1], scalar or (num_fingers,).

        ``preshape`` overrides the default value of non-closing joints (e.g. the spread of a
        three-finger hand), within their limits.
        """
        try:
            t = np.asarray(t, dtype=float)
        except (TypeError, ValueError):
            raise InvalidInput(f"closing fraction t must be numbers, got {t!r}") from None
        if t.size == 1:
            t = np.full(self.num_fingers, float(t.reshape(-1)[0]))
        if t.shape != (self.num_fingers,):
            raise InvalidInput(
                f"hand {self.name}: t needs 1 or {self.num_fingers} values, got shape {t.shape}"
            )
        if not np.all(np.isfinite(t)) or np.any(t < 0) or np.any(t > 1):
            raise InvalidInput(f"closing fraction t must lie in [0, 1], got {t.tolist()}")
        q = self._default_q()
        for name, value in (preshape or {}).items():
            if name not in self.preshape_joints:
                raise InvalidInput(
                    f"hand {self.name}: {name!r} is not a preshape joint ({self.preshape_joints})"
                )
            i = self._index[name]
            if not (self.chain.lower[i] - 1e-9 <= value <= self.chain.upper[i] + 1e-9):
                raise InvalidInput(
                    f"preshape {name}={value} outside [{self.chain.lower[i]}, {self.chain.upper[i]}]"
                )
            q[i] = value
        for k in range(self.num_fingers):
            span = self._finger_span[k]
            travel = np.minimum(self._finger_rates[k] * t[k] * self._finger_S[k], np.abs(span))
            q[self._finger_idx[k]] = self._finger_open[k] + np.sign(span) * travel
        return q

    def open_config(self, preshape: dict[str, float] | None = None) -> np.ndarray:
        """q (n_joints,) of the open hand."""
        return self.config_at(0.0, preshape)

    def closed_config(self, preshape: dict[str, float] | None = None) -> np.ndarray:
        """q (n_joints,) of the fully closed hand."""
        return self.config_at(1.0, preshape)

    def _check_q(self, q: Config) -> np.ndarray:
        if q is None:
            return self._open_q
        q = np.asarray(q, dtype=float)
        if q.shape != (self.n_joints,):
            raise InvalidInput(
                f"hand {self.name}: q needs {self.n_joints} values {self.joint_names}, got {q.shape}"
            )
        if not np.all(np.isfinite(q)):
            raise InvalidInput("joint configuration must be finite")
        return q

    # ------------------------------------------------------------------ kinematics
    def link_poses_gcp(self, q: Config = None) -> dict[str, np.ndarray]:
        """``T_gcp_link`` (4, 4) of every link for configuration ``q``."""
        q = self._check_q(q)
        return {k: self.T_gcp_root @ T for k, T in self.chain.link_transforms(q).items()}

    def link_poses(self, T_world_gcp: np.ndarray, q: Config = None) -> dict[str, np.ndarray]:
        """World pose (4, 4) of each link with the GCP frame at ``T_world_gcp`` (4, 4)."""
        T_world_gcp = np.asarray(T_world_gcp, dtype=float)
        return {k: T_world_gcp @ T for k, T in self.link_poses_gcp(q).items()}

    def shape_poses_gcp(self, q: Config = None) -> np.ndarray:
        """``T_gcp_shape`` (n_shapes, 4, 4) of every collision shape (order of ``self.shapes``); cached."""
        q = self._check_q(q)
        key = q.tobytes()
        poses = self._pose_cache.get(key)
        if poses is None:
            links = self.chain.link_transforms(q)
            poses = np.stack([self.T_gcp_root @ links[s.link] @ s.T_link_shape for s in self.shapes])
            if len(self._pose_cache) > 256:
                self._pose_cache.clear()
            self._pose_cache[key] = poses
        return poses

    # ------------------------------------------------------------------ collision with fcl objects
    def _select(self, links: Links) -> list[int]:
        if links is None:
            return list(range(len(self.shapes)))
        unknown = set(links) - set(self.link_names)
        if unknown:
            raise InvalidInput(f"hand {self.name} has no links {sorted(unknown)} (links: {self.link_names})")
        return [i for i, s in enumerate(self.shapes) if s.link in links]

    def _fcl(self) -> list[FclObject]:
        """This thread's fcl objects, one per shape, sharing the geometry built once per hand."""
        objects = getattr(self._local, "objects", None)
        if objects is None:
            import fcl

            objects = [fcl.CollisionObject(s.fcl_geometry, fcl.Transform()) for s in self.shapes]
            self._local.objects = objects
            self._fcl_request = fcl.CollisionRequest()
        return objects

    def __reduce__(self):
        """Pickle as the description (fcl objects are rebuilt where the hand is unpickled)."""
        return (Hand, (self.description, self.base_dir, self.source))

    def collision_objects(self, T_world_gcp: np.ndarray, q: Config = None,
                          links: Links = None) -> list[tuple[str, object]]:
        """New ``(link name, fcl.CollisionObject)`` per collision shape, placed in the world frame.

        The objects share the hand's fcl geometry (built once); a link with several shapes appears
        several times.
        """
        import fcl

        T = np.asarray(T_world_gcp, dtype=float) @ self.shape_poses_gcp(q)
        return [
            (
                self.shapes[i].link,
                fcl.CollisionObject(self.shapes[i].fcl_geometry, fcl.Transform(T[i, :3, :3], T[i, :3, 3])),
            )
            for i in self._select(links)
        ]

    def collides(self, obj: FclObject, T_world_gcp: np.ndarray, q: Config = None,
                 links: Links = None) -> bool:
        """True if a shape of ``links`` (default: all) intersects the fcl object ``obj`` (world frame).

        Mesh links are ``fcl.BVHModel`` surfaces (and a mesh object is one too), so this finds crossing
        surfaces and primitive solids touching triangles; it does not report a mesh link wholly inside
        the object or an object wholly inside a mesh link without any surface crossing. The links of
        both shipped hands overlap at their joints, so a hand that is not entirely inside the object is
        still caught through a neighbouring link (unless ``links`` leaves those out). The point test
        (:meth:`collides_with_points`) treats links as solids. About 20 us per call for the open
        panda against a 16k-face YCB scan (see bench/hands_bench.py).
        """
        return bool(self.colliding_links(obj, T_world_gcp, q, links, first=True))

    def colliding_links(
        self, obj: FclObject, T_world_gcp: np.ndarray, q: Config = None, links: Links = None,
        first: bool = False,
    ) -> list[str]:
        """Links (unique, tree order) whose shapes intersect ``obj``; stops at the first if ``first``."""
        import fcl

        objects = self._fcl()
        T = np.asarray(T_world_gcp, dtype=float) @ self.shape_poses_gcp(q)
        hits: list[str] = []
        for i in self._select(links):
            link = self.shapes[i].link
            if link in hits:
                continue
            o = objects[i]
            o.setRotation(T[i, :3, :3])  # cheaper than building an fcl.Transform
            o.setTranslation(T[i, :3, 3])
            if fcl.collide(o, obj, self._fcl_request, fcl.CollisionResult()):
                hits.append(link)
                if first:
                    break
        return hits

    # ------------------------------------------------------------------ collision with points
    def points_in_hand(
        self, points: np.ndarray, radius: float, T_world_gcp: np.ndarray, q: Config = None,
        links: Links = None,
    ) -> np.ndarray:
        """(n,) bool: which ``points`` (n, 3), world frame, lie within ``radius`` metres of the hand.

        Vectorised: points are moved into the GCP frame once, culled by the hand's and then each
        shape's bounding box, and the survivors tested in the shape frame (exact for primitives,
        convex-hull half-spaces for mesh shapes; see :mod:`shared.hands.geometry`).
        """
        return self._points_test(points, radius, T_world_gcp, q, links, first=False)

    def collides_with_points(
        self, points: np.ndarray, radius: float, T_world_gcp: np.ndarray, q: Config = None,
        links: Links = None,
    ) -> bool:
        """True if any of ``points`` (n, 3), world frame, is within ``radius`` metres of the hand."""
        return bool(self._points_test(points, radius, T_world_gcp, q, links, first=True))

    def _points_test(self, points: ArrayLike, radius: float, T_world_gcp: np.ndarray, q: Config,
                     links: Links, first: bool) -> Any:  # bool if first, else the (n,) mask
        pts = np.asarray(points, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise InvalidInput(f"points must have shape (n, 3), got {pts.shape}")
        radius = float(radius)
        if not np.isfinite(radius) or radius < 0:
            raise InvalidInput(f"point radius must be >= 0, got {radius}")
        T_world_gcp = np.asarray(T_world_gcp, dtype=float)
        poses = self.shape_poses_gcp(q)
        inside: Any = None if first else np.zeros(len(pts), dtype=bool)
        selected = self._select(links)
        if len(pts) == 0 or not selected:
            return False if first else inside
        # Work in a (3, n) layout: row-wise comparisons on contiguous rows are the fast path in numpy.
        Rt = T_world_gcp[:3, :3].T
        P = Rt @ pts.T - (Rt @ T_world_gcp[:3, 3])[:, None]  # (3, n) in the GCP frame
        boxes = [self._shape_box(poses, i, radius) for i in selected]
        lo = np.min([b[0] for b in boxes], axis=0)
        hi = np.max([b[1] for b in boxes], axis=0)
        idx = _in_box(P, lo, hi)
        if idx.size == 0:
            return False if first else inside
        P = P[:, idx]
        for i, (blo, bhi) in zip(selected, boxes, strict=True):
            near = _in_box(P, blo, bhi)
            if near.size == 0:
                continue
            R, t = poses[i, :3, :3], poses[i, :3, 3]
            local = R.T @ (P[:, near] - t[:, None])  # (3, k) in the shape frame
            hit = self.shapes[i].contains_rows(local, radius)
            if first:
                if hit.any():
                    return True
            else:
                inside[idx[near[hit]]] = True
        return False if first else inside

    def _shape_box(self, poses: np.ndarray, i: int, radius: float) -> tuple[np.ndarray, np.ndarray]:
        """GCP-frame axis-aligned box (lo (3,), hi (3,)) enclosing shape ``i`` inflated by ``radius``."""
        lo, hi = self.shapes[i].local_bounds
        centre, half = (lo + hi) / 2, (hi - lo) / 2
        R = poses[i, :3, :3]
        c = R @ centre + poses[i, :3, 3]
        e = np.abs(R) @ half + radius
        return c - e, c + e

    # ------------------------------------------------------------------ meshes, pads, aperture
    def link_meshes(self) -> dict[str, trimesh.Trimesh]:
        """Collision mesh of each link (all its shapes merged) in its link frame, metres."""
        out: dict[str, trimesh.Trimesh] = {}
        for link in self.link_names:
            parts = []
            for s in self.shapes:
                if s.link == link:
                    m = s.mesh.copy()
                    m.apply_transform(s.T_link_shape)
                    parts.append(m)
            if parts:
                out[link] = cast(trimesh.Trimesh, trimesh.util.concatenate(parts))
        return out

    def mesh(self, T_world_gcp: np.ndarray | None = None, q: Config = None) -> trimesh.Trimesh:
        """The whole hand as one mesh in the world frame (GCP frame when ``T_world_gcp`` is None)."""
        T_world_gcp = np.eye(4) if T_world_gcp is None else np.asarray(T_world_gcp, dtype=float)
        poses = T_world_gcp @ self.shape_poses_gcp(q)
        parts = []
        for s, T in zip(self.shapes, poses, strict=True):
            m = s.mesh.copy()
            m.apply_transform(T)
            parts.append(m)
        return cast(trimesh.Trimesh, trimesh.util.concatenate(parts))

    def pads(self, q: Config = None, T_world_gcp: np.ndarray | None = None) -> list[Pad]:
        """Contact pads (see :class:`Pad`) in the world frame (GCP frame when ``T_world_gcp`` is None)."""
        T_world_gcp = np.eye(4) if T_world_gcp is None else np.asarray(T_world_gcp, dtype=float)
        links = self.link_poses_gcp(q)
        return [
            Pad(finger, link, T_world_gcp @ links[link] @ T_link_pad, size.copy())
            for finger, link, T_link_pad, size in self._pad_offsets()
        ]

    def _pad_offsets(self) -> list[tuple[str, str, np.ndarray, np.ndarray]]:
        """(finger, link, T_link_pad (4, 4), size (2,)) of every pad, built once (they do not depend on q)."""
        cached = self.__dict__.get("_pad_offsets_cache")
        if cached is not None:
            return cached
        finger_of = {c: f.name for f in self.fingers for c in f.contact_links}
        cached = []
        for pad in self.description.pads:
            z = np.asarray(pad.normal, dtype=float)
            z /= np.linalg.norm(z)
            x = np.asarray(pad.u_axis, dtype=float)
            x = x - z * (x @ z)
            x /= np.linalg.norm(x)
            T_link_pad = np.eye(4)
            T_link_pad[:3, :3] = np.stack([x, np.cross(z, x), z], axis=1)
            T_link_pad[:3, 3] = pad.center
            cached.append((finger_of[pad.link], pad.link, T_link_pad, np.asarray(pad.size, dtype=float)))
        self.__dict__["_pad_offsets_cache"] = cached
        return cached

    pad_frames = pads

    @property
    def max_aperture(self) -> float:
        """Widest opening (metres) at the open configuration.

        Two pads (parallel jaws): the gap between the pad planes, along the first pad's normal.
        More pads: the largest distance between pad centres of different fingers. No pads: the largest
        distance between contact-link mesh centres of different fingers.
        """
        pads = self.pads()
        if len(pads) == 2:
            return float(abs((pads[1].center - pads[0].center) @ pads[0].normal))
        if pads:
            pairs = [(a, b) for a in pads for b in pads if a.finger != b.finger]
            return float(max(np.linalg.norm(a.center - b.center) for a, b in pairs)) if pairs else 0.0
        links = self.link_poses_gcp()
        meshes = self.link_meshes()
        centres = [
            (f.name, links[c][:3, :3] @ meshes[c].bounds.mean(axis=0) + links[c][:3, 3])
            for f in self.fingers
            for c in f.contact_links
            if c in meshes
        ]
        dists = [np.linalg.norm(a - b) for fa, a in centres for fb, b in centres if fa != fb]
        return float(max(dists)) if dists else 0.0

    # ------------------------------------------------------------------ summary
    def summary(self) -> dict:
        """JSON-ready summary: name, fingers, closing joints, GCP in the root frame (position, quat xyzw)."""
        pos, quat = pose_to_pos_quat(self.T_root_gcp)
        return {
            "name": self.name,
            "description": self.description.description,
            "num_fingers": self.num_fingers,
            "num_closing_joints": len(self.closing_joints),
            "joints": self.joint_names,
            "closing_joints": self.closing_joints,
            "preshape_joints": self.preshape_joints,
            "contact_links": self.contact_links,
            "gcp": {
                "link": self.description.root,
                "position": pos.round(6).tolist(),
                "quaternion_xyzw": quat.round(6).tolist(),
            },
            "max_aperture": round(self.max_aperture, 6),
            "source": self.source,
        }

    def __repr__(self) -> str:
        return f"Hand({self.name!r}, fingers={self.num_fingers}, joints={self.joint_names})"


def _in_box(P: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Indices of the columns of ``P`` (3, n) inside the axis-aligned box ``lo`` (3,) .. ``hi`` (3,)
    (bounds included); row-wise comparisons on contiguous rows, numpy's fast path."""
    return np.flatnonzero((P[0] >= lo[0]) & (P[0] <= hi[0]) & (P[1] >= lo[1]) & (P[1] <= hi[1])
                          & (P[2] >= lo[2]) & (P[2] <= hi[2]))

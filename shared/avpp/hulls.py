"""Convex hulls of hand links in half-space form, for vectorised point-in-geometry tests.

Each link's collision mesh (link frame, metres) is replaced by its convex hull
``{x : N x <= b}`` with unit outward normals ``N`` (F, 3) and offsets ``b`` (F,).
The hull contains the link, so a test against it is conservative: it may report
a collision the exact mesh would not (concave links), never miss one.
"""

from __future__ import annotations

import threading
import weakref
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from shared.errors import InvalidInput
from shared.typed import HandLike


@dataclass(frozen=True)
class Halfspaces:
    """Convex polytope ``{x : normals @ x <= offsets}``.

    normals (F, 3) unit, offsets (F,) metres, vertices (V, 3) metres.
    """

    normals: np.ndarray
    offsets: np.ndarray
    vertices: np.ndarray

    def transformed(self, T: np.ndarray) -> Halfspaces:
        """The polytope moved by the rigid transform ``T`` (4, 4)."""
        R, t = T[:3, :3], T[:3, 3]
        n = self.normals @ R.T
        return Halfspaces(n, self.offsets + n @ t, self.vertices @ R.T + t)

    def contains(self, points: np.ndarray, inflate: float | np.ndarray = 0.0) -> np.ndarray:
        """(n,) bool: ``points`` (n, 3) inside the polytope grown by ``inflate`` (scalar or (n,)) metres."""
        d = points @ self.normals.T - self.offsets[None, :]
        return (d <= np.asarray(inflate, dtype=float).reshape(-1, 1)).all(axis=1)


def hull_halfspaces(vertices: np.ndarray, decimals: int = 9) -> Halfspaces:
    """Half-space form of the convex hull of ``vertices`` (V, 3) metres (coplanar facets merged)."""
    vertices = np.asarray(vertices, dtype=float)
    try:
        hull = ConvexHull(vertices)
    except (QhullError, ValueError) as exc:
        raise InvalidInput(f"link geometry has no 3-D convex hull: {exc}") from None
    eq = hull.equations  # (F, 4): n . x + c <= 0 inside, n unit
    _, first = np.unique(np.round(eq, decimals), axis=0, return_index=True)
    eq = eq[np.sort(first)]
    return Halfspaces(eq[:, :3].copy(), -eq[:, 3].copy(), vertices[hull.vertices].copy())


_cache: weakref.WeakKeyDictionary[Any, list[tuple[str, Halfspaces]]] = weakref.WeakKeyDictionary()
_lock = threading.Lock()


def hand_hulls(hand: HandLike) -> list[tuple[str, Halfspaces]]:
    """``(link name, convex hull in the link frame)`` of each collision shape of ``hand``; cached per hand.

    Uses the hand's individual collision shapes when it exposes them (``hand.shapes`` with
    ``link``, ``mesh``, ``T_link_shape``), one hull per shape, which is tighter than one hull per
    link; otherwise one hull per link of ``Hand.link_meshes()``.
    """
    with _lock:
        try:
            cached = _cache.get(hand)
        except TypeError:
            cached = None
        if cached is not None:
            return cached
    hulls: list[tuple[str, Halfspaces]] = []
    shapes = getattr(hand, "shapes", None)
    if shapes and all(hasattr(s, a) for s in shapes for a in ("mesh", "T_link_shape", "link")):
        for shape in shapes:
            T = np.asarray(shape.T_link_shape, dtype=float)
            verts = np.asarray(shape.mesh.vertices, dtype=float) @ T[:3, :3].T + T[:3, 3]
            if len(verts) >= 4:
                hulls.append((shape.link, hull_halfspaces(verts)))
    else:
        for name, mesh in hand.link_meshes().items():
            if mesh is not None and len(getattr(mesh, "vertices", ())) >= 4:
                hulls.append((name, hull_halfspaces(np.asarray(mesh.vertices))))
    if not hulls:
        raise InvalidInput(f"hand {getattr(hand, 'name', hand)!r} has no collision geometry for AVPP")
    with _lock:
        try:
            _cache[hand] = hulls
        except TypeError:
            pass
    return hulls

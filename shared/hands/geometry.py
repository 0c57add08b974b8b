"""Collision geometry of hand links: one :class:`LinkShape` per shape of a hand file.

Each shape lives in its own *shape frame* (``T_link_shape`` from its ``origin``) and offers

* ``mesh`` : ``trimesh.Trimesh`` in the shape frame (primitives are tessellated for drawing),
* ``fcl_geometry`` : the fcl geometry, built once (primitives stay exact fcl primitives; meshes are
  ``fcl.BVHModel`` of the mesh itself),
* ``contains(points, radius)`` : vectorised test of points (n, 3) in the shape frame against the
  shape inflated by ``radius`` metres.

Point test: primitives are exact (distance to box / sphere / cylinder / capsule <= radius). Mesh shapes
use the convex hull of the mesh in half-space form ``A p <= b + radius``: exact for convex meshes with
radius 0, conservative otherwise (non-convex parts are filled, and the planes offset by ``radius``
over-cover the rounded Minkowski sum near hull edges by at most ``radius * (1/cos(theta/2) - 1)``
for a dihedral angle theta). The Panda collision meshes are convex up to 0.03 % of their volume.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any, TypeAlias

import numpy as np
import trimesh

from shared.errors import InvalidInput
from shared.geometry.pose import pos_rpy_to_pose
from shared.hands.description import BoxShape, CapsuleShape, CylinderShape, MeshShape, Origin, SphereShape

#: one collision shape of a hand file
ShapeSpec: TypeAlias = BoxShape | SphereShape | CylinderShape | CapsuleShape | MeshShape


def origin_to_pose(origin: Origin) -> np.ndarray:
    """``Origin`` -> (4, 4) pose (translation metres, extrinsic X-Y-Z rpy)."""
    return pos_rpy_to_pose(np.array([*origin.xyz, *origin.rpy], dtype=float))


@lru_cache(maxsize=64)
def _load_mesh(path: str, scale: tuple[float, float, float]) -> trimesh.Trimesh:
    try:
        mesh = trimesh.load(path, force="mesh", process=True)
    except Exception as exc:  # trimesh raises many types for unreadable files
        raise InvalidInput(f"cannot read hand mesh {Path(path).name}: {exc}") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise InvalidInput(f"hand mesh {Path(path).name} holds no triangles")
    mesh.merge_vertices()
    mesh.apply_scale(np.asarray(scale, dtype=float))
    mesh.vertices.flags.writeable = False
    return mesh


def _bvh(mesh: trimesh.Trimesh) -> Any:  # fcl.BVHModel
    import fcl

    model = fcl.BVHModel()
    model.beginModel(len(mesh.vertices), len(mesh.faces))
    model.addSubModel(np.asarray(mesh.vertices, dtype=float), np.asarray(mesh.faces, dtype=np.int32))
    model.endModel()
    return model


def hull_halfspaces(mesh: trimesh.Trimesh) -> tuple[np.ndarray, np.ndarray]:
    """Half-space form of the convex hull of ``mesh``: ``A`` (m, 3) unit normals, ``b`` (m,), ``A p <= b``.

    Coplanar hull triangles are merged, so ``m`` is the number of distinct facet planes; planes are
    sorted by facet area (largest first), which makes the shrinking-candidate test in
    :meth:`LinkShape.contains` reject most outside points after the first few planes.
    """
    hull = mesh.convex_hull
    normals = hull.face_normals
    offsets = np.einsum("ij,ij->i", normals, hull.triangles[:, 0])
    planes = np.concatenate([normals, offsets[:, None]], axis=1)
    key = np.round(planes / 1e-7).astype(np.int64)
    _, inverse = np.unique(key, axis=0, return_inverse=True)
    inverse = inverse.ravel()
    area = np.bincount(inverse, weights=hull.area_faces)
    first = np.full(area.shape, len(planes))
    np.minimum.at(first, inverse, np.arange(len(planes)))
    order = np.argsort(-area, kind="stable")
    planes = planes[first[order]]
    return np.ascontiguousarray(planes[:, :3]), np.ascontiguousarray(planes[:, 3])


_PLANE_CHUNKS = (4, 12, 48, 1 << 30)  # planes tested per round of the shrinking-candidate test
_GRID_CELLS = 96  # inside-voxel grid of a mesh hull: cells along its longest side ...
_GRID_MAX_VOXELS = 250_000  # ... at most this many voxels
_GRID_MIN_POINTS = 256  # below this many candidates the plane test alone is cheaper


@dataclass
class LinkShape:
    """One collision shape of link ``link``; ``T_link_shape`` (4, 4) places it in the link frame."""

    link: str
    spec: ShapeSpec
    T_link_shape: np.ndarray
    mesh_path: Path | None = None
    _fcl: object = field(default=None, repr=False)
    _mesh: trimesh.Trimesh | None = field(default=None, repr=False)
    _halfspaces: tuple[np.ndarray, np.ndarray] | None = field(default=None, repr=False)
    _bounds: tuple[np.ndarray, np.ndarray] | None = field(default=None, repr=False)
    _grid: tuple[np.ndarray, float, np.ndarray] | None = field(default=None, repr=False)

    @property
    def kind(self) -> str:
        return self.spec.type

    @property
    def mesh(self) -> trimesh.Trimesh:
        """The shape as a triangle mesh in the shape frame (metres); shared, copy it before changing it."""
        if self._mesh is None:
            s = self.spec
            if isinstance(s, BoxShape):
                self._mesh = trimesh.creation.box(extents=s.size)
            elif isinstance(s, SphereShape):
                self._mesh = trimesh.creation.icosphere(subdivisions=2, radius=s.radius)
            elif isinstance(s, CylinderShape):
                self._mesh = trimesh.creation.cylinder(radius=s.radius, height=s.length, sections=24)
            elif isinstance(s, CapsuleShape):
                self._mesh = trimesh.creation.capsule(height=s.length, radius=s.radius, count=[16, 16])
            else:
                self._mesh = _load_mesh(str(self.mesh_path), tuple(s.scale)).copy()
        return self._mesh

    @property
    def fcl_geometry(self) -> Any:  # fcl.BVHModel
        """fcl geometry in the shape frame, built on first use and then reused."""
        if self._fcl is None:
            import fcl

            s = self.spec
            if isinstance(s, BoxShape):
                self._fcl = fcl.Box(*s.size)
            elif isinstance(s, SphereShape):
                self._fcl = fcl.Sphere(s.radius)
            elif isinstance(s, CylinderShape):
                self._fcl = fcl.Cylinder(s.radius, s.length)
            elif isinstance(s, CapsuleShape):
                self._fcl = fcl.Capsule(s.radius, s.length)
            else:
                self._fcl = _bvh(self.mesh)
        return self._fcl

    @property
    def halfspaces(self) -> tuple[np.ndarray, np.ndarray]:
        """Convex hull of the shape's mesh as ``(A (m, 3), b (m,))``, ``A p <= b``, shape frame."""
        if self._halfspaces is None:
            self._halfspaces = hull_halfspaces(self.mesh)
        return self._halfspaces

    def bounding_sphere(self) -> tuple[np.ndarray, float]:
        """``(centre (3,), radius)`` of a sphere enclosing the shape, shape frame, metres."""
        s = self.spec
        if isinstance(s, BoxShape):
            return np.zeros(3), 0.5 * float(np.linalg.norm(s.size))
        if isinstance(s, SphereShape):
            return np.zeros(3), s.radius
        if isinstance(s, CylinderShape):
            return np.zeros(3), float(np.hypot(s.radius, s.length / 2))
        if isinstance(s, CapsuleShape):
            return np.zeros(3), s.radius + s.length / 2
        v = self.mesh.vertices
        centre = 0.5 * (v.min(axis=0) + v.max(axis=0))
        return centre, float(np.linalg.norm(v - centre, axis=1).max())

    def contains(self, points: np.ndarray, radius: float = 0.0) -> np.ndarray:
        """(n,) bool: which ``points`` (n, 3), shape frame, lie within ``radius`` of the shape.

        Exact for primitives; convex-hull half-spaces offset by ``radius`` for meshes (see module doc).
        """
        return self.contains_rows(np.asarray(points, dtype=float).T, radius)

    def contains_rows(self, P: np.ndarray, radius: float = 0.0) -> np.ndarray:
        """Same as :meth:`contains` for points given as rows ``P`` (3, n) (x, y, z), the fast layout."""
        x, y, z = np.asarray(P, dtype=float)
        s = self.spec
        r2 = radius * radius
        if isinstance(s, BoxShape):
            hx, hy, hz = 0.5 * np.asarray(s.size, dtype=float)
            dx = np.maximum(np.abs(x) - hx, 0.0)
            dy = np.maximum(np.abs(y) - hy, 0.0)
            dz = np.maximum(np.abs(z) - hz, 0.0)
            return dx * dx + dy * dy + dz * dz <= r2
        if isinstance(s, SphereShape):
            return x * x + y * y + z * z <= (s.radius + radius) ** 2
        if isinstance(s, CylinderShape):
            dr = np.maximum(np.hypot(x, y) - s.radius, 0.0)
            dz = np.maximum(np.abs(z) - s.length / 2, 0.0)
            return dr * dr + dz * dz <= r2
        if isinstance(s, CapsuleShape):
            dz = z - np.clip(z, -s.length / 2, s.length / 2)
            return x * x + y * y + dz * dz <= (s.radius + radius) ** 2
        A, b = self.halfspaces
        lo, hi = self.local_bounds
        lo, hi = lo - radius, hi + radius
        cand = np.flatnonzero(
            (x >= lo[0]) & (x <= hi[0]) & (y >= lo[1]) & (y <= hi[1]) & (z >= lo[2]) & (z <= hi[2])
        )
        out = np.zeros(x.shape, dtype=bool)
        if cand.size > _GRID_MIN_POINTS:
            # Points in voxels wholly inside the hull are inside: accept them without the plane test.
            g0, h, inside = self.inner_grid
            ijk = np.stack([np.floor((v[cand] - g0[i]) / h).astype(np.intp) for i, v in enumerate((x, y, z))])
            valid = np.all((ijk >= 0) & (ijk < np.array(inside.shape)[:, None]), axis=0)
            sure = np.zeros(cand.size, dtype=bool)
            sure[valid] = inside[ijk[0, valid], ijk[1, valid], ijk[2, valid]]
            out[cand[sure]] = True
            cand = cand[~sure]
        # Shrinking candidate set: a few large facets first reject most outside points cheaply.
        k = 0
        for chunk in _PLANE_CHUNKS:
            if cand.size == 0 or k >= len(A):
                break
            sub = np.stack([x[cand], y[cand], z[cand]])
            ok = np.logical_and.reduce(A[k : k + chunk] @ sub <= (b[k : k + chunk] + radius)[:, None], axis=0)
            cand = cand[ok]
            k += chunk
        out[cand] = True
        return out

    @property
    def inner_grid(self) -> tuple[np.ndarray, float, np.ndarray]:
        """Voxels wholly inside the convex hull: ``(origin (3,), cell size h, inside (nx, ny, nz) bool)``.

        Built once per mesh shape (shape frame): a voxel is inside when its 8 corners satisfy every
        hull half-space (exact for a convex hull). Points in inside voxels are inside the shape for any
        radius >= 0, so only the points near the hull surface need the full plane test.
        """
        if self._grid is None:
            A, b = self.halfspaces
            lo, hi = self.local_bounds
            extent = hi - lo
            h = float(max(extent.max() / _GRID_CELLS, (np.prod(extent) / _GRID_MAX_VOXELS) ** (1 / 3)))
            dims = np.maximum(np.ceil(extent / h).astype(int), 1)
            gx, gy, gz = (lo[i] + h * np.arange(dims[i] + 1) for i in range(3))
            ok = np.ones(tuple(dims + 1), dtype=bool)
            for a, offset in zip(A, b, strict=True):  # separable per plane: a.p = ax x + ay y + az z
                ok &= ((a[0] * gx)[:, None, None] + (a[1] * gy)[None, :, None]) + (a[2] * gz)[
                    None, None, :
                ] <= offset
            c = ok
            inside = (
                c[:-1, :-1, :-1]
                & c[1:, :-1, :-1]
                & c[:-1, 1:, :-1]
                & c[:-1, :-1, 1:]
                & c[1:, 1:, :-1]
                & c[1:, :-1, 1:]
                & c[:-1, 1:, 1:]
                & c[1:, 1:, 1:]
            )
            self._grid = (lo.copy(), h, inside)
        return self._grid

    @property
    def local_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned bounds ``(lo (3,), hi (3,))`` of the shape in its own frame, metres."""
        if self._bounds is None:
            s = self.spec
            if isinstance(s, BoxShape):
                half = 0.5 * np.asarray(s.size, dtype=float)
            elif isinstance(s, SphereShape):
                half = np.full(3, s.radius)
            elif isinstance(s, CylinderShape):
                half = np.array([s.radius, s.radius, s.length / 2])
            elif isinstance(s, CapsuleShape):
                half = np.array([s.radius, s.radius, s.length / 2 + s.radius])
            else:
                half = None
            if half is None:
                self._bounds = (self.mesh.bounds[0].copy(), self.mesh.bounds[1].copy())
            else:
                self._bounds = (-half, half)
        return self._bounds


def build_shapes(link: str, specs: Iterable[ShapeSpec], base_dir: Path | None) -> list[LinkShape]:
    """``LinkShape`` for each shape spec of ``link``; mesh paths resolved against ``base_dir``."""
    from shared.hands.description import resolve_mesh_path

    shapes = []
    for spec in specs:
        mesh_path = resolve_mesh_path(spec.path, base_dir) if isinstance(spec, MeshShape) else None
        shapes.append(LinkShape(link, spec, origin_to_pose(spec.origin), mesh_path))
    return shapes

"""The object model: a cleaned triangle mesh in metres plus its mass properties.

All quantities are in the *object frame*, the frame of the source mesh file
(after the URDF origin and scale are applied); the mesh is **not** re-centred,
``mass.center_of_mass`` gives the centre of mass in that frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
import trimesh


@dataclass(frozen=True)
class MassProperties:
    """Mass properties of a solid of uniform density, object frame, metres.

    Attributes
    ----------
    center_of_mass : (3,) float, metres
    principal_axes : (3, 3) float, columns are the unit principal axes of inertia
        (right-handed, ordered like ``principal_moments``).
    principal_moments : (3,) float, ascending, moments of inertia about the COM
        along ``principal_axes`` for a density of 1 kg/m^3 (so kg m^2 = m^5);
        multiply by the density for a real object, see :meth:`inertia`.
    volume : float, m^3
    max_radius : float, metres, distance from the COM to the farthest vertex
        (GraspIt's torque scale is ``1 / max_radius``).
    """

    center_of_mass: np.ndarray
    principal_axes: np.ndarray
    principal_moments: np.ndarray
    volume: float
    max_radius: float

    def inertia(self, mass: float | None = None) -> np.ndarray:
        """Inertia tensor (3, 3) about the COM in the object frame, kg m^2.

        ``mass`` in kg rescales the unit-density tensor to that total mass;
        ``None`` keeps density 1 kg/m^3.
        """
        R = self.principal_axes
        inertia = R @ np.diag(self.principal_moments) @ R.T
        if mass is not None:
            inertia = inertia * (float(mass) / self.volume)
        return inertia

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (lists of floats)."""
        return {
            "center_of_mass": [float(v) for v in self.center_of_mass],
            "principal_axes": [[float(v) for v in row] for row in self.principal_axes],
            "principal_moments": [float(v) for v in self.principal_moments],
            "volume": float(self.volume),
            "max_radius": float(self.max_radius),
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> MassProperties:
        return cls(
            center_of_mass=np.asarray(data["center_of_mass"], dtype=float),
            principal_axes=np.asarray(data["principal_axes"], dtype=float),
            principal_moments=np.asarray(data["principal_moments"], dtype=float),
            volume=float(data["volume"]),
            max_radius=float(data["max_radius"]),
        )


def mass_properties(mesh: trimesh.Trimesh) -> MassProperties:
    """Mass properties of the closed, outward-wound ``mesh`` (metres), unit density.

    Uses trimesh's exact polyhedral integrals; the principal axes come from an
    eigen-decomposition of the inertia tensor about the COM.
    """
    volume = float(mesh.volume)
    com = np.asarray(mesh.center_mass, dtype=float)
    inertia = np.asarray(mesh.moment_inertia, dtype=float)  # about the COM, density 1
    inertia = 0.5 * (inertia + inertia.T)
    moments, axes = np.linalg.eigh(inertia)
    if np.linalg.det(axes) < 0:
        axes[:, 2] *= -1.0
    max_radius = float(np.linalg.norm(mesh.vertices - com, axis=1).max())
    return MassProperties(
        center_of_mass=com,
        principal_axes=axes,
        principal_moments=moments,
        volume=volume,
        max_radius=max_radius,
    )


@dataclass(frozen=True)
class ObjectModel:
    """A graspable object: cleaned mesh, mass properties and collision model.

    Attributes
    ----------
    id, name, source, split : str
        Catalogue identity; ``source`` is ``pybullet_data``, ``user`` or ``folder``.
    mesh : trimesh.Trimesh
        Cleaned triangle mesh in the object frame, metres. Treat as read-only.
    mass : MassProperties
    watertight : bool
        Whether ``mesh`` is closed and consistently wound (has a well-defined inside).
    report : dict
        What the import did (faces before/after, fragments removed, bodies unioned,
        holes filled, ...); JSON-ready.
    """

    id: str
    name: str
    source: str
    split: str
    mesh: trimesh.Trimesh
    mass: MassProperties
    watertight: bool
    report: dict[str, Any] = field(default_factory=dict, compare=False)

    @property
    def extents(self) -> np.ndarray:
        """(3,) float, metres: axis-aligned bounding-box size in the object frame."""
        return np.asarray(self.mesh.extents, dtype=float)

    @cached_property
    def _fcl_geometry(self) -> Any:  # fcl.BVHModel
        import fcl

        vertices = np.ascontiguousarray(self.mesh.vertices, dtype=np.float64)
        faces = np.ascontiguousarray(self.mesh.faces, dtype=np.int32)
        model = fcl.BVHModel()
        model.beginModel(len(vertices), len(faces))
        model.addSubModel(vertices, faces)
        model.endModel()
        return model

    def fcl_geometry(self) -> Any:
        """The mesh as an ``fcl.BVHModel`` (object frame), built once and cached."""
        return self._fcl_geometry

    def collision_object(self, T: np.ndarray | None = None) -> Any:  # fcl.CollisionObject
        """A new ``fcl.CollisionObject`` of the mesh placed at ``T`` (4, 4), i.e. ``T_world_obj``."""
        import fcl

        T = np.eye(4) if T is None else np.asarray(T, dtype=float)
        if T.shape != (4, 4):
            raise ValueError(f"T must be (4, 4), got {T.shape}")
        return fcl.CollisionObject(self._fcl_geometry, fcl.Transform(T[:3, :3], T[:3, 3]))

    def summary(self) -> dict[str, Any]:
        """JSON-ready description: identity, extents, faces, watertight, mass properties."""
        return {
            "id": self.id,
            "name": self.name,
            "source": self.source,
            "split": self.split,
            "vertices": int(len(self.mesh.vertices)),
            "faces": int(len(self.mesh.faces)),
            "extents": [float(v) for v in self.extents],
            "bounds": [[float(v) for v in row] for row in self.mesh.bounds],
            "watertight": bool(self.watertight),
            "mass": self.mass.to_dict(),
            "report": self.report,
        }

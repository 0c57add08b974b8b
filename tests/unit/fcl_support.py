"""fcl collision objects of trimesh meshes, for the hand tests."""

from __future__ import annotations

import fcl
import numpy as np
import trimesh


def mesh_object(mesh: trimesh.Trimesh, T: np.ndarray | None = None) -> fcl.CollisionObject:
    """``mesh`` as an fcl BVH collision object at pose ``T`` (4, 4), default the identity."""
    T = np.eye(4) if T is None else T
    model = fcl.BVHModel()
    model.beginModel(len(mesh.vertices), len(mesh.faces))
    model.addSubModel(mesh.vertices, mesh.faces.astype(np.int32))
    model.endModel()
    return fcl.CollisionObject(model, fcl.Transform(T[:3, :3], T[:3, 3]))

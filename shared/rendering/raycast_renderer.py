"""trimesh ray-casting depth rendering: exact depth along each pixel-centre ray (slower, no OpenGL)."""

from __future__ import annotations

import numpy as np

from shared.geometry.camera import CameraIntrinsics
from shared.geometry.pose import invert, transform_points, transform_vectors
from shared.rendering.base import FAR, NEAR, Renderable, object_mesh_and_key, table_mesh


class RaycastRenderer:
    """Depth (H, W) float32 metres, 0 = background: first hit of each pixel-centre ray (trimesh / embree)."""

    def __init__(self, camera: CameraIntrinsics | None = None, near: float = NEAR, far: float = FAR):
        self.camera = camera or CameraIntrinsics()
        self.near, self.far = near, far
        sx, sy = self.camera.pixel_rays()
        self._dirs = np.stack([sx.ravel(), sy.ravel(), np.ones(sx.size)], axis=1)  # z = 1 per ray

    def render(self, obj: Renderable, T_cam_obj: np.ndarray,
               T_cam_table: np.ndarray | None = None) -> np.ndarray:
        mesh, _ = object_mesh_and_key(obj)
        H, W = self.camera.height, self.camera.width
        depth = np.full(H * W, np.inf)
        parts = [(mesh, np.asarray(T_cam_obj, dtype=float))]
        if T_cam_table is not None:
            parts.append((table_mesh(), np.asarray(T_cam_table, dtype=float)))
        for m, T in parts:
            T_inv = invert(T)
            origins = np.broadcast_to(T_inv[:3, 3], self._dirs.shape)
            dirs = transform_vectors(T_inv, self._dirs)
            locs, ray_idx, _ = m.ray.intersects_location(origins, dirs, multiple_hits=True)
            if len(ray_idx):
                z = transform_points(T, locs)[:, 2]
                np.minimum.at(depth, ray_idx, z)
        depth[~np.isfinite(depth) | (depth < self.near) | (depth > self.far)] = 0.0
        return depth.reshape(H, W).astype(np.float32)

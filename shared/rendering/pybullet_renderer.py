"""pybullet TinyRenderer depth rendering (DIRECT mode, no GUI).

One pybullet connection per process and thread (kept in a ``threading.local``; a forked child reconnects),
reused by every :class:`PyBulletRenderer`. Each object's mesh is written once per process to a temporary OBJ
and loaded as one visual-only body, cached by object id; rendering re-poses it with
``resetBasePositionAndOrientation`` and parks the other bodies behind the camera. The world frame is the
camera optical frame (x right, y down, z forward, metres).
"""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile
import threading

import numpy as np
import trimesh

from shared.geometry.camera import CameraIntrinsics
from shared.geometry.pose import pose_to_pos_quat
from shared.rendering.base import (
    FAR,
    NEAR,
    OPTICAL_TO_GL_EYE,
    Renderable,
    object_mesh_and_key,
    opengl_projection,
    table_mesh,
    zbuffer_to_depth,
)

_PARK_POSITION = (0.0, 0.0, -1000.0)  # behind the camera: never rendered
#: TinyRenderer samples pixel (i, j) at the pixel's corner, (i - 0.5, j + 0.5) in the camera model's
#: pixel-centre coordinates (measured with sub-pixel silhouette sweeps, tests/unit/test_render_pybullet.py);
#: the projection shifts the principal point by this so samples land on pixel centres.
TINYRENDERER_SAMPLE_OFFSET = (-0.5, 0.5)
_local = threading.local()


class _Connection:
    """A pybullet DIRECT client with its body cache (one per process and thread)."""

    def __init__(self) -> None:
        import pybullet

        self.p = pybullet
        self.pid = os.getpid()
        self.client = pybullet.connect(pybullet.DIRECT)
        self.bodies: dict[str, int] = {}
        self.visible: set[int] = set()
        self.tmpdir = tempfile.mkdtemp(prefix="depthgrasp-render-")
        atexit.register(shutil.rmtree, self.tmpdir, True)

    def body(self, key: str, mesh: trimesh.Trimesh) -> int:
        """The cached body of ``mesh`` (loaded on first use), parked out of view."""
        bid = self.bodies.get(key)
        if bid is None:
            path = os.path.join(self.tmpdir, f"{len(self.bodies):06d}.obj")
            mesh.export(path, file_type="obj", include_normals=False, include_texture=False)
            shape = self.p.createVisualShape(self.p.GEOM_MESH, fileName=path, meshScale=[1.0, 1.0, 1.0],
                                             physicsClientId=self.client)
            if shape < 0:
                from shared.errors import MeshError

                raise MeshError(f"pybullet could not load the mesh {key}")
            bid = self.p.createMultiBody(baseMass=0.0, baseVisualShapeIndex=shape,
                                         basePosition=_PARK_POSITION, physicsClientId=self.client)
            self.bodies[key] = bid
            os.remove(path)
        return bid

    def show_only(self, poses: dict[int, np.ndarray]) -> None:
        """Pose the bodies in ``poses`` ({body: T_cam_body}) and park every other visible body."""
        for bid in self.visible - set(poses):
            self.p.resetBasePositionAndOrientation(bid, _PARK_POSITION, (0, 0, 0, 1),
                                                   physicsClientId=self.client)
        for bid, T in poses.items():
            pos, quat = pose_to_pos_quat(T)
            self.p.resetBasePositionAndOrientation(bid, pos.tolist(), quat.tolist(),
                                                   physicsClientId=self.client)
        self.visible = set(poses)


def connection() -> _Connection:
    """This process and thread's pybullet connection (created on first use)."""
    conn = getattr(_local, "conn", None)
    if conn is None or conn.pid != os.getpid():
        conn = _Connection()
        _local.conn = conn
    return conn


class PyBulletRenderer:
    """Metric depth (H, W) float32 metres, 0 = background, from pybullet's TinyRenderer for ``camera``."""

    def __init__(self, camera: CameraIntrinsics | None = None, near: float = NEAR, far: float = FAR):
        self.camera = camera or CameraIntrinsics()
        self.near, self.far = near, far
        self._view = OPTICAL_TO_GL_EYE.T.reshape(-1).tolist()  # column-major
        proj = opengl_projection(self.camera, near, far, TINYRENDERER_SAMPLE_OFFSET)
        self._proj = proj.T.reshape(-1).tolist()

    def render(self, obj: Renderable, T_cam_obj: np.ndarray,
               T_cam_table: np.ndarray | None = None) -> np.ndarray:
        conn = connection()
        mesh, key = object_mesh_and_key(obj)
        poses = {conn.body(key, mesh): np.asarray(T_cam_obj, dtype=float)}
        if T_cam_table is not None:
            poses[conn.body("__table__", table_mesh())] = np.asarray(T_cam_table, dtype=float)
        conn.show_only(poses)
        W, H = self.camera.width, self.camera.height
        _, _, _, buf, _ = conn.p.getCameraImage(
            W, H, viewMatrix=self._view, projectionMatrix=self._proj, renderer=conn.p.ER_TINY_RENDERER,
            flags=conn.p.ER_NO_SEGMENTATION_MASK, shadow=0, physicsClientId=conn.client,
        )
        return zbuffer_to_depth(np.reshape(buf, (H, W)), self.near, self.far)

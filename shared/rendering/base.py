"""The renderer interface and the camera-model maths shared by the backends (which import this module;
:func:`shared.rendering.get_renderer`, the factory that imports them, lives in the package)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol, TypeAlias

import numpy as np
import trimesh

from shared.errors import InvalidInput
from shared.geometry.camera import CameraIntrinsics

if TYPE_CHECKING:
    from shared.typed import ObjectLike

#: what a renderer draws: an ``ObjectModel`` (or any object with an id and a mesh) or a bare mesh
Renderable: TypeAlias = "ObjectLike | trimesh.Trimesh"

RENDERERS = ("pybullet", "raycast")

#: default clipping planes (metres): objects are rendered between them
NEAR = 0.05
FAR = 5.0


class Renderer(Protocol):
    """Renders metric depth (H, W) float32 metres, 0 = no surface, of objects posed in the optical frame."""

    camera: CameraIntrinsics

    def render(self, obj: Renderable, T_cam_obj: np.ndarray,
               T_cam_table: np.ndarray | None = None) -> np.ndarray:
        """Depth of ``obj`` (an ``ObjectModel`` or a ``trimesh.Trimesh``) at ``T_cam_obj`` (4, 4).

        ``T_cam_table`` (4, 4) optionally adds a table plane: the plane z = 0 of that frame, its +z
        pointing towards the object side.
        """
        ...


def object_mesh_and_key(obj: Renderable) -> tuple[trimesh.Trimesh, str]:
    """The mesh (object frame, metres) of an ``ObjectModel`` or ``Trimesh`` and a cache key for it."""
    # trimesh's hash is a cached CRC of the mesh data: the key follows the content, never a memory address
    if isinstance(obj, trimesh.Trimesh):
        return obj, f"mesh-{hash(obj)}"
    mesh = getattr(obj, "mesh", None)
    if not isinstance(mesh, trimesh.Trimesh):
        raise InvalidInput(f"cannot render {type(obj).__name__}: it has no trimesh 'mesh'")
    return mesh, f"obj-{getattr(obj, 'id', '')}-{hash(mesh)}"


def opengl_projection(camera: CameraIntrinsics, near: float = NEAR, far: float = FAR,
                      sample_offset: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    """OpenGL projection matrix (4, 4) reproducing ``camera`` (pixel-centre convention).

    Eye coordinates are the optical frame with y and z negated; image row 0 is the top row. A rasteriser
    sampling pixel ``(i, j)`` at continuous image coordinates ``(i + 0.5, j + 0.5)`` (the OpenGL rule) then
    puts a point (x, y, z) of the optical frame at pixel ``(fx x / z + cx, fy y / z + cy)``.
    ``sample_offset`` (du, dv), in pixels, corrects a rasteriser that samples pixel ``(i, j)`` at
    ``(i + du, j + dv)`` of the camera model instead of at ``(i, j)``.
    """
    W, H = camera.width, camera.height
    cx = camera.cx + sample_offset[0]
    cy = camera.cy + sample_offset[1]
    P = np.zeros((4, 4))
    P[0, 0] = 2.0 * camera.fx / W
    P[0, 2] = 1.0 - 2.0 * (cx + 0.5) / W
    P[1, 1] = 2.0 * camera.fy / H
    P[1, 2] = 2.0 * (cy + 0.5) / H - 1.0
    P[2, 2] = -(far + near) / (far - near)
    P[2, 3] = -2.0 * far * near / (far - near)
    P[3, 2] = -1.0
    return P


#: view matrix (4, 4) when the world frame is the optical frame: eye = diag(1, -1, -1) optical
OPTICAL_TO_GL_EYE = np.diag([1.0, -1.0, -1.0, 1.0])


def zbuffer_to_depth(buf: np.ndarray, near: float = NEAR, far: float = FAR) -> np.ndarray:
    """Non-linear OpenGL z-buffer in [0, 1] (H, W) -> metric depth (H, W) float32 m; background (1) -> 0."""
    buf = np.asarray(buf, dtype=np.float64)
    depth = far * near / (far - (far - near) * buf)
    depth[buf >= 1.0 - 1e-7] = 0.0
    return depth.astype(np.float32)


def table_mesh(size: float = 2.0, thickness: float = 0.01) -> trimesh.Trimesh:
    """A square slab (its top face at z = 0 of its own frame) used as the optional table plane."""
    box = trimesh.creation.box(extents=(size, size, thickness))
    box.apply_translation((0.0, 0.0, -thickness / 2))
    return box

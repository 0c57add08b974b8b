"""Depth rendering of objects in the camera optical frame.

``PyBulletRenderer`` (default, TinyRenderer) and ``RaycastRenderer`` (trimesh ray casting) share the
:class:`shared.rendering.base.Renderer` interface; :func:`get_renderer` picks one by name. Object pose
sampling is in ``shared.rendering.poses``, optional sensor noise in ``shared.rendering.noise``.

The factory lives here, not in ``base``: the backends import ``base``, so ``base`` imports none of them.
"""

from __future__ import annotations

from shared.errors import InvalidInput
from shared.geometry.camera import CameraIntrinsics
from shared.rendering.base import RENDERERS, Renderer

__all__ = ["RENDERERS", "Renderer", "get_renderer"]


def get_renderer(name: str, camera: CameraIntrinsics | None = None) -> Renderer:
    """The renderer backend ``name`` ("pybullet" or "raycast") for ``camera`` (default: training camera)."""
    camera = camera or CameraIntrinsics()
    if name == "pybullet":
        from shared.rendering.pybullet_renderer import PyBulletRenderer

        return PyBulletRenderer(camera)
    if name == "raycast":
        from shared.rendering.raycast_renderer import RaycastRenderer

        return RaycastRenderer(camera)
    raise InvalidInput(f"unknown renderer {name!r}; choose one of {', '.join(RENDERERS)}")

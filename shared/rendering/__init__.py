"""Depth rendering of objects in the camera optical frame.

``PyBulletRenderer`` (default, TinyRenderer) and ``RaycastRenderer`` (trimesh ray casting) share the
:class:`shared.rendering.base.Renderer` interface; :func:`get_renderer` picks one by name. Object pose
sampling is in ``shared.rendering.poses``, optional sensor noise in ``shared.rendering.noise``.
"""

from shared.rendering.base import RENDERERS, Renderer, get_renderer

__all__ = ["RENDERERS", "Renderer", "get_renderer"]

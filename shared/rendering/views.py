"""A random view of an object: pose it in front of the camera, render, redraw views showing too little."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from shared.errors import InvalidInput
from shared.geometry.pose import transform_points
from shared.rendering.base import Renderer
from shared.rendering.poses import PoseSamplerConfig, TableConfig, sample_object_pose, table_pose

if TYPE_CHECKING:
    from shared.typed import ObjectLike


def render_view(obj: ObjectLike, hull: np.ndarray, renderer: Renderer, pose: PoseSamplerConfig,
                rng: np.random.Generator, table: TableConfig | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``(depth (H, W) float32 m, T_cam_obj (4, 4))`` of ``obj`` covering >= ``pose.min_pixels`` pixels.

    ``hull`` (n, 3): the object's convex-hull vertices (object frame) that must stay in view; the COM is
    placed at the sampled position. With an enabled ``table`` the plane is rendered under the object and
    only the object's own pixels count. Raises :class:`InvalidInput` when no view qualifies.
    """
    cam = renderer.camera
    center = np.asarray(obj.mass.center_of_mass, dtype=float)
    with_table = table is not None and table.enabled
    for _ in range(pose.max_tries):
        try:
            T_cam_obj = sample_object_pose(hull, center, cam, pose, rng)
        except InvalidInput as exc:
            raise InvalidInput(f"object {obj.name!r} ({obj.id}): {exc.message}") from None
        T_table = (table_pose(transform_points(T_cam_obj, hull), table)
                   if table is not None and with_table else None)
        depth = renderer.render(obj, T_cam_obj, T_table)
        obj_pixels = int(np.count_nonzero(renderer.render(obj, T_cam_obj) if with_table else depth))
        if obj_pixels >= pose.min_pixels:
            return depth, T_cam_obj
    raise InvalidInput(f"object {obj.name!r} covers fewer than {pose.min_pixels} pixels in "
                       f"{pose.max_tries} views")

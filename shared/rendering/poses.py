"""Random object poses in front of the camera, and the optional table plane under the object.

The object's centre of mass is placed at distance ``d ~ U(distance - distance_range, distance +
distance_range)`` along the optical axis, shifted laterally by ``(x, y) ~ U(-lateral, lateral)^2`` metres
(scaled by d / distance), with a uniformly random rotation; poses where any convex-hull vertex projects
outside the image (minus a margin) are redrawn, and so are views covering fewer than ``min_pixels`` pixels
once rendered.
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from shared.errors import InvalidInput
from shared.geometry.camera import CameraIntrinsics
from shared.geometry.pose import make_pose, random_rotation, transform_points


class PoseSamplerConfig(BaseModel):
    """Object pose distribution in the camera optical frame (metres)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    distance: float = Field(0.42, gt=0, description="mean COM distance along the optical axis, m")
    distance_range: float = Field(0.05, ge=0, description="half-width of the uniform distance interval, m")
    lateral: float = Field(0.03, ge=0, description="max lateral COM offset at the mean distance, m")
    margin_px: int = Field(2, ge=0, description="keep the whole object this many pixels inside the image")
    min_pixels: int = Field(150, ge=1, description="redraw views covering fewer object pixels")
    max_tries: int = Field(200, ge=1)


class TableConfig(BaseModel):
    """Optional table plane touching the lowest point of the posed object (off by default).

    ``elevation_deg`` is the angle of the optical axis below the horizontal: world "up" in the optical
    frame is ``(0, -cos e, -sin e)``.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    enabled: bool = False
    elevation_deg: float = Field(45.0, ge=0, le=90)


def sample_object_pose(hull_vertices: np.ndarray, center: np.ndarray, camera: CameraIntrinsics,
                       config: PoseSamplerConfig, rng: np.random.Generator) -> np.ndarray:
    """Draw ``T_cam_obj`` (4, 4) keeping every hull vertex (n, 3, object frame) inside the image.

    ``center`` (3,) is the point (object frame, e.g. the COM) placed at the sampled position.
    Raises :class:`InvalidInput` when no pose fits within ``max_tries``.
    """
    hull_vertices = np.asarray(hull_vertices, dtype=float)
    center = np.asarray(center, dtype=float)
    m = config.margin_px
    for _ in range(config.max_tries):
        R = random_rotation(rng)
        d = config.distance + rng.uniform(-config.distance_range, config.distance_range)
        xy = rng.uniform(-config.lateral, config.lateral, 2) * (d / config.distance)
        T = make_pose(R, np.array([xy[0], xy[1], d]) - R @ center)
        if in_view(transform_points(T, hull_vertices), camera, m):
            return T
    raise InvalidInput(f"no object pose keeps the object in view after {config.max_tries} tries "
                       f"(object too large for distance {config.distance} m?)")


def in_view(points_cam: np.ndarray, camera: CameraIntrinsics, margin_px: float = 0.0) -> bool:
    """True when all ``points_cam`` (n, 3, optical frame) lie in front and project inside the image margin."""
    if np.any(points_cam[:, 2] <= 1e-3):
        return False
    uv = camera.project(points_cam)
    lo = margin_px - 0.5
    return bool(np.all((uv[:, 0] >= lo) & (uv[:, 0] <= camera.width - 0.5 - margin_px)
                       & (uv[:, 1] >= lo) & (uv[:, 1] <= camera.height - 0.5 - margin_px)))


def table_pose(vertices_cam: np.ndarray, config: TableConfig) -> np.ndarray:
    """``T_cam_table`` (4, 4): table plane z = 0 (its +z = world up) through the lowest posed vertex."""
    e = math.radians(config.elevation_deg)
    up = np.array([0.0, -math.cos(e), -math.sin(e)])
    low = vertices_cam[np.argmin(vertices_cam @ up)]
    x = np.array([1.0, 0.0, 0.0])
    y = np.cross(up, x)
    return make_pose(np.stack([x, y, up], axis=1), low)

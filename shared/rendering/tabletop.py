"""Tabletop scenes: an object resting on a table, seen by a tilted depth camera (tests and benchmarks).

World frame = table frame: the table top is the plane ``z = 0``, +Z up. The object is turned by a
random angle about Z (its mesh frame's orientation is kept otherwise), moved so that its lowest vertex
touches the table and its footprint centre lies at ``(dx, dy)`` (a few centimetres off the origin), and
the camera looks at the object's centre from ``distance`` metres with its optical axis ``tilt_deg``
degrees away from straight down (0 = top-down, 90 = level). The optical frame is x right, y down, z
forward; the image's horizontal axis stays level.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from shared.geometry.camera import CameraIntrinsics
from shared.geometry.pose import invert, make_pose, transform_points
from shared.rendering.base import Renderable, Renderer

#: two depth cameras as a robot has them (RealSense-like intrinsics)
VGA = CameraIntrinsics(640, 480, 615.0, 615.0, 319.5, 239.5)
HD = CameraIntrinsics(1280, 720, 920.0, 920.0, 639.5, 359.5)


@dataclass(frozen=True)
class TabletopScene:
    """One rendered scene: ``depth`` (H, W) float32 m (table + object), ``object_depth`` (H, W) m (the
    object alone, same pose), ``camera``, ``T_cam_obj`` and ``T_cam_table`` (4, 4), ``tilt_deg``."""

    depth: np.ndarray
    object_depth: np.ndarray
    camera: CameraIntrinsics
    T_cam_obj: np.ndarray
    T_cam_table: np.ndarray
    tilt_deg: float

    @property
    def T_table_cam(self) -> np.ndarray:
        return invert(self.T_cam_table)

    def height_above_table(self, points_cam: np.ndarray) -> np.ndarray:
        """Height (n,) metres above the table top of ``points_cam`` (n, 3), optical frame."""
        return transform_points(self.T_table_cam, np.asarray(points_cam, dtype=float).reshape(-1, 3))[:, 2]


def camera_pose(target: np.ndarray, distance: float, tilt_deg: float, azimuth_deg: float = 0.0) -> np.ndarray:
    """``T_world_cam`` (4, 4): optical axis through ``target`` (3,) world metres from ``distance`` metres,
    ``tilt_deg`` from straight down, approaching from the horizontal direction ``azimuth_deg``."""
    t, a = math.radians(tilt_deg), math.radians(azimuth_deg)
    horiz = np.array([math.cos(a), math.sin(a), 0.0])
    forward = math.sin(t) * horiz - math.cos(t) * np.array([0.0, 0.0, 1.0])
    right = np.cross(forward, np.array([0.0, 0.0, 1.0]))
    if np.linalg.norm(right) < 1e-9:  # looking straight down: any level right axis
        right = np.array([-math.sin(a), math.cos(a), 0.0])
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    R = np.stack([right, down, forward], axis=1)
    return make_pose(R, np.asarray(target, dtype=float) - distance * forward)


def object_on_table(vertices: np.ndarray, yaw: float,
                    offset_xy: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    """``T_world_obj`` (4, 4): mesh ``vertices`` (n, 3) turned by ``yaw`` rad about Z, lowest vertex on
    ``z = 0``, footprint centre at ``offset_xy`` metres."""
    c, s = math.cos(yaw), math.sin(yaw)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    v = np.asarray(vertices, dtype=float) @ R.T
    lo, hi = v.min(axis=0), v.max(axis=0)
    centre = 0.5 * (lo + hi)
    return make_pose(R, np.array([offset_xy[0] - centre[0], offset_xy[1] - centre[1], -lo[2]]))


def render_tabletop(obj: Renderable, renderer: Renderer, tilt_deg: float, rng: np.random.Generator,
                    distance: float = 0.6, lateral_m: float = 0.03) -> TabletopScene:
    """Render ``obj`` (an ObjectModel or Trimesh) on the table with ``renderer`` (its camera) at
    ``tilt_deg``, a random yaw, footprint offset ``U(-lateral_m, lateral_m)^2`` and a random azimuth."""
    mesh = obj if not hasattr(obj, "mesh") else obj.mesh
    T_world_obj = object_on_table(mesh.vertices, float(rng.uniform(0, 2 * math.pi)),
                                  tuple(rng.uniform(-lateral_m, lateral_m, 2)))
    centre = transform_points(T_world_obj, mesh.bounds.mean(axis=0)[None])[0]
    T_world_cam = camera_pose(centre, distance, tilt_deg, float(rng.uniform(0, 360)))
    T_cam_world = invert(T_world_cam)
    T_cam_obj = T_cam_world @ T_world_obj
    depth = renderer.render(obj, T_cam_obj, T_cam_world)
    alone = renderer.render(obj, T_cam_obj)
    return TabletopScene(depth, alone, renderer.camera, T_cam_obj, T_cam_world, float(tilt_deg))

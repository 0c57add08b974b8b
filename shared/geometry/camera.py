"""Pinhole camera in the optical frame (x right, y down, z forward; metres).

Pixel ``(u, v)`` is column ``u``, row ``v``; integer coordinates are pixel
centres. A point ``(x, y, z)`` projects to ``u = fx * x / z + cx``,
``v = fy * y / z + cy``. Depth images are (H, W) float metres with 0 = invalid.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any, Literal, overload

import numpy as np
from numpy.typing import NDArray

from shared.errors import InvalidInput

DEFAULT_SIZE = 200
DEFAULT_VFOV_DEG = 45.0


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics: image ``width`` x ``height`` pixels; focal lengths, principal point in pixels."""

    width: int = DEFAULT_SIZE
    height: int = DEFAULT_SIZE
    fx: float = (DEFAULT_SIZE / 2) / math.tan(math.radians(DEFAULT_VFOV_DEG) / 2)
    fy: float = (DEFAULT_SIZE / 2) / math.tan(math.radians(DEFAULT_VFOV_DEG) / 2)
    cx: float = DEFAULT_SIZE / 2 - 0.5
    cy: float = DEFAULT_SIZE / 2 - 0.5

    def __post_init__(self) -> None:
        if self.width <= 0 or self.height <= 0:
            raise InvalidInput(f"camera size must be positive, got {self.width} x {self.height}")
        for name in ("fx", "fy"):
            value = getattr(self, name)
            if not math.isfinite(value) or value <= 0:
                raise InvalidInput(f"camera {name} must be a positive finite number, got {value}")
        for name in ("cx", "cy"):
            if not math.isfinite(getattr(self, name)):
                raise InvalidInput(f"camera {name} must be finite")

    @classmethod
    def from_fov(cls, width: int, height: int, vfov_deg: float) -> CameraIntrinsics:
        """Square pixels, principal point at the image centre, vertical field of view in degrees."""
        if not (math.isfinite(vfov_deg) and 0.0 < vfov_deg < 180.0):
            raise InvalidInput(f"vertical field of view must lie in (0, 180) degrees, got {vfov_deg}")
        f = (height / 2) / math.tan(math.radians(vfov_deg) / 2)
        return cls(width, height, f, f, width / 2 - 0.5, height / 2 - 0.5)

    @classmethod
    def from_K(cls, width: int, height: int, K: np.ndarray | list[float]) -> CameraIntrinsics:
        """From a 3 x 3 matrix or 9 row-major numbers (ROS ``K``)."""
        K = np.asarray(K, dtype=float)
        if K.size != 9:
            raise InvalidInput(f"camera matrix K needs 3 x 3 = 9 numbers, got {K.size}")
        K = K.reshape(3, 3)
        return cls(width, height, float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]))

    @property
    def K(self) -> np.ndarray:
        """(3, 3) intrinsic matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def vfov(self) -> float:
        """Vertical field of view in radians (for a centred principal point)."""
        return 2.0 * math.atan((self.height / 2) / self.fy)

    def to_dict(self) -> dict:
        return asdict(self)

    def pixel_rays(self) -> tuple[np.ndarray, np.ndarray]:
        """Per-pixel ray slopes ``(x/z, y/z)``, each (H, W)."""
        u = (np.arange(self.width) - self.cx) / self.fx
        v = (np.arange(self.height) - self.cy) / self.fy
        return np.broadcast_to(u[None, :], (self.height, self.width)), np.broadcast_to(
            v[:, None], (self.height, self.width)
        )

    @overload
    def backproject(
        self, depth: np.ndarray, return_pixels: Literal[False] = False
    ) -> NDArray[np.float64]: ...

    @overload
    def backproject(
        self, depth: np.ndarray, return_pixels: Literal[True]
    ) -> tuple[NDArray[np.float64], NDArray[Any]]: ...

    def backproject(
        self, depth: np.ndarray, return_pixels: bool = False
    ) -> NDArray[np.float64] | tuple[NDArray[np.float64], NDArray[Any]]:
        """Valid pixels of ``depth`` (H, W) metres -> points (n, 3) in the optical frame.

        With ``return_pixels`` also returns (n, 2) int ``(u, v)``. Pixels with depth
        <= 0 or non-finite are skipped.
        """
        depth = np.asarray(depth)
        if depth.shape != (self.height, self.width):
            raise InvalidInput(
                f"depth image is {depth.shape[1]} x {depth.shape[0]} but the camera is "
                f"{self.width} x {self.height}"
            )
        v, u = np.nonzero(np.isfinite(depth) & (depth > 0))
        z = depth[v, u].astype(float)
        pts = np.stack([(u - self.cx) / self.fx * z, (v - self.cy) / self.fy * z, z], axis=1)
        if return_pixels:
            return pts, np.stack([u, v], axis=1)
        return pts

    def project(self, points: np.ndarray) -> np.ndarray:
        """Points (n, 3) in the optical frame -> pixel coordinates (n, 2) float ``(u, v)``."""
        points = np.asarray(points, dtype=float)
        z = points[:, 2]
        return np.stack([self.fx * points[:, 0] / z + self.cx, self.fy * points[:, 1] / z + self.cy], axis=1)

    def scaled(self, factor: float) -> CameraIntrinsics:
        """Intrinsics of the image resized by ``factor`` (pixel-centre convention kept).

        The new size is rounded to whole pixels, and each axis is scaled by the factor that rounding
        really gives (``new_width / width``, ``new_height / height``), as an image resize does.
        """
        if not (math.isfinite(factor) and factor > 0):
            raise InvalidInput(f"scale factor must be a positive number, got {factor}")
        w = max(1, round(self.width * factor))
        h = max(1, round(self.height * factor))
        sx, sy = w / self.width, h / self.height
        return CameraIntrinsics(
            w, h, self.fx * sx, self.fy * sy, (self.cx + 0.5) * sx - 0.5, (self.cy + 0.5) * sy - 0.5
        )

    def cropped(self, u0: int, v0: int, width: int, height: int) -> CameraIntrinsics:
        """Intrinsics of the ``width`` x ``height`` crop whose top-left pixel is ``(u0, v0)``."""
        return CameraIntrinsics(width, height, self.fx, self.fy, self.cx - u0, self.cy - v0)

"""Support-plane (table) detection in a depth image: RANSAC on the back-projected points.

A robot's depth camera sees the object standing on a table: the table is most of the valid pixels
and joins the object in one depth cluster. :func:`find_support_plane` fits the dominant plane of the
back-projected points (optical frame, metres) with a vectorised RANSAC (all hypotheses scored in one
array operation on a random subsample, then a least-squares refit on the inliers of every point) and
accepts it as a *support* plane only when it looks like one:

* its inliers cover at least ``min_area_m2`` of surface (each pixel's footprint ``z^2 / (fx fy cos)``
  is not needed: the count of inlier pixels times ``z^2 / (fx fy)`` is the area seen, a lower bound);
* its inliers reach the image border (``min_border_fraction`` of the valid border pixels): a table
  runs out of the picture, the face of an object framed in the image does not;
* some valid points lie above it (on the camera's side), where the object stands.

A :class:`Plane` is ``n . p + offset = 0`` with the unit normal ``n`` (3,) pointing to the camera's
side (the optical centre has height ``offset > 0``): :meth:`Plane.height` is the signed distance of
points above the plane, metres. A known table (``TableSpec``) gives a plane directly, without a fit.
Every random draw comes from a ``numpy.random.Generator``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shared.errors import InvalidInput
from shared.geometry.camera import CameraIntrinsics

REFIT_POINTS = 20000  # least-squares refits use at most this many random inliers
FIT_PIXELS = 40000  # the fit sees about this many pixels of a larger image (a regular subsample)


@dataclass(frozen=True)
class PlaneConfig:
    """RANSAC and acceptance settings (metres, counts, fractions).

    The inlier band is ``threshold_m + threshold_rel * z`` (depth noise grows with depth);
    ``iterations`` hypotheses are scored on ``sample_points`` random points; ``max_planes`` planes
    may be removed one after the other (a table and a wall behind it); ``seed`` seeds the Generator
    when the caller gives none (the result is then reproducible for one image).
    """

    enabled: bool = True
    iterations: int = 128
    sample_points: int = 2000
    threshold_m: float = 0.003
    threshold_rel: float = 0.006
    refits: int = 2
    min_area_m2: float = 0.02
    min_border_fraction: float = 0.05
    min_inlier_fraction: float = 0.3
    max_planes: int = 2
    seed: int = 0

    def __post_init__(self) -> None:
        if self.iterations < 1 or self.sample_points < 3 or self.max_planes < 0:
            raise InvalidInput("plane fit needs iterations >= 1, sample_points >= 3, max_planes >= 0")
        if not (self.threshold_m > 0 and self.threshold_rel >= 0 and self.min_area_m2 >= 0):
            raise InvalidInput("plane fit thresholds must be positive")


@dataclass(frozen=True)
class Plane:
    """The plane ``normal . p + offset = 0`` in the camera optical frame.

    ``normal`` (3,) unit, towards the camera's side; ``offset`` metres (the optical centre's height
    above the plane); ``source``: ``"fitted"`` (RANSAC) or ``"request"`` (a given table);
    ``inliers``: pixels on it (0 when given); ``area_m2``: the surface seen on it.
    """

    normal: np.ndarray
    offset: float
    source: str = "fitted"
    inliers: int = 0
    area_m2: float = 0.0

    def height(self, points: np.ndarray) -> np.ndarray:
        """Signed distance (n,) metres of ``points`` (n, 3) above the plane (camera side positive)."""
        p = np.asarray(points, dtype=float).reshape(-1, 3)
        return p @ self.normal + self.offset

    def height_image(self, depth: np.ndarray, camera: CameraIntrinsics) -> np.ndarray:
        """Height (H, W) float32 metres above the plane of every pixel of ``depth`` (H, W) m (invalid: +inf).

        Separable: the ray's height rate ``n . (x/z, y/z, 1)`` is a row term plus a column term."""
        n = self.normal
        cols = (n[0] * (np.arange(camera.width) - camera.cx) / camera.fx).astype(np.float32)
        rows = (n[1] * (np.arange(camera.height) - camera.cy) / camera.fy + n[2]).astype(np.float32)
        z = np.asarray(depth, dtype=np.float32)
        h = (rows[:, None] + cols[None, :]) * z + np.float32(self.offset)
        h[z <= 0] = np.inf
        return h

    def height_pixels(self, u: np.ndarray, v: np.ndarray, z: np.ndarray,
                      camera: CameraIntrinsics) -> np.ndarray:
        """Height (n,) metres above the plane of pixels ``(u, v)`` (n,) at depths ``z`` (n,) metres."""
        n = self.normal
        z = np.asarray(z, dtype=np.float64)
        sx = (np.asarray(u) - camera.cx) / camera.fx
        sy = (np.asarray(v) - camera.cy) / camera.fy
        rate = n[0] * sx + n[1] * sy + n[2]
        return rate * z + self.offset

    def tilt_deg(self) -> float:
        """Angle (degrees) between the optical axis and the plane's downward normal (0 = straight down)."""
        return float(np.degrees(np.arccos(np.clip(-self.normal[2], -1.0, 1.0))))

    def to_dict(self) -> dict:
        return {"normal": [float(x) for x in self.normal], "offset_m": float(self.offset),
                "source": self.source, "inlier_pixels": int(self.inliers),
                "area_m2": round(float(self.area_m2), 5), "tilt_deg": round(self.tilt_deg(), 2)}


def plane_from_table(T_table_cam: np.ndarray | None, height: float) -> Plane:
    """The table of a request as a :class:`Plane`: ``z = height`` of the frame ``T_table_cam`` (4, 4,
    +Z up), or, without a transform, ``-y = height`` along the camera's up axis (optical ``-y``)."""
    if T_table_cam is None:
        normal, offset = np.array([0.0, -1.0, 0.0]), -float(height)
    else:
        T = np.asarray(T_table_cam, dtype=float)
        normal, offset = T[2, :3].copy(), float(T[2, 3]) - float(height)
    return Plane(normal, offset, "request")  # +Z up as given (a camera below the table keeps nothing)


def _thresholds(z: np.ndarray, config: PlaneConfig) -> np.ndarray:
    return config.threshold_m + config.threshold_rel * z


def ransac_plane(points: np.ndarray, rng: np.random.Generator, config: PlaneConfig = PlaneConfig()):
    """Dominant plane of ``points`` (n, 3) metres: ``(normal (3,), offset, inlier mask (n,))`` or None.

    ``config.iterations`` three-point hypotheses, scored at once on ``config.sample_points`` random
    points (inlier band grows with depth), then ``config.refits`` least-squares refits on the inliers
    of all points. The normal points towards the optical centre.
    """
    points = np.asarray(points, dtype=np.float64)
    n = points.shape[0]
    if n < 3:
        return None
    sample = points[rng.choice(n, size=min(n, config.sample_points), replace=False)]
    m = sample.shape[0]
    tri = rng.integers(0, m, size=(config.iterations, 3))
    a, b, c = sample[tri[:, 0]], sample[tri[:, 1]], sample[tri[:, 2]]
    normals = np.cross(b - a, c - a)
    norms = np.linalg.norm(normals, axis=1)
    ok = norms > 1e-12
    if not ok.any():
        return None
    normals = normals[ok] / norms[ok, None]
    offsets = -(normals * a[ok]).sum(axis=1)
    dist = np.abs(sample @ normals.T + offsets)  # (m, k)
    scores = (dist < _thresholds(sample[:, 2], config)[:, None]).sum(axis=0)
    best = int(np.argmax(scores))
    normal, offset = normals[best], float(offsets[best])
    band = _thresholds(points[:, 2], config)
    inliers = np.abs(points @ normal + offset) < band
    for _ in range(config.refits):
        idx = np.flatnonzero(inliers)
        if idx.size < 3:
            break
        if idx.size > REFIT_POINTS:
            idx = rng.choice(idx, size=REFIT_POINTS, replace=False)
        q = points[idx]
        centre = q.mean(axis=0)
        d = q - centre
        _, vecs = np.linalg.eigh(d.T @ d)  # smallest eigenvector of the scatter = the plane normal
        normal = vecs[:, 0]
        offset = -float(normal @ centre)
        inliers = np.abs(points @ normal + offset) < band
    if offset < 0:
        normal, offset = -normal, -offset
    return normal, offset, inliers


def _border(shape: tuple[int, int]) -> np.ndarray:
    mask = np.zeros(shape, bool)
    mask[0, :] = mask[-1, :] = mask[:, 0] = mask[:, -1] = True
    return mask


def find_support_plane(
    depth: np.ndarray,
    camera: CameraIntrinsics,
    config: PlaneConfig = PlaneConfig(),
    rng: np.random.Generator | None = None,
) -> Plane | None:
    """The support plane of ``depth`` (H, W) metres, or None when none passes the acceptance tests
    (module doc). ``rng`` defaults to ``numpy.random.default_rng(config.seed)``.

    The fit uses every ``stride``-th pixel of each row and column (at most about ``FIT_PIXELS`` of
    them); the border test uses every border pixel of the full image. An image without a valid border
    pixel (an object framed in the picture) can hold no support plane: None at once, nothing drawn from
    ``rng``.
    """
    if not config.enabled:
        return None
    depth = np.asarray(depth, dtype=np.float32)
    bv, bu = np.nonzero(_border(depth.shape) & (depth > 0))
    if bv.size == 0:  # no valid border pixel: the border test below refuses any plane (an object-only view)
        return None
    rng = np.random.default_rng(config.seed) if rng is None else rng
    H, W = depth.shape
    stride = max(1, int(np.ceil(np.sqrt(H * W / FIT_PIXELS))))
    sub = depth[::stride, ::stride]
    v, u = np.nonzero(sub > 0)
    z = sub[v, u].astype(np.float64)
    x = (u * stride - camera.cx) / camera.fx * z
    points = np.stack([x, (v * stride - camera.cy) / camera.fy * z, z], 1)
    if points.shape[0] < 50:
        return None
    fit = ransac_plane(points, rng, config)
    if fit is None:
        return None
    normal, offset, inliers = fit
    count = int(inliers.sum())
    if count < config.min_inlier_fraction * points.shape[0]:
        return None
    zi = points[inliers, 2]
    area = float((zi * zi).sum() * stride * stride / (camera.fx * camera.fy))
    if area < config.min_area_m2:
        return None
    plane = Plane(normal, offset, "fitted", count * stride * stride, area)
    zb = depth[bv, bu].astype(np.float64)
    h_border = plane.height_pixels(bu, bv, zb, camera)
    if (np.abs(h_border) < _thresholds(zb, config)).sum() < config.min_border_fraction * bv.size:
        return None
    if not (points @ normal + offset > _thresholds(points[:, 2], config)).any():
        return None
    return plane


def remove_plane(depth: np.ndarray, camera: CameraIntrinsics, plane: Plane, margin_m: float,
                 margin_rel: float = 0.0) -> np.ndarray:
    """Copy of ``depth`` (H, W) metres without the pixels at most ``max(margin_m, margin_rel * z)``
    above ``plane`` (the plane itself and everything beyond it)."""
    depth = np.asarray(depth, dtype=np.float32)
    margin = np.maximum(np.float32(margin_m), np.float32(margin_rel) * depth)
    keep = plane.height_image(depth, camera) > margin  # invalid pixels are +inf but stay 0
    return np.where(keep, depth, np.float32(0))

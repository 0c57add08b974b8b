"""Resampling an arbitrary depth camera to the network's training camera, and back.

The network was trained on 200 x 200 images of the training camera ``C_t``
(intrinsics ``K_t``: 45 degree vertical FOV, ``cx = cy = 99.5``) looking at an
object about 0.42 m away near its optical axis. An upload comes from a camera
``C`` with intrinsics ``K`` of any size. We build a **virtual camera** ``V`` with

* the same optical centre as ``C`` (no translation),
* the training intrinsics ``K_t``,
* a rotation ``R_cam_V`` (3, 3) that turns its optical axis onto the object's
  centroid ``c`` (the smallest rotation taking ``e_z`` to ``c / |c|``), so the
  object appears centred, as in training ("crop around the object"), at the
  training camera's pixel scale ("scale").

Since ``V`` and ``C`` share their centre, the warp is exact up to sampling: for a
virtual pixel ``(u, v)`` the ray ``d_V = K_t^-1 [u, v, 1]`` maps to ``d_C = R_cam_V d_V``
and to the source pixel ``(u', v') = pi(K d_C)``; its depth gives the point
``p_C = z_C(u', v') K^-1 [u', v', 1]`` whose virtual depth is ``z_V = (R_cam_V^T p_C)_z``.
Sampling is nearest-neighbour, so invalid pixels (0) never blend with valid ones.

A grasp predicted in the virtual frame, ``T_V_gcp`` (4, 4), maps back to the
camera frame by the pure rotation ``T_cam_gcp = [[R_cam_V, 0], [0, 1]] @ T_V_gcp``
(metres; the optical centre is shared). When the upload already has the
training intrinsics (mode ``"auto"``), ``R_cam_V = I`` and the image passes unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from shared.errors import InvalidInput
from shared.geometry.camera import CameraIntrinsics

RecenterMode = Literal["auto", "always", "never", "soft"]

#: "soft" recentring leaves an object this far off the optical axis (degrees) where it is: the training
#: views had their object up to about 4 degrees off the axis (lateral 0.03 m at 0.42 m)
SOFT_RECENTRE_DEG = 4.0


@dataclass(frozen=True)
class Resampled:
    """The network's view: ``depth`` (h, w) float32 metres in the virtual frame ``V``,
    ``camera`` its intrinsics (the training camera), ``R_cam_V`` (3, 3) and ``identity``."""

    depth: np.ndarray
    camera: CameraIntrinsics
    R_cam_V: np.ndarray
    identity: bool

    @property
    def T_cam_V(self) -> np.ndarray:
        """(4, 4) pose of the virtual camera in the upload camera frame (rotation only)."""
        T = np.eye(4)
        T[:3, :3] = self.R_cam_V
        return T

    def to_camera(self, T_V_gcp: np.ndarray) -> np.ndarray:
        """Grasp pose(s) (..., 4, 4) in the virtual frame -> the upload camera frame."""
        return self.T_cam_V @ np.asarray(T_V_gcp, dtype=float)


def rotation_onto(direction: np.ndarray) -> np.ndarray:
    """Smallest rotation (3, 3) taking ``e_z`` onto the unit vector along ``direction`` (3,)."""
    d = np.asarray(direction, dtype=float)
    n = np.linalg.norm(d)
    if not np.isfinite(n) or n == 0:
        raise InvalidInput("cannot aim the virtual camera: object centroid is at the optical centre")
    d = d / n
    z = np.array([0.0, 0.0, 1.0])
    v = np.cross(z, d)
    c = float(np.dot(z, d))
    if c < -1 + 1e-12:
        return np.diag([1.0, -1.0, -1.0])
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx / (1.0 + c)


def partial_rotation_onto(direction: np.ndarray, free_deg: float) -> np.ndarray:
    """Rotation (3, 3) about ``e_z x direction`` by ``max(0, angle - free_deg)``, ``angle`` the angle
    between ``e_z`` and ``direction`` (3,): continuous in ``direction``, the identity near the axis."""
    d = np.asarray(direction, dtype=float)
    n = np.linalg.norm(d)
    if not np.isfinite(n) or n == 0:
        raise InvalidInput("cannot aim the virtual camera: object centroid is at the optical centre")
    d = d / n
    angle = float(np.arccos(np.clip(d[2], -1.0, 1.0)))
    turn = max(0.0, angle - np.radians(free_deg))
    axis = np.array([-d[1], d[0], 0.0])  # e_z x d
    norm = np.linalg.norm(axis)
    if turn == 0.0 or norm < 1e-12:
        return np.eye(3) if turn == 0.0 else rotation_onto(d)
    k = axis / norm
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(turn) * K + (1 - np.cos(turn)) * K @ K


def same_intrinsics(a: CameraIntrinsics, b: CameraIntrinsics, tol: float = 1e-6) -> bool:
    """True when ``a`` and ``b`` have the same size and (within ``tol`` pixels) focal lengths and centre."""
    return (a.width, a.height) == (b.width, b.height) and all(
        abs(getattr(a, k) - getattr(b, k)) <= tol for k in ("fx", "fy", "cx", "cy")
    )


def _exactly_identity(camera: CameraIntrinsics, target: CameraIntrinsics, R: np.ndarray) -> bool:
    """True when ``target`` has exactly ``camera``'s intrinsics and ``R`` is exactly the identity: then
    :func:`warp_depth` keeps every finite positive pixel where it is, with its value, and zeroes the rest."""
    same = (camera.width, camera.height, camera.fx, camera.fy, camera.cx, camera.cy) == (
        target.width, target.height, target.fx, target.fy, target.cx, target.cy)
    return same and bool(np.array_equal(R, np.eye(3)))


def warp_depth(depth: np.ndarray, camera: CameraIntrinsics, target: CameraIntrinsics, R_cam_V: np.ndarray):
    """Render ``depth`` (H, W) metres of ``camera`` as seen by ``target`` rotated by ``R_cam_V``.

    Returns (target.height, target.width) float32 metres in the virtual frame, 0 = invalid.
    """
    depth = np.asarray(depth, dtype=np.float32)
    R = np.asarray(R_cam_V, dtype=float)
    sx, sy = target.pixel_rays()
    # ray of each virtual pixel in C: R @ (sx, sy, 1), written per component (h, w)
    xc = R[0, 0] * sx + R[0, 1] * sy + R[0, 2]
    yc = R[1, 0] * sx + R[1, 1] * sy + R[1, 2]
    zc = R[2, 0] * sx + R[2, 1] * sy + R[2, 2]
    ahead = zc > 1e-9
    safe = np.where(ahead, zc, 1.0)
    u = camera.fx * xc / safe + camera.cx
    v = camera.fy * yc / safe + camera.cy
    ui = np.rint(u).astype(np.int64)
    vi = np.rint(v).astype(np.int64)
    inside = ahead & (ui >= 0) & (ui < camera.width) & (vi >= 0) & (vi < camera.height)
    ui = np.where(inside, ui, 0)
    vi = np.where(inside, vi, 0)
    z_src = np.where(inside, depth[vi, ui], 0.0).astype(float)
    # source point of pixel (ui, vi) in C, then its depth along V's optical axis: row 3 of R^T = column 3 of R
    px = (ui - camera.cx) / camera.fx * z_src
    py = (vi - camera.cy) / camera.fy * z_src
    z_V = R[0, 2] * px + R[1, 2] * py + R[2, 2] * z_src
    out = np.where((z_src > 0) & (z_V > 0), z_V, 0.0)
    return out.astype(np.float32)


def resample_to_network(
    depth: np.ndarray,
    camera: CameraIntrinsics,
    target: CameraIntrinsics | None = None,
    mode: RecenterMode = "auto",
) -> Resampled:
    """Map the object-only ``depth`` (H, W) metres of ``camera`` to the network's input.

    ``target`` defaults to the training camera (``CameraIntrinsics()``). ``mode``:
    ``"auto"`` passes an image that already has the target intrinsics through
    unchanged and recentres every other one; ``"always"`` always recentres;
    ``"never"`` keeps the orientation (pure intrinsics change: crop and scale); ``"soft"`` turns the
    virtual camera towards the object's centroid only by the part of its angle off the axis beyond
    :data:`SOFT_RECENTRE_DEG` (:func:`partial_rotation_onto`), so the result is continuous in the
    intrinsics and in the object's position, and a training-camera image of a centred object passes
    unchanged (the inference pipeline uses this mode).
    """
    target = target or CameraIntrinsics()
    depth = np.asarray(depth, dtype=np.float32)
    if depth.shape != (camera.height, camera.width):
        raise InvalidInput(
            f"depth is {depth.shape[1]} x {depth.shape[0]}, camera is {camera.width} x {camera.height}"
        )
    if mode == "auto" and same_intrinsics(camera, target):
        return Resampled(depth.copy(), target, np.eye(3), True)
    if mode == "never":
        R = np.eye(3)
    else:
        points = camera.backproject(depth)
        if points.shape[0] == 0:
            raise InvalidInput("depth image has no valid (non-zero) pixels: no object to grasp")
        centroid = points.mean(axis=0)
        R = partial_rotation_onto(centroid, SOFT_RECENTRE_DEG) if mode == "soft" else rotation_onto(centroid)
    if _exactly_identity(camera, target, R):  # warp_depth would map every pixel onto itself
        out = np.where(np.isfinite(depth) & (depth > 0), depth, np.float32(0)).astype(np.float32)
    else:
        out = warp_depth(depth, camera, target, R)
    if not (out > 0).any():
        raise InvalidInput("the object falls outside the network's field of view after resampling")
    return Resampled(out, target, R, False)

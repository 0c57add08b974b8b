"""Rigid transforms and their parameterisations.

Conventions used everywhere in depthgrasp:

* A pose ``T_a_b`` is a (4, 4) float homogeneous matrix mapping points in frame
  ``b`` to frame ``a`` (``p_a = T_a_b @ p_b``); translations in metres.
* Quaternions are ``(x, y, z, w)`` (scipy's order).
* Roll-pitch-yaw ``(roll, pitch, yaw)`` in radians are **extrinsic X-Y-Z**
  (fixed axes): ``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)``, the URDF / ROS
  convention; scipy's ``Rotation.from_euler("xyz", ...)`` (lower case).
* A 6-vector grasp is ``(x, y, z, roll, pitch, yaw)``.

All functions accept a single pose or a batch with leading dimensions.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from shared.errors import InvalidInput

RPY_CONVENTION = "xyz"  # scipy lower case = extrinsic (fixed-axis) X, then Y, then Z


def make_pose(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    """Build ``T`` (..., 4, 4) from ``rotation`` (..., 3, 3) and ``translation`` (..., 3)."""
    rotation = np.asarray(rotation, dtype=float)
    translation = np.asarray(translation, dtype=float)
    shape = np.broadcast_shapes(rotation.shape[:-2], translation.shape[:-1])
    T = np.zeros(shape + (4, 4))
    T[..., :3, :3] = rotation
    T[..., :3, 3] = translation
    T[..., 3, 3] = 1.0
    return T


def not_rigid(
    T: ArrayLike, atol: float = 1e-6, rtol: float = 1e-5, row_atol: float = 1e-8
) -> NDArray[np.bool_]:
    """(...,) bool: which of ``T`` (..., 4, 4) are not finite rigid transforms.

    Rigid: every entry finite, ``R^T R = I`` within ``atol`` + ``rtol`` (``np.isclose``), ``det R >= 0``
    (no reflection) and a last row ``0 0 0 1`` within ``row_atol`` + ``rtol``. The defaults are
    ``np.allclose``'s (``atol=1e-6`` on the rotation); ``rtol=0, row_atol=0`` makes the rotation test
    a plain max-abs-error bound and the last row exact.
    """
    T = np.asarray(T, dtype=float)
    if T.shape == (4, 4):
        return np.asarray(not _one_rigid(T.tolist(), atol, rtol, row_atol))
    finite = np.isfinite(T).all(axis=(-2, -1))
    T = np.where(finite[..., None, None], T, np.eye(4))
    R = T[..., :3, :3]
    RtR = np.swapaxes(R, -1, -2) @ R
    orthonormal = np.isclose(RtR, np.eye(3), rtol=rtol, atol=atol).all(axis=(-2, -1))
    last_row = np.isclose(T[..., 3, :], [0.0, 0.0, 0.0, 1.0], rtol=rtol, atol=row_atol).all(axis=-1)
    return ~(finite & orthonormal & (np.linalg.det(R) >= 0) & last_row)


def _one_rigid(T: list[list[float]], atol: float, rtol: float, row_atol: float) -> bool:
    """:func:`not_rigid`'s test, negated, of one pose ``T`` (4 rows of 4 floats) in plain Python (a pose is
    checked on every AVPP call, where numpy's per-call overhead was most of the cost): ``|a - b| <= atol +
    rtol |b|`` is np.isclose's test for finite ``b``, and the sign of the triple product is that of det R."""
    if not all(math.isfinite(x) for row in T for x in row):
        return False
    cols = [[T[0][j], T[1][j], T[2][j]] for j in range(3)]
    for i in range(3):
        for j in range(3):
            dot = cols[i][0] * cols[j][0] + cols[i][1] * cols[j][1] + cols[i][2] * cols[j][2]
            target = 1.0 if i == j else 0.0
            if not abs(dot - target) <= atol + rtol * target:
                return False
    if not all(abs(x - t) <= row_atol + rtol * t for x, t in zip(T[3], (0.0, 0.0, 0.0, 1.0), strict=True)):
        return False
    (a, b, c), (d, e, f), (g, h, k) = cols
    return (b * f - c * e) * g + (c * d - a * f) * h + (a * e - b * d) * k >= 0


def as_rigid(T: ArrayLike, what: str = "pose", atol: float = 1e-6, rtol: float = 1e-5,
             row_atol: float = 1e-8) -> NDArray[np.float64]:
    """``T`` as a (4, 4) float rigid transform (:func:`not_rigid`), else ``InvalidInput`` about ``what``."""
    T = np.asarray(T, dtype=float)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise InvalidInput(f"{what} must be a finite 4 x 4 matrix, got shape {T.shape}")
    if not_rigid(T, atol, rtol, row_atol):
        raise InvalidInput(f"{what} must be a rigid transform (orthonormal rotation, determinant +1, "
                           "last row 0 0 0 1)")
    return T


def invert(T: np.ndarray) -> np.ndarray:
    """Inverse of rigid transform(s) ``T`` (..., 4, 4)."""
    T = np.asarray(T, dtype=float)
    R = T[..., :3, :3]
    Rt = np.swapaxes(R, -1, -2)
    t = -np.einsum("...ij,...j->...i", Rt, T[..., :3, 3])
    return make_pose(Rt, t)


def transform_points(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply ``T`` (4, 4) to ``points`` (n, 3); returns (n, 3)."""
    T = np.asarray(T, dtype=float)
    points = np.asarray(points, dtype=float)
    return points @ T[:3, :3].T + T[:3, 3]


def transform_vectors(T: np.ndarray, vectors: np.ndarray) -> np.ndarray:
    """Rotate direction ``vectors`` (n, 3) by the rotation of ``T`` (4, 4)."""
    return np.asarray(vectors, dtype=float) @ np.asarray(T, dtype=float)[:3, :3].T


def pose_to_pos_quat(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``T`` (..., 4, 4) -> position (..., 3) metres, quaternion (..., 4) x-y-z-w (w >= 0)."""
    T = np.asarray(T, dtype=float)
    flat = T.reshape(-1, 4, 4)
    q = Rotation.from_matrix(flat[:, :3, :3]).as_quat()
    q = np.where(q[:, 3:4] < 0, -q, q)
    return T[..., :3, 3].copy(), q.reshape(T.shape[:-2] + (4,))


def pos_quat_to_pose(position: np.ndarray, quat_xyzw: np.ndarray) -> np.ndarray:
    """Position (..., 3) and quaternion (..., 4) x-y-z-w -> ``T`` (..., 4, 4)."""
    quat = np.asarray(quat_xyzw, dtype=float)
    R = Rotation.from_quat(quat.reshape(-1, 4)).as_matrix().reshape(quat.shape[:-1] + (3, 3))
    return make_pose(R, position)


def pose_to_pos_rpy(T: np.ndarray) -> np.ndarray:
    """``T`` (..., 4, 4) -> (..., 6) ``(x, y, z, roll, pitch, yaw)``, extrinsic X-Y-Z, radians."""
    T = np.asarray(T, dtype=float)
    flat = T.reshape(-1, 4, 4)
    rpy = Rotation.from_matrix(flat[:, :3, :3]).as_euler(RPY_CONVENTION)
    out = np.concatenate([flat[:, :3, 3], rpy], axis=1)
    return out.reshape(T.shape[:-2] + (6,))


def pos_rpy_to_pose(v: np.ndarray) -> np.ndarray:
    """(..., 6) ``(x, y, z, roll, pitch, yaw)`` -> ``T`` (..., 4, 4)."""
    v = np.asarray(v, dtype=float)
    flat = v.reshape(-1, 6)
    R = Rotation.from_euler(RPY_CONVENTION, flat[:, 3:]).as_matrix()
    return make_pose(R, flat[:, :3]).reshape(v.shape[:-1] + (4, 4))


def rotation_angle_between(R_a: np.ndarray, R_b: np.ndarray) -> np.ndarray:
    """Geodesic angle (radians, in [0, pi]) of ``R_a^T R_b`` for rotations (..., 3, 3)."""
    R_a = np.asarray(R_a, dtype=float)
    R_b = np.asarray(R_b, dtype=float)
    trace = np.einsum("...ij,...ij->...", R_a, R_b)  # trace(R_a^T R_b)
    return np.arccos(np.clip((trace - 1.0) / 2.0, -1.0, 1.0))


def axis_angle_difference(T_a: np.ndarray, T_b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Axis-angle difference between poses (..., 4, 4): the rotation taking ``T_a`` to ``T_b``.

    Returns ``(axis, angle)``: unit axis (..., 3) expressed in frame ``a`` and angle
    (...,) in radians in [0, pi], with ``R_b = R_a @ Rot(axis, angle)``.
    """
    T_a = np.asarray(T_a, dtype=float)
    T_b = np.asarray(T_b, dtype=float)
    shape = np.broadcast_shapes(T_a.shape[:-2], T_b.shape[:-2])
    Ra = np.broadcast_to(T_a[..., :3, :3], shape + (3, 3)).reshape(-1, 3, 3)
    Rb = np.broadcast_to(T_b[..., :3, :3], shape + (3, 3)).reshape(-1, 3, 3)
    rotvec = Rotation.from_matrix(np.swapaxes(Ra, -1, -2) @ Rb).as_rotvec()
    angle = np.linalg.norm(rotvec, axis=-1)
    axis = np.where(angle[:, None] > 1e-12, rotvec / np.maximum(angle[:, None], 1e-12), [0.0, 0.0, 1.0])
    return axis.reshape(shape + (3,)), angle.reshape(shape)


def random_rotation(rng: np.random.Generator, size: int | None = None) -> np.ndarray:
    """Uniformly random rotation matrix (3, 3), or (size, 3, 3) when ``size`` is given."""
    n = 1 if size is None else size
    q = rng.standard_normal((n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    R = Rotation.from_quat(q).as_matrix()
    return R[0] if size is None else R


def look_at(eye: ArrayLike, target: ArrayLike, up: ArrayLike = (0.0, 0.0, 1.0)) -> np.ndarray:
    """Pose ``T_world_cam`` (4, 4) of an optical frame at ``eye`` (3,) with +Z pointing at ``target`` (3,).

    Camera convention (x right, y down): +X is horizontal (perpendicular to ``up``) and +Y points
    away from ``up``, so ``up`` appears at the top of the image. When looking along ``up``, another
    reference direction is used.
    """
    eye = np.asarray(eye, dtype=float)
    z = np.asarray(target, dtype=float) - eye
    z /= np.linalg.norm(z)
    up = np.asarray(up, dtype=float)
    if abs(np.dot(up, z)) > 0.99:
        up = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(z, up)  # image right
    x /= np.linalg.norm(x)
    y = np.cross(z, x)  # image down
    return make_pose(np.stack([x, y, z], axis=1), eye)

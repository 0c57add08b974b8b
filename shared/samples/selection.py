"""Ground-truth grasp selection (paper section III-C).

Every planned grasp ``T_obj_gcp`` is moved with the object into the camera frame,
``T_cam_gcp = T_cam_obj @ T_obj_gcp``, and ranked by

    penalty_i = ||p_i - p_Phi|| / theta + axis_angle(R_i, R_Phi) / omega

(theta = 0.04 m, omega = pi / 16 in the paper: a rotation of pi/16 costs as much as 40 mm).
``axis_angle`` is the angle of the axis-angle difference ``R_Phi^T R_i``, in [0, pi]. The label is
the grasp of least penalty.

Default comfortable pose Phi (:func:`default_phi`): the GCP at the image centre, 0.42 m in front of the camera
(``p_Phi = (0, 0, 0.42)``), approaching along the optical axis, with the GCP axes aligned with the camera's:
``R_Phi = I`` (GCP z = camera +z, the approach direction away from the camera; GCP x = image right,
GCP y = image down), so a parallel gripper that closes along GCP y (the panda) closes along the image's
vertical axis.
"""

from __future__ import annotations

import math

import numpy as np

from shared.errors import InvalidInput
from shared.geometry.pose import make_pose

THETA = 0.04
OMEGA = math.pi / 16


def default_phi(distance: float = 0.42) -> np.ndarray:
    """``T_cam_phi`` (4, 4): GCP on the optical axis at ``distance`` m, axes aligned with the camera's."""
    return make_pose(np.eye(3), np.array([0.0, 0.0, distance]))


def grasps_in_camera(T_cam_obj: np.ndarray, T_obj_grasps: np.ndarray) -> np.ndarray:
    """``T_cam_gcp`` (n, 4, 4) of grasps ``T_obj_gcp`` (n, 4, 4) for the object at ``T_cam_obj`` (4, 4)."""
    return np.einsum("ij,njk->nik", np.asarray(T_cam_obj, dtype=float), np.asarray(T_obj_grasps, dtype=float))


def penalties(T_cam_grasps: np.ndarray, phi: np.ndarray, theta: float = THETA,
              omega: float = OMEGA) -> np.ndarray:
    """Penalty (n,) of grasps ``T_cam_gcp`` (n, 4, 4) against ``T_cam_phi`` (4, 4); theta m, omega rad."""
    if theta <= 0 or omega <= 0:
        raise InvalidInput(f"theta and omega must be positive, got {theta}, {omega}")
    G = np.asarray(T_cam_grasps, dtype=float)
    if G.ndim != 3 or G.shape[1:] != (4, 4):
        raise InvalidInput(f"grasps must be (n, 4, 4), got {G.shape}")
    phi = np.asarray(phi, dtype=float)
    dist = np.linalg.norm(G[:, :3, 3] - phi[:3, 3], axis=1)
    trace = np.einsum("ij,nij->n", phi[:3, :3], G[:, :3, :3])  # trace(R_phi^T R_i)
    angle = np.arccos(np.clip((trace - 1.0) / 2.0, -1.0, 1.0))
    return dist / theta + angle / omega


def select_grasp(T_cam_grasps: np.ndarray, phi: np.ndarray | None = None, theta: float = THETA,
                 omega: float = OMEGA) -> tuple[int, float]:
    """Index and penalty of the best of ``T_cam_gcp`` (n, 4, 4); ``phi`` defaults to :func:`default_phi`."""
    idx, pen = select_k_best(T_cam_grasps, 1, phi, theta, omega)
    return int(idx[0]), float(pen[0])


def select_k_best(T_cam_grasps: np.ndarray, k: int, phi: np.ndarray | None = None, theta: float = THETA,
                  omega: float = OMEGA) -> tuple[np.ndarray, np.ndarray]:
    """Indices (m,) and penalties (m,) of the ``m = min(k, n)`` best, best first (ties: lower index)."""
    if k < 1:
        raise InvalidInput(f"k must be >= 1, got {k}")
    G = np.asarray(T_cam_grasps, dtype=float)
    if G.ndim != 3 or len(G) == 0:
        raise InvalidInput("no grasps to select from (the object has no planned grasps)")
    pen = penalties(G, default_phi() if phi is None else phi, theta, omega)
    order = np.argsort(pen, kind="stable")[:k]
    return order, pen[order]

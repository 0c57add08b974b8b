"""Training losses and evaluation errors (paper section III-D).

The paper's loss over a batch of S grasps::

    dPos = (1/S sum_i ||p_i - p*_i|| / theta) ** 2      theta = 0.02 m
    dRot = (1/S sum_i ||r_i - r*_i|| / omega) ** 2      omega = pi / 16, r = roll-pitch-yaw
    loss = dPos + dRot

With ``wrap_angles`` every roll-pitch-yaw difference is wrapped to [-pi, pi)
first, so 179 deg vs -179 deg counts as 2 deg. The 6D-rotation option replaces
``||r - r*||`` with the geodesic angle between the rotation matrices; with ``symmetric``
(a parallel gripper, whose jaws swap under a half turn about the approach axis) the angle to the
nearer of the label and its jaw flip ``R* Rz(pi)`` counts, so the network may return either.
"""

from __future__ import annotations

import math

import torch

from training.nets import rotation_6d_to_matrix, rpy_to_matrix

THETA_M = 0.02
OMEGA_RAD = math.pi / 16


def wrap_angle(a: torch.Tensor) -> torch.Tensor:
    """Angles (any shape, radians) wrapped to [-pi, pi)."""
    return torch.remainder(a + math.pi, 2 * math.pi) - math.pi


def _check(pred: torch.Tensor, target: torch.Tensor, dim: int) -> None:
    if pred.dim() != 2 or pred.shape[1] != dim or target.shape != pred.shape:
        raise ValueError(
            f"expected pred and target of shape (B, {dim}), got {tuple(pred.shape)} and {tuple(target.shape)}"
        )


def loss_terms(
    pred: torch.Tensor,
    target: torch.Tensor,
    theta: float = THETA_M,
    omega: float = OMEGA_RAD,
    wrap_angles: bool = False,
) -> tuple[torch.Tensor, torch.Tensor]:
    """The paper's ``(dPos, dRot)`` for ``pred``, ``target`` (B, 6) = (x, y, z m, roll, pitch, yaw rad)."""
    _check(pred, target, 6)
    pos = torch.linalg.vector_norm(pred[:, :3] - target[:, :3], dim=1) / theta
    diff = pred[:, 3:] - target[:, 3:]
    if wrap_angles:
        diff = wrap_angle(diff)
    rot = torch.linalg.vector_norm(diff, dim=1) / omega
    return pos.mean() ** 2, rot.mean() ** 2


def paper_loss(
    pred: torch.Tensor,
    target: torch.Tensor,
    theta: float = THETA_M,
    omega: float = OMEGA_RAD,
    wrap_angles: bool = False,
) -> torch.Tensor:
    """Scalar ``dPos + dRot`` for ``pred``, ``target`` (B, 6)."""
    d_pos, d_rot = loss_terms(pred, target, theta, omega, wrap_angles)
    return d_pos + d_rot


def geodesic_angle(R_a: torch.Tensor, R_b: torch.Tensor, eps: float = 1e-6) -> torch.Tensor:
    """Angle (B,) radians of ``R_a^T R_b`` for rotations (B, 3, 3); clamped so gradients stay finite."""
    trace = (R_a * R_b).sum(dim=(-1, -2))
    return torch.acos(torch.clamp((trace - 1.0) / 2.0, -1.0 + eps, 1.0 - eps))


def jaw_flip(R: torch.Tensor) -> torch.Tensor:
    """``R Rz(pi)`` (B, 3, 3) of rotations (B, 3, 3): the same parallel-jaw grasp, jaws swapped."""
    return R * R.new_tensor([-1.0, -1.0, 1.0])


def rotation_error(R_pred: torch.Tensor, R_target: torch.Tensor, symmetric: bool = False,
                   eps: float = 1e-6) -> torch.Tensor:
    """Geodesic angle (B,) radians from ``R_pred`` to ``R_target`` (B, 3, 3), or with ``symmetric``
    to the nearer of ``R_target`` and its :func:`jaw_flip`."""
    angle = geodesic_angle(R_pred, R_target, eps)
    if symmetric:
        angle = torch.minimum(angle, geodesic_angle(R_pred, jaw_flip(R_target), eps))
    return angle


def geodesic_loss(
    pred: torch.Tensor, target: torch.Tensor, theta: float = THETA_M, omega: float = OMEGA_RAD,
    symmetric: bool = False,
) -> torch.Tensor:
    """Paper-style loss for a 6D-rotation output.

    ``pred`` (B, 9) = position + 6D rotation, ``target`` (B, 9) likewise (see
    ``training.nets.grasp_to_target``). ``dRot`` uses the geodesic angle instead of
    the roll-pitch-yaw distance (with ``symmetric``, to the nearer jaw flip of the label).
    """
    _check(pred, target, 9)
    pos = torch.linalg.vector_norm(pred[:, :3] - target[:, :3], dim=1) / theta
    R_pred, R_target = rotation_6d_to_matrix(pred[:, 3:]), rotation_6d_to_matrix(target[:, 3:])
    angle = rotation_error(R_pred, R_target, symmetric) / omega
    return pos.mean() ** 2 + angle.mean() ** 2


def grasp_errors(pred: torch.Tensor, target: torch.Tensor,
                 symmetric: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-sample position error (B,) metres and geodesic rotation error (B,) radians of (B, 6) grasps
    (with ``symmetric``, to the nearer jaw flip of the target)."""
    pos = torch.linalg.vector_norm(pred[:, :3] - target[:, :3], dim=1)
    rot = rotation_error(rpy_to_matrix(pred[:, 3:6]), rpy_to_matrix(target[:, 3:6]), symmetric, eps=0.0)
    return pos, rot

"""Evaluate one grasp from scratch: open-hand check, closing, contacts, force closure and quality."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shared.errors import InvalidInput
from shared.grasping.closing import close_hand
from shared.grasping.config import EvalConfig
from shared.grasping.contacts import Contacts, find_contacts
from shared.grasping.quality import grasp_quality


@dataclass(frozen=True)
class GraspEvaluation:
    """Result of :func:`evaluate_grasp`.

    valid : the open hand is collision-free at the pose
    force_closure, quality (L1 epsilon), quality_normalized (over the object wrench space)
    contacts : :class:`Contacts` in the object frame
    q : (n_joints,) final configuration; t : (num_fingers,) closing fractions
    torque_scale (1/m) and torque_scale_name
    """

    valid: bool
    force_closure: bool
    quality: float
    quality_normalized: float
    contacts: Contacts
    q: np.ndarray
    t: np.ndarray
    torque_scale: float
    torque_scale_name: str


def check_pose(T) -> np.ndarray:
    """``T`` as a (4, 4) float rigid transform, else ``InvalidInput``."""
    T = np.asarray(T, dtype=float)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise InvalidInput(f"a grasp pose must be a finite (4, 4) matrix, got shape {T.shape}")
    R = T[:3, :3]
    if (
        not np.allclose(R.T @ R, np.eye(3), atol=1e-5)
        or np.linalg.det(R) < 0
        or not np.allclose(T[3], [0, 0, 0, 1])
    ):
        raise InvalidInput("a grasp pose must be a rigid transform (orthonormal rotation, last row 0 0 0 1)")
    return T


def evaluate_grasp(
    obj, hand, T_obj_gcp, config: EvalConfig | None = None, obj_co=None, normalize: bool = True
) -> GraspEvaluation:
    """Close ``hand`` at GCP pose ``T_obj_gcp`` (4, 4, object frame, metres) on ``obj`` and score it."""
    config = config or EvalConfig()
    T = check_pose(T_obj_gcp)
    closing = close_hand(obj, hand, T, config, obj_co)
    contacts = find_contacts(obj, hand, T, closing, config)
    q = grasp_quality(obj, contacts, config, normalize=normalize)
    return GraspEvaluation(
        closing.valid,
        q.force_closure,
        q.epsilon,
        q.normalized,
        contacts,
        closing.q,
        closing.t,
        q.torque_scale,
        q.torque_scale_name,
    )

"""Evaluate one grasp from scratch: open-hand check, closing, contacts, force closure and quality."""

from __future__ import annotations

from dataclasses import dataclass

from shared.geometry.pose import as_rigid
from shared.grasping.closing import close_hand
from shared.grasping.config import EvalConfig
from shared.grasping.contacts import Contacts, find_contacts
from shared.grasping.quality import grasp_quality
from shared.typed import ArrayF, ArrayLike, FclObject, HandLike, ObjectLike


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
    q: ArrayF
    t: ArrayF
    torque_scale: float
    torque_scale_name: str


def check_pose(T: ArrayLike) -> ArrayF:
    """``T`` as a (4, 4) float rigid transform, else ``InvalidInput`` (``shared.geometry.pose.as_rigid``)."""
    return as_rigid(T, "a grasp pose", atol=1e-5)


def evaluate_grasp(
    obj: ObjectLike, hand: HandLike, T_obj_gcp: ArrayLike, config: EvalConfig | None = None,
    obj_co: FclObject | None = None, normalize: bool = True,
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

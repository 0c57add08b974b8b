"""Grasp-quality labels from the full object model, for training a candidate scorer.

A candidate is a GCP pose in the network camera frame (the Z-compensated virtual camera of
:func:`shared.inference.pipeline.prepare_network_input`). Its label is what the inference pipeline would
get with it: AVPP on the network input's depth primitives, then, on the full mesh of the object (never seen
by the network), the open-hand collision test, closing and force closure.
"""

from __future__ import annotations

import numpy as np

from shared.avpp import AvppConfig, avpp, depth_primitives
from shared.geometry.pose import invert
from shared.grasping.closing import close_hand
from shared.grasping.config import EvalConfig
from shared.grasping.contacts import find_contacts
from shared.grasping.quality import grasp_wrenches
from shared.grasping.wrench import strictly_contains_origin


def is_force_closure(obj, hand, T_obj_gcp: np.ndarray, config: EvalConfig, obj_co, torque_scale: float
                     ) -> tuple[bool, bool]:
    """``(valid, force_closure)`` of GCP pose ``T_obj_gcp`` (4, 4, object frame, m) on ``obj``.

    Force closure is decided without the epsilon (:func:`strictly_contains_origin`), as the judge's
    ``valid and force_closure`` of :func:`shared.grasping.evaluate.evaluate_grasp`.
    """
    closing = close_hand(obj, hand, T_obj_gcp, config, obj_co)
    if not closing.valid:
        return False, False
    contacts = find_contacts(obj, hand, T_obj_gcp, closing, config)
    if not len(contacts):
        return True, False
    return True, bool(strictly_contains_origin(grasp_wrenches(obj, contacts, config, torque_scale)))


def avpp_on_depth(hand, candidates: np.ndarray, depth: np.ndarray, camera, config: AvppConfig = AvppConfig()
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """AVPP of candidates (n, 4, 4) on the primitives of ``depth`` (h, w) m seen by ``camera``.

    Returns shifted poses (n, 4, 4), shifts (n,) m and collision-free flags (n,).
    """
    points, half = depth_primitives(depth, camera)
    out = np.empty_like(candidates)
    shift = np.zeros(len(candidates))
    free = np.zeros(len(candidates), dtype=bool)
    for i, T in enumerate(candidates):
        r = avpp(hand, T, points, half_sizes=half, config=config)
        out[i], shift[i], free[i] = r.T_cam_gcp, r.shift_m, r.collision_free
    return out, shift, free


def network_to_object(prepared, T_cam_obj: np.ndarray, T_net: np.ndarray) -> np.ndarray:
    """Poses (n, 4, 4) in the network frame -> object frame, given the true ``T_cam_obj`` (4, 4)."""
    T = np.array(T_net, dtype=float, copy=True)
    T[:, 2, 3] += prepared.shift
    T_cam = np.stack([prepared.resampled.to_camera(P) for P in T])
    return np.einsum("ij,njk->nik", invert(T_cam_obj), T_cam)


def label_candidates(obj, hand, T_cam_obj: np.ndarray, prepared, candidates: np.ndarray,
                     config: EvalConfig | None = None, obj_co=None) -> dict[str, np.ndarray]:
    """Labels of candidates (n, 4, 4, network frame) for ``obj`` seen at ``T_cam_obj`` (4, 4).

    Returns ``avpp_pose`` (n, 4, 4) network frame, ``avpp_shift`` (n,) m, ``valid`` (n,) (the open hand
    after AVPP is free of the full mesh) and ``force_closure`` (n,).
    """
    config = config or EvalConfig()
    obj_co = obj.collision_object() if obj_co is None else obj_co
    ts, _ = config.torque_scale_for(obj.mass.max_radius)
    shifted, shift, _ = avpp_on_depth(hand, candidates, prepared.network_input, prepared.camera)
    T_obj = network_to_object(prepared, T_cam_obj, shifted)
    valid = np.zeros(len(candidates), dtype=bool)
    fc = np.zeros(len(candidates), dtype=bool)
    for i, T in enumerate(T_obj):
        valid[i], fc[i] = is_force_closure(obj, hand, T, config, obj_co, ts)
    return {"avpp_pose": shifted, "avpp_shift": shift, "valid": valid, "force_closure": fc}

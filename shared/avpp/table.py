"""AVPP next to a support plane: tilt the approach towards the table's normal when backing off is not enough.

Backing the open hand off along its approach axis (:func:`shared.avpp.core.avpp`) frees it from the table only
when the approach points down into the table; with a grazing approach (a camera tilted 45-60 degrees looks at
the table at a shallow angle, and a grasp predicted along its viewing ray shares it) the hand must move back
tens of centimetres, far from the object, or can never clear the table. :func:`avpp_on_table` then turns the
approach axis about the GCP towards straight down (``-normal``), ``step_deg`` at a time, keeping the GCP and
the grasp's rotation about its approach as far as the turn allows, and takes the first pose whose shift the
table lengthens by at most ``max_table_extra_m`` over what the object's points alone need. The result says
by how much the approach was turned (``approach_tilt_deg``).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from shared.avpp.core import AvppConfig, AvppResult, Plane, avpp
from shared.typed import ArrayF, ArrayLike, HandLike

MAX_TABLE_EXTRA_M = 0.02
STEP_DEG = 15.0


def axis_angle(axis: ArrayLike, angle: float) -> ArrayF:
    """Rotation (3, 3) by ``angle`` radians about the unit ``axis`` (3,)."""
    k = np.asarray(axis, dtype=float)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def tilted_towards(T_cam_gcp: ArrayLike, down: ArrayF, angle: float) -> ArrayF:
    """``T_cam_gcp`` (4, 4) with its approach axis (Z) turned by ``angle`` rad towards ``down`` (3,), about
    the GCP (at most onto ``down``)."""
    T = np.array(T_cam_gcp, dtype=float)
    a = T[:3, 2]
    axis = np.cross(a, down)
    norm = float(np.linalg.norm(axis))
    full = float(np.arctan2(norm, a @ down))
    if norm < 1e-9:  # already straight down, or straight up (any axis across works)
        if a @ down > 0:
            return T
        axis, norm = T[:3, 0], 1.0
    T[:3, :3] = axis_angle(axis / norm, min(angle, full)) @ T[:3, :3]
    return T


def _good(res: AvppResult, max_extra: float) -> bool:
    return res.collision_free and res.shift_m <= res.points_shift_m + max_extra + 1e-5


def avpp_on_table(hand: HandLike, T_cam_gcp: ArrayLike, points: ArrayLike, half_sizes: float | ArrayLike,
                  config: AvppConfig, plane: Plane, step_deg: float = STEP_DEG,
                  max_table_extra_m: float = MAX_TABLE_EXTRA_M) -> AvppResult:
    """AVPP of ``hand`` at ``T_cam_gcp`` (4, 4, camera frame) against ``points`` (n, 3) and ``plane``
    (``normal`` (3,) towards the camera side, ``offset``), turning the approach when needed (module doc).

    Returns the first acceptable result; when no turn up to straight down is acceptable, the collision-free
    result with the smallest shift, else the untilted result (not collision-free: the caller refuses it).
    """
    first = replace(avpp(hand, T_cam_gcp, points, half_sizes=half_sizes, config=config, plane=plane),
                    approach_tilt_deg=0.0)
    if _good(first, max_table_extra_m):
        return first
    down = -np.asarray(plane[0], dtype=float)
    a = np.asarray(T_cam_gcp, dtype=float)[:3, 2]
    full = float(np.degrees(np.arccos(np.clip(a @ down, -1.0, 1.0))))
    best = first if first.collision_free else None
    for deg in np.arange(step_deg, full + step_deg, step_deg):
        deg = min(float(deg), full)
        T_tilted = tilted_towards(T_cam_gcp, down, np.radians(deg))
        res = replace(avpp(hand, T_tilted, points, half_sizes=half_sizes, config=config, plane=plane),
                      approach_tilt_deg=round(deg, 2))
        if _good(res, max_table_extra_m):
            return res
        if res.collision_free and (best is None or res.shift_m < best.shift_m):
            best = res
    return best or first

"""Physical plausibility of a grasp before it is returned (camera optical frame, metres).

:func:`check_grasp` refuses (:class:`shared.errors.InvalidInput`, 422) a grasp that no robot could
execute, and returns warnings for borderline ones:

* the open hand could not be made free of the object's depth points and the support plane (AVPP's
  reason is given);
* the network's grasp centre lies behind (or within ``MIN_Z_M`` of) the camera (a warning when only
  AVPP's back-off takes it there);
* the network's grasp centre lies far from the observed object: farther than ``max(FAR_MIN_M,
  FAR_FACTOR x the object's size)`` from the box around its points (a warning beyond ``NEAR_WARN_M``);
* the grasp centre lies below the support plane;
* AVPP frees the hand only that far from the object (the same limit).
"""

from __future__ import annotations

import numpy as np

from shared.errors import InvalidInput

MIN_Z_M = 0.01
FAR_MIN_M = 0.1
FAR_FACTOR = 1.0
NEAR_WARN_M = 0.05


def distance_to_box(p: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> float:
    """Euclidean distance (m) of the point ``p`` (3,) to the axis-aligned box ``[lo, hi]`` (0 inside)."""
    return float(np.linalg.norm(np.maximum(0.0, np.maximum(lo - p, p - hi))))


def check_grasp(T_cam_net: np.ndarray, avpp_result, points: np.ndarray, plane=None) -> list[str]:
    """Raise InvalidInput for an impossible grasp; return warnings (module doc).

    ``T_cam_net`` (4, 4): the network's grasp; ``avpp_result``: :class:`shared.avpp.AvppResult`;
    ``points`` (n, 3) the object's depth points; ``plane``: a :class:`shared.inference.plane.Plane`.
    """
    warnings: list[str] = []
    T = np.asarray(avpp_result.T_cam_gcp, dtype=float)
    net = np.asarray(T_cam_net, dtype=float)[:3, 3]
    if not np.isfinite(T).all() or net[2] < MIN_Z_M:
        raise InvalidInput(f"the grasp lies behind the camera (z = {net[2]:.3f} m): the intrinsics or "
                           "depth_scale are probably wrong for this image", code="implausible_grasp")
    if T[2, 3] < MIN_Z_M:
        warnings.append(f"AVPP backs the hand off to z = {T[2, 3]:.3f} m, at or behind the camera")
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    if pts.shape[0]:
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        size = float(np.linalg.norm(hi - lo))
        far = distance_to_box(net, lo, hi)
        limit = max(FAR_MIN_M, FAR_FACTOR * size)
        if far > limit:
            raise InvalidInput(f"the grasp lies {far:.3f} m from the observed object (limit {limit:.3f} m): "
                               "check the intrinsics and depth_scale", code="implausible_grasp")
        if far > NEAR_WARN_M:
            warnings.append(f"the network's grasp centre lies {far * 1e3:.0f} mm outside the observed object")
    if not avpp_result.collision_free:
        reason = avpp_result.reason or "no collision-free shift found"
        raise InvalidInput(f"no collision-free grasp: {reason}", code="no_collision_free_grasp")
    if pts.shape[0]:
        after = distance_to_box(T[:3, 3], lo, hi)
        if after > limit:
            raise InvalidInput(f"no collision-free grasp at the object: the open hand is free only "
                               f"{after:.3f} m from it (limit {limit:.3f} m, AVPP shift "
                               f"{avpp_result.shift_m:.3f} m)",
                               code="no_collision_free_grasp")
    if plane is not None:
        height = float(plane.height(T[:3, 3])[0])
        if height < 0:
            raise InvalidInput(f"the grasp centre lies {-height * 1e3:.0f} mm below the support plane",
                               code="implausible_grasp")
    return warnings

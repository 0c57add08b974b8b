"""Robustness of a grasp to pose uncertainty ("Average Force Closure" of the paper's Table I).

``n`` displaced copies of the GCP pose are drawn with normal noise about the GCP: a translation with
``sigma_position`` metres per axis and a rotation vector with ``sigma_rotation`` radians per axis
(Simox's pose-uncertainty evaluation after Weisz & Allen 2012: 10 mm and 5 degrees), each applied in
the GCP frame (``T' = T @ [exp(w), dp]``). Each copy is evaluated from scratch (open-hand check,
closing, contacts, force closure).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from shared.errors import InvalidInput
from shared.geometry.pose import make_pose
from shared.grasping.closing import close_hand
from shared.grasping.config import EvalConfig
from shared.grasping.contacts import find_contacts
from shared.grasping.evaluate import check_pose, evaluate_grasp
from shared.grasping.quality import grasp_wrenches, object_wrench_epsilon
from shared.grasping.wrench import strictly_contains_origin


@dataclass(frozen=True)
class RobustnessResult:
    """fraction_fc: share of the ``n`` copies valid and force closure; fraction_valid: open hand free;
    mean_quality: mean epsilon over all copies (0 for the others); mean_quality_fc: mean epsilon of
    the force-closure copies; mean_quality_normalized: ``mean_quality`` over the object wrench space's
    epsilon; seconds: wall time."""

    n: int
    fraction_fc: float
    fraction_valid: float
    mean_quality: float
    mean_quality_fc: float
    mean_quality_normalized: float
    seconds: float


def perturbed_poses(
    T: np.ndarray, n: int, sigma_position: float, sigma_rotation: float, rng: np.random.Generator
) -> np.ndarray:
    """``n`` poses (n, 4, 4): ``T @ [exp(w), dp]`` with ``dp ~ N(0, sigma_position^2 I)`` and
    ``w ~ N(0, sigma_rotation^2 I)``."""
    dp = rng.normal(0.0, sigma_position, (n, 3))
    w = rng.normal(0.0, sigma_rotation, (n, 3))
    D = make_pose(Rotation.from_rotvec(w).as_matrix(), dp)
    return np.einsum("ij,njk->nik", T, D)


def robust_force_closure(
    obj,
    hand,
    pose,
    n: int = 300,
    sigma_position: float = 0.01,
    sigma_rotation: float = float(np.deg2rad(5.0)),
    rng: np.random.Generator | None = None,
    config: EvalConfig | None = None,
    quality: bool = True,
) -> RobustnessResult:
    """Force-closure rate and mean quality of ``n`` displaced copies of GCP pose ``pose`` (4, 4).

    ``quality=False`` skips the qhull epsilon (the dominant cost, ~9 ms per 64-wrench hull): force
    closure is then decided by :func:`shared.grasping.wrench.strictly_contains_origin` (NNLS, exact
    for epsilon >= 1e-7) and the quality fields are NaN.
    """
    import time

    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n <= 0:
        raise InvalidInput(f"n must be a positive integer, got {n!r}")
    if not (sigma_position >= 0 and sigma_rotation >= 0):
        raise InvalidInput("the noise sigmas must be >= 0")
    if rng is None:
        raise InvalidInput("robust_force_closure needs rng: a numpy.random.Generator")
    config = config or EvalConfig()
    T = check_pose(pose)
    t0 = time.perf_counter()
    obj_co = obj.collision_object()
    poses = perturbed_poses(T, int(n), sigma_position, sigma_rotation, rng)
    valid = np.zeros(n, dtype=bool)
    fc = np.zeros(n, dtype=bool)
    eps = np.zeros(n)
    if quality:
        for i, P in enumerate(poses):
            ev = evaluate_grasp(obj, hand, P, config, obj_co, normalize=False)
            valid[i], fc[i], eps[i] = ev.valid, ev.force_closure, ev.quality
    else:
        ts, _ = config.torque_scale_for(obj.mass.max_radius)
        for i, P in enumerate(poses):
            closing = close_hand(obj, hand, P, config, obj_co)
            valid[i] = closing.valid
            contacts = find_contacts(obj, hand, P, closing, config)
            if len(contacts):
                fc[i] = strictly_contains_origin(grasp_wrenches(obj, contacts, config, ts))
        nan = float("nan")
        return RobustnessResult(
            int(n), float(fc.mean()), float(valid.mean()), nan, nan, nan, time.perf_counter() - t0
        )
    ows = object_wrench_epsilon(obj, config)
    mean_q = float(eps.mean())
    return RobustnessResult(
        n=int(n),
        fraction_fc=float(fc.mean()),
        fraction_valid=float(valid.mean()),
        mean_quality=mean_q,
        mean_quality_fc=float(eps[fc].mean()) if fc.any() else 0.0,
        mean_quality_normalized=mean_q / ows if ows > 0 else 0.0,
        seconds=time.perf_counter() - t0,
    )

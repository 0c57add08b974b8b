"""Robustness of a grasp to pose uncertainty ("Average Force Closure" of the paper's Table I).

``n`` displaced copies of the GCP pose are drawn with normal noise about the GCP: a translation with
``sigma_position`` metres per axis and a rotation vector with ``sigma_rotation`` radians per axis
(Simox's pose-uncertainty evaluation after Weisz & Allen 2012: 10 mm and 5 degrees), each applied in
the GCP frame (``T' = T @ [exp(w), dp]``). Each copy is evaluated from scratch (open-hand check,
closing, contacts, force closure).

For hands whose fingers close by a pure translation (parallel jaws such as ``panda``) the copies
are closed together by :func:`shared.grasping.batch_closing.close_copies`, which gives the same
closing fractions as :func:`shared.grasping.closing.close_hand` with about 2 instead of about 14 fcl
tests per finger; other hands (``three_finger``) close copy by copy. :func:`robust_force_closure_reference`
keeps the copy-by-copy path for every hand (tests compare the two).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from shared.errors import InvalidInput
from shared.geometry.pose import make_pose
from shared.grasping.batch_closing import close_copies
from shared.grasping.closing import ClosingResult, close_hand
from shared.grasping.config import EvalConfig
from shared.grasping.contacts import Contacts, find_contacts, find_contacts_batch
from shared.grasping.evaluate import check_pose
from shared.grasping.quality import grasp_wrenches, object_wrench_epsilon
from shared.grasping.sweep import linear_fingers
from shared.grasping.wrench import hull_epsilon, strictly_contains_origin


@dataclass(frozen=True)
class RobustnessResult:
    """fraction_fc: share of the ``n`` copies valid and force closure (a copy in collision fails);
    fraction_fc_of_valid: force-closure copies over the copies whose open hand is collision-free (0
    when none is), Simox's pose-uncertainty rate and the paper's "average force closure";
    fraction_valid: open hand free;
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
    fraction_fc_of_valid: float = 0.0


def perturbed_poses(
    T: np.ndarray, n: int, sigma_position: float, sigma_rotation: float, rng: np.random.Generator
) -> np.ndarray:
    """``n`` poses (n, 4, 4): ``T @ [exp(w), dp]`` with ``dp ~ N(0, sigma_position^2 I)`` and
    ``w ~ N(0, sigma_rotation^2 I)``."""
    dp = rng.normal(0.0, sigma_position, (n, 3))
    w = rng.normal(0.0, sigma_rotation, (n, 3))
    D = make_pose(Rotation.from_rotvec(w).as_matrix(), dp)
    return np.einsum("ij,njk->nik", T, D)


def _check_args(n, sigma_position, sigma_rotation, rng) -> None:
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n <= 0:
        raise InvalidInput(f"n must be a positive integer, got {n!r}")
    if not (sigma_position >= 0 and sigma_rotation >= 0):
        raise InvalidInput("the noise sigmas must be >= 0")
    if rng is None:
        raise InvalidInput("robust_force_closure needs rng: a numpy.random.Generator")


def _result(obj, config, valid, fc, eps, quality: bool, seconds: float) -> RobustnessResult:
    """Summary of per-copy ``valid``, ``fc`` (C,) bool and ``eps`` (C,) epsilons."""
    n = len(valid)
    of_valid = float(fc.sum() / valid.sum()) if valid.any() else 0.0
    if not quality:
        nan = float("nan")
        return RobustnessResult(n, float(fc.mean()), float(valid.mean()), nan, nan, nan, seconds, of_valid)
    ows = object_wrench_epsilon(obj, config)
    mean_q = float(eps.mean())
    return RobustnessResult(
        n=n,
        fraction_fc=float(fc.mean()),
        fraction_valid=float(valid.mean()),
        mean_quality=mean_q,
        mean_quality_fc=float(eps[fc].mean()) if fc.any() else 0.0,
        mean_quality_normalized=mean_q / ows if ows > 0 else 0.0,
        seconds=seconds,
        fraction_fc_of_valid=of_valid,
    )


def _score(obj, hand, P, closing, config, ts, quality: bool) -> tuple[bool, float]:
    """(force closure, epsilon) of one closed copy at pose ``P`` (4, 4); epsilon 0 without ``quality``."""
    contacts = find_contacts(obj, hand, P, closing, config)
    if len(contacts) == 0:
        return False, 0.0
    return _decide(grasp_wrenches(obj, contacts, config, ts), quality)


def _decide(w: np.ndarray, quality: bool) -> tuple[bool, float]:
    """(force closure, epsilon) of one copy's wrenches ``w`` (k, 6); epsilon 0 without ``quality``."""
    if quality:
        eps = hull_epsilon(w)
        return eps > 0, eps
    return strictly_contains_origin(w), 0.0


def _copies_batched(obj, hand, fingers, poses, config, obj_co, quality):
    """Per-copy (valid, fc, eps) (C,) with all copies closed by :func:`close_copies`, their contacts
    found by :func:`find_contacts_batch` and their wrenches built in one call."""
    valid, t, touching = close_copies(obj, hand, fingers, poses, config, obj_co)
    fc = np.zeros(len(poses), dtype=bool)
    eps = np.zeros(len(poses))
    ts, _ = config.torque_scale_for(obj.mass.max_radius)
    idx = np.flatnonzero(valid & touching.any(axis=1))
    closings = [ClosingResult(True, t[i], touching[i], hand.config_at(t[i])) for i in idx]
    contacts = find_contacts_batch(obj, hand, poses[idx], closings, config)
    counts = np.array([len(c) for c in contacts], dtype=int)
    if counts.sum() == 0:
        return valid, fc, eps
    both = Contacts(
        np.concatenate([c.points for c in contacts]), np.concatenate([c.normals for c in contacts]), ()
    )
    w = grasp_wrenches(obj, both, config, ts)
    per = len(w) // int(counts.sum())  # wrenches per contact
    starts = np.concatenate([[0], np.cumsum(counts)]) * per
    for k, i in enumerate(idx):
        if counts[k]:
            fc[i], eps[i] = _decide(w[starts[k] : starts[k + 1]], quality)
    return valid, fc, eps


def _copies_one_by_one(obj, hand, poses, config, obj_co, quality):
    """Per-copy (valid, fc, eps) (C,), each copy closed by :func:`close_hand`."""
    valid = np.zeros(len(poses), dtype=bool)
    fc = np.zeros(len(poses), dtype=bool)
    eps = np.zeros(len(poses))
    ts, _ = config.torque_scale_for(obj.mass.max_radius)
    for i, P in enumerate(poses):
        closing = close_hand(obj, hand, P, config, obj_co)
        valid[i] = closing.valid
        fc[i], eps[i] = _score(obj, hand, P, closing, config, ts, quality)
    return valid, fc, eps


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
    for epsilon >= 1e-7) and the quality fields are NaN. Parallel-jaw hands close all copies in one
    batch (same closing fractions as copy by copy, see :mod:`shared.grasping.batch_closing`).
    """
    return _robust(obj, hand, pose, n, sigma_position, sigma_rotation, rng, config, quality, batched=True)


def robust_force_closure_reference(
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
    """:func:`robust_force_closure` closing every copy on its own with ``close_hand`` (the slow
    reference path, any hand)."""
    return _robust(obj, hand, pose, n, sigma_position, sigma_rotation, rng, config, quality, batched=False)


def _robust(obj, hand, pose, n, sigma_position, sigma_rotation, rng, config, quality, batched):
    import time

    _check_args(n, sigma_position, sigma_rotation, rng)
    config = config or EvalConfig()
    T = check_pose(pose)
    t0 = time.perf_counter()
    obj_co = obj.collision_object()
    poses = perturbed_poses(T, int(n), sigma_position, sigma_rotation, rng)
    fingers = linear_fingers(hand) if batched else None
    if fingers is not None:
        valid, fc, eps = _copies_batched(obj, hand, fingers, poses, config, obj_co, quality)
    else:
        valid, fc, eps = _copies_one_by_one(obj, hand, poses, config, obj_co, quality)
    return _result(obj, config, valid, fc, eps, quality, time.perf_counter() - t0)

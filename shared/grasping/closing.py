"""Closing a hand on an object: open-hand collision test, then each finger closes until it touches.

The object sits at the identity of the world (= object) frame; the hand's GCP is at ``T_obj_gcp``
(4, 4), metres. Each finger ``k`` follows the hand's closing motion ``q(t_k)`` (``Hand.config_at``),
``t_k`` in [0, 1]; fingers close independently (a finger that touches stops, the others go on).
Contact is found with fcl collision tests of the finger's links: coarse steps, then bisection, so the
returned ``t_k`` is the last collision-free value (within ``1 / (coarse_steps 2^bisection_steps)``).
When a link that is not the finger's last touches first (a proximal phalanx), the joints beyond it
keep closing (linearly from their values to their closed values, same coarse + bisection search)
until the links beyond it touch too or reach their limits, so every closing link ends touching the
object or at its limit (GraspIt's auto-grasp behaviour for coupled fingers).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from shared.grasping.config import EvalConfig


@dataclass(frozen=True)
class ClosingResult:
    """Outcome of closing ``hand`` at one pose.

    valid : bool, the open hand is collision-free
    t : (num_fingers,) float, closing fraction reached per finger (0 when invalid)
    touching : (num_fingers,) bool, the finger stopped on the object (False: reached its limit)
    q : (n_joints,) float, the final configuration
    colliding_links : links of the open hand in collision (empty when valid)
    """

    valid: bool
    t: np.ndarray
    touching: np.ndarray
    q: np.ndarray
    colliding_links: list[str] = field(default_factory=list)


def _finger_collides(hand, obj_co, T, t_vec, links) -> bool:
    return bool(hand.colliding_links(obj_co, T, hand.config_at(t_vec), links=links, first=True))


def close_hand(
    obj, hand, T_obj_gcp: np.ndarray, config: EvalConfig | None = None, obj_co=None
) -> ClosingResult:
    """Open-hand check, then close every finger until it touches ``obj`` or reaches its limit.

    ``obj_co`` optionally reuses ``obj.collision_object()`` across calls.
    """
    config = config or EvalConfig()
    obj_co = obj.collision_object() if obj_co is None else obj_co
    T = np.asarray(T_obj_gcp, dtype=float)
    nf = hand.num_fingers
    q_open = hand.open_config()
    hits = hand.colliding_links(obj_co, T, q_open, first=True)
    if hits:
        return ClosingResult(False, np.zeros(nf), np.zeros(nf, dtype=bool), q_open, hits)
    t_final = np.zeros(nf)
    touching = np.zeros(nf, dtype=bool)
    distal: dict[int, np.ndarray] = {}
    n = config.coarse_steps
    for k, finger in enumerate(hand.fingers):
        links = list(finger.links)
        t_vec = np.zeros(nf)
        lo, hi = 0.0, None
        for i in range(1, n + 1):
            t_vec[k] = i / n
            if _finger_collides(hand, obj_co, T, t_vec, links):
                hi = i / n
                break
            lo = i / n
        if hi is None:
            t_final[k] = 1.0
            continue
        for _ in range(config.bisection_steps):
            mid = 0.5 * (lo + hi)
            t_vec[k] = mid
            if _finger_collides(hand, obj_co, T, t_vec, links):
                hi = mid
            else:
                lo = mid
        t_final[k] = lo
        touching[k] = True
        t_vec[k] = hi
        first = hand.colliding_links(obj_co, T, hand.config_at(t_vec), links=links)
        if first:
            t_vec[k] = lo
            q_final = _close_beyond(hand, obj_co, T, finger, first[0], hand.config_at(t_vec), config)
            if q_final is not None:
                distal[k] = q_final
    q = hand.config_at(t_final)
    for k, q_k in distal.items():
        for name in hand.fingers[k].joints:
            i = hand.joint_names.index(name)
            q[i] = q_k[i]
    return ClosingResult(True, t_final, touching, q)


def _descendants(hand, link: str) -> set[str]:
    children: dict[str, list[str]] = {}
    for j in hand.chain.joints:
        children.setdefault(j.parent, []).append(j.child)
    out, stack = set(), [link]
    while stack:
        for c in children.get(stack.pop(), []):
            out.add(c)
            stack.append(c)
    return out


def _close_beyond(hand, obj_co, T, finger, touched: str, q0: np.ndarray, config: EvalConfig):
    """Close the joints of ``finger`` beyond link ``touched`` from ``q0``; the final q or None."""
    below = _descendants(hand, touched)
    by_name = {j.name: j for j in hand.chain.joints}
    joints = [(n, c) for n, c in zip(finger.joints, finger.closed, strict=True) if by_name[n].child in below]
    links = [link for link in finger.links if link in below]
    if not joints or not links:
        return None
    idx = np.array([hand.joint_names.index(n) for n, _ in joints])
    start = q0[idx]
    goal = np.array([c for _, c in joints], dtype=float)

    def at(s: float) -> np.ndarray:
        q = q0.copy()
        q[idx] = start + s * (goal - start)
        return q

    def hits(s: float) -> bool:
        return bool(hand.colliding_links(obj_co, T, at(s), links=links, first=True))

    n = config.coarse_steps
    lo, hi = 0.0, None
    for i in range(1, n + 1):
        if hits(i / n):
            hi = i / n
            break
        lo = i / n
    if hi is not None:
        for _ in range(config.bisection_steps):
            mid = 0.5 * (lo + hi)
            if hits(mid):
                hi = mid
            else:
                lo = mid
    return at(lo)

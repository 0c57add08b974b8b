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

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from shared.grasping.config import EvalConfig
from shared.hands.hand import Finger
from shared.typed import ArrayF, ArrayLike, FclObject, HandLike, ObjectLike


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
    t: ArrayF
    touching: NDArray[np.bool_]
    q: ArrayF
    colliding_links: list[str] = field(default_factory=list)


def first_change(
    changed: Callable[[float], bool], steps: Iterable[float], bisections: int, start: float = 0.0
) -> tuple[float, float | None]:
    """Coarse search then bisection for where the monotone test ``changed`` first turns True.

    ``steps`` (increasing) are tried in order until ``changed`` holds; then ``bisections`` halvings of
    the last interval. Returns ``(lo, hi)``: ``lo`` the last value found unchanged (``start`` if the first
    step changed) and ``hi`` the first found changed, ``hi - lo`` at most ``step / 2^bisections``; ``hi``
    is None (and ``lo`` the last step) when no step changed.
    """
    lo: float = start
    hi: float | None = None
    for x in steps:
        if changed(x):
            hi = x
            break
        lo = x
    if hi is None:
        return lo, None
    for _ in range(bisections):
        mid = 0.5 * (lo + hi)
        if changed(mid):
            hi = mid
        else:
            lo = mid
    return lo, hi


def unit_steps(n: int) -> list[float]:
    """``1/n, 2/n, ..., 1``: the coarse steps of a closing fraction in [0, 1]."""
    return [i / n for i in range(1, n + 1)]


def close_hand(
    obj: ObjectLike, hand: HandLike, T_obj_gcp: ArrayLike, config: EvalConfig | None = None,
    obj_co: FclObject | None = None,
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
    distal: dict[int, ArrayF] = {}
    for k, finger in enumerate(hand.fingers):
        t_final[k], touching[k], q_k = _close_finger(hand, obj_co, T, k, finger, config)
        if q_k is not None:
            distal[k] = q_k
    q = hand.config_at(t_final)
    for k, q_k in distal.items():
        for name in hand.fingers[k].joints:
            i = hand.joint_names.index(name)
            q[i] = q_k[i]
    return ClosingResult(True, t_final, touching, q)


def _close_finger(
    hand: HandLike, obj_co: FclObject, T: ArrayF, k: int, finger: Finger, config: EvalConfig
) -> tuple[float, bool, ArrayF | None]:
    """Close finger ``k`` alone: its closing fraction, whether it touches, and the configuration after
    closing the joints beyond a touching proximal link (None when its last link touched or it is free)."""
    links = list(finger.links)
    t_vec = np.zeros(hand.num_fingers)

    def collides(t: float) -> bool:
        t_vec[k] = t
        return bool(hand.colliding_links(obj_co, T, hand.config_at(t_vec), links=links, first=True))

    lo, hi = first_change(collides, unit_steps(config.coarse_steps), config.bisection_steps)
    if hi is None:
        return 1.0, False, None
    t_vec[k] = hi
    first = hand.colliding_links(obj_co, T, hand.config_at(t_vec), links=links)
    q_final = None
    if first:
        t_vec[k] = lo
        q_final = _close_beyond(hand, obj_co, T, finger, first[0], hand.config_at(t_vec), config)
    return lo, True, q_final


def _descendants(hand: HandLike, link: str) -> set[str]:
    children: dict[str, list[str]] = {}
    for j in hand.chain.joints:
        children.setdefault(j.parent, []).append(j.child)
    out, stack = set(), [link]
    while stack:
        for c in children.get(stack.pop(), []):
            out.add(c)
            stack.append(c)
    return out


def _close_beyond(
    hand: HandLike, obj_co: FclObject, T: ArrayF, finger: Finger, touched: str, q0: ArrayF, config: EvalConfig
) -> ArrayF | None:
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

    def at(s: float) -> ArrayF:
        q = q0.copy()
        q[idx] = start + s * (goal - start)
        return q

    def hits(s: float) -> bool:
        return bool(hand.colliding_links(obj_co, T, at(s), links=links, first=True))

    lo, _ = first_change(hits, unit_steps(config.coarse_steps), config.bisection_steps)
    return at(lo)

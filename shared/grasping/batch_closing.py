"""Closing many displaced copies of a grasp at once, for hands whose fingers translate (parallel jaws).

:func:`shared.grasping.closing.close_hand` finds each finger's contact with ``coarse_steps`` fcl tests
then ``bisection_steps`` bisections, so its answer is a point of the grid ``k / N``,
``N = coarse_steps * 2^bisection_steps``: the last grid value before the first colliding one. When
collision along the closing is monotone (free before the first contact, colliding just after) that
answer is fixed by the first contact alone. :func:`close_copies` predicts the first contact of every
copy with :func:`shared.grasping.sweep.predict_first_contact`, then *confirms* it with the same fcl
test at the two grid values around it (2 tests per finger instead of about 14): colliding at the
upper one and free at the lower one gives exactly ``close_hand``'s grid answer. A prediction that is
late (an edge-edge contact came first) is walked down the grid (galloping, then bisection); one that
fcl contradicts (no collision where a contact was predicted, or a collision where none was) runs
``close_hand``'s own search. The two can differ only when collision is not monotone inside one grid
step of ``1 / N`` of the closing (0.08 mm for the Panda): a grazing touch that fcl does not count.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from shared.grasping.closing import first_change, unit_steps
from shared.grasping.config import EvalConfig
from shared.grasping.sweep import LinearFinger, predict_first_contact


@dataclass
class ClosingStats:
    """fcl tests done by :func:`close_copies` and how its predictions fared (counts over fingers)."""

    fcl_tests: int = 0
    confirmed: int = 0
    walked_down: int = 0
    searched: int = 0
    extra: dict = field(default_factory=dict)


def cell_value(c: int, n: int, b: int) -> float:
    """Grid value ``c / (n 2^b)`` computed with ``close_hand``'s own float arithmetic (coarse step,
    then bisection midpoints), so the closing fractions match bit for bit."""
    i, j = divmod(int(c), 1 << b)
    if i >= n:
        return 1.0
    lo, hi = i / n, (i + 1) / n
    for bit in reversed(range(b)):
        mid = 0.5 * (lo + hi)
        if (j >> bit) & 1:
            lo = mid
        else:
            hi = mid
    return lo


class _FingerTest:
    """fcl test of one finger's shapes at closing fraction ``t`` for one copy (world = object frame)."""

    def __init__(self, hand, finger: LinearFinger, obj_co, stats: ClosingStats):
        import fcl

        self._fcl = fcl
        self.objects = [co for _, co in hand.collision_objects(np.eye(4), None, links=finger.links)]
        self.finger, self.obj_co, self.stats = finger, obj_co, stats
        self.request = fcl.CollisionRequest()

    def place(self, T: np.ndarray) -> None:
        """Use copy pose ``T`` (4, 4): shape rotations (m, 3, 3), t=0 positions (m, 3), step (3,)."""
        self.R = T[:3, :3] @ self.finger.S0[:, :3, :3]
        self.p0 = self.finger.S0[:, :3, 3] @ T[:3, :3].T + T[:3, 3]
        self.step = T[:3, :3] @ self.finger.delta
        for o, R in zip(self.objects, self.R, strict=True):
            o.setRotation(R)

    def __call__(self, t: float) -> bool:
        self.stats.fcl_tests += 1
        fcl = self._fcl
        for o, p in zip(self.objects, self.p0, strict=True):
            o.setTranslation(p + t * self.step)
            if fcl.collide(o, self.obj_co, self.request, fcl.CollisionResult()):
                return True
        return False


def _old_search(P, n: int, b: int) -> tuple[float, bool]:
    """``close_hand``'s coarse steps and bisection on predicate ``P(t)``: (t, touching)."""
    lo, hi = first_change(P, unit_steps(n), b)
    return (1.0, False) if hi is None else (lo, True)


def _walk_down(P, c: int, n: int, b: int) -> int:
    """Largest free grid index below colliding index ``c`` (galloping down, then bisection)."""
    hi_c, step = c, 1
    while True:
        lo_c = max(hi_c - step, 0)
        if lo_c == 0 or not P(cell_value(lo_c, n, b)):
            break
        hi_c, step = lo_c, 2 * step
    while hi_c - lo_c > 1:
        mid = (lo_c + hi_c) // 2
        if P(cell_value(mid, n, b)):
            hi_c = mid
        else:
            lo_c = mid
    return lo_c


def finger_closing(P, t_pred: float, n: int, b: int, stats: ClosingStats) -> tuple[float, bool]:
    """Closing fraction and touching flag of one finger from predicted first contact ``t_pred``."""
    N = n << b
    if not t_pred < 1.0:
        if not P(1.0):
            stats.confirmed += 1
            return 1.0, False
        stats.searched += 1
        return _old_search(P, n, b)
    c = min(int(np.floor(t_pred * N)), N - 1)
    if not P(cell_value(c + 1, n, b)):
        stats.searched += 1
        return _old_search(P, n, b)
    if c == 0 or not P(cell_value(c, n, b)):
        stats.confirmed += 1
        return cell_value(c, n, b), True
    stats.walked_down += 1
    return cell_value(_walk_down(P, c, n, b), n, b), True


def close_copies(
    obj, hand, fingers: list[LinearFinger], poses: np.ndarray, config: EvalConfig, obj_co, stats=None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Close ``hand`` at every GCP pose ``poses`` (C, 4, 4) on ``obj`` like ``close_hand`` would.

    Returns ``valid`` (C,) bool (open hand collision-free), ``t`` (C, num_fingers) closing
    fractions (0 where invalid) and ``touching`` (C, num_fingers) bool.
    """
    from shared.grasping.raycast import mesh_query

    stats = stats if stats is not None else ClosingStats()
    C, nf = len(poses), hand.num_fingers
    q_open = hand.open_config()
    valid = np.array([not hand.colliding_links(obj_co, P, q_open, first=True) for P in poses], dtype=bool)
    t = np.zeros((C, nf))
    touching = np.zeros((C, nf), dtype=bool)
    idx = np.flatnonzero(valid)
    if idx.size == 0:
        return valid, t, touching
    query = mesh_query(obj.mesh)
    n, b = config.coarse_steps, config.bisection_steps
    for f in fingers:
        pred = predict_first_contact(query, obj.mesh, f, poses[idx])
        test = _FingerTest(hand, f, obj_co, stats)
        for c, tp in zip(idx, pred, strict=True):
            test.place(poses[c])
            t[c, f.index], touching[c, f.index] = finger_closing(test, float(tp), n, b, stats)
    return valid, t, touching

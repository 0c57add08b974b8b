"""The planner interface and the helpers every planner shares (sampling, retreat, duplicates)."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from shared.errors import InvalidInput, MeshError
from shared.geometry.pose import rotation_angle_between
from shared.grasping.grasp import Grasp


@dataclass
class PlanResult:
    """Grasps found, attempts made (poses evaluated or rejected), seconds spent."""

    grasps: list[Grasp]
    attempts: int
    seconds: float
    stats: dict = field(default_factory=dict)


#: ``progress(found, wanted)``: grasps found so far and grasps asked for; called after each sampled batch
ProgressFn = Callable[[int, int], None]


class Planner(Protocol):
    """``plan(obj, hand, count, rng)`` returns at most ``count`` force-closure grasps (object frame)."""

    name: str

    def run(self, obj, hand, count: int, rng: np.random.Generator,
            progress: ProgressFn | None = None) -> PlanResult: ...

    def plan(self, obj, hand, count: int, rng: np.random.Generator) -> list[Grasp]: ...


class PlannerBase:
    """Shared input checks and bookkeeping; subclasses implement ``_run``."""

    name = "base"

    def __init__(self, config):
        self.config = config

    def run(self, obj, hand, count: int, rng: np.random.Generator,
            progress: ProgressFn | None = None) -> PlanResult:
        """Plan; ``progress(found, count)`` after each sampled batch and once at the end (may be None)."""
        check_inputs(obj, hand, count)
        if not isinstance(rng, np.random.Generator):
            raise InvalidInput("rng must be a numpy.random.Generator")
        t0 = time.perf_counter()
        result = self._run(obj, hand, int(count), rng, progress)
        result.seconds = time.perf_counter() - t0
        if progress is not None:
            progress(len(result.grasps), int(count))
        return result

    def plan(self, obj, hand, count: int, rng: np.random.Generator) -> list[Grasp]:
        return self.run(obj, hand, count, rng).grasps

    def _run(self, obj, hand, count: int, rng: np.random.Generator,
             progress: ProgressFn | None = None) -> PlanResult:  # pragma: no cover
        raise NotImplementedError


def check_inputs(obj, hand, count) -> None:
    """Clear errors for a non-positive count or an object without a closed volume."""
    if isinstance(count, bool) or not isinstance(count, int | np.integer) or count <= 0:
        raise InvalidInput(f"grasp count must be a positive integer, got {count!r}")
    if not getattr(obj, "watertight", False):
        raise MeshError(
            f"object {getattr(obj, 'id', '?')!r} is not watertight: grasp planning needs a closed volume "
            "(centre of mass, inside/outside for contacts); repair or re-import the mesh"
        )
    if getattr(hand, "num_fingers", 0) < 1:
        raise InvalidInput("the hand has no fingers")


def frame_from_z(z: np.ndarray, roll: float) -> np.ndarray:
    """Rotation (3, 3) whose third column is unit ``z`` (3,), rolled by ``roll`` radians about it."""
    z = z / np.linalg.norm(z)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    c, s = np.cos(roll), np.sin(roll)
    x, y = c * x + s * y, -s * x + c * y
    return np.stack([x, y, z], axis=1)


def retreat_until_free(
    hand, obj_co, T: np.ndarray, max_retreat: float, step: float = 0.01, refine: int = 5
) -> np.ndarray | None:
    """Move GCP pose ``T`` (4, 4) back along its -Z until the open hand is collision-free.

    Steps of ``step`` metres up to ``max_retreat``, then ``refine`` bisections back towards the
    object; returns the collision-free pose closest to the start found, or None.
    """
    z = T[:3, 2]
    q = hand.open_config()

    def at(d):
        P = T.copy()
        P[:3, 3] = T[:3, 3] - z * d
        return P

    if not hand.collides(obj_co, T, q):
        return T
    lo, hi = 0.0, None  # lo: colliding retreat, hi: free retreat
    d = step
    while d <= max_retreat + 1e-12:
        if not hand.collides(obj_co, at(d), q):
            hi = d
            break
        lo = d
        d += step
    if hi is None:
        return None
    for _ in range(refine):
        mid = 0.5 * (lo + hi)
        if hand.collides(obj_co, at(mid), q):
            lo = mid
        else:
            hi = mid
    return at(hi)


class DuplicateFilter:
    """Rejects poses within ``position`` metres and ``angle`` radians of an accepted one."""

    def __init__(self, position: float, angle: float):
        self.position = position
        self.angle = angle
        self._poses: list[np.ndarray] = []

    def is_duplicate(self, T: np.ndarray) -> bool:
        if not self._poses or self.position <= 0:
            return False
        P = np.stack(self._poses)
        close = np.linalg.norm(P[:, :3, 3] - T[:3, 3], axis=1) < self.position
        if not close.any():
            return False
        return bool(np.any(rotation_angle_between(P[close, :3, :3], T[:3, :3]) < self.angle))

    def add(self, T: np.ndarray) -> None:
        self._poses.append(np.asarray(T, dtype=float))

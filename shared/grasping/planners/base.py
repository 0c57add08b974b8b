"""The planner interface and the loop every planner shares (retreat, evaluate, force closure, duplicates).

A planner supplies only its candidate poses (:meth:`PlannerBase._batches`) and how far the open hand may
back off (:meth:`PlannerBase._retreat`); :meth:`PlannerBase._run` tries each candidate: the open hand
retreats along its -Z until collision-free, is closed and evaluated from scratch
(:func:`shared.grasping.evaluate.evaluate_grasp`), and a force-closure grasp is kept when its epsilon is at
least ``min_quality`` (else counted ``low_quality``) and no kept grasp lies within ``dedup_position``
metres and ``dedup_angle`` radians (else counted ``duplicates``).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from shared.errors import InvalidInput, MeshError
from shared.geometry.pose import rotation_angle_between
from shared.grasping.closing import first_change
from shared.grasping.config import EvalConfig
from shared.grasping.evaluate import GraspEvaluation, evaluate_grasp
from shared.grasping.grasp import Grasp
from shared.grasping.quality import object_wrench_epsilon
from shared.typed import ArrayF, FclObject, HandLike, ObjectLike


@dataclass
class PlanResult:
    """Grasps found, attempts made (poses evaluated or rejected), seconds spent."""

    grasps: list[Grasp]
    attempts: int
    seconds: float
    stats: dict[str, int] = field(default_factory=dict)


#: ``progress(found, wanted)``: grasps found so far and grasps asked for; called after each sampled batch
ProgressFn = Callable[[int, int], None]


class Planner(Protocol):
    """``plan(obj, hand, count, rng)`` returns at most ``count`` force-closure grasps (object frame)."""

    name: str

    def run(self, obj: ObjectLike, hand: HandLike, count: int, rng: np.random.Generator,
            progress: ProgressFn | None = None) -> PlanResult: ...

    def plan(self, obj: ObjectLike, hand: HandLike, count: int, rng: np.random.Generator) -> list[Grasp]: ...


class PlannerConfig(BaseModel):
    """Settings every planner has (metres, radians): evaluation, acceptance, duplicates, attempt budget."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    evaluation: EvalConfig = EvalConfig()
    min_quality: float = Field(0.0, ge=0)
    dedup_position: float = Field(0.005, ge=0)
    dedup_angle: float = Field(np.deg2rad(10.0), ge=0)
    max_attempts_per_grasp: int = Field(40, ge=1)
    batch: int = Field(64, ge=1)


@dataclass(frozen=True)
class Candidate:
    """One attempt: a GCP pose ``T_obj_gcp`` (4, 4) before the retreat, or None for an attempt the
    planner rejected before it had a pose; ``meta`` is added to the grasp's meta."""

    pose: ArrayF | None
    meta: dict[str, Any] = field(default_factory=dict)


#: the counters every planner reports, after its own (``PlannerBase.stat_names``)
LOOP_STATS = ("collision_free", "force_closure", "duplicates", "low_quality")


class PlannerBase:
    """Input checks and the shared planning loop; subclasses implement ``_batches`` and ``_retreat``."""

    name = "base"
    #: the planner's own counters in ``PlanResult.stats`` (incremented by ``_batches``)
    stat_names: tuple[str, ...] = ()

    def __init__(self, config: PlannerConfig) -> None:
        self.config = config

    def run(self, obj: ObjectLike, hand: HandLike, count: int, rng: np.random.Generator,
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

    def plan(self, obj: ObjectLike, hand: HandLike, count: int, rng: np.random.Generator) -> list[Grasp]:
        return self.run(obj, hand, count, rng).grasps

    # ------------------------------------------------------------------ what a planner supplies
    def _batches(self, obj: ObjectLike, hand: HandLike, rng: np.random.Generator,
                 stats: dict[str, int]) -> Iterator[Iterable[Candidate]]:  # pragma: no cover
        """Endless batches of candidates (each drawn lazily: the loop stops mid-batch when done)."""
        raise NotImplementedError

    def _retreat(self, hand: HandLike) -> tuple[float, float]:  # pragma: no cover
        """``(max_retreat, step)`` metres: how far and in which steps the open hand may back off."""
        raise NotImplementedError

    # ------------------------------------------------------------------ the shared loop
    def _run(self, obj: ObjectLike, hand: HandLike, count: int, rng: np.random.Generator,
             progress: ProgressFn | None = None) -> PlanResult:
        """Try candidates batch by batch until ``count`` grasps or ``count * max_attempts_per_grasp``
        attempts; returns the grasps with ``quality_normalized`` filled."""
        cfg = self.config
        stats = dict.fromkeys((*self.stat_names, *LOOP_STATS), 0)
        batches = self._batches(obj, hand, rng, stats)
        trial = _Trial(self.name, cfg, obj, hand, obj.collision_object(), self._retreat(hand), stats)
        grasps: list[Grasp] = []
        attempts = 0
        max_attempts = count * cfg.max_attempts_per_grasp

        def done() -> bool:
            return len(grasps) >= count or attempts >= max_attempts

        while not done():
            if progress is not None:
                progress(len(grasps), count)
            batch = iter(next(batches))
            while not done():  # checked before each candidate is drawn: no draw after the last attempt
                candidate = next(batch, None)
                if candidate is None:
                    break
                attempts += 1
                grasp = trial.attempt(candidate)
                if grasp is not None:
                    grasps.append(grasp)
        return PlanResult(normalize_grasps(obj, grasps, cfg.evaluation), attempts, 0.0, stats)


@dataclass
class _Trial:
    """One candidate's way to a grasp: retreat, evaluation, force closure, quality, duplicates."""

    planner: str
    config: PlannerConfig
    obj: ObjectLike
    hand: HandLike
    obj_co: FclObject
    retreat: tuple[float, float]
    stats: dict[str, int]
    dedup: DuplicateFilter = field(init=False)

    def __post_init__(self) -> None:
        self.dedup = DuplicateFilter(self.config.dedup_position, self.config.dedup_angle)

    def attempt(self, candidate: Candidate) -> Grasp | None:
        """The grasp at ``candidate`` if it is kept, else None (the reason counted in ``stats``)."""
        if candidate.pose is None:
            return None
        T = retreat_until_free(self.hand, self.obj_co, candidate.pose, *self.retreat)
        if T is None:
            return None
        self.stats["collision_free"] += 1
        ev = evaluate_grasp(self.obj, self.hand, T, self.config.evaluation, self.obj_co, normalize=False)
        if not ev.force_closure:
            return None
        self.stats["force_closure"] += 1
        if ev.quality < self.config.min_quality:
            self.stats["low_quality"] += 1
            return None
        if self.dedup.is_duplicate(T):
            self.stats["duplicates"] += 1
            return None
        self.dedup.add(T)
        return grasp_from_evaluation(ev, T, self.planner, candidate.meta)


def check_inputs(obj: Any, hand: Any, count: Any) -> None:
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


def grasp_from_evaluation(ev: GraspEvaluation, T: ArrayF, planner: str,
                          extra: dict[str, Any] | None = None) -> Grasp:
    """A :class:`Grasp` at ``T`` (4, 4) from its evaluation; ``quality_normalized`` left 0."""
    meta = {
        "planner": planner,
        "torque_scale": ev.torque_scale,
        "torque_scale_name": ev.torque_scale_name,
        "closing": [round(float(t), 6) for t in ev.t],
        "q": [round(float(v), 6) for v in ev.q],
    }
    meta.update(extra or {})
    return Grasp(T, ev.quality, 0.0, ev.force_closure, ev.contacts, meta)


def normalize_grasps(obj: ObjectLike, grasps: list[Grasp], config: EvalConfig) -> list[Grasp]:
    """Fill ``quality_normalized`` (one object-wrench-space hull per object, cached)."""
    if not grasps:
        return grasps
    ows = object_wrench_epsilon(obj, config)
    return [
        Grasp(
            g.pose,
            g.quality,
            g.quality / ows if ows > 0 else 0.0,
            g.force_closure,
            g.contacts,
            {**g.meta, "ows_epsilon": ows},
        )
        for g in grasps
    ]


def frame_from_z(z: ArrayF, roll: float) -> ArrayF:
    """Rotation (3, 3) whose third column is unit ``z`` (3,), rolled by ``roll`` radians about it."""
    z = z / np.linalg.norm(z)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    c, s = np.cos(roll), np.sin(roll)
    x, y = c * x + s * y, -s * x + c * y
    return np.stack([x, y, z], axis=1)


def _retreats(step: float, max_retreat: float) -> Iterator[float]:
    """``step, 2 step, ...`` (accumulated) up to ``max_retreat`` metres."""
    d = step
    while d <= max_retreat + 1e-12:
        yield d
        d += step


def retreat_until_free(
    hand: HandLike, obj_co: FclObject, T: ArrayF, max_retreat: float, step: float = 0.01, refine: int = 5
) -> ArrayF | None:
    """Move GCP pose ``T`` (4, 4) back along its -Z until the open hand is collision-free.

    Steps of ``step`` metres up to ``max_retreat``, then ``refine`` bisections back towards the
    object; returns the collision-free pose closest to the start found, or None.
    """
    z = T[:3, 2]
    q = hand.open_config()

    def at(d: float) -> ArrayF:
        P = T.copy()
        P[:3, 3] = T[:3, 3] - z * d
        return P

    if not hand.collides(obj_co, T, q):
        return T
    def free(d: float) -> bool:
        return not hand.collides(obj_co, at(d), q)

    _, d_free = first_change(free, _retreats(step, max_retreat), refine)
    return None if d_free is None else at(d_free)


class DuplicateFilter:
    """Rejects poses within ``position`` metres and ``angle`` radians of an accepted one."""

    def __init__(self, position: float, angle: float) -> None:
        self.position = position
        self.angle = angle
        self._poses: list[ArrayF] = []

    def is_duplicate(self, T: ArrayF) -> bool:
        if not self._poses or self.position <= 0:
            return False
        P = np.stack(self._poses)
        close = np.linalg.norm(P[:, :3, 3] - T[:3, 3], axis=1) < self.position
        if not close.any():
            return False
        return bool(np.any(rotation_angle_between(P[close, :3, :3], T[:3, :3]) < self.angle))

    def add(self, T: ArrayF) -> None:
        self._poses.append(np.asarray(T, dtype=float))

"""The ``approach`` planner (GraspStudio-like, any hand).

Each attempt samples a surface point ``p`` (area-weighted) with outward normal ``n``, puts the GCP
``depth`` inside the object along the approach direction ``z = -n`` (a random fraction of the object's
thickness along that line, so the fingers start around the middle of the material, see ``_depths``)
with a random roll about ``z``, centres the object between the fingers (``centre``: the start point
moves to the middle of the object's chord along the hand's closing axis, see ``closing_axis``; without
it a parallel jaw only fits around a box when the sampled point happens to lie within a few mm of the
box's mid-plane), retreats along ``-z`` until the open hand is collision-free, closes
the hand and evaluates the grasp from scratch (the loop of :mod:`.base`: force-closure grasps with
epsilon >= ``min_quality`` are kept unless a kept grasp lies within ``dedup_position`` metres and
``dedup_angle`` radians, near-duplicates in pose space).
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator

import numpy as np
from pydantic import Field

from shared.geometry.pose import make_pose
from shared.grasping.planners.base import Candidate, PlannerBase, PlannerConfig, frame_from_z
from shared.grasping.quality import sample_surface
from shared.grasping.raycast import MeshQuery, cast_ray, mesh_query
from shared.typed import ArrayF, HandLike, ObjectLike


class ApproachConfig(PlannerConfig):
    """Settings of the approach planner (metres, radians)."""

    max_depth: float = Field(0.1, ge=0)
    depth_fraction_min: float = Field(0.2, ge=0, le=1)
    depth_fraction_max: float = Field(0.8, ge=0, le=1)
    max_retreat: float = Field(0.2, gt=0)
    retreat_step: float = Field(0.01, gt=0)
    centre: bool = True


def closing_axis(hand: HandLike) -> ArrayF | None:
    """Unit axis (3,) in the GCP XY plane along which the fingers close onto each other, or None.

    From the pads: the last finger's pads against the mean of the other fingers' pads (the two jaws
    of a parallel gripper; the thumb against the opposing fingers of a three-finger hand).
    """
    pads = hand.pads()
    fingers = [f.name for f in hand.fingers]
    last = [p.center for p in pads if p.finger == fingers[-1]]
    rest = [p.center for p in pads if p.finger != fingers[-1]]
    if not last or not rest:
        return None
    a = np.mean(last, axis=0) - np.mean(rest, axis=0)
    a[2] = 0.0
    n = np.linalg.norm(a)
    return a / n if n > 1e-6 else None


def _centre_on_chord(query: MeshQuery, point: ArrayF, axis: ArrayF, reach: float = 0.3) -> ArrayF:
    """Move ``point`` (inside the object) to the middle of the object's chord through it along ``axis``."""
    d_plus, _ = cast_ray(query, point, axis, reach, facing="back", segment=0.04)
    d_minus, _ = cast_ray(query, point, -axis, reach, facing="back", segment=0.04)
    if not (np.isfinite(d_plus) and np.isfinite(d_minus)):
        return point
    return point + axis * 0.5 * (d_plus - d_minus)


class ApproachPlanner(PlannerBase):
    name = "approach"
    config: ApproachConfig

    def __init__(self, config: ApproachConfig | None = None) -> None:
        super().__init__(config or ApproachConfig())

    def _retreat(self, hand: HandLike) -> tuple[float, float]:
        return self.config.max_retreat, self.config.retreat_step

    def _batches(self, obj: ObjectLike, hand: HandLike, rng: np.random.Generator,
                 stats: dict[str, int]) -> Iterator[Iterable[Candidate]]:
        query = mesh_query(obj.mesh)
        axis = closing_axis(hand)
        while True:
            yield self._batch(obj, query, axis, rng)

    def _batch(self, obj: ObjectLike, query: MeshQuery, axis: ArrayF | None,
               rng: np.random.Generator) -> Iterator[Candidate]:
        """``batch`` poses: a surface point, its approach ``-n`` rolled at random, the start depth."""
        cfg = self.config
        pts, nrm = sample_surface(obj.mesh, cfg.batch, rng)
        rolls = rng.uniform(0, 2 * np.pi, cfg.batch)
        depths = _depths(obj, pts, nrm, rng, cfg)
        for p, n, roll, depth in zip(pts, nrm, rolls, depths, strict=True):
            R = frame_from_z(-n, roll)
            start = p - n * depth
            if cfg.centre and axis is not None:
                start = _centre_on_chord(query, start, R @ axis)
            yield Candidate(make_pose(R, start))


def _depths(
    obj: ObjectLike, pts: ArrayF, nrm: ArrayF, rng: np.random.Generator, cfg: ApproachConfig
) -> ArrayF:
    """Start depth (metres) of the GCP below each surface point along the approach ``-n``.

    A uniform fraction in ``[depth_fraction_min, depth_fraction_max]`` of the object's thickness along
    the approach line (first exit of a ray into the object), capped at ``max_depth``: the fingers start
    around the middle of the material in front of them rather than at its rim.
    """
    query = mesh_query(obj.mesh)
    thickness = np.empty(len(pts))
    reach = cfg.max_depth / max(cfg.depth_fraction_min, 1e-3)
    for i in range(len(pts)):
        d, _ = cast_ray(query, pts[i] - 1e-5 * nrm[i], -nrm[i], reach, facing="back", segment=0.04)
        thickness[i] = d if np.isfinite(d) else reach
    frac = rng.uniform(cfg.depth_fraction_min, cfg.depth_fraction_max, len(pts))
    return np.minimum(frac * thickness, cfg.max_depth)

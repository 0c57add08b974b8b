"""The ``approach`` planner (GraspStudio-like, any hand).

Each attempt samples a surface point ``p`` (area-weighted) with outward normal ``n``, puts the GCP
``depth`` inside the object along the approach direction ``z = -n`` (a random fraction of the object's
thickness along that line, so the fingers start around the middle of the material, see ``_depths``)
with a random roll about ``z``, centres the object between the fingers (``centre``: the start point
moves to the middle of the object's chord along the hand's closing axis, see ``closing_axis``; without
it a parallel jaw only fits around a box when the sampled point happens to lie within a few mm of the
box's mid-plane), retreats along ``-z`` until the open hand is collision-free, closes
the hand and evaluates the grasp from scratch (:func:`shared.grasping.evaluate.evaluate_grasp`).
Force-closure grasps with epsilon >= ``min_quality`` are kept unless a kept grasp lies within
``dedup_position`` metres and ``dedup_angle`` radians (near-duplicates in pose space).
"""

from __future__ import annotations

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from shared.geometry.pose import make_pose
from shared.grasping.config import EvalConfig
from shared.grasping.evaluate import evaluate_grasp
from shared.grasping.grasp import Grasp
from shared.grasping.planners.base import (
    DuplicateFilter,
    PlannerBase,
    PlanResult,
    frame_from_z,
    retreat_until_free,
)
from shared.grasping.quality import object_wrench_epsilon, sample_surface
from shared.grasping.raycast import cast_ray, mesh_query


class ApproachConfig(BaseModel):
    """Settings of the approach planner (metres, radians)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    evaluation: EvalConfig = EvalConfig()
    min_quality: float = Field(0.0, ge=0)
    max_depth: float = Field(0.1, ge=0)
    depth_fraction_min: float = Field(0.2, ge=0, le=1)
    depth_fraction_max: float = Field(0.8, ge=0, le=1)
    max_retreat: float = Field(0.2, gt=0)
    retreat_step: float = Field(0.01, gt=0)
    dedup_position: float = Field(0.005, ge=0)
    dedup_angle: float = Field(np.deg2rad(10.0), ge=0)
    max_attempts_per_grasp: int = Field(40, ge=1)
    batch: int = Field(64, ge=1)
    centre: bool = True


def closing_axis(hand) -> np.ndarray | None:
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


def _centre_on_chord(query, point: np.ndarray, axis: np.ndarray, reach: float = 0.3) -> np.ndarray:
    """Move ``point`` (inside the object) to the middle of the object's chord through it along ``axis``."""
    d_plus, _ = cast_ray(query, point, axis, reach, facing="back", segment=0.04)
    d_minus, _ = cast_ray(query, point, -axis, reach, facing="back", segment=0.04)
    if not (np.isfinite(d_plus) and np.isfinite(d_minus)):
        return point
    return point + axis * 0.5 * (d_plus - d_minus)


class ApproachPlanner(PlannerBase):
    name = "approach"

    def __init__(self, config: ApproachConfig | None = None):
        super().__init__(config or ApproachConfig())

    def _run(self, obj, hand, count: int, rng: np.random.Generator, progress=None) -> PlanResult:
        cfg: ApproachConfig = self.config
        obj_co = obj.collision_object()
        query = mesh_query(obj.mesh)
        axis = closing_axis(hand)
        dedup = DuplicateFilter(cfg.dedup_position, cfg.dedup_angle)
        grasps: list[Grasp] = []
        attempts = 0
        stats = {"collision_free": 0, "force_closure": 0, "duplicates": 0, "low_quality": 0}
        max_attempts = count * cfg.max_attempts_per_grasp
        while len(grasps) < count and attempts < max_attempts:
            if progress is not None:
                progress(len(grasps), count)
            pts, nrm = sample_surface(obj.mesh, cfg.batch, rng)
            rolls = rng.uniform(0, 2 * np.pi, cfg.batch)
            depths = _depths(obj, pts, nrm, rng, cfg)
            for p, n, roll, depth in zip(pts, nrm, rolls, depths, strict=True):
                if len(grasps) >= count or attempts >= max_attempts:
                    break
                attempts += 1
                R = frame_from_z(-n, roll)
                start = p - n * depth
                if cfg.centre and axis is not None:
                    start = _centre_on_chord(query, start, R @ axis)
                T = retreat_until_free(hand, obj_co, make_pose(R, start), cfg.max_retreat, cfg.retreat_step)
                if T is None:
                    continue
                stats["collision_free"] += 1
                ev = evaluate_grasp(obj, hand, T, cfg.evaluation, obj_co, normalize=False)
                if not ev.force_closure:
                    continue
                stats["force_closure"] += 1
                if ev.quality < cfg.min_quality:
                    stats["low_quality"] += 1
                    continue
                if dedup.is_duplicate(T):
                    stats["duplicates"] += 1
                    continue
                dedup.add(T)
                grasps.append(_grasp(ev, T, self.name))
        return PlanResult(_normalize(obj, grasps, cfg.evaluation), attempts, 0.0, stats)


def _depths(
    obj, pts: np.ndarray, nrm: np.ndarray, rng: np.random.Generator, cfg: ApproachConfig
) -> np.ndarray:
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


def _grasp(ev, T: np.ndarray, planner: str, extra: dict | None = None) -> Grasp:
    meta = {
        "planner": planner,
        "torque_scale": ev.torque_scale,
        "torque_scale_name": ev.torque_scale_name,
        "closing": [round(float(t), 6) for t in ev.t],
        "q": [round(float(v), 6) for v in ev.q],
    }
    meta.update(extra or {})
    return Grasp(T, ev.quality, 0.0, ev.force_closure, ev.contacts, meta)


def _normalize(obj, grasps: list[Grasp], config: EvalConfig) -> list[Grasp]:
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

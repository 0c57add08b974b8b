"""The ``antipodal`` planner (parallel jaws: a hand with exactly two pads on two fingers).

Each attempt samples a surface point ``p1`` (normal ``n1``) and casts a ray into the object along
``-n1`` to the first exit point ``p2`` (normal ``n2``). The pair is antipodal when the line ``p1 -> p2``
lies inside both friction cones (half-angle ``atan(mu)``) and its length fits the hand's opening
(``max_aperture - 2 * margin``). The hand's closing axis (pad to pad) is aligned with the line, the
GCP put at the midpoint, and ``approaches`` approach directions around the line (random phase) are
tried; a colliding open hand retreats along -Z at most half a pad length. Each pose is closed and
evaluated from scratch; force-closure, non-duplicate grasps are kept.
"""

from __future__ import annotations

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from shared.errors import InvalidInput
from shared.grasping.config import EvalConfig
from shared.grasping.evaluate import evaluate_grasp
from shared.grasping.grasp import Grasp
from shared.grasping.planners.approach import _grasp, _normalize
from shared.grasping.planners.base import DuplicateFilter, PlannerBase, PlanResult, retreat_until_free
from shared.grasping.quality import sample_surface
from shared.grasping.raycast import cast_ray, mesh_query


class AntipodalConfig(BaseModel):
    """Settings of the antipodal planner (metres, radians)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    evaluation: EvalConfig = EvalConfig()
    min_quality: float = Field(0.0, ge=0)
    approaches: int = Field(4, ge=1, le=64)
    margin: float = Field(0.002, ge=0)
    dedup_position: float = Field(0.005, ge=0)
    dedup_angle: float = Field(np.deg2rad(10.0), ge=0)
    max_attempts_per_grasp: int = Field(40, ge=1)
    batch: int = Field(64, ge=1)


def _hand_axes(hand) -> tuple[np.ndarray, np.ndarray]:
    """Closing axis (pad 0 -> pad 1, unit, GCP frame) and the GCP approach axis Z."""
    pads = hand.pads()
    if len(pads) != 2 or pads[0].finger == pads[1].finger:
        raise InvalidInput(
            f"the antipodal planner needs a parallel-jaw hand with two pads; {hand.name} has "
            f"{len(pads)} pads on {hand.num_fingers} fingers (use --planner approach)"
        )
    axis = pads[1].center - pads[0].center
    axis -= axis[2] * np.array([0.0, 0.0, 1.0])
    norm = np.linalg.norm(axis)
    if norm < 1e-6:
        raise InvalidInput(f"hand {hand.name}: the pads are not across the GCP's XY plane")
    return axis / norm, np.array([0.0, 0.0, 1.0])


class AntipodalPlanner(PlannerBase):
    name = "antipodal"

    def __init__(self, config: AntipodalConfig | None = None):
        super().__init__(config or AntipodalConfig())

    def _run(self, obj, hand, count: int, rng: np.random.Generator, progress=None) -> PlanResult:
        cfg: AntipodalConfig = self.config
        c_g, z_g = _hand_axes(hand)
        B_hand = np.stack([c_g, z_g, np.cross(c_g, z_g)], axis=1)  # hand basis (columns), GCP frame
        width_max = hand.max_aperture - 2 * cfg.margin
        pad_half = 0.5 * float(max(p.size.max() for p in hand.pads()))
        cos_cone = np.cos(np.arctan(cfg.evaluation.mu))
        query = mesh_query(obj.mesh)
        obj_co = obj.collision_object()
        dedup = DuplicateFilter(cfg.dedup_position, cfg.dedup_angle)
        grasps: list[Grasp] = []
        attempts = 0
        stats = {"pairs": 0, "collision_free": 0, "force_closure": 0, "duplicates": 0}
        max_attempts = count * cfg.max_attempts_per_grasp
        while len(grasps) < count and attempts < max_attempts:
            if progress is not None:
                progress(len(grasps), count)
            p1, n1 = sample_surface(obj.mesh, cfg.batch, rng)
            dist = np.full(len(p1), np.inf)
            face = np.full(len(p1), -1)
            for i in range(len(p1)):  # one short ray per sample (their boxes differ)
                dist[i], face[i] = cast_ray(
                    query, p1[i] - 1e-5 * n1[i], -n1[i], width_max + 1e-5, facing="back"
                )
            for i in range(len(p1)):
                if len(grasps) >= count or attempts >= max_attempts:
                    break
                if not np.isfinite(dist[i]):  # no exit point within the opening: a failed attempt
                    attempts += 1
                    continue
                p2 = p1[i] - n1[i] * dist[i]
                n2 = query.face_normals[face[i]]
                line = p2 - p1[i]
                width = np.linalg.norm(line)
                if width < 1e-3:
                    attempts += 1
                    continue
                a = line / width
                # the line must lie in both friction cones: inward along -n1 at p1, along +n2 at p2
                if -(a @ n1[i]) < cos_cone or (a @ n2) < cos_cone:
                    attempts += 1
                    continue
                stats["pairs"] += 1
                mid = 0.5 * (p1[i] + p2)
                phase = rng.uniform(0, 2 * np.pi)
                helper = np.array([1.0, 0.0, 0.0]) if abs(a[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
                e1 = np.cross(a, helper)
                e1 /= np.linalg.norm(e1)
                e2 = np.cross(a, e1)
                for k in range(cfg.approaches):
                    if len(grasps) >= count or attempts >= max_attempts:
                        break
                    attempts += 1
                    ang = phase + 2 * np.pi * k / cfg.approaches
                    z_o = np.cos(ang) * e1 + np.sin(ang) * e2
                    B_obj = np.stack([a, z_o, np.cross(a, z_o)], axis=1)
                    T = np.eye(4)
                    T[:3, :3] = B_obj @ B_hand.T
                    T[:3, 3] = mid
                    T = retreat_until_free(hand, obj_co, T, pad_half, step=pad_half / 4)
                    if T is None:
                        continue
                    stats["collision_free"] += 1
                    ev = evaluate_grasp(obj, hand, T, cfg.evaluation, obj_co, normalize=False)
                    if not ev.force_closure:
                        continue
                    stats["force_closure"] += 1
                    if ev.quality < cfg.min_quality or dedup.is_duplicate(T):
                        stats["duplicates"] += 1
                        continue
                    dedup.add(T)
                    grasps.append(_grasp(ev, T, self.name, {"width": round(float(width), 6)}))
        return PlanResult(_normalize(obj, grasps, cfg.evaluation), attempts, 0.0, stats)

"""The ``antipodal`` planner (parallel jaws: a hand with exactly two pads on two fingers).

Each attempt samples a surface point ``p1`` (normal ``n1``) and casts a ray into the object along
``-n1`` to the first exit point ``p2`` (normal ``n2``). The pair is antipodal when the line ``p1 -> p2``
lies inside both friction cones (half-angle ``atan(mu)``) and its length fits the hand's opening
(``max_aperture - 2 * margin``). The hand's closing axis (pad to pad) is aligned with the line, the
GCP put at the midpoint, and ``approaches`` approach directions around the line (random phase) are
tried; a colliding open hand retreats along -Z at most half a pad length. Each pose is closed and
evaluated from scratch by the loop of :mod:`.base` (force-closure grasps of epsilon >= ``min_quality``
that are not near-duplicates are kept).
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator

import numpy as np
from pydantic import Field

from shared.errors import InvalidInput
from shared.grasping.planners.base import Candidate, PlannerBase, PlannerConfig
from shared.grasping.quality import sample_surface
from shared.grasping.raycast import MeshQuery, cast_ray, mesh_query
from shared.typed import ArrayF, HandLike, ObjectLike


class AntipodalConfig(PlannerConfig):
    """Settings of the antipodal planner (metres, radians)."""

    approaches: int = Field(4, ge=1, le=64)
    margin: float = Field(0.002, ge=0)


def _hand_axes(hand: HandLike) -> tuple[ArrayF, ArrayF]:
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


def _pad_half(hand: HandLike) -> float:
    """Half the largest pad side (metres): how far the open hand may back off."""
    return 0.5 * float(max(p.size.max() for p in hand.pads()))


class AntipodalPlanner(PlannerBase):
    name = "antipodal"
    stat_names = ("pairs",)
    config: AntipodalConfig

    def __init__(self, config: AntipodalConfig | None = None) -> None:
        super().__init__(config or AntipodalConfig())

    def _retreat(self, hand: HandLike) -> tuple[float, float]:
        pad_half = _pad_half(hand)
        return pad_half, pad_half / 4

    def _batches(self, obj: ObjectLike, hand: HandLike, rng: np.random.Generator,
                 stats: dict[str, int]) -> Iterator[Iterable[Candidate]]:
        c_g, z_g = _hand_axes(hand)  # checked before planning starts
        B_hand = np.stack([c_g, z_g, np.cross(c_g, z_g)], axis=1)  # hand basis (columns), GCP frame
        query = mesh_query(obj.mesh)

        def batches() -> Iterator[Iterable[Candidate]]:
            while True:
                yield self._batch(obj, hand, query, B_hand, rng, stats)

        return batches()

    def _batch(self, obj: ObjectLike, hand: HandLike, query: MeshQuery, B_hand: ArrayF,
               rng: np.random.Generator, stats: dict[str, int]) -> Iterator[Candidate]:
        """``batch`` surface points; per antipodal pair ``approaches`` poses, else one failed attempt."""
        cfg = self.config
        width_max = hand.max_aperture - 2 * cfg.margin
        cos_cone = np.cos(np.arctan(cfg.evaluation.mu))
        p1, n1 = sample_surface(obj.mesh, cfg.batch, rng)
        dist = np.full(len(p1), np.inf)
        face = np.full(len(p1), -1)
        for i in range(len(p1)):  # one short ray per sample (their boxes differ)
            dist[i], face[i] = cast_ray(query, p1[i] - 1e-5 * n1[i], -n1[i], width_max + 1e-5, facing="back")
        for i in range(len(p1)):
            pair = _antipodal_pair(query, p1[i], n1[i], dist[i], face[i], cos_cone)
            if pair is None:  # no exit point within the opening, or outside a friction cone
                yield Candidate(None)
                continue
            stats["pairs"] += 1
            mid, a, width = pair
            yield from _poses_around(mid, a, B_hand, cfg.approaches, rng.uniform(0, 2 * np.pi),
                                     {"width": round(width, 6)})


def _antipodal_pair(query: MeshQuery, p1: ArrayF, n1: ArrayF, dist: float, face: int,
                    cos_cone: float) -> tuple[ArrayF, ArrayF, float] | None:
    """``(midpoint (3,), unit line p1 -> p2 (3,), width m)`` when the ray's exit ``p2`` makes an antipodal
    pair with ``p1`` (normal ``n1``), else None."""
    if not np.isfinite(dist):
        return None
    p2 = p1 - n1 * dist
    n2 = query.face_normals[face]
    line = p2 - p1
    width = np.linalg.norm(line)
    if width < 1e-3:
        return None
    a = line / width
    # the line must lie in both friction cones: inward along -n1 at p1, along +n2 at p2
    if -(a @ n1) < cos_cone or (a @ n2) < cos_cone:
        return None
    return 0.5 * (p1 + p2), a, float(width)


def _poses_around(mid: ArrayF, a: ArrayF, B_hand: ArrayF, approaches: int, phase: float,
                  meta: dict[str, float]) -> Iterator[Candidate]:
    """``approaches`` GCP poses at ``mid`` closing along ``a``, approach directions evenly around ``a``
    starting at ``phase`` radians."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(a[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(a, helper)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(a, e1)
    for k in range(approaches):
        ang = phase + 2 * np.pi * k / approaches
        z_o = np.cos(ang) * e1 + np.sin(ang) * e2
        B_obj = np.stack([a, z_o, np.cross(a, z_o)], axis=1)
        T = np.eye(4)
        T[:3, :3] = B_obj @ B_hand.T
        T[:3, 3] = mid
        yield Candidate(T, meta)

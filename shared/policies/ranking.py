"""Pick a grasp by ranking candidates with a quality scorer (gqcnn's "policy" between perception and grasps).

:class:`RankedPolicy` is a predictor (see :mod:`shared.policies`): on one network input it takes seed grasps
(the heuristic's and those of the given ``seeders``, e.g. the regression network), varies each over a fixed
grid (:func:`shared.policies.candidates.grid_params`), scores every candidate with ``scorer``, runs AVPP on
the network input for the ``top_k`` best, scores the shifted poses again and returns the candidate (before
AVPP, so that the pipeline's own AVPP reports the shift) whose shifted pose scores best.

With ``RankingConfig.face_below`` set, a view whose best score after AVPP is below it (or where every
candidate was ruled out, typically an object wider than the opening in every image direction) gets a
fallback instead, the first of ``RankingConfig.fallbacks`` that has one: ``"faces"``, the face grasp of
:mod:`shared.policies.faces` when the object has a face thin enough for the jaws; ``"parts"``, the best
part grasp of :mod:`shared.policies.slices` (jaws on a rim or a handle) by the silhouette score in slice
mode, when one is free after AVPP and scores at least ``part_min_score``; ``"walls"``, the wall grasp of
:func:`shared.policies.slices.wall_grasps` (a tilted approach along a thin wall seen at an angle), the
most tilted one whose jaws open in seen-free space and that is free after AVPP; ``"flat_faces"``, the face
grasp on a flat face only, tried below its own threshold ``RankingConfig.flat_face_below`` (the bundled policy
tries it first, whatever the ranked score); ``"strips"``, the strip grasp of :mod:`shared.policies.faces`
(the approach along a face's normal, the jaws across its narrow side) where a face is narrow enough.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Protocol

import numpy as np

from shared.errors import InvalidInput
from shared.geometry.pose import make_pose, pos_rpy_to_pose, pose_to_pos_rpy
from shared.policies.candidates import CandidateGrid, candidates_from_seeds, grid_params, param_rotations
from shared.policies.faces import (
    FaceConfig,
    FaceGrasps,
    eligible_strips,
    object_face_grasps,
    pick_face_grasp,
    pick_strip_grasp,
)
from shared.policies.heuristic import heuristic_pose
from shared.policies.slices import SliceConfig, Slices, jaws_in_free_space, slice_grasps, wall_grasps


class Scorer(Protocol):
    """Grasp-quality scores (N,) (higher is better) of poses (N, 4, 4) on one network input (h, w) m.

    A scorer may also have ``bind(depth) -> (poses -> scores)``, doing its per-image work once for the
    several sets of poses a request scores on one image (:func:`bind_scorer`)."""

    def score(self, depth: np.ndarray, poses: np.ndarray) -> np.ndarray: ...


BoundScorer = Callable[[np.ndarray], np.ndarray]


def bind_scorer(scorer: Scorer, depth: np.ndarray) -> BoundScorer:
    """``poses (N, 4, 4) -> scores (N,)`` of ``scorer`` on ``depth`` (h, w) m: its ``bind`` when it has
    one (the same scores as ``score``, the image's work done once), else ``score`` on that image."""
    bind = getattr(scorer, "bind", None)
    if bind is not None:
        return bind(depth)
    return lambda poses: scorer.score(depth, poses)


class WeightedScorer:
    """A :class:`Scorer` adding the scores of several scorers with weights; ``-inf`` from any stays.

    Scorers run in the given order, each only on the poses still finite after the ones before it (a pose
    at ``-inf`` stays there whatever the others say), so a cheap scorer that rules poses out should come
    first: the sums are the same as scoring every pose with every scorer.
    """

    def __init__(self, scorers: tuple[Scorer, ...], weights: tuple[float, ...]):
        if len(scorers) != len(weights) or not scorers:
            raise ValueError("WeightedScorer needs one weight per scorer")
        self.scorers, self.weights = tuple(scorers), tuple(float(w) for w in weights)

    def score(self, depth: np.ndarray, poses: np.ndarray) -> np.ndarray:
        return self.bind(depth)(poses)

    def bind(self, depth: np.ndarray) -> BoundScorer:
        """``poses -> scores`` on ``depth`` with every part bound to the image once (:func:`bind_scorer`)."""
        parts = [bind_scorer(scorer, depth) for scorer in self.scorers]

        def score(poses: np.ndarray) -> np.ndarray:
            poses = np.asarray(poses)
            total = np.zeros(len(poses))
            live = np.arange(len(poses))
            for part, weight in zip(parts, self.weights, strict=True):
                if not live.size:
                    break
                total[live] = total[live] + weight * np.asarray(part(poses[live]), dtype=float)
                live = live[np.isfinite(total[live])]
            return total

        return score


class Seeder(Protocol):
    """A predictor: network input (h, w) float32 m -> (6,) ``(x, y, z, roll, pitch, yaw)``."""

    def predict(self, depth: np.ndarray) -> np.ndarray: ...


@dataclass(frozen=True)
class RankingConfig:
    """``grid`` of candidates per seed; ``top_k`` candidates re-scored after AVPP. With ``robust_copies`` >
    0, the choice among those is the one whose share of itself and that many displaced copies (fixed
    offsets: ``robust_sigma_m`` per axis, ``robust_sigma_deg`` per rotation axis, in the GCP frame) scoring
    at least ``face_below`` is largest, a proxy of the force-closure rate under pose uncertainty.
    ``face_below``: the score under which the first of ``fallbacks`` that has a grasp (``"faces"``: the face
    grasp of ``faces``; ``"parts"``: the part grasp of ``parts`` scoring at least ``part_min_score``;
    ``"walls"``: the wall grasp) replaces the ranked choice (None: never); ``part_below``, where set, is
    that score for the part grasp alone (a part grasp can then replace a ranked choice that the face grasp
    would not).
    ``part_top_k``: part (and wall) grasps moved by AVPP before the choice. ``part_robust_copies``: the part
    grasp is chosen by the share of that many displaced copies (as ``robust_copies``) that still score at
    least ``part_min_score``. ``part_candidates``: that many of the best part grasps (by :func:`part_scorer`)
    join the grid's candidates in the ranking (the scorer should then judge them in slice mode).
    ``"flat_faces"``: the face grasp on a flat face only (normals spread at most ``flat_face_spread_deg``),
    tried below ``flat_face_below`` (a large value: whatever the ranked score).
    ``source_choice``: instead of the first fallback that has a grasp, every fallback tried (each below its
    threshold) competes with the ranked choice by the policy's ``judge`` score of its pose after AVPP (the
    quality network's logit in the bundled policy), plus ``source_bias`` ``(fallback, offset)`` pairs; the
    best is returned (ties: the ranked choice, then the fallbacks in order; where no pose is free after
    AVPP, the first fallback that has a grasp, as without it). ``source_parts_below``: the part and wall
    grasps (the costly sources, about 10 ms each) are made only where the best of the others is below
    this (None: always); ``source_walls_below``, where set, puts the wall grasp after them, made only where
    the best of all the others (the part grasp included) is below it (the quality network was never
    trained on wall grasps: a large ``source_bias`` for ``"walls"`` then makes it the last resort).
    ``strip_options``: with ``source_choice``, the strip grasps of that many narrow faces compete (the most
    visible first, :func:`shared.policies.faces.eligible_strips`); without it, or at 1, the most visible
    one's alone."""

    grid: CandidateGrid = CandidateGrid()
    top_k: int = 6
    use_heuristic_seed: bool = True
    robust_copies: int = 0
    robust_sigma_m: float = 0.005
    robust_sigma_deg: float = 4.0
    face_below: float | None = None
    faces: FaceConfig = FaceConfig()
    fallbacks: tuple[str, ...] = ("faces",)
    parts: SliceConfig = SliceConfig()
    part_min_score: float = 0.0
    part_candidates: int = 0
    part_below: float | None = None
    part_robust_copies: int = 0
    part_top_k: int = 6
    flat_face_below: float | None = None
    flat_face_spread_deg: float = 2.0
    source_choice: bool = False
    source_bias: tuple[tuple[str, float], ...] = ()
    source_parts_below: float | None = None
    source_walls_below: float | None = None
    strip_options: int = 1

    def below(self, fallback: str) -> float | None:
        """The ranked score under which ``fallback`` is tried: ``face_below``, or for ``"parts"``
        ``part_below`` where set (None: never)."""
        if fallback == "parts" and self.part_below is not None:
            return self.part_below
        if fallback == "flat_faces":
            return self.flat_face_below
        return self.face_below

    def __post_init__(self) -> None:
        unknown = [f for f in self.fallbacks if f not in FALLBACKS]
        if unknown:
            raise InvalidInput(f"unknown ranking fallback(s) {unknown}; choose from {', '.join(FALLBACKS)}")
        biased = [name for name, _ in self.source_bias if name not in FALLBACKS]
        if biased:
            raise InvalidInput(f"source_bias names unknown fallback(s) {biased}; "
                               f"choose from {', '.join(FALLBACKS)}")


#: the fallbacks a weak ranked choice can give way to (``RankingConfig.fallbacks``) and the
#: ``RankedChoice.seed`` of each one's grasp
FALLBACK_SEEDS = {"faces": -1, "parts": -2, "walls": -3, "flat_faces": -4, "strips": -5}
FALLBACKS = tuple(FALLBACK_SEEDS)
_LAZY_SOURCES = ("parts", "walls")  # with ``source_parts_below``: made only where the others are not enough
_FALLBACK_NAMES = {seed: name for name, seed in FALLBACK_SEEDS.items()}


@dataclass(frozen=True)
class RankedChoice:
    """The chosen candidate ``T`` (4, 4) (before AVPP), its score after AVPP, the seed it came from
    (``FALLBACK_SEEDS``: ``-1`` the face grasp, ``-2`` a part grasp (a fallback, or a part candidate that won
    the ranking), ``-3`` a wall grasp; a fallback's ``score`` is the ranked choice's that it replaced), and
    the time of each step in milliseconds (``seeds``, ``score``, ``avpp``, ``rescore``, and ``faces``,
    ``parts`` or ``walls`` where those ran, or ``sources`` for all of them with ``source_choice``)."""

    T: np.ndarray
    score: float
    seed: int
    num_candidates: int
    timings_ms: dict[str, float] = field(default_factory=dict)


class RankedPolicy:
    """A predictor that ranks grid candidates around seeds with ``scorer`` (see the module doc)."""

    def __init__(self, scorer: Scorer, hand, camera, seeders: tuple[Seeder, ...] = (),
                 config: RankingConfig = RankingConfig(), model_id: str = "ranked", record=None,
                 judge: Scorer | None = None):
        self.scorer, self.hand, self.camera, self.seeders = scorer, hand, camera, tuple(seeders)
        self.judge = scorer if judge is None else judge  # compares the sources (``source_choice``)
        self.config, self.model_id, self.record = config, model_id, record
        self.quality_record: dict | None = None  # the quality network's record, when one is loaded
        self.image_size = int(camera.width)
        self._params = grid_params(config.grid)
        self._rotations = param_rotations(self._params)  # fixed grid: its rotations are computed once
        self._copies = displacements(config.robust_copies, config.robust_sigma_m, config.robust_sigma_deg,
                                     np.random.default_rng(0))  # fixed offsets: the same for every request
        self._part_copies = displacements(config.part_robust_copies, config.robust_sigma_m,
                                          config.robust_sigma_deg, np.random.default_rng(1))

    def seeds(self, depth: np.ndarray) -> np.ndarray:
        """Seed poses (s, 4, 4) in the network frame."""
        out = [pos_rpy_to_pose(np.asarray(s.predict(depth), dtype=float)) for s in self.seeders]
        if self.config.use_heuristic_seed:
            out.insert(0, heuristic_pose(self.camera.backproject(depth)))
        return np.stack(out)

    def choose(self, depth: np.ndarray) -> RankedChoice:
        """Rank the candidates of ``depth`` (h, w) float32 m (Z-compensated network input)."""
        from shared.policies.labels import avpp_on_depth

        clock = _Clock()
        cands = candidates_from_seeds(self.seeds(depth), self._params, self._rotations)
        grid_count = len(cands)
        if self.config.part_candidates:
            config = self.config
            parts, _, _ = ranked_part_grasps(depth, self.camera, config.parts, config.part_candidates)
            cands = np.concatenate([cands, parts])
        clock.lap("seeds")
        score_poses = bind_scorer(self.scorer, depth)  # the image's work (outline, tensors) done once
        scores = np.asarray(score_poses(cands), dtype=float)
        top = np.argsort(-scores)[: self.config.top_k]
        clock.lap("score")
        shifted, _, free = avpp_on_depth(self.hand, cands[top], depth, self.camera)
        clock.lap("avpp")
        after = np.where(free, np.asarray(score_poses(shifted), dtype=float), -np.inf)
        pick = int(np.argmax(self._robust_key(score_poses, shifted, after)))
        best = int(top[pick]) if np.isfinite(after).any() else int(top[0])
        score = float(after[pick])
        clock.lap("rescore")
        memo = _Memo()  # the image's face grasps and slices, made once for the fallbacks that share them
        seed = best // len(self._params) if best < grid_count else -2
        if self.config.source_choice:
            ranked = (cands[best], shifted[pick] if np.isfinite(after[pick]) else None, seed)
            chosen, seed = self._choose_source(depth, score, ranked, memo, clock)
            return RankedChoice(chosen, score, seed, len(cands), clock.laps)
        for name in self.config.fallbacks:
            below = self.config.below(name)
            if below is None or score >= below:
                continue
            T = self._fallback(name, depth, memo)
            clock.lap(name)
            if T is not None:
                return RankedChoice(T, score, FALLBACK_SEEDS[name], len(cands), clock.laps)
        return RankedChoice(cands[best], score, seed, len(cands), clock.laps)

    def _choose_source(self, depth: np.ndarray, score: float, ranked: tuple, memo: _Memo,
                       clock: _Clock) -> tuple[np.ndarray, int]:
        """``source_choice``: the pose (4, 4) and seed of the best of the ranked choice ``ranked`` (its pose,
        its pose after AVPP or None where none is free, its seed) and the fallbacks tried below their
        thresholds, by ``judge`` after AVPP plus ``source_bias``; the part and wall grasps last and, with
        ``source_parts_below``, only where the best so far is below it; with ``source_walls_below`` the wall
        grasp after them, only where the best of all the others is below that."""
        judge = bind_scorer(self.judge, depth)
        tried = [n for n in self.config.fallbacks if (b := self.config.below(n)) is not None and score < b]
        enough, walls_enough = self.config.source_parts_below, self.config.source_walls_below
        last = ["walls"] if "walls" in tried and walls_enough is not None else []
        lazy = [n for n in tried if n in _LAZY_SOURCES and enough is not None and n not in last]
        T, free_pose, seed = ranked
        options = [(T, seed, free_pose, 0.0)] + self._source_options(
            [n for n in tried if n not in lazy and n not in last], depth, memo)
        totals = self._judge_options(judge, options)
        for names, limit in ((lazy, enough), (last, walls_enough)):
            if names and limit is not None and max(totals) < limit:
                more = self._source_options(names, depth, memo)
                options, totals = options + more, totals + self._judge_options(judge, more)
        clock.lap("sources")
        if np.isfinite(totals).any():
            return options[int(np.argmax(totals))][:2]
        # nothing free after AVPP: as the fallback order would, the first fallback that has a grasp
        later = sorted(options[1:], key=lambda o: tried.index(_FALLBACK_NAMES[o[1]]))
        return (later or options)[0][:2]

    def _source_options(self, names: list[str], depth: np.ndarray, memo: _Memo) -> list[tuple]:
        """``(pose, seed, pose after AVPP or None, bias)`` of each fallback in ``names`` that has a grasp."""
        from shared.policies.labels import avpp_on_depth

        bias = dict(self.config.source_bias)
        out = []
        for name in names:
            if name in ("parts", "walls"):  # their choice made AVPP of it already: the same shifted pose
                found = self._part_choice(depth, memo) if name == "parts" else self._wall_choice(depth, memo)
                if found is not None:
                    out.append((found[0], FALLBACK_SEEDS[name], found[1], bias.get(name, 0.0)))
                continue
            poses = self._strips(depth, memo) if name == "strips" else self._fallback(name, depth, memo)
            if poses is None or not len(poses):
                continue
            poses = poses.reshape(-1, 4, 4)
            shifted, _, free = avpp_on_depth(self.hand, poses, depth, self.camera)
            out += [(pose, FALLBACK_SEEDS[name], after if ok else None, bias.get(name, 0.0))
                    for pose, after, ok in zip(poses, shifted, free, strict=True)]
        return out

    def _strips(self, depth: np.ndarray, memo: _Memo) -> np.ndarray:
        """The ``strip_options`` first strip grasps (m, 4, 4) of :func:`eligible_strips` on ``depth``."""
        if memo.faces is None:
            memo.faces = object_face_grasps(depth, self.camera, self.config.faces)
        return eligible_strips(memo.faces, self.config.faces)[: max(1, self.config.strip_options)]

    @staticmethod
    def _judge_options(judge: BoundScorer, options: list[tuple]) -> list[float]:
        """The judge's score plus bias of each option's pose after AVPP (``-inf`` where it is not free)."""
        free = [o[2] for o in options if o[2] is not None]
        values = iter(np.asarray(judge(np.stack(free)), dtype=float) if free else [])
        return [float(next(values)) + o[3] if o[2] is not None else -np.inf for o in options]

    def _fallback(self, name: str, depth: np.ndarray, memo: _Memo) -> np.ndarray | None:
        """The fallback grasp ``name`` (4, 4) of ``depth`` (see the module doc), or None; ``memo`` holds
        the image's face grasps (the two face fallbacks differ only in which they accept) and slices (the
        part and wall grasps share them) once made."""
        if name in ("faces", "flat_faces", "strips"):
            if memo.faces is None:
                memo.faces = object_face_grasps(depth, self.camera, self.config.faces)
            if name == "strips":
                return pick_strip_grasp(memo.faces, self.config.faces)
            if name == "faces":
                return pick_face_grasp(memo.faces, self.config.faces)
            flat = replace(self.config.faces, max_spread_deg=self.config.flat_face_spread_deg)
            return pick_face_grasp(memo.faces, flat)
        found = self._wall_choice(depth, memo) if name == "walls" else self._part_choice(depth, memo)
        return None if found is None else found[0]

    def _wall_choice(self, depth: np.ndarray, memo: _Memo) -> tuple[np.ndarray, np.ndarray | None] | None:
        """:func:`best_wall_choice` with this policy's settings."""
        return best_wall_choice(depth, self.hand, self.camera, self.config.parts, self.config.part_top_k,
                                memo.slices_of(depth, self.camera, self.config.parts))

    def _part_choice(self, depth: np.ndarray, memo: _Memo) -> tuple[np.ndarray, np.ndarray | None] | None:
        """:func:`best_part_choice` with this policy's settings."""
        config = self.config
        return best_part_choice(depth, self.hand, self.camera, config.parts, config.part_top_k,
                                config.part_min_score, self._part_copies,
                                memo.slices_of(depth, self.camera, config.parts))

    def _robust_key(self, score_poses: BoundScorer, poses: np.ndarray, after: np.ndarray) -> np.ndarray:
        """What the choice among the shifted poses (k, 4, 4) maximises: their scores ``after`` (k,) (``-inf``
        where AVPP left them in collision), or with ``robust_copies`` the share of the pose and its displaced
        copies that score at least ``face_below`` (0 without it), ties broken by ``after``."""
        if not len(self._copies):
            return after
        copies = np.einsum("kij,cjl->kcil", poses, self._copies).reshape(-1, 4, 4)
        scores = np.asarray(score_poses(copies), dtype=float).reshape(len(poses), -1)
        floor = 0.0 if self.config.face_below is None else self.config.face_below
        share = (scores >= floor).mean(axis=1)
        return np.where(np.isfinite(after), share + 1e-6 * np.tanh(after), -np.inf)

    def predict(self, depth: np.ndarray) -> np.ndarray:
        """(6,) ``(x, y, z, roll, pitch, yaw)`` of the chosen candidate in the network frame."""
        return pose_to_pos_rpy(self.choose(np.asarray(depth, dtype=np.float32)).T)


@dataclass
class _Memo:
    """What one request's fallbacks share: the face grasps and the slices of its image, once made."""

    faces: FaceGrasps | None = None
    slices: Slices | None = None

    def slices_of(self, depth: np.ndarray, camera, config: SliceConfig) -> Slices:
        if self.slices is None:
            self.slices = Slices(depth, camera, config)
        return self.slices


class _Clock:
    """Milliseconds between successive :meth:`lap` calls, by name."""

    def __init__(self) -> None:
        self.laps: dict[str, float] = {}
        self._t = time.perf_counter()

    def lap(self, name: str) -> None:
        now = time.perf_counter()
        self.laps[name] = (now - self._t) * 1e3
        self._t = now


def part_scorer(camera, config: SliceConfig = SliceConfig()):
    """The silhouette scorer in slice mode that judges part grasps (:mod:`shared.policies.slices`)."""
    from shared.policies.antipodal import SilhouetteConfig, SilhouetteScorer

    return SilhouetteScorer(camera, SilhouetteConfig(mu=config.mu, aperture_m=config.aperture_m,
                                                     slice_tip_m=config.tip_m,
                                                     depth_offset_m=config.contact_offset_m))


def ranked_part_grasps(depth: np.ndarray, camera, config: SliceConfig = SliceConfig(), limit: int = 6,
                       slices: Slices | None = None) -> tuple[np.ndarray, np.ndarray, BoundScorer]:
    """The ``limit`` best part grasps (k, 4, 4) of :func:`shared.policies.slices.slice_grasps` on ``depth``
    (h, w) m by :func:`part_scorer`, best first, only those with a finite score; their scores (k,); and that
    scorer bound to ``depth``."""
    score = bind_scorer(part_scorer(camera, config), depth)
    cands = slice_grasps(depth, camera, config, slices)
    if not len(cands):
        return cands, np.zeros(0), score
    before = np.asarray(score(cands), dtype=float)
    top = np.argsort(-before, kind="stable")[:limit]
    top = top[np.isfinite(before[top])]
    return cands[top], before[top], score


def best_part_grasp(depth: np.ndarray, hand, camera, config: SliceConfig = SliceConfig(), top_k: int = 6,
                    min_score: float = 0.0, copies: np.ndarray | None = None) -> np.ndarray | None:
    """The part grasp (4, 4) of :func:`shared.policies.slices.slice_grasps` on ``depth`` (h, w) m with the
    best silhouette score in slice mode after AVPP among the ``top_k`` best before it, if that is free and
    at least ``min_score``; else None. With ``copies`` (c, 4, 4) displacements (GCP frame, e.g.
    :func:`displacements`), the choice among the free ones scoring at least ``min_score`` is the one whose
    displaced copies most often still score at least ``min_score`` (ties: the score)."""
    found = best_part_choice(depth, hand, camera, config, top_k, min_score, copies)
    return None if found is None else found[0]


def best_part_choice(depth: np.ndarray, hand, camera, config: SliceConfig = SliceConfig(), top_k: int = 6,
                     min_score: float = 0.0, copies: np.ndarray | None = None, slices: Slices | None = None
                     ) -> tuple[np.ndarray, np.ndarray | None] | None:
    """:func:`best_part_grasp`'s pose (4, 4) and that pose after AVPP (4, 4; None where AVPP found no free
    pose, possible only with ``min_score = -inf``), or None."""
    from shared.policies.labels import avpp_on_depth

    cands, _, score = ranked_part_grasps(depth, camera, config, top_k, slices)
    if not len(cands):
        return None
    shifted, _, free = avpp_on_depth(hand, cands, depth, camera)
    after = np.where(free, score(shifted), -np.inf)
    key = after
    if copies is not None and len(copies):
        moved = np.einsum("kij,cjl->kcil", shifted, copies).reshape(-1, 4, 4)
        share = (np.asarray(score(moved)).reshape(len(shifted), -1) >= min_score).mean(axis=1)
        key = np.where(after >= min_score, share + 1e-6 * np.tanh(after), -np.inf)
    best = int(np.argmax(key))
    return (cands[best], shifted[best] if free[best] else None) if after[best] >= min_score else None


def best_wall_grasp(depth: np.ndarray, hand, camera, config: SliceConfig = SliceConfig(), top_k: int = 6
                    ) -> np.ndarray | None:
    """The wall grasp (4, 4) of :func:`shared.policies.slices.wall_grasps` on ``depth`` (h, w) m with the
    largest approach tilt among those whose jaws open in free space and that are free after AVPP (of the
    ``top_k`` most tilted); else None. The most tilted approach runs along the wall rather than into it:
    on validation cups, bowls and mugs (2,347 wall grasps of 73 views) 65 % of those tilted 45-60 degrees
    were force closure against 16 % at 15-30, and per view the most tilted free one held in 42 % of views,
    the least tilted in 3 %."""
    found = best_wall_choice(depth, hand, camera, config, top_k)
    return None if found is None else found[0]


def best_wall_choice(depth: np.ndarray, hand, camera, config: SliceConfig = SliceConfig(), top_k: int = 6,
                     slices: Slices | None = None) -> tuple[np.ndarray, np.ndarray | None] | None:
    """:func:`best_wall_grasp`'s pose (4, 4) and that pose after AVPP (4, 4), or None."""
    from shared.policies.labels import avpp_on_depth

    cands, tilts = wall_grasps(depth, camera, config, slices)
    keep = jaws_in_free_space(cands, depth, camera, config.aperture_m / 2)
    cands, tilts = cands[keep], tilts[keep]
    if not len(cands):
        return None
    top = np.argsort(-tilts, kind="stable")[:top_k]
    shifted, _, free = avpp_on_depth(hand, cands[top], depth, camera)
    if not free.any():
        return None
    best = int(np.argmax(free))
    return cands[top[best]], shifted[best]


def displacements(n: int, sigma_m: float, sigma_deg: float, rng: np.random.Generator) -> np.ndarray:
    """The identity and ``n`` displacements (n + 1, 4, 4) drawn from ``rng`` (or (0, 4, 4) for ``n == 0``)."""
    if n <= 0:
        return np.zeros((0, 4, 4))
    from scipy.spatial.transform import Rotation

    R = Rotation.from_rotvec(rng.normal(0.0, np.deg2rad(sigma_deg), (n, 3))).as_matrix()
    D = make_pose(R, rng.normal(0.0, sigma_m, (n, 3)))
    return np.concatenate([np.eye(4)[None], D.reshape(n, 4, 4)])

"""Pick a grasp by ranking candidates with a quality scorer (gqcnn's "policy" between perception and grasps).

:class:`RankedPolicy` is a predictor (see :mod:`shared.policies`): on one network input it takes seed grasps
(the heuristic's and those of the given ``seeders``, e.g. the regression network), varies each over a fixed
grid (:func:`shared.policies.candidates.grid_params`), scores every candidate with ``scorer``, runs AVPP on
the network input for the ``top_k`` best, scores the shifted poses again and returns the candidate (before
AVPP, so that the pipeline's own AVPP reports the shift) whose shifted pose scores best.

With ``RankingConfig.face_below`` set, a view whose best score after AVPP is below it (or where every
candidate was ruled out, typically an object wider than the opening in every image direction) gets the
face grasp of :mod:`shared.policies.faces` instead, when the object has a face thin enough for the jaws.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from shared.geometry.pose import make_pose, pos_rpy_to_pose, pose_to_pos_rpy
from shared.policies.candidates import CandidateGrid, candidates_from_seeds, grid_params
from shared.policies.faces import FaceConfig, best_face_grasp
from shared.policies.heuristic import heuristic_pose


class Scorer(Protocol):
    """Grasp-quality scores (N,) (higher is better) of poses (N, 4, 4) on one network input (h, w) m."""

    def score(self, depth: np.ndarray, poses: np.ndarray) -> np.ndarray: ...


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
        poses = np.asarray(poses)
        total = np.zeros(len(poses))
        live = np.arange(len(poses))
        for scorer, weight in zip(self.scorers, self.weights, strict=True):
            if not live.size:
                break
            total[live] = total[live] + weight * np.asarray(scorer.score(depth, poses[live]), dtype=float)
            live = live[np.isfinite(total[live])]
        return total


class Seeder(Protocol):
    """A predictor: network input (h, w) float32 m -> (6,) ``(x, y, z, roll, pitch, yaw)``."""

    def predict(self, depth: np.ndarray) -> np.ndarray: ...


@dataclass(frozen=True)
class RankingConfig:
    """``grid`` of candidates per seed; ``top_k`` candidates re-scored after AVPP. With ``robust_copies`` >
    0, each of those is scored by the mean probability over itself and that many displaced copies (fixed
    offsets: ``robust_sigma_m`` per axis, ``robust_sigma_deg`` per rotation axis, in the GCP frame), a
    proxy of the force-closure rate under pose uncertainty. ``face_below``: the score under which the
    face grasp (``faces``) replaces the ranked choice (None: never)."""

    grid: CandidateGrid = CandidateGrid()
    top_k: int = 6
    use_heuristic_seed: bool = True
    robust_copies: int = 0
    robust_sigma_m: float = 0.005
    robust_sigma_deg: float = 4.0
    face_below: float | None = None
    faces: FaceConfig = FaceConfig()


@dataclass(frozen=True)
class RankedChoice:
    """The chosen candidate ``T`` (4, 4) (before AVPP), its score after AVPP, the seed it came from
    (``-1``: the face grasp, whose ``score`` is then the ranked choice's that it replaced)."""

    T: np.ndarray
    score: float
    seed: int
    num_candidates: int


class RankedPolicy:
    """A predictor that ranks grid candidates around seeds with ``scorer`` (see the module doc)."""

    def __init__(self, scorer: Scorer, hand, camera, seeders: tuple[Seeder, ...] = (),
                 config: RankingConfig = RankingConfig(), model_id: str = "ranked", record=None):
        self.scorer, self.hand, self.camera, self.seeders = scorer, hand, camera, tuple(seeders)
        self.config, self.model_id, self.record = config, model_id, record
        self.image_size = int(camera.width)
        self._params = grid_params(config.grid)
        self._copies = displacements(config.robust_copies, config.robust_sigma_m, config.robust_sigma_deg,
                                     np.random.default_rng(0))  # fixed offsets: the same for every request

    def seeds(self, depth: np.ndarray) -> np.ndarray:
        """Seed poses (s, 4, 4) in the network frame."""
        out = [pos_rpy_to_pose(np.asarray(s.predict(depth), dtype=float)) for s in self.seeders]
        if self.config.use_heuristic_seed:
            out.insert(0, heuristic_pose(self.camera.backproject(depth)))
        return np.stack(out)

    def choose(self, depth: np.ndarray) -> RankedChoice:
        """Rank the candidates of ``depth`` (h, w) float32 m (Z-compensated network input)."""
        from shared.policies.labels import avpp_on_depth

        cands = candidates_from_seeds(self.seeds(depth), self._params)
        scores = np.asarray(self.scorer.score(depth, cands), dtype=float)
        top = np.argsort(-scores)[: self.config.top_k]
        shifted, _, free = avpp_on_depth(self.hand, cands[top], depth, self.camera)
        after = self._final_scores(depth, shifted)
        after = np.where(free, after, -np.inf)
        best = int(top[int(np.argmax(after))]) if np.isfinite(after).any() else int(top[0])
        score = float(np.max(after))
        if self.config.face_below is not None and not score >= self.config.face_below:
            face = best_face_grasp(depth, self.camera, self.config.faces)
            if face is not None:
                return RankedChoice(face, score, -1, len(cands))
        return RankedChoice(cands[best], score, best // len(self._params), len(cands))

    def _final_scores(self, depth: np.ndarray, poses: np.ndarray) -> np.ndarray:
        """Scores (k,) of poses (k, 4, 4): the scorer's, or the mean probability over displaced copies."""
        if not len(self._copies):
            return np.asarray(self.scorer.score(depth, poses), dtype=float)
        copies = np.einsum("kij,cjl->kcil", poses, self._copies).reshape(-1, 4, 4)
        logits = np.asarray(self.scorer.score(depth, copies), dtype=float).reshape(len(poses), -1)
        return (1.0 / (1.0 + np.exp(-logits))).mean(axis=1)

    def predict(self, depth: np.ndarray) -> np.ndarray:
        """(6,) ``(x, y, z, roll, pitch, yaw)`` of the chosen candidate in the network frame."""
        return pose_to_pos_rpy(self.choose(np.asarray(depth, dtype=np.float32)).T)


def displacements(n: int, sigma_m: float, sigma_deg: float, rng: np.random.Generator) -> np.ndarray:
    """The identity and ``n`` displacements (n + 1, 4, 4) drawn from ``rng`` (or (0, 4, 4) for ``n == 0``)."""
    if n <= 0:
        return np.zeros((0, 4, 4))
    from scipy.spatial.transform import Rotation

    R = Rotation.from_rotvec(rng.normal(0.0, np.deg2rad(sigma_deg), (n, 3))).as_matrix()
    D = make_pose(R, rng.normal(0.0, sigma_m, (n, 3)))
    return np.concatenate([np.eye(4)[None], D.reshape(n, 4, 4)])

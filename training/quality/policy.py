"""The default grasp policy: the regression network and the heuristic propose, the quality network ranks.

:func:`load_ranked_predictor` builds a :class:`shared.policies.ranking.RankedPolicy` from a folder holding a
quality network (``quality.pt`` + ``quality.json``) and a regression predictor (its seeder). The result is a
predictor like any model: a :class:`shared.inference.predictor.Predictor` (``model_id``, ``camera`` (the
quality record's), ``hand`` (a Hand), ``predict``).
"""

from __future__ import annotations

import threading
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch

from shared.geometry.camera import CameraIntrinsics
from shared.inference.pipeline import network_camera
from shared.policies.antipodal import SilhouetteScorer
from shared.policies.candidates import CandidateGrid
from shared.policies.ranking import RankedPolicy, RankingConfig, Scorer, WeightedScorer
from training.heap import retain_freed_memory
from training.quality.net import QualityNet, flip_jaws
from training.quality.train import load_quality


class TorchScorer:
    """:class:`shared.policies.ranking.Scorer` with a :class:`QualityNet` (CPU, thread-safe); with
    ``symmetric`` the logit is averaged over the grasp and its jaw-swapped twin (the same parallel grasp)."""

    def __init__(self, net: QualityNet, camera, symmetric: bool = False):
        self.net = net.eval()
        self.symmetric = symmetric
        self.intrinsics = (camera.fx, camera.fy, camera.cx, camera.cy)
        self._lock = threading.Lock()

    def score(self, depth: np.ndarray, poses: np.ndarray) -> np.ndarray:
        return self.bind(depth)(poses)

    def bind(self, depth: np.ndarray):
        """``poses (N, 4, 4) -> logits (N,)`` on ``depth`` (H, W) m, the image converted once."""
        d = torch.from_numpy(np.ascontiguousarray(depth, dtype=np.float32))
        return lambda poses: self._score(d, poses)

    def _score(self, d: torch.Tensor, poses: np.ndarray) -> np.ndarray:
        P = torch.from_numpy(np.asarray(poses, dtype=np.float32))
        if not len(P):
            return np.zeros(0, dtype=np.float32)
        with self._lock, torch.inference_mode():
            if not self.symmetric:
                return self.net.score(d, P, self.intrinsics).numpy()
            both = self.net.score(d, torch.cat([P, flip_jaws(P)]), self.intrinsics)
            return (0.5 * (both[: len(P)] + both[len(P):])).numpy()


@dataclass(frozen=True)
class PolicyRecord:
    """What the pipeline reads of a model record (``id``, ``config["hand"]``, ``datasets``)."""

    id: str
    config: dict
    datasets: list


@dataclass(frozen=True)
class PolicySpec:
    """How the bundled policy ranks (recorded as ``policy`` in ``quality.json``): the score is
    ``network_weight`` x the quality network's logit + ``silhouette_weight`` x the silhouette antipodal
    margin (degrees, :mod:`shared.policies.antipodal`); ``network_seed``: the regression network's grasp
    seeds candidates too; ``depths_m``, ``tilts_deg``, ``top_k`` and ``face_below`` (the score under which
    the face grasp of :mod:`shared.policies.faces` is returned instead) as in :class:`RankingConfig`."""

    network_weight: float = 1.0
    silhouette_weight: float = 0.0
    network_seed: bool = False
    depths_m: tuple[float, ...] = (-0.005, 0.005, 0.015, 0.025)
    tilts_deg: tuple[float, ...] = (20.0,)
    top_k: int = 6
    face_below: float | None = None

    @classmethod
    def from_record(cls, record: dict) -> PolicySpec:
        raw = dict(record.get("policy") or {})
        for key in ("depths_m", "tilts_deg"):
            if key in raw:
                raw[key] = tuple(raw[key])
        return cls(**raw)

    def ranking(self) -> RankingConfig:
        return RankingConfig(grid=CandidateGrid(depths_m=self.depths_m, tilts_deg=self.tilts_deg),
                             top_k=self.top_k, face_below=self.face_below)


def build_scorer(net: QualityNet, camera, spec: PolicySpec, symmetric: bool = False):
    """The scorer ``spec`` describes (the network, the silhouette score, or their weighted sum)."""
    # the cheap silhouette score first: the network then scores only what it left finite
    parts: list[tuple[Scorer, float]] = []
    if spec.silhouette_weight:
        parts.append((SilhouetteScorer(camera), spec.silhouette_weight))
    if spec.network_weight:
        parts.append((TorchScorer(net, camera, symmetric), spec.network_weight))
    if not parts:
        raise ValueError("a policy needs a non-zero network or silhouette weight")
    if len(parts) == 1 and parts[0][1] == 1.0:
        return parts[0][0]
    return WeightedScorer(tuple(p[0] for p in parts), tuple(p[1] for p in parts))


def load_ranked_predictor(folder: Path, seeder, hand_name: str | None = None,
                          spec: PolicySpec | None = None, symmetric: bool = False) -> RankedPolicy | None:
    """The ranked policy of the quality network in ``folder`` (None if absent), ranked as ``spec`` (default:
    the record's ``policy``), seeded by the heuristic and ``seeder`` (when given)."""
    from shared.hands import load_hand

    loaded = load_quality(folder)
    if loaded is None:
        return None
    retain_freed_memory()  # a request's crops and activations stay in the heap (training/heap.py)
    net, record = loaded
    spec = spec or PolicySpec.from_record(record)
    recorded = record.get("camera")
    camera = CameraIntrinsics(**recorded) if isinstance(recorded, dict) else network_camera(200)
    hand = load_hand(hand_name or record["hand"])
    seeders = () if seeder is None else (seeder,)
    model_id = "ranked" if seeder is None else f"ranked:{seeder.model_id}"
    policy_record = PolicyRecord(model_id, {"hand": hand.name, "policy": asdict(spec)},
                                 [{"quality": record.get("config", {}).get("data", [])}])
    policy = RankedPolicy(build_scorer(net, camera, spec, symmetric), hand, camera, seeders, spec.ranking(),
                          model_id=model_id, record=policy_record)
    policy.quality_record = record
    return policy

"""The default grasp policy: the regression network and the heuristic propose, the quality network ranks.

:func:`load_ranked_predictor` builds a :class:`shared.policies.ranking.RankedPolicy` from a folder holding a
quality network (``quality.pt`` + ``quality.json``) and a regression predictor (its seeder). The result is a
predictor like any model (``model_id``, ``image_size``, ``record``, ``hand``, ``predict``).
"""

from __future__ import annotations

import threading
from pathlib import Path

import numpy as np
import torch

from shared.inference.pipeline import network_camera
from shared.policies.ranking import RankedPolicy, RankingConfig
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
        d = torch.from_numpy(np.ascontiguousarray(depth, dtype=np.float32))
        P = torch.from_numpy(np.asarray(poses, dtype=np.float32))
        with self._lock, torch.inference_mode():
            if not self.symmetric:
                return self.net.score(d, P, self.intrinsics).numpy()
            both = self.net.score(d, torch.cat([P, flip_jaws(P)]), self.intrinsics)
            return (0.5 * (both[: len(P)] + both[len(P):])).numpy()


def load_ranked_predictor(folder: Path, seeder, hand_name: str | None = None,
                          config: RankingConfig = RankingConfig(), symmetric: bool = False
                          ) -> RankedPolicy | None:
    """The ranked policy of the quality network in ``folder`` seeded by ``seeder`` (None if absent)."""
    from shared.hands import load_hand

    loaded = load_quality(folder)
    if loaded is None:
        return None
    net, record = loaded
    camera = network_camera(200)
    hand = load_hand(hand_name or record["hand"])
    seeders = () if seeder is None else (seeder,)
    base = getattr(seeder, "model_id", "heuristic")
    policy = RankedPolicy(TorchScorer(net, camera, symmetric), hand, camera, seeders, config,
                          model_id=f"ranked:{base}", record=getattr(seeder, "record", None))
    policy.quality_record = record
    return policy

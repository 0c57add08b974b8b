"""Baselines that are predictors like any trained network (see :class:`training.predictor.Predictor`).

Each has ``model_id``, ``image_size`` (200), ``record`` (None) and ``predict(depth (200, 200) float32 m,
Z-compensated) -> (6,)`` ``(x, y, z, roll, pitch, yaw)`` in the network camera frame, so the grasp pipeline
(:func:`shared.inference.pipeline.grasp_from_depth`, AVPP included) runs them unchanged:

* ``heuristic``: :class:`shared.policies.heuristic.HeuristicPredictor` (points' centroid, optical-axis
  approach, jaws across the minor axis);
* ``oracle`` (:class:`OraclePredictor`, evaluation only): the training label for the true pose, i.e. the
  penalty-selected planner grasp (:mod:`shared.samples.selection`) among the object's planned grasps
  (:func:`shared.grasping.cache.planned_grasps`, the generation defaults), returned in the network frame;
* ``mean`` (:class:`MeanPredictor`): the mean Z-compensated training label of a sample store, else the one
  the default model recorded when it was trained (``label_mean`` of its record).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from shared.errors import InvalidInput
from shared.geometry.camera import CameraIntrinsics
from shared.geometry.pose import invert, pose_to_pos_rpy
from shared.inference.zcomp import Z_TARGET_M, z_compensate
from shared.samples.selection import OMEGA, THETA, default_phi, grasps_in_camera, select_grasp

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from shared.hands.hand import Hand
    from shared.typed import ObjectLike, PredictorLike

BASELINES = ("heuristic", "oracle", "mean")


@dataclass(frozen=True)
class OracleConfig:
    """How the oracle's labels are made: the generation defaults
    (:class:`shared.generation.spec.DatasetSpec`).

    ``planner``/``count``/``seed``: the planned grasp set; ``theta`` (m) and ``omega`` (rad): the penalty;
    ``phi_distance`` (m): the comfortable pose's depth on the optical axis.
    """

    planner: str = "approach"
    count: int = 250
    seed: int = 0
    theta: float = THETA
    omega: float = OMEGA
    phi_distance: float = 0.42


class OraclePredictor:
    """Knows the object and its pose (``observe`` before each view): predicts the view's training label.

    ``predict`` returns the label moved into the network's (virtual, Z-compensated) frame exactly as the
    pipeline will undo it (same segmentation, resampling and Z-compensation), so the pipeline's grasp before
    AVPP is the label ``T_cam_obj @ T_obj_gcp``.
    """

    model_id = "oracle"
    record = None
    image_size = 200
    camera = CameraIntrinsics()  # the 200 px training camera (shared.inference.predictor.Predictor)

    def __init__(self, hand: Hand, config: OracleConfig | None = None):
        self.hand = hand
        self.config = config or OracleConfig()
        self._grasps: dict[str, np.ndarray] = {}
        self._g: np.ndarray | None = None

    def planned(self, obj: ObjectLike) -> np.ndarray:
        """``T_obj_gcp`` (n, 4, 4) of ``obj``'s planned grasps (planned once, cached on disk)."""
        g = self._grasps.get(obj.id)
        if g is None:
            from shared.grasping.cache import planned_grasps

            c = self.config
            grasps = planned_grasps(obj, self.hand, c.planner, c.count, c.seed)
            g = self._grasps[obj.id] = np.asarray([x.pose for x in grasps], dtype=float).reshape(-1, 4, 4)
        return g

    def label(self, obj: ObjectLike, T_cam_obj: np.ndarray) -> np.ndarray:
        """``T_cam_gcp`` (4, 4) of the least-penalty planned grasp for ``obj`` at ``T_cam_obj``."""
        c = self.config
        G = grasps_in_camera(T_cam_obj, self.planned(obj))
        idx, _ = select_grasp(G, default_phi(c.phi_distance), c.theta, c.omega)
        return G[idx]

    def observe(self, obj: ObjectLike, T_cam_obj: np.ndarray, depth: np.ndarray,
                camera: CameraIntrinsics) -> None:
        """Prepare the answer for the view ``depth`` (H, W) m of ``obj`` at ``T_cam_obj`` (4, 4)."""
        from shared.inference.pipeline import prepare_network_input

        prepared = prepare_network_input(depth, camera, None, True, self.image_size)
        g = pose_to_pos_rpy(invert(prepared.resampled.T_cam_V) @ self.label(obj, T_cam_obj))
        g[2] -= prepared.shift
        self._g = g

    def predict(self, depth: np.ndarray) -> np.ndarray:
        if self._g is None:
            raise InvalidInput("the oracle needs observe(obj, T_cam_obj, depth, camera) before predict")
        return self._g.copy()


class MeanPredictor:
    """Always the same grasp: ``mean`` (6,) ``(x, y, z, roll, pitch, yaw)``, network frame, Z-compensated."""

    model_id = "mean"
    record = None
    image_size = 200
    camera = CameraIntrinsics()  # the 200 px training camera (shared.inference.predictor.Predictor)
    hand = None  # any hand

    def __init__(self, mean: ArrayLike):
        self.mean = np.asarray(mean, dtype=float).reshape(6)

    @classmethod
    def from_store(cls, url: str, max_samples: int = 2048, seed: int = 0) -> MeanPredictor:
        """The mean label of at most ``max_samples`` samples (seeded subsample) of the store at ``url``."""
        return cls(mean_label(url, max_samples, seed))

    @classmethod
    def from_model(cls, model_id: str | None = None) -> MeanPredictor:
        """The ``label_mean`` recorded when model ``model_id`` (None: the default model) was trained: the mean
        label of its training split, when its stores are not at hand."""
        from training.predictor import resolve_model

        _, record = resolve_model(model_id)
        if len(record.label_mean) != 6:
            raise InvalidInput(f"model {record.id!r} has no recorded label mean; use --mean-store URL")
        return cls(record.label_mean)

    def predict(self, depth: np.ndarray) -> np.ndarray:
        return self.mean.copy()


def mean_label(url: str, max_samples: int = 2048, seed: int = 0) -> np.ndarray:
    """Mean Z-compensated label (6,) of the complete shards of the store at ``url`` (rpy averaged as is,
    the way the training loss and :func:`training.data.label_statistics` see them)."""
    from shared.errors import StoreError
    from shared.store import schema
    from shared.store.reader import SampleStore

    store = SampleStore(url)
    shards = store.completed_shards()
    rng = np.random.default_rng(seed)
    total, count = np.zeros(6), 0
    for s in rng.permutation(len(shards)):
        data = store.read_shard(shards[s], names=(schema.DEPTH, schema.GRASP))
        for depth, g in zip(data[schema.DEPTH], data[schema.GRASP], strict=True):
            if count >= max_samples or not (depth > 0).any():
                continue
            _, shift = z_compensate(depth, Z_TARGET_M)
            g = np.asarray(g, dtype=float).copy()
            g[2] -= shift
            total += g
            count += 1
        if count >= max_samples:
            break
    if count == 0:
        raise StoreError(f"{store.url} has no complete sample with a valid depth pixel")
    return total / count


def make_baseline(name: str, hand: Hand, mean_store: str | None = None) -> PredictorLike:
    """The baseline predictor ``name`` (one of :data:`BASELINES`) for ``hand``; ``mean_store``: the store of
    the ``mean`` baseline (None: the default model's recorded label mean)."""
    if name == "heuristic":
        from shared.policies.heuristic import HeuristicPredictor

        return HeuristicPredictor(hand=hand.name)
    if name == "oracle":
        return OraclePredictor(hand)
    if name == "mean":
        return MeanPredictor.from_store(mean_store) if mean_store else MeanPredictor.from_model(None)
    raise InvalidInput(f"unknown baseline {name!r}; choose from {', '.join(BASELINES)}")

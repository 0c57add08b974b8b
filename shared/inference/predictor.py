"""What the grasp pipeline needs of a model: the :class:`Predictor` protocol.

A predictor is a trained regression network (``training.predictor.NetworkPredictor``), the ranked
policy (``shared.policies.ranking.RankedPolicy`` as built by ``training.quality.policy``), the heuristic
(``shared.policies.heuristic.HeuristicPredictor``) or an evaluation baseline. The pipeline reads
exactly these four members and nothing else:

* ``model_id``: the id reported with every grasp;
* ``camera``: the virtual camera (:class:`CameraIntrinsics`) of its input images; for a network the
  camera of the training store, recorded in the model record;
* ``hand``: the hand its grasps are for: a hand name, a ``shared.hands.Hand`` or None (any hand);
  a request naming another hand is refused (422);
* ``predict(depth)``: ``depth`` (camera.height, camera.width) float32 metres, Z-compensated, object
  only (0 elsewhere) -> (6,) ``(x, y, z, roll, pitch, yaw)``, metres and radians (extrinsic xyz), in
  the virtual camera's optical frame.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np

from shared.geometry.camera import CameraIntrinsics


@runtime_checkable
class Predictor(Protocol):
    """A grasp model as the pipeline sees it (module doc)."""

    model_id: str
    camera: CameraIntrinsics
    hand: Any

    def predict(self, depth: np.ndarray) -> np.ndarray: ...


def hand_name(hand) -> str | None:
    """The name of a predictor's ``hand`` (a name, a Hand with ``.name``, or None)."""
    if hand is None or isinstance(hand, str):
        return hand
    return str(hand.name)

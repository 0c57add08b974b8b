"""A geometric grasp baseline that needs no training.

The grasp centre is the centroid of the back-projected object points, the approach is the optical axis
(GCP z = camera +z), and the jaws close across the minor principal axis of the points projected onto the
image plane (GCP y, the closing axis of a parallel gripper, see ``shared/hands/data/panda.yaml``).
"""

from __future__ import annotations

import numpy as np

from shared.errors import InvalidInput
from shared.geometry.pose import make_pose, pose_to_pos_rpy

HEURISTIC_ID = "heuristic"


def principal_axes_2d(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centroid (3,), minor (2,) and major (2,) unit axes of ``points`` (n, 3) in the x-y plane."""
    points = np.asarray(points, dtype=float)
    if points.ndim != 2 or points.shape[1] != 3 or len(points) < 3:
        raise InvalidInput(f"the heuristic needs at least 3 object points, got {len(points)}")
    centroid = points.mean(axis=0)
    xy = points[:, :2] - centroid[:2]
    evals, evecs = np.linalg.eigh(xy.T @ xy / len(xy))
    return centroid, evecs[:, 0], evecs[:, 1]


def heuristic_pose(points: np.ndarray) -> np.ndarray:
    """``T_cam_gcp`` (4, 4) from object points (n, 3), camera optical frame, metres.

    GCP z = (0, 0, 1) (approach along the optical axis), GCP y = the minor principal axis in the image
    plane (closing direction), GCP x = y cross z; position = the points' centroid.
    """
    centroid, minor, _ = principal_axes_2d(points)
    y = np.array([minor[0], minor[1], 0.0])
    z = np.array([0.0, 0.0, 1.0])
    x = np.cross(y, z)
    return make_pose(np.stack([x, y, z], axis=1), centroid)


class HeuristicPredictor:
    """The heuristic as a predictor (``model=heuristic``): same interface as a trained network.

    ``predict(depth (image_size, image_size) float32 m, Z-compensated) -> (6,)`` in the network camera.
    """

    model_id = HEURISTIC_ID
    record = None

    def __init__(self, image_size: int = 200, hand: str | None = None):
        self.image_size = int(image_size)
        self.hand = hand
        from shared.inference.pipeline import network_camera

        self.camera = network_camera(self.image_size)

    def predict(self, depth: np.ndarray) -> np.ndarray:
        depth = np.asarray(depth, dtype=np.float32)
        if depth.shape != (self.image_size, self.image_size):
            raise InvalidInput(f"the heuristic takes {self.image_size} x {self.image_size} depth, "
                               f"got shape {depth.shape}")
        return pose_to_pos_rpy(heuristic_pose(self.camera.backproject(depth)))

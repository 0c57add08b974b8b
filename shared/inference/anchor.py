"""Position targets relative to the observed object points (issue 10's "targets" point).

A regression network that predicts the grasp centre in the camera frame must find the object in the
image before it can say anything about the grasp; a network that predicts the offset from the centroid
of the object's back-projected points only has to learn the grasp. With ``position="centroid"`` (a
training option recorded in the model) the label's x and y are taken relative to that centroid, and
the predictor adds the centroid of its input back. z is left as it is: after Z-Compensation the valid
pixels already have mean depth 0.42 m, so z is relative to the object's depth.
"""

from __future__ import annotations

import numpy as np

from shared.errors import InvalidInput
from shared.geometry.camera import CameraIntrinsics

POSITIONS = ("camera", "centroid")


def depth_centroid(depth: np.ndarray, camera: CameraIntrinsics) -> np.ndarray:
    """Centroid (3,) float64 metres, optical frame, of the valid pixels of ``depth`` (H, W) metres.

    Every valid pixel (finite, > 0) counts once, as in :func:`shared.inference.zcomp.z_compensate`.
    An image with no valid pixel is :class:`shared.errors.InvalidInput`.
    """
    pts = camera.backproject(np.asarray(depth))
    if len(pts) == 0:
        raise InvalidInput("depth image has no valid (non-zero) pixels")
    return pts.mean(axis=0)


def position_offset(depth: np.ndarray, camera: CameraIntrinsics, position: str) -> np.ndarray:
    """What a ``position`` network's x, y, z are relative to: (3,) metres, optical frame.

    ``"camera"`` (the paper's target): zeros. ``"centroid"``: the x and y of :func:`depth_centroid`
    of ``depth`` (H, W), z 0. Add the result to the network's position to get the camera-frame one.
    """
    if position == "camera":
        return np.zeros(3)
    if position != "centroid":
        raise InvalidInput(f"unknown position target {position!r}; choose one of {', '.join(POSITIONS)}")
    c = depth_centroid(depth, camera)
    return np.array([c[0], c[1], 0.0])

"""Z-Compensation (paper section III-F).

The network is trained on objects about 0.42 m from the camera. Before
inference (and, identically, on every training sample) the valid pixels are
shifted so their mean depth is ``target`` metres; the grasp's z is then shifted
back by the same amount.
"""

from __future__ import annotations

import numpy as np

from shared.errors import InvalidInput

Z_TARGET_M = 0.42


def z_compensate(depth: np.ndarray, target: float = Z_TARGET_M) -> tuple[np.ndarray, float]:
    """Shift valid pixels of ``depth`` (..., H, W) float metres (0 = invalid) to mean ``target``.

    Returns ``(shifted, shift)`` where ``shifted = depth - shift`` on valid pixels
    (invalid pixels stay 0) and ``shift = mean(valid) - target`` in metres. Add
    ``shift`` back to the z of a grasp inferred on ``shifted``.
    """
    depth = np.asarray(depth, dtype=np.float32)
    valid = depth > 0
    if not valid.any():
        raise InvalidInput("depth image has no valid (non-zero) pixels")
    shift = float(depth[valid].mean(dtype=np.float64)) - target
    out = np.where(valid, depth - np.float32(shift), np.float32(0.0))
    return out.astype(np.float32), shift

"""A PNG of the depth image with the grasp drawn on it (hand outline and GCP axes)."""

from __future__ import annotations

import io

import numpy as np

from shared.geometry.camera import CameraIntrinsics


def depth_to_grey(depth: np.ndarray) -> np.ndarray:
    """Depth (H, W) metres -> (H, W) uint8, near = bright, invalid = black."""
    depth = np.asarray(depth, dtype=np.float32)
    valid = depth > 0
    out = np.zeros(depth.shape, np.uint8)
    if valid.any():
        lo, hi = np.percentile(depth[valid], [1, 99])
        span = max(float(hi - lo), 1e-6)
        out[valid] = (255 - 200 * np.clip((depth[valid] - lo) / span, 0, 1)).astype(np.uint8)
    return out


def grasp_overlay_png(
    depth: np.ndarray, camera: CameraIntrinsics, T_cam_gcp: np.ndarray, hand=None, axis_length: float = 0.05
) -> bytes:
    """PNG bytes: ``depth`` (H, W) metres in grey, the open ``hand``'s shape outlines (convex hulls of
    the projected link hulls, yellow) and the GCP axes X red, Y green, Z blue (``axis_length`` metres)."""
    from PIL import Image, ImageDraw
    from scipy.spatial import ConvexHull, QhullError

    grey = depth_to_grey(depth)
    img = Image.fromarray(np.stack([grey] * 3, axis=-1), "RGB")
    draw = ImageDraw.Draw(img)
    T = np.asarray(T_cam_gcp, dtype=float)

    def project(points: np.ndarray) -> np.ndarray | None:
        if np.any(points[:, 2] <= 1e-3):
            return None
        return camera.project(points)

    if hand is not None:
        from shared.avpp.core import placed_hulls

        for hull in placed_hulls(hand, T):
            uv = project(hull.vertices)
            if uv is None or len(uv) < 3:
                continue
            try:
                ring = uv[ConvexHull(uv).vertices]
            except (QhullError, ValueError):
                continue
            draw.polygon([tuple(p) for p in ring.tolist()], outline=(255, 210, 0))
    origin = T[:3, 3]
    axes = origin + axis_length * T[:3, :3].T
    uv = project(np.vstack([origin, axes]))
    if uv is not None:
        for k, colour in enumerate(((255, 40, 40), (40, 220, 40), (60, 120, 255))):
            draw.line([tuple(uv[0]), tuple(uv[k + 1])], fill=colour, width=2)
        r = 3
        draw.ellipse([uv[0][0] - r, uv[0][1] - r, uv[0][0] + r, uv[0][1] + r], outline=(255, 255, 255))
    buf = io.BytesIO()
    img.save(buf, format="PNG")
    return buf.getvalue()

"""A PNG of the depth image with the grasp drawn on it (hand outline and GCP axes).

The depth is colour-mapped (near = yellow, far = dark blue, invalid = black) into an 8-bit RGB image
that any viewer shows (a 16-bit depth PNG looks black in most); pixels outside the segmented object are
drawn in grey.
"""

from __future__ import annotations

import io
from typing import cast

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


#: colour-map anchors from near (0) to far (1): yellow, orange, magenta, violet, dark blue
_ANCHORS = np.array([[253, 231, 37], [245, 135, 48], [204, 71, 120], [126, 3, 168], [13, 8, 135]], float)


def depth_to_colour(depth: np.ndarray, object_depth: np.ndarray | None = None) -> np.ndarray:
    """Depth (H, W) metres -> (H, W, 3) uint8 colour map (near yellow, far dark blue, invalid black).

    With ``object_depth`` (H, W) metres (the segmented object, 0 elsewhere) the colour range is the
    object's and every other valid pixel is drawn in grey (near lighter).
    """
    depth = np.asarray(depth, dtype=np.float32)
    valid = depth > 0
    out = np.zeros(depth.shape + (3,), np.uint8)
    if not valid.any():
        return out
    has_object = object_depth is not None and bool((object_depth > 0).any())
    ref = cast(np.ndarray, object_depth)[cast(np.ndarray, object_depth) > 0] if has_object else depth[valid]
    lo, hi = np.percentile(ref, [1, 99])
    t = np.clip((depth[valid] - lo) / max(float(hi - lo), 1e-6), 0, 1) * (len(_ANCHORS) - 1)
    i = np.minimum(t.astype(int), len(_ANCHORS) - 2)
    f = (t - i)[:, None]
    rgb = _ANCHORS[i] * (1 - f) + _ANCHORS[i + 1] * f
    if has_object:  # everything but the object in grey (near lighter), so the object stands out
        dim = ~(np.asarray(object_depth)[valid] > 0)
        zd = depth[valid][dim]
        g_lo, g_hi = np.percentile(zd, [1, 99]) if zd.size else (0.0, 1.0)
        grey = 130 - 90 * np.clip((zd - g_lo) / max(float(g_hi - g_lo), 1e-6), 0, 1)
        rgb[dim] = grey[:, None]
    out[valid] = rgb.astype(np.uint8)
    return out


def grasp_overlay_png(
    depth: np.ndarray, camera: CameraIntrinsics, T_cam_gcp: np.ndarray, hand=None, axis_length: float = 0.05,
    plane=None, object_depth: np.ndarray | None = None,
) -> bytes:
    """PNG bytes (8-bit RGB): ``depth`` (H, W) metres colour-mapped (:func:`depth_to_colour`, the
    ``object_depth`` highlighted), the open ``hand``'s shape outlines (convex hulls of the projected link
    hulls, white) and the GCP axes X red, Y green, Z blue (``axis_length`` metres). ``plane``
    (:class:`shared.inference.plane.Plane`) is accepted for the caption: its tilt is written in a corner."""
    from PIL import Image, ImageDraw
    from scipy.spatial import ConvexHull, QhullError

    img = Image.fromarray(depth_to_colour(depth, object_depth), "RGB")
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
            draw.polygon([tuple(p) for p in ring.tolist()], outline=(255, 255, 255))
    origin = T[:3, 3]
    axes = origin + axis_length * T[:3, :3].T
    uv = project(np.vstack([origin, axes]))
    if uv is not None:
        for k, colour in enumerate(((255, 40, 40), (40, 220, 40), (60, 120, 255))):
            draw.line([tuple(uv[0]), tuple(uv[k + 1])], fill=colour, width=2)
        r = 3
        draw.ellipse([uv[0][0] - r, uv[0][1] - r, uv[0][0] + r, uv[0][1] + r], outline=(255, 255, 255))
    if plane is not None:
        caption = f"support plane ({plane.source}), tilt {plane.tilt_deg():.0f} deg"
        draw.text((4, 4), caption, fill=(255, 255, 255))
    buf = io.BytesIO()
    img.save(buf, format="PNG")
    return buf.getvalue()

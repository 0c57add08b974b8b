"""Pictures for the report, with no network and no plotting library: inline SVG bar charts, and depth images
with grasps drawn as base64 PNG (the paper's Fig. 6)."""

from __future__ import annotations

import base64
import io
from html import escape
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from shared.geometry.camera import CameraIntrinsics
    from shared.typed import HandLike

PALETTE = ("#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf")


def color(i: int) -> str:
    return PALETTE[i % len(PALETTE)]


def bar_chart(title: str, groups: list[str], series: dict[str, list[float]], vmax: float | None = None,
              unit: str = "%") -> str:
    """Grouped vertical bars as an ``<svg>`` string: one group per ``groups`` entry (objects), one bar per
    series (methods) with ``series[method][group_index]``; ``vmax`` the axis top (default: the data max)."""
    names = list(series)
    values = np.asarray([series[m] for m in names], dtype=float).reshape(len(names), len(groups))
    top = float(vmax if vmax is not None else max(1e-9, np.nanmax(values) if values.size else 1.0))
    bw, gap, h, left, bottom, head = 8, 10, 140, 36, 90, 24
    gw = bw * len(names) + gap
    width = left + gw * len(groups) + 10 + 120
    height = head + h + bottom
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" '
           f'font-family="sans-serif" font-size="10">',
           f'<text x="{left}" y="14" font-size="12" font-weight="bold">{escape(title)}</text>']
    for k in range(5):
        v = top * k / 4
        y = head + h - h * k / 4
        out.append(f'<line x1="{left}" y1="{y:.1f}" x2="{left + gw * len(groups)}" y2="{y:.1f}" '
                   'stroke="#ddd"/>'
                   f'<text x="{left - 4}" y="{y + 3:.1f}" text-anchor="end">{v:.3g}{unit}</text>')
    for g, name in enumerate(groups):
        x0 = left + g * gw + gap / 2
        for s in range(len(names)):
            v = values[s, g]
            bh = 0.0 if not np.isfinite(v) else h * min(max(v, 0.0), top) / top
            out.append(f'<rect x="{x0 + s * bw:.1f}" y="{head + h - bh:.1f}" width="{bw - 1}" '
                       f'height="{bh:.1f}" fill="{color(s)}"><title>{escape(names[s])} / {escape(name)}: '
                       f'{v:.3g}</title></rect>')
        tx, ty = x0 + gw / 2 - gap / 2, head + h + 6
        out.append(f'<text x="{tx:.1f}" y="{ty}" transform="rotate(60 {tx:.1f} {ty})">'
                   f'{escape(name[:22])}</text>')
    lx = left + gw * len(groups) + 16
    for s, m in enumerate(names):
        out.append(f'<rect x="{lx}" y="{head + 12 * s}" width="9" height="9" fill="{color(s)}"/>'
                   f'<text x="{lx + 13}" y="{head + 12 * s + 8}">{escape(m)}</text>')
    out.append("</svg>")
    return "".join(out)


def depth_rgb(depth: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 of ``depth`` (H, W) metres: near bright, far dark, invalid (0) dark blue."""
    depth = np.asarray(depth, dtype=float)
    valid = depth > 0
    img = np.zeros(depth.shape + (3,), dtype=np.uint8)
    img[:] = (20, 24, 48)
    if valid.any():
        lo, hi = np.percentile(depth[valid], [1, 99])
        g = 1.0 - np.clip((depth - lo) / max(hi - lo, 1e-6), 0, 1)
        shade = (60 + 190 * g).astype(np.uint8)
        img[valid] = np.stack([shade, shade, shade], axis=-1)[valid]
    return img


def grasp_segments(hand: HandLike, T_cam_gcp: np.ndarray, camera: CameraIntrinsics,
                   approach_m: float = 0.06) -> dict[str, np.ndarray]:
    """Pixel coordinates of a grasp's drawing: ``pads`` (k, 2) the open hand's pad centres (the jaws),
    ``approach`` (2, 2) from ``approach_m`` behind the GCP to the GCP, ``gcp`` (2,)."""
    T = np.asarray(T_cam_gcp, dtype=float)
    pads = np.asarray([p.center for p in hand.pads(hand.open_config(), T)]).reshape(-1, 3)
    z = T[:3, 2]
    line = np.stack([T[:3, 3] - approach_m * z, T[:3, 3]])
    pts = np.concatenate([pads, line])
    pts[:, 2] = np.maximum(pts[:, 2], 1e-3)
    uv = camera.project(pts)
    return {"pads": uv[: len(pads)], "approach": uv[len(pads):], "gcp": uv[-1]}


def crop_window(depth: np.ndarray, points: np.ndarray, margin: int = 12, min_size: int = 64) -> tuple:
    """Square ``(u0, v0, size)`` pixels around the valid pixels of ``depth`` and ``points`` (n, 2)."""
    v, u = np.nonzero(depth > 0)
    pts = np.concatenate([np.stack([u, v], axis=1).astype(float), points.reshape(-1, 2)])
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if len(pts) == 0:
        return 0, 0, max(depth.shape)
    lo, hi = pts.min(axis=0) - margin, pts.max(axis=0) + margin
    size = float(max(min_size, *(hi - lo)))
    centre = (lo + hi) / 2
    return centre[0] - size / 2, centre[1] - size / 2, size


def draw_grasps(depth: np.ndarray, grasps: list[tuple[str, np.ndarray]], hand: HandLike,
                camera: CameraIntrinsics,
                out_px: int = 200) -> str:
    """Base64 PNG (``out_px`` square) of ``depth`` (H, W) m cropped around the object, with each
    ``(colour, T_cam_gcp (4, 4))`` drawn: the jaws (pad centres joined), the approach line and the GCP;
    NaN poses are skipped."""
    from PIL import Image, ImageDraw

    segs = [(col, grasp_segments(hand, T, camera)) for col, T in grasps if np.all(np.isfinite(T))]
    drawn = [np.concatenate([g["pads"], g["approach"]]) for _, g in segs]
    allpts = np.concatenate([np.zeros((0, 2))] + drawn)
    u0, v0, size = crop_window(depth, allpts)
    k = out_px / size
    img = Image.fromarray(depth_rgb(depth)).transform((out_px, out_px), Image.Transform.EXTENT,
                                                      (u0, v0, u0 + size, v0 + size),
                                                      Image.Resampling.NEAREST)
    draw = ImageDraw.Draw(img)

    def px(p: np.ndarray) -> tuple[float, float]:
        return (float((p[0] - u0) * k), float((p[1] - v0) * k))

    for col, seg in segs:
        pads = [px(p) for p in seg["pads"]]
        if len(pads) >= 2:
            draw.line(pads + ([pads[0]] if len(pads) > 2 else []), fill=col, width=3)
        for p in pads:
            draw.ellipse([p[0] - 4, p[1] - 4, p[0] + 4, p[1] + 4], outline=col, width=2)
        draw.line([px(p) for p in seg["approach"]], fill=col, width=2)
        g = px(seg["gcp"])
        draw.ellipse([g[0] - 3, g[1] - 3, g[0] + 3, g[1] + 3], fill=col)
    buf = io.BytesIO()
    img.save(buf, format="PNG", optimize=True)
    return base64.b64encode(buf.getvalue()).decode("ascii")

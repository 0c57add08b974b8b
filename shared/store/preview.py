"""A picture of a store like the paper's Fig. 3: a grid of depth images with their label grasps drawn."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from shared.errors import InvalidInput
from shared.geometry.pose import transform_points

STEM_LENGTH = 0.04  # m, drawn approach line behind the GCP


def approach_stem(T_cam_gcp: np.ndarray) -> np.ndarray:
    """Points (2, 3) in the optical frame: the GCP and a point ``STEM_LENGTH`` back along the approach."""
    return transform_points(T_cam_gcp, np.array([[0.0, 0.0, 0.0], [0.0, 0.0, -STEM_LENGTH]]))


def hand_outlines(hand, T_cam_gcp: np.ndarray, camera) -> list[tuple[str, np.ndarray, bool]]:
    """``(link, outline (k, 2) pixels, is_finger)`` of the hand's links, open, with its GCP at ``T_cam_gcp``.

    Each link's collision mesh is projected and outlined by its 2-D convex hull; links behind the camera
    are left out.
    """
    finger_links = {link for finger in getattr(hand, "fingers", []) for link in finger.links}
    from scipy.spatial import ConvexHull, QhullError

    meshes = hand.link_meshes()
    poses = hand.link_poses(np.asarray(T_cam_gcp, dtype=float), hand.open_config())
    outlines = []
    for name, mesh in meshes.items():
        pts = transform_points(poses[name], np.asarray(mesh.vertices))
        if len(pts) < 3 or np.any(pts[:, 2] <= 1e-3):
            continue
        uv = camera.project(pts)
        try:
            hull = ConvexHull(uv)
        except QhullError:
            continue
        outlines.append((name, uv[hull.vertices], name in finger_links))
    return outlines


def _hand(hand_name: str | None):
    try:
        from shared.hands import load_hand

        return load_hand(hand_name or "panda")
    except Exception:  # noqa: BLE001 - the picture must not depend on the hand being installed
        return None


def render_preview(store, out_png: str | Path, count: int = 16, seed: int = 0,
                   indices: list[int] | None = None, columns: int | None = None) -> list[int]:
    """Write a PNG grid of ``count`` random samples (or ``indices``) of ``store``; returns the indices."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    indices = _preview_indices(store, count, seed, indices)
    data = store.read(indices)
    cam = store.camera
    objects = {o.index: o.name for o in store.meta.objects}
    hand = _hand(store.meta.hand)
    n = len(indices)
    cols = columns or int(math.ceil(math.sqrt(n)))
    rows = int(math.ceil(n / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(2.3 * cols, 2.5 * rows), squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for k, idx in enumerate(indices):
        ax = axes.ravel()[k]
        ax.imshow(_grey(data["depth"][k]), interpolation="nearest")
        _draw_label(ax, hand, np.asarray(data["grasp_pose"][k], dtype=float), cam)
        name = objects.get(int(data["object_index"][k]), "?")
        ax.set_title(f"#{idx} {name}\npenalty {float(data['penalty'][k]):.2f}", fontsize=7)
    fig.suptitle(f"{store.num_samples} samples, {len(store.objects)} objects, hand {store.meta.hand}"
                 " (label hand pose, open: red fingers, orange palm; green: GCP; yellow: approach)",
                 fontsize=8)
    fig.tight_layout()
    out_png = Path(out_png)
    out_png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_png, dpi=110)
    plt.close(fig)
    return [int(i) for i in indices]


def _preview_indices(store, count: int, seed: int, indices: list[int] | None) -> list[int]:
    """``indices``, or ``count`` distinct random samples of the complete shards drawn with ``seed``."""
    done = store.completed_shards()
    if not done:
        raise InvalidInput(f"{store.url} has no complete shard to preview")
    if indices is None:
        pool = np.concatenate([np.arange(*store.shard_bounds(i)) for i in done])
        rng = np.random.default_rng(seed)
        indices = sorted(rng.choice(pool, size=min(count, len(pool)), replace=False).tolist())
    if not indices:
        raise InvalidInput("nothing to preview: count must be >= 1")
    return indices


def _grey(depth: np.ndarray) -> np.ndarray:
    """RGB image (H, W, 3) of a depth image (H, W) m: near = bright, invalid (0) = black."""
    valid = depth > 0
    img = np.zeros(depth.shape + (3,))
    if valid.any():
        lo, hi = float(depth[valid].min()), float(depth[valid].max())
        grey = 1.0 - 0.75 * (depth - lo) / max(hi - lo, 1e-6)
        img[valid] = grey[valid, None]
    return img


def _draw_label(ax, hand, T: np.ndarray, cam) -> None:
    """The open hand at GCP pose ``T`` (4, 4, camera frame, m) (red fingers, orange palm), the approach
    (yellow) and the GCP (green), projected with ``cam``; the frame is the image's."""
    if hand is not None:
        for _, outline, finger in hand_outlines(hand, T, cam):
            if finger:
                ax.fill(outline[:, 0], outline[:, 1], facecolor="#ff3b30", alpha=0.6, edgecolor="#ff3b30",
                        lw=0.8)
            else:
                closed = np.vstack([outline, outline[:1]])
                ax.plot(closed[:, 0], closed[:, 1], "-", color="#ff9500", lw=0.8, alpha=0.8)
    stem = approach_stem(T)
    if np.all(stem[:, 2] > 1e-3):
        uv = cam.project(stem)
        ax.plot(uv[:, 0], uv[:, 1], "-", color="#ffcc00", lw=1.2)
        ax.plot(uv[0, 0], uv[0, 1], "o", color="#34c759", ms=3)
    ax.set_xlim(-0.5, cam.width - 0.5)
    ax.set_ylim(cam.height - 0.5, -0.5)

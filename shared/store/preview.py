"""A picture of a store like the paper's Fig. 3: a grid of depth images with their label grasps drawn."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from shared.errors import InvalidInput
from shared.geometry.pose import transform_points

FINGER_LENGTH = 0.045  # m, drawn finger length
STEM_LENGTH = 0.04  # m, drawn wrist stem behind the palm


def gripper_polyline(T_cam_gcp: np.ndarray, aperture: float) -> np.ndarray:
    """Points (8, 3) in the optical frame of a schematic two-jaw gripper at ``T_cam_gcp`` (GCP z = approach).

    Order: left tip, left base, right base, right tip (the U), then stem base, stem end, and the GCP twice.
    """
    h = aperture / 2
    L = FINGER_LENGTH
    local = np.array([[-h, 0, 0], [-h, 0, -L], [h, 0, -L], [h, 0, 0],
                      [0, 0, -L], [0, 0, -L - STEM_LENGTH], [0, 0, 0], [0, 0, 0]])
    return transform_points(T_cam_gcp, local)


def _aperture(hand_name: str | None) -> float:
    try:
        from shared.hands import load_hand

        return float(load_hand(hand_name or "panda").max_aperture)
    except Exception:  # noqa: BLE001 - the picture must not depend on the hand being installed
        return 0.08


def render_preview(store, out_png: str | Path, count: int = 16, seed: int = 0,
                   indices: list[int] | None = None, columns: int | None = None) -> list[int]:
    """Write a PNG grid of ``count`` random samples (or ``indices``) of ``store``; returns the indices."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    done = store.completed_shards()
    if not done:
        raise InvalidInput(f"{store.url} has no complete shard to preview")
    if indices is None:
        pool = np.concatenate([np.arange(*store.shard_bounds(i)) for i in done])
        rng = np.random.default_rng(seed)
        indices = sorted(rng.choice(pool, size=min(count, len(pool)), replace=False).tolist())
    if not indices:
        raise InvalidInput("nothing to preview: count must be >= 1")
    data = store.read(indices)
    cam = store.camera
    objects = {o["index"]: o["name"] for o in store.objects}
    aperture = _aperture(store.attrs.get("hand"))
    n = len(indices)
    cols = columns or int(math.ceil(math.sqrt(n)))
    rows = int(math.ceil(n / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(2.3 * cols, 2.5 * rows), squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for k, idx in enumerate(indices):
        ax = axes.ravel()[k]
        depth = data["depth"][k]
        valid = depth > 0
        img = np.zeros(depth.shape + (3,))
        if valid.any():
            lo, hi = float(depth[valid].min()), float(depth[valid].max())
            grey = 1.0 - 0.75 * (depth - lo) / max(hi - lo, 1e-6)  # near = bright
            img[valid] = grey[valid, None]
        ax.imshow(img, interpolation="nearest")
        pts = gripper_polyline(np.asarray(data["grasp_pose"][k], dtype=float), aperture)
        if np.all(pts[:, 2] > 1e-3):
            uv = cam.project(pts)
            ax.plot(uv[:4, 0], uv[:4, 1], "-", color="#ff3b30", lw=1.6)
            ax.plot(uv[4:6, 0], uv[4:6, 1], "-", color="#ff3b30", lw=1.6)
            ax.plot(uv[6, 0], uv[6, 1], "o", color="#34c759", ms=3)
        ax.set_xlim(-0.5, cam.width - 0.5)
        ax.set_ylim(cam.height - 0.5, -0.5)
        name = objects.get(int(data["object_index"][k]), "?")
        ax.set_title(f"#{idx} {name}\npenalty {float(data['penalty'][k]):.2f}", fontsize=7)
    fig.suptitle(f"{store.num_samples} samples, {len(store.objects)} objects, hand {store.attrs.get('hand')}"
                 " (red: label grasp, jaws and wrist; green: GCP)", fontsize=8)
    fig.tight_layout()
    out_png = Path(out_png)
    out_png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_png, dpi=110)
    plt.close(fig)
    return [int(i) for i in indices]

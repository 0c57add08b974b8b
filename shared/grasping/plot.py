"""A picture of planned grasps like the paper's Fig. 2: the object with one marker per grasp.

Each grasp is drawn as a dot at its GCP and a short line back along its approach direction (-Z of
the GCP, where the hand comes from), coloured by normalised quality. matplotlib (Agg) is imported
lazily.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def plot_grasps(obj, grasps, path: str | Path, title: str | None = None, max_faces: int = 40000) -> Path:
    """Write a PNG of ``obj`` (object frame) with a marker per grasp to ``path``; returns the path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    mesh = obj.mesh
    faces = np.asarray(mesh.faces)
    if len(faces) > max_faces:  # drawing only: every k-th face keeps the silhouette
        faces = faces[:: int(np.ceil(len(faces) / max_faces))]
    tri = np.asarray(mesh.vertices)[faces]
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
    light = np.array([0.4, -0.5, 0.75])
    shade = 0.35 + 0.6 * np.clip(normals @ (light / np.linalg.norm(light)), 0, 1)
    colors = np.stack([shade * 0.80, shade * 0.82, shade * 0.88, np.ones_like(shade)], axis=1)

    fig = plt.figure(figsize=(7, 7), dpi=110)
    ax = fig.add_subplot(111, projection="3d")
    ax.add_collection3d(Poly3DCollection(tri, facecolors=colors, edgecolors="none", alpha=0.35))
    lo, hi = mesh.bounds
    span = float(np.max(hi - lo))
    if grasps:
        P = np.stack([g.pose for g in grasps])
        pos = P[:, :3, 3]
        back = pos - P[:, :3, 2] * 0.15 * span
        q = np.array([g.quality_normalized or g.quality for g in grasps])
        qn = (q - q.min()) / (np.ptp(q) + 1e-12)
        cmap = plt.get_cmap("plasma")
        for a, b, c in zip(pos, back, qn, strict=True):
            ax.plot([a[0], b[0]], [a[1], b[1]], [a[2], b[2]], color=cmap(c), linewidth=0.8, alpha=0.8)
        sc = ax.scatter(pos[:, 0], pos[:, 1], pos[:, 2], c=q, cmap=cmap, s=14, depthshade=False)
        fig.colorbar(
            sc,
            ax=ax,
            shrink=0.6,
            label="quality (normalised)" if grasps[0].quality_normalized else "quality (epsilon)",
        )
    centre = (lo + hi) / 2
    half = 0.5 * span * 1.3
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.view_init(elev=25, azim=-60)
    ax.set_title(title or f"{obj.name}: {len(grasps)} force-closure grasps")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, bbox_inches="tight")
    plt.close(fig)
    return path

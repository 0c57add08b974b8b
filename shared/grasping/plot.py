"""A picture of planned grasps like the paper's Fig. 2: the object with one marker per grasp.

Each grasp is drawn as a dot at its GCP and a short line back along its approach direction (-Z of
the GCP, where the hand comes from), coloured by normalised quality; with a ``hand``, the open hand is
drawn at a few of the best grasps (approaches at least 45 degrees apart). matplotlib (Agg) is imported
lazily.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from shared.grasping.grasp import Grasp
from shared.typed import ArrayF, HandLike, ObjectLike

_LIGHT = np.array([0.4, -0.5, 0.75])


def shown_grasps(grasps: Sequence[Grasp], count: int, min_angle_deg: float = 45.0) -> list[int]:
    """Indices of up to ``count`` of the best ``grasps`` (by quality) whose approach axes (Z of the GCP)
    are at least ``min_angle_deg`` apart (fewer when the grasps do not spread that far)."""
    order = sorted(range(len(grasps)), key=lambda i: -(grasps[i].quality_normalized or grasps[i].quality))
    cos_min = np.cos(np.radians(min_angle_deg))
    chosen: list[int] = []
    for i in order:
        z = np.asarray(grasps[i].pose)[:3, 2]
        if all(float(z @ np.asarray(grasps[j].pose)[:3, 2]) < cos_min for j in chosen):
            chosen.append(i)
        if len(chosen) == count:
            break
    return chosen


def _hand_triangles(hand: HandLike, grasps: Sequence[Grasp],
                    indices: list[int]) -> tuple[list[ArrayF], list[ArrayF]]:
    """Triangles (n, 3, 3) and RGBA face colours of the open ``hand`` at each grasp of ``indices``."""
    palette = np.array([[0.85, 0.45, 0.15], [0.20, 0.55, 0.80], [0.30, 0.65, 0.30], [0.70, 0.35, 0.60],
                        [0.85, 0.70, 0.15]])
    light = _LIGHT / np.linalg.norm(_LIGHT)
    tris, cols = [], []
    for k, i in enumerate(indices):
        m = hand.mesh(np.asarray(grasps[i].pose), hand.open_config())
        shade = 0.45 + 0.55 * np.clip(m.face_normals @ light, 0.0, 1.0)
        rgb = palette[k % len(palette)][None, :] * shade[:, None]
        tris.append(np.asarray(m.triangles))
        cols.append(np.concatenate([rgb, np.full((len(rgb), 1), 0.45)], axis=1))
    return tris, cols


def _object_triangles(obj: ObjectLike, max_faces: int) -> tuple[ArrayF, ArrayF]:
    """Triangles (n, 3, 3) of ``obj`` (every k-th face beyond ``max_faces``) and their RGBA colours."""
    mesh = obj.mesh
    faces = np.asarray(mesh.faces)
    if len(faces) > max_faces:  # drawing only: every k-th face keeps the silhouette
        faces = faces[:: int(np.ceil(len(faces) / max_faces))]
    tri = np.asarray(mesh.vertices)[faces]
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
    shade = 0.35 + 0.6 * np.clip(normals @ (_LIGHT / np.linalg.norm(_LIGHT)), 0, 1)
    colors = np.stack([shade * 0.80, shade * 0.82, shade * 0.88, np.ones_like(shade)], axis=1)
    colors[:, 3] = 0.35
    return tri, colors


def _draw_markers(fig: Any, ax: Any, grasps: Sequence[Grasp], span: float) -> None:
    """A dot per GCP and a line back along its approach, coloured by quality, with a colour bar."""
    import matplotlib.pyplot as plt

    P = np.stack([g.pose for g in grasps])
    pos = P[:, :3, 3]
    back = pos - P[:, :3, 2] * 0.15 * span
    q = np.array([g.quality_normalized or g.quality for g in grasps])
    qn = (q - q.min()) / (np.ptp(q) + 1e-12)
    cmap = plt.get_cmap("plasma")
    for a, b, c in zip(pos, back, qn, strict=True):
        ax.plot([a[0], b[0]], [a[1], b[1]], [a[2], b[2]], color=cmap(c), linewidth=0.8, alpha=0.8,
                zorder=3)
    sc = ax.scatter(pos[:, 0], pos[:, 1], pos[:, 2], c=q, cmap=cmap, s=14, depthshade=False, zorder=4)
    fig.colorbar(
        sc,
        ax=ax,
        shrink=0.6,
        label="quality (normalised)" if grasps[0].quality_normalized else "quality (epsilon)",
    )


def _frame_view(ax: Any, lo: ArrayF, hi: ArrayF, margin: float) -> None:
    """Equal-aspect axes around the box ``lo``..``hi`` (3,) enlarged by ``margin``, the fixed view."""
    centre = (lo + hi) / 2
    half = 0.5 * float(np.max(hi - lo)) * margin
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.view_init(elev=25, azim=-60)


def plot_grasps(obj: ObjectLike, grasps: Sequence[Grasp], path: str | Path, title: str | None = None,
                max_faces: int = 40000, hand: HandLike | None = None, hands: int = 3) -> Path:
    """Write a PNG of ``obj`` (object frame) with a marker per grasp to ``path``; returns the path.

    ``hand`` (a :class:`shared.hands.hand.Hand`): also draw it open at ``hands`` of the best grasps
    (:func:`shown_grasps`); the view then takes in the whole hands.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    tri, colors = _object_triangles(obj, max_faces)
    fig = plt.figure(figsize=(7, 7), dpi=110)
    ax = fig.add_subplot(111, projection="3d")
    ax.computed_zorder = False  # the grasp markers stay on top of the (translucent) hands
    lo, hi = obj.mesh.bounds
    span = float(np.max(hi - lo))
    shown = shown_grasps(grasps, hands) if hand is not None and grasps and hands > 0 else []
    all_tri, all_col = [tri], [colors]
    if shown and hand is not None:  # shown is empty without a hand
        hand_tri, hand_col = _hand_triangles(hand, grasps, shown)
        all_tri += hand_tri
        all_col += hand_col
        pts = np.concatenate([t.reshape(-1, 3) for t in hand_tri])
        lo, hi = np.minimum(lo, pts.min(axis=0)), np.maximum(hi, pts.max(axis=0))
    # one collection: matplotlib depth-sorts the faces of the object and the hands together
    faces = Poly3DCollection(np.concatenate(all_tri), facecolors=np.concatenate(all_col), edgecolors="none")
    faces.set_zorder(1)
    ax.add_collection3d(faces)
    if grasps:
        _draw_markers(fig, ax, grasps, span)
    _frame_view(ax, lo, hi, 1.3 if not shown else 1.05)
    hand_name = hand.name if hand is not None else ""
    ax.set_title((title or f"{obj.name}: {len(grasps)} force-closure grasps")
                 + (f"\n{hand_name} hand open at the best {len(shown)} (approaches >= 45 deg apart)"
                    if shown else ""))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, bbox_inches="tight")
    plt.close(fig)
    return path

"""Pictures of hands: the open and the closed hand side by side with the GCP axes (matplotlib, Agg).

matplotlib is imported lazily, so importing :mod:`shared.hands` stays light.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import trimesh

from shared.errors import InvalidInput
from shared.hands.hand import Hand

_PALM_COLOUR = "#9aa7b8"
_FINGER_COLOURS = ("#e0a050", "#6fa8dc", "#93c47d", "#c27ba0", "#f1c232")


def _check_writable(path: Path) -> None:
    parent = path.parent if str(path.parent) else Path(".")
    if path.is_dir():
        raise InvalidInput(f"cannot write the picture to {path}: it is a folder")
    if not parent.is_dir():
        raise InvalidInput(f"cannot write the picture to {path}: folder {parent} does not exist")
    if path.suffix.lower() != ".png":
        raise InvalidInput(f"picture path {path} must end in .png")


def draw_hand_png(
    hand: Hand, path: str | Path, preshape: dict[str, float] | None = None, dpi: int = 110
) -> Path:
    """Write a PNG of ``hand`` open (left) and closed (right), GCP frame axes as red/green/blue arrows.

    Both views are in the GCP frame (metres) from the same viewpoint. ``InvalidInput`` if ``path``
    cannot be written.
    """
    path = Path(path)
    _check_writable(path)
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    configs = [("open", hand.open_config(preshape)), ("closed", hand.closed_config(preshape))]
    centre, half = _view_box([hand.mesh(None, q) for _, q in configs])
    fig = plt.figure(figsize=(11, 5.6))
    for k, (label, q) in enumerate(configs):
        ax = fig.add_subplot(1, 2, k + 1, projection="3d")
        ax.computed_zorder = False  # draw the GCP axes and pad normals on top of the hand
        _draw_hand(ax, hand, q)
        _draw_axes_and_pads(ax, hand, q, 0.5 * half)
        _frame_view(ax, centre, half)
        ax.set_title(f"{label} (closing fraction t = {k})", fontsize=11, y=1.0)
    fig.suptitle(
        f"hand '{hand.name}' in its GCP frame (red X, green Y, blue Z = approach; black: pad normals)",
        fontsize=11,
    )
    fig.subplots_adjust(left=0.0, right=0.97, bottom=0.04, top=0.88, wspace=0.05)
    try:
        fig.savefig(path, dpi=dpi)
    except OSError as exc:
        raise InvalidInput(f"cannot write the picture to {path}: {exc.strerror or exc}") from None
    finally:
        plt.close(fig)
    return path


def _view_box(meshes: list[trimesh.Trimesh]) -> tuple[np.ndarray, float]:
    """The centre (3,) and half size (m) of a cube holding every mesh and at least +-2 cm about the GCP."""
    lo = np.min([m.bounds[0] for m in meshes], axis=0)
    hi = np.max([m.bounds[1] for m in meshes], axis=0)
    lo, hi = np.minimum(lo, -0.02), np.maximum(hi, 0.02)
    return (lo + hi) / 2, float((hi - lo).max() / 2 * 1.05)


#: the direction of the light that shades the faces (GCP frame, unit)
_LIGHT = np.array([0.4, -0.5, 0.75]) / np.linalg.norm([0.4, -0.5, 0.75])


def _draw_hand(ax: Any, hand: Hand, q: np.ndarray) -> None:
    """The hand at joint configuration ``q`` as one shaded collection (GCP frame), coloured per link."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    colour_of = _link_colours(hand)
    triangles, colours = [], []
    for shape, T in zip(hand.shapes, hand.shape_poses_gcp(q), strict=True):
        m = shape.mesh.copy()
        m.apply_transform(T)
        shade = 0.45 + 0.55 * np.clip(m.face_normals @ _LIGHT, 0.0, 1.0)
        base = np.array(colour_of[shape.link])
        triangles.append(m.triangles)
        colours.append(np.clip(base[None, :] * shade[:, None], 0, 1))
    # one collection for the whole hand, so matplotlib depth-sorts all faces together
    poly = Poly3DCollection(np.concatenate(triangles), facecolors=np.concatenate(colours), edgecolors="none")
    poly.set_zorder(1)
    ax.add_collection3d(poly)


def _draw_axes_and_pads(ax: Any, hand: Hand, q: np.ndarray, axis_len: float) -> None:
    """The GCP axes (red X, green Y, blue Z, ``axis_len`` m) and each pad's inward normal (black)."""
    for vec, colour in zip(np.eye(3), ("red", "green", "blue"), strict=True):
        ax.quiver(0, 0, 0, *(vec * axis_len), color=colour, linewidth=2.5, arrow_length_ratio=0.18, zorder=5)
    for pad in hand.pads(q):
        c, n = pad.center, pad.normal
        ax.quiver(*c, *(n * 0.3 * axis_len), color="black", linewidth=1.0, arrow_length_ratio=0.3, zorder=4)


def _frame_view(ax: Any, centre: np.ndarray, half: float) -> None:
    """Equal axes over the cube ``centre`` +- ``half``, the common viewpoint, labels in metres."""
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    ax.set_box_aspect((1, 1, 1))
    ax.view_init(elev=22, azim=-28)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z = approach (m)")
    ax.tick_params(labelsize=7)


def _link_colours(hand: Hand) -> dict[str, tuple]:
    """One colour per finger (proximal links darker than distal ones), grey for the palm links."""
    colours = {link: _hex_to_rgb(_PALM_COLOUR) for link in hand.link_names}
    for i, finger in enumerate(hand.fingers):
        base = np.array(_hex_to_rgb(_FINGER_COLOURS[i % len(_FINGER_COLOURS)]))
        n = len(finger.links)
        for k, link in enumerate(finger.links):
            factor = 0.75 + 0.35 * (k / max(n - 1, 1))
            colours[link] = tuple(np.clip(base * factor, 0.0, 1.0))
    return colours


def _hex_to_rgb(value: str) -> tuple[float, float, float]:
    value = value.lstrip("#")
    r, g, b = (int(value[i : i + 2], 16) / 255 for i in (0, 2, 4))
    return r, g, b

"""Object segmentation of a depth image (paper section IV, real-robot experiment).

Two mechanisms, applied in this order:

1. **Table removal by height** (when a table is given): every valid pixel is
   back-projected to the camera optical frame and mapped into the table frame by
   ``T_table_cam`` (4, 4), whose +Z axis points up; pixels whose height is at most
   ``height + margin`` metres are removed. Without a transform, ``height`` is read
   along the camera's *up* axis (optical ``-y``): for a level camera 0.30 m above the
   table give ``height = -0.30``.
2. **Cluster selection**: valid pixels are grouped into 4-connected components
   whose neighbouring depths differ by less than ``max(tol_m, tol_rel * z)``;
   components touching across a smaller step than ``merge_gap_m`` are merged (an
   occluding part of an object stays with it); among the components large enough
   to be an object (a visible area of at least ``min_area_m2``, from each pixel's
   footprint ``z^2 / (fx fy)``, and ``min_pixels``) the one nearest the camera
   (smallest median depth) is kept; when none is, the largest.

An image without valid object pixels raises :class:`shared.errors.InvalidInput` (422).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from shared.errors import InvalidInput
from shared.geometry.camera import CameraIntrinsics
from shared.geometry.pose import as_rigid


@dataclass(frozen=True)
class TableSpec:
    """Table plane for removal by height.

    ``T_table_cam`` (4, 4) maps camera-frame points into a frame whose +Z is up
    (None: the camera's up axis, optical -y); ``height`` is the table surface in
    that frame (metres); ``margin`` is removed above it too (metres).
    """

    height: float = 0.0
    T_table_cam: np.ndarray | None = None
    margin: float = 0.005

    def __post_init__(self) -> None:
        if not np.isfinite(self.height) or not np.isfinite(self.margin) or self.margin < 0:
            raise InvalidInput("table height and margin must be finite (margin >= 0)")
        if self.T_table_cam is not None:
            # a hand-typed transform: R^T R = I within 1e-3, the last row within 1e-6
            T = as_rigid(self.T_table_cam, "table transform", atol=1e-3, row_atol=1e-6)
            object.__setattr__(self, "T_table_cam", T)


@dataclass(frozen=True)
class SegmentationConfig:
    """Cluster selection parameters (metres, fractions, pixel counts)."""

    cluster: bool = True
    tol_m: float = 0.01
    tol_rel: float = 0.03
    merge_gap_m: float = 0.05
    min_area_m2: float = 4e-4
    min_pixels: int = 10


def remove_table(depth: np.ndarray, camera: CameraIntrinsics, table: TableSpec) -> np.ndarray:
    """Zero the pixels of ``depth`` (H, W) metres at or below the table plane; returns a copy."""
    depth = np.asarray(depth, dtype=np.float32)
    sx, sy = camera.pixel_rays()
    z = depth.astype(float)
    if table.T_table_cam is None:
        height = -(sy * z)
    else:
        T = table.T_table_cam
        height = T[2, 0] * sx * z + T[2, 1] * sy * z + T[2, 2] * z + T[2, 3]
    keep = (depth > 0) & (height > table.height + table.margin)
    return np.where(keep, depth, np.float32(0)).astype(np.float32)


def _continuous(a: np.ndarray, b: np.ndarray, tol_m: float, tol_rel: float) -> np.ndarray:
    """Both pixels valid and their depths within ``max(tol_m, tol_rel * z)``."""
    return (a > 0) & (b > 0) & (np.abs(a - b) < np.maximum(tol_m, tol_rel * np.minimum(a, b)))


def depth_clusters(depth: np.ndarray, tol_m: float = 0.01, tol_rel: float = 0.03) -> tuple[int, np.ndarray]:
    """Label 4-connected depth-continuous regions of ``depth`` (H, W) metres.

    Pixels next to a depth jump (a valid 4-neighbour farther than the tolerance) are
    labelled after the others: each joins the cluster of a continuous neighbour, so a
    region is never bridged across a jump. Returns ``(count, labels)``, labels (H, W)
    int, -1 on invalid pixels.
    """
    from scipy import ndimage

    depth = np.asarray(depth, dtype=np.float32)
    valid = depth > 0
    jump = np.zeros_like(valid)
    for axis in (0, 1):
        a = depth[:-1, :] if axis == 0 else depth[:, :-1]
        b = depth[1:, :] if axis == 0 else depth[:, 1:]
        broken = (a > 0) & (b > 0) & ~_continuous(a, b, tol_m, tol_rel)
        if axis == 0:
            jump[:-1, :] |= broken
            jump[1:, :] |= broken
        else:
            jump[:, :-1] |= broken
            jump[:, 1:] |= broken
    core = valid & ~jump
    labels, count = ndimage.label(core)  # 4-connectivity; 0 = not core
    labels = labels.astype(np.int64) - 1
    labels[~core] = -1
    # attach jump pixels to a depth-continuous labelled neighbour (a few sweeps reach thin seams)
    pending = valid & jump
    pv, pu = np.nonzero(pending)  # only the (few) jump pixels are visited
    h, w = depth.shape
    for _ in range(4):
        if pv.size == 0:
            break
        for dv, du in ((0, 1), (0, -1), (1, 0), (-1, 0)):
            nv, nu = pv + dv, pu + du
            inside = (nv >= 0) & (nv < h) & (nu >= 0) & (nu < w)
            nv, nu = np.clip(nv, 0, h - 1), np.clip(nu, 0, w - 1)
            nb_lab = np.where(inside, labels[nv, nu], -1)
            take = (nb_lab >= 0) & _continuous(depth[pv, pu], depth[nv, nu], tol_m, tol_rel)
            labels[pv[take], pu[take]] = nb_lab[take]
            pv, pu = pv[~take], pu[~take]
    pending = np.zeros_like(valid)
    pending[pv, pu] = True
    if pv.size:  # isolated jump pixels become clusters of their own
        extra, n_extra = ndimage.label(pending)
        labels[pending] = count + extra[pending] - 1
        count += n_extra
    return int(count), labels


def merge_touching(depth: np.ndarray, labels: np.ndarray, count: int, gap_m: float) -> tuple[int, np.ndarray]:
    """Merge clusters that touch in the image across a depth step smaller than ``gap_m`` metres.

    A part of an object that occludes another part (a handle before a mug) is split off by
    :func:`depth_clusters` at a step of a few centimetres; a background is usually farther.
    Returns ``(count, labels)`` relabelled 0..count-1 (-1 stays invalid).
    """
    if count <= 1:
        return count, labels
    pairs = []
    for a, b, da, db in (
        (labels[:, :-1], labels[:, 1:], depth[:, :-1], depth[:, 1:]),
        (labels[:-1, :], labels[1:, :], depth[:-1, :], depth[1:, :]),
    ):
        touch = (a >= 0) & (b >= 0) & (a != b) & (np.abs(da - db) < gap_m)
        pairs.append(np.stack([a[touch], b[touch]], axis=1))
    edges = np.concatenate(pairs)
    if edges.size == 0:
        return count, labels
    graph = coo_matrix((np.ones(len(edges), np.int8), (edges[:, 0], edges[:, 1])), shape=(count, count))
    merged_count, mapping = connected_components(graph, directed=False)
    out = np.where(labels >= 0, mapping[np.maximum(labels, 0)], -1)
    return int(merged_count), out


def select_cluster(
    depth: np.ndarray, camera: CameraIntrinsics, config: SegmentationConfig = SegmentationConfig()
) -> np.ndarray:
    """Mask (H, W) bool of the nearest significant depth cluster of ``depth`` (H, W) metres
    (clusters touching across a step below ``config.merge_gap_m`` count as one)."""
    labels, significant = significant_clusters(depth, camera, config)
    medians = np.array([np.median(depth[labels == k].astype(np.float64)) for k in significant])
    best = significant[int(np.argmin(medians))]
    return labels == best


def segment_object(
    depth: np.ndarray,
    camera: CameraIntrinsics,
    table: TableSpec | None = None,
    config: SegmentationConfig = SegmentationConfig(),
) -> np.ndarray:
    """Object-only depth (H, W) float32 metres (others 0) from ``depth`` (H, W) metres.

    Table removal by height when ``table`` is given, then (``config.cluster``) the
    nearest significant depth cluster. Raises InvalidInput when nothing remains.
    No plane is fitted here: :func:`shared.inference.scene.segment_scene` does that.
    """
    depth = np.asarray(depth, dtype=np.float32)
    if not (depth > 0).any():
        raise InvalidInput("depth image has no valid (non-zero) pixels: no object to grasp")
    if table is not None:
        depth = remove_table(depth, camera, table)
        if not (depth > 0).any():
            raise InvalidInput("no depth pixels remain above the table: check the table height / transform")
    if config.cluster:
        mask = select_cluster(depth, camera, config)
        depth = np.where(mask, depth, np.float32(0)).astype(np.float32)
    return depth


def significant_clusters(depth: np.ndarray, camera: CameraIntrinsics,
                         config: SegmentationConfig = SegmentationConfig()):
    """``(labels (H, W) int, -1 invalid; ids (k,) of the clusters large enough to be an object)``.

    Clusters touching across a step below ``config.merge_gap_m`` count as one; when none is large enough,
    the largest one alone.
    Raises InvalidInput when ``depth`` has no valid pixel.
    """
    count, labels = depth_clusters(depth, config.tol_m, config.tol_rel)
    count, labels = merge_touching(depth, labels, count, config.merge_gap_m)
    if count == 0:
        raise InvalidInput("depth image has no valid (non-zero) pixels: no object to grasp")
    flat = labels[labels >= 0]
    sizes = np.bincount(flat, minlength=count)
    z = depth[labels >= 0].astype(np.float64)
    area = np.bincount(flat, weights=z * z / (camera.fx * camera.fy), minlength=count)
    significant = np.nonzero((sizes >= config.min_pixels) & (area >= config.min_area_m2))[0]
    if significant.size == 0:
        significant = np.array([int(np.argmax(sizes))])
    return labels, significant

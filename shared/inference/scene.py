"""Scene segmentation of a tabletop depth image: support plane, object cluster, and sanity checks.

:func:`segment_scene` runs, on ``depth`` (H, W) metres of ``camera``:

1. **Support plane.** A table given by the request (:class:`TableSpec`) becomes the plane directly
   (no fit). Otherwise the dominant plane is fitted (:func:`shared.inference.plane.find_support_plane`:
   RANSAC, accepted only when it is large and runs out of the image) and up to ``max_planes`` planes
   are removed. The plane and everything beyond it go (a band of ``max(margin, threshold_m +
   threshold_rel z)`` above it too).
2. **Object cluster.** The remaining pixels are grouped into depth clusters
   (:func:`shared.inference.segmentation.significant_clusters`). The request may pick one with a
   pixel ``roi`` ``(u0, v0, u1, v1)`` (the cluster with most pixels in it) or a ``seed_pixel`` ``(u, v)``
   (the cluster holding it, or the nearest within 20 px). Otherwise, with a plane, the cluster standing
   on it (lowest point within ``stand_m`` of the plane) nearest the principal point; without a plane,
   the nearest one to the camera (the behaviour for object-only images).
3. **Checks** (:class:`SceneChecks`): a 422 (:class:`shared.errors.InvalidInput`) when nothing is left,
   when the kept cluster touches most of the image border, or covers more than about half the image
   (table and object were never separated); a ``warnings`` entry for borderline values.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from shared.errors import InvalidInput
from shared.geometry.camera import CameraIntrinsics
from shared.inference.plane import Plane, PlaneConfig, find_support_plane, plane_from_table, remove_plane
from shared.inference.segmentation import SegmentationConfig, TableSpec, significant_clusters

SEED_RADIUS_PX = 20


@dataclass(frozen=True)
class ObjectPick:
    """Which cluster the request wants: ``roi`` (u0, v0, u1, v1) pixels, end-exclusive, or
    ``seed_pixel`` (u, v); neither: the automatic choice."""

    roi: tuple[int, int, int, int] | None = None
    seed_pixel: tuple[int, int] | None = None

    def check(self, width: int, height: int) -> None:
        if self.roi is not None and self.seed_pixel is not None:
            raise InvalidInput("give roi or seed_pixel, not both")
        if self.roi is not None:
            u0, v0, u1, v1 = self.roi
            if not (0 <= u0 < u1 <= width and 0 <= v0 < v1 <= height):
                raise InvalidInput(f"roi {list(self.roi)} must be u0 < u1 <= {width}, v0 < v1 <= {height} "
                                   "(pixels, end-exclusive)")
        if self.seed_pixel is not None:
            u, v = self.seed_pixel
            if not (0 <= u < width and 0 <= v < height):
                raise InvalidInput(f"seed_pixel {list(self.seed_pixel)} lies outside the {width} x {height} "
                                   "image")


@dataclass(frozen=True)
class SceneChecks:
    """Limits on the kept cluster: fractions of the image area and of the image border's pixels."""

    max_image_fraction: float = 0.5
    warn_image_fraction: float = 0.25
    max_border_fraction: float = 0.5
    warn_border_fraction: float = 0.1
    stand_m: float = 0.03


@dataclass
class Segmentation:
    """Outcome of :func:`segment_scene`: ``depth`` (H, W) m of the object only, the ``plane`` removed
    (None: none), ``pixels`` kept, their ``image_fraction`` and ``border_fraction``, ``warnings``."""

    depth: np.ndarray
    plane: Plane | None
    pixels: int
    image_fraction: float
    border_fraction: float
    planes_removed: int = 0
    warnings: list[str] = field(default_factory=list)

    def to_dict(self) -> dict:
        return {"plane": None if self.plane is None else self.plane.to_dict(),
                "planes_removed": self.planes_removed, "object_pixels": self.pixels,
                "image_fraction": round(self.image_fraction, 4),
                "border_fraction": round(self.border_fraction, 4)}


def _border_mask(shape: tuple[int, int]) -> np.ndarray:
    m = np.zeros(shape, bool)
    m[0, :] = m[-1, :] = m[:, 0] = m[:, -1] = True
    return m


def _remove_planes(depth, camera, table: TableSpec | None, plane_cfg: PlaneConfig, rng):
    """Depth without the support plane(s), the (first) plane, and how many were removed."""
    if table is not None:
        plane = plane_from_table(table.T_table_cam, table.height)
        out = remove_plane(depth, camera, plane, table.margin)
        if not (out > 0).any():
            raise InvalidInput("no depth pixels remain above the table: check the table height / transform")
        return out, plane, 1
    first: Plane | None = None
    removed = 0
    for _ in range(plane_cfg.max_planes):
        found = find_support_plane(depth, camera, plane_cfg, rng)
        if found is None:
            break
        depth = remove_plane(depth, camera, found, plane_cfg.threshold_m + 0.002, plane_cfg.threshold_rel)
        first = first or found
        removed += 1
        valid = int((depth > 0).sum())
        if valid == 0:
            raise InvalidInput("nothing is left once the support plane is removed: no object stands on it "
                               "(is the object in the picture?)")
        if valid < 0.25 * depth.size:  # what is left is no second large surface (a wall) worth a fit
            break
    return depth, first, removed


def _choose(labels, ids, depth, camera, plane: Plane | None, pick: ObjectPick, checks: SceneChecks):
    """Id of the cluster to keep (module doc)."""
    if pick.roi is not None:
        u0, v0, u1, v1 = pick.roi
        inside = labels[v0:v1, u0:u1]
        counts = np.bincount(inside[inside >= 0], minlength=int(labels.max()) + 1)
        if counts.sum() == 0:
            raise InvalidInput(f"no object pixels inside roi {list(pick.roi)} once the table is removed")
        return int(np.argmax(counts))
    if pick.seed_pixel is not None:
        u, v = pick.seed_pixel
        if labels[v, u] >= 0:
            return int(labels[v, u])
        vv, uu = np.nonzero(labels >= 0)
        d2 = (uu - u) ** 2 + (vv - v) ** 2
        k = int(np.argmin(d2))
        if d2[k] > SEED_RADIUS_PX ** 2:
            raise InvalidInput(f"no object pixel within {SEED_RADIUS_PX} px of seed_pixel {[u, v]}")
        return int(labels[vv[k], uu[k]])
    if plane is None:
        medians = [np.median(depth[labels == k]) for k in ids]
        return int(ids[int(np.argmin(medians))])
    best, best_d = None, np.inf
    for k in ids:
        vv, uu = np.nonzero(labels == k)
        standing = plane.height_pixels(uu, vv, depth[vv, uu], camera).min() <= checks.stand_m
        d = np.hypot(uu.mean() - camera.cx, vv.mean() - camera.cy) + (0.0 if standing else 1e9)
        if d < best_d:
            best, best_d = int(k), d
    return best


def segment_scene(
    depth: np.ndarray,
    camera: CameraIntrinsics,
    table: TableSpec | None = None,
    config: SegmentationConfig = SegmentationConfig(),
    plane_config: PlaneConfig = PlaneConfig(),
    pick: ObjectPick = ObjectPick(),
    checks: SceneChecks = SceneChecks(),
    rng: np.random.Generator | None = None,
) -> Segmentation:
    """Object-only depth of a (tabletop) scene ``depth`` (H, W) metres (module doc).

    With ``config.cluster`` False every valid pixel is kept (a given table is still removed), and
    neither a plane is fitted nor are the checks applied. Raises InvalidInput (422) with the reason.
    """
    depth = np.asarray(depth, dtype=np.float32)
    h, w = depth.shape
    pick.check(w, h)
    if not (depth > 0).any():
        raise InvalidInput("depth image has no valid (non-zero) pixels: no object to grasp")
    if not config.cluster:
        plane, removed = None, 0
        if table is not None:
            depth, plane, removed = _remove_planes(depth, camera, table, plane_config, rng)
        n = int((depth > 0).sum())
        return Segmentation(depth, plane, n, n / depth.size, 0.0, removed)
    depth, plane, removed = _remove_planes(depth, camera, table, plane_config, rng)
    labels, ids = _clusters(depth, camera, config)
    keep = labels == _choose(labels, ids, depth, camera, plane, pick, checks)
    obj = np.where(keep, depth, np.float32(0)).astype(np.float32)
    border = _border_mask(depth.shape)
    n = int(keep.sum())
    seg = Segmentation(obj, plane, n, n / depth.size, float(keep[border].sum() / border.sum()), removed)
    _check(seg, plane is None and table is None, checks)
    return seg


def _clusters(depth: np.ndarray, camera: CameraIntrinsics, config: SegmentationConfig):
    """:func:`significant_clusters` of ``depth`` computed on the bounding box of its valid pixels (after the
    plane is gone that is the object's neighbourhood), labels pasted back into the full (H, W) image."""
    valid = depth > 0
    rows, cols = np.flatnonzero(valid.any(axis=1)), np.flatnonzero(valid.any(axis=0))
    if rows.size == 0:
        raise InvalidInput("depth image has no valid (non-zero) pixels: no object to grasp")
    v0, v1, u0, u1 = int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1
    crop_cam = camera.cropped(u0, v0, u1 - u0, v1 - v0)
    crop_labels, ids = significant_clusters(depth[v0:v1, u0:u1], crop_cam, config)
    labels = np.full(depth.shape, -1, dtype=crop_labels.dtype)
    labels[v0:v1, u0:u1] = crop_labels
    return labels, ids


def _check(seg: Segmentation, no_plane: bool, checks: SceneChecks) -> None:
    hint = (" No support plane was found: give table_transform / table_height, or pick the object with "
            "roi or seed_pixel." if no_plane else " Pick the object with roi or seed_pixel.")
    if seg.pixels == 0:
        raise InvalidInput("segmentation left no object pixels." + hint)
    if seg.border_fraction > checks.max_border_fraction:
        raise InvalidInput(f"segmentation could not isolate an object: the kept region touches "
                           f"{seg.border_fraction:.0%} of the image border." + hint, code="unsegmentable")
    if seg.image_fraction > checks.max_image_fraction:
        raise InvalidInput(f"segmentation could not isolate an object: {seg.image_fraction:.0%} of the image "
                           "remains." + hint, code="unsegmentable")
    if seg.border_fraction > checks.warn_border_fraction:
        seg.warnings.append(f"the object touches {seg.border_fraction:.0%} of the image border: it may be "
                            "cut off or joined to the background")
    if seg.image_fraction > checks.warn_image_fraction:
        seg.warnings.append(f"the object covers {seg.image_fraction:.0%} of the image: check the "
                            "segmentation")

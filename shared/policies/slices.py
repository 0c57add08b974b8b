"""Part grasps: antipodal jaw placements on depth slices of the object, for grasps away from its centre.

The silhouette score of :mod:`shared.policies.antipodal` takes the whole object between the jaws: an
object wider than the opening everywhere (a bowl, a mug, a pitcher) has no grasp there, although a
gripper holds it by a part, the rim or the handle. What a parallel gripper approaching along the viewing
ray closes on at GCP depth ``z`` is the slice of the object in front of its finger tips: the pixels whose
visible depth is less than ``z + tip_m`` (the object is taken as solid behind what is seen). Jaws hold a
part of that slice when they close on two points of its outline whose outward normals lie within the
friction cone of the closing line, and the part between them is narrower than the opening (the 2-D form of
Nguyen's antipodal condition).

:func:`slice_grasps` samples such placements: for a few GCP depths below the object's nearest visible
point, every ``stride``-th outline pixel of the slice is a first contact; the line from it along its inward
normal crosses the part and leaves it at the second contact; where the crossing is narrower than the
opening, the second contact's normal is within the cone and both contacts are on walls (the visible depth
drops beside them: the surface there is parallel to the approach), the GCP is the contacts' midpoint in x
and y at that depth, the approach is the camera's +z and the jaws close along the line between the contacts
(each contact at the x, y of its visible point: the object is taken as extruded along the approach).
Poses are GCP poses ``T`` (4, 4) in the camera's optical frame (metres); nothing is random.

:func:`wall_grasps` keeps the crossings with one wall contact and the other on a visible surface inclined
to the viewing ray (a rim seen at an angle) and tilts the approach along that surface;
:func:`jaws_in_free_space` tells whether both open jaws lie where the camera sees empty space (a tilted jaw
may reach behind the visible surface). :func:`slice_outline` is the outline normals of one slice's mask,
shared with the silhouette scorer (whole object and slice mode, ``SilhouetteConfig.slice_tip_m``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from shared.geometry.pose import make_pose

#: scipy's Gaussian reaches ``int(4 sigma + 0.5)`` pixels (``truncate=4``); outlines are computed on the
#: mask's bounding box grown by that plus this margin (np.gradient's neighbours and its one-sided edges)
OUTLINE_MARGIN_PX = 3


@dataclass(frozen=True)
class SliceConfig:
    """``gcp_depths_m``: GCP depths tried below the object's nearest visible point (its ``near_percentile``
    of depths); ``tip_m``: how far the finger tips reach past the GCP (the panda's pads end 9 mm past their
    centre); ``aperture_m`` the opening, ``clearance_px`` free pixels each jaw needs outside its contact;
    ``mu`` friction; ``stride`` outline pixels between first contacts; ``min_width_px`` the narrowest part
    (thinner crossings are noise); ``min_drop_m`` the depth step beside a contact that shows a wall there
    (:func:`_drop`); ``mask_sigma_px`` smoothing for the normals. Wall grasps (:func:`wall_grasps`):
    surface normals from central differences over ``normal_step_px``, the visible normal within
    ``wall_agree_deg`` of the crossing's direction in the image, approaches tilted at most
    ``max_wall_tilt_deg``, the GCP ``wall_gcp_m`` past the wall's edge along the approach, then
    ``wall_refine_steps`` times the closing axis re-aimed along the mean normal of the visible surface in a
    ``2 wall_patch_px + 1`` pixel square where the GCP is seen (:func:`_refine_walls`).
    ``contact_offset_m``: the depth behind the contacts' visible points that the part grasps' score prefers
    for the GCP (``SilhouetteConfig.depth_offset_m``)."""

    gcp_depths_m: tuple[float, ...] = (0.012, 0.022, 0.035)
    tip_m: float = 0.009
    near_percentile: float = 1.0
    aperture_m: float = 0.08
    clearance_px: float = 2.0
    mu: float = 0.35
    stride: int = 3
    min_width_px: int = 2
    min_drop_m: float = 0.015
    mask_sigma_px: float = 2.0
    normal_step_px: int = 3
    wall_agree_deg: float = 45.0
    max_wall_tilt_deg: float = 60.0
    wall_gcp_m: float = 0.012
    contact_offset_m: float = 0.005
    wall_refine_steps: int = 2
    wall_patch_px: int = 2
    wall_gcp_depths_m: tuple[float, ...] | None = None


def slice_outline(mask: np.ndarray, sigma_px: float) -> np.ndarray:
    """Outward unit normals (H, W, 2) ``(du, dv)`` of ``mask`` (H, W) bool's outline: minus the gradient of
    the mask smoothed by ``sigma_px``; zero where the gradient vanishes.

    Computed on the mask's bounding box grown by the filter's reach (clipped to the image): the smoothed
    mask and its gradient are exactly 0 farther out, and inside the box the filter sees the same values, so
    the result is the same as on the whole image, bit for bit."""
    normals = np.zeros(mask.shape + (2,))
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    if not rows.size:
        return normals
    pad = int(4.0 * sigma_px + 0.5) + OUTLINE_MARGIN_PX
    h, w = mask.shape
    v0, v1 = max(0, rows[0] - pad), min(h, rows[-1] + 1 + pad)
    u0, u1 = max(0, cols[0] - pad), min(w, cols[-1] + 1 + pad)
    smooth = ndimage.gaussian_filter(mask[v0:v1, u0:u1].astype(float), sigma_px)
    gv, gu = np.gradient(smooth)
    g = -np.stack([gu, gv], axis=-1)
    norm = np.linalg.norm(g, axis=-1, keepdims=True)
    normals[v0:v1, u0:u1] = np.where(norm > 1e-6, g / np.maximum(norm, 1e-12), 0.0)
    return normals


def outline_pixels(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rows and columns (n,) of the outline of ``mask`` (H, W) bool, row-major: its pixels that
    ``scipy.ndimage.binary_erosion`` (4-neighbour cross, zero border) removes, found on the mask's
    bounding box grown by one pixel (the same pixels in the same order, a fraction of the work)."""
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    if not rows.size:
        return np.zeros(0, dtype=np.intp), np.zeros(0, dtype=np.intp)
    v0, u0 = int(rows[0]), int(cols[0])
    m = mask[v0:int(rows[-1]) + 1, u0:int(cols[-1]) + 1]
    p = np.pad(m, 1)  # outside the box every pixel is False, and so is the border (border_value 0)
    kept = m & p[:-2, 1:-1] & p[2:, 1:-1] & p[1:-1, :-2] & p[1:-1, 2:]
    v, u = np.nonzero(m & ~kept)
    return v + v0, u + u0


def clamp_index(i: np.ndarray, size: int) -> np.ndarray:
    """Integer indices ``i`` clipped to ``[0, size - 1]``: ``np.clip``'s result without its per-call
    overhead (these run a few hundred times a request)."""
    return np.minimum(np.maximum(i, 0), size - 1)


def slice_mask(depth: np.ndarray, level_m: float) -> np.ndarray:
    """(H, W) bool: object pixels of ``depth`` (H, W) m (0 = none) nearer than ``level_m``."""
    depth = np.asarray(depth)
    return (depth > 0) & (depth < level_m)


class Slices:
    """The slices of one depth image (H, W) m seen by ``camera``: their antipodal crossings
    (:func:`_crossings`) at GCP depths ``d`` below the object's nearest visible point (its
    ``config.near_percentile`` of depths), each made once, so that the part and the wall grasps of one
    request share them. ``near`` is None where the image has fewer than 3 object pixels."""

    def __init__(self, depth: np.ndarray, camera, config: SliceConfig = SliceConfig()):
        self.depth, self.camera, self.config = np.asarray(depth, dtype=float), camera, config
        valid = self.depth[self.depth > 0]
        self.near = float(np.percentile(valid, config.near_percentile)) if valid.size >= 3 else None
        self._found: dict[float, _Crossings | None] = {}

    def crossings(self, d: float) -> _Crossings | None:
        """The crossings of the slice in front of finger tips ``d`` m below the nearest point."""
        assert self.near is not None
        key = float(d)
        if key not in self._found:
            self._found[key] = _crossings(self.depth, self.camera, self.near + key, self.config)
        return self._found[key]


def slice_grasps(depth: np.ndarray, camera, config: SliceConfig = SliceConfig(),
                 slices: Slices | None = None) -> np.ndarray:
    """Antipodal part grasps (n, 4, 4) of the object in ``depth`` (H, W) m seen by ``camera`` (see the
    module doc); (0, 4, 4) when the object has no part the jaws can close on. ``slices``: this image's
    :class:`Slices` with ``config``, when already made."""
    slices = Slices(depth, camera, config) if slices is None else slices
    if slices.near is None:
        return np.zeros((0, 4, 4))
    out = [_level_grasps(slices, slices.near + d, slices.crossings(d)) for d in config.gcp_depths_m]
    return np.concatenate(out, axis=0)


@dataclass(frozen=True)
class _Crossings:
    """Antipodal crossings of one slice: first contacts ``(u, v)`` (n,) and second contacts ``(qu, qv)``
    (n,) (pixels), the unit image directions ``march`` (n, 2) from the first into the part, and which of
    the contacts are on walls (:func:`_drop`)."""

    u: np.ndarray
    v: np.ndarray
    qu: np.ndarray
    qv: np.ndarray
    march: np.ndarray
    wall_first: np.ndarray
    wall_second: np.ndarray

    def take(self, rows: np.ndarray) -> _Crossings:
        return _Crossings(*(getattr(self, f)[rows] for f in self.__dataclass_fields__))


def _crossings(depth: np.ndarray, camera, z: float, config: SliceConfig) -> _Crossings | None:
    """The crossings of the slice in front of finger tips at GCP depth ``z`` m narrower than the opening
    whose second contact's outline normal is within the friction cone (None if none)."""
    mask = slice_mask(depth, z + config.tip_m)
    if mask.sum() < 3:
        return None
    normals = slice_outline(mask, config.mask_sigma_px)
    v, u = outline_pixels(mask)
    keep = np.arange(0, len(u), max(1, config.stride))
    u, v = u[keep], v[keep]
    n = normals[v, u]
    ok = np.linalg.norm(n, axis=1) > 0.5
    u, v, n = u[ok], v[ok], n[ok]
    if not len(u):
        return None
    span = config.aperture_m * camera.fx / z  # the opening in pixels
    reach = int(np.ceil(span))
    t = np.arange(reach + 1, dtype=float)
    march = -n  # into the part
    h, w = mask.shape
    ui = np.rint(u[:, None] + t[None] * march[:, 0, None]).astype(int)
    vi = np.rint(v[:, None] + t[None] * march[:, 1, None]).astype(int)
    inside = (ui >= 0) & (ui < w) & (vi >= 0) & (vi < h)
    inside &= mask[clamp_index(vi, h), clamp_index(ui, w)]
    inside[:, 0] = True  # the first contact itself
    out_of = ~inside
    has_exit = out_of.any(axis=1)
    exit_t = np.where(has_exit, np.argmax(out_of, axis=1), reach + 1)  # first sample past the part
    width = exit_t - 1  # pixels from the first contact to the last part pixel
    rows = np.flatnonzero(has_exit & (width >= config.min_width_px)
                          & (width + 2 * config.clearance_px < span))
    last = clamp_index(exit_t[rows] - 1, reach + 1)
    qu, qv = ui[rows, last], vi[rows, last]
    antipodal = np.einsum("ni,ni->n", normals[qv, qu], march[rows]) > np.cos(np.arctan(config.mu))
    rows, qu, qv = rows[antipodal], qu[antipodal], qv[antipodal]
    if not len(rows):
        return None
    u, v, m = u[rows], v[rows], march[rows]
    return _Crossings(u, v, qu, qv, m, _drop(depth, u, v, -m, config), _drop(depth, qu, qv, m, config))


def _level_grasps(slices: Slices, z: float, found: _Crossings | None) -> np.ndarray:
    """The part grasps (n, 4, 4) at GCP depth ``z`` m of the crossings ``found`` there: those with both
    contacts on walls."""
    depth, camera, config = slices.depth, slices.camera, slices.config
    if found is None:
        return np.zeros((0, 4, 4))
    c = found.take(np.flatnonzero(found.wall_first & found.wall_second))
    first = _points(c.u, c.v, depth[c.v, c.u], camera)
    second = _points(c.qu, c.qv, depth[c.qv, c.qu], camera)
    across = second[:, :2] - first[:, :2]
    width = np.linalg.norm(across, axis=1)
    clear = config.clearance_px * z / camera.fx
    ok = (width > 1e-4) & (width + 2 * clear < config.aperture_m)
    if not ok.any():
        return np.zeros((0, 4, 4))
    centre = 0.5 * (first[ok, :2] + second[ok, :2])
    return _poses(centre, across[ok] / width[ok, None], z)


def wall_grasps(depth: np.ndarray, camera, config: SliceConfig = SliceConfig(), slices: Slices | None = None
                ) -> tuple[np.ndarray, np.ndarray]:
    """Tilted grasps (n, 4, 4) on thin walls seen obliquely, and their approach tilts (n,) degrees
    (``slices``: this image's :class:`Slices` made with ``config``, when already made).

    A vessel's rim seen at an angle crosses a slice between a wall contact (the rim's edge: the depth drops
    behind it) and a contact on the visible side of the wall, which is inclined to the viewing ray (no
    drop). Jaws closing along that visible surface's normal straddle the wall: closing axis (GCP y) = the
    normal at the inclined contact (from :func:`shared.policies.faces.depth_normals`), approach (GCP z) =
    the camera's +z made perpendicular to it, GCP ``wall_gcp_m`` along the approach past the edge contact's
    point. Kept where the normal agrees with the crossing's direction in the image; then re-aimed on the
    visible surface around the GCP (:func:`_refine_walls`) and kept where the tilt is at most
    ``max_wall_tilt_deg``; whether the back jaw is free is left to :func:`jaws_in_free_space`."""
    from shared.policies.faces import object_depth_normals

    slices = Slices(depth, camera, config) if slices is None else slices
    depth = slices.depth
    if slices.near is None:
        return np.zeros((0, 4, 4)), np.zeros(0)
    X, normals, defined = object_depth_normals(depth, camera, config.normal_step_px)
    poses, tilts = [], []
    levels = config.gcp_depths_m if config.wall_gcp_depths_m is None else config.wall_gcp_depths_m
    for d in levels:
        found = slices.crossings(d)
        if found is None:
            continue
        iu, iv, eu, ev, outward = _wall_contacts(found)
        y = normals[iv, iu]
        flat = np.linalg.norm(y[:, :2], axis=1)
        agree = np.einsum("ni,ni->n", y[:, :2], outward) > np.cos(np.deg2rad(config.wall_agree_deg)) * flat
        a = np.array([0.0, 0.0, 1.0]) - y[:, 2:3] * y
        length = np.linalg.norm(a, axis=1)
        tilt = np.degrees(np.arccos(np.clip(a[:, 2] / np.maximum(length, 1e-9), -1.0, 1.0)))
        keep = defined[iv, iu] & (flat > 0.1) & agree & (length > 0.2) & (tilt <= config.max_wall_tilt_deg)
        if not keep.any():
            continue
        y, a = y[keep], a[keep] / length[keep, None]
        edge = X[ev[keep], eu[keep]]
        y, a, ok = _refine_walls(y, a, edge, normals, defined, camera, config)
        y, a, edge = y[ok], a[ok], edge[ok]
        tilt = np.degrees(np.arccos(np.clip(a[:, 2], -1.0, 1.0)))
        ok = tilt <= config.max_wall_tilt_deg
        y, a, edge, tilt = y[ok], a[ok], edge[ok], tilt[ok]
        poses.append(make_pose(np.stack([np.cross(y, a), y, a], axis=2), edge + config.wall_gcp_m * a))
        tilts.append(tilt)
    if not poses:
        return np.zeros((0, 4, 4)), np.zeros(0)
    return np.concatenate(poses), np.concatenate(tilts)


def _wall_contacts(found: _Crossings) -> tuple[np.ndarray, ...]:
    """Per crossing of one slice with exactly one wall contact: the other, inclined contact's pixel
    ``(iu, iv)`` (n,) whose visible normal first aims the closing axis, the edge contact ``(eu, ev)`` (n,)
    the GCP hangs from, and the image direction ``outward`` (n, 2) away from the part at the inclined
    contact."""
    c = found.take(np.flatnonzero(found.wall_first ^ found.wall_second))
    second = c.wall_first  # the inclined contact is the second one (else the first)
    iu, iv = np.where(second, c.qu, c.u), np.where(second, c.qv, c.v)
    eu, ev = np.where(second, c.u, c.qu), np.where(second, c.v, c.qv)
    outward = np.where(second[:, None], c.march, -c.march)
    return iu, iv, eu, ev, outward


def _refine_walls(y: np.ndarray, a: np.ndarray, edge: np.ndarray, normals: np.ndarray, defined: np.ndarray,
                  camera, config: SliceConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Closing axes ``y`` (n, 3) and approaches ``a`` (n, 3) re-aimed ``config.wall_refine_steps`` times,
    and which of them stay defined (n,) bool.

    The first closing axis is the normal at the wall's inclined contact, next to the rim, where the
    depth's central differences mix in the rim's edge; the jaws close farther along the approach, around
    the GCP (``edge`` (n, 3) + ``wall_gcp_m`` x approach). Each step takes the mean of the defined visible
    normals ``normals`` (H, W, 3) in a ``2 wall_patch_px + 1`` square around the pixel where the GCP is
    seen as the closing axis (the same side as before), the approach as the camera's +z made
    perpendicular to it, and moves the GCP with it. A pose is dropped where the patch leaves the image,
    holds fewer than 3 defined normals, or the mean normal lies within about 12 degrees of the viewing ray
    (no approach perpendicular to it near the camera's +z; the first aim's bound). On validation bowls
    (never YCB), of the wall grasps whose jaws both touched, the contact normals were within 15 degrees of
    the closing axis for 43 % after two steps against 2 % without, and 53 % of the sampled grasps were
    force closure against 1 %."""
    h, w = defined.shape
    r = int(config.wall_patch_px)
    ok = np.ones(len(y), dtype=bool)
    grid_u, grid_v = np.meshgrid(np.arange(-r, r + 1), np.arange(-r, r + 1))
    du, dv = grid_u.ravel(), grid_v.ravel()
    z = np.array([0.0, 0.0, 1.0])
    for _ in range(int(config.wall_refine_steps)):
        p = edge + config.wall_gcp_m * a
        depth = np.maximum(p[:, 2], 1e-6)
        u = np.rint(camera.fx * p[:, 0] / depth + camera.cx).astype(int)
        v = np.rint(camera.fy * p[:, 1] / depth + camera.cy).astype(int)
        ok &= (u >= r) & (u < w - r) & (v >= r) & (v < h - r)
        uu = clamp_index(u[:, None] + du[None], w)
        vv = clamp_index(v[:, None] + dv[None], h)
        hit = defined[vv, uu]  # (n, k)
        total = np.einsum("nk,nkj->nj", hit.astype(float), normals[vv, uu])
        norm = np.linalg.norm(total, axis=1)
        ok &= (hit.sum(axis=1) >= 3) & (norm > 1e-9)
        n = total / np.maximum(norm, 1e-9)[:, None]
        n = np.where((np.einsum("ni,ni->n", n, y) < 0)[:, None], -n, n)
        b = z - n[:, 2:3] * n
        length = np.linalg.norm(b, axis=1)
        ok &= length > 0.2
        y = np.where(ok[:, None], n, y)
        a = np.where(ok[:, None], b / np.maximum(length, 1e-9)[:, None], a)
    return y, a, ok


def jaws_in_free_space(poses: np.ndarray, depth: np.ndarray, camera, half_opening_m: float = 0.04,
                       reach_m: float = 0.009, margin_m: float = 0.003) -> np.ndarray:
    """(n,) bool: both open jaws' tips of GCP poses (n, 4, 4) lie in space the camera sees as empty: in
    front of the visible surface at their pixel (by ``margin_m``), or where there is no object. A jaw behind
    the visible surface would be inside the object or in its unseen shadow."""
    depth = np.asarray(depth, dtype=float)
    h, w = depth.shape
    free = np.ones(len(poses), dtype=bool)
    for side in (-1.0, 1.0):
        tip = poses[:, :3, 3] + side * half_opening_m * poses[:, :3, 1] + reach_m * poses[:, :3, 2]
        z = np.maximum(tip[:, 2], 1e-6)
        u = np.rint(camera.fx * tip[:, 0] / z + camera.cx).astype(int)
        v = np.rint(camera.fy * tip[:, 1] / z + camera.cy).astype(int)
        inside = (u >= 0) & (u < w) & (v >= 0) & (v < h)
        seen = depth[clamp_index(v, h), clamp_index(u, w)]
        free &= ~inside | (seen <= 0) | (tip[:, 2] < seen - margin_m)
    return free


def _drop(depth: np.ndarray, u: np.ndarray, v: np.ndarray, out: np.ndarray, config: SliceConfig
          ) -> np.ndarray:
    """(n,) bool: the contacts at pixels ``(u, v)`` (n,) are on walls: within ``config.clearance_px`` + 1
    pixels along ``out`` (n, 2) (away from the part), the visible depth falls by at least
    ``config.min_drop_m`` below the contact's or the object ends (no depth). Where the slice's edge is only
    where a smooth surface crosses the slice's depth (the near side of a can seen from its side), the real
    surface at the contact is inclined to the approach and the jaws would not meet it square."""
    h, w = depth.shape
    here = depth[v, u]
    drop = np.zeros(len(u), dtype=bool)
    for k in range(1, int(np.ceil(config.clearance_px)) + 2):
        ui = np.rint(u + k * out[:, 0]).astype(int)
        vi = np.rint(v + k * out[:, 1]).astype(int)
        inside = (ui >= 0) & (ui < w) & (vi >= 0) & (vi < h)
        d = depth[clamp_index(vi, h), clamp_index(ui, w)]
        drop |= ~inside | (d <= 0) | (d - here >= config.min_drop_m)
    return drop


def _points(u: np.ndarray, v: np.ndarray, d: np.ndarray, camera) -> np.ndarray:
    """Points (n, 3) m of pixels ``(u, v)`` at depths ``d`` (n,)."""
    return np.column_stack([(u - camera.cx) * d / camera.fx, (v - camera.cy) * d / camera.fy, d])


def _poses(centre: np.ndarray, closing: np.ndarray, z: float) -> np.ndarray:
    """GCP poses (n, 4, 4) at ``centre`` (n, 2) m (x, y) and depth ``z`` m, approach +z, jaws closing
    along the unit directions ``closing`` (n, 2) of the x-y plane."""
    y = np.column_stack([closing, np.zeros(len(closing))])
    zaxis = np.broadcast_to([0.0, 0.0, 1.0], y.shape)
    x = np.cross(y, zaxis)
    p = np.column_stack([centre, np.full(len(centre), z)])
    return make_pose(np.stack([x, y, zaxis], axis=2), p)

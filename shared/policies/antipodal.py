"""An analytic grasp score on the depth image: antipodal contacts on the object's silhouette.

For a parallel gripper approaching along the camera's viewing direction, the jaws meet the object where its
silhouette is: the outline of the object's projection, formed by the surface parts whose normals are
perpendicular to the viewing ray. Those are exactly the contacts a jaw closing in the image plane touches,
and their outward normals are the outline's 2-D normals. A grasp holds (force closure with friction
coefficient ``mu``) when both contacts' normals lie within the friction cone of the closing direction
(Nguyen's antipodal condition), the object between the jaws is narrower than the opening, and the GCP
sits at the depth where the outline is.

:class:`SilhouetteScorer` scores GCP poses ``T`` (4, 4) in the network camera frame (metres):

* the closing line: the GCP's pixel and the image direction of the closing axis (GCP y), sampled over the
  jaws' opening on ``lines`` parallel lines across the pad width;
* the outermost object pixels on each side are the contacts; their outward outline normals come from the
  gradient of the smoothed object mask;
* score (degrees): the smaller friction-cone margin of the two contacts, minus ``depth_weight`` degrees per
  centimetre between the GCP depth and the contacts' depth, minus ``tilt_weight`` per degree of approach
  tilt away from the viewing ray; ``-inf`` when the object fills the opening, misses the line, or the
  approach is tilted more than ``max_tilt_deg``.

``SilhouetteScorer.bind(depth)`` computes the outline once for the several sets of poses a request scores
on one image (on the object's bounding box: the same values as on the whole image).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shared.policies.slices import clamp_index, slice_mask, slice_outline


@dataclass(frozen=True)
class SilhouetteConfig:
    """Scorer settings: ``mu`` friction, ``aperture_m`` jaw opening, ``pad_half_width_m`` (across the
    closing line), ``lines`` sampled across the pad, ``clearance_px`` free pixels the jaws need outside the
    contacts, ``mask_sigma_px`` smoothing of the mask for normals, ``depth_offset_m`` GCP behind the
    contacts' depth, and the penalty weights. With ``slice_tip_m`` (slice mode) a pose is scored against
    the object's slice in front of its finger tips (:mod:`shared.policies.slices`: the pixels nearer than
    its GCP depth plus ``slice_tip_m``, in steps of ``slice_step_m``) instead of the whole object, so that
    jaws closing on a part (a rim, a handle) score as such."""

    mu: float = 0.35
    aperture_m: float = 0.08
    pad_half_width_m: float = 0.008
    lines: int = 3
    clearance_px: float = 2.0
    mask_sigma_px: float = 2.0
    depth_offset_m: float = 0.005
    depth_weight: float = 4.0
    tilt_weight: float = 0.5
    max_tilt_deg: float = 30.0
    slice_tip_m: float | None = None
    slice_step_m: float = 0.002


class SilhouetteScorer:
    """:class:`shared.policies.ranking.Scorer` from the outline of the object in the network input."""

    def __init__(self, camera, config: SilhouetteConfig = SilhouetteConfig()):
        self.camera, self.config = camera, config

    def _outline(self, depth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Object mask (H, W) bool and outward outline normals (H, W, 2) ``(du, dv)`` (unit where defined),
        :func:`shared.policies.slices.slice_outline` (computed on the object's bounding box)."""
        mask = depth > 0
        return mask, slice_outline(mask, self.config.mask_sigma_px)

    def bind(self, depth: np.ndarray):
        """``poses (N, 4, 4) -> scores (N,)`` on ``depth`` (H, W) m, its outline computed once (a request
        scores several sets of poses on one image); in slice mode each slice's outline once."""
        depth = np.asarray(depth)
        if self.config.slice_tip_m is None:
            mask, normals = self._outline(depth)
            return lambda poses: self._score(depth, mask, normals, poses)
        slices: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        return lambda poses: self._slice_scores(depth, slices, poses)

    def _slice_scores(self, depth: np.ndarray, slices: dict[int, tuple[np.ndarray, np.ndarray]],
                      poses: np.ndarray) -> np.ndarray:
        """Scores (N,) in slice mode: each pose against the slice in front of its finger tips (its GCP
        depth plus ``slice_tip_m``, rounded to ``slice_step_m``); ``slices`` keeps the outlines made."""
        cfg = self.config
        P = np.asarray(poses, dtype=float)
        out = np.zeros(len(P))
        if not len(P):
            return out
        assert cfg.slice_tip_m is not None
        keys = np.rint((P[:, 2, 3] + cfg.slice_tip_m) / cfg.slice_step_m).astype(int)
        for key in np.unique(keys):
            if key not in slices:
                level = slice_mask(depth, key * cfg.slice_step_m)
                slices[key] = (level, slice_outline(level, cfg.mask_sigma_px))
            rows = keys == key
            mask, normals = slices[key]
            out[rows] = self._score(depth, mask, normals, P[rows])
        return out

    def score(self, depth: np.ndarray, poses: np.ndarray) -> np.ndarray:
        """Scores (N,) (degrees, higher is better) of GCP poses (N, 4, 4) on ``depth`` (H, W) m."""
        return self.bind(depth)(poses)

    def _score(self, depth: np.ndarray, mask: np.ndarray, normals: np.ndarray, poses: np.ndarray
               ) -> np.ndarray:
        cfg, cam = self.config, self.camera
        h, w = mask.shape
        P = np.asarray(poses, dtype=float)
        if not len(P):
            return np.zeros(0)
        p, y_axis, z_axis = P[:, :3, 3], P[:, :3, 1], P[:, :3, 2]
        z = np.maximum(p[:, 2], 1e-3)
        uv0 = np.stack([cam.fx * p[:, 0] / z + cam.cx, cam.fy * p[:, 1] / z + cam.cy], axis=1)
        q = p + 0.01 * y_axis
        uv1 = np.stack([cam.fx * q[:, 0] / np.maximum(q[:, 2], 1e-3) + cam.cx,
                        cam.fy * q[:, 1] / np.maximum(q[:, 2], 1e-3) + cam.cy], axis=1)
        e = uv1 - uv0
        e /= np.maximum(np.linalg.norm(e, axis=1, keepdims=True), 1e-9)
        perp = np.stack([-e[:, 1], e[:, 0]], axis=1)
        half = cfg.aperture_m / 2 * cam.fx / z  # pixels from the GCP to an open jaw
        steps = np.linspace(-1.0, 1.0, 2 * int(np.ceil(half.max())) + 1)
        across = np.linspace(-1.0, 1.0, cfg.lines) if cfg.lines > 1 else np.zeros(1)
        offsets = (cfg.pad_half_width_m * cam.fx / z)[:, None] * across[None]  # (N, L)
        s = half[:, None] * steps[None]  # (N, S) pixels along the closing line
        # pixel coordinates (N, L, S) of the samples, u and v computed apart (same arithmetic as one array)
        u = (uv0[:, 0, None, None] + s[:, None, :] * e[:, 0, None, None]
             + offsets[:, :, None] * perp[:, 0, None, None])
        v = (uv0[:, 1, None, None] + s[:, None, :] * e[:, 1, None, None]
             + offsets[:, :, None] * perp[:, 1, None, None])
        ui = clamp_index(np.rint(u).astype(int), w)
        vi = clamp_index(np.rint(v).astype(int), h)
        # mask[vi, ui] (in range after the clip) as one gather by flat index: the same, in a third the time
        inside = np.ravel(mask).take(vi * w + ui) & (u >= 0) & (u <= w - 1) & (v >= 0) & (v <= h - 1)
        return self._scores(depth, normals, inside, s, ui, vi, e, z, z_axis, half)

    def _scores(self, depth, normals, inside, s, ui, vi, e, z, z_axis, half) -> np.ndarray:
        """Cone margins of the outermost object pixels on each side (see :meth:`score`)."""
        cfg = self.config
        n = inside.shape[0]
        rows = np.arange(n)
        any_in, k_plus, s_plus, k_minus, s_minus = _outermost(inside, s)
        clear = cfg.clearance_px
        fits = (s_plus < half - clear) & (s_minus > -half + clear)
        u_flat, v_flat = ui.reshape(n, -1), vi.reshape(n, -1)
        up, vp = u_flat[rows, k_plus], v_flat[rows, k_plus]
        um, vm = u_flat[rows, k_minus], v_flat[rows, k_minus]
        cone = np.degrees(np.arctan(cfg.mu))
        ang_p = np.degrees(np.arccos(np.clip(np.einsum("ni,ni->n", normals[vp, up], e), -1, 1)))
        ang_m = np.degrees(np.arccos(np.clip(np.einsum("ni,ni->n", normals[vm, um], -e), -1, 1)))
        margin = cone - np.maximum(ang_p, ang_m)
        contact_z = 0.5 * (depth[vp, up] + depth[vm, um]) + cfg.depth_offset_m
        tilt = np.degrees(np.arccos(np.clip(np.abs(z_axis[:, 2]), -1, 1)))
        score = margin - cfg.depth_weight * np.abs(z - contact_z) * 100.0 - cfg.tilt_weight * tilt
        ok = any_in & fits & (tilt <= cfg.max_tilt_deg)
        return np.where(ok, score, -np.inf)


def _outermost(inside: np.ndarray, s: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The outermost object samples on each side of the closing lines: ``(any_in, k_plus, s_plus, k_minus,
    s_minus)``, ``k`` the flat index into ``inside``'s (lines x steps) of the sample with the largest
    (smallest) ``s`` among the samples inside the object (the first line on a tie), ``s_plus`` (``s_minus``)
    that ``s``; ``k = 0`` and ``s = -inf`` (``+inf``) where no sample is inside.

    ``inside`` (N, L, S) bool, ``s`` (N, S) pixels along the line. ``s`` increases along S in every row
    (a positive half opening times increasing steps), so the largest inside ``s`` is at the last step with
    an inside sample on some line: found on the (N, S) "any line" mask, the same indices and values as
    the masked argmax over all (L x S) samples, which runs where ``s`` is not finite and increasing."""
    n, lines, steps = inside.shape
    rows = np.arange(n)
    if not (np.isfinite(s).all() and (np.diff(s, axis=1) > 0).all()):
        flat = inside.reshape(n, lines * steps)
        s_all = np.broadcast_to(s[:, None, :], inside.shape).reshape(n, -1)
        masked = np.where(flat, s_all, -np.inf)
        k_plus = np.argmax(masked, axis=1)
        s_plus = masked[rows, k_plus]
        masked = np.where(flat, s_all, np.inf)
        k_minus = np.argmin(masked, axis=1)
        return np.asarray(np.any(inside, axis=(1, 2))), k_plus, s_plus, k_minus, masked[rows, k_minus]
    col = np.asarray(np.any(inside, axis=1))  # (N, S): some line has an object sample at this step
    any_in = np.asarray(np.any(col, axis=1))
    j_plus = steps - 1 - np.argmax(col[:, ::-1], axis=1)
    j_minus = np.argmax(col, axis=1)
    k_plus = np.where(any_in, np.argmax(inside[rows, :, j_plus], axis=1) * steps + j_plus, 0)
    k_minus = np.where(any_in, np.argmax(inside[rows, :, j_minus], axis=1) * steps + j_minus, 0)
    s_plus = np.where(any_in, s[rows, j_plus], -np.inf)
    s_minus = np.where(any_in, s[rows, j_minus], np.inf)
    return any_in, k_plus, s_plus, k_minus, s_minus

"""Candidate grasp poses around seed grasps, for ranking by a grasp-quality scorer.

All poses are GCP poses ``T_cam_gcp`` (4, 4) in one camera optical frame (metres). A candidate is a seed
pose varied by four parameters, each in the seed's GCP frame:

* ``psi`` (rad): rotation about the approach axis (GCP z); for a parallel gripper psi and psi + pi are the
  same grasp, so grids span [0, pi);
* ``tilt`` (rad) and ``azimuth`` (rad): the approach axis is tilted by ``tilt`` about the in-plane axis
  ``(cos azimuth, sin azimuth, 0)`` of the (psi-rotated) GCP frame, about the GCP point;
* ``depth`` (m): the GCP moves by ``depth`` along the new approach axis (positive: deeper);
* ``lateral`` (m, 2): the GCP moves by ``lateral[0]`` along the new GCP x and ``lateral[1]`` along GCP y.

:func:`grid_params` is the fixed grid used at inference (deterministic); :func:`random_params` draws the
same kinds of variation for training labels.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from shared.errors import InvalidInput

PARAM_FIELDS = ("psi", "tilt", "azimuth", "depth", "lateral_x", "lateral_y")


@dataclass(frozen=True)
class CandidateGrid:
    """The inference grid: ``psi_steps`` angles over [0, pi), ``tilts_deg`` x ``azimuths`` approach tilts
    (plus the untilted approach), ``depths_m`` offsets along the approach. Force closure is sharp in psi
    (jaws 30 degrees off a box's faces never hold: the friction cone is 19 degrees), hence the fine step."""

    psi_steps: int = 24
    tilts_deg: tuple[float, ...] = (20.0,)
    azimuths: int = 4
    depths_m: tuple[float, ...] = (-0.005, 0.005, 0.015)

    def __post_init__(self) -> None:
        if self.psi_steps < 1 or self.azimuths < 1 or not self.depths_m:
            raise InvalidInput("a candidate grid needs at least one psi step, azimuth and depth")


@dataclass(frozen=True)
class CandidateSampling:
    """Random variation for training labels. psi: with ``p_psi_near`` normal about the seed's (or, with
    ``p_major``, the perpendicular) axis with ``psi_sigma_deg``, else uniform; ``p_untilted`` of draws keep
    the seed's approach, the others tilt uniformly up to ``max_tilt_deg``; depth uniform in
    ``depth_range_m``; lateral normal with ``lateral_sigma_m``."""

    p_psi_near: float = 0.6
    p_major: float = 0.3
    psi_sigma_deg: float = 8.0
    p_untilted: float = 0.4
    max_tilt_deg: float = 35.0
    depth_range_m: tuple[float, float] = (-0.01, 0.025)
    lateral_sigma_m: float = 0.003


def grid_params(grid: CandidateGrid = CandidateGrid()) -> np.ndarray:
    """(n, 6) candidate parameters (``PARAM_FIELDS``) of ``grid``; the first row is the seed itself."""
    psi = np.arange(grid.psi_steps) * (np.pi / grid.psi_steps)
    tilts = [(0.0, 0.0)] + [(np.deg2rad(t), a * 2 * np.pi / grid.azimuths)
                            for t in grid.tilts_deg for a in range(grid.azimuths)]
    rows = [(p, t, a, d, 0.0, 0.0) for d in grid.depths_m for (t, a) in tilts for p in psi]
    rows.sort(key=lambda r: (r[1] != 0.0, abs(r[3]), r[0] != 0.0))
    return np.asarray(rows, dtype=float)


def random_params(n: int, rng: np.random.Generator, sampling: CandidateSampling = CandidateSampling()
                  ) -> np.ndarray:
    """(n, 6) random candidate parameters (``PARAM_FIELDS``), see :class:`CandidateSampling`."""
    near = rng.normal(0.0, np.deg2rad(sampling.psi_sigma_deg), n) + np.where(
        rng.random(n) < sampling.p_major, np.pi / 2, 0.0)
    psi = np.where(rng.random(n) < sampling.p_psi_near, near, rng.uniform(0.0, np.pi, n))
    tilt = np.where(rng.random(n) < sampling.p_untilted, 0.0,
                    rng.uniform(0.0, np.deg2rad(sampling.max_tilt_deg), n))
    azimuth = rng.uniform(0.0, 2 * np.pi, n)
    depth = rng.uniform(*sampling.depth_range_m, n)
    lateral = rng.normal(0.0, sampling.lateral_sigma_m, (n, 2))
    return np.column_stack([psi, tilt, azimuth, depth, lateral])


def param_rotations(params: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The rotations (n, 3, 3) about the approach (``psi``) and of the tilt of parameters (n, 6)
    (``PARAM_FIELDS``): they depend on the parameters only, so a fixed grid computes them once."""
    params = np.atleast_2d(np.asarray(params, dtype=float))
    psi, tilt, azimuth = params[:, 0], params[:, 1], params[:, 2]
    R_psi = Rotation.from_euler("z", psi[:, None]).as_matrix().reshape(-1, 3, 3)
    axis = np.column_stack([np.cos(azimuth), np.sin(azimuth), np.zeros_like(azimuth)])
    R_tilt = Rotation.from_rotvec(axis * tilt[:, None]).as_matrix().reshape(-1, 3, 3)
    return R_psi, R_tilt


def apply_params(T_seed: np.ndarray, params: np.ndarray,
                 rotations: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """Candidates (n, 4, 4) from one seed ``T_seed`` (4, 4) and parameters (n, 6) (``PARAM_FIELDS``);
    ``rotations``: :func:`param_rotations` of ``params`` when already computed."""
    T_seed = np.asarray(T_seed, dtype=float)
    params = np.atleast_2d(np.asarray(params, dtype=float))
    if T_seed.shape != (4, 4) or params.shape[1] != 6:
        raise InvalidInput(f"apply_params takes a (4, 4) seed and (n, 6) parameters, got {T_seed.shape}, "
                           f"{params.shape}")
    R_psi, R_tilt = param_rotations(params) if rotations is None else rotations
    if len(R_psi) != len(params) or len(R_tilt) != len(params):
        raise InvalidInput(f"{len(R_psi)} rotations for {len(params)} candidate parameters")
    depth = params[:, 3]
    R = np.einsum("ij,njk,nkl->nil", T_seed[:3, :3], R_psi, R_tilt)
    offset = (R[:, :, 2] * depth[:, None] + R[:, :, 0] * params[:, 4:5] + R[:, :, 1] * params[:, 5:6])
    out = np.tile(np.eye(4), (len(params), 1, 1))
    out[:, :3, :3] = R
    out[:, :3, 3] = T_seed[:3, 3] + offset
    return out


def candidates_from_seeds(seeds: np.ndarray, params: np.ndarray,
                          rotations: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """Candidates (s * n, 4, 4): every seed (s, 4, 4) varied by every row of ``params`` (n, 6)
    (``rotations``: their :func:`param_rotations`, when already computed)."""
    seeds = np.asarray(seeds, dtype=float).reshape(-1, 4, 4)
    rotations = param_rotations(params) if rotations is None else rotations
    return np.concatenate([apply_params(T, params, rotations) for T in seeds], axis=0)

"""The frozen description of a dataset: everything that determines its bytes."""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator

from shared.errors import InvalidInput
from shared.geometry.camera import CameraIntrinsics
from shared.geometry.pose import as_rigid
from shared.rendering.noise import KINECT_NOISE, NoiseConfig
from shared.rendering.poses import PoseSamplerConfig, TableConfig
from shared.samples.selection import OMEGA, THETA, default_phi


class CameraSpec(BaseModel):
    """Pinhole intrinsics (pixels), mirrored from :class:`CameraIntrinsics` for JSON round trips."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    width: int = 200
    height: int = 200
    fx: float = CameraIntrinsics().fx
    fy: float = CameraIntrinsics().fy
    cx: float = CameraIntrinsics().cx
    cy: float = CameraIntrinsics().cy

    def intrinsics(self) -> CameraIntrinsics:
        return CameraIntrinsics(self.width, self.height, self.fx, self.fy, self.cx, self.cy)

    @classmethod
    def from_intrinsics(cls, cam: CameraIntrinsics) -> CameraSpec:
        return cls(**cam.to_dict())


class DatasetSpec(BaseModel):
    """A dataset: objects x samples_per_object samples, labelled against Phi; bit-reproducible from ``seed``.

    Sample ``i`` shows object ``i // samples_per_object`` (object-major order; the training loader shuffles).
    ``phi`` is ``T_cam_phi`` (4, 4) nested lists, metres; the default is
    :func:`shared.samples.selection.default_phi` (0.42 m on the optical axis, axes aligned with the camera).
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    objects: str = Field(description="set name, glob, split, folder or comma list of ids/names")
    samples_per_object: int = Field(gt=0)
    hand: str = "panda"
    planner: str = "approach"
    planner_config: dict[str, Any] = Field(default_factory=dict)
    grasps_per_object: int = Field(250, gt=0)
    seed: int = Field(0, ge=0)
    shard_size: int = Field(512, gt=0, le=65536)
    camera: CameraSpec = CameraSpec()
    pose: PoseSamplerConfig = PoseSamplerConfig()
    noise: NoiseConfig = NoiseConfig()
    table: TableConfig = TableConfig()
    phi: list[list[float]] = Field(default_factory=lambda: default_phi().tolist())
    theta: float = Field(THETA, gt=0)
    omega: float = Field(OMEGA, gt=0)
    k_best: int = Field(1, ge=1, le=64)
    renderer: Literal["pybullet", "raycast"] = "pybullet"

    @field_validator("phi")
    @classmethod
    def _check_phi(cls, v: list[list[float]]) -> list[list[float]]:
        as_rigid(v, "phi")  # np.allclose's tolerances on R^T R and on the last row
        return v

    def phi_matrix(self) -> np.ndarray:
        """``T_cam_phi`` (4, 4) float."""
        return np.asarray(self.phi, dtype=float)

    def to_json_dict(self) -> dict[str, Any]:
        return self.model_dump(mode="json")

    @classmethod
    def from_json_dict(cls, data: dict[str, Any]) -> DatasetSpec:
        return cls.model_validate(data)


def shard_seed_sequence(seed: int, shard_index: int) -> np.random.SeedSequence:
    """The random stream of shard ``shard_index``: derived from the dataset seed and the shard index only."""
    return np.random.SeedSequence(entropy=int(seed), spawn_key=(int(shard_index),))





#: the ``--noise`` preset of ``depthgrasp generate`` and ``POST /datasets``: Kinect-like axial noise, 1 mm
#: steps, 1 % dropout, 30 % edge dropout
NOISE_PRESET = KINECT_NOISE.model_dump()


def spec_from_options(objects: str, samples_per_object: int, hand: str = "panda", planner: str = "approach",
                      grasps_per_object: int = 250, seed: int = 0, shard_size: int = 512,
                      renderer: str = "pybullet", distance: float = 0.42, distance_range: float = 0.05,
                      k_best: int = 1, noise: bool = False, table: bool = False,
                      camera: dict | None = None, phi: list[list[float]] | None = None,
                      theta: float | None = None, omega: float | None = None) -> DatasetSpec:
    """The :class:`DatasetSpec` of the CLI/API options (their defaults are the CLI's); ``InvalidInput``."""
    from pydantic import ValidationError

    extra: dict[str, Any] = {}
    if camera is not None:
        extra["camera"] = camera
    if phi is not None:
        extra["phi"] = phi
    if theta is not None:
        extra["theta"] = theta
    if omega is not None:
        extra["omega"] = omega
    try:
        return DatasetSpec(
            objects=objects, samples_per_object=samples_per_object, hand=hand, planner=planner,
            grasps_per_object=grasps_per_object, seed=seed, shard_size=shard_size, renderer=renderer,
            pose=PoseSamplerConfig(distance=distance, distance_range=distance_range), k_best=k_best,
            noise=KINECT_NOISE if noise else NoiseConfig(), table=TableConfig(enabled=table),
            **extra,
        )
    except (ValidationError, ValueError) as exc:
        raise InvalidInput(f"invalid dataset settings: {exc}") from None
__all__ = ["CameraSpec", "DatasetSpec", "NOISE_PRESET", "shard_seed_sequence", "spec_from_options"]

"""Typed, frozen configuration of one training run."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from shared.errors import invalid_input
from shared.rendering.noise import KINECT_NOISE, NoiseConfig


class AugmentConfig(BaseModel):
    """Depth-noise augmentation of training samples (never of validation ones).

    ``probability``: chance that a sample is augmented; ``sensor``: the sensor noise
    model of ``shared.rendering.noise`` (default: Kinect axial noise, 1 mm steps,
    1 % dropout, 30 % edge dropout, as ``depthgrasp generate --noise``).
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    probability: float = Field(0.5, ge=0.0, le=1.0)
    sensor: NoiseConfig = KINECT_NOISE


class TrainConfig(BaseModel):
    """One training run. Every field is saved with every checkpoint and model record.

    ``data``: sample-store URLs (local paths or ``s3://``). ``out``: the model
    registry root (folder or URL; None = ``DEPTHGRASP_HOME/models``). ``model_id``:
    the run's id (None = generated). ``resume``: continue the run ``model_id`` (or
    the newest unfinished run in ``out``) from its last checkpoint.

    Targets (issue 10): ``position`` "camera" (the paper's: the grasp centre in the camera frame) or
    "centroid" (x and y relative to the centroid of the object's back-projected points,
    :mod:`shared.inference.anchor`); ``jaw_symmetric``: the rotation term takes the nearer of the label
    and its jaw flip (a parallel gripper's two equal grasps; needs ``rotation="6d"``).
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    data: tuple[str, ...]
    arch: Literal["paper", "lite"] = "lite"
    net_kwargs: dict[str, Any] = Field(default_factory=dict)
    rotation: Literal["rpy", "6d"] = "rpy"
    position: Literal["camera", "centroid"] = "camera"
    jaw_symmetric: bool = False
    epochs: int = Field(10, gt=0)
    batch_size: int = Field(128, gt=0)
    lr: float = Field(1e-3, gt=0.0)
    weight_decay: float = Field(0.0, ge=0.0)
    lr_schedule: Literal["constant", "cosine"] = "cosine"
    wrap_angles: bool = False
    theta: float = Field(0.02, gt=0.0)
    omega: float = Field(3.141592653589793 / 16, gt=0.0)
    val_fraction: float = Field(0.2, ge=0.0, lt=1.0)
    split_seed: int = 0
    seed: int = 0
    device: Literal["auto", "cpu", "cuda"] = "auto"
    workers: int = Field(0, ge=0)
    threads: int | None = Field(None, gt=0)
    shuffle_shards: int = Field(16, gt=0)
    noise: AugmentConfig | None = None
    init_output_bias: bool = True
    out: str | None = None
    model_id: str | None = None
    resume: bool = False
    log_every: int = Field(10, gt=0)
    max_steps_per_epoch: int | None = Field(None, gt=0)

    @field_validator("data", mode="before")
    @classmethod
    def _split_urls(cls, v: Any) -> Any:
        if isinstance(v, str):
            v = [u.strip() for u in v.split(",")]
        if not v or any(not str(u).strip() for u in v):
            raise ValueError("at least one non-empty store URL is needed")
        return tuple(str(u).strip() for u in v)

    @model_validator(mode="after")
    def _check_symmetric(self) -> TrainConfig:
        if self.jaw_symmetric and self.rotation != "6d":
            raise ValueError("jaw_symmetric needs rotation='6d' (the geodesic rotation loss)")
        return self

    @field_validator("model_id")
    @classmethod
    def _check_id(cls, v: str | None) -> str | None:
        if v is not None and (not v or any(c in v for c in "/\\ ") or v.startswith(".")):
            raise ValueError(f"model id {v!r} must be a plain name (no slashes, spaces or leading dot)")
        return v

    @classmethod
    def build(cls, **kw: Any) -> TrainConfig:
        """Validate ``kw`` into a config; bad values raise :class:`shared.errors.InvalidInput`."""
        try:
            return cls(**kw)
        except ValidationError as exc:
            raise invalid_input(exc, "bad training config: ", where="config") from None

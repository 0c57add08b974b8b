"""Public JSON schemas of the API (responses)."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from shared.inference.pipeline import RPY_CONVENTION_TEXT


class _Public(BaseModel):
    model_config = ConfigDict(frozen=True)


class PosePublic(_Public):
    """A pose in the upload camera's optical frame (x right, y down, z forward), metres and radians."""

    frame: str = Field(description="the frame the pose is expressed in")
    position: list[float] = Field(min_length=3, max_length=3, description="GCP origin (x, y, z), metres")
    quaternion_xyzw: list[float] = Field(min_length=4, max_length=4, description="unit quaternion, w >= 0")
    rpy: list[float] = Field(min_length=3, max_length=3, description="radians, see rpy_convention")
    rpy_convention: Literal["extrinsic-xyz"] = Field(description=RPY_CONVENTION_TEXT)
    matrix: list[list[float]] = Field(description="4 x 4 homogeneous T_cam_gcp, row-major")


class AvppPublic(_Public):
    """Approach Vector Post-Processing outcome."""

    applied: bool = Field(description="the network's pose collided with the depth points and was moved back")
    shift_m: float = Field(description="distance moved along the GCP's -Z axis, metres")
    method: Literal["exact", "iterative"]
    collision_free: bool = Field(description="open hand free of the depth primitives")
    iterations: int = Field(description="steps taken by the iterative method (0 for exact)")


class CameraPublic(_Public):
    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float


class GraspPublic(_Public):
    """One grasp for the uploaded depth image."""

    pose: PosePublic = Field(description="the grasp to execute (after AVPP)")
    network_pose: PosePublic = Field(description="the network's grasp before AVPP")
    hand: str
    model: str = Field(description="id of the model that produced the grasp")
    avpp: AvppPublic
    z_compensation_m: float = Field(description="Z-Compensation shift added back to the grasp's z, metres")
    camera: CameraPublic
    object_pixels: int = Field(description="depth pixels kept by segmentation")
    timings_ms: dict[str, float] = Field(description="milliseconds per pipeline stage, and total")
    visualization_png_base64: str | None = Field(None, description="PNG, with visualize=true")


class ErrorDetail(_Public):
    code: str
    message: str


class ErrorPublic(_Public):
    """Every error response."""

    error: ErrorDetail


class HealthPublic(_Public):
    status: Literal["ok"]


class ReadyPublic(_Public):
    status: Literal["ready"]
    model: str | None
    checks: dict[str, str]

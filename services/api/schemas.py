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
    obstacles: list[str] = Field(default_factory=list, description=(
        "what the open hand was kept free of: the object's depth points, and the support plane when one "
        "was found or given"))
    limited_by: str | None = Field(None, description="the obstacle that set the shift (null: no shift)")
    table_clearance_m: float | None = Field(None, description=(
        "lowest point of the open hand above the support plane after the shift, metres"))
    approach_tilt_deg: float | None = Field(None, description=(
        "degrees the approach axis was turned towards straight down so that the hand clears the support "
        "plane near the object (null: no plane; 0: not turned)"))
    reason: str | None = Field(None, description="why no collision-free shift exists (never on a 200)")


class CameraPublic(_Public):
    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float


class PlanePublic(_Public):
    """The support plane ``normal . p + offset_m = 0``, camera optical frame (normal towards the camera)."""

    normal: list[float] = Field(min_length=3, max_length=3)
    offset_m: float = Field(description="height of the optical centre above the plane, metres")
    source: Literal["fitted", "request"] = Field(description="RANSAC fit, or the request's table")
    inlier_pixels: int
    area_m2: float = Field(description="surface seen on the plane, m^2 (0 for a given table)")
    tilt_deg: float = Field(description="angle between the optical axis and straight down, degrees")


class SegmentationPublic(_Public):
    """What segmentation kept: the object cluster, and the plane removed under it."""

    plane: PlanePublic | None
    planes_removed: int
    object_pixels: int
    image_fraction: float = Field(description="object pixels / image pixels")
    border_fraction: float = Field(description="image border pixels on the object / border pixels")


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
    segmentation: SegmentationPublic | None = None
    warnings: list[str] = Field(default_factory=list, description="borderline segmentation or grasp")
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

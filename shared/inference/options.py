"""The options of a grasp request: one pydantic model for ``POST /grasp``'s form, ``depthgrasp predict``
and the library (:class:`GraspOptions`). Field descriptions here are the API's and the CLI's help."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Annotated, Literal, cast

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from shared.avpp import AvppConfig
from shared.errors import InvalidInput, invalid_input
from shared.geometry.camera import CameraIntrinsics
from shared.inference.depth_io import DEFAULT_DEPTH_SCALE
from shared.inference.intrinsics import intrinsics_for_image, parse_numbers
from shared.inference.scene import ObjectPick
from shared.inference.segmentation import TableSpec

Num = Annotated[float | None, Field(allow_inf_nan=False)]
Numbers = str | None


class GraspOptions(BaseModel):
    """Everything about a grasp request except the depth bytes (and an optional camera file).

    Number lists (``K``, ``table_transform``, ``roi``, ``seed_pixel``) are strings of numbers (JSON list,
    comma or space separated); sequences are accepted from Python too. Empty strings mean "not given".
    """

    model_config = ConfigDict(frozen=True, extra="ignore")

    fx: Num = Field(None, description="focal length x, pixels")
    fy: Num = Field(None, description="focal length y, pixels")
    cx: Num = Field(None, description="principal point x, pixels")
    cy: Num = Field(None, description="principal point y, pixels")
    K: Numbers = Field(None, max_length=1000, description=(
        "9 numbers, row-major (ROS camera_info K), instead of fx, fy, cx, cy"))
    depth_scale: float = Field(DEFAULT_DEPTH_SCALE, gt=0, le=1e6, allow_inf_nan=False,
                               description="PNG units per metre (1000 = mm; TUM 5000)")
    hand: str | None = Field(None, max_length=64, description="hand name (default: the model's hand)")
    model: str | None = Field(None, max_length=128, description="model id (default: the served model)")
    table_height: float | None = Field(None, allow_inf_nan=False, ge=-100, le=100, description=(
        "table surface height in metres: along the camera's up axis (optical -y; a level camera 0.3 m above "
        "the table gives -0.3), or along Z of the table frame when table_transform is given (default 0); "
        "pixels up to 5 mm above it are removed, and no plane is fitted"))
    table_transform: Numbers = Field(None, max_length=2000, description=(
        "16 numbers, row-major T_table_cam: camera-frame points into a frame whose +Z is up (no plane fit)"))
    segment: bool = Field(True, description=(
        "segment the object: remove the support plane, keep one depth cluster (false: every valid pixel)"))
    plane_removal: bool = Field(True, description=(
        "fit and remove the support plane (table) when no table is given"))
    roi: Numbers = Field(None, max_length=200, description=(
        "u0, v0, u1, v1 pixels (end-exclusive): grasp the object with most pixels in this box"))
    seed_pixel: Numbers = Field(None, max_length=100, description="u, v pixel on the object to grasp")
    avpp_method: Literal["exact", "iterative"] = Field("exact", description="AVPP method")
    avpp_step: float = Field(0.005, gt=0, le=0.1, allow_inf_nan=False, description="iterative AVPP step, m")
    avpp_primitive: Literal["cube", "sphere"] = Field("cube", description="AVPP depth primitive")

    @field_validator("K", "table_transform", "roi", "seed_pixel", mode="before")
    @classmethod
    def _numbers_text(cls, value):
        if isinstance(value, (Sequence, np.ndarray)) and not isinstance(value, str):
            return " ".join(repr(float(x)) for x in np.asarray(value, dtype=float).ravel())
        return value

    @field_validator("K", "table_transform", "roi", "seed_pixel", "hand", "model", mode="after")
    @classmethod
    def _empty_is_none(cls, value):
        return None if isinstance(value, str) and not value.strip() else value

    @classmethod
    def build(cls, **values) -> GraspOptions:
        """Like the constructor, but a bad value raises :class:`InvalidInput` (CLI exit 2, API 422)."""
        try:
            return cls(**values)
        except ValidationError as exc:
            raise invalid_input(exc, limit=1, where="options") from None

    def pick(self) -> ObjectPick:
        """The object the request picks (:class:`ObjectPick`)."""
        roi = parse_numbers(self.roi, 4, "roi")
        seed = parse_numbers(self.seed_pixel, 2, "seed_pixel")
        for name, arr in (("roi", roi), ("seed_pixel", seed)):
            if arr is not None and not np.allclose(arr, np.round(arr)):
                raise InvalidInput(f"{name} must be whole pixels, got {arr.tolist()}")
        roi_px = None if roi is None else cast(tuple[int, int, int, int], tuple(int(round(x)) for x in roi))
        seed_px = None if seed is None else cast(tuple[int, int], tuple(int(round(x)) for x in seed))
        return ObjectPick(roi_px, seed_px)

    def intrinsics(self, width: int, height: int, camera: CameraIntrinsics | None = None) -> CameraIntrinsics:
        """The upload camera of a ``width`` x ``height`` image: ``camera`` (read from a camera file,
        :mod:`shared.inference.camera_file`) or the numbers given."""
        if camera is None:
            return intrinsics_for_image(width, height, self.fx, self.fy, self.cx, self.cy, self.K)
        if any(v is not None for v in (self.fx, self.fy, self.cx, self.cy, self.K)):
            raise InvalidInput("give a camera file or fx, fy, cx, cy / K, not both")
        if (camera.width, camera.height) != (width, height):
            raise InvalidInput(f"the camera file is for {camera.width} x {camera.height} images, the depth "
                               f"image is {width} x {height}")
        return intrinsics_for_image(width, height, camera.fx, camera.fy, camera.cx, camera.cy)

    def table(self) -> TableSpec | None:
        """The table the request gives (None: fit the support plane)."""
        T = parse_numbers(self.table_transform, 16, "table_transform")
        if T is None and self.table_height is None:
            return None
        height = 0.0 if self.table_height is None else float(self.table_height)
        return TableSpec(height=height, T_table_cam=None if T is None else T.reshape(4, 4))

    def avpp_config(self) -> AvppConfig:
        return AvppConfig(method=self.avpp_method, step=self.avpp_step, primitive=self.avpp_primitive)

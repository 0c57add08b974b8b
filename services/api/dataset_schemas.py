"""Request and response bodies of ``/datasets`` (bounds on every count, size and string)."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from shared.generation.runstate import RunView
from shared.generation.spec import CameraSpec

NAME = r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$"
OBJECT_NAME = r"^[A-Za-z0-9*?\[\]_.:-][A-Za-z0-9*?\[\]_.:/ -]{0,127}$"


class DatasetCreate(BaseModel):
    """A generation run: the options of ``depthgrasp generate``, with its defaults."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    objects: str | list[str] = Field(description="set name, glob, split, or a list of catalogue ids / names",
                                     examples=["train", ["pb-duck", "rnd-001"]])
    samples_per_object: int = Field(gt=0, le=1_000_000)
    hand: str = Field("panda", pattern=NAME, description="a hand name (GET /hands), never a path")
    planner: str = Field("approach", pattern=NAME)
    grasps_per_object: int = Field(250, gt=0, le=10_000)
    seed: int = Field(0, ge=0, le=2**32 - 1)
    shard_size: int = Field(512, gt=0, le=65_536)
    store: str | None = Field(None, max_length=1024,
                              description="store URL (s3://bucket/prefix or a folder under the store root); "
                                          "default: a new store ID.zarr under the store root")
    renderer: Literal["pybullet", "raycast"] = "pybullet"
    distance: float = Field(0.42, ge=0.05, le=5.0, description="mean object distance (m)")
    distance_range: float = Field(0.05, ge=0.0, le=1.0, description="distance +- range (m)")
    k_best: int = Field(1, ge=1, le=64)
    noise: bool = Field(False, description="Kinect-like axial noise, 1 mm steps, 1 % / 30 % edge dropout")
    table: bool = Field(False, description="render a table plane under the object")
    camera: CameraSpec | None = Field(None, description="pinhole intrinsics (default 200 x 200)")
    phi: list[list[float]] | None = Field(None, min_length=4, max_length=4, description="T_cam_phi 4 x 4")
    theta: float | None = Field(None, gt=0, le=10.0, description="penalty theta (m)")
    omega: float | None = Field(None, gt=0, le=100.0, description="penalty omega (rad)")

    def object_spec(self) -> str:
        from shared.errors import InvalidInput

        if isinstance(self.objects, str):
            if not 0 < len(self.objects) <= 4096:
                raise InvalidInput("objects: 1 to 4096 characters")
            return self.objects
        if not 0 < len(self.objects) <= 10_000:
            raise InvalidInput("objects: a list of 1 to 10,000 names")
        import re

        bad = [o for o in self.objects if not re.match(OBJECT_NAME, o) or "," in o]
        if bad:
            raise InvalidInput(f"objects: invalid names {bad[:5]}")
        return ",".join(self.objects)


class DatasetCreated(BaseModel):
    id: str
    status: str
    store: str
    location: str


class DatasetList(BaseModel):
    items: list[RunView]
    total: int
    offset: int
    limit: int


class DatasetDelete(BaseModel):
    model_config = ConfigDict(extra="forbid")

    confirm: str = Field(max_length=64, description="the run id, to confirm deleting its store")

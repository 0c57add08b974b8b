"""The contract between the API (``services``) and the Celery workers (``workers``).

Both sides import this module and never each other: the API enqueues tasks by
name with a payload validated here, the workers register tasks under the same
names. Pure pydantic; no Celery import.
"""

from __future__ import annotations

import json
from typing import Annotated

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, field_validator

# Queue names
QUEUE_PLAN = "plan"
QUEUE_GENERATE = "generate"
QUEUE_TRAIN = "train"

# Task names
TASK_PLAN_OBJECT = "depthgrasp.plan_object"
TASK_GENERATE_SHARD = "depthgrasp.generate_shard"
TASK_TRAIN = "depthgrasp.train"
# Generation runs (``shared.generation.runs``): start -> plan per object -> generate_shard -> finalize
TASK_START_RUN = "depthgrasp.start_run"
TASK_PLAN_RUN_OBJECT = "depthgrasp.plan_run_object"
TASK_FINALIZE_RUN = "depthgrasp.finalize_run"

TASK_QUEUES = {
    TASK_PLAN_OBJECT: QUEUE_PLAN,
    TASK_GENERATE_SHARD: QUEUE_GENERATE,
    TASK_TRAIN: QUEUE_TRAIN,
    TASK_START_RUN: QUEUE_PLAN,
    TASK_PLAN_RUN_OBJECT: QUEUE_PLAN,
    TASK_FINALIZE_RUN: QUEUE_PLAN,
}


RUN_ID_PATTERN = r"^[A-Za-z0-9_-]{1,64}$"
#: bounds of task payloads (a payload is validated on both sides; nothing unbounded reaches a worker)
MAX_PLANNED_GRASPS = 10_000
MAX_SEED = 2**63 - 1
MAX_SHARD_INDEX = 10_000_000
MAX_URL_LENGTH = 2048
MAX_TRAIN_CONFIG_BYTES = 64 * 1024


def _installed_hand(name: str) -> str:
    from shared.errors import DepthgraspError
    from shared.hands.registry import check_hand_name

    try:
        return check_hand_name(name)
    except DepthgraspError as exc:  # pydantic reports ValueErrors as validation errors
        raise ValueError(exc.message) from None


#: the name of an installed hand, never a path (``shared.hands.registry.check_hand_name``); use it for every
#: ``hand`` field of a payload or a request
HandName = Annotated[str, Field(max_length=64), AfterValidator(_installed_hand)]


class _Payload(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class PlanObjectPayload(_Payload):
    """Plan (and cache) the grasps of one object for one hand."""

    object_id: str = Field(min_length=1, max_length=256)
    hand: HandName = "panda"
    planner: str = Field("approach", min_length=1, max_length=64)
    count: int = Field(250, gt=0, le=MAX_PLANNED_GRASPS)
    seed: int = Field(0, ge=0, le=MAX_SEED)


class GenerateShardPayload(_Payload):
    """Write one whole shard of an already created sample store."""

    store_url: str = Field(min_length=1, max_length=MAX_URL_LENGTH)
    shard_index: int = Field(ge=0, le=MAX_SHARD_INDEX)
    run_id: str | None = Field(None, pattern=RUN_ID_PATTERN, description="the generation run it belongs to")


class TrainPayload(_Payload):
    """One training run; the fields mirror ``training.config.TrainConfig`` as a JSON dict."""

    config: dict

    @field_validator("config")
    @classmethod
    def _bounded(cls, v: dict) -> dict:
        try:
            size = len(json.dumps(v, default=str))
        except (RecursionError, ValueError):
            raise ValueError("config is nested too deeply or is not JSON") from None
        if size > MAX_TRAIN_CONFIG_BYTES:
            raise ValueError(f"config is {size} bytes of JSON, more than {MAX_TRAIN_CONFIG_BYTES}")
        return v


class RunPayload(_Payload):
    """Start or finalize one generation run (``shared.generation.runs``)."""

    run_id: str = Field(pattern=RUN_ID_PATTERN)


class RunObjectPayload(_Payload):
    """Plan object ``object_index`` of a generation run, then send its shards."""

    run_id: str = Field(pattern=RUN_ID_PATTERN)
    object_index: int = Field(ge=0, le=10_000_000)

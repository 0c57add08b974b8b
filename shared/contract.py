"""The contract between the API (``services``) and the Celery workers (``workers``).

Both sides import this module and never each other: the API enqueues tasks by
name with a payload validated here, the workers register tasks under the same
names. Pure pydantic; no Celery import.
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field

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


class _Payload(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class PlanObjectPayload(_Payload):
    """Plan (and cache) the grasps of one object for one hand."""

    object_id: str
    hand: str = "panda"
    planner: str = "approach"
    count: int = Field(250, gt=0)
    seed: int = 0


class GenerateShardPayload(_Payload):
    """Write one whole shard of an already created sample store."""

    store_url: str
    shard_index: int = Field(ge=0)
    run_id: str | None = Field(None, pattern=RUN_ID_PATTERN, description="the generation run it belongs to")


class TrainPayload(_Payload):
    """One training run; the fields mirror ``training.config.TrainConfig`` as a JSON dict."""

    config: dict


class RunPayload(_Payload):
    """Start or finalize one generation run (``shared.generation.runs``)."""

    run_id: str = Field(pattern=RUN_ID_PATTERN)


class RunObjectPayload(_Payload):
    """Plan object ``object_index`` of a generation run, then send its shards."""

    run_id: str = Field(pattern=RUN_ID_PATTERN)
    object_index: int = Field(ge=0, le=10_000_000)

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

TASK_QUEUES = {
    TASK_PLAN_OBJECT: QUEUE_PLAN,
    TASK_GENERATE_SHARD: QUEUE_GENERATE,
    TASK_TRAIN: QUEUE_TRAIN,
}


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


class TrainPayload(_Payload):
    """One training run; the fields mirror ``training.config.TrainConfig`` as a JSON dict."""

    config: dict

"""Celery tasks for planning and sample generation, named in ``shared.contract``.

Each task validates its payload and calls one library function. All are
idempotent (a completed shard is a no-op, planned grasps are cached), so
``acks_late`` redelivery after a worker died is safe.
"""

from __future__ import annotations

# the planning, render and verify stacks load with the worker, not inside its first tasks
import shared.generation.shard  # noqa: F401
import shared.grasping.cache  # noqa: F401
import shared.hands  # noqa: F401
import shared.store.verify  # noqa: F401
from shared.contract import (
    QUEUE_GENERATE,
    QUEUE_PLAN,
    TASK_GENERATE_SHARD,
    TASK_PLAN_OBJECT,
    GenerateShardPayload,
    PlanObjectPayload,
)
from workers.celery_app import app
from workers.payloads import parse_payload
from workers.run_tasks import RunTask, send
from workers.settings import get_settings, run_store


@app.task(name=TASK_GENERATE_SHARD, base=RunTask, queue=QUEUE_GENERATE)
def generate_shard_task(payload: dict) -> dict:
    """Write one whole shard of a created store; returns the shard summary.

    With a ``run_id`` the shard counts for that run (progress, redelivery cap, finalize after the last one).
    """
    p = parse_payload(GenerateShardPayload, payload)
    if p.run_id is not None:
        from shared.generation.runs import render_run_shard

        s = get_settings()
        return render_run_shard(run_store(), p.run_id, p.shard_index, send, s.max_deliveries, s.lease_s)
    from shared.generation.shard import generate_shard

    return generate_shard(p.store_url, p.shard_index).to_dict()


@app.task(name=TASK_PLAN_OBJECT, acks_late=True, queue=QUEUE_PLAN)
def plan_object_task(payload: dict) -> dict:
    """Plan (or read from the cache) the grasps of one object; returns how many there are."""
    from shared.grasping.cache import plan_object

    p = parse_payload(PlanObjectPayload, payload)
    return plan_object(p.object_id, p.hand, p.planner, p.count, p.seed)

"""Celery tasks of a generation run (``shared.generation.runs``): start, plan per object, finalize.

Each task parses its payload, calls one coordinator function with ``send`` (which enqueues the follow-up
tasks by name on their queues) and returns its small JSON summary. Transient store errors (``OSError``:
network, S3, a full disk) are retried with backoff a bounded number of times; any other error, or the last
retry, fails the run with the error and the task's name (:class:`RunTask.on_failure`).
"""

from __future__ import annotations

import logging
import time

from celery import Task
from celery.signals import task_received

from shared.contract import (
    TASK_FINALIZE_RUN,
    TASK_PLAN_RUN_OBJECT,
    TASK_QUEUES,
    TASK_START_RUN,
    RunObjectPayload,
    RunPayload,
)
from shared.errors import DepthgraspError
from workers.celery_app import app
from workers.payloads import parse_payload
from workers.settings import get_settings, run_store

_S = get_settings()
log = logging.getLogger("depthgrasp.workers")


def send(task: str, payload: dict) -> str | None:
    """Enqueue ``task`` with ``payload`` on its queue (the coordinator's ``send``); returns the task id.

    A broker that is down does not fail the task: the coordinator sends whatever the run still lacks again
    (``reconcile_run``, from the store's markers) once the broker is back.
    """
    try:
        return app.send_task(task, args=[payload], queue=TASK_QUEUES[task]).id
    except Exception as exc:
        log.warning("could not send %s %s (the coordinator will send it again): %s", task, payload, exc)
        return None


class RunTask(Task):
    """A task of a run: an error that is not retried fails the run (never a shard that was written)."""

    autoretry_for = (OSError,)
    dont_autoretry_for = (DepthgraspError,)
    max_retries = _S.task_retries
    retry_backoff = 2
    retry_backoff_max = 60
    retry_jitter = True
    acks_late = True
    time_limit = _S.task_time_limit_s

    def on_retry(self, exc, task_id, args, kwargs, einfo):
        """The retry waits its backoff (at most ``retry_backoff_max``): its lease is held meanwhile."""
        if args and isinstance(args[0], dict):
            _lease(self.name, args[0], until=time.time() + self.retry_backoff_max + _S.lease_s)

    def on_failure(self, exc, task_id, args, kwargs, einfo):
        payload = args[0] if args and isinstance(args[0], dict) else {}
        run_id = payload.get("run_id")
        if isinstance(run_id, str):
            from shared.generation.runs import task_failed

            item = payload.get("object_index", payload.get("shard_index"))
            task_failed(run_store(), run_id, self.name, exc, item)


@app.task(name=TASK_START_RUN, base=RunTask, queue=TASK_QUEUES[TASK_START_RUN], ignore_result=True)
def start_run_task(payload: dict) -> dict:
    """Prepare the run's store and send one plan task per object."""
    from shared.generation.runs import start_run

    return start_run(run_store(), parse_payload(RunPayload, payload).run_id, send, _S.lease_s)


@app.task(name=TASK_PLAN_RUN_OBJECT, base=RunTask, queue=TASK_QUEUES[TASK_PLAN_RUN_OBJECT],
          ignore_result=True)
def plan_run_object_task(payload: dict) -> dict:
    """Plan one object of a run (shared plan cache) and send the shards it completes."""
    from shared.generation.runs import plan_run_object

    p = parse_payload(RunObjectPayload, payload)
    return plan_run_object(run_store(), p.run_id, p.object_index, send, _S.max_deliveries, _S.lease_s)


@app.task(name=TASK_FINALIZE_RUN, base=RunTask, queue=TASK_QUEUES[TASK_FINALIZE_RUN], ignore_result=True)
def finalize_run_task(payload: dict) -> dict:
    """Write the planning group, finalize and verify the store, mark the run done."""
    from shared.generation.runs import finalize_run

    return finalize_run(run_store(), parse_payload(RunPayload, payload).run_id, _S.lease_s)


def _lease(task: str, payload: dict, until: float | None = None) -> None:
    from shared.generation.runs import lease_taken

    try:
        lease_taken(run_store(), task, payload, until)
    except Exception as exc:  # the run store is unreachable: the coordinator's stale timeout still holds
        log.warning("could not record the lease of %s: %s", task, exc)


@task_received.connect
def _lease_on_receipt(sender=None, request=None, **_) -> None:
    """The worker took a task off the queue: a run's task holds its lease from now (not from its body)."""
    if request is None or request.eta or not request.args or not isinstance(request.args[0], dict):
        return
    _lease(request.name, request.args[0])

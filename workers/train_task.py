"""Celery task ``depthgrasp.train`` on the ``train`` queue: one task = one training run.

Start its worker with a solo pool (CUDA and long runs)::

    celery -A workers.celery_app worker -Q train --pool solo --prefetch-multiplier 1

Thin: validates the payload and calls :func:`training.jobs.run_training_job`, reporting its progress
through the task state (``PROGRESS`` with :func:`shared.progress.as_event`'s dict as meta: ``event`` is the
stage). ``acks_late``: a run whose worker died is delivered again and resumes from its last checkpoint (its
model id derives from the Celery task id).
"""

from __future__ import annotations

from typing import Any

from shared.contract import QUEUE_TRAIN, TASK_TRAIN, TrainPayload
from shared.progress import as_event
from workers.celery_app import app
from workers.payloads import parse_payload


@app.task(name=TASK_TRAIN, bind=True, acks_late=True, queue=QUEUE_TRAIN)
def train_task(self, payload: dict) -> dict:
    """Run one training; progress events land in the task state as ``PROGRESS``."""
    from training.jobs import run_training_job

    def report(done: int, total: int, /, **info: Any) -> None:  # a shared.progress.Progress
        if info.get("stage") != "step" or info["step"] % 10 == 0:
            self.update_state(state="PROGRESS", meta=as_event(done, total, **info))

    config = parse_payload(TrainPayload, payload).config
    return run_training_job(config, report, job_id=self.request.id)

"""Celery task ``depthgrasp.train`` on the ``train`` queue: one task = one training run.

Start its worker with a solo pool (CUDA and long runs)::

    celery -A workers.celery_app worker -Q train --pool solo --prefetch-multiplier 1

Thin: validates the payload, calls ``training.train.train`` and reports its
progress events through the task state (``PROGRESS`` with the event as meta).
``acks_late``: a run whose worker died is delivered again and resumes from its
last checkpoint (the run's ``model_id`` is the payload's, or derived from the Celery task id, so a
redelivery finds it: without one the id is derived from the Celery task id), so the task is idempotent.
"""

from __future__ import annotations

from shared.contract import QUEUE_TRAIN, TASK_TRAIN, TrainPayload
from workers.celery_app import app


def run_training(payload: dict, report=None, task_id: str | None = None) -> dict:
    """Validate ``payload`` (``TrainPayload``) and run it; returns a JSON-able summary.

    A run already checkpointed under the same model id (a redelivery) is resumed.
    """
    from training.config import TrainConfig
    from training.registry import CHECKPOINT, ModelRegistry, new_model_id
    from training.train import train

    fields = dict(TrainPayload.model_validate(payload).config)
    if not fields.get("model_id"):
        arch = fields.get("arch", "lite")
        fields["model_id"] = f"{arch}-task-{task_id}" if task_id else new_model_id(arch)
    config = TrainConfig.build(**fields)
    if not config.resume and ModelRegistry(config.out).exists(config.model_id, CHECKPOINT):
        config = config.model_copy(update={"resume": True})  # redelivered after a worker died
    result = train(config, progress=report)
    return {"model_id": result.model_id, "root": result.root, "metrics": result.metrics}


@app.task(name=TASK_TRAIN, bind=True, acks_late=True, queue=QUEUE_TRAIN)
def train_task(self, payload: dict) -> dict:
    """Run one training; progress events land in the task state as ``PROGRESS``."""

    def report(event: dict) -> None:
        if event["event"] != "step" or event["step"] % 10 == 0:
            self.update_state(state="PROGRESS", meta=event)

    return run_training(payload, report, task_id=self.request.id)

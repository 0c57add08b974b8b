"""Training runs started by a queue (the ``depthgrasp.train`` Celery task): idempotent under redelivery."""

from __future__ import annotations

from typing import cast

from shared.progress import Progress
from training.config import TrainConfig
from training.registry import CHECKPOINT, ModelRegistry, new_model_id
from training.train import train


def run_training_job(fields: dict, progress: Progress | None = None, job_id: str | None = None) -> dict:
    """Run the training described by ``fields`` (``TrainConfig`` fields); a JSON-able summary.

    Without a ``model_id`` the run is named ``ARCH-task-<job_id>`` (or a fresh id without ``job_id``), so a
    job delivered again after its worker died finds its own checkpoint and resumes instead of starting over.
    """
    fields = dict(fields)
    if not fields.get("model_id"):
        arch = fields.get("arch", "lite")
        fields["model_id"] = f"{arch}-task-{job_id}" if job_id else new_model_id(arch)
    config = TrainConfig.build(**fields)
    if not config.resume and ModelRegistry(config.out).exists(cast(str, config.model_id), CHECKPOINT):
        config = config.model_copy(update={"resume": True})  # redelivered after a worker died
    result = train(config, progress=progress)
    return {"model_id": result.model_id, "root": result.root, "metrics": result.metrics}

"""The Celery application. Start a worker with::

    celery -A workers.celery_app worker -Q generate,plan --prefetch-multiplier 1
    celery -A workers.celery_app worker -Q train --pool solo
"""

from __future__ import annotations

from celery import Celery

from shared.contract import TASK_QUEUES
from workers.settings import WorkerSettings, get_settings

TASK_MODULES = ["workers.tasks", "workers.train_task"]


def create_app(settings: WorkerSettings | None = None) -> Celery:
    settings = settings or get_settings()
    app = Celery(
        "depthgrasp", broker=settings.broker_url, backend=settings.result_backend, include=TASK_MODULES
    )
    app.conf.update(
        task_acks_late=True,
        task_reject_on_worker_lost=True,
        worker_prefetch_multiplier=1,
        task_track_started=True,
        task_routes={name: {"queue": queue} for name, queue in TASK_QUEUES.items()},
        broker_transport_options={"visibility_timeout": settings.visibility_timeout_s},
        result_extended=True,
    )
    return app


app = create_app()

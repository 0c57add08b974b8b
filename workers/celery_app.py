"""The Celery application. Start a worker with ``depthgrasp worker [--queues plan,render,train]``, or::

    celery -A workers.celery_app worker -Q generate,plan --prefetch-multiplier 1
    celery -A workers.celery_app worker -Q train --pool solo

Broker from ``DEPTHGRASP_BROKER_URL`` (none: the embedded filesystem transport under ``DEPTHGRASP_HOME``,
see :mod:`shared.generation.settings`). Delivery: ``acks_late`` + ``reject_on_worker_lost`` (a task whose
worker died is delivered again), prefetch 1, Redis ``visibility_timeout`` from the longest task (not the
6-hour default); the run coordinator caps redeliveries and resends lost tasks.
"""

from __future__ import annotations

from celery import Celery

from shared.contract import TASK_QUEUES
from workers.settings import WorkerSettings, get_settings

TASK_MODULES = ["workers.tasks", "workers.train_task", "workers.run_tasks"]


def create_app(settings: WorkerSettings | None = None) -> Celery:
    settings = settings or get_settings()
    app = Celery("depthgrasp", broker=settings.broker(), backend=settings.backend(), include=TASK_MODULES)
    app.conf.update(
        task_acks_late=True,
        task_reject_on_worker_lost=True,
        worker_prefetch_multiplier=1,
        task_track_started=True,
        task_routes={name: {"queue": queue} for name, queue in TASK_QUEUES.items()},
        broker_transport_options=settings.transport_options(),
        broker_connection_retry_on_startup=True,
        result_extended=True,
        result_expires=24 * 3600,
        worker_hijack_root_logger=False,
    )
    return app


app = create_app()

"""A real Celery worker thread (solo pool) on the project's app, against the real Redis at 127.0.0.1:6379."""

from __future__ import annotations

import socket
from contextlib import contextmanager

import pytest

BROKER_URL = "redis://127.0.0.1:6379/13"
RESULT_BACKEND = "redis://127.0.0.1:6379/14"


def redis_up() -> bool:
    try:
        with socket.create_connection(("127.0.0.1", 6379), timeout=1):
            return True
    except OSError:
        return False


@contextmanager
def running_worker(queues: list[str]):
    """Yield ``workers.celery_app.app`` with a worker consuming ``queues``; skips without Redis."""
    if not redis_up():
        pytest.skip("Redis is not running at 127.0.0.1:6379")
    from celery.contrib.testing.worker import start_worker

    import workers.tasks  # noqa: F401  (registers the tasks)
    import workers.train_task  # noqa: F401
    from workers.celery_app import app

    app.conf.update(broker_url=BROKER_URL, result_backend=RESULT_BACKEND)
    with start_worker(app, pool="solo", perform_ping_check=False, queues=queues, loglevel="WARNING"):
        yield app

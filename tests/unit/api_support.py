"""Helpers for the API unit tests of the generation-service routes: a recorder in place of the Celery app
and a test client of an app with a given runs backend."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from types import SimpleNamespace

from fastapi.testclient import TestClient

from services.api.app import create_app
from services.api.runs_backend import RunsBackend
from services.api.settings import ApiSettings


class SentTasks:
    """Stands in for the Celery app: ``sent`` holds ``(task, payload, queue)`` of every ``send_task``,
    ``revoked`` the id lists of every ``control.revoke``. With ``task_id`` (a format string of ``n``, the
    number of the send from 1) a send answers an AsyncResult-like object with that id, else None."""

    def __init__(self, task_id: str | None = None):
        self.sent: list[tuple[str, dict, str]] = []
        self.revoked: list[list[str]] = []
        self.control = self
        self.task_id = task_id

    def send_task(self, name, args, queue):
        self.sent.append((name, args[0], queue))
        return None if self.task_id is None else SimpleNamespace(id=self.task_id.format(n=len(self.sent)))

    def revoke(self, task_ids):
        self.revoked.append(list(task_ids))


@contextlib.contextmanager
def backend_client(backend: RunsBackend, key: str | None = None) -> Iterator[TestClient]:
    """A client of an app that loads no model and runs no coordinator loop, with ``backend`` as its runs
    backend; ``key``: the API key the app requires and the client sends."""
    app = create_app(ApiSettings(load_model_on_startup=False, coordinator_interval_s=0, key=key))
    app.state.depthgrasp.runs = backend
    with TestClient(app) as client:
        if key is not None:
            client.headers["X-API-Key"] = key
        yield client

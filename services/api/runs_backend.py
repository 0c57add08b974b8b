"""The API's side of the generation service: run store, task sending, the coordinator loop.

Built lazily on first use (``POST /grasp`` never needs a broker). Settings: ``DEPTHGRASP_*`` through
:class:`shared.generation.settings.GenerationSettings`, the same ones the workers read. The API only sends
tasks by name (``shared.contract``): it never imports ``workers``.
"""

from __future__ import annotations

import logging
import threading
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from shared.contract import TASK_QUEUES
from shared.generation.runstate import RunStore
from shared.generation.settings import GenerationSettings

if TYPE_CHECKING:
    from services.api.state import ApiState

log = logging.getLogger("depthgrasp.api")


@dataclass
class RunsBackend:
    settings: GenerationSettings
    runs: RunStore
    celery: Any  # a Celery app (send_task, control.revoke, AsyncResult)
    _stop: threading.Event = field(default_factory=threading.Event)
    _thread: threading.Thread | None = None

    def send(self, task: str, payload: dict) -> str | None:
        """Enqueue ``task`` by name on its queue; the task id (recorded by the coordinator for cancel)."""
        return getattr(self.celery.send_task(task, args=[payload], queue=TASK_QUEUES[task]), "id", None)

    def revoke(self, task_ids: list[str]) -> None:
        """Tell every worker to drop these tasks unstarted (a broadcast; workers that start later learn
        nothing, but the run's tasks check its cancelled status before working)."""
        try:
            self.celery.control.revoke(task_ids)
        except Exception as exc:  # the broker is down: the tasks still return at once when they start
            log.warning("could not revoke %d tasks: %s: %s", len(task_ids), type(exc).__name__, exc)

    def start_coordinator(self, interval_s: float) -> None:
        """Every ``interval_s``: send again whatever an active run lost (:func:`reconcile_all`)."""
        with _LOCK:
            if interval_s <= 0 or self._thread is not None or self._stop.is_set():
                return
            self._thread = threading.Thread(target=self._loop, args=(interval_s,), name="run-coordinator",
                                            daemon=True)
            self._thread.start()

    def _loop(self, interval_s: float) -> None:
        from shared.generation.runs_reconcile import reconcile_all

        while not self._stop.wait(interval_s):
            try:
                reconcile_all(self.runs, self.send, self.settings.stale_after_s, self.settings.lease_s)
            except Exception as exc:  # the broker or run store is down: try again next time
                log.warning("run coordinator: %s: %s", type(exc).__name__, exc)

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)


_LOCK = threading.Lock()


def build_backend(settings: GenerationSettings | None = None) -> RunsBackend:
    import redis
    from celery import Celery

    from shared.generation.runstate import open_run_store

    s = settings or GenerationSettings()
    app = Celery("depthgrasp-api", broker=s.broker(), backend=s.backend())
    app.conf.update(broker_transport_options=s.transport_options(), broker_connection_retry_on_startup=True,
                    task_routes={name: {"queue": q} for name, q in TASK_QUEUES.items()})
    # short timeouts: GET /datasets/{id} reads the run store on the event loop (see routes/datasets.py)
    runs = open_run_store(s.runs(), redis_client=lambda url: redis.Redis.from_url(
        url, socket_timeout=2, socket_connect_timeout=1))
    return RunsBackend(settings=s, runs=runs, celery=app)


def get_backend(state: ApiState, coordinate: bool = False) -> RunsBackend:
    """The app's backend (``state.runs``), built on first use; ``coordinate``: also make sure the
    coordinator loop runs (``POST /datasets`` does; an app that never launches a run starts no thread)."""
    backend = state.runs
    if backend is None:
        with _LOCK:
            backend = state.runs
            if backend is None:
                backend = state.runs = build_backend()
    if coordinate:
        backend.start_coordinator(state.settings.coordinator_interval_s)
    return backend


def startup(state: ApiState) -> None:
    """At API start: build the backend; start the coordinator loop when runs are active (they survive an
    API restart)."""
    if state.settings.coordinator_interval_s <= 0:
        return
    try:
        backend = get_backend(state)
        if backend.runs.active_ids():  # runs launched before this process started: coordinate them
            backend.start_coordinator(state.settings.coordinator_interval_s)
    except Exception as exc:  # a bad broker URL must not stop POST /grasp from being served
        log.warning("generation service unavailable: %s: %s", type(exc).__name__, exc)


def shutdown(state: ApiState) -> None:
    backend, state.runs = state.runs, None
    if backend is not None:
        backend.close()

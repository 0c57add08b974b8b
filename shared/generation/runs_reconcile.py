"""Completion of generation runs: the coordinator loop sends again whatever a run lost.

The API's coordinator loop (:class:`services.api.runs_backend.RunsBackend`) calls :func:`reconcile_all` every
few seconds. Pending shards come from the store's markers, lost tasks from the leases and sent times that the
task bodies (:mod:`shared.generation.runs`) record in the run store: a task whose lease expired is sent
again at the next look; a task sent and never started is sent again only when the whole run was idle for
``stale_after_s`` (a lost queue) or a task of its queue sent after it started over a lease ago.
"""

from __future__ import annotations

import time

from shared.errors import DepthgraspError
from shared.generation.coordinator import pending_shards
from shared.generation.runs import (
    FINALIZE,
    PLAN,
    START,
    Send,
    fail_run,
    run_location,
    send_recorded,
    send_render,
    shard_objects,
)
from shared.generation.runstate import PLANNED, TERMINAL, RunStore


def reconcile_run(runs: RunStore, run_id: str, send: Send, stale_after_s: float = 600.0,
                  now: float | None = None, lease_s: float | None = None) -> dict:
    """Send again the tasks a run has lost; returns what was sent.

    Pending shards come from the store's markers (the truth), not from task results. A task is taken for lost
    when it started and its lease (:func:`task_lease`; ``lease_s``, None: ``stale_after_s``) was not renewed
    for ``lease_s`` (its worker died), or when it was sent and never started while no task of the run
    started or ended for ``stale_after_s`` (the queue lost it, for example in a Redis restart without
    persistence). A long queue that is being worked on is left alone, so a slow run is not flooded with
    duplicates.
    """
    now = time.time() if now is None else now
    lease = stale_after_s if lease_s is None else lease_s
    status = runs.status(run_id)
    if status is None or status in TERMINAL:
        return {"run_id": run_id, "sent": []}
    record = runs.require(run_id)
    times = runs.times(run_id, tasks=True)

    def stale(*names: str) -> bool:
        return now - max([times.get(n, 0.0) for n in names] + [record.created_at]) > stale_after_s

    idle = stale("active", "started")  # no task of the run started or ended for stale_after_s
    overtaken = _overtaken(times, now, lease)

    def lost(what: str) -> bool:
        """Started and its lease expired (its worker died); or sent and never started while a task of its
        queue sent after it started over a lease ago (queues are FIFO: a worker took this one and died
        before it could record the start); or sent, never started and the whole run idle (a lost queue)."""
        started, sent_at = times.get(f"start:{what}"), times.get(f"sent:{what}", 0.0)
        if started is not None and started >= sent_at:
            return now - max(started, times.get(f"beat:{what}", 0.0)) > lease
        return sent_at < overtaken.get(what.split(":", 1)[0], 0.0) or (idle and stale(f"sent:{what}"))

    sent: list[str] = []
    if record.num_shards == 0:  # the start task never ran (or was lost, or its worker died)
        if lost("start"):
            send_recorded(runs, send, run_id, START, {"run_id": run_id}, "start")
            sent.append("start")
        return {"run_id": run_id, "sent": sent}
    pending = pending_shards(run_location(record.store))
    if not pending:
        if "sent:finalize" not in times or lost("finalize"):
            send_recorded(runs, send, run_id, FINALIZE, {"run_id": run_id}, "finalize")
            sent.append("finalize")
        return {"run_id": run_id, "sent": sent}
    planned = runs.members(run_id, PLANNED)
    for i in range(record.num_objects):
        if i not in planned and lost(f"plan:{i}"):
            send_recorded(runs, send, run_id, PLAN, {"run_id": run_id, "object_index": i}, f"plan:{i}")
            sent.append(f"plan:{i}")
    for s in pending:
        needs = shard_objects(record, s)
        if all(o in planned for o in needs) and lost(f"shard:{s}"):
            send_render(runs, send, record, s)
            sent.append(f"shard:{s}")
    return {"run_id": run_id, "sent": sent}


def _overtaken(times: dict[str, float], now: float, lease: float) -> dict[str, float]:
    """Per task kind (``plan``, ``shard``): the latest sent time of a task that started (after it was sent)
    more than ``lease`` s ago; a task of that kind sent before it and never started was lost."""
    out: dict[str, float] = {}
    for name, sent_at in times.items():
        if not name.startswith("sent:"):
            continue
        what = name[len("sent:"):]
        started = times.get(f"start:{what}")
        if started is not None and started >= sent_at and now - started > lease:
            kind = what.split(":", 1)[0]
            out[kind] = max(out.get(kind, 0.0), sent_at)
    return out


def reconcile_all(runs: RunStore, send: Send, stale_after_s: float = 600.0,
                  lease_s: float | None = None) -> list[dict]:
    """:func:`reconcile_run` on every active run; an error on one run is recorded there, not raised."""
    out = []
    for run_id in runs.active_ids():
        try:
            out.append(reconcile_run(runs, run_id, send, stale_after_s, lease_s=lease_s))
        except DepthgraspError as exc:
            fail_run(runs, run_id, "reconcile", exc.message)
    return out


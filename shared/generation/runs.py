"""The tasks of a generation run: what each task of the run's DAG does, and who sends what next.

A run's work is a small DAG, driven by these functions (each one is the whole body of one Celery task; the
task adapter passes ``send(task_name, payload)``, which enqueues a task):

1. :func:`shared.generation.runs_control.submit_run` records the run and sends its start task;
   :func:`start_run` prepares the store (objects recorded, arrays pre-sized) and sends one plan task per
   object (queue ``plan``);
2. :func:`plan_run_object` plans one object through the shared plan cache, then sends the render tasks of
   the shards whose last object it is: rendering of the first objects starts while later ones are planned;
3. :func:`render_run_shard` (the generate-shard task with a run id) writes one shard; the task that
   completes the last shard sends the finalize task;
4. :func:`finalize_run` writes the ``planning`` group, finalizes and verifies the store, marks the run done.

The DAG is not a Celery chord on purpose: a chord waits for every member's result, so one lost task (a Redis
restart drops queued tasks) hangs it forever. Completion is owned by
:func:`shared.generation.runs_reconcile.reconcile_run` instead, which the API's coordinator loop calls: it
reads the store's shard markers and sends again whatever is pending and was lost, so a run always ends done
or failed. A running task holds a lease (:func:`task_lease`): a thread in its worker renews it (``beat:WHAT``
in the run store) every quarter of ``lease_s``; a task whose lease expired (its worker was killed, on any
broker: the embedded filesystem transport never redelivers) is sent again at the next look. Every task is
idempotent (a planned object is cached, a complete shard is skipped), so a duplicate is harmless. ``send``
returns the broker's task id, recorded for :func:`shared.generation.runs_control.cancel_run`.

The modules of the service: this one (the task bodies, run on the workers), :mod:`runs_control` (the API's
requests: submit, cancel, view, list, delete a store) and :mod:`runs_reconcile` (the coordinator loop).
"""

from __future__ import annotations

import contextlib
import functools
import threading
import time
from collections.abc import Callable, Iterator

from shared.contract import TASK_FINALIZE_RUN, TASK_GENERATE_SHARD, TASK_PLAN_RUN_OBJECT, TASK_START_RUN
from shared.errors import DepthgraspError, StoreError
from shared.generation.coordinator import (
    finalize_store,
    objects_of_shard,
    pending_shards,
    prepare_store,
    read_attrs,
    shards_by_last_object,
)
from shared.generation.runstate import (
    PLANNED,
    SHARDS,
    TERMINAL,
    VERIFIED,
    RunError,
    RunRecord,
    RunStatus,
    RunStore,
)
from shared.store import schema
from shared.store.location import StoreLocation
from shared.store.schema import RunMark, StoreAttrs
from shared.store.verify import invalidate_damaged_shards

START, PLAN, RENDER, FINALIZE = TASK_START_RUN, TASK_PLAN_RUN_OBJECT, TASK_GENERATE_SHARD, TASK_FINALIZE_RUN
Send = Callable[[str, dict], "str | None"]  # enqueue (task name, payload); returns the task id, if known
LEASE_S = 30.0  # default lease of a running task (GenerationSettings.lease_s)


def send_recorded(runs: RunStore, send: Send, run_id: str, task: str, payload: dict, what: str,
                  stamp: bool = True) -> None:
    """Send ``task`` for ``what`` (``plan:3``, ``shard:7``, ``finalize``); its sent time and id recorded."""
    if stamp:
        runs.set_time(run_id, f"sent:{what}", time.time())
    task_id = send(task, payload)
    if isinstance(task_id, str):
        runs.add_task_id(run_id, what, task_id)


def send_render(runs: RunStore, send: Send, record: RunRecord, shard_index: int) -> None:
    """Send the render task of shard ``shard_index`` of the run (:func:`send_recorded`)."""
    payload = {"store_url": record.store, "shard_index": shard_index, "run_id": record.id}
    send_recorded(runs, send, record.id, RENDER, payload, f"shard:{shard_index}")


@contextlib.contextmanager
def task_lease(runs: RunStore, run_id: str, what: str, lease_s: float = LEASE_S) -> Iterator[None]:
    """Hold the lease of running task ``what`` for the block: ``start:WHAT`` now, ``beat:WHAT`` renewed by
    a daemon thread every ``lease_s / 4`` s. When the worker dies the beats stop and, ``lease_s`` later,
    :func:`shared.generation.runs_reconcile.reconcile_run` sends the task again."""
    runs.set_time(run_id, f"start:{what}", time.time())
    stop = threading.Event()

    def beat() -> None:
        while not stop.wait(lease_s / 4):
            try:
                runs.set_time(run_id, f"beat:{what}", time.time())
            except Exception:  # the run store is unreachable for a moment: a duplicate is harmless
                pass

    thread = threading.Thread(target=beat, name=f"lease-{run_id}-{what}", daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join(timeout=5)


def lease_name(task: str, payload: dict) -> tuple[str, str] | None:
    """``(run id, lease name)`` of a run task: ``start``, ``plan:I``, ``shard:I``, ``finalize``; else None."""
    run_id = payload.get("run_id") if isinstance(payload, dict) else None
    if not isinstance(run_id, str):
        return None
    try:
        what = {START: lambda: "start", FINALIZE: lambda: "finalize",
                PLAN: lambda: f"plan:{int(payload['object_index'])}",
                RENDER: lambda: f"shard:{int(payload['shard_index'])}"}[task]()
    except (KeyError, TypeError, ValueError):
        return None
    return run_id, what


def lease_taken(runs: RunStore, task: str, payload: dict, until: float | None = None) -> None:
    """A worker took a run's task: its lease starts now (a worker killed after taking the task off the queue
    and before its body ran is caught too); ``until`` (epoch s): renewed up to then instead (a retry that
    waits its backoff)."""
    named = lease_name(task, payload)
    if named is not None:
        run_id, what = named
        if until is None:
            runs.set_time(run_id, f"start:{what}", time.time())
        else:
            runs.set_time(run_id, f"beat:{what}", until)


@functools.lru_cache(maxsize=256)
def run_location(url: str) -> StoreLocation:
    """The parsed location of a run's store URL (parsed once per process)."""
    return StoreLocation.parse(url)


def _attrs(record: RunRecord) -> StoreAttrs:
    return read_attrs(run_location(record.store))


def _skip(runs: RunStore, run_id: str) -> dict | None:
    status = runs.status(run_id)
    if status is None:
        return {"skipped": True, "reason": f"no run {run_id!r}"}
    if status in TERMINAL:
        return {"skipped": True, "reason": status.value}
    return None


def start_run(runs: RunStore, run_id: str, send: Send, lease_s: float = LEASE_S) -> dict:
    """Prepare the run's store and send a plan task per object (or, on a planned store, the shards)."""
    record = runs.require(run_id)
    if (skip := _skip(runs, run_id)) is not None:
        return skip
    with task_lease(runs, run_id, "start", lease_s):
        return _start(runs, record, send)


def _start(runs: RunStore, record: RunRecord, send: Send) -> dict:
    run_id = record.id
    runs.set_status(run_id, RunStatus.PLANNING, only_from=frozenset({RunStatus.QUEUED}))
    loc = run_location(record.store)
    attrs = prepare_store(record.spec, loc, plan_cache=record.plan_cache, run_id=run_id)
    if attrs.run_id != run_id and record.store_owned:
        raise StoreError(f"{record.store} belongs to another run ({attrs.run_id})")
    record = record.model_copy(update={"num_objects": len(attrs.objects), "num_shards": attrs.shards,
                                       "num_samples": attrs.num_samples})
    runs.update(record)
    repaired = invalidate_damaged_shards(loc)  # a resumed store: damaged shards again
    runs.set_time(run_id, "started", time.time(), only_if_missing=True)
    for i in range(record.num_objects):
        send_recorded(runs, send, run_id, PLAN, {"run_id": run_id, "object_index": i}, f"plan:{i}")
    return {"run_id": run_id, "objects": record.num_objects, "shards": record.num_shards,
            "repaired_shards": sorted(repaired)}


def plan_run_object(runs: RunStore, run_id: str, object_index: int, send: Send,
                    max_deliveries: int = 3, lease_s: float = LEASE_S) -> dict:
    """Plan object ``object_index`` (cached) and send the render tasks of the shards it completes."""
    record = runs.require(run_id)
    if (skip := _skip(runs, run_id)) is not None:
        return skip
    with task_lease(runs, run_id, f"plan:{object_index}", lease_s):  # from the start: a kill anywhere
        already = object_index in runs.members(run_id, PLANNED)  # a redelivery, or planned by a shard task
        if not already and (starts := runs.incr(run_id, f"starts:plan:{object_index}")) > max_deliveries:
            fail_run(runs, run_id, PLAN, f"planning object {object_index} was started {starts} times "
                     f"without completing (limit {max_deliveries}): its worker keeps dying", object_index)
            return {"skipped": True, "reason": "redelivery limit"}
        if not already:
            runs.set_time(run_id, "active", time.time())
        return _plan(runs, record, object_index, send, already)


def _plan(runs: RunStore, record: RunRecord, object_index: int, send: Send, already: bool) -> dict:
    from shared.generation.planning import store_object_grasps
    from shared.store.writer import read_marker

    run_id = record.id
    attrs = _attrs(record)
    grasps = store_object_grasps(attrs, object_index)
    planned = runs.add(run_id, PLANNED, object_index)
    runs.set_time(run_id, "active", time.time())
    loc = run_location(record.store)
    times = runs.times(run_id, tasks=True) if already else {}
    sent = []
    for s in shards_by_last_object(attrs)[object_index]:
        if read_marker(loc, s) is not None:  # complete already (a resumed store): counted, not rendered
            _shard_done(runs, record, s, send)
        elif f"sent:shard:{s}" not in times:
            send_render(runs, send, record, s)
            sent.append(s)
    if planned >= record.num_objects:
        runs.set_status(run_id, RunStatus.RENDERING, only_from=frozenset({RunStatus.PLANNING}))
    return {"run_id": run_id, "object_index": object_index, "grasps": int(len(grasps)), "shards_sent": sent}


def render_run_shard(runs: RunStore, run_id: str, shard_index: int, send: Send,
                     max_deliveries: int = 3, lease_s: float = LEASE_S) -> dict:
    """Write shard ``shard_index`` of the run's store; the task completing the last shard sends finalize.

    A shard started more than ``max_deliveries`` times (its worker keeps dying) fails the run.
    """
    record = runs.require(run_id)
    if (skip := _skip(runs, run_id)) is not None:
        return skip
    if shard_index in runs.members(run_id, SHARDS):
        return {"run_id": run_id, "shard_index": shard_index, "skipped": True, "reason": "complete"}
    with task_lease(runs, run_id, f"shard:{shard_index}", lease_s):  # before the imports: a kill anywhere
        return _render(runs, record, shard_index, send, max_deliveries)


def _render(runs: RunStore, record: RunRecord, shard_index: int, send: Send, max_deliveries: int) -> dict:
    from shared.generation.shard import generate_shard

    run_id = record.id
    if _shard_written(record, shard_index):  # complete in a given (resumed) store: it counts as done
        _shard_done(runs, record, shard_index, send)
        return {"run_id": run_id, "shard_index": shard_index, "skipped": True, "reason": "complete"}
    starts = runs.incr(run_id, f"starts:{shard_index}")
    if starts > max_deliveries:
        fail_run(runs, run_id, RENDER, f"shard {shard_index} was started {starts} times without completing "
                 f"(limit {max_deliveries}): its worker keeps dying", shard_index)
        return {"skipped": True, "reason": "redelivery limit"}
    now = time.time()
    runs.set_time(run_id, "rendering", now, only_if_missing=True)
    runs.set_time(run_id, "active", now)
    result = generate_shard(run_location(record.store), shard_index).to_dict()
    if not result["skipped"]:
        _verify_written(runs, record, shard_index)
    _shard_done(runs, record, shard_index, send)
    return result


def _verify_written(runs: RunStore, record: RunRecord, shard_index: int) -> None:
    """Read the shard just written back and verify it (as ``store verify`` does), here, in parallel with the
    other workers' rendering, so that finalize reads only the markers of such shards. A shard that fails is
    pending again (its marker removed) and the task fails with the problems."""
    from shared.store.reader import SampleStore
    from shared.store.verify import verify_shard
    from shared.store.writer import remove_marker

    loc = run_location(record.store)
    problems = verify_shard(SampleStore(loc), shard_index)
    if problems:
        remove_marker(loc, shard_index)
        raise StoreError(f"shard {shard_index} does not verify after writing: " + "; ".join(problems[:3]))
    runs.add(record.id, VERIFIED, shard_index)


def _shard_done(runs: RunStore, record: RunRecord, shard_index: int, send: Send) -> None:
    """Count shard ``shard_index`` (and its objects) done; the last one sends the finalize task, once."""
    run_id = record.id
    done = runs.add(run_id, SHARDS, shard_index)
    runs.set_time(run_id, "active", time.time())
    for oi in shard_objects(record, shard_index):
        runs.add(run_id, PLANNED, oi)
    runs.set_time(run_id, "last_shard", time.time())
    last = done >= record.num_shards
    if last and runs.set_time(run_id, "sent:finalize", time.time(), only_if_missing=True):
        send_recorded(runs, send, run_id, FINALIZE, {"run_id": run_id}, "finalize", stamp=False)


def shard_objects(record: RunRecord, shard_index: int) -> range:
    """The indices of the objects whose samples shard ``shard_index`` of the run holds."""
    return objects_of_shard(record.num_samples, record.spec.shard_size, record.spec.samples_per_object,
                            shard_index)


def finalize_run(runs: RunStore, run_id: str, lease_s: float = LEASE_S) -> dict:
    """Write ``planning``, finalize and verify the store; the run ends done (or failed with the problems)."""
    record = runs.require(run_id)
    if (skip := _skip(runs, run_id)) is not None:
        return skip
    with task_lease(runs, run_id, "finalize", lease_s):
        return _finalize(runs, record)


def _finalize(runs: RunStore, record: RunRecord) -> dict:
    from shared.store.verify import verify_store

    run_id = record.id
    loc = run_location(record.store)
    pending = pending_shards(loc)
    if pending:  # a shard marker is missing after all: the coordinator sends it again
        return {"run_id": run_id, "finalized": False, "pending": pending}
    runs.set_status(run_id, RunStatus.FINALIZING)
    final = finalize_store(loc)
    report = verify_store(loc, expect_samples=record.num_samples, checked=runs.members(run_id, VERIFIED))
    if not report.ok:
        fail_run(runs, run_id, FINALIZE, "store verify failed: " + "; ".join(report.problems[:5]))
        return {"run_id": run_id, "finalized": final["finalized"], "ok": False}
    group = schema.open_group(run_location(record.store), "r+")
    done = RunMark(id=run_id, status=RunStatus.DONE.value, samples=report.verified_samples)
    StoreAttrs.read(group, record.store).replace(run=done).write(group, ("run",))
    runs.set_time(run_id, "finished", time.time(), only_if_missing=True)
    runs.set_status(run_id, RunStatus.DONE)
    return {"run_id": run_id, "finalized": True, "ok": True, "samples": report.verified_samples}


def fail_run(runs: RunStore, run_id: str, task: str, message: str, item: int | None = None) -> None:
    """Record a task's error and end the run failed (unless it already ended)."""
    runs.add_error(run_id, RunError(task=task, item=item, message=message[:2000], at=time.time()))
    if runs.set_status(run_id, RunStatus.FAILED):
        runs.set_time(run_id, "finished", time.time(), only_if_missing=True)


def task_failed(runs: RunStore, run_id: str, task: str, exc: BaseException, item: int | None = None) -> None:
    """A task raised ``exc`` for good (no retry left): the run fails with the error and the task's name."""
    message = exc.message if isinstance(exc, DepthgraspError) else f"{type(exc).__name__}: {exc}"
    record = runs.record(run_id)
    if record is None:
        return
    if task == RENDER and item is not None and _shard_written(record, item):
        return  # the shard is written: whatever failed after that is not the shard's failure
    fail_run(runs, run_id, task, message, item)


def _shard_written(record: RunRecord, shard_index: int) -> bool:
    from shared.store.writer import read_marker

    try:
        return read_marker(run_location(record.store), shard_index) is not None
    except Exception:
        return False


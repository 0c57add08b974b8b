"""The run coordinator: what each task of a generation run does, and who sends what next.

A run's work is a small DAG, driven by these functions (each one is the whole body of one Celery task; the
task adapter passes ``send(task_name, payload)``, which enqueues a task):

1. :func:`start_run` prepares the store (objects recorded, arrays pre-sized) and sends one plan task per
   object (queue ``plan``);
2. :func:`plan_run_object` plans one object through the shared plan cache, then sends the render tasks of
   the shards whose last object it is: rendering of the first objects starts while later ones are planned;
3. :func:`render_run_shard` (the generate-shard task with a run id) writes one shard; the task that
   completes the last shard sends the finalize task;
4. :func:`finalize_run` writes the ``planning`` group, finalizes and verifies the store, marks the run done.

The DAG is not a Celery chord on purpose: a chord waits for every member's result, so one lost task (a Redis
restart drops queued tasks) hangs it forever. Completion is owned by :func:`reconcile_run` instead, which the
API's coordinator loop calls: it reads the store's shard markers and sends again whatever is pending and was
lost, so a run always ends done or failed. A running task holds a lease: a thread in its worker renews it
(``beat:WHAT`` in the run store) every quarter of ``lease_s``; a task whose lease expired (its worker was
killed, on any broker: the embedded filesystem transport never redelivers) is sent again at the next look. A
task sent and never started is sent again only when the whole run was idle for ``stale_after_s`` (a lost
queue). Every task is idempotent (a planned object is cached, a complete shard is skipped), so a duplicate is
harmless. ``send`` returns the broker's task id; :func:`cancel_run` revokes the run's pending tasks with them.
"""

from __future__ import annotations

import contextlib
import functools
import threading
import time
import uuid
from collections.abc import Callable, Iterator

from shared.contract import TASK_FINALIZE_RUN, TASK_GENERATE_SHARD, TASK_PLAN_RUN_OBJECT, TASK_START_RUN
from shared.errors import DepthgraspError, InvalidInput, StoreError
from shared.generation.coordinator import (
    finalize_store,
    objects_of_shard,
    pending_shards,
    prepare_store,
    read_attrs,
    resolve_objects,
    shards_by_last_object,
)
from shared.generation.runstate import (
    PLANNED,
    SHARDS,
    TERMINAL,
    VERIFIED,
    RunError,
    RunProgress,
    RunRecord,
    RunStatus,
    RunStore,
    RunView,
)
from shared.generation.spec import DatasetSpec
from shared.store import schema
from shared.store.location import StoreLocation
from shared.store.schema import RunMark, StoreAttrs, StoreHeader
from shared.store.verify import invalidate_damaged_shards

START, PLAN, RENDER, FINALIZE = TASK_START_RUN, TASK_PLAN_RUN_OBJECT, TASK_GENERATE_SHARD, TASK_FINALIZE_RUN
Send = Callable[[str, dict], "str | None"]  # enqueue (task name, payload); returns the task id, if known
Revoke = Callable[[list[str]], None]  # revoke these task ids (the broker drops them unstarted)
LEASE_S = 30.0  # default lease of a running task (GenerationSettings.lease_s)
ACTIVE = frozenset({RunStatus.QUEUED, RunStatus.PLANNING, RunStatus.RENDERING, RunStatus.FINALIZING})


def new_run_id() -> str:
    return "ds-" + uuid.uuid4().hex[:12]


def validate_spec(spec: DatasetSpec) -> list:
    """The spec's catalogue entries; ``InvalidInput`` naming the known hands / the unknown objects."""
    from shared.errors import NotFound
    from shared.hands import list_hands, load_hand

    if "/" in spec.hand or spec.hand.endswith((".yaml", ".yml")):
        raise InvalidInput(f"hand must be a hand name, not a path; known hands: {', '.join(list_hands())}")
    try:
        load_hand(spec.hand)
    except NotFound as exc:
        raise InvalidInput(exc.message, code="unknown_hand") from None
    try:
        return resolve_objects(spec)
    except NotFound as exc:
        raise InvalidInput(exc.message, code="unknown_object") from None


def submit_run(runs: RunStore, spec: DatasetSpec, store_root: str, store: str | None = None,
               run_id: str | None = None, send: Send | None = None, confine: bool = False) -> RunRecord:
    """Record a new run (status queued) and send its start task.

    ``store`` None: a new store ``STORE_ROOT/ID.zarr``, owned by the run. The plan cache is
    ``STORE_ROOT/plan-cache`` (every worker reads and writes the same plans). ``confine`` (a remote
    client's request): a given local ``store`` must lie under the store root (S3 anywhere).
    """
    validate_spec(spec)
    run_id = run_id or new_run_id()
    root = StoreLocation.parse(store_root)
    if store is None:
        url, owned = root.join(f"{run_id}.zarr"), True
        url = url if root.kind == "local" else f"s3://{url}"
    else:
        url, owned = _given_store(store, root, confine), False
    record = RunRecord(id=run_id, spec=spec, store=url, store_owned=owned,
                       plan_cache=StoreLocation.parse(_join(root, "plan-cache")).url, created_at=time.time())
    runs.create(record)
    if send is not None:
        _send(runs, send, run_id, START, {"run_id": run_id}, "start")
    return record


def _given_store(store: str, root: StoreLocation, confine: bool) -> str:
    """The URL of a client's ``store``; with ``confine``, S3 or a folder under ``root`` only."""
    loc = StoreLocation.parse(store)
    if confine and loc.kind != "s3" and (
            root.kind != "local" or not loc.root.startswith(root.root.rstrip("/") + "/")):
        raise InvalidInput(f"store: a local store must lie under the store root {root.url} "
                           "(or give an s3:// URL)")
    return loc.url


def _join(root: StoreLocation, name: str) -> str:
    path = root.join(name)
    return path if root.kind == "local" else f"s3://{path}"


def _send(runs: RunStore, send: Send, run_id: str, task: str, payload: dict, what: str,
          stamp: bool = True) -> None:
    """Send ``task`` for ``what`` (``plan:3``, ``shard:7``, ``finalize``); its sent time and id recorded."""
    if stamp:
        runs.set_time(run_id, f"sent:{what}", time.time())
    task_id = send(task, payload)
    if isinstance(task_id, str):
        runs.add_task_id(run_id, what, task_id)


@contextlib.contextmanager
def task_lease(runs: RunStore, run_id: str, what: str, lease_s: float = LEASE_S) -> Iterator[None]:
    """Hold the lease of running task ``what`` for the block: ``start:WHAT`` now, ``beat:WHAT`` renewed by
    a daemon thread every ``lease_s / 4`` s. When the worker dies the beats stop and, ``lease_s`` later,
    :func:`reconcile_run` sends the task again."""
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
def _location(url: str) -> StoreLocation:
    """The parsed location of a run's store URL (parsed once per process)."""
    return StoreLocation.parse(url)


def _attrs(record: RunRecord) -> StoreAttrs:
    return read_attrs(_location(record.store))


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
    attrs = prepare_store(record.spec, _location(record.store), plan_cache=record.plan_cache, run_id=run_id)
    if attrs.run_id != run_id and record.store_owned:
        raise StoreError(f"{record.store} belongs to another run ({attrs.run_id})")
    record = record.model_copy(update={"num_objects": len(attrs.objects), "num_shards": attrs.shards,
                                       "num_samples": attrs.num_samples})
    runs.update(record)
    repaired = invalidate_damaged_shards(_location(record.store))  # a resumed store: damaged shards again
    runs.set_time(run_id, "started", time.time(), only_if_missing=True)
    for i in range(record.num_objects):
        _send(runs, send, run_id, PLAN, {"run_id": run_id, "object_index": i}, f"plan:{i}")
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
    loc = _location(record.store)
    times = runs.times(run_id, tasks=True) if already else {}
    sent = []
    for s in shards_by_last_object(attrs)[object_index]:
        if read_marker(loc, s) is not None:  # complete already (a resumed store): counted, not rendered
            _shard_done(runs, record, s, send)
        elif f"sent:shard:{s}" not in times:
            _send(runs, send, run_id, RENDER, {"store_url": record.store, "shard_index": s, "run_id": run_id},
                  f"shard:{s}")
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
    result = generate_shard(_location(record.store), shard_index).to_dict()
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

    loc = _location(record.store)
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
    for oi in _shard_objects(record, shard_index):
        runs.add(run_id, PLANNED, oi)
    runs.set_time(run_id, "last_shard", time.time())
    last = done >= record.num_shards
    if last and runs.set_time(run_id, "sent:finalize", time.time(), only_if_missing=True):
        _send(runs, send, run_id, FINALIZE, {"run_id": run_id}, "finalize", stamp=False)


def _shard_objects(record: RunRecord, shard_index: int) -> range:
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
    loc = _location(record.store)
    pending = pending_shards(loc)
    if pending:  # a shard marker is missing after all: the coordinator sends it again
        return {"run_id": run_id, "finalized": False, "pending": pending}
    runs.set_status(run_id, RunStatus.FINALIZING)
    final = finalize_store(loc)
    report = verify_store(loc, expect_samples=record.num_samples, checked=runs.members(run_id, VERIFIED))
    if not report.ok:
        fail_run(runs, run_id, FINALIZE, "store verify failed: " + "; ".join(report.problems[:5]))
        return {"run_id": run_id, "finalized": final["finalized"], "ok": False}
    group = schema.open_group(_location(record.store), "r+")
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
        return read_marker(_location(record.store), shard_index) is not None
    except Exception:
        return False


def cancel_run(runs: RunStore, run_id: str, revoke: Revoke | None = None) -> RunStatus | None:
    """Stop the run; the store is kept. Returns the status.

    ``revoke(task_ids)`` (the adapter's ``app.control.revoke``) gets the ids of the run's tasks whose work is
    not done, so the broker drops them unstarted; a task that still starts (a worker that joined later, one
    sent by a task that was running) sees the cancelled status and returns at once without working.
    """
    runs.require(run_id)
    if runs.set_status(run_id, RunStatus.CANCELLED):
        runs.set_time(run_id, "finished", time.time(), only_if_missing=True)
    status = runs.status(run_id)
    if revoke is not None and status == RunStatus.CANCELLED:
        ids = pending_task_ids(runs, run_id)
        if ids:
            revoke(ids)
    return status


def pending_task_ids(runs: RunStore, run_id: str) -> list[str]:
    """Ids of the run's sent tasks whose work is not done (unplanned objects, shards without a count)."""
    record = runs.require(run_id)
    planned, shards = runs.members(run_id, PLANNED), runs.members(run_id, SHARDS)

    def done(what: str) -> bool:
        kind, _, item = what.partition(":")
        if kind == "start":
            return record.num_shards > 0
        if kind == "plan":
            return int(item) in planned
        if kind == "shard":
            return int(item) in shards
        return False

    return [task_id for what, task_id in runs.task_ids(run_id) if not done(what)]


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
            _send(runs, send, run_id, START, {"run_id": run_id}, "start")
            sent.append("start")
        return {"run_id": run_id, "sent": sent}
    pending = pending_shards(_location(record.store))
    if not pending:
        if "sent:finalize" not in times or lost("finalize"):
            _send(runs, send, run_id, FINALIZE, {"run_id": run_id}, "finalize")
            sent.append("finalize")
        return {"run_id": run_id, "sent": sent}
    planned = runs.members(run_id, PLANNED)
    for i in range(record.num_objects):
        if i not in planned and lost(f"plan:{i}"):
            _send(runs, send, run_id, PLAN, {"run_id": run_id, "object_index": i}, f"plan:{i}")
            sent.append(f"plan:{i}")
    for s in pending:
        needs = _shard_objects(record, s)
        if all(o in planned for o in needs) and lost(f"shard:{s}"):
            _send(runs, send, run_id, RENDER, {"store_url": record.store, "shard_index": s, "run_id": run_id},
                  f"shard:{s}")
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


def run_progress(runs: RunStore, record: RunRecord, now: float | None = None,
                 times: dict | None = None) -> RunProgress:
    """Objects planned, shards and samples done, samples/s since the first shard started, ETA."""
    now = time.time() if now is None else now
    shards = runs.members(record.id, SHARDS)
    size, n = record.spec.shard_size, record.num_samples
    written = sum(b - a for a, b in (schema.shard_bounds(s, size, n) for s in shards)) if n else 0
    times = runs.times(record.id) if times is None else times
    end = times.get("finished", now)
    t0 = times.get("rendering")
    rate = written / (end - t0) if t0 is not None and written and end > t0 else None
    eta = (n - written) / rate if rate else None
    total = record.num_objects or None
    return RunProgress(objects_planned=len(runs.members(record.id, PLANNED)), objects_total=total or 0,
                       shards_done=len(shards), shards_total=record.num_shards, samples_written=written,
                       samples_total=n or record.spec.samples_per_object * (total or 0),
                       samples_per_s=round(rate, 2) if rate else None,
                       eta_s=round(eta, 1) if eta is not None else None,
                       elapsed_s=round(end - record.created_at, 3))


def run_view(runs: RunStore, run_id: str) -> RunView:
    """The run as the API shows it (``NotFound`` for an unknown id)."""
    record = runs.require(run_id)
    times = runs.times(run_id)
    return RunView(id=record.id, status=runs.status(run_id), store=record.store,
                   store_owned=record.store_owned, created_at=record.created_at,
                   updated_at=times.get("updated"),
                   spec=record.spec.to_json_dict(), progress=run_progress(runs, record, times=times),
                   errors=runs.errors(run_id))


def list_runs(runs: RunStore, offset: int = 0, limit: int = 50) -> tuple[list[RunView], int]:
    ids, total = runs.list_ids(offset, limit)
    return [run_view(runs, i) for i in ids], total


def delete_run_store(runs: RunStore, run_id: str, store_root: str, confirm: str) -> dict:
    """Remove the store of an ended run, only when it is provably the run's own.

    Refused (``StoreError``) unless ``confirm`` is the run id, the run ended (done, failed, cancelled), the
    store was created by the run (``store_owned``), lies directly under ``store_root`` as ``ID.zarr``, and its
    attributes name this run; then :func:`shared.store.remove_store` deletes only what the store format names.
    The run record is kept (status unchanged, ``store_deleted`` time set).
    """
    record = runs.require(run_id)
    if confirm != run_id:
        raise InvalidInput(f"confirm must be the run id {run_id!r} to delete its store")
    status = runs.status(run_id)
    if status not in TERMINAL:
        shown = status.value if status else "unknown"
        raise StoreError(f"run {run_id} is {shown}: cancel it before deleting its store")
    if not record.store_owned:
        raise StoreError(f"the store {record.store} was given by the client, not created by run {run_id}: "
                         "it is not deleted")
    root = StoreLocation.parse(store_root)
    loc = StoreLocation.parse(record.store)
    if loc.kind != root.kind or loc.root.rstrip("/") != root.join(f"{run_id}.zarr"):
        raise StoreError(f"the store {record.store} is not {run_id}.zarr under the store root: not deleted")
    removed = 0
    if loc.exists():
        from shared.store import remove_store

        try:
            owner = StoreHeader.read(schema.open_group(_location(record.store)), record.store).run_id
        except Exception as exc:
            raise StoreError(f"cannot read {record.store}'s attributes ({exc}): not deleted") from exc
        if owner != run_id:
            raise StoreError(f"{record.store} does not name run {run_id} as its maker: not deleted")
        removed = remove_store(loc.url)["removed"]  # only a provable store, only the keys its format names
    elif loc.filesystem().exists(loc.root):
        raise StoreError(f"{record.store} holds something that is not a store: not deleted")
    runs.set_time(run_id, "store_deleted", time.time())
    return {"run_id": run_id, "store": record.store, "deleted": True, "removed": removed}

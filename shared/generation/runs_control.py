"""The API's requests on generation runs: submit, cancel, follow (view, list) and delete a run's store.

The task bodies that do a run's work are in :mod:`shared.generation.runs`, the coordinator loop that owns
completion in :mod:`shared.generation.runs_reconcile`. ``send`` and ``revoke`` are the adapter's (the API's
:class:`services.api.runs_backend.RunsBackend`, or the CLI's inline runner): they enqueue and revoke tasks by
name; nothing here imports Celery.
"""

from __future__ import annotations

import time
import uuid
from collections.abc import Callable

from shared.errors import InvalidInput, StoreError
from shared.generation.coordinator import resolve_objects
from shared.generation.runs import START, Send, run_location, send_recorded
from shared.generation.runstate import (
    PLANNED,
    SHARDS,
    TERMINAL,
    RunProgress,
    RunRecord,
    RunStatus,
    RunStore,
    RunView,
)
from shared.generation.spec import DatasetSpec
from shared.store import schema
from shared.store.location import StoreLocation
from shared.store.schema import StoreHeader

Revoke = Callable[[list[str]], None]  # revoke these task ids (the broker drops them unstarted)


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
        send_recorded(runs, send, run_id, START, {"run_id": run_id}, "start")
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
            owner = StoreHeader.read(schema.open_group(run_location(record.store)), record.store).run_id
        except Exception as exc:
            raise StoreError(f"cannot read {record.store}'s attributes ({exc}): not deleted") from exc
        if owner != run_id:
            raise StoreError(f"{record.store} does not name run {run_id} as its maker: not deleted")
        removed = remove_store(loc.url)["removed"]  # only a provable store, only the keys its format names
    elif loc.filesystem().exists(loc.root):
        raise StoreError(f"{record.store} holds something that is not a store: not deleted")
    runs.set_time(run_id, "store_deleted", time.time())
    return {"run_id": run_id, "store": record.store, "deleted": True, "removed": removed}

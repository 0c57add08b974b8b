"""Generation runs: the run record, its status, its progress, and a small storage interface for both.

A run (``POST /datasets``, ``depthgrasp generate --enqueue``) is one :class:`DatasetSpec` written to one
store by tasks on any number of workers. Its state lives in a :class:`RunStore`:

* the frozen :class:`RunRecord` (spec, store URL, plan cache, sizes once known);
* the status (:class:`RunStatus`; a terminal status is never left again: a cancelled run stays cancelled);
* idempotent member sets (``planned`` objects, ``shards`` done: adding twice counts once, so a redelivered
  task never counts twice), counters (task starts per shard, for the redelivery cap), times (with each
  running task's heartbeat, its lease), errors, the broker ids of the tasks sent (cancel revokes them).

Two stores, one interface: :class:`RedisRunStore` over any redis-py compatible client (the real Redis or
fakeredis; no import of redis here) and :class:`SqliteRunStore` (the embedded default, one file under
``DEPTHGRASP_HOME``, safe across processes).
"""

from __future__ import annotations

import sqlite3
import time
from collections.abc import Callable
from enum import StrEnum
from typing import Any

from pydantic import BaseModel, ConfigDict, Field

from shared.errors import InvalidInput
from shared.generation.spec import DatasetSpec


class RunStatus(StrEnum):
    QUEUED = "queued"
    PLANNING = "planning"
    RENDERING = "rendering"
    FINALIZING = "finalizing"
    DONE = "done"
    FAILED = "failed"
    CANCELLED = "cancelled"


TERMINAL = frozenset({RunStatus.DONE, RunStatus.FAILED, RunStatus.CANCELLED})
PLANNED = "planned"  # member set: object indices planned
SHARDS = "shards"  # member set: shard indices complete
VERIFIED = "verified"  # member set: shards their own task read back and verified after writing
TASK_TIMES = ("sent:", "start:", "beat:")  # per-task times, stored apart from the run's own


class RunRecord(BaseModel):
    """What a run is. ``store_owned``: the store was created by this run under the store root (DELETE may
    remove it). ``num_*`` are 0 until the run's store is prepared."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    id: str = Field(pattern=r"^[A-Za-z0-9_-]{1,64}$")
    spec: DatasetSpec
    store: str
    store_owned: bool = False
    plan_cache: str
    created_at: float
    num_objects: int = 0
    num_shards: int = 0
    num_samples: int = 0


class RunError(BaseModel):
    """An error a task raised: the task name, what it worked on (``item``), the message, when (epoch s)."""

    model_config = ConfigDict(frozen=True)

    task: str
    item: int | None = None
    message: str
    at: float


class RunProgress(BaseModel):
    objects_planned: int
    objects_total: int
    shards_done: int
    shards_total: int
    samples_written: int
    samples_total: int
    samples_per_s: float | None
    eta_s: float | None
    elapsed_s: float


class RunView(BaseModel):
    """A run as ``GET /datasets/{id}`` shows it."""

    id: str
    status: RunStatus
    store: str
    store_owned: bool
    created_at: float
    updated_at: float | None
    spec: dict[str, Any]
    progress: RunProgress
    errors: list[RunError]


class RunStore:
    """The storage interface of runs. Implementations override the primitives below."""

    def create(self, record: RunRecord) -> None:
        raise NotImplementedError

    def record(self, run_id: str) -> RunRecord | None:
        raise NotImplementedError

    def update(self, record: RunRecord) -> None:
        raise NotImplementedError

    def status(self, run_id: str) -> RunStatus | None:
        raise NotImplementedError

    def set_status(self, run_id: str, status: RunStatus, only_from: frozenset | None = None) -> bool:
        """Set the status unless the current one is terminal (or not in ``only_from``); True if changed."""
        raise NotImplementedError

    def add(self, run_id: str, kind: str, index: int) -> int:
        """Add ``index`` to the member set ``kind``; returns the set's size (adding twice counts once)."""
        raise NotImplementedError

    def members(self, run_id: str, kind: str) -> set[int]:
        raise NotImplementedError

    def incr(self, run_id: str, key: str) -> int:
        raise NotImplementedError

    def set_time(self, run_id: str, name: str, t: float, only_if_missing: bool = False) -> bool:
        raise NotImplementedError

    def times(self, run_id: str, tasks: bool = False) -> dict[str, float]:
        """Named times (epoch s) of the run; with ``tasks`` also the per-task ``sent:*`` / ``start:*`` ones
        (kept apart: a run of thousands of shards must not slow down ``GET /datasets/{id}``)."""
        raise NotImplementedError

    def add_error(self, run_id: str, error: RunError) -> None:
        raise NotImplementedError

    def add_task_id(self, run_id: str, what: str, task_id: str) -> None:
        """Record the broker's id of a task sent for ``what`` (``plan:3``, ``shard:7``, ...)."""
        raise NotImplementedError

    def task_ids(self, run_id: str) -> list[tuple[str, str]]:
        """Every ``(what, task id)`` sent for the run (a task sent again has several ids)."""
        raise NotImplementedError

    def errors(self, run_id: str) -> list[RunError]:
        raise NotImplementedError

    def list_ids(self, offset: int = 0, limit: int = 50) -> tuple[list[str], int]:
        """Run ids, newest first, and how many runs there are."""
        raise NotImplementedError

    def active_ids(self) -> list[str]:
        """Ids of the runs not in a terminal status."""
        ids, _ = self.list_ids(0, 10**9)
        return [i for i in ids if (s := self.status(i)) is not None and s not in TERMINAL]

    def require(self, run_id: str) -> RunRecord:
        from shared.errors import NotFound

        rec = self.record(run_id)
        if rec is None:
            raise NotFound(f"no dataset run {run_id!r}")
        return rec


def _text(value: Any) -> str | None:
    if value is None:
        return None
    return value.decode() if isinstance(value, bytes) else str(value)


def _str(value: Any) -> str:
    """A Redis reply that is never None (a member, a key, a value read with it) as text."""
    return value.decode() if isinstance(value, bytes) else str(value)


class RedisRunStore(RunStore):
    """Runs in Redis: hash ``P:ID`` (record, status, times), sets ``P:ID:planned|shards``, hash
    ``P:ID:count``, list ``P:ID:errors``, sorted set ``P:index`` (by creation time).

    ``client``: a redis-py style client."""

    def __init__(self, client, prefix: str = "depthgrasp:run"):
        self.r, self.p = client, prefix

    def _k(self, run_id: str, *parts: str) -> str:
        return ":".join([self.p, run_id, *parts])

    def create(self, record: RunRecord) -> None:
        key = self._k(record.id)
        if not self.r.hsetnx(key, "record", record.model_dump_json()):
            raise InvalidInput(f"a run with id {record.id!r} exists already")
        self.r.hset(key, mapping={"status": RunStatus.QUEUED.value, "t:updated": time.time()})
        self.r.zadd(f"{self.p}:index", {record.id: record.created_at})

    def record(self, run_id: str) -> RunRecord | None:
        raw = _text(self.r.hget(self._k(run_id), "record"))
        return None if raw is None else RunRecord.model_validate_json(raw)

    def update(self, record: RunRecord) -> None:
        self.r.hset(self._k(record.id), "record", record.model_dump_json())

    def status(self, run_id: str) -> RunStatus | None:
        raw = _text(self.r.hget(self._k(run_id), "status"))
        return None if raw is None else RunStatus(raw)

    def set_status(self, run_id: str, status: RunStatus, only_from: frozenset | None = None) -> bool:
        key = self._k(run_id)
        with self.r.pipeline() as pipe:
            for _ in range(100):
                try:
                    pipe.watch(key)
                    raw = _text(pipe.hget(key, "status"))
                    current = None if raw is None else RunStatus(raw)
                    if current is None or current in TERMINAL or current == status or \
                            (only_from is not None and current not in only_from):
                        pipe.unwatch()
                        return False
                    pipe.multi()
                    pipe.hset(key, mapping={"status": RunStatus(status).value, "t:updated": time.time()})
                    pipe.execute()
                    return True
                except Exception as exc:  # redis.WatchError: another writer changed it; read again
                    if type(exc).__name__ != "WatchError":
                        raise
        return False

    def add(self, run_id: str, kind: str, index: int) -> int:
        key = self._k(run_id, kind)
        self.r.sadd(key, int(index))
        return int(self.r.scard(key))

    def members(self, run_id: str, kind: str) -> set[int]:
        return {int(_str(m)) for m in self.r.smembers(self._k(run_id, kind))}

    def incr(self, run_id: str, key: str) -> int:
        return int(self.r.hincrby(self._k(run_id, "count"), key, 1))

    def _tk(self, run_id: str, name: str) -> str:
        return self._k(run_id, "tasks") if name.startswith(TASK_TIMES) else self._k(run_id)

    def set_time(self, run_id: str, name: str, t: float, only_if_missing: bool = False) -> bool:
        key = self._tk(run_id, name)
        if only_if_missing:
            return bool(self.r.hsetnx(key, f"t:{name}", t))
        self.r.hset(key, f"t:{name}", t)
        return True

    def times(self, run_id: str, tasks: bool = False) -> dict[str, float]:
        raw = dict(self.r.hgetall(self._k(run_id)))
        if tasks:
            raw.update(self.r.hgetall(self._k(run_id, "tasks")))
        return {_str(k)[2:]: float(_str(v)) for k, v in raw.items() if _str(k).startswith("t:")}

    def add_error(self, run_id: str, error: RunError) -> None:
        self.r.rpush(self._k(run_id, "errors"), error.model_dump_json())

    def errors(self, run_id: str) -> list[RunError]:
        raw = self.r.lrange(self._k(run_id, "errors"), 0, 99)
        return [RunError.model_validate_json(_str(e)) for e in raw]

    def add_task_id(self, run_id: str, what: str, task_id: str) -> None:
        self.r.sadd(self._k(run_id, "task_ids"), f"{what}|{task_id}")

    def task_ids(self, run_id: str) -> list[tuple[str, str]]:
        pairs = (_str(m).split("|", 1) for m in self.r.smembers(self._k(run_id, "task_ids")))
        return sorted((w, i) for w, i in pairs)

    def list_ids(self, offset: int = 0, limit: int = 50) -> tuple[list[str], int]:
        index = f"{self.p}:index"
        ids = [_str(i) for i in self.r.zrevrange(index, offset, offset + limit - 1)]
        return ids, int(self.r.zcard(index))


_SCHEMA = """
CREATE TABLE IF NOT EXISTS runs (id TEXT PRIMARY KEY, created_at REAL, record TEXT, status TEXT);
CREATE TABLE IF NOT EXISTS times (id TEXT, name TEXT, t REAL, PRIMARY KEY (id, name));
CREATE TABLE IF NOT EXISTS members (id TEXT, kind TEXT, idx INTEGER, PRIMARY KEY (id, kind, idx));
CREATE TABLE IF NOT EXISTS counts (id TEXT, key TEXT, n INTEGER, PRIMARY KEY (id, key));
CREATE TABLE IF NOT EXISTS errors (seq INTEGER PRIMARY KEY AUTOINCREMENT, id TEXT, body TEXT);
CREATE TABLE IF NOT EXISTS task_ids (id TEXT, what TEXT, task_id TEXT, PRIMARY KEY (id, task_id));
"""


class SqliteRunStore(RunStore):
    """Runs in one SQLite file (WAL; every call its own short transaction, so processes may share it)."""

    def __init__(self, path: str):
        self.path = str(path)
        with self._db() as db:
            db.executescript(_SCHEMA)

    def _db(self) -> sqlite3.Connection:
        db = sqlite3.connect(self.path, timeout=30)
        db.execute("PRAGMA journal_mode=WAL")
        return db

    def _run(self, sql: str, args: tuple = ()) -> list[tuple]:
        db = self._db()
        try:
            with db:
                return db.execute(sql, args).fetchall()
        finally:
            db.close()

    def create(self, record: RunRecord) -> None:
        try:
            self._run("INSERT INTO runs VALUES (?, ?, ?, ?)",
                      (record.id, record.created_at, record.model_dump_json(), RunStatus.QUEUED.value))
        except sqlite3.IntegrityError:
            raise InvalidInput(f"a run with id {record.id!r} exists already") from None
        self.set_time(record.id, "updated", time.time())

    def record(self, run_id: str) -> RunRecord | None:
        rows = self._run("SELECT record FROM runs WHERE id = ?", (run_id,))
        return RunRecord.model_validate_json(rows[0][0]) if rows else None

    def update(self, record: RunRecord) -> None:
        self._run("UPDATE runs SET record = ? WHERE id = ?", (record.model_dump_json(), record.id))

    def status(self, run_id: str) -> RunStatus | None:
        rows = self._run("SELECT status FROM runs WHERE id = ?", (run_id,))
        return RunStatus(rows[0][0]) if rows else None

    def set_status(self, run_id: str, status: RunStatus, only_from: frozenset | None = None) -> bool:
        allowed = [s.value for s in (only_from if only_from is not None else set(RunStatus) - TERMINAL)
                   if s not in TERMINAL and s != status]
        if not allowed:
            return False
        marks = ",".join("?" * len(allowed))
        db = self._db()
        try:
            with db:
                changed = db.execute(f"UPDATE runs SET status = ? WHERE id = ? AND status IN ({marks})",
                                     (RunStatus(status).value, run_id, *allowed)).rowcount
                if changed:
                    db.execute("INSERT OR REPLACE INTO times VALUES (?, 'updated', ?)", (run_id, time.time()))
        finally:
            db.close()
        return bool(changed)

    def add(self, run_id: str, kind: str, index: int) -> int:
        self._run("INSERT OR IGNORE INTO members VALUES (?, ?, ?)", (run_id, kind, int(index)))
        return int(self._run("SELECT COUNT(*) FROM members WHERE id = ? AND kind = ?", (run_id, kind))[0][0])

    def members(self, run_id: str, kind: str) -> set[int]:
        return {r[0] for r in self._run("SELECT idx FROM members WHERE id = ? AND kind = ?", (run_id, kind))}

    def incr(self, run_id: str, key: str) -> int:
        rows = self._run("INSERT INTO counts VALUES (?, ?, 1) ON CONFLICT (id, key) DO UPDATE SET n = n + 1 "
                         "RETURNING n", (run_id, key))
        return int(rows[0][0])

    def set_time(self, run_id: str, name: str, t: float, only_if_missing: bool = False) -> bool:
        verb = "INSERT OR IGNORE" if only_if_missing else "INSERT OR REPLACE"
        db = self._db()
        try:
            with db:
                return bool(db.execute(f"{verb} INTO times VALUES (?, ?, ?)", (run_id, name, t)).rowcount)
        finally:
            db.close()

    def times(self, run_id: str, tasks: bool = False) -> dict[str, float]:
        rows = self._run("SELECT name, t FROM times WHERE id = ?", (run_id,))
        return {k: v for k, v in rows if tasks or not k.startswith(TASK_TIMES)}

    def add_error(self, run_id: str, error: RunError) -> None:
        self._run("INSERT INTO errors (id, body) VALUES (?, ?)", (run_id, error.model_dump_json()))

    def errors(self, run_id: str) -> list[RunError]:
        rows = self._run("SELECT body FROM errors WHERE id = ? ORDER BY seq LIMIT 100", (run_id,))
        return [RunError.model_validate_json(r[0]) for r in rows]

    def add_task_id(self, run_id: str, what: str, task_id: str) -> None:
        self._run("INSERT OR IGNORE INTO task_ids VALUES (?, ?, ?)", (run_id, what, task_id))

    def task_ids(self, run_id: str) -> list[tuple[str, str]]:
        rows = self._run("SELECT what, task_id FROM task_ids WHERE id = ? ORDER BY what, task_id", (run_id,))
        return [(w, i) for w, i in rows]

    def list_ids(self, offset: int = 0, limit: int = 50) -> tuple[list[str], int]:
        rows = self._run("SELECT id FROM runs ORDER BY created_at DESC, id LIMIT ? OFFSET ?", (limit, offset))
        total = self._run("SELECT COUNT(*) FROM runs")[0][0]
        return [r[0] for r in rows], int(total)


def open_run_store(url: str, redis_client: Callable[[str], Any] | None = None) -> RunStore:
    """The run store at ``url``: ``sqlite:///PATH`` or ``redis://...`` (``redis_client(url)`` builds the
    client: the adapters pass ``redis.Redis.from_url``; ``shared`` never imports redis)."""
    if url.startswith("sqlite:///"):
        from pathlib import Path

        path = Path(url[len("sqlite:///"):]).expanduser()
        path.parent.mkdir(parents=True, exist_ok=True)
        return SqliteRunStore(str(path))
    if url.startswith(("redis://", "rediss://", "unix://")):
        if redis_client is None:
            raise InvalidInput("a redis run store needs a client factory")
        return RedisRunStore(redis_client(url))
    raise InvalidInput(f"unsupported run store URL {url!r} (use redis://... or sqlite:///PATH)")

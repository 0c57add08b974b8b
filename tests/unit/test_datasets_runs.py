"""Run records, status, progress counters and cancel on fakeredis (as the design card asks) and SQLite."""

from __future__ import annotations

import fakeredis
import pytest

from shared.errors import InvalidInput, NotFound, StoreError
from shared.generation.runs import fail_run
from shared.generation.runs_control import cancel_run, delete_run_store, run_progress, run_view
from shared.generation.runstate import (
    PLANNED,
    SHARDS,
    RedisRunStore,
    RunRecord,
    RunStatus,
    SqliteRunStore,
    open_run_store,
)
from shared.generation.spec import DatasetSpec


@pytest.fixture(params=["fakeredis", "sqlite"])
def runs(request, tmp_path):
    if request.param == "fakeredis":
        return RedisRunStore(fakeredis.FakeRedis())
    return SqliteRunStore(str(tmp_path / "runs.sqlite"))


def _record(run_id="ds-1", created=100.0, **kw) -> RunRecord:
    spec = DatasetSpec(objects="a,b", samples_per_object=10, shard_size=4)
    base = dict(id=run_id, spec=spec, store=f"/stores/{run_id}.zarr", plan_cache="/stores/plan-cache",
                created_at=created, num_objects=2, num_shards=5, num_samples=20)
    base.update(kw)
    return RunRecord(**base)


def test_run_record_round_trip_and_listing(runs):
    for i in range(5):
        runs.create(_record(f"ds-{i}", created=100.0 + i))
    assert runs.record("ds-3") == _record("ds-3", created=103.0)
    assert runs.record("nope") is None and runs.status("nope") is None
    with pytest.raises(InvalidInput, match="exists"):
        runs.create(_record("ds-0"))
    ids, total = runs.list_ids(0, 2)
    assert ids == ["ds-4", "ds-3"] and total == 5
    assert runs.list_ids(4, 10) == (["ds-0"], 5)
    with pytest.raises(NotFound):
        runs.require("nope")


def test_status_transitions_and_terminal_states_stick(runs):
    runs.create(_record())
    assert runs.status("ds-1") == RunStatus.QUEUED
    assert not runs.set_status("ds-1", RunStatus.RENDERING, only_from=frozenset({RunStatus.PLANNING}))
    assert runs.set_status("ds-1", RunStatus.PLANNING, only_from=frozenset({RunStatus.QUEUED}))
    assert runs.set_status("ds-1", RunStatus.RENDERING)
    assert cancel_run(runs, "ds-1") == RunStatus.CANCELLED
    # a late task cannot revive a cancelled run
    assert not runs.set_status("ds-1", RunStatus.DONE)
    fail_run(runs, "ds-1", "depthgrasp.generate_shard", "boom", 3)
    assert runs.status("ds-1") == RunStatus.CANCELLED
    [err] = runs.errors("ds-1")
    assert (err.task, err.item, err.message) == ("depthgrasp.generate_shard", 3, "boom")
    assert "ds-1" not in runs.active_ids()


def test_failed_run_keeps_its_error(runs):
    runs.create(_record())
    fail_run(runs, "ds-1", "depthgrasp.plan_run_object", "the planner found no grasp", 1)
    view = run_view(runs, "ds-1")
    assert view.status == RunStatus.FAILED and view.errors[0].item == 1


def test_progress_counters_are_idempotent(runs):
    runs.create(_record())
    assert runs.add("ds-1", SHARDS, 2) == 1
    assert runs.add("ds-1", SHARDS, 2) == 1  # a redelivered task counts once
    assert runs.add("ds-1", SHARDS, 4) == 2
    runs.add("ds-1", PLANNED, 0)
    assert runs.incr("ds-1", "starts:2") == 1 and runs.incr("ds-1", "starts:2") == 2
    assert runs.set_time("ds-1", "rendering", 110.0, only_if_missing=True)
    assert not runs.set_time("ds-1", "rendering", 999.0, only_if_missing=True)
    p = run_progress(runs, runs.record("ds-1"), now=120.0)
    # shard 2 holds samples 8..11 (4), shard 4 the last 4 (16..19): 8 of 20 written in 10 s
    assert (p.shards_done, p.shards_total, p.samples_written, p.samples_total) == (2, 5, 8, 20)
    assert (p.objects_planned, p.objects_total) == (1, 2)
    assert p.samples_per_s == pytest.approx(0.8) and p.eta_s == pytest.approx(15.0)


def test_delete_only_an_owned_ended_store(runs, tmp_path):
    root = tmp_path / "stores"
    (root / "ds-1.zarr").mkdir(parents=True)
    attrs = '{"run_id": "ds-1", "format": "depthgrasp-sample-store", "schema_version": 1}'
    (root / "ds-1.zarr" / "zarr.json").write_text('{"zarr_format": 3, "node_type": "group", '
                                                  f'"attributes": {attrs}}}')
    runs.create(_record(store=str(root / "ds-1.zarr"), store_owned=True))
    with pytest.raises(StoreError, match="cancel it"):
        delete_run_store(runs, "ds-1", str(root), confirm="ds-1")
    cancel_run(runs, "ds-1")
    with pytest.raises(InvalidInput, match="confirm"):
        delete_run_store(runs, "ds-1", str(root), confirm="yes")
    # given by the client: never deleted
    runs.create(_record("ds-2", store=str(tmp_path / "mine"), store_owned=False))
    (tmp_path / "mine").mkdir()
    cancel_run(runs, "ds-2")
    with pytest.raises(StoreError, match="not deleted"):
        delete_run_store(runs, "ds-2", str(root), confirm="ds-2")
    assert (tmp_path / "mine").is_dir()
    # a store whose attributes name another run: kept
    (root / "ds-3.zarr").mkdir()
    (root / "ds-3.zarr" / "zarr.json").write_text('{"zarr_format": 3, "node_type": "group", '
                                                  '"attributes": {"run_id": "other"}}')
    runs.create(_record("ds-3", store=str(root / "ds-3.zarr"), store_owned=True))
    cancel_run(runs, "ds-3")
    with pytest.raises(StoreError, match="does not name"):
        delete_run_store(runs, "ds-3", str(root), confirm="ds-3")
    assert (root / "ds-3.zarr").is_dir()
    assert delete_run_store(runs, "ds-1", str(root), confirm="ds-1")["deleted"]
    assert not (root / "ds-1.zarr").exists() and runs.status("ds-1") == RunStatus.CANCELLED


def test_open_run_store_urls(tmp_path):
    assert isinstance(open_run_store(f"sqlite:///{tmp_path}/r/runs.sqlite"), SqliteRunStore)
    store = open_run_store("redis://127.0.0.1:6379/9", redis_client=lambda url: fakeredis.FakeRedis())
    assert isinstance(store, RedisRunStore)
    with pytest.raises(InvalidInput):
        open_run_store("ftp://x")


def test_cancel_revokes_only_the_tasks_whose_work_is_not_done(runs):
    runs.create(_record("ds-1", num_objects=2, num_shards=3))
    for what, task_id in [("start", "t-start"), ("plan:0", "t-p0"), ("plan:1", "t-p1"), ("shard:0", "t-s0"),
                          ("shard:1", "t-s1"), ("shard:1", "t-s1-again"), ("shard:2", "t-s2")]:
        runs.add_task_id("ds-1", what, task_id)
    runs.add("ds-1", PLANNED, 0)
    runs.add("ds-1", SHARDS, 0)
    revoked = []
    assert cancel_run(runs, "ds-1", revoke=revoked.append) == RunStatus.CANCELLED
    assert revoked == [["t-p1", "t-s1", "t-s1-again", "t-s2"]]  # start ran, object 0 planned, shard 0 done
    assert cancel_run(runs, "ds-1", revoke=revoked.append) == RunStatus.CANCELLED  # again: same ids
    runs.create(_record("ds-2"))
    runs.set_status("ds-2", RunStatus.DONE)
    assert cancel_run(runs, "ds-2", revoke=revoked.append) == RunStatus.DONE and len(revoked) == 2

"""The run coordinator's task DAG driven in-process (no broker): the same bytes as ``depthgrasp generate``.

Determinism: a run through the coordinator (objects planned by their own tasks, shards rendered before later
objects are planned, cold or warm shared plan cache, any order) writes bit-identical arrays to a local
``generate_local`` run of the same spec; lost tasks are sent again by ``reconcile_run``.
"""

from __future__ import annotations

from collections import deque

import numpy as np
import pytest
import trimesh

from shared.generation import runs as R
from shared.generation.local import generate_local
from shared.generation.runs_control import cancel_run, run_view, submit_run
from shared.generation.runs_reconcile import reconcile_run
from shared.generation.runstate import RunRecord, RunStatus, SqliteRunStore
from shared.generation.spec import DatasetSpec
from shared.store.reader import SampleStore
from shared.store.verify import verify_store


@pytest.fixture(scope="module")
def objects_home(tmp_path_factory):
    home = tmp_path_factory.mktemp("dag_home")
    mp = pytest.MonkeyPatch()
    mp.setenv("DEPTHGRASP_HOME", str(home))
    from shared.objects.catalogue import Catalogue

    meshes = tmp_path_factory.mktemp("dag_meshes")
    trimesh.creation.box(extents=(0.05, 0.035, 0.09)).export(meshes / "dagbox.stl")
    trimesh.creation.cylinder(radius=0.022, height=0.1, sections=24).export(meshes / "dagcyl.stl")
    Catalogue().add(meshes / "dagbox.stl", name="dagbox", split="dag")
    Catalogue().add(meshes / "dagcyl.stl", name="dagcyl", split="dag")
    yield home
    mp.undo()


@pytest.fixture
def home(objects_home, monkeypatch):
    monkeypatch.setenv("DEPTHGRASP_HOME", str(objects_home))
    return objects_home


def spec(**kw) -> DatasetSpec:
    base = dict(objects="dagbox,dagcyl", samples_per_object=6, shard_size=4, grasps_per_object=12,
                planner="antipodal", seed=5, camera={"width": 64, "height": 64, "fx": 150.0, "fy": 150.0,
                                                     "cx": 31.5, "cy": 31.5})
    base.update(kw)
    return DatasetSpec(**base)


class Inline:
    """A FIFO of sent tasks run in this process; ``drop`` loses the first sends of the given task names."""

    def __init__(self, runs, drop: dict | None = None):
        self.runs, self.queue, self.drop, self.log = runs, deque(), dict(drop or {}), []

    def send(self, task: str, payload: dict) -> None:
        if self.drop.get(task, 0) > 0:
            self.drop[task] -= 1
            return
        self.queue.append((task, payload))

    def plan(self) -> None:
        """Run the plan tasks at the head of the queue; the render tasks they send stay queued."""
        while self.queue and self.queue[0][0] == R.PLAN:
            _, p = self.queue.popleft()
            R.plan_run_object(self.runs, p["run_id"], p["object_index"], self.send)

    def run(self, order=None) -> None:
        while self.queue:
            task, p = self.queue.pop() if order == "lifo" else self.queue.popleft()
            self.log.append(task)
            if task == R.START:
                R.start_run(self.runs, p["run_id"], self.send)
            elif task == R.PLAN:
                R.plan_run_object(self.runs, p["run_id"], p["object_index"], self.send)
            elif task == R.RENDER:
                R.render_run_shard(self.runs, p["run_id"], p["shard_index"], self.send)
            elif task == R.FINALIZE:
                R.finalize_run(self.runs, p["run_id"])


def started_run(tmp_path, seed: int, drop: dict | None = None) -> tuple[SqliteRunStore, RunRecord, Inline]:
    """A run of ``spec(seed=seed)`` (run store ``tmp_path/runs.sqlite``) whose start task ran: the run
    store, its record and the queue that holds the tasks it sent (``drop``: see :class:`Inline`)."""
    runs = SqliteRunStore(str(tmp_path / "runs.sqlite"))
    rec = submit_run(runs, spec(seed=seed), str(tmp_path / "stores"))
    queue = Inline(runs, drop)
    R.start_run(runs, rec.id, queue.send)
    return runs, rec, queue


def arrays(url: str) -> dict:
    store = SampleStore(url)
    out = {name: np.asarray(store.array(name)[...]) for name in store.array_names}
    out["planning"] = np.concatenate([store.planned_grasps(i) for i in range(len(store.objects))])
    return out


def test_coordinated_runs_match_local_generation_bit_for_bit(home, tmp_path):
    local = str(tmp_path / "local.zarr")
    generate_local(spec(), local, workers=1, progress=False)  # plans into HOME/cache/grasps
    runs = SqliteRunStore(str(tmp_path / "runs.sqlite"))
    root = str(tmp_path / "stores")
    a = submit_run(runs, spec(), root, run_id="ds-cold")  # cold shared cache
    ex = Inline(runs)
    R.start_run(runs, a.id, ex.send)
    ex.run(order="lifo")  # shards and plans interleaved, newest first
    b = submit_run(runs, spec(), root, run_id="ds-warm")  # warm cache
    ex2 = Inline(runs)
    R.start_run(runs, b.id, ex2.send)
    ex2.run()
    assert ex.log.count(R.RENDER) == 3 and ex.log[-1] == R.FINALIZE
    want = arrays(local)
    for rec in (a, b):
        assert runs.status(rec.id) == RunStatus.DONE
        assert verify_store(rec.store, expect_samples=12).ok
        got = arrays(rec.store)
        assert set(got) == set(want)
        for name in want:
            assert got[name].tobytes() == want[name].tobytes(), (rec.id, name)
    view = run_view(runs, a.id)
    assert view.progress.samples_written == 12 and view.progress.shards_done == 3
    assert view.progress.objects_planned == 2 and SampleStore(a.store).attrs["run_id"] == a.id


def test_lost_tasks_are_sent_again_and_the_run_completes(home, tmp_path):
    runs = SqliteRunStore(str(tmp_path / "runs.sqlite"))
    ex = Inline(runs, drop={R.START: 1})
    rec = submit_run(runs, spec(seed=6), str(tmp_path / "stores"), send=ex.send)
    # the start task is lost: nothing happens until the coordinator looks again
    ex.run()
    assert runs.record(rec.id).num_shards == 0
    assert reconcile_run(runs, rec.id, ex.send, stale_after_s=3600)["sent"] == []
    reconcile_run(runs, rec.id, ex.send, stale_after_s=0.0)
    ex.run()
    assert runs.record(rec.id).num_shards == 3
    # now lose one plan task and two render tasks
    ex2 = Inline(runs, drop={R.PLAN: 1, R.RENDER: 2})
    runs2 = submit_run(runs, spec(seed=7), str(tmp_path / "stores"))
    R.start_run(runs, runs2.id, ex2.send)
    ex2.run()
    assert runs.status(runs2.id) in (RunStatus.PLANNING, RunStatus.RENDERING)
    for _ in range(4):
        reconcile_run(runs, runs2.id, ex2.send, stale_after_s=0.0)
        ex2.run()
    assert runs.status(runs2.id) == RunStatus.DONE and runs.status(rec.id) == RunStatus.DONE
    assert verify_store(runs2.store, expect_samples=12).ok


def test_cancel_stops_every_later_task(home, tmp_path):
    runs, rec, ex = started_run(tmp_path, seed=8)
    cancel_run(runs, rec.id)
    ex.run()
    assert ex.log.count(R.RENDER) == 0 and runs.status(rec.id) == RunStatus.CANCELLED
    assert reconcile_run(runs, rec.id, ex.send, stale_after_s=0.0)["sent"] == []


def test_unknown_hand_or_object_is_refused_with_the_known_names(home, tmp_path):
    from shared.errors import InvalidInput

    runs = SqliteRunStore(str(tmp_path / "runs.sqlite"))
    with pytest.raises(InvalidInput, match="known hands: .*panda"):
        submit_run(runs, spec(hand="robotiq"), str(tmp_path))
    with pytest.raises(InvalidInput, match="not a path"):
        submit_run(runs, spec(hand="../../etc/panda.yaml"), str(tmp_path))
    with pytest.raises(InvalidInput):
        submit_run(runs, spec(objects="no-such-object-xyz"), str(tmp_path))
    assert runs.list_ids() == ([], 0)


def test_a_fresh_plan_equals_the_cached_plan_exactly(home, tmp_path):
    from shared.grasping.cache import planned_grasps
    from shared.hands import load_hand
    from shared.objects.catalogue import Catalogue

    obj, hand = Catalogue().load("dagcyl"), load_hand("panda")
    cold = planned_grasps(obj, hand, "antipodal", 8, seed=9, cache_url=str(tmp_path / "c"))
    warm = planned_grasps(obj, hand, "antipodal", 8, seed=9, cache_url=str(tmp_path / "c"))
    assert np.stack([g.pose for g in cold]).tobytes() == np.stack([g.pose for g in warm]).tobytes()


def test_a_busy_queue_is_not_flooded_but_a_dead_workers_shard_is_resent(home, tmp_path):
    import time

    runs, rec, held = started_run(tmp_path, seed=11)
    held.plan()
    renders = [p for t, p in held.queue if t == R.RENDER]
    assert len(renders) == 3
    now = time.time()
    # the run is active (a task just ended): queued shards are not resent however long they wait
    runs.set_time(rec.id, "active", now)
    assert reconcile_run(runs, rec.id, held.send, stale_after_s=100, now=now + 50)["sent"] == []
    # shard 1 started (after it was sent) and never finished while others kept the run active: its worker
    # died, it is sent again; so is shard 0, sent before it and never started (queues are FIFO: a worker
    # took it and died before recording its start); shard 2, sent after shard 1, is still queued
    runs.set_time(rec.id, "start:shard:1", now + 1)
    runs.set_time(rec.id, "active", now + 140)
    assert reconcile_run(runs, rec.id, held.send, stale_after_s=100, now=now + 150)["sent"] == [
        "shard:0", "shard:1"]
    # nothing at all happens for longer than stale_after_s: the queue lost its tasks, all are sent again
    sent = reconcile_run(runs, rec.id, held.send, stale_after_s=100, now=now + 500)["sent"]
    assert set(sent) == {"shard:0", "shard:1", "shard:2"}


def test_a_run_into_a_given_store_renders_its_damaged_shard_again(home, tmp_path):
    from shared.store.location import StoreLocation

    url = str(tmp_path / "given.zarr")
    generate_local(spec(seed=8), url, workers=1, progress=False)
    before = arrays(url)
    loc = StoreLocation.parse(url)
    chunk = loc.join("depth/c/1/0/0")
    data = bytearray(loc.filesystem().cat_file(chunk))
    data[len(data) // 2] ^= 0xFF
    loc.filesystem().pipe_file(chunk, bytes(data))
    assert not verify_store(url).ok
    runs = SqliteRunStore(str(tmp_path / "runs.sqlite"))
    rec = submit_run(runs, spec(seed=8), str(tmp_path / "stores"), store=url)
    ex = Inline(runs)
    assert R.start_run(runs, rec.id, ex.send)["repaired_shards"] == [1]
    ex.run()
    assert ex.log.count(R.RENDER) == 1 and ex.log[-1] == R.FINALIZE  # only the damaged shard is rendered
    assert runs.status(rec.id) == RunStatus.DONE and verify_store(url, expect_samples=12).ok
    after = arrays(url)
    assert all(after[k].tobytes() == before[k].tobytes() for k in before)


def test_a_started_task_whose_lease_is_not_renewed_is_sent_again_soon(home, tmp_path):
    import time

    runs, rec, held = started_run(tmp_path, seed=12)
    held.plan()
    now = time.time()
    runs.set_time(rec.id, "active", now)
    runs.set_time(rec.id, "start:shard:0", now)  # a worker took shard 0 ...
    runs.set_time(rec.id, "beat:shard:0", now + 20)  # ... and renewed its lease 20 s later
    kw = dict(stale_after_s=600, lease_s=30)
    assert reconcile_run(runs, rec.id, held.send, now=now + 45, **kw)["sent"] == []  # lease until now + 50
    # its worker was killed: no beat after now + 20, the lease ends at now + 50; the other shards (sent,
    # never started, the run not idle for 600 s) are left alone
    assert reconcile_run(runs, rec.id, held.send, now=now + 55, **kw)["sent"] == ["shard:0"]
    assert reconcile_run(runs, rec.id, held.send, now=now + 90, **kw)["sent"] == []  # sent again: waits
    held.run()
    assert runs.status(rec.id) == RunStatus.DONE and verify_store(rec.store, expect_samples=12).ok


def test_a_task_taken_off_the_queue_and_lost_before_it_started_is_sent_again(home, tmp_path):
    """A worker killed after taking a task and before recording its start leaves no trace; a task sent
    after it (same FIFO queue) that started over a lease ago shows it was taken."""
    import time

    runs, rec, held = started_run(tmp_path, seed=16)
    held.plan()
    now = time.time()
    runs.set_time(rec.id, "active", now)
    runs.set_time(rec.id, "start:shard:2", now + 1)  # the last one sent started; shards 0 and 1 never did
    kw = dict(stale_after_s=600, lease_s=30)
    runs.set_time(rec.id, "beat:shard:2", now + 20)
    assert reconcile_run(runs, rec.id, held.send, now=now + 20, **kw)["sent"] == []  # within a lease
    runs.set_time(rec.id, "beat:shard:2", now + 40)
    assert reconcile_run(runs, rec.id, held.send, now=now + 45, **kw)["sent"] == ["shard:0", "shard:1"]


def test_a_running_task_renews_its_lease(home, tmp_path):
    import time

    runs = SqliteRunStore(str(tmp_path / "runs.sqlite"))
    rec = submit_run(runs, spec(seed=13), str(tmp_path / "stores"))
    with R.task_lease(runs, rec.id, "shard:2", lease_s=0.2):
        time.sleep(0.5)
    times = runs.times(rec.id, tasks=True)
    assert times["beat:shard:2"] - times["start:shard:2"] >= 0.1
    assert "beat:shard:2" not in runs.times(rec.id)  # per-task times stay out of GET /datasets/{id}
    time.sleep(0.2)
    assert runs.times(rec.id, tasks=True)["beat:shard:2"] == times["beat:shard:2"]  # the thread stopped


def test_render_tasks_verify_their_own_shard_and_finalize_reads_only_the_markers(home, tmp_path,
                                                                                  monkeypatch):
    import shared.store.verify as V
    from shared.errors import StoreError
    from shared.generation.runstate import VERIFIED
    from shared.store.location import StoreLocation
    from shared.store.writer import read_marker

    calls = []
    real = V.verify_shard
    monkeypatch.setattr(V, "verify_shard", lambda store, i: calls.append(i) or real(store, i))
    runs, rec, ex = started_run(tmp_path, seed=14, drop={R.FINALIZE: 1})
    ex.run()
    assert sorted(calls) == [0, 1, 2] and runs.members(rec.id, VERIFIED) == {0, 1, 2}
    assert R.finalize_run(runs, rec.id)["ok"] and sorted(calls) == [0, 1, 2]  # finalize: markers only
    assert runs.status(rec.id) == RunStatus.DONE and verify_store(rec.store, expect_samples=12).ok
    # a shard that does not read back as written: pending again, the task fails with the problem
    monkeypatch.setattr(V, "verify_shard", lambda store, i: ["data does not match the digest"] if i == 1
                        else real(store, i))
    bad = submit_run(runs, spec(seed=15), str(tmp_path / "stores"))
    ex = Inline(runs)
    R.start_run(runs, bad.id, ex.send)
    with pytest.raises(StoreError, match="shard 1 does not verify after writing"):
        ex.run()
    assert read_marker(StoreLocation.parse(bad.store), 1) is None and 1 not in runs.members(bad.id, VERIFIED)

"""The generation service end to end: ``POST /datasets`` on a live ``depthgrasp serve`` with real worker
subprocesses, on the real Redis at 127.0.0.1:6379 (database 11) and on the embedded default (no Redis).

Fault tests: one of two workers SIGKILLed in the middle of a render task, on Redis and on the embedded
broker (the run still completes with exactly the requested samples and verifies, within seconds: the dead
task's lease expires, not the 600 s stale timeout); a task that always fails ends the run failed with its
error; cancel revokes the pending tasks and none of them renders.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest
import trimesh

from shared.store.reader import SampleStore
from shared.store.verify import verify_store
from tests.integration.celery_support import redis_up
from tests.integration.service_support import Server, Worker, service_env, tiny_body, wait_for

REDIS_DB = "redis://127.0.0.1:6379/11"
TERMINAL = ("done", "failed", "cancelled")


@pytest.fixture
def home(tmp_path, monkeypatch):
    """A home whose catalogue holds two generated meshes (every service process reads it)."""
    home = tmp_path / "home"
    monkeypatch.setenv("DEPTHGRASP_HOME", str(home))
    from shared.objects.catalogue import Catalogue

    trimesh.creation.box(extents=(0.05, 0.035, 0.09)).export(tmp_path / "svcbox.stl")
    trimesh.creation.cylinder(radius=0.022, height=0.1, sections=24).export(tmp_path / "svccyl.stl")
    Catalogue().add(tmp_path / "svcbox.stl", name="svcbox", split="svc")
    Catalogue().add(tmp_path / "svccyl.stl", name="svccyl", split="svc")
    return home


@pytest.fixture
def redis_service(home, tmp_path):
    """A live API and two workers on Redis database 11 (flushed first); skips without Redis."""
    if not redis_up():
        pytest.skip("Redis is not running at 127.0.0.1:6379")
    import redis

    redis.Redis.from_url(REDIS_DB).flushdb()
    # neither the stale timeout nor Redis' visibility timeout comes into play here: a dead task's lease does
    env = service_env(home, REDIS_DB, DEPTHGRASP_STORE_ROOT=str(tmp_path / "stores"),
                      DEPTHGRASP_STALE_AFTER_S="600", DEPTHGRASP_VISIBILITY_TIMEOUT_S="600")
    workers = [Worker(env, tmp_path / f"worker{i}.log") for i in range(2)]
    server = Server(env, tmp_path / "serve.log", workers=0)
    yield server, workers
    server.stop()
    for w in workers:
        w.stop()
    redis.Redis.from_url(REDIS_DB).flushdb()


def _run(server, run_id):
    return server.client.get(f"/datasets/{run_id}").json()


def _post(server, body) -> str:
    r = server.client.post("/datasets", json=body)
    assert r.status_code == 202, r.text
    return r.json()["id"]


@pytest.mark.redis
@pytest.mark.slow
def test_four_shard_run_through_the_api_on_two_workers(redis_service):
    server, workers = redis_service
    run_id = _post(server, tiny_body("svcbox,svccyl", 8, 4))
    run = wait_for(lambda: _run(server, run_id), lambda r: r["status"] in TERMINAL, 180, "the run")
    assert run["status"] == "done", (run.get("errors"), run.get("progress"))
    p = run["progress"]
    assert (p["shards_done"], p["samples_written"], p["objects_planned"]) == (4, 16, 2)
    assert verify_store(run["store"], expect_samples=16).ok
    assert SampleStore(run["store"]).attrs["run"]["status"] == "done"
    assert sum(w.shards_done() for w in workers) >= 4
    assert all(w.shards_done() > 0 for w in workers), [w.shards_done() for w in workers]
    listed = server.client.get("/datasets").json()
    assert listed["total"] == 1 and listed["items"][0]["id"] == run_id


@pytest.mark.redis
@pytest.mark.slow
def test_sigkill_a_worker_mid_render_and_the_run_still_completes(redis_service):
    server, workers = redis_service
    # 6 shards of 16 samples: long enough to catch a worker inside one
    run_id = _post(server, tiny_body("svcbox,svccyl", 48, 16, seed=2))
    killed = _kill_one_mid_render(server, workers, run_id)
    run = wait_for(lambda: _run(server, run_id), lambda r: r["status"] in TERMINAL, 240, "the run")
    assert run["status"] == "done", (run.get("errors"), run.get("progress"))
    assert time.monotonic() - killed < 120  # the lease (4 s), not the 600 s stale / visibility timeouts
    assert run["progress"]["samples_written"] == 96
    report = verify_store(run["store"], expect_samples=96)
    assert report.ok and report.verified_samples == 96, report


def _kill_one_mid_render(server, workers, run_id):
    victim = wait_for(lambda: next((w for w in workers if w.running_shard_task()), None),
                      lambda w: w is not None, 120, "a worker inside a render task", step_s=0.05)
    victim.kill()
    return time.monotonic()


@pytest.mark.slow
def test_embedded_sigkill_a_worker_mid_render_and_its_lease_resends_the_shard(home, tmp_path):
    env = service_env(home, None, DEPTHGRASP_STALE_AFTER_S="600")
    workers = [Worker(env, tmp_path / f"worker{i}.log") for i in range(2)]
    server = Server(env, tmp_path / "serve.log", workers=0)
    try:
        run_id = _post(server, tiny_body("svcbox,svccyl", 48, 16, seed=3))
        killed = _kill_one_mid_render(server, workers, run_id)
        run = wait_for(lambda: _run(server, run_id), lambda r: r["status"] in TERMINAL, 120, "the run")
        assert run["status"] == "done", (run.get("errors"), run.get("progress"))
        assert time.monotonic() - killed < 120  # the lease (4 s), not the stale timeout (600 s)
        report = verify_store(run["store"], expect_samples=96)
        assert report.ok and report.verified_samples == 96, report
    finally:
        server.stop()
        for w in workers:
            w.stop()


@pytest.mark.redis
@pytest.mark.slow
def test_cancel_revokes_the_pending_tasks_and_none_of_them_renders(redis_service):
    from shared.store.location import StoreLocation
    from shared.store.writer import completed_shards

    server, workers = redis_service
    body = tiny_body("svcbox,svccyl", 160, 16, seed=5)
    del body["camera"]  # 200 x 200: 20 shards that each take a while
    run_id = _post(server, body)
    wait_for(lambda: sum(w.shards_done() for w in workers), lambda n: n >= 1, 180, "a first shard",
             step_s=0.05)
    r = server.client.post(f"/datasets/{run_id}/cancel")
    assert r.status_code == 200 and r.json()["status"] == "cancelled"
    started = sum(w.received() for w in workers)  # every task that may have begun before the cancel
    # the workers drain their queue: revoked tasks are discarded, any other returns at once
    for _ in range(2):
        wait_for(lambda: any(w.running_shard_task() for w in workers), lambda busy: not busy, 60, "idle")
        time.sleep(3)
    run = _run(server, run_id)
    assert run["status"] == "cancelled"
    done = completed_shards(StoreLocation.parse(run["store"]), 20)
    assert len(done) <= started < 20, (done, started)
    # the pending tasks were stopped: discarded as revoked, or (where a worker took one before the revoke
    # broadcast reached it) returned at once for the cancelled run, without rendering
    stopped = sum(w.revoked() + w.skipped_cancelled() for w in workers)
    assert stopped >= 1, [w.text()[-1500:] for w in workers]


@pytest.mark.redis
def test_a_task_that_always_fails_fails_the_run_with_its_error(redis_service):
    server, _ = redis_service
    # an object smaller than the pixel minimum in every view: every render task raises InvalidInput
    body = tiny_body("svcbox", 4, 4, camera={"width": 64, "height": 64, "fx": 20.0, "fy": 20.0, "cx": 31.5,
                                             "cy": 31.5})
    run_id = _post(server, body)
    run = wait_for(lambda: _run(server, run_id), lambda r: r["status"] in TERMINAL, 120, "the run")
    assert run["status"] == "failed"
    [err] = run["errors"][:1]
    assert err["task"] == "depthgrasp.generate_shard" and "fewer than" in err["message"]


@pytest.mark.slow
def test_embedded_default_completes_a_run_without_redis(home, tmp_path):
    env = service_env(home, None)
    server = Server(env, tmp_path / "serve.log", workers=1)
    try:
        run_id = _post(server, tiny_body("svcbox,svccyl", 4, 4))
        run = wait_for(lambda: _run(server, run_id), lambda r: r["status"] in TERMINAL, 180, "the run")
        assert run["status"] == "done", (run, (tmp_path / "serve.log").read_text()[-3000:])
        assert verify_store(run["store"], expect_samples=8).ok
        assert run["store"].startswith(str(home))
        # the CLI client on the same API
        listed = json.loads(_cli(env, "datasets", "list", "--api", server.url, "--json").stdout)
        assert listed["items"][0]["id"] == run_id
        shown = _cli(env, "datasets", "show", run_id, "--follow", "--api", server.url, "--json")
        assert json.loads(shown.stdout)["progress"]["samples_written"] == 8
        refused = _cli(env, "datasets", "delete", run_id, "--api", server.url, check=False)
        assert refused.returncode == 2 and "--yes" in refused.stderr
        _cli(env, "datasets", "delete", run_id, "--yes", "--api", server.url)
        assert not Path(run["store"]).exists()
    finally:
        server.stop()


def _cli(env, *args, check=True):
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-m", "services.cli.main", *args], env=env, capture_output=True,
                         text=True, timeout=300)
    if check:
        assert out.returncode == 0, (args, out.stdout[-2000:], out.stderr[-2000:])
    return out


@pytest.mark.slow
def test_generate_enqueue_runs_on_workers_through_the_embedded_broker(home, tmp_path):
    env = service_env(home, None)
    worker = Worker(env, tmp_path / "worker.log")
    try:
        out = _cli(env, "generate", "--enqueue", "--objects", "svcbox", "--samples-per-object", "4",
                   "--shard-size", "2", "--planner", "antipodal", "--grasps-per-object", "12",
                   "--out", str(tmp_path / "enq.zarr"), "--json")
        run = json.loads(out.stdout)
        assert run["status"] == "done" and not run["store_owned"]
        assert worker.shards_done() == 2
        assert verify_store(str(tmp_path / "enq.zarr"), expect_samples=4).ok
    finally:
        worker.stop()


@pytest.mark.slow
def test_redis_restart_without_persistence_mid_run_and_the_run_completes(home, tmp_path):
    """A private Redis (no persistence) killed and restarted mid-run drops its queued tasks; the runs live
    in SQLite here, so the coordinator sends the lost tasks again from the store's markers."""
    import shutil
    import subprocess
    import time

    from tests.integration.service_support import free_port

    if shutil.which("redis-server") is None:
        pytest.skip("redis-server is not installed")
    port = free_port()
    cmd = ["redis-server", "--port", str(port), "--bind", "127.0.0.1", "--save", "", "--appendonly", "no"]

    def start_redis():
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        wait_for(lambda: subprocess.run(["redis-cli", "-p", str(port), "ping"], capture_output=True,
                                        text=True).stdout.strip(), lambda out: out == "PONG", 20, "redis")
        return proc

    redis_proc = start_redis()
    env = service_env(home, f"redis://127.0.0.1:{port}/0", DEPTHGRASP_STORE_ROOT=str(tmp_path / "stores"),
                      DEPTHGRASP_RUNS_URL=f"sqlite:///{tmp_path / 'runs.sqlite'}")
    workers = [Worker(env, tmp_path / f"worker{i}.log") for i in range(2)]
    server = Server(env, tmp_path / "serve.log", workers=0)
    try:
        run_id = _post(server, tiny_body("svcbox,svccyl", 48, 8, seed=4))
        wait_for(lambda: _run(server, run_id)["progress"]["shards_done"], lambda n: n >= 1, 180,
                 "a first shard")
        redis_proc.kill()
        redis_proc.wait()
        time.sleep(2)
        redis_proc = start_redis()
        run = wait_for(lambda: _run(server, run_id), lambda r: r["status"] in TERMINAL, 300, "the run")
        assert run["status"] == "done", (run.get("errors"), run.get("progress"))
        assert verify_store(run["store"], expect_samples=96).ok
    finally:
        server.stop()
        for w in workers:
            w.stop()
        redis_proc.kill()
        redis_proc.wait()

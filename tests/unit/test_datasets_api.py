"""``/datasets`` on fakeredis: the API's use of Redis (run records, counters, cancel), keys, validation.

The broker side is a recorder of sent tasks (``send_task``): which tasks the API enqueues is what is tested
here; real workers run the tasks in tests/integration/test_datasets_service.py.
"""

from __future__ import annotations

import fakeredis
import pytest

from services.api.runs_backend import RunsBackend
from shared.generation.runstate import SHARDS, RedisRunStore, RunStatus
from shared.generation.settings import GenerationSettings
from tests.unit.api_support import SentTasks, backend_client

KEY = "s3cret-key"


@pytest.fixture
def api(tmp_path):
    redis = fakeredis.FakeRedis()
    backend = RunsBackend(settings=GenerationSettings(broker_url="redis://fake:6379/0",
                                                      store_root=str(tmp_path / "stores")),
                          runs=RedisRunStore(redis), celery=SentTasks())
    with backend_client(backend, KEY) as client:
        yield client, backend, redis


def test_post_datasets_records_the_run_in_redis_and_enqueues_its_start(api):
    client, backend, redis = api
    r = client.post("/datasets", json={"objects": ["pb-duck"], "samples_per_object": 8, "shard_size": 4,
                                       "seed": 3})
    assert r.status_code == 202, r.text
    run_id = r.json()["id"]
    assert r.headers["location"] == f"/datasets/{run_id}"
    assert backend.celery.sent == [("depthgrasp.start_run", {"run_id": run_id}, "plan")]
    assert redis.hget(f"depthgrasp:run:{run_id}", "status") == b"queued"
    assert redis.zscore("depthgrasp:run:index", run_id) is not None
    body = client.get(f"/datasets/{run_id}").json()
    assert body["status"] == "queued" and body["spec"]["objects"] == "pb-duck"
    assert body["store"].endswith(f"stores/{run_id}.zarr") and body["store_owned"]
    # a worker's counters show through the API (as after an API restart: state is in Redis)
    backend.runs.add(run_id, SHARDS, 0)
    backend.runs.set_time(run_id, "rendering", 1.0)
    p = client.get(f"/datasets/{run_id}").json()["progress"]
    assert p["shards_done"] == 1 and p["samples_written"] == 0  # sizes unknown until the store is prepared


def test_list_cancel_and_delete(api):
    client, backend, _ = api
    ids = [client.post("/datasets", json={"objects": "pb-duck", "samples_per_object": 2}).json()["id"]
           for _ in range(3)]
    page = client.get("/datasets", params={"limit": 2}).json()
    assert page["total"] == 3 and [i["id"] for i in page["items"]] == ids[::-1][:2]
    assert client.get("/datasets", params={"offset": 2}).json()["items"][0]["id"] == ids[0]
    r = client.request("DELETE", f"/datasets/{ids[0]}", json={"confirm": ids[0]})
    assert r.status_code == 409 and "cancel it" in r.json()["error"]["message"]
    r = client.post(f"/datasets/{ids[0]}/cancel")
    assert r.status_code == 200 and r.json()["status"] == "cancelled"
    assert backend.runs.status(ids[0]) == RunStatus.CANCELLED
    r = client.request("DELETE", f"/datasets/{ids[0]}", json={"confirm": "yes"})
    assert r.status_code == 422 and "confirm" in r.json()["error"]["message"]
    r = client.request("DELETE", f"/datasets/{ids[0]}", json={"confirm": ids[0]})
    assert r.status_code == 200 and r.json()["deleted"]
    assert client.get("/datasets/ds-nope").status_code == 404


def test_mutating_endpoints_need_the_key(api):
    client, backend, _ = api
    body = {"objects": "pb-duck", "samples_per_object": 2}
    assert client.post("/datasets", json=body, headers={"X-API-Key": "wrong"}).status_code == 401
    del client.headers["X-API-Key"]
    assert client.post("/datasets", json=body).status_code == 401
    assert client.post("/datasets/ds-1/cancel").status_code == 401
    assert client.get("/datasets").status_code == 200  # reads are open by default
    assert backend.celery.sent == []


@pytest.mark.parametrize("body,field", [
    ({"objects": "pb-duck", "samples_per_object": 0}, "samples_per_object"),
    ({"objects": "pb-duck", "samples_per_object": 2, "shard_size": 10**6}, "shard_size"),
    ({"objects": "pb-duck", "samples_per_object": 2, "hand": "../hands/evil.yaml"}, "hand"),
    ({"objects": "pb-duck", "samples_per_object": 2, "colour": "red"}, "colour"),
    ({"objects": "pb-duck", "samples_per_object": 2, "seed": -1}, "seed"),
    ({"objects": ["a,b"], "samples_per_object": 2}, "objects"),
    ({"objects": "pb-duck", "samples_per_object": 2, "store": "/etc/elsewhere"}, "store"),
])
def test_validation_names_the_field(api, body, field):
    client, backend, _ = api
    r = client.post("/datasets", json=body)
    assert r.status_code == 422, r.text
    assert field in r.json()["error"]["message"]
    assert backend.celery.sent == []


def test_unknown_hand_or_object_lists_the_known_names(api):
    client, _, _ = api
    r = client.post("/datasets", json={"objects": "pb-duck", "samples_per_object": 2, "hand": "robotiq"})
    assert r.status_code == 422 and "panda" in r.json()["error"]["message"]
    r = client.post("/datasets", json={"objects": "pb-duk", "samples_per_object": 2})
    assert r.status_code == 422 and "pb-duck" in r.json()["error"]["message"]


def test_cancel_revokes_the_pending_tasks_and_a_late_one_does_nothing(api, tmp_path):
    import trimesh

    from shared.generation import runs as R
    from shared.objects.catalogue import Catalogue
    from shared.store.location import StoreLocation
    from shared.store.writer import read_marker

    client, backend, redis = api
    backend.celery = celery = SentTasks(task_id="task-{n}")  # ids as Celery's AsyncResult
    trimesh.creation.box(extents=(0.05, 0.035, 0.09)).export(tmp_path / "cbox.stl")
    Catalogue().add(tmp_path / "cbox.stl", name="cbox", split="unit")
    body = {"objects": "cbox", "samples_per_object": 8, "shard_size": 4, "planner": "antipodal",
            "grasps_per_object": 12, "camera": {"width": 48, "height": 48, "fx": 110.0, "fy": 110.0,
                                                "cx": 23.5, "cy": 23.5}}
    run_id = client.post("/datasets", json=body).json()["id"]
    # what the workers would do: the start task, the plan task (sends both render tasks), shard 0
    R.start_run(backend.runs, run_id, backend.send)
    R.plan_run_object(backend.runs, run_id, 0, backend.send)
    renders = [(p, f"task-{i + 1}") for i, (name, p, _) in enumerate(celery.sent) if name == R.RENDER]
    assert [p["shard_index"] for p, _ in renders] == [0, 1]
    R.render_run_shard(backend.runs, run_id, 0, backend.send)
    assert redis.smembers(f"depthgrasp:run:{run_id}:task_ids")  # the ids live in Redis
    r = client.post(f"/datasets/{run_id}/cancel")
    assert r.status_code == 200 and r.json()["status"] == "cancelled"
    assert celery.revoked == [[renders[1][1]]]  # only shard 1's task was pending
    # a worker that never heard of the revoke gets shard 1 anyway: it returns at once, nothing is written
    out = R.render_run_shard(backend.runs, run_id, 1, backend.send)
    assert out == {"skipped": True, "reason": "cancelled"}
    loc = StoreLocation.parse(backend.runs.record(run_id).store)
    assert read_marker(loc, 0) is not None and read_marker(loc, 1) is None
    assert client.get(f"/datasets/{run_id}").json()["progress"]["shards_done"] == 1

"""``/objects`` (catalogue listing, mesh upload with the import checks) and ``/training-runs`` (enqueue)."""

from __future__ import annotations

import io

import fakeredis
import pytest
import trimesh
from fastapi.testclient import TestClient

from services.api.app import create_app
from services.api.runs_backend import RunsBackend
from services.api.settings import ApiSettings
from shared.generation.runstate import RedisRunStore
from shared.generation.settings import GenerationSettings
from tests.unit.api_support import SentTasks, backend_client

KEY = "k3y"


@pytest.fixture
def client(tmp_path):
    backend = RunsBackend(settings=GenerationSettings(store_root=str(tmp_path)),
                          runs=RedisRunStore(fakeredis.FakeRedis()),
                          celery=SentTasks(task_id="0f3c9a2e-0000-4000-8000-000000000001"))
    with backend_client(backend, KEY) as c:
        yield c


def _stl() -> bytes:
    return trimesh.creation.box(extents=(0.04, 0.05, 0.06)).export(file_type="stl")


def test_upload_lists_and_is_checked(client):
    r = client.post("/objects", files={"mesh": ("mybox.stl", io.BytesIO(_stl()))},
                    data={"name": "upbox", "split": "up"})
    assert r.status_code == 201, r.text
    assert r.json()["name"] == "upbox"
    listed = client.get("/objects", params={"set": "up"}).json()
    assert listed["total"] == 1 and listed["items"][0]["name"] == "upbox"
    assert client.get("/objects").json()["total"] > 1000  # the built-in objects
    bad = client.post("/objects", files={"mesh": ("x.exe", io.BytesIO(b"MZ"))})
    assert bad.status_code == 422 and "mesh" in bad.json()["error"]["message"]
    junk = client.post("/objects", files={"mesh": ("junk.stl", io.BytesIO(b"not a mesh"))})
    assert junk.status_code == 422
    path = client.post("/objects", files={"mesh": ("a.stl", io.BytesIO(_stl()))}, data={"name": "../x"})
    assert path.status_code == 422
    assert client.post("/objects", files={"mesh": ("a.stl", io.BytesIO(_stl()))},
                       headers={"X-API-Key": "no"}).status_code == 401


def test_training_run_is_validated_then_enqueued(client):
    r = client.post("/training-runs", json={"config": {"data": ["/nowhere"], "epochs": -1}})
    assert r.status_code == 422 and "epochs" in r.json()["error"]["message"]
    backend = client.app.state.depthgrasp.runs
    assert backend.celery.sent == []
    r = client.post("/training-runs", json={"config": {"data": ["/some/store"], "epochs": 1}})
    assert r.status_code == 202, r.text
    assert r.headers["location"].startswith("/training-runs/")
    [(name, payload, queue)] = backend.celery.sent
    assert (name, queue) == ("depthgrasp.train", "train") and payload["config"]["epochs"] == 1


def test_training_run_state_from_the_embedded_result_backend(tmp_path):
    from services.api.runs_backend import build_backend

    app = create_app(ApiSettings(load_model_on_startup=False, coordinator_interval_s=0))
    app.state.depthgrasp.runs = build_backend(GenerationSettings(store_root=str(tmp_path)))
    with TestClient(app) as c:
        r = c.get("/training-runs/0f3c9a2e-0000-4000-8000-000000000002")
        assert r.status_code == 200 and r.json()["status"] == "PENDING"
        assert c.get("/training-runs/..%2Fetc").status_code in (404, 422)

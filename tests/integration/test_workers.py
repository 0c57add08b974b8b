"""Celery tasks run in a real worker thread against the real Redis broker (127.0.0.1:6379, test databases)."""

from __future__ import annotations

import pytest

from shared.contract import TASK_GENERATE_SHARD, TASK_PLAN_OBJECT
from tests.integration.celery_support import running_worker

pytestmark = pytest.mark.redis


@pytest.fixture(scope="module")
def celery_worker_app():
    with running_worker(["plan", "generate"]) as app:
        yield app


def test_plan_and_generate_through_worker(celery_worker_app, tmp_path):
    """A plan task caches grasps, then two shard tasks fill a store that verifies; a repeat is a no-op."""
    import trimesh

    from shared.generation.coordinator import create_store
    from shared.generation.spec import DatasetSpec
    from shared.objects.catalogue import Catalogue
    from shared.store.verify import verify_store

    mesh_path = tmp_path / "box.stl"
    trimesh.creation.box((0.05, 0.04, 0.06)).export(mesh_path)
    entry = Catalogue().add(mesh_path, name="worker-box", split="user")

    res = celery_worker_app.send_task(
        TASK_PLAN_OBJECT,
        args=[{"object_id": entry.id, "hand": "panda", "planner": "antipodal", "count": 20}],
        queue="plan",
    ).get(timeout=300)
    assert res["grasps"] > 0

    url = str(tmp_path / "store")
    spec = DatasetSpec(objects=entry.id, samples_per_object=8, hand="panda", planner="antipodal",
                       grasps_per_object=20, shard_size=4, seed=3)
    create_store(spec, url)
    results = [
        celery_worker_app.send_task(TASK_GENERATE_SHARD, args=[{"store_url": url, "shard_index": i}],
                                    queue="generate").get(timeout=300)
        for i in range(2)
    ]
    assert [r["count"] for r in results] == [4, 4]
    assert not any(r["skipped"] for r in results)
    report = verify_store(url)
    assert report.ok, report
    again = celery_worker_app.send_task(TASK_GENERATE_SHARD, args=[{"store_url": url, "shard_index": 0}],
                                        queue="generate").get(timeout=300)
    assert again["skipped"]


def test_bad_payload_is_rejected(celery_worker_app):
    result = celery_worker_app.send_task(TASK_GENERATE_SHARD, args=[{"store_url": 3}], queue="generate")
    with pytest.raises(ValueError, match="(?s)invalid GenerateShardPayload.*shard_index"):
        result.get(timeout=60)

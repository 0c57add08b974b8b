"""The train task in a real Celery worker thread (solo pool) against the real Redis at 127.0.0.1:6379."""

from __future__ import annotations

import time

import pytest

from shared.contract import QUEUE_TRAIN, TASK_TRAIN
from tests.integration.celery_support import running_worker
from tests.integration.test_train_support import write_tiny_store

pytestmark = pytest.mark.redis


@pytest.fixture(scope="module")
def train_worker_app():
    with running_worker([QUEUE_TRAIN]) as app:
        yield app


def test_train_task_reports_progress_and_registers_the_model(train_worker_app, tmp_path):
    from training.registry import ModelRegistry

    url = write_tiny_store(str(tmp_path / "tiny.zarr"), 8, 8, num_objects=3, rotate="tabletop")
    config = {"data": [url], "arch": "lite", "net_kwargs": {"width": 8}, "epochs": 2, "batch_size": 8,
              "threads": 1, "out": str(tmp_path / "models"), "val_fraction": 0.34, "log_every": 1}
    result = train_worker_app.send_task(TASK_TRAIN, args=[{"config": config}], queue=QUEUE_TRAIN)
    states = set()
    t0 = time.time()
    while not result.ready() and time.time() - t0 < 300:
        # state and info in one read of the task's meta: read apart, the task may finish in between and
        # the second read return the result instead of the progress event
        meta = result.backend.get_task_meta(result.id)
        if meta.get("status") == "PROGRESS":
            states.add(meta["result"]["event"])
        time.sleep(0.05)
    out = result.get(timeout=10)
    assert out["model_id"] == f"lite-task-{result.id}"
    assert states & {"start", "step", "epoch"}, "no progress seen in the task state"
    rec = ModelRegistry(config["out"]).get(out["model_id"])
    assert rec.status == "complete" and rec.epochs_done == 2
    assert out["metrics"]["val_pos_mm"] == pytest.approx(rec.metrics["val_pos_mm"])


def test_train_task_rejects_bad_payload(train_worker_app):
    result = train_worker_app.send_task(TASK_TRAIN, args=[{"config": {"data": ["x"], "epochs": 0}}],
                                        queue=QUEUE_TRAIN)
    with pytest.raises(Exception, match="epochs"):
        result.get(timeout=60)

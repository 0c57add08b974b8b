"""``/training-runs``: enqueue the existing ``depthgrasp.train`` task and follow its state (Celery)."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Depends, Path, Response
from pydantic import BaseModel, ConfigDict, Field

from services.api.auth import require_key, require_read_key
from services.api.runs_backend import get_backend
from services.api.schemas import ErrorPublic
from services.api.state import State
from shared.contract import TASK_QUEUES, TASK_TRAIN

router = APIRouter(prefix="/training-runs", tags=["training"])
ERRORS = {401: {"model": ErrorPublic}, 422: {"model": ErrorPublic}}
TaskId = Annotated[str, Path(pattern=r"^[A-Za-z0-9-]{1,64}$")]


class TrainingRunCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")

    config: dict[str, Any] = Field(description="training.config.TrainConfig fields (as depthgrasp train)")


@router.post("", status_code=202, responses=ERRORS, dependencies=[Depends(require_key)],
             summary="Enqueue a training run")
def create_training_run(body: TrainingRunCreate, state: State, response: Response) -> dict:
    from training.config import TrainConfig

    TrainConfig.build(**body.config)  # 422 naming the field before anything is queued
    result = get_backend(state).celery.send_task(TASK_TRAIN, args=[{"config": body.config}],
                                                 queue=TASK_QUEUES[TASK_TRAIN])
    response.headers["Location"] = f"/training-runs/{result.id}"
    return {"id": result.id, "status": "PENDING", "location": f"/training-runs/{result.id}"}


@router.get("/{task_id}", responses=ERRORS, dependencies=[Depends(require_read_key)],
            summary="State of a training run: PENDING, STARTED, PROGRESS (last event), SUCCESS, FAILURE")
def get_training_run(task_id: TaskId, state: State) -> dict:
    result = get_backend(state).celery.AsyncResult(task_id)
    info = result.info
    if isinstance(info, BaseException):
        info = {"error": f"{type(info).__name__}: {info}"}
    elif not isinstance(info, dict | None):
        info = {"value": str(info)}
    return {"id": task_id, "status": result.state, "info": info}

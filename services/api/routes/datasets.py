"""``/datasets``: launch, follow, list, cancel and delete generation runs (thin: one library call each).

The requests are :mod:`shared.generation.runs_control`'s (the task bodies: :mod:`shared.generation.runs`);
tasks go to the workers by name through the broker.
"""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Body, Depends, Path, Query, Response

from services.api.auth import require_key, require_read_key
from services.api.dataset_schemas import DatasetCreate, DatasetCreated, DatasetDelete, DatasetList
from services.api.runs_backend import get_backend
from services.api.schemas import ErrorPublic
from services.api.state import State
from shared.generation.runstate import RunView

router = APIRouter(prefix="/datasets", tags=["datasets"])
RunId = Annotated[str, Path(pattern=r"^[A-Za-z0-9_-]{1,64}$", description="the run id")]
ERRORS: dict[int | str, dict[str, Any]] = {code: {"model": ErrorPublic} for code in (401, 404, 409, 422)}


@router.post("", status_code=202, response_model=DatasetCreated, responses=ERRORS,
             dependencies=[Depends(require_key)], summary="Launch a generation run")
def create_dataset(body: DatasetCreate, state: State, response: Response) -> dict:
    from shared.generation.runs_control import submit_run
    from shared.generation.spec import spec_from_options

    backend = get_backend(state, coordinate=True)
    fields = body.model_dump(exclude={"objects", "store", "camera"})
    camera = body.camera.model_dump() if body.camera is not None else None
    spec = spec_from_options(objects=body.object_spec(), camera=camera, **fields)
    record = submit_run(backend.runs, spec, backend.settings.stores(), body.store, send=backend.send,
                        confine=True)
    response.headers["Location"] = f"/datasets/{record.id}"
    return {"id": record.id, "status": "queued", "store": record.store, "location": f"/datasets/{record.id}"}


@router.get("/{run_id}", response_model=RunView, responses=ERRORS, dependencies=[Depends(require_read_key)],
            summary="Status, progress and errors of a run")
async def get_dataset(run_id: RunId, state: State) -> RunView:
    # on the event loop: a handful of sub-millisecond run-store reads cost less than a thread-pool hop,
    # which dominated the tail latency under load (bench/results/service/latency*.json)
    from shared.generation.runs_control import run_view

    return run_view(get_backend(state).runs, run_id)


@router.get("", response_model=DatasetList, responses=ERRORS, dependencies=[Depends(require_read_key)],
            summary="Runs, newest first")
def list_datasets(state: State, offset: int = Query(0, ge=0, le=10**9),
                  limit: int = Query(20, ge=1, le=200)) -> dict:
    from shared.generation.runs_control import list_runs

    items, total = list_runs(get_backend(state).runs, offset, limit)
    return {"items": items, "total": total, "offset": offset, "limit": limit}


@router.post("/{run_id}/cancel", response_model=RunView, responses=ERRORS,
             dependencies=[Depends(require_key)], summary="Stop a run: pending tasks revoked, the store kept")
def cancel_dataset(run_id: RunId, state: State) -> RunView:
    from shared.generation.runs_control import cancel_run, run_view

    backend = get_backend(state)
    cancel_run(backend.runs, run_id, revoke=backend.revoke)
    return run_view(backend.runs, run_id)


@router.delete("/{run_id}", responses=ERRORS, dependencies=[Depends(require_key)],
               summary="Delete an ended run's store (only one the run created)")
def delete_dataset(run_id: RunId, state: State, body: Annotated[DatasetDelete, Body()]) -> dict:
    from shared.generation.runs_control import delete_run_store

    backend = get_backend(state)
    return delete_run_store(backend.runs, run_id, backend.settings.stores(), body.confirm)

"""Per-app state (model cache, metrics, settings, the inference executor) and the Annotated dependencies
that hand it to routes."""

from __future__ import annotations

import asyncio
import functools
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import TYPE_CHECKING, Annotated

from fastapi import Depends, Request

from services.api.metrics import ApiMetrics
from services.api.settings import ApiSettings
from shared.inference.depth_io import DepthLimits
from training.inference import PredictorCache

if TYPE_CHECKING:
    from services.api.runs_backend import RunsBackend


@dataclass
class ApiState:
    """What one app holds (``app.state.depthgrasp``): settings, the predictor cache, metrics, the upload
    limits, the last model-load error, the generation service's backend and the inference executor."""

    settings: ApiSettings
    cache: PredictorCache
    metrics: ApiMetrics
    limits: DepthLimits
    load_error: str | None = None
    #: the generation service's side (run store, task sending), built on first use by
    #: ``services.api.runs_backend.get_backend``; None until then and after shutdown
    runs: RunsBackend | None = None
    executor: ThreadPoolExecutor | None = None

    def start_executor(self) -> ThreadPoolExecutor:
        """The inference executor (``settings.resolved_inference_workers()`` threads), made on first use.

        Inference runs here, never in the event loop or in the thread pool of sync routes, so
        /healthz and load shedding answer whatever the inference load. The lifespan shuts it down.
        """
        if self.executor is None:
            self.executor = ThreadPoolExecutor(max_workers=self.settings.resolved_inference_workers(),
                                               thread_name_prefix="depthgrasp-inference")
        return self.executor

    def stop_executor(self) -> None:
        """Shut the executor down (queued work is cancelled, running work finishes)."""
        if self.executor is not None:
            self.executor.shutdown(wait=True, cancel_futures=True)
            self.executor = None

    async def run(self, fn, *args, **kwargs):
        """``fn(*args, **kwargs)`` on the inference executor, awaited from the event loop."""
        loop = asyncio.get_running_loop()
        return await loop.run_in_executor(self.start_executor(), functools.partial(fn, *args, **kwargs))


async def get_state(request: Request) -> ApiState:
    """The app's state (async: FastAPI would run a sync dependency in its thread pool)."""
    return request.app.state.depthgrasp


State = Annotated[ApiState, Depends(get_state)]


class ModelUnavailable(Exception):
    """No model can be loaded for a request that needs the default one: answered 503 ``model_unavailable``
    (:func:`model_unavailable_response`, installed by ``create_app``)."""

    def __init__(self, message: str):
        super().__init__(message)
        self.message = message


async def model_unavailable_response(request: Request, exc: ModelUnavailable):
    from services.api.errors import error_response

    return error_response(503, "model_unavailable", exc.message)

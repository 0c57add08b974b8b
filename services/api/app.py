"""The FastAPI application factory.

``create_app(settings=None)`` builds :class:`ApiSettings` (from the environment when
not given), the model cache and the metrics, and wires routes, error handlers and
middlewares. The lifespan loads the default model once; a failure to load leaves
the app running with ``/readyz`` answering 503 and the reason.
"""

from __future__ import annotations

import logging
from contextlib import asynccontextmanager

from fastapi import FastAPI

from services.api import runs_backend
from services.api.errors import install_error_handlers
from services.api.metrics import ApiMetrics
from services.api.middleware import InFlightLimitMiddleware, MetricsMiddleware, UploadLimitMiddleware
from services.api.routes import datasets, grasp, health, objects, training_runs
from services.api.settings import ApiSettings
from services.api.state import ApiState, ModelUnavailable, model_unavailable_response
from shared.errors import DepthgraspError
from shared.inference.depth_io import DepthLimits
from training.inference import PredictorCache, set_torch_threads

log = logging.getLogger("depthgrasp.api")


def _warm_up(predictor) -> None:
    """Load the model's hand and build its AVPP hulls now, not on the first request."""
    from shared.avpp.core import gcp_interval_hulls
    from shared.inference.pipeline import resolve_hand
    from shared.inference.predictor import hand_name

    try:
        gcp_interval_hulls(resolve_hand(None, hand_name(predictor.hand)))
    except DepthgraspError as exc:
        log.warning("hand warm-up failed: %s", exc.message)


def create_app(settings: ApiSettings | None = None) -> FastAPI:
    """A new API app; ``settings`` None = read ``DEPTHGRASP_API_*`` from the environment now."""
    settings = settings or ApiSettings()
    metrics = ApiMetrics()
    state = ApiState(
        settings=settings,
        cache=PredictorCache(settings.registry_root, settings.default_model, settings.max_models),
        metrics=metrics,
        limits=DepthLimits(max_pixels=settings.max_pixels, max_side=settings.max_side),
    )

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        if settings.torch_threads:
            set_torch_threads(settings.torch_threads)
        state.start_executor()
        if settings.load_model_on_startup:
            try:
                predictor = state.cache.load_default()
                metrics.model_loaded.set(1)
                log.info("serving model %s", predictor.model_id)
                _warm_up(predictor)
            except DepthgraspError as exc:
                state.load_error = exc.message
                log.warning("no default model loaded: %s", exc.message)
        runs_backend.startup(state)
        yield
        state.stop_executor()
        runs_backend.shutdown(state)

    import shared

    app = FastAPI(
        title="depthgrasp",
        version=shared.__version__,
        description="6-DoF grasps of unknown objects from one depth image (Schmidt et al., ICRA 2018).",
        lifespan=lifespan,
    )
    app.state.depthgrasp = state
    install_error_handlers(app)
    app.add_exception_handler(ModelUnavailable, model_unavailable_response)
    app.include_router(health.router)
    app.include_router(grasp.router)
    app.include_router(datasets.router)
    app.include_router(objects.router)
    app.include_router(training_runs.router)
    # outermost last: metrics see every response, including the limits' 503, 413 and 408
    app.add_middleware(UploadLimitMiddleware, max_bytes=settings.max_upload_bytes,
                       timeout_s=settings.body_timeout_s)
    app.add_middleware(InFlightLimitMiddleware, max_in_flight=settings.resolved_max_in_flight(),
                       retry_after_s=settings.retry_after_s, metrics=metrics,
                       max_drain_bytes=settings.max_upload_bytes, drain_timeout_s=settings.body_timeout_s,
                       max_retry_after_s=settings.max_retry_after_s)
    app.add_middleware(MetricsMiddleware, metrics=metrics)
    return app

"""Liveness, readiness and metrics."""

from __future__ import annotations

import concurrent.futures

from fastapi import APIRouter, Response
from fastapi.responses import JSONResponse
from prometheus_client import CONTENT_TYPE_LATEST

from services.api.errors import error_body
from services.api.schemas import ErrorPublic, HealthPublic, ReadyPublic
from services.api.state import State

router = APIRouter(tags=["health"])


@router.get("/healthz", response_model=HealthPublic, summary="The process is alive")
def healthz() -> dict:
    return {"status": "ok"}


def _check_store(url: str) -> None:
    """The sample store at ``url`` (local path or s3://, the store's own S3 settings) exists and answers."""
    from shared.store.location import StoreLocation

    if not StoreLocation.parse(url).exists():
        raise FileNotFoundError(f"no sample store at {url}")


def _check_broker(url: str, timeout: float) -> None:
    import redis

    client = redis.Redis.from_url(url, socket_connect_timeout=timeout, socket_timeout=timeout)
    try:
        client.ping()
    finally:
        client.close()


def _run_check(fn, timeout: float, *args) -> str:
    pool = concurrent.futures.ThreadPoolExecutor(max_workers=1)
    try:
        pool.submit(fn, *args).result(timeout=timeout)
        return "ok"
    except concurrent.futures.TimeoutError:
        return f"timed out after {timeout:g} s"
    except Exception as exc:  # any failure of the probe means "not ready", with its reason
        return f"unreachable: {type(exc).__name__}: {exc}"
    finally:
        pool.shutdown(wait=False)


@router.get("/readyz", response_model=ReadyPublic, summary="Ready to serve /grasp",
            responses={503: {"model": ErrorPublic, "description": "no model, or a dependency unreachable"}})
def readyz(state: State):
    settings = state.settings
    checks: dict[str, str] = {}
    default = state.cache.default
    checks["model"] = "ok" if default is not None else f"not loaded: {state.load_error or 'not loaded yet'}"
    if settings.store_url:
        checks["store"] = _run_check(_check_store, settings.readiness_timeout_s, settings.store_url)
    if settings.broker_url:
        checks["broker"] = _run_check(_check_broker, settings.readiness_timeout_s, settings.broker_url,
                                      settings.readiness_timeout_s)
    failing = {k: v for k, v in checks.items() if v != "ok"}
    if failing:
        message = "; ".join(f"{k}: {v}" for k, v in failing.items())
        return JSONResponse(error_body("not_ready", message, checks=checks), status_code=503)
    return {"status": "ready", "model": default.model_id if default else None, "checks": checks}


@router.get("/metrics", summary="Prometheus metrics", response_class=Response)
def metrics(state: State) -> Response:
    return Response(state.metrics.render(), media_type=CONTENT_TYPE_LATEST)

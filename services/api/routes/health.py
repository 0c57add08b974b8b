"""Liveness, readiness and metrics."""

from __future__ import annotations

import asyncio

from fastapi import APIRouter, Response
from fastapi.responses import JSONResponse
from prometheus_client import CONTENT_TYPE_LATEST

from services.api.errors import error_body
from services.api.schemas import ErrorPublic, HealthPublic, ReadyPublic
from services.api.state import State

router = APIRouter(tags=["health"])


@router.get("/healthz", response_model=HealthPublic, summary="The process is alive")
async def healthz() -> dict:
    """On the event loop, never behind inference work or the thread pool: answers at any load."""
    return {"status": "ok"}


async def _check_store(url: str, timeout: float) -> None:
    """The sample store at ``url`` (local path or s3://, the store's own S3 settings) exists and answers.

    S3 is asked on the event loop through s3fs's async API (no thread, so a timeout cancels the
    request itself and nothing is left blocked on a hung endpoint), with botocore's connect / read
    timeouts and no retries as a second bound.
    """
    from shared.store.location import StoreLocation

    location = StoreLocation.parse(url)
    if location.kind == "local":
        if not location.exists():
            raise FileNotFoundError(f"no sample store at {url}")
        return
    import s3fs

    from shared.store.location import S3Settings, s3_checksum_compat

    s3_checksum_compat()
    config = {"connect_timeout": timeout, "read_timeout": timeout, "retries": {"max_attempts": 1}}
    fs = s3fs.S3FileSystem(asynchronous=True, skip_instance_cache=True, config_kwargs=config,
                           **S3Settings().storage_options())
    client = await fs.set_session()
    try:
        if not await fs._exists(location.join("zarr.json")):
            raise FileNotFoundError(f"no sample store at {url}")
    finally:
        await client.close()


async def _check_broker(url: str, timeout: float) -> None:
    import redis.asyncio as aioredis

    client = aioredis.Redis.from_url(url, socket_connect_timeout=timeout, socket_timeout=timeout)
    try:
        await client.ping()
    finally:
        await client.aclose()


async def _run_check(check, url: str, timeout: float) -> str:
    try:
        await asyncio.wait_for(check(url, timeout), timeout)
        return "ok"
    except TimeoutError:
        return f"timed out after {timeout:g} s"
    except Exception as exc:  # any failure of the probe means "not ready", with its reason
        return f"unreachable: {type(exc).__name__}: {exc}"


@router.get("/readyz", response_model=ReadyPublic, summary="Ready to serve /grasp",
            responses={503: {"model": ErrorPublic, "description": "no model, or a dependency unreachable"}})
async def readyz(state: State):
    """The model, and the store and broker when configured (checked at once, each within
    ``readiness_timeout_s``). Messages name no filesystem path."""
    settings = state.settings
    checks: dict[str, str] = {}
    default = state.cache.default
    checks["model"] = "ok" if default is not None else f"not loaded: {state.load_error or 'not loaded yet'}"
    probes = {}
    if settings.store_url:
        probes["store"] = _run_check(_check_store, settings.store_url, settings.readiness_timeout_s)
    if settings.broker_url:
        probes["broker"] = _run_check(_check_broker, settings.broker_url, settings.readiness_timeout_s)
    checks.update(zip(probes, await asyncio.gather(*probes.values()), strict=True))
    failing = {k: v for k, v in checks.items() if v != "ok"}
    if failing:
        message = "; ".join(f"{k}: {v}" for k, v in failing.items())
        return JSONResponse(error_body("not_ready", message, checks=checks), status_code=503)
    return {"status": "ready", "model": default.model_id if default else None, "checks": checks}


@router.get("/metrics", summary="Prometheus metrics", response_class=Response)
async def metrics(state: State) -> Response:
    return Response(state.metrics.render(), media_type=CONTENT_TYPE_LATEST)

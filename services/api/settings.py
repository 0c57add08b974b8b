"""API settings (pydantic-settings, environment prefix ``DEPTHGRASP_API_``), built by the app factory."""

from __future__ import annotations

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict

from shared.home import usable_cores
from shared.inference.depth_io import DEFAULT_MAX_PIXELS, DEFAULT_MAX_SIDE

MIB = 1024 * 1024


class ApiSettings(BaseSettings):
    """Settings of one API process. Every field can be set as ``DEPTHGRASP_API_<NAME>``."""

    model_config = SettingsConfigDict(env_prefix="DEPTHGRASP_API_", frozen=True, extra="ignore")

    max_upload_bytes: int = Field(16 * MIB, gt=0, description="request bodies above this get 413")
    max_pixels: int = Field(DEFAULT_MAX_PIXELS, gt=0, description=(
        "largest accepted depth image (width * height); the default holds a 1944 x 1200 frame, the "
        "largest of common depth cameras (1280 x 720 RealSense, 1024 x 1024 Azure Kinect); larger "
        "uploads get 422 from the PNG / .npy header, before decoding"))
    max_side: int = Field(DEFAULT_MAX_SIDE, gt=0, description="largest accepted image side in pixels")
    default_model: str | None = Field(None, description="model id served by default (None: bundled / newest)")
    registry_root: str | None = Field(None, description="model registry root (None: DEPTHGRASP_HOME/models)")
    load_model_on_startup: bool = True
    max_models: int = Field(4, ge=1, description="per-request models kept loaded besides the default")
    torch_threads: int = Field(1, ge=0, description="torch intra-op threads (0: leave torch's default)")
    store_url: str | None = Field(None, description="sample store checked by /readyz when set")
    broker_url: str | None = Field(None, description="Celery broker (Redis) checked by /readyz when set")
    readiness_timeout_s: float = Field(1.5, gt=0, description="each /readyz dependency check (run at once)")
    # request bounds (issue 12): the executor, requests in flight, slow clients
    inference_workers: int = Field(0, ge=0, description="threads of the inference executor (0: one per core)")
    max_in_flight: int = Field(0, ge=0, description=(
        "requests being read or computed at once, besides /healthz, /readyz, /metrics (0: 2 per inference "
        "worker: one computing, one read and waiting); beyond it 503 with Retry-After"))
    retry_after_s: int = Field(1, ge=0, description="shortest Retry-After of a 503 for load shedding")
    max_retry_after_s: int = Field(30, ge=0, description=(
        "longest Retry-After: the advice grows with the crowd of clients shed, so that they come back at "
        "about the rate the server completes requests"))
    header_timeout_s: float = Field(10.0, gt=0, description="request headers must arrive within this (408)")
    body_timeout_s: float = Field(10.0, gt=0, description="the request body must arrive within this (408)")
    keep_alive_s: float = Field(5.0, gt=0, description="an idle keep-alive connection is closed after this")
    max_connections: int = Field(256, ge=1, description="open connections; a new one beyond gets 503")
    # generation service (POST /datasets); broker, run store and store root: shared.generation.settings
    key: str | None = Field(None, description="X-API-Key required by mutating endpoints (DEPTHGRASP_API_KEY)")
    read_requires_key: bool = Field(False, description="GET endpoints need the key too")
    coordinator_interval_s: float = Field(10.0, ge=0, description="run coordinator loop period (0: off)")

    def resolved_inference_workers(self) -> int:
        """``inference_workers``, or the number of cores this process may run on when 0."""
        return self.inference_workers or usable_cores()

    def resolved_max_in_flight(self) -> int:
        """``max_in_flight``, or 2 per inference worker when 0 (a request waits at most about one
        service time for a thread, so the p99 of admitted requests stays near 2 service times)."""
        return self.max_in_flight or 2 * self.resolved_inference_workers()


"""API settings (pydantic-settings, environment prefix ``DEPTHGRASP_API_``), built by the app factory."""

from __future__ import annotations

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict

MIB = 1024 * 1024


class ApiSettings(BaseSettings):
    """Settings of one API process. Every field can be set as ``DEPTHGRASP_API_<NAME>``."""

    model_config = SettingsConfigDict(env_prefix="DEPTHGRASP_API_", frozen=True, extra="ignore")

    max_upload_bytes: int = Field(16 * MIB, gt=0, description="request bodies above this get 413")
    max_pixels: int = Field(4096 * 4096, gt=0, description="largest accepted depth image (width * height)")
    max_side: int = Field(8192, gt=0, description="largest accepted image side in pixels")
    default_model: str | None = Field(None, description="model id served by default (None: bundled / newest)")
    registry_root: str | None = Field(None, description="model registry root (None: DEPTHGRASP_HOME/models)")
    load_model_on_startup: bool = True
    max_models: int = Field(4, ge=1, description="per-request models kept loaded besides the default")
    torch_threads: int = Field(1, ge=0, description="torch intra-op threads (0: leave torch's default)")
    store_url: str | None = Field(None, description="sample store checked by /readyz when set")
    broker_url: str | None = Field(None, description="Celery broker (Redis) checked by /readyz when set")
    readiness_timeout_s: float = Field(2.0, gt=0)

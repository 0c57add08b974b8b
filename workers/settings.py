"""Worker settings from the environment (``DEPTHGRASP_`` prefix), built on demand."""

from __future__ import annotations

from functools import lru_cache

from pydantic_settings import BaseSettings, SettingsConfigDict


class WorkerSettings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="DEPTHGRASP_", frozen=True)

    broker_url: str = "redis://127.0.0.1:6379/0"
    result_backend: str = "redis://127.0.0.1:6379/1"
    visibility_timeout_s: int = 6 * 3600


@lru_cache
def get_settings() -> WorkerSettings:
    return WorkerSettings()

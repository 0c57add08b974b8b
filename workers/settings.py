"""Worker settings: the generation service's settings (``DEPTHGRASP_*``), built on demand."""

from __future__ import annotations

from functools import lru_cache

from shared.generation.settings import GenerationSettings

WorkerSettings = GenerationSettings


@lru_cache
def get_settings() -> GenerationSettings:
    return GenerationSettings()


@lru_cache
def run_store():
    """This process's run store (Redis or the embedded SQLite file, from the settings)."""
    import redis

    from shared.generation.runstate import open_run_store

    return open_run_store(get_settings().runs(), redis_client=redis.Redis.from_url)

"""The depthgrasp HTTP API (FastAPI): ``create_app(settings=None)``."""

from services.api.app import create_app

__all__ = ["create_app"]

"""Per-app state (model cache, metrics, settings) and the Annotated dependencies that hand it to routes."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Annotated

from fastapi import Depends, Request

from services.api.metrics import ApiMetrics
from services.api.settings import ApiSettings
from shared.inference.depth_io import DepthLimits
from training.inference import PredictorCache


@dataclass
class ApiState:
    settings: ApiSettings
    cache: PredictorCache
    metrics: ApiMetrics
    limits: DepthLimits
    load_error: str | None = None
    extra: dict = field(default_factory=dict)


def get_state(request: Request) -> ApiState:
    return request.app.state.depthgrasp


State = Annotated[ApiState, Depends(get_state)]

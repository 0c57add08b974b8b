"""Payload validation shared by the tasks: a bad payload fails the task with a readable ValueError."""

from __future__ import annotations

from pydantic import BaseModel, ValidationError


def parse_payload(model: type[BaseModel], payload: dict):
    """``payload`` validated as ``model`` (a ``shared.contract`` payload); ValueError with the reasons."""
    try:
        return model.model_validate(payload)
    except ValidationError as exc:
        raise ValueError(f"invalid {model.__name__}: {exc}") from None

"""Exchangeable grasp planners: ``get_planner(name, config)`` -> an object with ``plan`` / ``run``.

``approach``: GraspStudio-like, any hand (:mod:`.approach`). ``antipodal``: parallel jaws
(:mod:`.antipodal`). ``config`` is the planner's config model, a dict of its fields, or None.
"""

from __future__ import annotations

from typing import Any

from pydantic import ValidationError

from shared.errors import InvalidInput, NotFound, invalid_input
from shared.grasping.planners.antipodal import AntipodalConfig, AntipodalPlanner
from shared.grasping.planners.approach import ApproachConfig, ApproachPlanner
from shared.grasping.planners.base import Planner, PlannerBase, PlannerConfig, PlanResult

PLANNERS: dict[str, tuple[type[PlannerBase], type[PlannerConfig]]] = {
    "approach": (ApproachPlanner, ApproachConfig),
    "antipodal": (AntipodalPlanner, AntipodalConfig),
}

__all__ = ["PLANNERS", "Planner", "PlannerConfig", "PlanResult", "get_planner", "list_planners",
           "planner_config"]


def list_planners() -> list[str]:
    return sorted(PLANNERS)


def planner_config(name: str, config: PlannerConfig | dict[str, Any] | None = None) -> PlannerConfig:
    """The validated, frozen config model of planner ``name`` from a model, dict or None."""
    if name not in PLANNERS:
        raise NotFound(f"unknown planner {name!r} (known: {', '.join(list_planners())})")
    model = PLANNERS[name][1]
    if config is None:
        return model()
    if isinstance(config, model):
        return config
    if isinstance(config, dict):
        try:
            return model.model_validate(config)
        except ValidationError as exc:
            raise invalid_input(exc, f"invalid {name} planner config: ", limit=5) from None
    raise InvalidInput(f"planner config must be a {model.__name__} or a dict, got {type(config).__name__}")


def get_planner(name: str, config: PlannerConfig | dict[str, Any] | None = None) -> Planner:
    """Planner ``name`` ("approach" | "antipodal") with ``config`` (model, dict or None)."""
    cfg = planner_config(name, config)
    return PLANNERS[name][0](cfg)

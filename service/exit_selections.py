"""Exit selection: the request's building and mission through ``planner_core``'s Pareto selection."""

from __future__ import annotations

from planner_core import ExitSelection
from planner_core import select_exits as planner_select_exits
from service.buildings import request_defaults
from service.models import ExitSelectionRequest
from service.store import Store


def select_exits(*, store: Store, request: ExitSelectionRequest) -> ExitSelection:
    """Every exit plan, the Pareto front and the chosen plan (DESIGN.md body)."""
    inputs = request_defaults(store=store, source=request)
    selection = planner_select_exits(
        inputs["building"],
        inputs["mission"],
        vehicle=inputs["vehicle"],
        openness=inputs["openness"],
        rule=request.rule,
        weights=request.weights,
        collision_model=request.collision_model or "disc",
    )
    return selection

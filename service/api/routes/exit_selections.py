"""``/v1/exit-selections``: synchronous Pareto exit selection."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Body

from planner_core import ExitSelection
from service import exit_selections
from service.api.deps import JsonBody, StoreDep
from service.api.responses import problems
from service.examples import exit_selection_examples
from service.models import ExitSelectionRequest

router = APIRouter(prefix="/v1/exit-selections", tags=["exit selection"])


@router.post(
    "",
    response_model=ExitSelection,
    summary="Choose the exits of a multi-floor mission",
    responses={200: {"description": "Every exit plan, the Pareto front and the chosen plan."}, **problems(400, 404, 413, 415, 422)},
    dependencies=[JsonBody],
)
def post_exit_selection(
    request: Annotated[ExitSelectionRequest, Body(openapi_examples=exit_selection_examples())], store: StoreDep
) -> dict[str, Any]:
    """Every exit plan with its length and openness, the Pareto front (min length, max openness) and the plan the rule chooses."""
    return exit_selections.select_exits(store=store, request=request)

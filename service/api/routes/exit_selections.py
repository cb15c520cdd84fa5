"""``/v1/exit-selections``: synchronous Pareto exit selection."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Body, Header, Request

from planner_core import ExitSelection
from service import exit_selections, pictures
from service.api.deps import JsonBody, StoreDep
from service.api.offload import offload
from service.api.responses import problems
from service.examples import exit_selection_examples
from service.models import ExitSelectionRequest

router = APIRouter(prefix="/v1/exit-selections", tags=["exit selection"])


@router.post(
    "",
    response_model=ExitSelection,
    summary="Choose the exits of a multi-floor mission",
    responses={
        200: {
            "description": "Every exit plan, the Pareto front and the chosen plan; with `Accept: image/svg+xml`, their plot "
            "(length against openness, the front joined, the chosen plan ringed).",
            "content": {"image/svg+xml": {"schema": {"type": "string"}}},
        },
        **problems(400, 404, 413, 415, 422),
    },
    dependencies=[JsonBody],
)
async def post_exit_selection(
    request: Annotated[ExitSelectionRequest, Body(openapi_examples=exit_selection_examples())],
    store: StoreDep,
    http_request: Request,
    accept: Annotated[str | None, Header(description="`image/svg+xml` (ranked above JSON) answers with the Pareto plot.")] = None,
) -> Any:
    """Every exit plan with its length and openness, the Pareto front (min length, max openness) and the plan the rule chooses."""
    selection = await offload(http_request, exit_selections.select_exits, store=store, request=request)
    if pictures.prefers_svg(accept):
        return await offload(http_request, pictures.selection_plot, selection)
    return selection.model_dump(mode="json", by_alias=True)

"""How a trajectory job meets the planner: prepare in the request, solve in a worker, assemble at the end.

``planner_core.prepare_mission`` runs in the request (so refusals are 4xx before anything is
queued); ``stored_plan`` turns its plan into what the store keeps, the plan and one task per
driven floor as JSON. Workers run ``planner_core.solve_floor_data`` (plain data across the process boundary). ``assemble_job`` turns
the stored plan and floor results into the job's ``result`` and the problem that fails the job
despite it, if any.
"""

from __future__ import annotations

from typing import Any

from planner_core import FloorResult, MissionPlan, assemble_result, undriveable_floors
from service.problems import problem


def stored_plan(plan: MissionPlan) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """The plan and its floor tasks as the store keeps them (JSON)."""
    return plan.model_dump(mode="json"), [task.model_dump(mode="json") for task in plan.floor_tasks]


def assemble_job(plan: dict[str, Any], floor_results: list[dict[str, Any]], backend: str) -> tuple[dict[str, Any], dict[str, Any] | None]:
    """The DESIGN.md ``result`` from the stored plan and floor results, and a ``no-trajectory`` problem
    when some floor has no trajectory to drive (the mission cannot be carried out, so the job fails
    with its result, whose floors say why)."""
    result = assemble_result(MissionPlan.model_validate(plan), [FloorResult.model_validate(floor) for floor in floor_results], backend)  # type: ignore[arg-type]
    reasons = undriveable_floors(result)
    failure = (
        None
        if reasons is None
        else problem(422, "no-trajectory", "No trajectory on every floor", f"the mission cannot be driven: {reasons}")
    )
    return result.model_dump(mode="json", by_alias=True), failure

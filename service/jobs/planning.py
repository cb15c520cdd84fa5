"""How a trajectory job meets ``planner_core.mission``: prepare, one task per floor, assemble.

``prepare`` runs in the request (so refusals are 4xx before anything is queued) and yields plain
data: the plan (stored with the job) and one task dict per driven floor. ``solve_floor`` runs in a
worker. ``assemble`` turns the stored plan and the floor results into the job's ``result``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from service.jobs.executors import TaskFunction
from service.jobs.runner import AssembleFunction, ResultProblemFunction
from service.problems import problem

PrepareFunction = Callable[..., tuple[dict[str, Any], list[dict[str, Any]]]]


@dataclass(frozen=True)
class JobPlanner:
    """The three functions a job needs."""

    prepare: PrepareFunction
    solve_floor: TaskFunction
    assemble: AssembleFunction
    result_problem: ResultProblemFunction | None = None


def _as_dict(task: Any) -> dict[str, Any]:
    return task.model_dump(mode="json") if hasattr(task, "model_dump") else dict(task)


def prepare_mission_tasks(
    *,
    building: Any,
    mission: Any,
    vehicle: Any,
    openness: Any,
    method: str,
    exits: list[str] | None,
    rule: str,
    weights: Any,
    solver: Any,
) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """Choose exits and build the floor tasks with ``planner_core.mission.prepare_mission``."""
    from planner_core.mission import prepare_mission

    plan = prepare_mission(
        building, mission, vehicle=vehicle, method=method, exits=exits, openness=openness, rule=rule, weights=weights, solver=solver
    )
    return plan.model_dump(mode="json"), [_as_dict(task) for task in plan.floor_tasks]


def assemble_mission_result(plan: dict[str, Any], floor_results: list[dict[str, Any]], backend: str) -> dict[str, Any]:
    """The DESIGN.md ``result`` from the stored plan and the floor results."""
    from planner_core.mission import MissionPlan, assemble_result

    return assemble_result(MissionPlan.model_validate(plan), floor_results, backend)


def undriveable_mission_problem(result: dict[str, Any]) -> dict[str, Any] | None:
    """A ``no-trajectory`` problem when some floor has no trajectory to drive: the mission cannot be
    carried out, so the job fails (with its result, whose floors say why) rather than succeeding."""
    from planner_core.mission import undriveable_floors

    reasons = undriveable_floors(result)
    if reasons is None:
        return None
    return problem(422, "no-trajectory", "No trajectory on every floor", f"the mission cannot be driven: {reasons}")


def mission_planner() -> JobPlanner:
    """The real planner (imports ``planner_core.mission``)."""
    from planner_core.mission import solve_floor

    return JobPlanner(
        prepare=prepare_mission_tasks, solve_floor=solve_floor, assemble=assemble_mission_result, result_problem=undriveable_mission_problem
    )

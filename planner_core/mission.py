"""Whole missions: exit selection, one floor task per driven leg, the floors' solves, the result.

DESIGN.md steps 5-9. Floors are independent once the exits are chosen (paper, Remark 1), so
:func:`~planner_core.trajectory.floor_solve.solve_floor` is a pure function of a
:class:`~planner_core.tasks.FloorTask`: the service maps :func:`solve_floor_data` over a process
pool or a Dask cluster, and :func:`plan_mission` runs the floors one after another in this process.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from planner_core.map.building import Building, Mission
from planner_core.map.floor_map import inflation_radius_m, prepare_floor
from planner_core.map.gvd import floor_gvd
from planner_core.selection.exits import evaluate_plan, select_exits
from planner_core.selection.openness import OpennessParameters
from planner_core.selection.pareto import Rule, RuleWeights
from planner_core.selection.search import aligned_path
from planner_core.tasks import METHODS, Backend, FloorResult, FloorTask, Method, MissionPlan, MissionResult, SolverOptions
from planner_core.timeline import rides_of
from planner_core.trajectory.floor_solve import solve_floor
from planner_core.vehicle import VehicleProfile

# Called after each floor's solve with its result, how many floors are done and how many there are.
FloorDone = Callable[[FloorResult, int, int], None]


def prepare_mission(
    building: Building,
    mission: Mission,
    *,
    vehicle: VehicleProfile | None = None,
    method: Method = "hierarchical",
    exits: list[str] | None = None,
    openness: OpennessParameters | None = None,
    rule: Rule = "utopia",
    weights: RuleWeights | None = None,
    solver: SolverOptions | None = None,
) -> MissionPlan:
    """Choose (or evaluate the given) exits and build one :class:`FloorTask` per driven leg."""
    if method not in METHODS:
        raise ValueError(f"method {method!r} is not one of {', '.join(METHODS)}")
    vehicle, solver = vehicle or VehicleProfile(), solver or SolverOptions()
    model = solver.collision_model
    if exits is None:
        selection = select_exits(building, mission, vehicle=vehicle, openness=openness, rule=rule, weights=weights, collision_model=model)
        option, chosen_case = selection.chosen_option(), selection.chosen
    else:
        option, chosen_case = evaluate_plan(building, mission, exits, vehicle=vehicle, openness=openness, collision_model=model), None
    radius_m = inflation_radius_m(building, vehicle, model)
    tasks = []
    for leg in option.legs:
        floor_map = prepare_floor(building.floor(leg.level), radius_m)
        aligned = None
        if method == "hierarchical":  # the baselines stay the paper's single attempts
            found = aligned_path(
                floor_gvd(floor_map),
                floor_map,
                (leg.from_pose.x, leg.from_pose.y),
                leg.from_pose.heading,
                (leg.to.x, leg.to.y),
                leg.to.heading,
                np.asarray(leg.path, dtype=float),
            )
            aligned = None if found is None else [tuple(point) for point in found.points.tolist()]
        tasks.append(
            FloorTask(
                level=leg.level,
                bounds=floor_map.bounds,
                raw_parts=[part.vertices.tolist() for part in floor_map.raw_parts],
                inflated_parts=[part.vertices.tolist() for part in floor_map.inflated_parts],
                inflation_radius_m=radius_m,
                start={
                    "level": leg.level,
                    "x": leg.from_pose.x,
                    "y": leg.from_pose.y,
                    "heading": leg.from_pose.heading,
                    "phi": getattr(leg.from_pose, "phi", 0.0),
                },
                goal={"level": leg.level, "x": leg.to.x, "y": leg.to.y, "heading": leg.to.heading},
                path=[tuple(point) for point in leg.path],
                aligned_path=aligned,
                vehicle=vehicle,
                method=method,
                solver=solver,
            )
        )
    return MissionPlan(
        exits=list(option.exits),
        method=method,
        vehicle=vehicle,
        chosen_case=chosen_case,
        floor_tasks=tasks,
        rides=rides_of(building, [leg.level for leg in option.legs], list(option.exits)),
        floor_names=[building.floor(leg.level).name for leg in option.legs],
    )


def solve_floor_data(task: dict[str, Any]) -> dict[str, Any]:
    """:func:`solve_floor` over plain data, for executors whose workers are other processes (JSON in, JSON out)."""
    return solve_floor(FloorTask.model_validate(task)).model_dump(mode="json", by_alias=True)


def assemble_result(plan: MissionPlan, floors: list[FloorResult], backend: Backend) -> MissionResult:
    """The DESIGN.md ``result``; ``j_star_total`` is null unless every floor is optimal."""
    all_optimal = all(floor.status == "optimal" for floor in floors)
    j_star_total = sum(floor.j_star or 0.0 for floor in floors) if all_optimal else None
    # Plans stored before rides were recorded have none: their mission time is unknown.
    timed = j_star_total is not None and len(plan.rides) == len(floors) - 1
    return MissionResult(
        exits=list(plan.exits),
        method=plan.method,
        backend=backend,
        j_star_total=j_star_total,
        cpu_time_s_total=sum(floor.cpu_time_s for floor in floors),
        vehicle=plan.vehicle,
        floors=floors,
        rides=list(plan.rides),
        mission_time_s=j_star_total + sum(ride.duration_s for ride in plan.rides) if timed else None,
    )


def undriveable_floors(result: MissionResult) -> str | None:
    """Why a mission result cannot be driven: each floor that is not ``optimal``, with its status
    and message; None when every floor has its trajectory."""
    floors = [floor for floor in result.floors if floor.status != "optimal"]
    if not floors:
        return None
    return "; ".join(f"level {floor.level} {floor.status}" + (f": {floor.message}" if floor.message else "") for floor in floors)


def solve_mission(plan: MissionPlan, *, on_floor_done: FloorDone | None = None) -> MissionResult:
    """Solve the plan's floors one after another in this process and assemble the result (backend ``in-process``)."""
    floors = []
    for task in plan.floor_tasks:
        floors.append(solve_floor(task))
        if on_floor_done is not None:
            on_floor_done(floors[-1], len(floors), len(plan.floor_tasks))
    return assemble_result(plan, floors, "in-process")


def plan_mission(
    building: Building,
    mission: Mission,
    method: Method = "hierarchical",
    vehicle: VehicleProfile | None = None,
    *,
    exits: list[str] | None = None,
    openness: OpennessParameters | None = None,
    rule: Rule = "utopia",
    weights: RuleWeights | None = None,
    solver: SolverOptions | None = None,
    on_floor_done: FloorDone | None = None,
) -> MissionResult:
    """Prepare, solve every floor in this process, and assemble the result."""
    plan = prepare_mission(
        building, mission, vehicle=vehicle, method=method, exits=exits, openness=openness, rule=rule, weights=weights, solver=solver
    )
    return solve_mission(plan, on_floor_done=on_floor_done)

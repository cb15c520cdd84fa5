"""Small synthetic floors and floor tasks shared by the trajectory-optimisation tests."""

from __future__ import annotations

from planner_core.map.building import Floor
from planner_core.map.floor_map import prepare_floor
from planner_core.tasks import FloorTask, SolverOptions
from planner_core.vehicle import VehicleProfile


def twelve_by_eight(obstacles: list[dict]) -> Floor:
    """A 12 m x 8 m floor with the given obstacles."""
    return Floor.model_validate({"level": 1, "bounds": {"x_min": 0, "y_min": 0, "x_max": 12, "y_max": 8}, "obstacles": obstacles})


EASY_OBSTACLES = [{"id": "pillar", "rect": [5.0, 3.0, 6.0, 8.0]}]
EASY_PATH = [(1.0, 1.5), (5.5, 1.5), (10.0, 1.5)]
HARD_OBSTACLES = [
    {"id": "wall", "rect": [5.0, 0.0, 5.5, 5.5]},
    {"id": "block", "rect": [8.0, 3.0, 9.0, 8.0]},
    {"id": "crate", "rect": [2.0, 5.0, 3.0, 6.0]},
]
HARD_PATH = [(1.0, 1.0), (3.5, 3.0), (5.25, 6.7), (7.0, 5.0), (7.0, 2.0), (10.0, 1.5), (11.0, 1.0)]


def floor_task(
    obstacles: list[dict],
    path: list[tuple[float, float]],
    *,
    start_heading: float | None = 0.0,
    goal_heading: float | None = 0.0,
    method: str = "hierarchical",
    solver: SolverOptions | None = None,
) -> dict:
    """A plain-data floor task from ``path[0]`` to ``path[-1]`` with the default vehicle."""
    vehicle = VehicleProfile()
    floor_map = prepare_floor(twelve_by_eight(obstacles), vehicle.half_diagonal_m)
    return FloorTask(
        level=1,
        bounds=floor_map.bounds,
        raw_parts=[part.vertices.tolist() for part in floor_map.raw_parts],
        inflated_parts=[part.vertices.tolist() for part in floor_map.inflated_parts],
        inflation_radius_m=floor_map.inflation_radius_m,
        start={"level": 1, "x": path[0][0], "y": path[0][1], "heading": start_heading},
        goal={"level": 1, "x": path[-1][0], "y": path[-1][1], "heading": goal_heading},
        path=path,
        vehicle=vehicle,
        method=method,
        solver=solver or SolverOptions(),
    ).model_dump()

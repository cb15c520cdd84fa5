"""Benchmark of the per-floor trajectory optimisation: J*, CPU time per stage, iterations, build.

``benchmark_floors`` solves every driven floor of the given scenarios with each method in this
process, one plain row per (scenario, level, method), for ``agv-planner bench ocp``; ``summarise``
condenses them per method, with CPU time against hierarchical's in the same run;
``benchmark_perturbed`` re-solves every floor from seeded perturbed starts and
``benchmark_hard_starts`` from seeded starts far off the pose (over ``workers`` processes). The
first solve of each NLP structure includes its one-time build, which is reported apart in
``build_time_s`` and excluded from ``cpu_time_s``.
"""

from __future__ import annotations

import math
import random
import statistics
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from planner_core.errors import PlannerError
from planner_core.map.building import Mission, load_scenario
from planner_core.mission import prepare_mission
from planner_core.tasks import METHODS, FloorResult, FloorTask, Method, SolverOptions
from planner_core.trajectory.floor_solve import solve_floor

PERTURBED_STARTS_PER_FLOOR = 4
PERTURBED_SEED = 7
# Hard starts: the mission's start moved by U(-1, 1) m in x and y, its heading by U(-pi, pi) and
# its steering angle set to U(-0.5, 0.5) rad; a draw the mission refuses is redrawn, at most
# HARD_START_DRAWS times per scenario.
HARD_START_SHIFT_M = 1.0
HARD_START_PHI_RAD = 0.5
HARD_START_DRAWS = 200


def benchmark_floors(
    scenario_paths: list[str | Path],
    *,
    methods: tuple[Method, ...] = METHODS,
    solver: SolverOptions | None = None,
    repeats: int = 1,
) -> list[dict]:
    """One row per scenario, floor, method and repeat: status, J*, CPU per stage, iterations, build time."""
    rows = []
    for path in scenario_paths:
        scenario = load_scenario(path)
        for method in methods:
            plan = prepare_mission(scenario.building(), scenario.mission, vehicle=scenario.vehicle, method=method, solver=solver)
            for task in plan.floor_tasks:
                for repeat in range(repeats):
                    rows.append(_row(scenario.name, task, method, solve_floor(task), repeat=repeat))
    return rows


def benchmark_perturbed(
    scenario_paths: list[str | Path],
    *,
    starts_per_floor: int = PERTURBED_STARTS_PER_FLOOR,
    seed: int = PERTURBED_SEED,
    method: Method = "hierarchical",
    solver: SolverOptions | None = None,
) -> list[dict]:
    """Every driven floor from ``starts_per_floor`` seeded perturbed starts: a robustness set.

    Each start is moved by U(-0.1, 0.1) m in x and y, its heading by U(-5, 5) deg and its steering
    angle set to U(-5, 5) deg; the GVD path keeps its shape and begins at the moved start.
    """
    rng = np.random.default_rng(seed)
    rows = []
    for path in scenario_paths:
        scenario = load_scenario(path)
        plan = prepare_mission(scenario.building(), scenario.mission, vehicle=scenario.vehicle, method=method, solver=solver)
        for task in plan.floor_tasks:
            for number in range(starts_per_floor):
                dx_m, dy_m = rng.uniform(-0.1, 0.1, 2)
                d_heading_rad, phi_rad = np.radians(rng.uniform(-5.0, 5.0, 2))
                start = task.start.model_copy(
                    update={
                        "x": task.start.x + dx_m,
                        "y": task.start.y + dy_m,
                        "heading": None if task.start.heading is None else task.start.heading + d_heading_rad,
                        "phi": float(phi_rad),
                    }
                )
                moved = task.model_copy(update={"start": start, "path": [(start.x, start.y), *task.path[1:]]})
                row = _row(scenario.name, moved, method, solve_floor(moved), start=number)
                rows.append({**row, "from": start.model_dump()})
    return rows


def hard_start_tasks(scenario_paths: list[str | Path], *, starts_per_scenario: int, seed: int) -> list[tuple[str, int, FloorTask]]:
    """Seeded hard starts: the first driven floor of each scenario's mission from a start moved far off its pose.

    Starts facing across or against the path, or into a corner, are what a fleet robot meets and
    what the nominal floors never test. One generator for all
    scenarios, in order, so the same seed gives the same starts; starts that the mission refuses
    (a footprint centre in an obstacle, no GVD path) are redrawn.
    """
    rng = random.Random(seed)
    tasks = []
    for path in scenario_paths:
        scenario = load_scenario(path)
        building = scenario.building()
        made = draws = 0
        while made < starts_per_scenario and draws < HARD_START_DRAWS:
            draws += 1
            mission = scenario.mission.model_dump()
            start = mission["start"]
            start["x"] += rng.uniform(-HARD_START_SHIFT_M, HARD_START_SHIFT_M)
            start["y"] += rng.uniform(-HARD_START_SHIFT_M, HARD_START_SHIFT_M)
            start["heading"] = (start["heading"] or 0.0) + rng.uniform(-math.pi, math.pi)
            start["phi"] = rng.uniform(-HARD_START_PHI_RAD, HARD_START_PHI_RAD)
            try:
                plan = prepare_mission(building, Mission.model_validate(mission), vehicle=scenario.vehicle)
            except (PlannerError, ValueError):
                continue
            tasks.append((scenario.name, made, plan.floor_tasks[0]))
            made += 1
    return tasks


def _solve_hard_start(item: tuple[str, int, FloorTask, str]) -> dict:
    scenario_name, number, task, method = item
    moved = task.model_copy(update={"method": method})
    return {**_row(scenario_name, moved, method, solve_floor(moved), start=number), "from": task.start.model_dump()}


def benchmark_hard_starts(
    scenario_paths: list[str | Path],
    *,
    starts_per_scenario: int,
    seed: int,
    methods: tuple[Method, ...] = METHODS,
    workers: int = 1,
) -> list[dict]:
    """Every method on :func:`hard_start_tasks`, one row per start and method, over ``workers`` processes."""
    items = [
        (name, number, task, method)
        for name, number, task in hard_start_tasks(scenario_paths, starts_per_scenario=starts_per_scenario, seed=seed)
        for method in methods
    ]
    if workers <= 1:
        return [_solve_hard_start(item) for item in items]
    with ProcessPoolExecutor(max_workers=workers) as pool:
        return list(pool.map(_solve_hard_start, items))


def _row(scenario_name: str, task: FloorTask, method: Method, result: FloorResult, **label: int) -> dict:
    return {
        "scenario": scenario_name,
        "level": task.level,
        "method": method,
        **label,
        "status": result.status,
        "j_star": result.j_star,
        "cpu_time_s": result.cpu_time_s,
        "stage_cpu_time_s": [stage.cpu_time_s for stage in result.stages],
        "iterations": [stage.iterations for stage in result.stages],
        "build_time_s": result.build_time_s,
        "obstacles_used": result.obstacles.used,
    }


def summarise(rows: list[dict], reference: str = "hierarchical") -> list[dict]:
    """Per method: floors optimal, median / max / total CPU time, and those against ``reference`` (ratios > 1: slower)."""
    by_method: dict[str, list[dict]] = {}
    for row in rows:
        by_method.setdefault(row["method"], []).append(row)
    figures = {
        method: {
            "median": statistics.median(row["cpu_time_s"] for row in group),
            "max": max(row["cpu_time_s"] for row in group),
            "total": sum(row["cpu_time_s"] for row in group),
        }
        for method, group in by_method.items()
    }
    base = figures.get(reference)
    summary = []
    for method, group in by_method.items():
        mine = figures[method]
        summary.append(
            {
                "method": method,
                "optimal": f"{sum(row['status'] == 'optimal' for row in group)}/{len(group)}",
                "median_cpu_s": mine["median"],
                "max_cpu_s": mine["max"],
                "total_cpu_s": mine["total"],
                "iterations": sum(sum(row["iterations"]) for row in group),
                f"median_vs_{reference}": mine["median"] / base["median"] if base else None,
                f"total_vs_{reference}": mine["total"] / base["total"] if base else None,
                "max_build_s": max(row["build_time_s"] for row in group),
            }
        )
    return summary

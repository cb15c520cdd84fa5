"""Benchmark of the per-floor trajectory optimisation: J*, CPU time per stage, iterations, build.

``benchmark_floors`` solves every driven floor of the given scenarios with each method, in this
process, and returns one plain row per (scenario, level, method) for ``agv-planner bench`` to
print; ``summarise`` condenses them per method, with each method's CPU time against the
hierarchical method's in the same run. The first solve of each NLP structure includes its
one-time build, which is reported apart in ``build_time_s`` and excluded from ``cpu_time_s``.
"""

from __future__ import annotations

import statistics
from pathlib import Path

from planner_core.building import load_scenario
from planner_core.floor_task import SolverOptions
from planner_core.hierarchical import METHODS
from planner_core.mission import prepare_mission, solve_floor


def benchmark_floors(
    scenario_paths: list[str | Path],
    *,
    methods: tuple[str, ...] = METHODS,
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
                    result = solve_floor(task.model_dump())
                    rows.append(
                        {
                            "scenario": scenario.name,
                            "level": task.level,
                            "method": method,
                            "repeat": repeat,
                            "status": result["status"],
                            "j_star": result["j_star"],
                            "cpu_time_s": result["cpu_time_s"],
                            "stage_cpu_time_s": [stage["cpu_time_s"] for stage in result["stages"]],
                            "iterations": [stage["iterations"] for stage in result["stages"]],
                            "build_time_s": result["build_time_s"],
                            "obstacles_used": result["obstacles"]["used"],
                        }
                    )
    return rows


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
                f"median_vs_{reference}": mine["median"] / base["median"] if base else None,
                f"total_vs_{reference}": mine["total"] / base["total"] if base else None,
                "max_build_s": max(row["build_time_s"] for row in group),
            }
        )
    return summary

"""``agv-planner bench fastest``: how well the ``fastest`` rule's time estimate ranks exit plans.

For each scenario every feasible exit plan is solved (hierarchical, each distinct leg once) and
its solved mission time (the floors' J* plus the rides) is set beside the estimate ``time_s``
that rule ``fastest`` minimises. Reported per scenario: Kendall's tau between the two rankings,
whether the estimate's pick is the plan solved fastest, and the regret (how much slower the pick
is than the best solved plan). Plans with a floor that is not ``optimal`` are left out of the
ranking and counted.
"""

from __future__ import annotations

import logging
import math
from pathlib import Path
from typing import Any

from scipy.stats import kendalltau

from planner_core.map.building import Scenario, load_scenario
from planner_core.mission import prepare_mission
from planner_core.selection.exits import select_exits
from planner_core.tasks import FloorResult
from planner_core.trajectory.floor_solve import solve_floor

logger = logging.getLogger(__name__)
SCENARIOS_DIR = Path(__file__).resolve().parents[2] / "scenarios"
FASTEST_SCENARIOS = ("scenario-1.json", "scenario-2.json", "hospital-upward.json", "open-rmf/clinic.json")


def _leg_key(task: Any) -> tuple[Any, ...]:
    return (task.level, task.start.x, task.start.y, task.start.heading, task.goal.x, task.goal.y, task.goal.heading)


def rank_plans(scenario: Scenario) -> dict[str, Any]:
    """Every plan of the scenario's mission: its estimate and its solved time; the ranking's agreement."""
    building, mission = scenario.building(), scenario.mission
    assert mission is not None
    selection = select_exits(building, mission, vehicle=scenario.vehicle, openness=scenario.openness, rule="fastest")
    solved: dict[tuple[Any, ...], FloorResult] = {}
    estimates, times, unsolved = [], [], 0
    for option in selection.options:
        plan = prepare_mission(building, mission, vehicle=scenario.vehicle, exits=option.exits, openness=scenario.openness)
        floors = []
        for task in plan.floor_tasks:
            key = _leg_key(task)
            if key not in solved:
                solved[key] = solve_floor(task)
            floors.append(solved[key])
        if any(floor.j_star is None for floor in floors):
            unsolved += 1
            continue
        estimates.append(option.time_s)
        times.append(sum(floor.j_star or 0.0 for floor in floors) + sum(ride.duration_s for ride in plan.rides))
    pick = min(range(len(estimates)), key=lambda i: estimates[i]) if estimates else None
    tau = float(kendalltau(estimates, times).statistic) if len(estimates) > 1 else None
    tau = None if tau is not None and math.isnan(tau) else tau  # every estimate tied: no ranking
    return {
        "plans": len(selection.options),
        "solved": len(times),
        "not_optimal": unsolved,
        "kendall_tau": None if tau is None else round(tau, 3),
        "pick_is_fastest": None if pick is None else times[pick] == min(times),
        "regret_s": None if pick is None else round(times[pick] - min(times), 2),
        "estimate_over_solved": None if pick is None else round(estimates[pick] / times[pick], 3),
        "legs_solved": len(solved),
    }


def run_fastest_bench(names: tuple[str, ...] = FASTEST_SCENARIOS) -> list[dict[str, Any]]:
    """One row per scenario (see the module)."""
    rows = []
    for name in names:
        row = {"scenario": name, **rank_plans(load_scenario(SCENARIOS_DIR / name))}
        logger.info("%s: %s", name, row)
        rows.append(row)
    return rows

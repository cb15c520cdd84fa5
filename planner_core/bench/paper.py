"""The paper's Sec. IV in one run: Table II, per-floor J*/CPU, method comparison, Monte Carlo, peer.

``run_paper_bench`` (behind ``agv-planner bench paper``) writes ``DIR/paper.json``,
``DIR/paper.md`` (:mod:`planner_core.bench.report`) and PNG figures
(:mod:`planner_core.bench.figures`):

* ``table2``: every exit option of both scenarios (paper, Table II);
* ``per_floor``: every driven floor of the chosen plans, solved by ``hierarchical`` (M0),
  ``direct`` (M1) and ``two-stage`` (M2), and by hierarchical with the rectangle collision model
  (``hierarchical (rectangle)``, its own chosen plan), with the certified :mod:`planner_core.trajectory.lower_bound`
  (the paper's Table "J*/CPU time" and its method comparison on Scenario 2 level 3);
* ``monte_carlo`` (paper, Table III): perturbed starts of Scenario 2's first leg
  (:mod:`planner_core.bench.monte_carlo`), also with the rectangle model;
* ``peers``: OMPL (:mod:`planner_core.peers.ompl_peer`) on the same floors.

Departures from the paper: its maps are blank in the source, so ours are rebuilt from its text
and absolute ``J*`` differ; our exit selection runs on our maps, so Scenario 2's chosen plan may
not be the paper's (1, 1). Solves run in parallel in a spawn process pool
(:mod:`planner_core.bench.pool`, ``workers``).
"""

from __future__ import annotations

import datetime as dt
import json
import logging
import os
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, TextIO

from planner_core.bench import figures
from planner_core.bench.monte_carlo import (
    ANGLE_THREE_SIGMA_RAD,
    DEFAULT_SAMPLES,
    MONTE_CARLO_SCENARIO,
    POSITION_THREE_SIGMA_M,
    QUICK_SAMPLES,
    draw_monte_carlo_starts,
    monte_carlo_summary,
)
from planner_core.bench.pool import TextProgress, run_jobs
from planner_core.bench.report import floor_row, machine_info, render_markdown, table2_rows
from planner_core.map.building import load_scenario
from planner_core.map.floor_map import prepare_floor
from planner_core.map.gvd import floor_gvd
from planner_core.mission import prepare_mission
from planner_core.peers import ompl_peer
from planner_core.selection.exits import select_exits
from planner_core.tasks import METHODS, FloorTask, SolverOptions
from planner_core.trajectory.lower_bound import floor_lower_bound

logger = logging.getLogger(__name__)

SCENARIOS_DIR = Path(__file__).resolve().parents[2] / "scenarios"
PAPER_SCENARIOS = ("scenario-1", "scenario-2")
DEFAULT_PEER_BUDGET_S, QUICK_PEER_BUDGET_S = 5.0, 1.0
# The rectangle collision model's rows (hierarchical) are labelled so in the method column.
RECTANGLE_LABEL = "hierarchical (rectangle)"
RECTANGLE_SOLVER = SolverOptions(collision_model="rectangle")


def _floor_figure_data(building: Any, task: FloorTask, result: dict | None) -> dict:
    """What :func:`figures.plot_floors` draws of one floor: the maps, its GVD, the leg and the trajectory."""
    floor_map = prepare_floor(building.floor(task.level), task.inflation_radius_m)
    gvd = floor_gvd(floor_map)
    return {
        "level": task.level,
        "bounds": task.bounds,
        "raw_parts": task.raw_parts,
        "inflated_parts": task.inflated_parts,
        "gvd_positions": gvd.positions.tolist(),
        "gvd_edges": gvd.edges.tolist(),
        "leg_path": task.path,
        "vehicle": task.vehicle,
        "trajectory": (result or {}).get("trajectory"),
        "status": (result or {}).get("status"),
        "j_star": (result or {}).get("j_star"),
    }


def run_paper_bench(
    out_dir: str | Path,
    *,
    quick: bool = False,
    seed: int = 0,
    samples: int | None = None,
    workers: int | None = None,
    progress: TextIO | None = None,
    scenarios: Sequence[str] = PAPER_SCENARIOS,
    methods: Sequence[str] = METHODS,
    peer_budget_s: float | None = None,
    scenarios_dir: str | Path = SCENARIOS_DIR,
) -> dict:
    """Run the paper's benchmark; write ``paper.json``, ``paper.md`` and PNGs to ``out_dir``; return the report."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    samples = samples if samples is not None else (QUICK_SAMPLES if quick else DEFAULT_SAMPLES)
    workers = workers or os.cpu_count() or 1
    peer_budget_s = peer_budget_s if peer_budget_s is not None else (QUICK_PEER_BUDGET_S if quick else DEFAULT_PEER_BUDGET_S)
    started = time.monotonic()

    loaded = {name: load_scenario(Path(scenarios_dir) / f"{name}.json") for name in dict.fromkeys([*scenarios, MONTE_CARLO_SCENARIO])}
    table2, plans = [], {}
    for name in scenarios:
        scenario = loaded[name]
        selection = select_exits(scenario.building(), scenario.mission, vehicle=scenario.vehicle, openness=scenario.openness)
        table2 += table2_rows(name, scenario, selection)
        for method in methods:
            plans[name, method] = prepare_mission(
                scenario.building(), scenario.mission, vehicle=scenario.vehicle, method=method, openness=scenario.openness
            )
        # The real-body model beside the paper's disc (issue 20), hierarchical only.
        plans[name, RECTANGLE_LABEL] = prepare_mission(
            scenario.building(), scenario.mission, vehicle=scenario.vehicle, openness=scenario.openness, solver=RECTANGLE_SOLVER
        )

    mc_scenario = loaded[MONTE_CARLO_SCENARIO]
    mc_plan = prepare_mission(mc_scenario.building(), mc_scenario.mission, vehicle=mc_scenario.vehicle, openness=mc_scenario.openness)
    mc_task = next(task for task in mc_plan.floor_tasks if task.level == mc_scenario.mission.resolved(mc_scenario).start_pose.level)
    mc_floor_map = prepare_floor(mc_scenario.building().floor(mc_task.level), mc_task.inflation_radius_m)
    mc_starts, redraws = draw_monte_carlo_starts(mc_task, mc_floor_map, samples, seed)
    # The same starts with the rectangle model (a start whose disc is clear has a clear body), on its own plan's leg.
    mc_rectangle_plan = prepare_mission(
        mc_scenario.building(), mc_scenario.mission, vehicle=mc_scenario.vehicle, openness=mc_scenario.openness, solver=RECTANGLE_SOLVER
    )
    mc_rectangle_task = next(task for task in mc_rectangle_plan.floor_tasks if task.level == mc_task.level)
    mc_tasks = {method: mc_task.model_copy(update={"method": method}) for method in methods} | {RECTANGLE_LABEL: mc_rectangle_task}

    jobs: list[tuple[str, dict, dict, str]] = []
    for (name, method), plan in plans.items():
        jobs += [("solve", task.model_dump(mode="json"), {}, f"{name} L{task.level} {method}") for task in plan.floor_tasks]
    for label, base_task in mc_tasks.items():
        for number, start in enumerate(mc_starts):
            task = base_task.model_copy(update={"start": base_task.start.model_copy(update=start)})
            jobs.append(("solve", task.model_dump(), {}, f"Monte Carlo {label} #{number + 1}"))
    peer_tasks = [(name, task) for name in scenarios for task in plans[name, methods[0]].floor_tasks]
    if ompl_peer.OMPL_AVAILABLE:
        jobs += [
            ("peer", task.model_dump(), {"time_budget_s": peer_budget_s, "seed": seed}, f"OMPL {name} L{task.level}")
            for name, task in peer_tasks
        ]
    logger.info("paper bench: %d jobs on %d workers", len(jobs), workers)
    results = run_jobs(jobs, workers, TextProgress(len(jobs), progress))

    cursor = 0
    per_floor, solved = [], {}
    bounds_s = {}
    for (name, method), plan in plans.items():
        for task in plan.floor_tasks:
            if (name, task.level) not in bounds_s:
                bounds_s[name, task.level] = floor_lower_bound(task).time_s
            solved[name, task.level, method] = results[cursor]
            per_floor.append(floor_row(name, task, method, results[cursor], bounds_s[name, task.level]))
            cursor += 1
    mc_results = {}
    for label in mc_tasks:
        mc_results[label] = results[cursor : cursor + samples]
        cursor += samples
    peer_rows = []
    if ompl_peer.OMPL_AVAILABLE:
        for (name, task), result in zip(peer_tasks, results[cursor:]):
            ours = solved.get((name, task.level, "hierarchical"), {})
            peer_rows.append(
                {
                    "scenario": name,
                    **{k: v for k, v in result.items() if k != "path"},
                    "ours_j_star": ours.get("j_star"),
                    "lower_bound_s": bounds_s[name, task.level],
                }
            )

    figure_names = []
    for name in scenarios:
        building = loaded[name].building()
        plan = plans[name, methods[0]]
        floors = [_floor_figure_data(building, task, solved.get((name, task.level, "hierarchical"))) for task in plan.floor_tasks]
        figures.plot_floors(
            out_dir / f"{name}-floors.png", title=f"{name}: GVD, chosen plan {tuple(plan.exits)}, trajectories", floors=floors
        )
        trajectories = {f"level {floor['level']}": floor["trajectory"] for floor in floors if floor["trajectory"]}
        figures.plot_profiles(
            out_dir / f"{name}-profiles.png", title=f"{name}: states and controls (hierarchical)", trajectories=trajectories
        )
        figure_names += [f"{name}-floors.png", f"{name}-profiles.png"]
    figures.plot_pareto(
        out_dir / "pareto.png", options_by_scenario={name: [row for row in table2 if row["scenario"] == name] for name in scenarios}
    )
    figure_names.append("pareto.png")
    if MONTE_CARLO_SCENARIO in scenarios:
        by_method = {
            method: solved[MONTE_CARLO_SCENARIO, mc_task.level, method]["trajectory"]
            for method in methods
            if (solved.get((MONTE_CARLO_SCENARIO, mc_task.level, method)) or {}).get("trajectory")
        }
        figures.plot_method_comparison(
            out_dir / "method-comparison.png",
            title=f"{MONTE_CARLO_SCENARIO} level {mc_task.level}: methods compared",
            floor=_floor_figure_data(mc_scenario.building(), mc_task, None),
            trajectories=by_method,
            statuses={method: str(solved[MONTE_CARLO_SCENARIO, mc_task.level, method].get("status")) for method in by_method},
        )
        figure_names.append("method-comparison.png")

    report = {
        "machine": machine_info(),
        "date": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
        "settings": {
            "quick": quick,
            "seed": seed,
            "samples": samples,
            "workers": workers,
            "methods": list(methods),
            "scenarios": list(scenarios),
            "peer_budget_s": peer_budget_s,
            "wall_time_s": None,
        },
        "table2": table2,
        "per_floor": per_floor,
        "monte_carlo": {
            "scenario": MONTE_CARLO_SCENARIO,
            "level": mc_task.level,
            "exits": mc_plan.exits,
            "samples": samples,
            "seed": seed,
            "three_sigma": {
                "x_m": POSITION_THREE_SIGMA_M,
                "y_m": POSITION_THREE_SIGMA_M,
                "theta_rad": ANGLE_THREE_SIGMA_RAD,
                "phi_rad": ANGLE_THREE_SIGMA_RAD,
            },
            "redraws": redraws,
            "nominal_start": mc_task.start.model_dump(),
            "starts": mc_starts,
            "methods": {label: monte_carlo_summary(mc_results[label]) for label in mc_tasks},
        },
        "peers": {
            "ompl": {
                "available": ompl_peer.OMPL_AVAILABLE,
                "planner": "rrtstar",
                "time_budget_s": peer_budget_s,
                "seed": seed,
                "rows": peer_rows,
            }
        },
        "figures": figure_names,
    }
    report["settings"]["wall_time_s"] = time.monotonic() - started
    (out_dir / "paper.json").write_text(json.dumps(report, indent=1))
    (out_dir / "paper.md").write_text(render_markdown(report))
    return report

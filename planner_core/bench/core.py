"""Benchmarks of the exit-selection core, for ``agv-planner bench core``.

Each row times one operation (median of repeats, wall clock and process CPU) and, where there is
one, a baseline measured in the same run: the paper's way of searching (networkx A* once per leg
pair) against our one Dijkstra per source, and full enumeration against the label-setting search.
"""

from __future__ import annotations

import math
import statistics
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import networkx as nx
import numpy as np

from planner_core.map.building import Floor, load_scenario
from planner_core.map.floor_map import prepare_floor
from planner_core.map.gvd import build_gvd, clear_gvd_cache
from planner_core.selection.exits import select_exits
from planner_core.selection.legs import build_leg_table
from planner_core.selection.search import connect_point
from planner_core.vehicle import VehicleProfile

SCENARIOS_DIR = Path(__file__).resolve().parents[2] / "scenarios"


def _median_ms(operation: Callable[[], object], repeats: int) -> tuple[float, float]:
    """Median wall and CPU time [ms] of ``operation`` over ``repeats`` runs."""
    walls, cpus = [], []
    for _ in range(repeats):
        wall, cpu = time.perf_counter(), time.process_time()
        operation()
        walls.append(time.perf_counter() - wall)
        cpus.append(time.process_time() - cpu)
    return 1e3 * statistics.median(walls), 1e3 * statistics.median(cpus)


def random_floor(obstacle_count: int = 20, seed: int = 1) -> Floor:
    """A 12 m x 8 m floor with ``obstacle_count`` random rectangles (seeded)."""
    rng = np.random.default_rng(seed)
    obstacles = []
    for index in range(obstacle_count):
        x, y = rng.uniform(0.5, 11.0), rng.uniform(0.5, 7.0)
        width, height = rng.uniform(0.2, 1.0, size=2)
        obstacles.append({"id": f"box-{index}", "rect": [x, y, min(x + width, 12.0), min(y + height, 8.0)]})
    return Floor.model_validate({"level": 1, "bounds": {"x_min": 0, "y_min": 0, "x_max": 12, "y_max": 8}, "obstacles": obstacles})


def _astar_legs_baseline(building, mission) -> None:
    """Every leg of a mission by networkx A*, one search per (arrival, departure) pair, as the paper does."""
    table = build_leg_table(building, mission)
    for index, level in enumerate(table.chain):
        gvd, floor_map = table.gvds[level], table.floor_maps[level]
        for arrival in table.arrivals(index):
            for departure in table.departures(index):
                if arrival == departure:
                    continue
                graph = nx.Graph()
                graph.add_weighted_edges_from((int(a), int(b), float(w)) for (a, b), w in zip(gvd.edges, gvd.edge_length_m))
                ends = {"a": table.pose(level, arrival), "b": table.pose(level, departure)}
                points = {name: np.array([pose.x, pose.y]) for name, pose in ends.items()}
                for name, point in points.items():
                    for node, distance in connect_point(gvd, floor_map, point):
                        graph.add_edge(name, node, weight=distance)

                def heuristic(u, v, points=points, positions=gvd.positions):
                    pu = points[u] if isinstance(u, str) else positions[u]
                    pv = points[v] if isinstance(v, str) else positions[v]
                    return math.dist(pu, pv)

                try:
                    nx.astar_path(graph, "a", "b", heuristic=heuristic)
                except nx.NetworkXNoPath:
                    pass


def run_core_bench(repeats: int = 20) -> list[dict[str, Any]]:
    """Time GVD construction, exit selection and the tall-building search; rows for the command line."""
    rows: list[dict[str, Any]] = []
    radius_m = VehicleProfile().half_diagonal_m

    floor_map = prepare_floor(random_floor(), radius_m)
    wall_ms, cpu_ms = _median_ms(lambda: build_gvd(floor_map), repeats)
    gvd = build_gvd(floor_map)
    rows.append(
        {
            "benchmark": "GVD, 12 m x 8 m floor, 20 obstacles",
            "median_ms": round(wall_ms, 2),
            "cpu_ms": round(cpu_ms, 2),
            "detail": f"{len(gvd.positions)} nodes, {len(gvd.edges)} edges, resolution {gvd.resolution_m} m",
            "target_ms": 50,
        }
    )

    scenario = load_scenario(SCENARIOS_DIR / "scenario-2.json")
    building, mission = scenario.building(), scenario.mission
    select_exits(building, mission)  # fills the GVD cache
    wall_ms, cpu_ms = _median_ms(lambda: select_exits(building, mission), repeats)
    astar_ms, _ = _median_ms(lambda: _astar_legs_baseline(building, mission), max(3, repeats // 4))
    rows.append(
        {
            "benchmark": "exit selection, scenario 2 (16 plans), GVDs cached",
            "median_ms": round(wall_ms, 2),
            "cpu_ms": round(cpu_ms, 2),
            "baseline": "legs alone by networkx A* per pair",
            "baseline_ms": round(astar_ms, 2),
            "ratio": round(astar_ms / wall_ms, 2),
            "target_ms": 20,
        }
    )
    labelled_ms, _ = _median_ms(lambda: select_exits(building, mission, enumeration_limit=0), repeats)
    rows.append(
        {
            "benchmark": "exit selection, scenario 2, label-setting search",
            "median_ms": round(labelled_ms, 2),
            "baseline": "enumeration of all 16 plans",
            "baseline_ms": round(wall_ms, 2),
            "ratio": round(wall_ms / labelled_ms, 2),
        }
    )

    tower = load_scenario(SCENARIOS_DIR / "tower-30.json")
    tower_building = tower.building()
    clear_gvd_cache()
    cold_ms, cold_cpu_ms = _median_ms(lambda: select_exits(tower_building, tower.mission), 1)
    warm_ms, warm_cpu_ms = _median_ms(lambda: select_exits(tower_building, tower.mission), 3)
    selection = select_exits(tower_building, tower.mission)
    rows.append(
        {
            "benchmark": "exit selection, 30 levels x 6 lifts, label setting (cold GVD cache)",
            "median_ms": round(cold_ms, 1),
            "cpu_ms": round(cold_cpu_ms, 1),
            "detail": f"{selection.plans_total:.3g} plans, front of {len(selection.options)}",
            "target_ms": 1000,
        }
    )
    rows.append(
        {
            "benchmark": "exit selection, 30 levels x 6 lifts, GVDs cached",
            "median_ms": round(warm_ms, 1),
            "cpu_ms": round(warm_cpu_ms, 1),
            "target_ms": 1000,
        }
    )
    return rows

"""``agv-planner bench buildings``: real maps from import to trajectories.

Each real map under ``scenarios/`` (Open-RMF building maps, the ROS map_server pair) is imported
and each scenario file loaded; per floor the benchmark reports obstacles, vertices, the cold GVD's
time and size; per building the exit selection's time cold (GVDs computed) and warm (cached); and
for a documented mission between named places, each floor's status, J* and CPU of the
hierarchical solve. Peak memory (the process's maximum resident set) is reported after each
building, so growth across buildings shows.
"""

from __future__ import annotations

import logging
import resource
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from planner_core.importers.open_rmf import import_open_rmf_file
from planner_core.importers.ros_maps import import_ros_maps_file
from planner_core.map.building import Mission, Scenario, load_scenario
from planner_core.map.floor_map import prepare_floor
from planner_core.map.gvd import build_gvd, clear_gvd_cache
from planner_core.mission import plan_mission
from planner_core.selection.exits import select_exits
from planner_core.vehicle import VehicleProfile

logger = logging.getLogger(__name__)
SCENARIOS_DIR = Path(__file__).resolve().parents[2] / "scenarios"


@dataclass(frozen=True)
class BuildingCase:
    """A building to benchmark: how it is read, and the mission driven in it (places or poses)."""

    name: str
    load: Callable[[], tuple[Scenario, float]]
    mission: dict[str, Any] | None


def _imported(reader: Callable[[Path], Any], path: Path) -> Callable[[], tuple[Scenario, float]]:
    def load() -> tuple[Scenario, float]:
        start = time.perf_counter()
        scenario = Scenario.model_validate(reader(path).document)
        return scenario, time.perf_counter() - start

    return load


def _scenario(path: Path) -> Callable[[], tuple[Scenario, float]]:
    def load() -> tuple[Scenario, float]:
        start = time.perf_counter()
        scenario = load_scenario(path)
        return scenario, time.perf_counter() - start

    return load


def _places(start: str, goal: str) -> dict[str, Any]:
    return {"start": {"place": start}, "goal": {"place": goal}}


OPEN_RMF = SCENARIOS_DIR / "open-rmf"
ROS_MAPS = SCENARIOS_DIR / "ros-maps"
# The missions: across the building, between places its authors named (the clinic's from a
# treatment room on L1 to the nurse centre on L2, through a lift).
CASES = [
    BuildingCase(
        "clinic (Open-RMF)",
        _imported(import_open_rmf_file, OPEN_RMF / "clinic.building.yaml"),
        _places("L1_left_treatment_1", "L2_right_nurse_center"),
    ),
    BuildingCase("office (Open-RMF)", _imported(import_open_rmf_file, OPEN_RMF / "office.building.yaml"), _places("pantry", "supplies")),
    BuildingCase(
        "airport_terminal (Open-RMF)",
        _imported(import_open_rmf_file, OPEN_RMF / "airport_terminal.building.yaml"),
        _places("junction_n02", "junction_n12"),
    ),
    BuildingCase(
        "depot + warehouse (ROS maps)",
        _imported(import_ros_maps_file, ROS_MAPS / "depot-warehouse.manifest.yaml"),
        _places("depot-dock", "warehouse-far"),
    ),
    BuildingCase("scenario-1", _scenario(SCENARIOS_DIR / "scenario-1.json"), None),
    BuildingCase("scenario-2", _scenario(SCENARIOS_DIR / "scenario-2.json"), None),
    BuildingCase("hospital-upward", _scenario(SCENARIOS_DIR / "hospital-upward.json"), None),
]


def _peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _vertex_count(floor: Any) -> int:
    return sum(len(obstacle.vertices()) for obstacle in floor.obstacles) + len(floor.outline or [])


def run_buildings_bench(*, solve: bool = True, names: list[str] | None = None) -> list[dict[str, Any]]:
    """One row per floor and per mission floor of every case (``names`` picks cases by name); ``solve=False`` skips the OCPs."""
    rows: list[dict[str, Any]] = []
    radius_m = VehicleProfile().half_diagonal_m
    for case in CASES:
        if names is not None and case.name not in names:
            continue
        scenario, import_s = case.load()
        building = scenario.building()
        clear_gvd_cache()
        for floor in building.floors:
            floor_map = prepare_floor(floor, radius_m)
            start = time.perf_counter()
            gvd = build_gvd(floor_map)
            b = floor.bounds
            rows.append(
                {
                    "building": case.name,
                    "what": f"level {floor.level} GVD",
                    "size_m": f"{b.x_max - b.x_min:.0f} x {b.y_max - b.y_min:.0f}",
                    "obstacles": len(floor.obstacles),
                    "vertices": _vertex_count(floor),
                    "import_s": round(import_s, 3),
                    "gvd_s": round(time.perf_counter() - start, 3),
                    "gvd_nodes": len(gvd.positions),
                }
            )
        mission = Mission.model_validate(case.mission) if case.mission is not None else scenario.mission
        if mission is None:
            continue
        clear_gvd_cache()
        start = time.perf_counter()
        selection = select_exits(building, mission)
        cold_s = time.perf_counter() - start
        start = time.perf_counter()
        select_exits(building, mission)
        warm_ms = 1e3 * (time.perf_counter() - start)
        chosen = selection.chosen_option()
        row = {
            "building": case.name,
            "what": "exit selection",
            "plans": len(selection.options),
            "chosen": ",".join(chosen.exits) or "-",
            "length_m": round(chosen.length_m, 2),
            "cold_s": round(cold_s, 3),
            "warm_ms": round(warm_ms, 2),
        }
        rows.append(row)
        if solve:
            result = plan_mission(building, mission)
            for floor_result in result.floors:
                rows.append(
                    {
                        "building": case.name,
                        "what": f"level {floor_result.level} trajectory",
                        "status": floor_result.status,
                        "j_star_s": None if floor_result.j_star is None else round(floor_result.j_star, 2),
                        "cpu_s": round(floor_result.cpu_time_s, 2),
                        "verified": floor_result.verification.passed if floor_result.verification is not None else None,
                    }
                )
        rows[-1]["peak_rss_mb"] = round(_peak_rss_mb(), 0)
        logger.info("%s done", case.name)
    return rows

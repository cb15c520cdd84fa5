"""``agv-planner bench buildings``: real maps from import to trajectories.

Each real map under ``scenarios/`` (Open-RMF building maps, the ROS map_server pair) is imported
and each scenario file loaded; per floor the benchmark reports obstacles, vertices, the cold GVD's
time and size and its SVG picture's drawing time; per building the exit selection's time cold (GVDs computed) and warm (cached); and
for a documented mission between named places, each floor's status, J* and CPU of the
hierarchical solve. Memory is reported after each building: the resident set then (it stays
flat when nothing accumulates across buildings) and the process's peak so far.
"""

from __future__ import annotations

import logging
import resource
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from planner_core.errors import PlannerError
from planner_core.importers.open_rmf import import_open_rmf_file
from planner_core.importers.ros_maps import import_ros_maps_file
from planner_core.map.building import Mission, Scenario, load_scenario
from planner_core.map.floor_map import prepare_floor
from planner_core.map.gvd import clear_gvd_cache, floor_gvd
from planner_core.mission import plan_mission
from planner_core.pictures import building_floor_picture, floor_svg
from planner_core.selection.exits import select_exits
from planner_core.tasks import COLLISION_MODELS, SolverOptions
from planner_core.vehicle import VehicleProfile

logger = logging.getLogger(__name__)
SCENARIOS_DIR = Path(__file__).resolve().parents[2] / "scenarios"


@dataclass(frozen=True)
class BuildingCase:
    """A building to benchmark: how it is read, and the missions driven in it (places or poses; none: the file's own)."""

    name: str
    load: Callable[[], tuple[Scenario, float]]
    missions: tuple[dict[str, Any], ...] = ()


def _timed(read: Callable[[], Scenario]) -> Callable[[], tuple[Scenario, float]]:
    """A case's loader: the building ``read`` gives, and how long reading (and importing) it took [s]."""

    def load() -> tuple[Scenario, float]:
        start = time.perf_counter()
        scenario = read()
        return scenario, time.perf_counter() - start

    return load


def _imported(reader: Callable[[Path], Any], path: Path) -> Callable[[], tuple[Scenario, float]]:
    return _timed(lambda: Scenario.model_validate(reader(path).document))


def random_boxes_building(count: int, size_m: float, seed: int = 1) -> dict[str, Any]:
    """An ``agv-building/1`` document: one floor of ``count`` small random rectangles (0.2-1 m) in a ``size_m`` square,
    the kind of floor whose PUT once took 59 s and 8 GB (its GVD was computed with dense matrices of samples x half-planes)."""
    rng = np.random.default_rng(seed)
    obstacles = []
    for index in range(count):
        x_m, y_m = rng.uniform(0.0, size_m - 2.0, size=2)
        width_m, depth_m = rng.uniform(0.2, 1.0, size=2)
        obstacles.append({"id": f"box-{index}", "rect": [float(x_m), float(y_m), float(x_m + width_m), float(y_m + depth_m)]})
    bounds = {"x_min": 0.0, "y_min": 0.0, "x_max": size_m, "y_max": size_m}
    return {"name": "boxes", "floors": [{"level": 1, "bounds": bounds, "obstacles": obstacles}]}


def _random_rectangles(count: int, size_m: float, seed: int = 1) -> Callable[[], tuple[Scenario, float]]:
    """The random boxes as a bench case's loader."""
    return _timed(lambda: Scenario.model_validate(random_boxes_building(count, size_m, seed)))


def _places(start: str, goal: str, start_heading_rad: float | None = None) -> dict[str, Any]:
    start_pose: dict[str, Any] = {"place": start}
    if start_heading_rad is not None:
        start_pose["heading"] = start_heading_rad
    return {"start": start_pose, "goal": {"place": goal}}


OPEN_RMF = SCENARIOS_DIR / "open-rmf"
ROS_MAPS = SCENARIOS_DIR / "ros-maps"
# The missions run between places the maps' authors named, across the building: up and down
# through lifts where there are lifts, the longest leg of the airport (130 m), and one start with a
# heading forced against the way out (the office's pantry facing +x), which is hard for the OCP.
CASES = [
    BuildingCase(
        "clinic (Open-RMF)",
        _imported(import_open_rmf_file, OPEN_RMF / "clinic.building.yaml"),
        (_places("L1_left_treatment_1", "L2_right_nurse_center"), _places("L2_east_counter", "L1_sub_waiting_area_1")),
    ),
    BuildingCase(
        "office (Open-RMF)",
        _imported(import_open_rmf_file, OPEN_RMF / "office.building.yaml"),
        (_places("pantry", "supplies"), _places("patrol_C", "coe"), _places("pantry", "supplies", start_heading_rad=0.0)),
    ),
    BuildingCase(
        "airport_terminal (Open-RMF)",
        _imported(import_open_rmf_file, OPEN_RMF / "airport_terminal.building.yaml"),
        (_places("junction_n02", "junction_n12"), _places("junction_n02", "junction_n18")),
    ),
    BuildingCase(
        "depot + warehouse (ROS maps)",
        _imported(import_ros_maps_file, ROS_MAPS / "depot-warehouse.manifest.yaml"),
        (_places("depot-dock", "warehouse-far"), _places("warehouse-aisle-a", "depot-east")),
    ),
    BuildingCase("1,249 random boxes (60 m square)", _random_rectangles(1249, 60.0)),
    BuildingCase("scenario-1", _timed(lambda: load_scenario(SCENARIOS_DIR / "scenario-1.json"))),
    BuildingCase("scenario-2", _timed(lambda: load_scenario(SCENARIOS_DIR / "scenario-2.json"))),
    BuildingCase("hospital-upward", _timed(lambda: load_scenario(SCENARIOS_DIR / "hospital-upward.json"))),
]


def _peak_rss_mb() -> float:
    """The process's largest resident set so far [MB] (Linux reports kilobytes)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _rss_mb() -> float | None:
    """The process's resident set now [MB], from /proc (None where there is none)."""
    try:
        pages = int(Path("/proc/self/statm").read_text().split()[1])
    except (OSError, IndexError, ValueError):
        return None
    return pages * resource.getpagesize() / 2**20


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
            gvd = floor_gvd(floor_map)  # cold (the cache was cleared), and cached for the picture
            gvd_s = time.perf_counter() - start
            svg_ms = _svg_ms(building, floor.level)
            b = floor.bounds
            rows.append(
                {
                    "building": case.name,
                    "what": f"level {floor.level} GVD",
                    "size_m": f"{b.x_max - b.x_min:.0f} x {b.y_max - b.y_min:.0f}",
                    "obstacles": len(floor.obstacles),
                    "vertices": _vertex_count(floor),
                    "import_s": round(import_s, 3),
                    "gvd_s": round(gvd_s, 3),
                    "gvd_nodes": len(gvd.positions),
                    "svg_ms": round(svg_ms),
                }
            )
        missions = [Mission.model_validate(m) for m in case.missions] or ([scenario.mission] if scenario.mission is not None else [])
        for number, mission in enumerate(missions, start=1):
            rows += _mission_rows(case.name, number, building, mission, solve=solve)
        rss_mb = _rss_mb()
        rows[-1]["rss_mb"] = None if rss_mb is None else round(rss_mb)
        rows[-1]["peak_rss_mb"] = round(_peak_rss_mb())
        logger.info("%s done", case.name)
    return rows


def _svg_ms(building: Any, level: int, repeats: int = 3) -> float:
    """Median time [ms] to draw the floor's SVG picture (``GET /v1/buildings/{id}/floors/{level}.svg``), its GVD cached."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        floor_svg(building_floor_picture(building, level))
        times.append(time.perf_counter() - start)
    return 1000 * statistics.median(times)


def _describe(pose: Any) -> str:
    heading = "" if pose.heading is None else f" heading {pose.heading:g}"
    return f"{pose.place}{heading}" if hasattr(pose, "place") else f"L{pose.level} ({pose.x:g}, {pose.y:g}){heading}"


def _mission_rows(building_name: str, number: int, building: Any, mission: Mission, *, solve: bool) -> list[dict[str, Any]]:
    """The exit selection (cold, then warm) of one mission and, with ``solve``, each floor's hierarchical solve with
    either collision model (``collision_model`` of the solver options)."""
    clear_gvd_cache()
    start = time.perf_counter()
    selection = select_exits(building, mission)
    cold_s = time.perf_counter() - start
    start = time.perf_counter()
    select_exits(building, mission)
    warm_ms = 1e3 * (time.perf_counter() - start)
    chosen = selection.chosen_option()
    rows: list[dict[str, Any]] = [
        {
            "building": building_name,
            "what": f"mission {number}: {_describe(mission.start)} -> {_describe(mission.goal)}",
            "plans": len(selection.options),
            "chosen": ",".join(chosen.exits) or "-",
            "length_m": round(chosen.length_m, 2),
            "cold_s": round(cold_s, 3),
            "warm_ms": round(warm_ms, 2),
        }
    ]
    if not solve:
        return rows
    for model in COLLISION_MODELS:
        try:
            result = plan_mission(building, mission, solver=SolverOptions(collision_model=model))
        except PlannerError as error:  # the rectangle model's guide map may open a route the disc's closes, and so on
            rows.append({"building": building_name, "what": f"mission {number}", "model": model, "status": f"refused: {error}"})
            continue
        for floor in result.floors:
            rows.append(
                {
                    "building": building_name,
                    "what": f"mission {number}: level {floor.level}",
                    "model": model,
                    "status": floor.status,
                    "j_star_s": None if floor.j_star is None else round(floor.j_star, 2),
                    "cpu_s": round(floor.cpu_time_s, 2),
                    "verified": floor.verification.passed if floor.verification is not None else None,
                }
            )
    return rows

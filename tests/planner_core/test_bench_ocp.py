import math
from pathlib import Path

import pytest

from planner_core.bench.ocp import benchmark_hard_starts, benchmark_perturbed, hard_start_tasks, summarise
from planner_core.map.building import load_scenario
from planner_core.mission import prepare_mission


def _row(method: str, cpu_time_s: float, status: str = "optimal", build_time_s: float = 0.0) -> dict:
    return {"method": method, "status": status, "cpu_time_s": cpu_time_s, "build_time_s": build_time_s, "iterations": [10, 5]}


def test_the_summary_compares_every_method_with_the_hierarchical_one_in_the_same_run():
    rows = [
        _row("hierarchical", 0.2, build_time_s=0.05),
        _row("hierarchical", 0.4),
        _row("hierarchical", 0.3),
        _row("direct", 1.0),
        _row("direct", 2.0, status="infeasible"),
        _row("direct", 0.6, build_time_s=0.07),
    ]
    hierarchical, direct = summarise(rows)
    assert hierarchical["optimal"] == "3/3" and direct["optimal"] == "2/3"
    assert hierarchical["median_cpu_s"] == pytest.approx(0.3) and hierarchical["max_cpu_s"] == pytest.approx(0.4)
    assert direct["total_cpu_s"] == pytest.approx(3.6)
    assert direct["median_vs_hierarchical"] == pytest.approx(1.0 / 0.3)
    assert direct["total_vs_hierarchical"] == pytest.approx(3.6 / 0.9)
    assert hierarchical["total_vs_hierarchical"] == pytest.approx(1.0)
    assert hierarchical["max_build_s"] == 0.05 and direct["max_build_s"] == 0.07
    assert hierarchical["iterations"] == 45


def test_perturbed_starts_are_seeded_moved_within_the_stated_ranges_and_solved():
    path = Path(__file__).resolve().parents[2] / "scenarios" / "warehouse-one-floor.json"
    scenario = load_scenario(path)
    nominal = prepare_mission(scenario.building(), scenario.mission, vehicle=scenario.vehicle).floor_tasks[0].start
    first = benchmark_perturbed([path], starts_per_floor=2, seed=3)
    again = benchmark_perturbed([path], starts_per_floor=2, seed=3)
    assert [row["from"] for row in first] == [row["from"] for row in again] and [row["start"] for row in first] == [0, 1]
    for row in first:
        moved = row["from"]
        assert 0 < max(abs(moved["x"] - nominal.x), abs(moved["y"] - nominal.y)) <= 0.1
        assert abs(moved["heading"] - nominal.heading) <= math.radians(5) and abs(moved["phi"]) <= math.radians(5)
        assert row["status"] == "optimal"


SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"


def test_hard_starts_are_seeded_far_off_the_mission_start_and_accepted_by_the_mission():
    paths = [SCENARIOS / "scenario-1.json", SCENARIOS / "warehouse-one-floor.json"]
    first = hard_start_tasks(paths, starts_per_scenario=3, seed=7)
    again = hard_start_tasks(paths, starts_per_scenario=3, seed=7)
    other = hard_start_tasks(paths, starts_per_scenario=3, seed=8)
    assert [(name, number) for name, number, _ in first] == [
        (name, number) for name in ("scenario-1", "warehouse-one-floor") for number in range(3)
    ]
    assert [task.start for *_, task in first] == [task.start for *_, task in again] != [task.start for *_, task in other]
    for name, _, task in first:
        nominal = load_scenario(SCENARIOS / f"{name}.json").mission.start
        assert abs(task.start.x - nominal.x) <= 1.0 and abs(task.start.y - nominal.y) <= 1.0 and abs(task.start.phi) <= 0.5
        assert abs(task.start.heading - nominal.heading) <= math.pi and task.level == nominal.level
        assert tuple(task.path[0]) == pytest.approx((task.start.x, task.start.y))  # the path begins at the moved start
    # Seed 7's first start (the hard starts of docs/benchmarks.md).
    assert (first[0][2].start.x, first[0][2].start.heading) == pytest.approx((1.0717640086133784, -2.777174661613141))


def test_the_hard_start_benchmark_solves_every_start_with_each_method_over_a_process_pool():
    rows = benchmark_hard_starts(
        [SCENARIOS / "tower-30.json"], starts_per_scenario=2, seed=7, methods=("hierarchical", "direct"), workers=2
    )
    assert [(row["method"], row["start"]) for row in rows] == [("hierarchical", 0), ("direct", 0), ("hierarchical", 1), ("direct", 1)]
    assert rows[0]["from"] == rows[1]["from"] != rows[2]["from"]
    assert all(row["status"] == "optimal" and row["j_star"] > 0 for row in rows)

"""``bench buildings``: its missions name real places, and its rows report what the imports hold."""

from __future__ import annotations

from planner_core.bench.buildings import CASES, run_buildings_bench
from planner_core.map.building import Mission


def test_every_benchmark_mission_resolves_on_its_building():
    for case in CASES:
        scenario, import_s = case.load()
        assert import_s >= 0
        missions = [Mission.model_validate(m) for m in case.missions] or ([scenario.mission] if scenario.mission else [])
        for mission in missions:
            resolved = mission.resolved(scenario)
            assert resolved.start_pose.level in scenario.levels() and resolved.goal_pose.level in scenario.levels()


def test_rows_count_the_imported_floors_obstacles_and_vertices():
    rows = run_buildings_bench(solve=False, names=["office (Open-RMF)"])
    scenario, _ = next(case for case in CASES if case.name == "office (Open-RMF)").load()
    floor = scenario.floors[0]
    gvd_row = rows[0]
    assert gvd_row["what"] == "level 1 GVD" and gvd_row["obstacles"] == len(floor.obstacles)
    assert gvd_row["vertices"] == sum(len(o.vertices()) for o in floor.obstacles) + len(floor.outline)
    assert gvd_row["gvd_nodes"] > 100
    missions = [row for row in rows if row["what"].startswith("mission")]
    assert [row["what"].split(":")[0] for row in missions] == ["mission 1", "mission 2", "mission 3"]
    assert all(row["length_m"] > 5 and "status" not in row for row in missions)
    assert rows[-1]["peak_rss_mb"] > 0

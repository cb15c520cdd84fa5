"""Connector timing, the mission timeline and the `fastest` rule on a two-level building with a near lift that keeps you waiting."""

from __future__ import annotations

import math

import pytest
from pydantic import ValidationError

from planner_core import Mission, NoTimelineError, Scenario, mission_timeline, plan_mission, prepare_mission, select_exits
from planner_core.trajectory.lower_bound import min_time_s
from planner_core.vehicle import VehicleProfile

NEAR_TIMING = {"wait_s": 120.0}
FAR_TIMING = {"door_s": 4.0, "per_level_s": 3.0, "wait_s": 10.0}


def building(**far_timing) -> Scenario:
    floor = {"bounds": {"x_min": 0, "y_min": 0, "x_max": 12, "y_max": 8}}
    return Scenario.model_validate(
        {
            "floors": [{"level": 1, **floor}, {"level": 2, **floor}],
            "connectors": [
                {
                    "id": "near",
                    "stops": [{"level": 1, "x": 3, "y": 4, "heading": 0}, {"level": 2, "x": 3, "y": 4, "heading": 0}],
                    "timing": NEAR_TIMING,
                },
                {
                    "id": "far",
                    "stops": [{"level": 1, "x": 10, "y": 4, "heading": 0}, {"level": 2, "x": 10, "y": 4, "heading": 0}],
                    "timing": far_timing or FAR_TIMING,
                },
            ],
            "mission": {"start": {"level": 1, "x": 1, "y": 4, "heading": 0}, "goal": {"level": 2, "x": 1.5, "y": 4, "heading": math.pi}},
        }
    )


def test_timing_defaults_to_nothing_and_refuses_negative_or_absurd_times():
    plain = Scenario.model_validate({"floors": [{"level": 1, "bounds": {"x_min": 0, "y_min": 0, "x_max": 1, "y_max": 1}}]})
    assert plain.connectors == []
    with pytest.raises(ValidationError, match="greater than or equal to 0"):
        building(door_s=-1.0)
    with pytest.raises(ValidationError, match="less than or equal to 86400"):
        building(wait_s=1e9)
    assert building().connector("near").timing.ride_s(2) == 120.0
    assert building().connector("far").timing.ride_s(1) == 10.0 + 2 * 4.0 + 3.0


def test_fastest_takes_the_far_lift_that_does_not_keep_you_waiting():
    scenario = building()
    shortest = select_exits(scenario.building(), scenario.mission, rule="shortest")
    fastest = select_exits(scenario.building(), scenario.mission, rule="fastest")
    by_exit = {tuple(option.exits): option for option in fastest.options}
    assert shortest.chosen_option().exits == ["near"] and fastest.chosen_option().exits == ["far"]
    vehicle = VehicleProfile()
    for exits, ride_s in ((("near",), 120.0), (("far",), 21.0)):
        option = by_exit[exits]
        drives_s = sum(min_time_s(leg.length_m, vehicle.v_max_m_s, vehicle.a_max_m_s2, vehicle.jerk_max_m_s3) for leg in option.legs)
        assert option.time_s == pytest.approx(drives_s + ride_s)


def test_the_timeline_adds_each_floors_j_star_and_the_ride_end_to_end():
    scenario = building()
    result = plan_mission(scenario.building(), scenario.mission, exits=["far"])
    assert [floor.status for floor in result.floors] == ["optimal", "optimal"]
    assert [(r.connector, r.from_level, r.to_level, r.levels, r.duration_s) for r in result.rides] == [("far", 1, 2, 1, 21.0)]
    events = mission_timeline(result)
    j1, j2 = result.floors[0].j_star, result.floors[1].j_star
    assert [(e.kind, e.level, e.connector) for e in events] == [("drive", 1, None), ("ride", None, "far"), ("drive", 2, None)]
    assert [(e.start_s, e.end_s) for e in events] == [
        (0.0, pytest.approx(j1)),
        (pytest.approx(j1), pytest.approx(j1 + 21.0)),
        (pytest.approx(j1 + 21.0), pytest.approx(j1 + 21.0 + j2)),
    ]
    assert result.mission_time_s == pytest.approx(j1 + j2 + 21.0) and result.j_star_total == pytest.approx(j1 + j2)


def test_a_floor_without_j_star_or_a_plan_without_rides_has_no_timeline():
    scenario = building()
    result = plan_mission(scenario.building(), scenario.mission, exits=["far"])
    unsolved = result.model_copy(update={"floors": [result.floors[0].model_copy(update={"j_star": None}), result.floors[1]]})
    with pytest.raises(NoTimelineError, match="level\\(s\\) 1 have no trajectory"):
        mission_timeline(unsolved)
    with pytest.raises(NoTimelineError, match="planned before rides were recorded"):
        mission_timeline(result.model_copy(update={"rides": []}))


def test_a_plan_carries_its_rides_and_floor_names():
    document = building().model_dump(mode="json", exclude_none=True)
    document["floors"][0]["name"], document["floors"][1]["name"] = "ground", "first"
    scenario = Scenario.model_validate(document)
    plan = prepare_mission(scenario.building(), Mission.model_validate(document["mission"]), exits=["near"])
    assert plan.floor_names == ["ground", "first"]
    assert [(r.connector, r.duration_s) for r in plan.rides] == [("near", 120.0)]

"""Format additions: a floor's outline (outside it is an obstacle everywhere), elevation, places and poses by place."""

from __future__ import annotations

import hashlib
import json
import math

import numpy as np
import pytest
from pydantic import ValidationError
from shapely.geometry import Point, Polygon

from planner_core import InvalidMissionError, Mission, Scenario, Trajectory, plan_mission, select_exits, verify_trajectory
from planner_core.map.floor_map import OUTSIDE_OUTLINE_ID, prepare_floor
from planner_core.map.gvd import floor_gvd
from planner_core.vehicle import VehicleProfile

# An L-shaped room in a 10 m x 10 m box: the top-right 6 m x 6 m lies outside it.
L_OUTLINE = [[0, 0], [10, 0], [10, 4], [4, 4], [4, 10], [0, 10]]


def l_building(**extra) -> dict:
    return {
        "format": "agv-building/1",
        "name": "L",
        "floors": [
            {
                "level": 1,
                "name": "ground",
                "elevation_m": 0.0,
                "bounds": {"x_min": 0, "y_min": 0, "x_max": 10, "y_max": 10},
                "outline": L_OUTLINE,
            }
        ],
        "places": [
            {"name": "north", "level": 1, "x": 1.5, "y": 8.5, "heading": -math.pi / 2},
            {"name": "east", "level": 1, "x": 8.5, "y": 1.5},
        ],
        **extra,
    }


def test_the_gvd_and_the_exit_path_stay_inside_the_outline():
    building = Scenario.model_validate(l_building()).building()
    floor_map = prepare_floor(building.floor(1), VehicleProfile().half_diagonal_m)
    assert any(part.obstacle_id == OUTSIDE_OUTLINE_ID for part in floor_map.raw_parts)
    outline = Polygon(L_OUTLINE)
    gvd = floor_gvd(floor_map)
    assert all(outline.buffer(-VehicleProfile().half_diagonal_m + 1e-6).contains(Point(p)) for p in gvd.positions)
    selection = select_exits(building, Mission.model_validate({"start": {"place": "north"}, "goal": {"place": "east"}}))
    path = selection.chosen_option().legs[0].path
    assert all(outline.contains(Point(p)) for p in path)
    assert selection.chosen_option().length_m > math.dist((1.5, 8.5), (8.5, 1.5))  # round the corner, not across it


def test_a_trajectory_keeps_the_real_footprint_inside_the_outline():
    building = Scenario.model_validate(l_building()).building()
    vehicle = VehicleProfile()
    result = plan_mission(building, Mission.model_validate({"start": {"place": "north"}, "goal": {"place": "east", "heading": 0.0}}))
    floor = result.floors[0]
    assert floor.status == "optimal" and floor.verification.passed
    outline = Polygon(L_OUTLINE)
    trajectory = floor.trajectory
    for x, y, theta in zip(trajectory.x, trajectory.y, trajectory.theta):
        assert outline.buffer(1e-6).contains(Polygon(vehicle.footprint_corners(x, y, theta)))
    assert (trajectory.x[-1], trajectory.y[-1]) == (pytest.approx(8.5, abs=1e-3), pytest.approx(1.5, abs=1e-3))
    assert trajectory.theta[0] == pytest.approx(-math.pi / 2, abs=1e-6)


def test_the_verifier_sees_the_outside_of_the_outline_as_an_obstacle():
    building = Scenario.model_validate(l_building()).building()
    floor_map = prepare_floor(building.floor(1), VehicleProfile().half_diagonal_m)
    # A straight drive at rest-to-rest speed 0 along y = 6 from x = 1 to x = 8 cuts through the missing quarter.
    n = 40
    xs = np.linspace(1.0, 8.0, n + 1)
    trajectory = Trajectory.model_construct(
        t=np.linspace(0.0, 20.0, n + 1).tolist(),
        x=xs.tolist(),
        y=[6.0] * (n + 1),
        v=[0.35] * (n + 1),
        a=[0.0] * (n + 1),
        theta=[0.0] * (n + 1),
        phi=[0.0] * (n + 1),
        jerk=[0.0] * n,
        omega=[0.0] * n,
    )
    report = verify_trajectory(
        trajectory, vehicle=VehicleProfile(), raw_parts=[part.vertices for part in floor_map.raw_parts], bounds=floor_map.bounds
    )
    assert not report.collision_free and not report.passed
    inside_only = [part.vertices for part in floor_map.raw_parts if part.obstacle_id != OUTSIDE_OUTLINE_ID]
    assert verify_trajectory(trajectory, vehicle=VehicleProfile(), raw_parts=inside_only, bounds=floor_map.bounds).collision_free


def test_a_pose_outside_the_outline_is_refused_by_name():
    building = Scenario.model_validate(l_building()).building()
    mission = Mission.model_validate({"start": {"level": 1, "x": 8.0, "y": 8.0}, "goal": {"place": "east"}})
    with pytest.raises(InvalidMissionError, match=r"start \(8.0, 8.0\) is outside the outline of level 1") as refusal:
        select_exits(building, mission)
    assert refusal.value.subject == "start"


def test_a_floor_without_outline_hashes_as_before_outlines_existed():
    floor_dict = {
        "level": 2,
        "name": "x",
        "bounds": {"x_min": 0, "y_min": 0, "x_max": 5, "y_max": 5},
        "obstacles": [{"id": "a", "rect": [1, 1, 2, 2]}],
    }
    floor = Scenario.model_validate({"floors": [floor_dict]}).floors[0]
    # The payload hashed before outlines existed: the floor's dump without name and level (floats as pydantic writes them).
    before = {
        "bounds": {"x_min": 0.0, "y_min": 0.0, "x_max": 5.0, "y_max": 5.0},
        "obstacles": [{"id": "a", "rect": [1.0, 1.0, 2.0, 2.0], "polygon": None}],
    }
    expected = hashlib.sha256(json.dumps(before, sort_keys=True).encode()).hexdigest()
    assert floor.content_hash() == expected
    with_outline = Scenario.model_validate({"floors": [{**floor_dict, "outline": [[0, 0], [5, 0], [5, 5]]}]}).floors[0]
    assert with_outline.content_hash() != expected


@pytest.mark.parametrize(
    "outline, location, message",
    [
        ([[0, 0], [10, 0], [0, 10], [10, 10]], "floors.0.outline", "self-intersecting"),
        ([[0, 0], [11, 0], [0, 10]], "floors.0.outline", r"vertex \(11, 0\) is outside the floor's bounds"),
        ([[0, 0], [5, 5], [10, 10]], "floors.0.outline", "degenerate"),
        ([[0, 0], [1, 1]], "floors.0.outline", "at least 3"),
    ],
)
def test_bad_outlines_are_refused_at_the_outline(outline, location, message):
    document = l_building()
    document["floors"][0]["outline"] = outline
    with pytest.raises(ValidationError, match=message) as refusal:
        Scenario.model_validate(document)
    assert [".".join(map(str, e["loc"])) for e in refusal.value.errors()] == [location]


@pytest.mark.parametrize(
    "places, location, message",
    [
        (
            [{"name": "a", "level": 1, "x": 1, "y": 1}, {"name": "a", "level": 1, "x": 2, "y": 2}],
            "places.1.name",
            "duplicate place name 'a'",
        ),
        ([{"name": "a", "level": 4, "x": 1, "y": 1}], "places.0.level", "place 'a' is on level 4, which does not exist"),
        ([{"name": "a", "level": 1, "x": 11, "y": 1}], "places.0", r"place 'a' \(11.0, 1.0\) is outside level 1"),
    ],
)
def test_bad_places_are_refused_naming_the_place(places, location, message):
    with pytest.raises(ValidationError, match=message) as refusal:
        Scenario.model_validate(l_building(places=places))
    assert [".".join(map(str, e["loc"])) for e in refusal.value.errors()] == [location]


def test_a_pose_by_place_takes_the_place_and_may_replace_its_heading():
    building = Scenario.model_validate(l_building()).building()
    mission = Mission.model_validate({"start": {"place": "north", "phi": 0.1}, "goal": {"place": "east", "heading": 1.0}}).resolved(
        building
    )
    assert (mission.start_pose.level, mission.start_pose.x, mission.start_pose.y) == (1, 1.5, 8.5)
    assert mission.start_pose.heading == pytest.approx(-math.pi / 2) and mission.start_pose.phi == 0.1
    assert (mission.goal_pose.x, mission.goal_pose.y, mission.goal_pose.heading) == (8.5, 1.5, 1.0)
    plain = Mission.model_validate({"start": {"level": 1, "x": 1, "y": 1}, "goal": {"level": 1, "x": 2, "y": 1}})
    assert plain.resolved(building) is plain


def test_an_unknown_place_is_refused_naming_the_pose():
    building = Scenario.model_validate(l_building()).building()
    with pytest.raises(InvalidMissionError, match="goal: the building has no place 'lobby'.*'north', 'east'") as refusal:
        select_exits(building, Mission.model_validate({"start": {"place": "north"}, "goal": {"place": "lobby"}}))
    assert refusal.value.subject == "goal.place"
    with pytest.raises(ValidationError, match="no place 'lobby'") as refusal:
        Scenario.model_validate(l_building(mission={"start": {"place": "lobby"}, "goal": {"place": "east"}}))
    assert [".".join(map(str, e["loc"])) for e in refusal.value.errors()] == ["mission.start.place"]


def test_a_pose_is_validated_as_the_one_form_it_takes():
    with pytest.raises(ValidationError) as refusal:
        Mission.model_validate({"start": {"level": 1, "x": 1}, "goal": {"place": "east", "x": 1}})
    assert sorted(".".join(map(str, e["loc"])) for e in refusal.value.errors()) == ["goal.x", "start.y"]


def test_elevation_is_kept_and_does_not_change_the_geometry_hash():
    low = Scenario.model_validate(l_building()).floors[0]
    document = l_building()
    document["floors"][0]["elevation_m"] = 12.5
    high = Scenario.model_validate(document).floors[0]
    assert high.elevation_m == 12.5 and high.content_hash() == low.content_hash()
    assert np.isclose(Polygon(high.outline_vertices()).area, 64.0) and Polygon(high.outline_vertices()).exterior.is_ccw

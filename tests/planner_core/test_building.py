"""The building format ``agv-building/1``: what is accepted, and what is refused with which message."""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path

import pytest
from hypothesis import given, settings
from pydantic import ValidationError
from shapely.geometry import Polygon as ShapelyPolygon

from planner_core.map.building import (
    MAX_COORDINATE_M,
    MAX_FLOOR_VERTICES,
    MAX_POLYGON_VERTICES,
    Bounds,
    Building,
    Floor,
    Mission,
    Obstacle,
    Scenario,
    StartPose,
    load_mission,
    load_scenario,
)
from tests.planner_core.strategies import building_dict, floor_dict, floors, star_polygons

DESIGN_EXAMPLE = {
    "format": "agv-building/1",
    "name": "scenario-1",
    "obstacles_inflated": False,
    "floors": [
        {
            "level": 3,
            "name": "L3",
            "bounds": {"x_min": 0, "y_min": 0, "x_max": 12, "y_max": 8},
            "obstacles": [
                {"id": "wall-1", "rect": [5.0, 0.0, 5.5, 6.0]},
                {"id": "pillar", "polygon": [[2, 2], [3, 2], [3, 3], [2, 3]]},
            ],
        },
        {"level": 2, "name": "L2", "bounds": {"x_min": 0, "y_min": 0, "x_max": 12, "y_max": 8}},
    ],
    "connectors": [
        {
            "id": "exit-1",
            "kind": "lift",
            "stops": [
                {"level": 3, "x": 0.8, "y": 7.2, "heading": 1.5708},
                {"level": 2, "x": 0.8, "y": 7.2, "heading": 1.5708},
            ],
        }
    ],
}
DESIGN_MISSION = {"start": {"level": 3, "x": 1, "y": 1, "heading": 0}, "goal": {"level": 1, "x": 11, "y": 1, "heading": 0}}


def refusal(data: dict, model=Building) -> str:
    """The message of the ValidationError that ``model`` raises for ``data`` given as JSON."""
    with pytest.raises(ValidationError) as caught:
        model.model_validate_json(json.dumps(data, allow_nan=True))
    return str(caught.value)


# --- accepted input ------------------------------------------------------------------------------


def test_the_design_example_building_loads_with_its_floors_obstacles_and_connector():
    building = Building.model_validate(DESIGN_EXAMPLE)
    assert building.levels() == [2, 3]
    assert [obstacle.id for obstacle in building.floor(3).obstacles] == ["wall-1", "pillar"]
    lift = building.connector("exit-1")
    assert lift.stop_on(2).x == 0.8
    assert lift.stop_on(1) is None
    with pytest.raises(KeyError):
        building.floor(1)
    with pytest.raises(KeyError):
        building.connector("exit-9")


def test_the_design_example_mission_loads_with_a_default_steering_angle_of_zero():
    mission = Mission.model_validate(DESIGN_MISSION)
    assert mission.start.phi == 0.0
    assert mission.goal.level == 1
    assert StartPose(level=1, x=0, y=0, phi=0.1).phi == 0.1


def test_a_building_survives_a_json_round_trip():
    building = Building.model_validate(DESIGN_EXAMPLE)
    again = Building.model_validate_json(building.model_dump_json())
    assert again == building


@settings(max_examples=40, deadline=None)
@given(floors())
def test_random_floors_survive_a_json_round_trip_with_the_same_content_hash(floor):
    again = Floor.model_validate_json(floor.model_dump_json())
    assert again == floor
    assert again.content_hash() == floor.content_hash()


def test_a_floors_content_hash_ignores_its_name_and_level_but_not_its_geometry():
    base = Floor.model_validate(floor_dict([{"id": "a", "rect": [1, 1, 2, 2]}], level=1))
    renamed = Floor.model_validate({**floor_dict([{"id": "a", "rect": [1, 1, 2, 2]}], level=7), "name": "other"})
    moved = Floor.model_validate(floor_dict([{"id": "a", "rect": [1, 1, 2, 2.5]}], level=1))
    assert base.content_hash() == renamed.content_hash()
    assert base.content_hash() != moved.content_hash()


def test_a_scenario_file_carries_its_mission_and_vehicle_and_yields_the_bare_building(tmp_path: Path):
    path = tmp_path / "scenario.json"
    path.write_text(json.dumps({**DESIGN_EXAMPLE, "mission": DESIGN_MISSION, "vehicle": {"width_m": 0.5}}))
    scenario = load_scenario(path)
    assert scenario.mission.start.x == 1
    assert scenario.vehicle.width_m == 0.5
    assert scenario.vehicle.wheelbase_m == 0.4
    building = scenario.building()
    assert type(building) is Building
    assert building.floors == scenario.floors
    mission_path = tmp_path / "mission.json"
    mission_path.write_text(json.dumps(DESIGN_MISSION))
    assert load_mission(mission_path) == scenario.mission


def test_a_plain_building_file_loads_as_a_scenario_without_defaults(tmp_path: Path):
    path = tmp_path / "building.json"
    path.write_text(json.dumps(DESIGN_EXAMPLE))
    scenario = load_scenario(path)
    assert scenario.mission is None and scenario.vehicle is None and scenario.openness is None


def test_a_clockwise_polygon_with_repeated_corners_reads_back_counter_clockwise_without_repeats():
    obstacle = Obstacle(id="p", polygon=[(0, 0), (0, 1), (0, 1), (1, 1), (1, 0), (0, 0)])
    vertices = obstacle.vertices()
    assert len(vertices) == 4
    assert len(set(vertices)) == 4
    assert ShapelyPolygon(vertices).exterior.is_ccw
    assert ShapelyPolygon(vertices).area == pytest.approx(1.0)


def test_a_rect_reads_back_as_its_four_corners_counter_clockwise():
    vertices = Obstacle(id="r", rect=(1, 2, 4, 3)).vertices()
    assert ShapelyPolygon(vertices).exterior.is_ccw
    assert ShapelyPolygon(vertices).bounds == (1, 2, 4, 3)


@settings(max_examples=60, deadline=None)
@given(star_polygons())
def test_any_simple_polygon_is_accepted_and_reads_back_as_the_same_shape(vertices):
    obstacle = Obstacle(id="star", polygon=vertices)
    outline = ShapelyPolygon(obstacle.vertices())
    assert outline.exterior.is_ccw
    assert outline.symmetric_difference(ShapelyPolygon(vertices)).area <= 1e-9 * outline.area


def test_a_polygon_far_from_the_origin_reads_back_counter_clockwise():
    offset = (4484378810.0, -354286000.0)  # where the TPCAP cases lie
    sliver = [(0.0, 0.0), (0.02, 1.0), (0.05, 1.0), (0.0001, 0.0)]  # clockwise
    vertices = Obstacle(id="obs-3", polygon=[(x + offset[0], y + offset[1]) for x, y in sliver]).vertices()
    local = [(x - offset[0], y - offset[1]) for x, y in vertices]
    assert ShapelyPolygon(local).exterior.is_ccw


def test_a_stop_on_the_edge_of_its_floor_is_accepted():
    data = building_dict((1, 2), connectors=[{"id": "lift", "stops": [{"level": 1, "x": 0, "y": 8}, {"level": 2, "x": 12, "y": 0}]}])
    assert Building.model_validate(data).connector("lift").stop_on(1).y == 8


# --- refused input: every message names the offending object -------------------------------------


def with_obstacle(obstacle: dict, level: int = 2) -> dict:
    return building_dict((1, 2, 3), obstacles={level: [{"id": "fine", "rect": [1, 1, 2, 2]}, obstacle]})


@pytest.mark.parametrize(
    ("obstacle", "expected"),
    [
        ({"id": "bow-tie", "polygon": [[0, 0], [1, 1], [1, 0], [0, 1]]}, "self-intersecting"),
        ({"id": "figure-8", "polygon": [[0, 0], [2, 0], [2, 2], [1, 2], [1, -1], [0, -1]]}, "self-intersecting"),
        ({"id": "flat", "polygon": [[0, 0], [1, 0], [2, 0]]}, "degenerate"),
        ({"id": "flat-4", "polygon": [[0, 0], [1, 1], [2, 2], [3, 3]]}, "degenerate"),
        ({"id": "two-points", "polygon": [[0, 0], [1, 0], [1, 0], [0, 0]]}, "at least 3 distinct vertices"),
        ({"id": "empty", "polygon": []}, "at least 3 distinct vertices"),
        ({"id": "thin-rect", "rect": [1, 1, 1, 2]}, "positive size"),
        ({"id": "flipped-rect", "rect": [2, 1, 1, 2]}, "positive size"),
        ({"id": "both", "rect": [1, 1, 2, 2], "polygon": [[0, 0], [1, 0], [0, 1]]}, "exactly one of"),
        ({"id": "neither"}, "exactly one of"),
        ({"id": "nan-rect", "rect": [1, 1, 2, math.nan]}, "finite"),
        ({"id": "inf-polygon", "polygon": [[0, 0], [math.inf, 0], [0, 1]]}, "finite"),
        ({"id": "minus-inf-polygon", "polygon": [[0, 0], [1, 0], [0, -math.inf]]}, "finite"),
        # Inflating this one divided by zero (a 500 from the service) before coordinates were bounded.
        ({"id": "huge-rect", "rect": [1, 1, 1e300, 2]}, f"less than or equal to {MAX_COORDINATE_M:.0f}"),
        (
            {"id": "huge-polygon", "polygon": [[0, 0], [1, 0], [0, -2 * MAX_COORDINATE_M]]},
            f"greater than or equal to -{MAX_COORDINATE_M:.0f}",
        ),
        # 200 vertices kept a request busy for minutes when the convex decomposition tried every pair of parts.
        (
            {
                "id": "star",
                "polygon": [
                    [6 + math.cos(2 * math.pi * i / 501), 4 + math.sin(2 * math.pi * i / 501)] for i in range(MAX_POLYGON_VERTICES + 1)
                ],
            },
            f"more than {MAX_POLYGON_VERTICES}",
        ),
    ],
)
def test_a_bad_obstacle_is_refused_naming_its_id(obstacle, expected):
    message = refusal(with_obstacle(obstacle))
    assert f"'{obstacle['id']}'" in message
    assert expected in message


def test_an_obstacle_far_outside_its_floor_is_refused_naming_it_and_one_over_the_wall_is_accepted():
    far = refusal(with_obstacle({"id": "shelf-9", "rect": [140, 1, 141, 2]}))  # the floor is 12 m x 8 m: 100 m of reach
    assert "level 2" in far and "obstacle 'shelf-9'" in far and "outside the floor's bounds" in far
    assert Building.model_validate(with_obstacle({"id": "yard-post", "rect": [100, 1, 101, 2]}))
    near = Building.model_validate(with_obstacle({"id": "wall-stub", "rect": [11, 1, 13, 2]}))
    assert [obstacle.id for obstacle in near.floor(2).obstacles] == ["fine", "wall-stub"]


def test_a_floor_with_more_obstacle_vertices_than_allowed_is_refused_naming_its_level():
    grid = [
        {"id": f"post-{i}", "rect": [0.1 * (i % 100), 0.05 * (i // 100), 0.1 * (i % 100) + 0.05, 0.05 * (i // 100) + 0.02]}
        for i in range(MAX_FLOOR_VERTICES // 4 + 1)
    ]
    data = copy.deepcopy(DESIGN_EXAMPLE)
    data["floors"][1]["obstacles"] = grid
    message = refusal(data)
    assert "level 2" in message and f"more than {MAX_FLOOR_VERTICES}" in message
    data["floors"][1]["obstacles"] = grid[:-1]
    assert Building.model_validate(data)


def test_an_obstacle_with_an_unknown_key_is_refused_naming_the_key():
    message = refusal(with_obstacle({"id": "ob", "rect": [1, 1, 2, 2], "height_m": 3}))
    assert "height_m" in message and "Extra inputs are not permitted" in message


def test_duplicate_obstacle_ids_on_a_floor_are_refused_naming_the_id_and_level():
    data = building_dict((1, 4), obstacles={4: [{"id": "crate", "rect": [1, 1, 2, 2]}, {"id": "crate", "rect": [3, 3, 4, 4]}]})
    message = refusal(data)
    assert "duplicate obstacle id 'crate'" in message and "level 4" in message


def test_the_same_obstacle_id_on_two_floors_is_accepted():
    data = building_dict((1, 2), obstacles={1: [{"id": "crate", "rect": [1, 1, 2, 2]}], 2: [{"id": "crate", "rect": [1, 1, 2, 2]}]})
    assert len(Building.model_validate(data).floors) == 2


def test_duplicate_levels_are_refused_naming_the_level():
    data = building_dict((1, 5, 5), connectors=[])
    assert "duplicate floor level 5" in refusal(data)


@pytest.mark.parametrize(
    ("bounds", "expected"),
    [
        ({"x_min": 12, "y_min": 0, "x_max": 0, "y_max": 8}, "x_max"),
        ({"x_min": 3, "y_min": 0, "x_max": 3, "y_max": 8}, "x_max"),
        ({"x_min": 0, "y_min": 8, "x_max": 12, "y_max": 0}, "y_max"),
        ({"x_min": 0, "y_min": 0, "x_max": math.inf, "y_max": 8}, "finite"),
        ({"x_min": math.nan, "y_min": 0, "x_max": 12, "y_max": 8}, "finite"),
        ({"x_min": 0, "y_min": 0, "x_max": 12}, "y_max"),
    ],
)
def test_bad_floor_bounds_are_refused_naming_the_level(bounds, expected):
    data = building_dict((1, 7))
    data["floors"][1]["bounds"] = bounds
    data["connectors"] = []
    message = refusal(data)
    assert "level 7" in message
    assert expected in message


def test_a_floor_level_must_be_a_json_integer():
    data = building_dict((1, 2), connectors=[])
    data["floors"][1]["level"] = 2.0
    assert "level" in refusal(data) and "valid integer" in refusal(data)


def test_bounds_alone_refuse_an_empty_rectangle():
    with pytest.raises(ValidationError, match="x_max"):
        Bounds(x_min=1, y_min=0, x_max=1, y_max=1)
    assert Bounds(x_min=0, y_min=0, x_max=1, y_max=1).contains(1.0, 0.0)
    assert not Bounds(x_min=0, y_min=0, x_max=1, y_max=1).contains(1.0 + 1e-9, 0.5)


def test_duplicate_connector_ids_are_refused_naming_the_id():
    stops = [{"level": 1, "x": 1, "y": 1}, {"level": 2, "x": 1, "y": 1}]
    data = building_dict((1, 2), connectors=[{"id": "lift-A", "stops": stops}, {"id": "lift-A", "stops": stops}])
    assert "duplicate connector id 'lift-A'" in refusal(data)


@pytest.mark.parametrize(
    ("stops", "expected"),
    [
        ([{"level": 1, "x": 1, "y": 1}, {"level": 9, "x": 1, "y": 1}], "level 9, which does not exist"),
        ([{"level": 1, "x": 1, "y": 1}, {"level": 2, "x": 12.5, "y": 1}], "outside level 2"),
        ([{"level": 1, "x": 1, "y": -0.1}, {"level": 2, "x": 1, "y": 1}], "outside level 1"),
        ([{"level": 1, "x": 1, "y": 1}, {"level": 1, "x": 2, "y": 2}], "two stops on one level"),
        ([{"level": 1, "x": 1, "y": 1}, {"level": 2, "x": math.nan, "y": 1}], "finite"),
        ([{"level": 1, "x": 1, "y": 1}, {"level": 2, "x": 1, "y": 1, "heading": math.inf}], "finite"),
        ([{"level": 1, "x": 1, "y": 1, "floor": 2}, {"level": 2, "x": 1, "y": 1}], "Extra inputs"),
        # Lax parsing read true as level 1.
        ([{"level": True, "x": 1, "y": 1}, {"level": 2, "x": 1, "y": 1}], "valid integer"),
        # ... and true as 1 rad, "1.5" as 1.5 m.
        ([{"level": 1, "x": 1, "y": 1, "heading": True}, {"level": 2, "x": 1, "y": 1}], "valid number"),
        ([{"level": 1, "x": "1.5", "y": 1}, {"level": 2, "x": 1, "y": 1}], "valid number"),
    ],
)
def test_a_bad_connector_is_refused_naming_its_id(stops, expected):
    data = building_dict((1, 2), connectors=[{"id": "ramp-B", "kind": "ramp", "stops": stops}])
    message = refusal(data)
    assert "ramp-B" in message
    assert expected in message


def test_a_connector_with_a_single_stop_is_refused():
    data = building_dict((1, 2), connectors=[{"id": "stub", "stops": [{"level": 1, "x": 1, "y": 1}]}])
    assert "stops" in refusal(data)


def test_an_unknown_connector_kind_is_refused():
    data = building_dict(
        (1, 2), connectors=[{"id": "chute", "kind": "slide", "stops": [{"level": 1, "x": 1, "y": 1}, {"level": 2, "x": 1, "y": 1}]}]
    )
    assert "kind" in refusal(data)


@pytest.mark.parametrize(
    ("path", "key"),
    [((), "colour"), (("floors", 0), "height_m"), (("floors", 0, "bounds"), "z_max"), (("connectors", 0), "speed")],
)
def test_unknown_keys_are_refused_naming_the_key(path, key):
    data = copy.deepcopy(DESIGN_EXAMPLE)
    target = data
    for part in path:
        target = target[part]
    target[key] = 1
    message = refusal(data)
    assert key in message and "Extra inputs are not permitted" in message


def test_an_unknown_format_is_refused():
    assert "format" in refusal({**DESIGN_EXAMPLE, "format": "agv-building/2"})


def test_a_building_without_floors_is_refused():
    assert "floors" in refusal({**DESIGN_EXAMPLE, "floors": [], "connectors": []})


@pytest.mark.parametrize("text", ["NaN", "Infinity", "-Infinity"])
def test_non_finite_json_numbers_in_a_coordinate_are_refused_naming_the_obstacle(text):
    raw = json.dumps(with_obstacle({"id": "crate-7", "rect": [1, 1, 2, 0]})).replace("[1, 1, 2, 0]", f"[1, 1, 2, {text}]")
    with pytest.raises(ValidationError, match="crate-7.*finite"):
        Building.model_validate_json(raw)


@pytest.mark.parametrize(
    ("mission", "field"),
    [
        ({**DESIGN_MISSION, "start": {**DESIGN_MISSION["start"], "x": math.nan}}, "start"),
        ({**DESIGN_MISSION, "goal": {**DESIGN_MISSION["goal"], "y": math.inf}}, "goal"),
        ({**DESIGN_MISSION, "start": {**DESIGN_MISSION["start"], "phi": math.nan}}, "phi"),
        ({**DESIGN_MISSION, "goal": {**DESIGN_MISSION["goal"], "phi": 0.1}}, "phi"),
        ({**DESIGN_MISSION, "via": {"level": 2, "x": 1, "y": 1}}, "via"),
        ({**DESIGN_MISSION, "start": {**DESIGN_MISSION["start"], "level": True}}, "start.level"),
        ({**DESIGN_MISSION, "goal": {**DESIGN_MISSION["goal"], "level": "1"}}, "goal.level"),
        ({**DESIGN_MISSION, "goal": {**DESIGN_MISSION["goal"], "x": 1e300}}, "goal.x"),
        ({**DESIGN_MISSION, "goal": {**DESIGN_MISSION["goal"], "heading": False}}, "goal.heading"),
        ({**DESIGN_MISSION, "start": {**DESIGN_MISSION["start"], "phi": "0.1"}}, "start.phi"),
    ],
)
def test_a_bad_mission_is_refused_naming_the_pose(mission, field):
    message = refusal(mission, model=Mission)
    assert field in message


def test_a_scenario_with_a_bad_vehicle_is_refused_naming_the_field():
    message = refusal({**DESIGN_EXAMPLE, "vehicle": {"width_m": -1}}, model=Scenario)
    assert "vehicle" in message and "width_m" in message

"""A prepared floor: convex parts, inflation, free-space queries and pose checks, against shapely."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString, Point, box
from shapely.geometry import Polygon as ShapelyPolygon

from planner_core.errors import InvalidBuildingError, InvalidMissionError
from planner_core.map.building import Building, Floor, load_scenario
from planner_core.map.floor_map import check_point_free, check_pose_free, inflation_radius_m, prepare_floor
from planner_core.vehicle import VehicleProfile
from tests.planner_core.strategies import building_dict, floors, make_floor

TPCAP = sorted((Path(__file__).resolve().parents[2] / "scenarios" / "tpcap").glob("case*.json"))
FAST = settings(max_examples=40, deadline=None)
# (shapely buffers by a subnormal-small radius to an empty polygon, so 0 is drawn exactly)
radii_m = st.one_of(st.just(0.0), st.floats(1e-3, 0.8))


def true_obstacles(floor_map) -> shapely.Geometry:
    """What a point must keep away from: the inflated parts and the walls of the free box."""
    x_min, y_min, x_max, y_max = floor_map.free_box
    walls = box(x_min, y_min, x_max, y_max).exterior
    return shapely.union_all([ShapelyPolygon(part.vertices) for part in floor_map.inflated_parts] + [walls])


def inflated_union(floor_map) -> shapely.Geometry:
    parts = [ShapelyPolygon(part.vertices) for part in floor_map.inflated_parts]
    return shapely.union_all(parts) if parts else ShapelyPolygon()


def random_points(seed: int, count: int = 200) -> np.ndarray:
    generator = np.random.default_rng(seed)
    return np.column_stack([generator.uniform(-0.5, 12.5, count), generator.uniform(-0.5, 8.5, count)])


# --- preparation ---------------------------------------------------------------------------------


@FAST
@given(floors(), radii_m)
def test_raw_parts_are_the_obstacles_and_inflated_parts_contain_their_disc_sweep(floor, radius_m):
    floor_map = prepare_floor(floor, radius_m)
    assert floor_map.level == floor.level
    assert floor_map.inflation_radius_m == pytest.approx(radius_m)
    assert len(floor_map.raw_parts) == len(floor_map.inflated_parts)
    for obstacle in floor.obstacles:
        parts = [ShapelyPolygon(p.vertices) for p in floor_map.raw_parts if p.obstacle_id == obstacle.id]
        assert parts, f"obstacle {obstacle.id} has no parts"
        original = ShapelyPolygon(obstacle.vertices())
        assert shapely.union_all(parts).symmetric_difference(original).area <= 1e-9 * original.area
    for raw, inflated in zip(floor_map.raw_parts, floor_map.inflated_parts):
        assert raw.obstacle_id == inflated.obstacle_id
        sweep = ShapelyPolygon(raw.vertices).buffer(radius_m, quad_segs=32)
        assert ShapelyPolygon(inflated.vertices).buffer(1e-9).contains(sweep)


@FAST
@given(floors(), radii_m)
def test_clipped_inflated_parts_are_the_inflated_parts_inside_the_free_box(floor, radius_m):
    floor_map = prepare_floor(floor, radius_m)
    free_box = box(*floor_map.free_box)
    expected = inflated_union(floor_map).intersection(free_box)
    clipped = shapely.union_all([ShapelyPolygon(p.vertices) for p in floor_map.clipped_inflated_parts] + [ShapelyPolygon()])
    assert clipped.symmetric_difference(expected).area <= 1e-9 * max(expected.area, 1.0)


def test_a_prepared_floor_is_cached_by_content_and_radius():
    floor = make_floor([{"id": "a", "rect": [1, 1, 2, 2]}])
    same = make_floor([{"id": "a", "rect": [1, 1, 2, 2]}])
    assert prepare_floor(floor, 0.3) is prepare_floor(same, 0.3)
    assert prepare_floor(floor, 0.3) is not prepare_floor(floor, 0.4)
    assert prepare_floor(floor, 0.3).content_hash == floor.content_hash()


def test_a_floor_narrower_than_the_vehicle_is_refused_naming_the_level():
    floor = make_floor([], bounds=(0.0, 0.0, 12.0, 0.6), level=4)
    with pytest.raises(InvalidBuildingError, match="level 4") as caught:
        prepare_floor(floor, 0.335)
    assert caught.value.subject == "level 4"


def test_pre_inflated_buildings_are_not_inflated_again():
    building = Building.model_validate({**building_dict((1,), connectors=[]), "obstacles_inflated": True})
    assert inflation_radius_m(building, VehicleProfile()) == 0.0
    building = Building.model_validate(building_dict((1,), connectors=[]))
    assert inflation_radius_m(building, VehicleProfile()) == VehicleProfile().half_diagonal_m


# --- free space and clearance --------------------------------------------------------------------


@FAST
@given(floors(), radii_m, st.integers(0, 2**32 - 1))
def test_free_points_agree_with_shapely(floor, radius_m, seed):
    floor_map = prepare_floor(floor, radius_m)
    points = random_points(seed)
    free = floor_map.is_free(points)
    obstacles = inflated_union(floor_map)
    free_box = box(*floor_map.free_box)
    for point, is_free in zip(points, free):
        p = Point(point)
        if free_box.exterior.distance(p) < 1e-7 or obstacles.boundary.distance(p) < 1e-7:
            continue
        assert is_free == (free_box.contains(p) and not obstacles.contains(p))


@FAST
@given(floors(), radii_m, st.integers(0, 2**32 - 1))
def test_clearance_of_a_free_point_is_its_true_distance_to_obstacles_and_walls(floor, radius_m, seed):
    floor_map = prepare_floor(floor, radius_m)
    points = random_points(seed)
    clearance = floor_map.clearance(points)
    free = floor_map.is_free(points)
    reference = true_obstacles(floor_map)
    assert np.all(clearance >= 0)
    assert np.all(clearance[~free] == 0)
    for point, distance in zip(points[free], clearance[free]):
        assert distance == pytest.approx(reference.distance(Point(point)), abs=1e-9)


def test_clearance_in_an_empty_room_is_the_distance_to_the_nearest_shrunk_wall():
    floor_map = prepare_floor(make_floor([]), 0.5)
    np.testing.assert_allclose(floor_map.clearance(np.array([[6.0, 4.0], [1.0, 4.0], [11.0, 7.0]])), [3.5, 0.5, 0.5])


@FAST
@given(floors(), radii_m, st.integers(0, 2**32 - 1))
def test_free_segments_agree_with_shapely(floor, radius_m, seed):
    floor_map = prepare_floor(floor, radius_m)
    generator = np.random.default_rng(seed)
    starts, ends = random_points(seed, 60), random_points(seed + 1, 60)
    # Short segments too, so that some of them are free.
    ends[:30] = starts[:30] + generator.normal(0, 1.0, (30, 2))
    free = floor_map.segments_free(starts, ends)
    obstacles = inflated_union(floor_map)
    free_box = box(*floor_map.free_box)
    for start, end, is_free in zip(starts, ends, free):
        line = LineString([start, end])
        if line.intersects(obstacles.buffer(-1e-6)) or not free_box.buffer(1e-6).contains(line):
            assert not is_free
        elif not line.intersects(obstacles.buffer(1e-6)) and free_box.buffer(-1e-6).contains(line):
            assert is_free


def test_a_segment_grazing_an_obstacle_is_free_and_one_cutting_its_corner_is_not():
    # With no inflation, obstacles still grow by SEAM_CLOSURE_M (1e-6 m, so that seams between
    # convex parts are closed): "grazing" is 2e-6 m off the edge or corner.
    floor_map = prepare_floor(make_floor([{"id": "crate", "rect": [4, 3, 6, 5]}]), 0.0)
    graze = 2e-6
    cases = [
        ((2.0, 3.0 - graze), (8.0, 3.0 - graze), True),  # along the bottom edge
        ((3.5 - graze, 3.5), (4.5 - graze, 2.5), True),  # touching the bottom-left corner
        ((4.0, 1.0), (4.0, 3.0 - graze), True),  # ending at the corner
        ((3.8, 3.4), (4.4, 2.8), False),  # cutting the corner
        ((3.0, 3.5), (7.0, 4.5), False),  # straight through
        ((5.0, 4.0), (5.0, 4.5), False),  # wholly inside
        ((1.0, 1.0), (13.0, 1.0), False),  # leaving the floor
    ]
    starts = np.array([start for start, _, _ in cases])
    ends = np.array([end for _, end, _ in cases])
    assert list(floor_map.segments_free(starts, ends)) == [expected for _, _, expected in cases]


@settings(max_examples=25, deadline=None)
@given(floors(max_obstacles=6), radii_m, st.randoms(use_true_random=False), st.integers(0, 2**32 - 1))
def test_results_do_not_depend_on_the_order_of_obstacles(floor, radius_m, shuffler, seed):
    obstacles = list(floor.obstacles)
    shuffler.shuffle(obstacles)
    shuffled = Floor.model_validate({**floor.model_dump(), "obstacles": [o.model_dump(exclude_none=True) for o in obstacles]})
    first, second = prepare_floor(floor, radius_m), prepare_floor(shuffled, radius_m)
    points = random_points(seed)
    ends = random_points(seed + 1)
    np.testing.assert_array_equal(first.is_free(points), second.is_free(points))
    np.testing.assert_array_equal(first.clearance(points), second.clearance(points))
    np.testing.assert_array_equal(first.segments_free(points, ends), second.segments_free(points, ends))
    for x_m, y_m in points[:40]:
        assert (first.obstacle_id_at(x_m, y_m) is None) == (second.obstacle_id_at(x_m, y_m) is None)


# --- pose checks ---------------------------------------------------------------------------------


@pytest.fixture
def room():
    floor = make_floor([{"id": "crate-7", "rect": [4, 3, 6, 5]}, {"id": "pillar", "polygon": [[9, 1], [10, 1], [9.5, 2]]}], level=3)
    return prepare_floor(floor, 0.5)


def test_a_free_pose_passes(room):
    check_point_free(room, 1.0, 1.0, what="start")
    check_point_free(room, 0.5, 0.5, what="start")  # exactly the half-diagonal from both walls
    check_point_free(room, 3.5, 4.0, what="goal")  # on the inflated crate's edge


@pytest.mark.parametrize(
    ("x_m", "y_m", "obstacle_id"),
    [(5.0, 4.0, "crate-7"), (3.6, 4.0, "crate-7"), (6.3, 5.3, "crate-7"), (9.5, 1.5, "pillar"), (9.5, 0.7, "pillar")],
)
def test_a_pose_inside_an_inflated_obstacle_is_refused_naming_the_obstacle(room, x_m, y_m, obstacle_id):
    with pytest.raises(InvalidMissionError) as caught:
        check_point_free(room, x_m, y_m, what="goal")
    message = str(caught.value)
    assert f"'{obstacle_id}'" in message
    assert "goal" in message and "level 3" in message
    assert caught.value.subject == "goal"


@pytest.mark.parametrize(("x_m", "y_m"), [(-0.1, 4.0), (12.01, 4.0), (6.0, 8.5), (6.0, -3.0)])
def test_a_pose_outside_the_floor_is_refused_as_outside(room, x_m, y_m):
    with pytest.raises(InvalidMissionError, match="start .* is outside level 3") as caught:
        check_point_free(room, x_m, y_m, what="start")
    assert caught.value.subject == "start"


@pytest.mark.parametrize(("x_m", "y_m"), [(0.2, 4.0), (11.9, 4.0), (6.0, 7.6), (0.0, 0.0)])
def test_a_pose_too_close_to_a_wall_is_refused_naming_the_half_diagonal(room, x_m, y_m):
    with pytest.raises(InvalidMissionError, match=r"stop of lift-2 .* closer to a wall than the vehicle's half-diagonal \(0\.500 m\)"):
        check_point_free(room, x_m, y_m, what="stop of lift-2")


@pytest.mark.parametrize(
    ("x_m", "heading_rad", "says"),
    [
        (3.18, 0.0, "clear of every obstacle: it is the planner's disc model"),  # nose 2 cm short of the crate
        (3.6, 0.0, "overlaps obstacle 'crate-7'"),  # nose 0.1 m into it
        (0.7, np.pi, "overlaps the floor's edge"),  # nose through the wall ahead
    ],
)
def test_a_refused_pose_says_whether_the_real_rectangle_fits(x_m, heading_rad, says):
    """The disc round the body refuses poses the body fits; the refusal says whose limit it is."""
    vehicle = VehicleProfile(wheelbase_m=0.6, front_overhang_m=0.2, rear_overhang_m=0.2, width_m=0.4)
    floor = make_floor([{"id": "crate-7", "rect": [4, 3, 6, 5]}], level=3)
    floor_map = prepare_floor(floor, vehicle.half_diagonal_m)
    with pytest.raises(InvalidMissionError) as caught:
        check_pose_free(floor_map, x_m, 4.0, heading_rad, vehicle, what="goal")
    assert says in str(caught.value) and caught.value.subject == "goal"


# --- the public TPCAP benchmark ------------------------------------------------------------------


def test_the_tpcap_benchmark_has_twenty_cases():
    assert len(TPCAP) == 20


@pytest.mark.parametrize("path", TPCAP, ids=[path.stem for path in TPCAP])
def test_every_tpcap_case_loads_and_decomposes_into_the_original_obstacles(path):
    scenario = load_scenario(path)
    vehicle = VehicleProfile(**scenario.vehicle.model_dump(exclude_none=True)) if scenario.vehicle else VehicleProfile()
    floor = scenario.floors[0]
    floor_map = prepare_floor(floor, vehicle.half_diagonal_m)
    # Cases 13-15 lie about 1e9 m from the origin: compare shapes in local coordinates.
    origin = np.array([floor.bounds.x_min, floor.bounds.y_min])
    for obstacle in floor.obstacles:
        raw = [part.vertices - origin for part in floor_map.raw_parts if part.obstacle_id == obstacle.id]
        inflated = [part.vertices - origin for part in floor_map.inflated_parts if part.obstacle_id == obstacle.id]
        original = ShapelyPolygon(np.array(obstacle.vertices()) - origin)
        shapes = [ShapelyPolygon(part) for part in raw]
        assert all(shape.is_valid and shape.exterior.is_ccw for shape in shapes), f"{obstacle.id}: a part is not CCW"
        assert all(shape.convex_hull.area - shape.area <= 1e-6 * original.area for shape in shapes), obstacle.id
        union = shapely.union_all(shapes)
        assert union.area == pytest.approx(original.area, rel=1e-6), obstacle.id
        assert union.symmetric_difference(original).area <= 1e-6 * original.area, obstacle.id
        assert sum(shape.area for shape in shapes) == pytest.approx(original.area, rel=1e-6), f"{obstacle.id}: parts overlap"
        for part, grown in zip(shapes, inflated):
            sweep = part.buffer(vehicle.half_diagonal_m, quad_segs=16)
            assert ShapelyPolygon(grown).buffer(1e-5).contains(sweep), f"{obstacle.id}: inflation misses the sweep"


def test_tpcap_start_and_goal_poses_are_inside_their_planning_area():
    for path in TPCAP:
        scenario = load_scenario(path)
        bounds = scenario.floors[0].bounds
        for pose in (scenario.mission.start, scenario.mission.goal):
            assert bounds.contains(pose.x, pose.y), path.stem


def test_seams_between_convex_parts_and_touching_obstacles_are_not_free_without_inflation():
    # Review finding: at radius 0 a point or segment on the edge shared by two convex parts was
    # inside neither open part, so a path could run along the seam inside an L-shaped obstacle.
    l_shape = {"id": "ell", "polygon": [[2, 2], [8, 2], [8, 3], [3, 3], [3, 6], [2, 6]]}
    floor_map = prepare_floor(make_floor([l_shape]), 0.0)
    with pytest.raises(InvalidMissionError, match="ell"):
        check_point_free(floor_map, 2.5, 2.5, what="start")
    assert not floor_map.segments_free(np.array([[2.2, 2.2]]), np.array([[2.9, 2.9]]))[0]
    racks = [{"id": "rack-a", "rect": [2, 2, 4, 6]}, {"id": "rack-b", "rect": [4, 2, 6, 6]}]
    floor_map = prepare_floor(make_floor(racks), 0.0)
    with pytest.raises(InvalidMissionError, match="rack-"):
        check_point_free(floor_map, 4.0, 4.0, what="start")
    assert not floor_map.segments_free(np.array([[4.0, 2.5]]), np.array([[4.0, 5.5]]))[0]

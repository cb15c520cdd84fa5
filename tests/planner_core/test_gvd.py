"""GVD properties on random and hand-made floors, checked against shapely's geometry."""

from __future__ import annotations

import random

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from shapely.geometry import LineString, Point, box

from planner_core.errors import InvalidBuildingError, NoPathError
from planner_core.map.floor_map import FloorMap, prepare_floor
from planner_core.map.gvd import build_gvd, floor_gvd
from planner_core.selection.search import find_path
from tests.planner_core.strategies import floors, make_floor

RADIUS_M = 0.335
GVD_SETTINGS = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _obstacle_union(floor_map: FloorMap) -> shapely.Geometry:
    return shapely.union_all([shapely.Polygon(part.vertices) for part in floor_map.inflated_parts])


def _free_space(floor_map: FloorMap) -> shapely.Geometry:
    return box(*floor_map.free_box).difference(_obstacle_union(floor_map))


def _true_clearance(floor_map: FloorMap, points: np.ndarray) -> np.ndarray:
    walls = box(*floor_map.free_box).exterior
    union = _obstacle_union(floor_map)
    return np.array([min(walls.distance(Point(p)), union.distance(Point(p))) for p in points])


@GVD_SETTINGS
@given(floor=floors(max_obstacles=6))
def test_nodes_and_edges_lie_in_free_space_with_true_clearance(floor):
    floor_map = prepare_floor(floor, RADIUS_M)
    gvd = build_gvd(floor_map)
    if len(gvd.positions) == 0:
        return
    free = _free_space(floor_map).buffer(1e-7)
    assert all(free.contains(Point(p)) for p in gvd.positions)
    np.testing.assert_allclose(gvd.clearance_m, _true_clearance(floor_map, gvd.positions), atol=1e-7)
    union = _obstacle_union(floor_map)
    for a, b in gvd.edges:
        segment = LineString([gvd.positions[a], gvd.positions[b]])
        assert segment.intersection(union).length < 1e-7


@GVD_SETTINGS
@given(floor=floors(max_obstacles=6))
def test_nodes_are_equidistant_from_two_objects_within_the_resolution(floor):
    floor_map = prepare_floor(floor, RADIUS_M)
    gvd = build_gvd(floor_map)
    x_min, y_min, x_max, y_max = floor_map.free_box
    objects = [shapely.Polygon(part.vertices) for part in floor_map.clipped_inflated_parts]
    objects += [
        LineString([(x_min, y_min), (x_max, y_min)]),
        LineString([(x_max, y_min), (x_max, y_max)]),
        LineString([(x_max, y_max), (x_min, y_max)]),
        LineString([(x_min, y_max), (x_min, y_min)]),
    ]
    for point in gvd.positions:
        distances = sorted(obj.distance(Point(point)) for obj in objects)
        assert distances[1] - distances[0] <= gvd.resolution_m


@GVD_SETTINGS
@given(floor=floors(max_obstacles=6))
def test_every_free_region_wide_enough_holds_a_node(floor):
    floor_map = prepare_floor(floor, RADIUS_M)
    gvd = build_gvd(floor_map)
    for region in shapely.get_parts(_free_space(floor_map)):
        inscribed = shapely.maximum_inscribed_circle(region, tolerance=0.005)
        if shapely.length(inscribed) < 0.1:
            continue  # narrower than the construction's resolution
        assert any(region.buffer(1e-7).contains(Point(p)) for p in gvd.positions)


def test_gvd_crosses_a_gap_and_stops_at_a_closed_wall():
    open_floor = make_floor([{"id": "wall-top", "rect": [5.8, 2.0, 6.2, 8.0]}])
    floor_map = prepare_floor(open_floor, RADIUS_M)
    path = find_path(floor_gvd(floor_map), floor_map, (2.0, 6.0), (10.0, 6.0))
    assert min(y for _, y in path.points) < 2.0 - RADIUS_M  # it goes under the wall, through the gap
    closed_floor = make_floor([{"id": "wall-full", "rect": [5.8, 0.0, 6.2, 8.0]}])
    closed_map = prepare_floor(closed_floor, RADIUS_M)
    with pytest.raises(NoPathError, match="separate free regions"):
        find_path(floor_gvd(closed_map), closed_map, (2.0, 6.0), (10.0, 6.0))


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(floor=floors(max_obstacles=6))
def test_gvd_does_not_depend_on_obstacle_order(floor):
    shuffled = floor.model_copy(update={"obstacles": random.Random(7).sample(floor.obstacles, len(floor.obstacles))})
    first = build_gvd(prepare_floor(floor, RADIUS_M))
    second = build_gvd(prepare_floor(shuffled, RADIUS_M))
    np.testing.assert_array_equal(np.sort(first.positions, axis=0), np.sort(second.positions, axis=0))
    assert first.graph.number_of_edges() == second.graph.number_of_edges()


def test_gvd_is_cached_by_content_not_by_level():
    obstacles = [{"id": "box", "rect": [4.0, 3.0, 6.0, 5.0]}]
    first = floor_gvd(prepare_floor(make_floor(obstacles, level=1), RADIUS_M))
    second = floor_gvd(prepare_floor(make_floor(obstacles, level=7), RADIUS_M))
    other = floor_gvd(prepare_floor(make_floor([{"id": "box", "rect": [4.0, 3.0, 6.5, 5.0]}]), RADIUS_M))
    assert first is second
    assert other is not first


def test_graph_attributes_repeat_the_arrays():
    floor_map = prepare_floor(make_floor([{"id": "box", "rect": [4.0, 3.0, 6.0, 5.0]}]), RADIUS_M)
    gvd = build_gvd(floor_map)
    for node, data in gvd.graph.nodes(data=True):
        assert data["xy"] == tuple(gvd.positions[node])
        assert data["clearance_m"] == gvd.clearance_m[node]
    for (a, b), length in zip(gvd.edges, gvd.edge_length_m):
        assert gvd.graph.edges[a, b]["length_m"] == pytest.approx(np.linalg.norm(gvd.positions[a] - gvd.positions[b]))
        assert length == gvd.graph.edges[a, b]["length_m"]


def test_floors_too_large_or_too_thin_for_a_gvd_are_refused_naming_the_level():
    millimetres = make_floor([{"id": "box", "rect": [4000, 3000, 6000, 5000]}], bounds=(0, 0, 12000, 8000), level=4)
    with pytest.raises(InvalidBuildingError, match="level 4: .*are the units metres"):
        build_gvd(prepare_floor(millimetres, RADIUS_M))
    sliver = make_floor([], bounds=(0.0, 0.0, 12.0, 1e-10), level=2)
    with pytest.raises(InvalidBuildingError, match="level 2"):
        build_gvd(prepare_floor(sliver, 0.0))

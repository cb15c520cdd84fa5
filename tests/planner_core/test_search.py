"""Paths on the GVD: exact endpoints, true lengths, free segments, shortest against networkx's A*, and held to the poses' headings."""

from __future__ import annotations

import math

import networkx as nx
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from planner_core.errors import NoPathError
from planner_core.map.floor_map import prepare_floor
from planner_core.map.gvd import floor_gvd
from planner_core.selection.search import ALIGN_CONE_RAD, COINCIDENT_M, aligned_path, connect_point, find_path, misaligned_ends
from tests.planner_core.strategies import floors, make_floor

RADIUS_M = 0.335
points = st.tuples(st.floats(0.4, 11.6), st.floats(0.4, 7.6))


def _astar_length(gvd, floor_map, start, goal) -> float:
    """Independent oracle: networkx A* on a copy of the graph with the two poses linked in (0 for one pose twice)."""
    if math.dist(start, goal) <= COINCIDENT_M:
        return 0.0
    graph = nx.Graph()
    graph.add_weighted_edges_from((int(a), int(b), float(w)) for (a, b), w in zip(gvd.edges, gvd.edge_length_m))
    for name, point in (("start", start), ("goal", goal)):
        for node, distance in connect_point(gvd, floor_map, np.asarray(point)):
            graph.add_edge(name, node, weight=distance)
    position = {node: gvd.positions[node] for node in graph if isinstance(node, int)}
    position.update(start=np.asarray(start), goal=np.asarray(goal))
    return nx.astar_path_length(graph, "start", "goal", heuristic=lambda a, b: math.dist(position[a], position[b]))


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(floor=floors(max_obstacles=5), start=points, goal=points)
def test_path_is_free_exact_at_its_ends_and_as_short_as_astar(floor, start, goal):
    floor_map = prepare_floor(floor, RADIUS_M)
    assume(floor_map.is_free(np.array([start, goal])).all())
    gvd = floor_gvd(floor_map)
    try:
        path = find_path(gvd, floor_map, start, goal)
    except NoPathError:
        with pytest.raises(nx.NetworkXNoPath):
            _astar_length(gvd, floor_map, start, goal)
        return
    assert tuple(path.points[0]) == start and tuple(path.points[-1]) == goal
    polyline_m = float(np.linalg.norm(np.diff(path.points, axis=0), axis=1).sum())
    assert path.length_m == pytest.approx(polyline_m, rel=1e-12)
    assert floor_map.segments_free(path.points[:-1], path.points[1:]).all()
    np.testing.assert_array_equal(path.node_clearance_m, gvd.clearance_m[list(path.node_ids)])
    assert path.length_m == pytest.approx(_astar_length(gvd, floor_map, start, goal), abs=1e-9)


def test_point_that_sees_no_node_is_reported_not_raised_from_networkx():
    # A pocket closed on all sides: the start inside it sees no GVD node outside.
    pocket = [
        {"id": "left", "rect": [4.0, 3.0, 4.4, 5.0]},
        {"id": "right", "rect": [5.6, 3.0, 6.0, 5.0]},
        {"id": "top", "rect": [4.0, 4.6, 6.0, 5.0]},
        {"id": "bottom", "rect": [4.0, 3.0, 6.0, 3.4]},
    ]
    floor_map = prepare_floor(make_floor(pocket), 0.05)
    gvd = floor_gvd(floor_map)
    with pytest.raises(NoPathError, match="level 1"):
        find_path(gvd, floor_map, (5.0, 4.0), (10.0, 4.0))


# --- paths held to the poses' headings ----------------------------------------------------------

# Two racks with an aisle between them (x 5-6.5), open below, above and beside.
AISLE_RACKS = [{"id": "rack-a", "rect": [4.0, 2.0, 5.0, 6.0]}, {"id": "rack-b", "rect": [6.5, 2.0, 7.5, 6.0]}]
AISLE_GOAL = (5.75, 4.0)
headings = st.floats(-math.pi, math.pi)


def _direction_gap_rad(vector: np.ndarray, heading_rad: float) -> float:
    """The angle between a vector and a heading, computed with atan2 rather than the module's dot products."""
    return abs(math.remainder(math.atan2(vector[1], vector[0]) - heading_rad, 2.0 * math.pi))


def test_misaligned_ends_compare_each_pose_heading_with_the_path_driven_forward():
    path = np.array([(1.0, 1.0), (4.0, 1.0), (4.0, 5.0)])  # leaves along +x, arrives along +y
    assert misaligned_ends(path, 0.0, math.pi / 2) == (False, False)
    assert misaligned_ends(path, math.pi, math.pi / 2) == (True, False)
    assert misaligned_ends(path, 0.0, -math.pi / 2) == (False, True)
    assert misaligned_ends(path, None, None) == (False, False)
    # Within 90 degrees either way counts as along the path.
    assert misaligned_ends(path, 1.5, math.pi / 2 + 1.5) == (False, False)


def test_a_goal_facing_down_an_aisle_is_reached_round_the_racks_and_down_the_aisle():
    floor_map = prepare_floor(make_floor(AISLE_RACKS), RADIUS_M)
    gvd = floor_gvd(floor_map)
    start = (3.0, 0.8)
    shortest = find_path(gvd, floor_map, start, AISLE_GOAL)
    assert shortest.points[-2][1] < AISLE_GOAL[1]  # the shortest path enters the aisle from below
    held = aligned_path(gvd, floor_map, start, 0.0, AISLE_GOAL, -math.pi / 2, shortest.points)
    assert held is not None
    assert tuple(held.points[0]) == start and tuple(held.points[-1]) == AISLE_GOAL
    assert floor_map.segments_free(held.points[:-1], held.points[1:]).all()
    assert _direction_gap_rad(held.points[-1] - held.points[-2], -math.pi / 2) <= ALIGN_CONE_RAD + 1e-9
    assert _direction_gap_rad(held.points[1] - held.points[0], 0.0) <= ALIGN_CONE_RAD + 1e-9
    assert held.points[:, 1].max() > 6.0 + RADIUS_M  # over the racks' far end
    assert held.length_m > shortest.length_m
    # A goal facing up the aisle is met by the shortest path already.
    assert aligned_path(gvd, floor_map, start, 0.0, AISLE_GOAL, math.pi / 2, shortest.points) is None


@pytest.mark.parametrize("start_heading_rad", [math.pi / 2, 1.0, 0.0])
def test_a_held_path_never_passes_through_the_goal_to_turn_back_into_it(start_heading_rad):
    """A start below the aisle facing up it: a link up the aisle past the goal, then back into the
    goal from behind, would drive through the goal and turn round in the aisle."""
    floor_map = prepare_floor(make_floor(AISLE_RACKS), RADIUS_M)
    gvd = floor_gvd(floor_map)
    start = (5.75, 0.8)
    shortest = find_path(gvd, floor_map, start, AISLE_GOAL)
    held = aligned_path(gvd, floor_map, start, start_heading_rad, AISLE_GOAL, -math.pi / 2, shortest.points)
    assert held is not None and held.points[:, 1].max() > 6.0 + RADIUS_M
    starts, ends = held.points[:-2], held.points[1:-1]  # every segment but the last, into the goal
    along = ends - starts
    fraction = np.clip(np.einsum("ij,ij->i", np.asarray(AISLE_GOAL) - starts, along) / np.einsum("ij,ij->i", along, along), 0.0, 1.0)
    assert np.linalg.norm(starts + fraction[:, None] * along - np.asarray(AISLE_GOAL), axis=1).min() > 0.3


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(floor=floors(max_obstacles=5), start=points, goal=points, start_heading=headings, goal_heading=headings)
def test_a_held_path_is_free_exact_at_its_ends_and_fixes_a_misaligned_end(floor, start, goal, start_heading, goal_heading):
    floor_map = prepare_floor(floor, RADIUS_M)
    assume(floor_map.is_free(np.array([start, goal])).all() and math.dist(start, goal) > 0.5)
    gvd = floor_gvd(floor_map)
    try:
        shortest = find_path(gvd, floor_map, start, goal)
    except NoPathError:
        return
    was_off = misaligned_ends(shortest.points, start_heading, goal_heading)
    held = aligned_path(gvd, floor_map, start, start_heading, goal, goal_heading, shortest.points)
    if not any(was_off):
        assert held is None
        return
    if held is None:
        return
    assert tuple(held.points[0]) == start and tuple(held.points[-1]) == goal
    assert floor_map.segments_free(held.points[:-1], held.points[1:]).all()
    fixed = [
        was_off[0] and _direction_gap_rad(held.points[1] - held.points[0], start_heading) <= ALIGN_CONE_RAD + 1e-9,
        was_off[1] and _direction_gap_rad(held.points[-1] - held.points[-2], goal_heading) <= ALIGN_CONE_RAD + 1e-9,
    ]
    assert any(fixed)

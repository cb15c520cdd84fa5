"""Paths on the GVD: exact endpoints, true lengths, free segments, and shortest against networkx's A*."""

from __future__ import annotations

import math

import networkx as nx
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from planner_core.errors import NoPathError
from planner_core.floor_map import prepare_floor
from planner_core.gvd import floor_gvd
from planner_core.search import COINCIDENT_M, connect_point, find_path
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

"""The R-tree queries of ConvexSet and the nearest-segment distance agree with the dense ones they replace on real floors."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner_core.map.geometry import ConvexSet, nearest_segment_distances, polygon_edges, segment_distances
from tests.planner_core.strategies import convex_polygons, coordinates

FAST = settings(max_examples=60, deadline=None)
points_lists = st.lists(st.tuples(coordinates, coordinates), min_size=1, max_size=60)


@FAST
@given(st.lists(convex_polygons(), min_size=1, max_size=6), points_lists, st.sampled_from([0.0, 1e-9, -1e-9, 0.5]))
def test_sparse_inside_finds_exactly_the_dense_pairs(polygons, points, margin_m):
    parts = ConvexSet(polygons)
    points = np.array(points)
    dense = parts.inside(points, margin_m)
    point_index, part_index = parts.inside_pairs(points, margin_m)
    sparse = np.zeros_like(dense)
    sparse[point_index, part_index] = True
    assert np.array_equal(sparse, dense)
    assert np.array_equal(parts.inside_any(points, margin_m), dense.any(axis=1))


@FAST
@given(st.lists(convex_polygons(), min_size=1, max_size=6), points_lists, points_lists)
def test_crossing_several_parts_is_crossing_any_one_of_them(polygons, starts, ends):
    count = min(len(starts), len(ends))
    starts, ends = np.array(starts[:count]), np.array(ends[:count])
    one_by_one = np.any([ConvexSet([polygon]).crossed_any(starts, ends) for polygon in polygons], axis=0)
    assert np.array_equal(ConvexSet(polygons).crossed_any(starts, ends), one_by_one)


def test_segments_on_an_edge_or_through_a_vertex_do_not_cross():
    square = ConvexSet([np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])])
    starts = np.array([[-1.0, 0.0], [-1.0, 1.0], [0.5, -1.0], [0.5, 0.5]])
    ends = np.array([[2.0, 0.0], [1.0, 3.0], [0.5, 2.0], [0.6, 0.6]])
    assert square.crossed_any(starts, ends).tolist() == [False, False, True, True]


def test_a_sparse_query_refuses_a_margin_its_boxes_cannot_hold():
    with pytest.raises(ValueError, match="at most"):
        ConvexSet([np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])]).inside_pairs(np.zeros((1, 2)), margin_m=-0.1)


@FAST
@given(st.lists(convex_polygons(), min_size=1, max_size=6), points_lists)
def test_nearest_segment_distance_is_the_dense_minimum(polygons, points):
    starts, ends = polygon_edges(polygons)
    points = np.array(points)
    assert np.allclose(
        nearest_segment_distances(points, starts, ends), segment_distances(points, starts, ends).min(axis=1), rtol=0, atol=1e-12
    )


def test_a_needle_grown_by_a_margin_is_found_past_its_box():
    # A part grown along its normals reaches margin / cos(turn / 2) past a sharp vertex: 5 mm here for 1e-9.
    needle = ConvexSet([np.array([[0.0, 0.0], [1.0, -1e-7], [1.0, 1e-7]])])
    point = np.array([[-0.005, 0.0]])
    assert needle.inside(point, -1e-9)[0, 0]
    assert needle.inside_any(point, -1e-9)[0]

"""Geometry of floors against shapely as the independent reference."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from shapely.geometry import LinearRing, LineString, Point, box
from shapely.geometry import Polygon as ShapelyPolygon

from planner_core.map.geometry import (
    ConvexSet,
    clip_convex_to_box,
    convex_decomposition,
    inflate_convex,
    is_convex,
    sample_ring,
    segment_distances,
    signed_area,
    simplify_ring,
)
from tests.planner_core.strategies import convex_polygons, coordinates, radii_m, star_polygons

FAST = settings(max_examples=60, deadline=None)


def assert_convex_ccw(part: np.ndarray) -> None:
    """A part is a counter-clockwise convex ring (checked by shapely, in local coordinates)."""
    local = part - part[0]
    shape = ShapelyPolygon(local)
    assert len(part) >= 3
    assert shape.is_valid
    assert shape.exterior.is_ccw, "parts must be counter-clockwise"
    assert shape.convex_hull.area - shape.area <= 1e-9 * max(shape.area, 1.0), "part is not convex"


# --- inflation --------------------------------------------------------------------------------


@FAST
@given(convex_polygons(), radii_m)
def test_inflated_obstacle_contains_the_vehicle_disc_swept_around_it(polygon, radius_m):
    inflated = ShapelyPolygon(inflate_convex(polygon, radius_m))
    minkowski_inner = ShapelyPolygon(polygon).buffer(radius_m, quad_segs=64)
    assert inflated.buffer(1e-9).contains(minkowski_inner)


@FAST
@given(convex_polygons(), radii_m)
def test_inflated_obstacle_is_not_much_larger_than_the_exact_minkowski_sum(polygon, radius_m):
    shape = ShapelyPolygon(polygon)
    inflated = ShapelyPolygon(inflate_convex(polygon, radius_m))
    # A mitre (overshoot factor <= 1.5) or bevel adds at most tan(a)/a <= 1.34 times a corner's
    # disc sector; the corners' sectors add up to one disc.
    exact_area = shape.area + shape.length * radius_m + math.pi * radius_m**2
    assert inflated.area <= shape.area + shape.length * radius_m + 1.34 * math.pi * radius_m**2 + 1e-9
    assert inflated.area >= exact_area - 1e-6
    # No inflated point is further than 1.5 r from the obstacle: the distance to a convex shape is
    # convex, so over the inflated polygon it peaks at a vertex. (A polygonal buffer of 1.5 r lies
    # inside the true one by up to 1e-4 r, and a mitre capped at exactly 1.5 r failed against it.)
    assert max(shape.distance(Point(vertex)) for vertex in inflate_convex(polygon, radius_m)) <= 1.5 * radius_m + 1e-9


@FAST
@given(convex_polygons(), radii_m)
def test_inflated_obstacle_is_a_convex_counter_clockwise_polygon(polygon, radius_m):
    assert_convex_ccw(inflate_convex(polygon, radius_m))


def test_inflating_a_square_moves_each_edge_out_by_the_radius():
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    inflated = inflate_convex(square, 0.25)
    # Right angles are within the mitre limit (factor sqrt 2): the result is the square [-r, 1 + r]^2.
    assert ShapelyPolygon(inflated).symmetric_difference(box(-0.25, -0.25, 1.25, 1.25)).area < 1e-12


def test_inflating_by_zero_returns_the_obstacle_unchanged():
    triangle = np.array([[0.0, 0.0], [2.0, 0.0], [1.0, 1.0]])
    np.testing.assert_array_equal(inflate_convex(triangle, 0.0), triangle)


def test_inflating_a_needle_bevels_its_tips_instead_of_growing_spikes():
    needle = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 0.01]])
    inflated = ShapelyPolygon(inflate_convex(needle, 0.5))
    assert inflated.buffer(1e-9).contains(ShapelyPolygon(needle).buffer(0.5, quad_segs=64))
    assert ShapelyPolygon(needle).hausdorff_distance(inflated) <= 0.75


def test_inflating_an_obstacle_far_from_the_origin_still_contains_the_disc_sweep():
    offset = np.array([4.48e9, -3.54e8])
    triangle = np.array([[0.0, 0.0], [3.0, 0.0], [1.0, 2.0]])
    inflated = inflate_convex(triangle + offset, 1.0) - offset
    assert ShapelyPolygon(inflated).buffer(1e-5).contains(ShapelyPolygon(triangle).buffer(1.0, quad_segs=64))


# --- point in polygon ---------------------------------------------------------------------------


@FAST
@given(convex_polygons(), st.lists(st.tuples(coordinates, coordinates), min_size=1, max_size=40))
def test_points_inside_an_obstacle_agree_with_shapely(polygon, points):
    shape = ShapelyPolygon(polygon)
    points = np.array(points)
    inside = ConvexSet([polygon]).inside(points)[:, 0]
    for point, is_inside in zip(points, inside):
        if shape.exterior.distance(Point(point)) > 1e-7:
            assert is_inside == shape.contains(Point(point))


@FAST
@given(convex_polygons(), st.floats(0.01, 1.0), st.lists(st.tuples(coordinates, coordinates), min_size=1, max_size=40))
def test_a_margin_shrinks_or_grows_the_obstacle_by_that_distance(polygon, margin_m, points):
    shape = ShapelyPolygon(polygon)
    points = np.array(points)
    shrunk = ConvexSet([polygon]).inside(points, margin_m)[:, 0]
    grown = ConvexSet([polygon]).inside(points, -margin_m)[:, 0]
    for point, in_shrunk, in_grown in zip(points, shrunk, grown):
        depth = shape.exterior.distance(Point(point)) * (1 if shape.contains(Point(point)) else -1)
        if depth > margin_m + 1e-7:
            assert in_shrunk
        if depth < margin_m - 1e-7:
            assert not in_shrunk
        if depth > -margin_m + 1e-7:
            assert in_grown


def test_a_point_on_an_obstacle_edge_is_not_inside_it():
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    on_boundary = np.array([[0.5, 0.0], [1.0, 1.0], [0.0, 0.3]])
    assert not ConvexSet([square]).inside(on_boundary)[:, 0].any()
    assert ConvexSet([square]).inside(np.array([[0.5, 0.5]]))[:, 0].all()


# --- distances ------------------------------------------------------------------------------------


@FAST
@given(
    st.lists(st.tuples(coordinates, coordinates), min_size=1, max_size=10),
    st.lists(st.tuples(coordinates, coordinates, coordinates, coordinates), min_size=1, max_size=10),
    st.booleans(),
)
def test_point_to_segment_distances_equal_shapely_distances(points, segments, with_degenerate):
    segments = np.array(segments)
    if with_degenerate:
        segments[0, 2:] = segments[0, :2]  # a zero-length segment is its point
    starts, ends = segments[:, :2], segments[:, 2:]
    distances = segment_distances(np.array(points), starts, ends)
    assert distances.shape == (len(points), len(segments))
    for i, point in enumerate(points):
        for j, (start, end) in enumerate(zip(starts, ends)):
            # (GEOS answers inf for segments of sub-nanometre length; they are their start point.)
            geometry = Point(start) if np.linalg.norm(end - start) < 1e-9 else LineString([start, end])
            assert distances[i, j] == pytest.approx(geometry.distance(Point(point)), abs=1e-9)


# --- segments versus obstacles -------------------------------------------------------------------


def crosses_interior(start, end, shape: ShapelyPolygon) -> bool:
    """Shapely's answer: the segment's interior meets the polygon's interior."""
    return LineString([start, end]).relate_pattern(shape, "T********")


@settings(max_examples=80, deadline=None)
@given(convex_polygons(), st.lists(st.tuples(coordinates, coordinates, coordinates, coordinates), min_size=1, max_size=20))
def test_segments_through_an_obstacle_agree_with_shapely(polygon, segments):
    shape = ShapelyPolygon(polygon)
    segments = np.array(segments)
    hits = ConvexSet([polygon]).crossed_any(segments[:, :2], segments[:, 2:])
    for (x0, y0, x1, y1), hit in zip(segments, hits):
        line = LineString([(x0, y0), (x1, y1)])
        if line.length < 1e-6:
            continue
        # Skip near-tangent cases; exact touching is tested with hand-made segments below.
        if line.intersects(shape.buffer(-1e-6)):
            assert hit, f"segment {(x0, y0, x1, y1)} passes through the obstacle"
        elif not line.intersects(shape.buffer(1e-6)):
            assert not hit, f"segment {(x0, y0, x1, y1)} misses the obstacle"


@FAST
@given(convex_polygons(), st.data())
def test_segments_between_obstacle_vertices_cross_it_unless_they_are_edges(polygon, data):
    shape = ShapelyPolygon(polygon)
    count = len(polygon)
    i = data.draw(st.integers(0, count - 1))
    j = data.draw(st.integers(0, count - 1))
    assume(i != j)
    start, end = polygon[i], polygon[j]
    is_edge = (j - i) % count in (1, count - 1)
    hit = ConvexSet([polygon]).crossed_any(start[None, :], end[None, :])[0]
    assert hit == (not is_edge)
    assert hit == crosses_interior(start, end, shape)


SQUARE = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]])


@pytest.mark.parametrize(
    ("start", "end", "expected"),
    [
        ((-1.0, 0.0), (3.0, 0.0), False),  # runs along the bottom edge and beyond
        ((0.5, 0.0), (1.5, 0.0), False),  # lies on the bottom edge
        ((-1.0, 1.0), (1.0, 3.0), False),  # touches the top-left corner
        ((1.0, -1.0), (1.0, 0.0), False),  # ends on the boundary from outside
        ((2.0, 2.0), (3.0, 3.0), False),  # leaves from a corner outward
        ((1.0, 0.0), (1.0, 1.0), True),  # enters from the boundary
        ((0.5, 0.5), (1.5, 1.5), True),  # wholly inside
        ((0.0, 0.0), (2.0, 2.0), True),  # the diagonal
        ((-1.0, 1.0), (3.0, 1.0), True),  # straight through
        ((3.0, 1.0), (3.0, 1.0), False),  # a point outside
        ((2.0, 1.0), (2.0, 1.0), False),  # a point on an edge
    ],
)
def test_touching_an_obstacle_is_not_passing_through_it(start, end, expected):
    hit = ConvexSet([SQUARE]).crossed_any(np.array([start]), np.array([end]))[0]
    assert hit == expected
    if start != end:
        assert crosses_interior(start, end, ShapelyPolygon(SQUARE)) == expected


# --- convex decomposition ------------------------------------------------------------------------


def assert_decomposes(vertices, parts, *, relative_tolerance: float = 1e-9) -> None:
    """Parts are convex, counter-clockwise, do not overlap and together are the polygon."""
    origin = np.asarray(vertices[0], dtype=float)
    original = ShapelyPolygon(np.asarray(vertices, dtype=float) - origin)
    shapes = [ShapelyPolygon(part - origin) for part in parts]
    for part in parts:
        assert_convex_ccw(part - origin)
    union = shapely.union_all(shapes)
    tolerance = relative_tolerance * original.area
    assert union.symmetric_difference(original).area <= tolerance
    assert sum(shape.area for shape in shapes) - union.area <= tolerance, "parts overlap"


@settings(max_examples=80, deadline=None)
@given(star_polygons())
def test_convex_parts_of_a_simple_polygon_are_the_polygon(vertices):
    assert_decomposes(vertices, convex_decomposition(vertices))


@FAST
@given(star_polygons(), st.sampled_from([1e3, 3.5e8, 4.5e9]))
def test_convex_parts_are_correct_far_from_the_origin(vertices, offset_m):
    shifted = [(x + offset_m, y - 0.7 * offset_m) for x, y in vertices]
    assert_decomposes(shifted, convex_decomposition(shifted), relative_tolerance=1e-6)


@FAST
@given(convex_polygons(), st.booleans())
def test_a_convex_polygon_comes_back_whole(polygon, clockwise):
    vertices = polygon[::-1] if clockwise else polygon
    parts = convex_decomposition(vertices)
    assert len(parts) == 1
    assert_decomposes(vertices, parts)


def _spiky_star(spikes: int) -> list[tuple[float, float]]:
    return [
        (
            6.5 + (0.5 if i % 2 == 0 else 0.2) * math.cos(math.pi * i / spikes),
            4.0 + (0.5 if i % 2 == 0 else 0.2) * math.sin(math.pi * i / spikes),
        )
        for i in range(2 * spikes)
    ]


def test_a_many_vertex_star_decomposes_and_no_two_neighbouring_parts_could_be_merged():
    """250 spikes (500 vertices, the most a polygon may have): trying every pair of parts after each merge took minutes at 200."""
    vertices = _spiky_star(250)
    parts = convex_decomposition(vertices)
    assert_decomposes(vertices, parts)
    assert len(parts) == 251  # one per spike and the core: no diagonal left that a convex union could drop
    edges = {}
    for index, part in enumerate(parts):
        for k in range(len(part)):
            edges[(tuple(part[k]), tuple(part[(k + 1) % len(part)]))] = index
    for (a, b), index in edges.items():
        other = edges.get((b, a))
        if other is not None:
            union = shapely.union_all([ShapelyPolygon(parts[index]), ShapelyPolygon(parts[other])])
            assert union.convex_hull.area > union.area * (1 + 1e-9), "two neighbours form a convex part"


def test_an_l_shape_with_repeats_and_collinear_points_splits_into_two_parts():
    l_shape = [(0, 0), (1, 0), (2, 0), (2, 0), (2, 1), (1, 1), (1, 2), (0, 2), (0, 1), (0, 0)]
    parts = convex_decomposition(l_shape)
    assert len(parts) == 2
    assert_decomposes(l_shape, parts)


def test_a_convex_polygon_far_from_the_origin_comes_back_whole_and_counter_clockwise():
    # TPCAP case 13's sliver obstacle obs-3: convex, clockwise, at about 4.5e9 m.
    sliver = [(0.0, 0.0), (0.02, 1.0), (0.05, 1.0), (0.0001, 0.0)]
    offset = (4484378810.0, -354286000.0)
    vertices = [(x + offset[0], y + offset[1]) for x, y in sliver]
    parts = convex_decomposition(vertices)
    assert len(parts) == 1
    assert_decomposes(vertices, parts, relative_tolerance=1e-6)


# --- clipping, sampling, simplification ----------------------------------------------------------


@FAST
@given(convex_polygons(), coordinates, coordinates, st.floats(0.5, 20), st.floats(0.5, 20))
def test_clipping_to_the_floor_keeps_exactly_the_part_inside_it(polygon, x_min, y_min, width, height):
    floor_box = (x_min, y_min, x_min + width, y_min + height)
    expected = ShapelyPolygon(polygon).intersection(box(*floor_box))
    clipped = clip_convex_to_box(polygon, floor_box)
    if expected.area <= 1e-9:
        assert clipped is None or ShapelyPolygon(clipped).area <= 1e-9
        return
    assert clipped is not None
    assert_convex_ccw(clipped)
    # Exact, but for the collinear vertices simplify_ring drops: each one within 1e-9 of its
    # neighbours' distance d off their chord, so the area moves by at most 1e-9 d^2 / 2 apiece (a cut
    # 1.9e-9 m inside a vertex moved the area by 1.9e-9 m^2 on a 2.2 m edge).
    perimeter_m = ShapelyPolygon(clipped).length
    assert ShapelyPolygon(clipped).symmetric_difference(expected).area <= 1e-9 * max(expected.area, 1.0) + 1e-9 * perimeter_m**2


def test_clipping_an_obstacle_outside_the_floor_leaves_nothing():
    triangle = np.array([[20.0, 20.0], [21.0, 20.0], [20.0, 21.0]])
    assert clip_convex_to_box(triangle, (0.0, 0.0, 12.0, 8.0)) is None
    touching = np.array([[12.0, 0.0], [13.0, 0.0], [12.0, 1.0]])
    assert clip_convex_to_box(touching, (0.0, 0.0, 12.0, 8.0)) is None


@FAST
@given(convex_polygons(), st.floats(0.05, 3.0), st.booleans())
def test_ring_samples_lie_on_the_ring_no_further_apart_than_the_spacing(polygon, spacing_m, closed):
    samples = sample_ring(polygon, spacing_m, closed=closed)
    outline = LinearRing(polygon) if closed else LineString(polygon)
    for sample in samples:
        assert outline.distance(Point(sample)) <= 1e-9
    path = np.vstack([samples, samples[:1]]) if closed else samples
    gaps = np.linalg.norm(np.diff(path, axis=0), axis=1)
    assert gaps.max() <= spacing_m + 1e-9
    for vertex in polygon:
        assert np.min(np.linalg.norm(samples - vertex, axis=1)) <= 1e-12
    if not closed:
        np.testing.assert_array_equal(samples[-1], polygon[-1])


@FAST
@given(star_polygons())
def test_simplifying_a_ring_keeps_its_shape_and_orientation(vertices):
    ring = np.asarray(vertices, dtype=float)
    simplified = simplify_ring(ring)
    original = ShapelyPolygon(ring)
    assert ShapelyPolygon(simplified).symmetric_difference(original).area <= 1e-9 * original.area
    assert math.copysign(1, signed_area(simplified)) == math.copysign(1, signed_area(ring - ring[0]))
    # No repeated or collinear vertex is left.
    assert len(simplify_ring(simplified)) == len(simplified)
    assert len(np.unique(simplified, axis=0)) == len(simplified)


def test_simplifying_a_square_with_midpoints_and_repeats_leaves_its_four_corners():
    ring = np.array([[0, 0], [0.5, 0], [1, 0], [1, 0], [1, 1], [0.5, 1], [0, 1], [0, 0.5]], dtype=float)
    simplified = simplify_ring(ring)
    assert {tuple(p) for p in simplified} == {(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)}
    assert signed_area(simplified) == pytest.approx(1.0)
    assert is_convex(simplified)

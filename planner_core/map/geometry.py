"""Planar geometry of floors: convex parts, inflation, distances and segment tests.

Convex polygons are ``(n, 2)`` numpy arrays, counter-clockwise, without repeated vertices. The
hot paths (GVD clearances, free-space tests for thousands of points and segments) are vectorised
numpy over half-planes and edges; shapely is used where it is the right tool and not hot:
validity checks and the constrained Delaunay triangulation behind the convex decomposition.
"""

from __future__ import annotations

import math
from functools import cached_property

import numpy as np
import shapely
from shapely.geometry import Polygon as ShapelyPolygon

_COLLINEAR_TOLERANCE = 1e-9
# Inflating a corner by a sharp mitre overshoots the disc by r / cos(turn / 2); above this factor
# the corner is bevelled instead, so needle-like obstacles do not grow needle-like spikes.
_MAX_MITRE_FACTOR = 1.5
# How far the R-tree's boxes reach past their parts [m]: more than any margin a sparse query takes.
_BOX_SLACK_M = 1e-6


def _cross(o: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    return float((a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]))


def _is_straight(previous: np.ndarray, current: np.ndarray, following: np.ndarray) -> bool:
    """Whether the ring goes straight through ``current`` (collinear within a tolerance scaled by its neighbours)."""
    scale = max(float(np.linalg.norm(following - previous)), 1e-12)
    return abs(_cross(previous, current, following)) <= _COLLINEAR_TOLERANCE * scale * scale


def simplify_ring(vertices: np.ndarray) -> np.ndarray:
    """Drop repeated and collinear vertices from a closed ring, keeping its orientation."""
    points = [np.asarray(p, dtype=float) for p in vertices]
    changed = True
    while changed and len(points) > 3:
        changed = False
        for index in range(len(points)):
            previous, current, following = points[index - 1], points[index], points[(index + 1) % len(points)]
            scale = max(np.linalg.norm(following - previous), 1e-12)
            is_repeat = np.linalg.norm(current - previous) <= 1e-12 * max(1.0, scale)
            if is_repeat or _is_straight(previous, current, following):
                del points[index]
                changed = True
                break
    return np.array(points)


def signed_area(vertices: np.ndarray) -> float:
    """Shoelace area, positive for counter-clockwise rings."""
    # Relative to the first vertex: with raw coordinates of ~1e9 m (TPCAP cases 13-15) the
    # products cancel catastrophically and even the sign is lost.
    x, y = vertices[:, 0] - vertices[0, 0], vertices[:, 1] - vertices[0, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def is_convex(vertices: np.ndarray) -> bool:
    """Whether a counter-clockwise ring turns left (or goes straight) at every vertex."""
    count = len(vertices)
    return all(_cross(vertices[i - 1], vertices[i], vertices[(i + 1) % count]) >= -_COLLINEAR_TOLERANCE for i in range(count))


def convex_decomposition(vertices: list[tuple[float, float]] | np.ndarray) -> list[np.ndarray]:
    """Split a simple polygon into convex parts whose union is the polygon.

    Hertel-Mehlhorn: a constrained Delaunay triangulation (shapely/GEOS), then triangles are
    merged greedily across shared edges while the union stays convex. At most four times the
    optimal number of parts; a convex input comes back whole.
    """
    ring = simplify_ring(np.asarray(vertices, dtype=float))
    if signed_area(ring) < 0:
        ring = ring[::-1]
    if is_convex(ring):
        return [ring]
    triangles = shapely.constrained_delaunay_triangles(ShapelyPolygon(ring))
    return _merged_across_diagonals([_ccw(np.asarray(t.exterior.coords)[:-1]) for t in shapely.get_parts(triangles) if t.area > 0])


def region_convex_parts(region: shapely.Geometry) -> list[np.ndarray]:
    """Split a region (a polygon, with holes or not, or several) into convex parts whose union is it.

    The same Hertel-Mehlhorn merge as :func:`convex_decomposition`, on GEOS's constrained Delaunay
    triangulation, which takes holes: the outside of a floor's outline within its bounds is such a region.
    """
    parts: list[np.ndarray] = []
    for polygon in shapely.get_parts(region):
        if polygon.is_empty or polygon.area <= 0:
            continue
        if not polygon.interiors:
            parts.extend(convex_decomposition(np.asarray(polygon.exterior.coords)[:-1]))
            continue
        triangles = shapely.constrained_delaunay_triangles(polygon)
        parts.extend(
            _merged_across_diagonals([_ccw(np.asarray(t.exterior.coords)[:-1]) for t in shapely.get_parts(triangles) if t.area > 0])
        )
    return parts


def _directed_edges(ring: np.ndarray) -> list[tuple[tuple[float, float], tuple[float, float]]]:
    return [(tuple(ring[k]), tuple(ring[(k + 1) % len(ring)])) for k in range(len(ring))]


def _merged_across_diagonals(triangles: list[np.ndarray]) -> list[np.ndarray]:
    """Hertel-Mehlhorn's merge: join parts across shared edges while the union stays convex.

    The parts sharing an edge are found through a map of directed edges (a shared edge is (a, b)
    in one part and (b, a) in the other: the triangulation gives both the same coordinates), so
    each pass costs in proportion to the edges. Trying every pair of parts after every merge cost
    the cube of the vertex count: 23 s for a 100-vertex star, minutes for 200.
    """
    parts = dict(enumerate(triangles))
    owner = {edge: index for index, part in parts.items() for edge in _directed_edges(part)}
    refused: set[tuple[int, int]] = set()  # pairs whose union is not convex (parts never change, only go)
    next_index, merged = len(parts), True
    while merged:
        merged = False
        for (a, b), index in list(owner.items()):
            other = owner.get((b, a))
            if owner.get((a, b)) != index or other is None or other == index or (index, other) in refused:
                continue
            union = _merge_if_convex(parts[index], parts[other], (a, b))
            if union is None:
                refused.update({(index, other), (other, index)})
                continue
            for old in (index, other):
                for edge in _directed_edges(parts.pop(old)):
                    if owner.get(edge) == old:
                        del owner[edge]
            parts[next_index] = union
            owner.update((edge, next_index) for edge in _directed_edges(union))
            next_index, merged = next_index + 1, True
    return list(parts.values())


def _ccw(ring: np.ndarray) -> np.ndarray:
    ring = simplify_ring(ring)
    return ring if signed_area(ring) > 0 else ring[::-1]


def _merge_if_convex(first: np.ndarray, second: np.ndarray, edge: tuple[tuple[float, float], tuple[float, float]]) -> np.ndarray | None:
    """The union of two convex parts across their shared ``edge`` (a, b) of ``first``, or None when it is not convex."""
    i = _directed_edges(first).index(edge)
    j = _directed_edges(second).index((edge[1], edge[0]))
    # Walk first from b round to a, then second from a round to b.
    ring = np.array(
        [first[(i + 1 + k) % len(first)] for k in range(len(first))] + [second[(j + 2 + k) % len(second)] for k in range(len(second) - 2)]
    )
    # Only the two ends of the shared edge turn differently than in their parts (b first, a at len(first) - 1).
    junctions = [(ring[index - 1], ring[index], ring[(index + 1) % len(ring)]) for index in (0, len(first) - 1)]
    if any(_cross(*corner) < -_COLLINEAR_TOLERANCE for corner in junctions):
        return None
    straight = [index for index, corner in zip((0, len(first) - 1), junctions) if _is_straight(*corner)]
    return np.delete(ring, straight, axis=0)


def outward_normals(polygon: np.ndarray) -> np.ndarray:
    """Unit outward normals of a counter-clockwise convex polygon's edges, edge i from vertex i."""
    edges = np.roll(polygon, -1, axis=0) - polygon
    normals = np.column_stack([edges[:, 1], -edges[:, 0]])
    return normals / np.linalg.norm(normals, axis=1, keepdims=True)


def inflate_convex(polygon: np.ndarray, radius_m: float) -> np.ndarray:
    """A convex polygon containing the Minkowski sum of ``polygon`` with a disc of ``radius_m``.

    Every edge moves out by ``radius_m``; a corner keeps its sharp mitre unless the mitre would
    overshoot by more than ``_MAX_MITRE_FACTOR``, then it is bevelled by the tangent line
    perpendicular to the corner's bisector. Each half-plane contains the disc-swept polygon, so
    their intersection does too (conservative, as the paper's point model needs).
    """
    if radius_m <= 0:
        return polygon.copy()
    normals = outward_normals(polygon)
    result: list[np.ndarray] = []
    count = len(polygon)
    for index in range(count):
        vertex = polygon[index]
        n_in, n_out = normals[index - 1], normals[index]
        bisector = n_in + n_out
        bisector_norm = np.linalg.norm(bisector)
        cos_half_turn = 0.5 * bisector_norm  # = cos of half the angle between the two normals
        if cos_half_turn * _MAX_MITRE_FACTOR >= 1.0:
            result.append(vertex + radius_m * bisector / (bisector_norm * cos_half_turn))
            continue
        bisector = bisector / bisector_norm if bisector_norm > 1e-12 else np.array([-n_in[1], n_in[0]])
        tangent_point = vertex + radius_m * bisector
        direction = np.array([-bisector[1], bisector[0]])
        for normal in (n_in, n_out):
            # Point on the bevel line whose offset-edge distance equals radius_m.
            along = (radius_m - float(np.dot(normal, tangent_point - vertex))) / float(np.dot(normal, direction))
            result.append(tangent_point + along * direction)
    return simplify_ring(np.array(result))


def clip_convex_to_box(polygon: np.ndarray, box: tuple[float, float, float, float]) -> np.ndarray | None:
    """Sutherland-Hodgman clip of a convex polygon to an axis-aligned box; None when nothing is left."""
    x_min, y_min, x_max, y_max = box
    ring = [np.asarray(p, dtype=float) for p in polygon]
    for axis, limit, keep_below in ((0, x_min, False), (0, x_max, True), (1, y_min, False), (1, y_max, True)):
        if not ring:
            return None

        def inside(point: np.ndarray, axis: int = axis, limit: float = limit, keep_below: bool = keep_below) -> bool:
            return point[axis] <= limit if keep_below else point[axis] >= limit

        clipped: list[np.ndarray] = []
        for index, current in enumerate(ring):
            previous = ring[index - 1]
            if inside(current):
                if not inside(previous):
                    clipped.append(_axis_crossing(previous, current, axis, limit))
                clipped.append(current)
            elif inside(previous):
                clipped.append(_axis_crossing(previous, current, axis, limit))
        ring = clipped
    if len(ring) < 3:
        return None
    result = simplify_ring(np.array(ring))
    if len(result) < 3 or abs(signed_area(result)) <= 1e-12:
        return None
    return result


def _axis_crossing(a: np.ndarray, b: np.ndarray, axis: int, limit: float) -> np.ndarray:
    t = (limit - a[axis]) / (b[axis] - a[axis])
    point = a + t * (b - a)
    point[axis] = limit
    return point


class ConvexSet:
    """Half-plane form of several convex polygons, for vectorised queries against all at once.

    Each edge ``e`` of part ``p`` is the half-plane ``normals[e] . x <= offsets[e]``; a part's edges
    are contiguous from ``part_starts[p]``, so one matrix product and a ``reduceat`` per query
    answer for every part together.
    """

    def __init__(self, polygons: list[np.ndarray]) -> None:
        self.part_count = len(polygons)
        if polygons:
            self.normals = np.vstack([outward_normals(polygon) for polygon in polygons])
            self.offsets = np.concatenate([np.einsum("ij,ij->i", outward_normals(polygon), polygon) for polygon in polygons])
            self.part_starts = np.cumsum([0] + [len(polygon) for polygon in polygons[:-1]])
        else:
            self.normals, self.offsets, self.part_starts = np.zeros((0, 2)), np.zeros(0), np.zeros(0, dtype=int)
        self.part_sizes = np.array([len(polygon) for polygon in polygons], dtype=int)
        self._polygons = polygons

    @cached_property
    def _tree(self) -> shapely.STRtree:
        """The parts' bounding boxes, grown by more than any margin the queries use, in an R-tree: the
        sparse queries test only the parts whose box a point or segment meets (a real floor has
        hundreds of parts, and a dense query costs points x edges). Built on first use."""
        # A part grown by m along its normals reaches m / cos(turn / 2) past a vertex where the
        # boundary turns by ``turn``: needle-like parts reach far past their box.
        slack = np.array([_BOX_SLACK_M * _vertex_reach_factor(polygon) for polygon in self._polygons]).reshape(-1, 1)
        lows = np.array([polygon.min(axis=0) for polygon in self._polygons]).reshape(-1, 2) - slack
        highs = np.array([polygon.max(axis=0) for polygon in self._polygons]).reshape(-1, 2) + slack
        return shapely.STRtree(shapely.box(lows[:, 0], lows[:, 1], highs[:, 0], highs[:, 1]))

    def inside(self, points: np.ndarray, margin_m: float = 0.0) -> np.ndarray:
        """Mask ``(points, parts)``: strictly inside the part shrunk by ``margin_m`` (negative grows it)."""
        if self.part_count == 0:
            return np.zeros((len(points), 0), dtype=bool)
        signed = points @ self.normals.T - self.offsets  # all < 0 inside a part
        return np.maximum.reduceat(signed, self.part_starts, axis=1) < -margin_m

    def _pair_edges(self, parts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """For pairs whose part is ``parts[k]``: each pair-edge's pair and edge index, and where each pair's edges start."""
        counts = self.part_sizes[parts]
        pair_starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(int)
        pair_of_edge = np.repeat(np.arange(len(parts)), counts)
        edge = self.part_starts[parts][pair_of_edge] + np.arange(int(counts.sum())) - pair_starts[pair_of_edge]
        return pair_of_edge, edge, pair_starts

    def inside_pairs(self, points: np.ndarray, margin_m: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """The (point, part) index pairs of :meth:`inside` that hold, found through the R-tree (``margin_m >= -1e-6``)."""
        if margin_m < -_BOX_SLACK_M:
            raise ValueError(f"a sparse query grows parts by at most {_BOX_SLACK_M} m (got margin_m = {margin_m})")
        points = np.atleast_2d(np.asarray(points, dtype=float))
        point_index, parts = self._tree.query(shapely.points(points), predicate="intersects")
        if point_index.size == 0:
            return point_index, parts
        pair_of_edge, edge, pair_starts = self._pair_edges(parts)
        xy = points[point_index[pair_of_edge]]
        signed = xy[:, 0] * self.normals[edge, 0] + xy[:, 1] * self.normals[edge, 1] - self.offsets[edge]
        keep = np.maximum.reduceat(signed, pair_starts) < -margin_m
        return point_index[keep], parts[keep]

    def inside_any(self, points: np.ndarray, margin_m: float = 0.0) -> np.ndarray:
        """Mask of points strictly inside some part shrunk by ``margin_m``: :meth:`inside` ``.any(axis=1)``, sparse."""
        points = np.atleast_2d(np.asarray(points, dtype=float))
        hit = np.zeros(len(points), dtype=bool)
        hit[self.inside_pairs(points, margin_m)[0]] = True
        return hit

    def crossed_any(self, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
        """Mask of segments passing through some part's open interior (touching an edge or a vertex does not
        count: free space is closed, obstacles are open); Cyrus-Beck on the parts the R-tree finds."""
        starts = np.atleast_2d(np.asarray(starts, dtype=float))
        ends = np.atleast_2d(np.asarray(ends, dtype=float))
        hit = np.zeros(len(starts), dtype=bool)
        if self.part_count == 0:
            return hit
        segment, parts = self._tree.query(shapely.linestrings(np.stack([starts, ends], axis=1)), predicate="intersects")
        hit[segment[self._crossing(starts, ends, segment, parts)]] = True
        return hit

    def _crossing(self, starts: np.ndarray, ends: np.ndarray, segment: np.ndarray, parts: np.ndarray) -> np.ndarray:
        """Per (segment, part) pair: whether the segment passes through the part's open interior (Cyrus-Beck)."""
        if segment.size == 0:
            return np.zeros(0, dtype=bool)
        eps = 1e-12
        pair_of_edge, edge, pair_starts = self._pair_edges(parts)
        start = starts[segment[pair_of_edge]]
        direction = ends[segment[pair_of_edge]] - start
        normal = self.normals[edge]
        numerator = self.offsets[edge] - (start[:, 0] * normal[:, 0] + start[:, 1] * normal[:, 1])  # > 0: start inside the half-plane
        denominator = direction[:, 0] * normal[:, 0] + direction[:, 1] * normal[:, 1]
        parallel = np.abs(denominator) <= eps
        with np.errstate(divide="ignore", invalid="ignore"):
            t = numerator / np.where(parallel, 1.0, denominator)
        t_enter = np.where(~parallel & (denominator < 0), t, 0.0)
        t_exit = np.where(~parallel & (denominator > 0), t, 1.0)
        # A segment parallel to an edge and on or outside its line never enters the open part.
        t_exit = np.where(parallel & (numerator <= eps), -1.0, t_exit)
        t_enter = np.maximum(np.maximum.reduceat(t_enter, pair_starts), 0.0)
        t_exit = np.minimum(np.minimum.reduceat(t_exit, pair_starts), 1.0)
        lengths = np.maximum(np.linalg.norm(ends[segment] - starts[segment], axis=1), eps)
        # Overlap of positive length (in metres) inside every open half-plane.
        return (t_exit - t_enter) * lengths > 1e-9


def _vertex_reach_factor(polygon: np.ndarray) -> float:
    """How far, in units of the growth, a convex polygon grown along its edge normals reaches past its vertices (at least 1)."""
    normals = outward_normals(polygon)
    cos_turn = np.einsum("ij,ij->i", normals, np.roll(normals, 1, axis=0))
    cos_half = np.sqrt(np.clip((1.0 + cos_turn) / 2.0, 0.0, 1.0))
    return float(1.0 / max(cos_half.min(), 1e-6)) if len(polygon) else 1.0


def nearest_segment_distances(points: np.ndarray, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """Distance from each point to the nearest segment: ``segment_distances(...).min(axis=1)`` through an R-tree.

    GEOS finds each point's nearest segments (ties included); the distance is then computed by the
    same formula as :func:`segment_distances`, so both agree to the last bit on the segment they pick.
    """
    points = np.atleast_2d(np.asarray(points, dtype=float))
    tree = shapely.STRtree(shapely.linestrings(np.stack([starts, ends], axis=1)))
    point_index, segment = tree.query_nearest(shapely.points(points), all_matches=True)
    distance = np.full(len(points), np.inf)
    np.minimum.at(distance, point_index, _point_segment_distance(points[point_index], starts[segment], ends[segment]))
    return distance


def polyline_length_m(points: np.ndarray) -> float:
    """Length of the polyline through ``points`` (shape (n, 2)) [m]."""
    return float(np.sum(np.linalg.norm(np.diff(np.asarray(points, dtype=float), axis=0), axis=1)))


def segment_distances(points: np.ndarray, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """Distance from each point to each segment, shape ``(points, segments)``."""
    return _point_segment_distance(points[:, None, :], starts[None, :, :], ends[None, :, :])


def _point_segment_distance(points: np.ndarray, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """Distance from ``points[..., :]`` to the segments ``starts[...] -> ends[...]``, elementwise (numpy broadcasting)."""
    dx, dy = ends[..., 0] - starts[..., 0], ends[..., 1] - starts[..., 1]
    length_sq = np.maximum(dx * dx + dy * dy, 1e-300)
    rel_x, rel_y = points[..., 0] - starts[..., 0], points[..., 1] - starts[..., 1]
    t = np.clip((rel_x * dx + rel_y * dy) / length_sq, 0.0, 1.0)
    return np.hypot(rel_x - t * dx, rel_y - t * dy)


def polygon_edges(polygons: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """All edges of the polygons as start and end arrays."""
    if not polygons:
        return np.zeros((0, 2)), np.zeros((0, 2))
    starts = np.vstack(polygons)
    ends = np.vstack([np.roll(polygon, -1, axis=0) for polygon in polygons])
    return starts, ends


def sample_ring(polygon: np.ndarray, spacing_m: float, closed: bool = True) -> np.ndarray:
    """Points along a ring (or open polyline) no further apart than ``spacing_m``, vertices included."""
    vertices = polygon if not closed else np.vstack([polygon, polygon[:1]])
    samples = []
    for a, b in zip(vertices[:-1], vertices[1:]):
        count = max(1, math.ceil(np.linalg.norm(b - a) / spacing_m))
        t = np.arange(count)[:, None] / count
        samples.append(a + t * (b - a))
    if not closed:
        samples.append(vertices[-1:])
    return np.vstack(samples)

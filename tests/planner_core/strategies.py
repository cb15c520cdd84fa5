"""Shared hypothesis strategies and small factories for the planner_core tests.

Polygons are built so that their geometry is known independently of the code under test:
convex polygons are shapely convex hulls of random points (or random ellipses, which gives thin,
needle-like shapes), simple polygons are star-shaped around their centre (sorted random angles),
optionally with repeated vertices and collinear points inserted and with either orientation.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from hypothesis import assume
from hypothesis import strategies as st
from shapely.geometry import MultiPoint
from shapely.geometry import Polygon as ShapelyPolygon

from planner_core.map.building import Floor

coordinates = st.floats(min_value=-20.0, max_value=20.0, allow_nan=False, allow_infinity=False)
radii_m = st.floats(min_value=0.01, max_value=2.0)


def ccw_array(polygon: ShapelyPolygon) -> np.ndarray:
    """A shapely polygon's exterior as a counter-clockwise ``(n, 2)`` array without the closing point."""
    ring = np.asarray(polygon.exterior.coords)[:-1]
    return ring if polygon.exterior.is_ccw else ring[::-1]


@st.composite
def convex_polygons(draw: st.DrawFn) -> np.ndarray:
    """Counter-clockwise convex polygons, from blobs to needles, as the geometry module expects them."""
    if draw(st.booleans()):
        count = draw(st.integers(3, 12))
        points = [(draw(coordinates), draw(coordinates)) for _ in range(count)]
        hull = MultiPoint(points).convex_hull
    else:
        count = draw(st.integers(3, 16))
        angles = np.sort(np.array([draw(st.floats(0.0, 2 * math.pi, exclude_max=True)) for _ in range(count)]))
        semi_major = draw(st.floats(0.2, 10.0))
        aspect = draw(st.sampled_from([1.0, 0.5, 0.1, 0.02]))
        rotation = draw(st.floats(0.0, math.pi))
        centre = np.array([draw(coordinates), draw(coordinates)])
        local = np.column_stack([semi_major * np.cos(angles), semi_major * aspect * np.sin(angles)])
        rotate = np.array([[math.cos(rotation), -math.sin(rotation)], [math.sin(rotation), math.cos(rotation)]])
        hull = MultiPoint(local @ rotate.T + centre).convex_hull
    assume(isinstance(hull, ShapelyPolygon) and hull.area > 1e-2)
    ring = ccw_array(hull)
    edges = np.roll(ring, -1, axis=0) - ring
    assume(np.linalg.norm(edges, axis=1).min() > 1e-4)
    # Interior angles very close to 180 degrees are left to simplify_ring's own tests.
    cross = edges[:, 0] * np.roll(edges, -1, axis=0)[:, 1] - edges[:, 1] * np.roll(edges, -1, axis=0)[:, 0]
    assume(cross.min() > 1e-6)
    return ring


@st.composite
def star_polygons(draw: st.DrawFn, min_vertices: int = 4, max_vertices: int = 14) -> list[tuple[float, float]]:
    """Simple polygons star-shaped around a centre; maybe with repeats, collinear points and clockwise."""
    count = draw(st.integers(min_vertices, max_vertices))
    gaps = np.array([draw(st.floats(0.1, 1.0)) for _ in range(count)])
    angles = np.cumsum(gaps / gaps.sum() * 2 * math.pi)
    assume(np.max(gaps / gaps.sum() * 2 * math.pi) < 0.95 * math.pi)
    radii = np.array([draw(st.floats(0.3, 5.0)) for _ in range(count)])
    centre = (draw(coordinates), draw(coordinates))
    vertices = [(centre[0] + r * math.cos(a), centre[1] + r * math.sin(a)) for r, a in zip(radii, angles)]
    shape = ShapelyPolygon(vertices)
    assume(shape.is_valid and shape.area > 1e-2)
    result: list[tuple[float, float]] = []
    for index, vertex in enumerate(vertices):
        result.append(vertex)
        if draw(st.integers(0, 5)) == 0:
            result.append(vertex)  # a repeated vertex
        if draw(st.integers(0, 4)) == 0:
            following = vertices[(index + 1) % count]
            t = draw(st.sampled_from([0.25, 0.5, 0.75]))
            result.append((vertex[0] + t * (following[0] - vertex[0]), vertex[1] + t * (following[1] - vertex[1])))
    if draw(st.booleans()):
        result.reverse()
    return result


@st.composite
def obstacle_dicts(draw: st.DrawFn, index: int, bounds: tuple[float, float, float, float]) -> dict[str, Any]:
    """A rect or star polygon obstacle somewhere in (and maybe over the edge of) the bounds."""
    x_min, y_min, x_max, y_max = bounds
    cx = draw(st.floats(x_min, x_max))
    cy = draw(st.floats(y_min, y_max))
    if draw(st.booleans()):
        half_w = draw(st.floats(0.05, 1.5))
        half_h = draw(st.floats(0.05, 1.5))
        return {"id": f"ob-{index}", "rect": [cx - half_w, cy - half_h, cx + half_w, cy + half_h]}
    count = draw(st.integers(3, 8))
    gaps = np.array([draw(st.floats(0.3, 1.0)) for _ in range(count)])
    angles = np.cumsum(gaps / gaps.sum() * 2 * math.pi)
    assume(np.max(gaps / gaps.sum() * 2 * math.pi) < 0.95 * math.pi)
    radii = [draw(st.floats(0.2, 1.5)) for _ in range(count)]
    polygon = [[cx + r * math.cos(a), cy + r * math.sin(a)] for r, a in zip(radii, angles)]
    assume(ShapelyPolygon(polygon).is_valid and ShapelyPolygon(polygon).area > 1e-2)
    return {"id": f"ob-{index}", "polygon": polygon}


@st.composite
def floors(draw: st.DrawFn, max_obstacles: int = 5) -> Floor:
    """A 12 m x 8 m floor (the paper's size) with a few random obstacles."""
    bounds = (0.0, 0.0, 12.0, 8.0)
    count = draw(st.integers(0, max_obstacles))
    obstacles = [draw(obstacle_dicts(index, bounds)) for index in range(count)]
    return make_floor(obstacles, bounds=bounds, level=draw(st.integers(-2, 30)))


def make_floor(
    obstacles: list[dict[str, Any]] | None = None,
    *,
    bounds: tuple[float, float, float, float] = (0.0, 0.0, 12.0, 8.0),
    level: int = 1,
) -> Floor:
    """A validated floor from obstacle dicts in the building format."""
    return Floor.model_validate(floor_dict(obstacles, bounds=bounds, level=level))


def floor_dict(
    obstacles: list[dict[str, Any]] | None = None,
    *,
    bounds: tuple[float, float, float, float] = (0.0, 0.0, 12.0, 8.0),
    level: int = 1,
) -> dict[str, Any]:
    """A floor in the building format, as plain data."""
    x_min, y_min, x_max, y_max = bounds
    return {
        "level": level,
        "bounds": {"x_min": x_min, "y_min": y_min, "x_max": x_max, "y_max": y_max},
        "obstacles": list(obstacles or []),
    }


def building_dict(
    levels: tuple[int, ...] = (1, 2, 3),
    *,
    obstacles: dict[int, list[dict[str, Any]]] | None = None,
    connectors: list[dict[str, Any]] | None = None,
) -> dict[str, Any]:
    """A building in format ``agv-building/1`` with 12 m x 8 m floors, as plain data."""
    if connectors is None:
        connectors = [
            {
                "id": "lift-1",
                "kind": "lift",
                "stops": [{"level": level, "x": 0.8, "y": 7.2, "heading": 1.5708} for level in levels],
            }
        ]
    return {
        "format": "agv-building/1",
        "name": "test-building",
        "obstacles_inflated": False,
        "floors": [floor_dict((obstacles or {}).get(level, []), level=level) for level in levels],
        "connectors": connectors,
    }

"""Occupancy grids into conservative polygons: a floor's outline and its obstacles.

The grid is a boolean array ``not_free[j, i]``, True where the cell is not free (occupied or
unknown), row 0 at the bottom (y = 0) as in ``nav_msgs/OccupancyGrid``. Cell (i, j) covers
[i, i+1] x [j, j+1] cells, i.e. [i*res, (i+1)*res] x [j*res, (j+1)*res] in the map frame; the
:class:`MapFrame` places the map frame in the world (origin and yaw, as ROS map_server does).

Method. Outside the grid counts as not free. F is the largest 4-connected free region (other free
cells cannot be reached, so they count as obstacles); Filled is F with its holes filled. The
``outline`` traces Filled and may only shrink; the obstacles trace Filled & ~F (pillars, shelves,
walls inside the outline, unreachable free pockets) and may only grow. Tracing is contourpy's
marching squares through the cell centres at level 0.5: a small C++ library (matplotlib's own
contour engine) that traces a 1.7-million-cell grid in tens of milliseconds and keeps straight and
diagonal runs as single segments; shapely simplifies and offsets; scipy.ndimage labels regions.
Marching squares cuts cell corners by at most sqrt(2)/4 of a cell, so each traced obstacle is
first restored by growing it that much (mitre joins: a trace only turns by 45 or 90 degrees), then
simplified (Douglas-Peucker at ``s``, which keeps a subset of the vertices) and grown by ``s``
again; the outline mirrors this, shrinking. Obstacles with holes are filled: nothing reaches a hole.

Guarantee, in cells, for ``tolerance_cells`` D >= 0.5 and ``s = (D - 0.5) / 2``:

- Every non-free cell lies inside an obstacle or outside the outline (never uncovered).
- Every point of an obstacle lies within D of a cell that counts as an obstacle (not free, or free
  but unreachable), and every point of F farther than D from all non-free cells lies inside the
  outline and outside the obstacles (free space kept), except where the simplified geometry cuts
  free space off: pieces of F joined to the rest only through gaps narrower than about 2 D, and
  pockets closed by an obstacle's growth; a warning gives their area when it is significant.

Why D: the restored trace reaches at most 0.5 beyond the cells (a 45-degree cut across an inside
corner reaches 0.25 into the free cell, the restoring growth 0.354 more along the diagonal, so 0.5
at the free cell's centre; a mitre point lies within 0.5 of its vertex, which is on a cell edge).
Simplifying moves the boundary by at most ``s`` and the last growth adds ``s``; its mitres (limit
1.5) reach at most sqrt(1 + 1.5²) s = 1.8 s from a vertex of the simplified polygon, itself a vertex
of the restored trace. So 0.5 + 2 s = D. The tests check the guarantee numerically on the nav2
maps, on synthetic grids and on random ones.

Polygons over the format's limits (500 vertices per obstacle, 5000 per floor and per outline) are
simplified again at twice the tolerance, up to 8 times it, with a warning; past that the grid is
refused with :class:`OccupancyError`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from contourpy import FillType, contour_generator
from scipy import ndimage
from shapely.geometry import MultiPolygon, Polygon
from shapely.geometry.polygon import orient

from planner_core.map.building import MAX_FLOOR_VERTICES, MAX_OUTLINE_VERTICES, MAX_POLYGON_VERTICES

# How far marching squares through cell centres cuts a cell's corner (a lone cell becomes a diamond).
CORNER_CUT_CELLS = math.sqrt(2) / 4
# Marching squares levels. At a saddle (two cells touching at a corner) the quad's middle value is
# exactly 0.5: obstacles are traced just below it, so that diagonal neighbours join into one
# polygon (a stepped diagonal wall is one obstacle, not a diamond per cell; the trace moves by
# 1e-12 of a cell); the outline at 0.5 itself, where saddles stay apart (it may only shrink).
OBSTACLE_LEVEL = 0.5 - 1e-12
OUTLINE_LEVEL = 0.5
# How far a trace restored by CORNER_CUT_CELLS reaches past the cells it covers.
RESTORED_REACH_CELLS = 0.5
# Mitre joins up to 1.5 times the distance: the 90-degree turns of a trace keep their mitre
# (sqrt(2)), sharper corners of a simplified polygon are clipped there.
MITRE_LIMIT = 1.5
# A polygon over its vertex limit is simplified again at 2, 4 and 8 times the tolerance.
MAX_TOLERANCE_DOUBLINGS = 3
# Free space lost or unreachable is worth a warning from this fraction of the free area on.
SIGNIFICANT_FRACTION = 1e-3

Point = tuple[float, float]


class OccupancyError(ValueError):
    """A grid that cannot become a floor: no free cell, or polygons over the format's limits."""


@dataclass(frozen=True)
class MapFrame:
    """Where the grid lies in the world: cell size [m] and the pose of the lower-left cell's lower-left corner."""

    resolution_m: float
    origin_x_m: float = 0.0
    origin_y_m: float = 0.0
    yaw_rad: float = 0.0

    def to_world(self, points_cells: np.ndarray) -> np.ndarray:
        """Points (n, 2) in cells of the map frame -> world [m]: origin + R(yaw) @ (resolution * p)."""
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        rotation = np.array([[c, -s], [s, c]])
        return (np.asarray(points_cells, dtype=float) * self.resolution_m) @ rotation.T + (self.origin_x_m, self.origin_y_m)

    def bounds(self, width_cells: int, height_cells: int) -> tuple[float, float, float, float]:
        """(x_min, y_min, x_max, y_max) [m] of the map's rectangle as it lies in the world."""
        corners = self.to_world(np.array([[0, 0], [width_cells, 0], [width_cells, height_cells], [0, height_cells]]))
        (x_min, y_min), (x_max, y_max) = corners.min(axis=0), corners.max(axis=0)
        return float(x_min), float(y_min), float(x_max), float(y_max)


@dataclass(frozen=True)
class FloorGeometry:
    """A traced floor in world coordinates [m]: bounds, outline and obstacle polygons (counter-clockwise, not closed)."""

    bounds: tuple[float, float, float, float]
    outline: list[Point]
    obstacles: list[list[Point]]
    warnings: list[str]


def simplify_step_cells(tolerance_cells: float) -> float:
    """The Douglas-Peucker tolerance that keeps the total growth within ``tolerance_cells``."""
    if not math.isfinite(tolerance_cells) or tolerance_cells < RESTORED_REACH_CELLS:
        raise ValueError(f"tolerance_cells must be at least {RESTORED_REACH_CELLS} (the tracing's own reach), not {tolerance_cells}")
    return (tolerance_cells - RESTORED_REACH_CELLS) / 2


def grid_to_floor(not_free: np.ndarray, frame: MapFrame, *, tolerance_cells: float = 1.0) -> FloorGeometry:
    """The outline and obstacles of a grid (``not_free[j, i]``, row 0 at the bottom), conservatively (see the module)."""
    simplify_step_cells(tolerance_cells)
    grid = np.asarray(not_free, dtype=bool)
    if grid.ndim != 2 or grid.size == 0:
        raise OccupancyError(f"the grid must be a non-empty 2-D array, not of shape {grid.shape}")
    warnings: list[str] = []
    reachable = _reachable_free(grid, frame, warnings)
    filled = ndimage.binary_fill_holes(reachable)
    traced_outline = max(_trace(filled, OUTLINE_LEVEL), key=lambda polygon: polygon.area)  # one polygon: Filled is 4-connected
    outline, cut_off_cells2 = _fit_outline(traced_outline, tolerance_cells, frame, warnings)
    obstacles, pocket_cells2 = _fit_obstacles(_trace(filled & ~reachable, OBSTACLE_LEVEL), tolerance_cells, frame, warnings)
    lost_cells2 = cut_off_cells2 + pocket_cells2
    if lost_cells2 > SIGNIFICANT_FRACTION * reachable.sum():
        warnings.append(
            f"{_area_m2(lost_cells2, frame):.2f} m² of free space lie outside the outline or inside obstacles: reached only through "
            f"gaps narrower than about {2 * tolerance_cells:g} cells, or closed in by an obstacle's growth"
        )
    height, width = grid.shape
    return FloorGeometry(
        bounds=frame.bounds(width, height),
        outline=_world_ring(outline, frame),
        obstacles=[_world_ring(obstacle, frame) for obstacle in obstacles],
        warnings=warnings,
    )


def _reachable_free(grid: np.ndarray, frame: MapFrame, warnings: list[str]) -> np.ndarray:
    """The largest 4-connected region of free cells; a warning when the other free cells are many."""
    labels, count = ndimage.label(~grid)
    if count == 0:
        raise OccupancyError("the map has no free cell")
    sizes = np.bincount(labels.ravel())
    sizes[0] = 0
    largest = int(sizes.argmax())
    unreachable_cells = int(sizes.sum() - sizes[largest])
    if unreachable_cells > SIGNIFICANT_FRACTION * sizes.sum():
        warnings.append(
            f"{unreachable_cells} free cells ({_area_m2(unreachable_cells, frame):.2f} m²) in {count - 1} regions are not "
            "connected to the largest free region; they count as obstacles"
        )
    return labels == largest


def _trace(mask: np.ndarray, level: float) -> list[Polygon]:
    """Marching squares through cell centres at ``level`` around the True cells, in cells; exteriors only."""
    height, width = mask.shape
    padded = np.pad(mask, 1).astype(np.float64)
    x_cells = np.arange(-1, width + 1) + 0.5
    y_cells = np.arange(-1, height + 1) + 0.5
    generator = contour_generator(x_cells, y_cells, padded, name="serial", fill_type=FillType.OuterOffset)
    points, offsets = generator.filled(level, 2.0)
    return [Polygon(ring[bounds[0] : bounds[1]]) for ring, bounds in zip(points, offsets)]


def _mitre_buffer(shape: Polygon | MultiPolygon, distance_cells: float) -> Polygon | MultiPolygon:
    return shape.buffer(distance_cells, join_style="mitre", mitre_limit=MITRE_LIMIT)


def _grow(traced: Polygon, tolerance_cells: float) -> Polygon:
    """The traced obstacle restored, simplified and grown back: it covers the traced cells (may have holes)."""
    step = simplify_step_cells(tolerance_cells)
    restored = _mitre_buffer(traced, CORNER_CUT_CELLS)
    return _mitre_buffer(restored.simplify(step), step)


def _shrink(traced: Polygon, tolerance_cells: float) -> list[Polygon]:
    """The traced outline shrunk, simplified and shrunk again: inside the traced cells; its parts, largest first."""
    step = simplify_step_cells(tolerance_cells)
    restored = _mitre_buffer(traced, -CORNER_CUT_CELLS)
    shrunk = _mitre_buffer(restored.simplify(step), -step)
    return sorted(getattr(shrunk, "geoms", [shrunk]), key=lambda part: -part.area) if not shrunk.is_empty else []


def _vertex_count(shape: Polygon) -> int:
    return len(shape.exterior.coords) - 1


def _fit_within(make: Callable[[float], Polygon], tolerance_cells: float, limit: int) -> tuple[Polygon, float] | None:
    """``make(tolerance)`` at the first tolerance of tolerance_cells * 1, 2, 4, 8 with at most ``limit`` vertices."""
    for doubling in range(MAX_TOLERANCE_DOUBLINGS + 1):
        tolerance = tolerance_cells * 2**doubling
        shape = make(tolerance)
        if _vertex_count(shape) <= limit:
            return shape, tolerance
    return None


def _fit_outline(traced: Polygon, tolerance_cells: float, frame: MapFrame, warnings: list[str]) -> tuple[Polygon, float]:
    """The outline within its vertex limit, and the area [cells²] of the free pieces the shrinking cut off."""
    parts: dict[float, list[Polygon]] = {}

    def largest_part(tolerance: float) -> Polygon:
        parts[tolerance] = _shrink(traced, tolerance)
        if not parts[tolerance]:
            raise OccupancyError(f"no free space is left after shrinking by {_cells_text(tolerance, frame)}: the free region is too narrow")
        return parts[tolerance][0]

    fitted = _fit_within(largest_part, tolerance_cells, MAX_OUTLINE_VERTICES)
    if fitted is None:
        raise OccupancyError(
            f"the outline has more than {MAX_OUTLINE_VERTICES} vertices even simplified by "
            f"{_cells_text(tolerance_cells * 2**MAX_TOLERANCE_DOUBLINGS, frame)}"
        )
    outline, tolerance = fitted
    if tolerance > tolerance_cells:
        warnings.append(f"the outline is simplified by {_cells_text(tolerance, frame)} to stay within {MAX_OUTLINE_VERTICES} vertices")
    return outline, sum(part.area for part in parts[tolerance][1:])


def _fit_obstacles(traced: list[Polygon], tolerance_cells: float, frame: MapFrame, warnings: list[str]) -> tuple[list[Polygon], float]:
    """The obstacles, each within its vertex limit and all within the floor's, and the area [cells²] of the holes filled.

    Over the floor's limit, every obstacle is simplified at twice the tolerance, up to 8 times it.
    """
    for doubling in range(MAX_TOLERANCE_DOUBLINGS + 1):
        floor_tolerance = tolerance_cells * 2**doubling
        fitted = [_fit_obstacle(index, shape, floor_tolerance, frame) for index, shape in enumerate(traced, 1)]
        total = sum(_vertex_count(shape) for shape, _ in fitted)
        if total <= MAX_FLOOR_VERTICES:
            break
    else:
        raise OccupancyError(
            f"{len(traced)} obstacles have {total} vertices in all, more than {MAX_FLOOR_VERTICES}, even simplified by "
            f"{_cells_text(floor_tolerance, frame)}: clean the map of specks or use a coarser one"
        )
    if floor_tolerance > tolerance_cells:
        warnings.append(
            f"the obstacles are simplified by {_cells_text(floor_tolerance, frame)} to stay within {MAX_FLOOR_VERTICES} vertices"
        )
    for index, (shape, tolerance) in enumerate(fitted, 1):
        if tolerance > floor_tolerance:
            x_m, y_m = frame.to_world(np.array(shape.centroid.coords))[0]
            warnings.append(
                f"obstacle cells-{index} near ({x_m:.2f}, {y_m:.2f}) is simplified by {_cells_text(tolerance, frame)} "
                f"to stay within {MAX_POLYGON_VERTICES} vertices"
            )
    pockets_cells2 = sum(Polygon(hole).area for shape, _ in fitted for hole in shape.interiors)
    return [Polygon(shape.exterior) for shape, _ in fitted], pockets_cells2


def _fit_obstacle(index: int, traced: Polygon, tolerance_cells: float, frame: MapFrame) -> tuple[Polygon, float]:
    """One grown obstacle within the vertex limit, and the tolerance it took."""
    fitted = _fit_within(lambda tolerance: _grow(traced, tolerance), tolerance_cells, MAX_POLYGON_VERTICES)
    if fitted is None:
        x_m, y_m = frame.to_world(np.array(traced.centroid.coords))[0]
        raise OccupancyError(
            f"obstacle cells-{index} near ({x_m:.2f}, {y_m:.2f}) has more than {MAX_POLYGON_VERTICES} vertices even simplified by "
            f"{_cells_text(tolerance_cells * 2**MAX_TOLERANCE_DOUBLINGS, frame)}"
        )
    return fitted


def _world_ring(shape: Polygon, frame: MapFrame) -> list[Point]:
    """The exterior ring in world coordinates, counter-clockwise in the world, without the closing vertex."""
    ring = np.asarray(orient(Polygon(shape.exterior), sign=1.0).exterior.coords)[:-1]
    world = frame.to_world(ring)
    return [(float(x_m), float(y_m)) for x_m, y_m in world]


def _area_m2(cells2: float, frame: MapFrame) -> float:
    return float(cells2) * frame.resolution_m**2


def _cells_text(tolerance_cells: float, frame: MapFrame) -> str:
    return f"{tolerance_cells:g} cells ({tolerance_cells * frame.resolution_m:.3g} m)"

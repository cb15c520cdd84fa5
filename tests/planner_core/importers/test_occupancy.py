"""Occupancy grids into polygons: the conservative guarantee checked numerically, on synthetic grids.

:func:`assert_conservative` is the independent check (shapely on the cells' own squares, no code
of the importer) that test_ros_maps.py applies to the nav2 maps too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import ndimage

from planner_core.importers.occupancy import FloorGeometry, MapFrame, OccupancyError, grid_to_floor
from planner_core.map.building import MAX_FLOOR_VERTICES, MAX_POLYGON_VERTICES

SHRINK_CELLS = 1e-9


@dataclass(frozen=True)
class Check:
    """What :func:`assert_conservative` saw: cells checked, and free cells cut off from the main free space."""

    not_free_cells: int
    far_free_cells_checked: int
    cut_off_cells: int


def cells_of(points_m: list, resolution_m: float, origin: tuple[float, float, float]) -> np.ndarray:
    """World points [m] -> map-frame cells: R(-yaw) (p - origin) / resolution."""
    x0, y0, yaw = origin
    c, s = math.cos(yaw), math.sin(yaw)
    shifted = np.asarray(points_m, dtype=float) - (x0, y0)
    return shifted @ np.array([[c, -s], [s, c]]) / resolution_m


def not_free_region(not_free: np.ndarray) -> shapely.Geometry:
    """The non-free cells' squares united (row runs), and everything outside the grid, in cells."""
    height, width = not_free.shape
    boxes = []
    for j, row in enumerate(not_free):
        edges = np.diff(np.concatenate([[0], row.astype(np.int8), [0]]))
        boxes += [shapely.box(start, j, end, j + 1) for start, end in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1))]
    outside = shapely.box(-10, -10, width + 10, height + 10).difference(shapely.box(0, 0, width, height))
    return shapely.union_all([*boxes, outside])


def ring_samples(polygon: shapely.Polygon, step_cells: float = 0.05) -> np.ndarray:
    ring = polygon.exterior
    return shapely.get_coordinates(ring.interpolate(np.arange(0, ring.length, step_cells)))


def assert_conservative(
    not_free: np.ndarray,
    geometry_m: tuple[list, list[list]],
    *,
    resolution_m: float,
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0),
    tolerance_cells: float = 1.0,
    free_stride: int = 1,
) -> Check:
    """Check the importer's outline and obstacles (world [m]) against the grid (``not_free[j, i]``, row 0 at the bottom).

    1. Every non-free cell is covered: its square inside the obstacles or outside the outline, exactly
       (shapely areas), and its centre and four corners (shrunk by 1e-9) by point tests.
    2. Obstacles and the outline's boundary lie within ``tolerance_cells`` of a non-free cell (or outside the grid).
    3. Free space kept: every ``free_stride``-th free cell of the largest free region whose centre is
       farther than ``tolerance_cells`` from all non-free cells is inside the outline and outside every
       obstacle, unless it is cut off from the main such region (reported in the result).
    """
    outline_m, obstacles_m = geometry_m
    outline = shapely.Polygon(cells_of(outline_m, resolution_m, origin))
    obstacle_shapes = [shapely.Polygon(cells_of(polygon, resolution_m, origin)) for polygon in obstacles_m]
    assert outline.is_valid and all(shape.is_valid and not shape.interiors for shape in obstacle_shapes)
    obstacles = shapely.union_all(obstacle_shapes)
    region = not_free_region(not_free)
    for shape in (outline, obstacles, region):
        shapely.prepare(shape)

    inside = shapely.box(0, 0, not_free.shape[1], not_free.shape[0])
    uncovered = region.intersection(inside).intersection(outline).difference(obstacles)
    assert uncovered.area <= 1e-9, f"{uncovered.area} cells² of non-free cells are uncovered"
    rows, columns = np.nonzero(not_free)
    for dx, dy in (
        (0.5, 0.5),
        (SHRINK_CELLS, SHRINK_CELLS),
        (1 - SHRINK_CELLS, SHRINK_CELLS),
        (SHRINK_CELLS, 1 - SHRINK_CELLS),
        (1 - SHRINK_CELLS, 1 - SHRINK_CELLS),
    ):
        x, y = columns + dx, rows + dy
        covered = shapely.contains_xy(obstacles, x, y) | ~shapely.contains_xy(outline, x, y)
        assert covered.all(), f"cell points uncovered: {np.c_[x, y][~covered][:5].tolist()}"

    boundary = np.vstack([ring_samples(shape) for shape in [outline, *obstacle_shapes]])
    near = shapely.dwithin(region, shapely.points(boundary), tolerance_cells + 1e-9)
    assert near.all(), f"boundary points farther than {tolerance_cells} cells from any non-free cell: {boundary[~near][:5].tolist()}"

    labels, _ = ndimage.label(~not_free)
    sizes = np.bincount(labels.ravel())
    sizes[0] = 0
    reachable = labels == sizes.argmax()
    far = reachable & far_from(region, not_free, tolerance_cells)
    far_labels, _ = ndimage.label(far, structure=np.ones((3, 3)))
    far_sizes = np.bincount(far_labels.ravel())
    far_sizes[0] = 0
    # No cell far from everything (a crowded grid): nothing to keep. argmax would pick label 0, the rest.
    main = far_labels == far_sizes.argmax() if far_sizes.max() > 0 else np.zeros_like(far)
    rows, columns = np.nonzero(main)
    rows, columns = rows[::free_stride], columns[::free_stride]
    x, y = columns + 0.5, rows + 0.5
    kept = shapely.contains_xy(outline, x, y) & ~shapely.contains_xy(obstacles, x, y)
    assert kept.all(), f"free cells far from obstacles lost: {np.c_[x, y][~kept][:5].tolist()}"
    return Check(not_free_cells=int(not_free.sum()), far_free_cells_checked=len(x), cut_off_cells=int(far.sum() - main.sum()))


def far_from(region: shapely.Geometry, not_free: np.ndarray, distance_cells: float) -> np.ndarray:
    """Which cells' centres lie farther than ``distance_cells`` from ``region`` (the non-free cells and the outside).

    The centre-to-centre distance c to the nearest non-free cell bounds the distance d to its
    squares, c - sqrt(2)/2 <= d <= c - 1/2; shapely decides the cells in between.
    """
    centre_to_centre = ndimage.distance_transform_edt(np.pad(~not_free, 1))[1:-1, 1:-1]
    far = centre_to_centre - math.sqrt(2) / 2 > distance_cells
    rows, columns = np.nonzero(~far & (centre_to_centre - 0.5 > distance_cells))
    far[rows, columns] = ~shapely.dwithin(region, shapely.points(columns + 0.5, rows + 0.5), distance_cells)
    return far


def traced(not_free: np.ndarray, tolerance_cells: float = 1.0, frame: MapFrame | None = None) -> FloorGeometry:
    return grid_to_floor(not_free, frame or MapFrame(resolution_m=1.0), tolerance_cells=tolerance_cells)


def check(not_free: np.ndarray, tolerance_cells: float = 1.0) -> tuple[FloorGeometry, Check]:
    geometry = traced(not_free, tolerance_cells)
    return geometry, assert_conservative(
        not_free, (geometry.outline, geometry.obstacles), resolution_m=1.0, tolerance_cells=tolerance_cells
    )


def open_grid(width: int = 30, height: int = 20) -> np.ndarray:
    return np.zeros((height, width), dtype=bool)


def test_a_lone_occupied_cell_is_one_small_obstacle_covering_it():
    grid = open_grid()
    grid[7, 11] = True
    geometry, seen = check(grid)
    assert len(geometry.obstacles) == 1 and len(geometry.obstacles[0]) <= 8
    obstacle = shapely.Polygon(geometry.obstacles[0])
    assert obstacle.contains(shapely.box(11, 7, 12, 8))
    assert seen.far_free_cells_checked > 400 and seen.cut_off_cells == 0
    # The outline follows the grid's edge, shrunk by less than a cell.
    assert shapely.Polygon(geometry.outline).contains(shapely.box(1, 1, 29, 19))
    assert geometry.bounds == (0.0, 0.0, 30.0, 20.0)


def test_an_l_shaped_wall_and_a_diagonal_are_covered_with_few_vertices():
    grid = open_grid(40, 40)
    grid[5:30, 8] = True
    grid[5, 8:25] = True
    for k in range(15):
        grid[10 + k, 15 + k] = True
    geometry, _ = check(grid)
    assert len(geometry.obstacles) == 2
    assert sum(map(len, geometry.obstacles)) < 40


def test_diagonal_neighbours_saddles_and_a_checkerboard_are_covered():
    grid = open_grid(24, 24)
    grid[4:12:2, 4:12:2] = True
    grid[5:12:2, 5:12:2] = True
    grid[15, 15] = grid[16, 16] = grid[15, 17] = True
    check(grid)


def test_a_free_island_inside_an_obstacle_is_covered_with_a_warning():
    grid = open_grid(40, 40)
    grid[10:30, 10:30] = True
    grid[13:27, 13:27] = False  # unreachable: counts as an obstacle
    geometry, _ = check(grid)
    assert len(geometry.obstacles) == 1 and shapely.Polygon(geometry.obstacles[0]).contains(shapely.box(10, 10, 30, 30))
    assert any("196 free cells" in warning and "not connected" in warning for warning in geometry.warnings)


def test_only_the_largest_free_region_is_the_outline():
    grid = open_grid(40, 20)
    grid[:, 25] = True  # a wall cutting off the right part
    geometry, _ = check(grid)
    outline = shapely.Polygon(geometry.outline)
    assert outline.bounds[2] < 25 and outline.contains(shapely.box(1, 1, 24, 19))
    assert geometry.obstacles == []


def test_a_pinched_off_room_is_left_out_with_a_warning():
    grid = open_grid(40, 20)
    grid[:, 20] = True
    grid[10, 20] = False  # a one-cell gap: too narrow to keep after shrinking
    geometry, seen = check(grid)
    assert seen.cut_off_cells > 200
    assert any("free space lie outside the outline" in warning for warning in geometry.warnings)


def test_a_world_frame_moves_and_turns_the_polygons():
    grid = open_grid(20, 10)
    grid[2, 3] = True
    frame = MapFrame(resolution_m=0.05, origin_x_m=2.0, origin_y_m=-1.0, yaw_rad=math.pi / 2)
    geometry = traced(grid, frame=frame)
    # Cell (3, 2) covers [0.15, 0.2] x [0.1, 0.15] in the map frame; turned a quarter, then moved.
    centre = (2.0 - 0.125, -1.0 + 0.175)
    assert shapely.Polygon(geometry.obstacles[0]).contains(shapely.Point(centre))
    assert geometry.bounds == pytest.approx((2.0 - 0.5, -1.0, 2.0, 0.0))
    assert_conservative(grid, (geometry.outline, geometry.obstacles), resolution_m=0.05, origin=(2.0, -1.0, math.pi / 2))


def test_a_larger_tolerance_keeps_its_own_bound_with_fewer_vertices():
    rng = np.random.default_rng(7)
    grid = open_grid(80, 60)
    grid[20:40, 10:70] = rng.random((20, 60)) < 0.9  # a rough block
    counts = {}
    for tolerance_cells in (0.5, 1.0, 3.0):
        geometry, _ = check(grid, tolerance_cells)
        counts[tolerance_cells] = sum(map(len, geometry.obstacles)) + len(geometry.outline)
    assert counts[0.5] > counts[1.0] > counts[3.0]


def test_an_obstacle_over_the_vertex_limit_is_simplified_further_with_a_warning():
    rng = np.random.default_rng(3)
    grid = open_grid(1200, 40)
    grid[15:25, 10:1190] = True
    grid[25, 10:1190] = rng.random(1180) < 0.5  # a ragged edge: one bump a few cells
    geometry = traced(grid)
    assert all(len(polygon) <= MAX_POLYGON_VERTICES for polygon in geometry.obstacles)
    (warning,) = [warning for warning in geometry.warnings if "to stay within 500 vertices" in warning]
    tolerance_cells = float(warning.split("simplified by ")[1].split(" cells")[0])
    assert tolerance_cells in (2.0, 4.0, 8.0)
    assert_conservative(grid, (geometry.outline, geometry.obstacles), resolution_m=1.0, tolerance_cells=tolerance_cells)


def test_too_many_specks_for_one_floor_are_refused():
    grid = open_grid(200, 100)
    grid[2:98:3, 2:198:3] = True  # about 2000 lone cells: at least 4 vertices each
    with pytest.raises(OccupancyError, match=f"more than {MAX_FLOOR_VERTICES}"):
        traced(grid)


def test_a_grid_without_free_space_is_refused():
    with pytest.raises(OccupancyError, match="no free cell"):
        traced(np.ones((5, 5), dtype=bool))
    single = np.ones((5, 5), dtype=bool)
    single[2, 2] = False
    with pytest.raises(OccupancyError, match="too narrow"):
        traced(single)


def test_a_tolerance_below_the_tracings_own_reach_is_refused():
    with pytest.raises(ValueError, match="at least 0.5"):
        traced(open_grid(), tolerance_cells=0.4)


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    density=st.floats(0.02, 0.3),
    tolerance_cells=st.sampled_from([0.5, 1.0, 1.7]),
)
def test_random_grids_are_covered_conservatively(seed: int, density: float, tolerance_cells: float):
    rng = np.random.default_rng(seed)
    grid = rng.random((30, 36)) < density
    grid[10:14, 12:20] |= rng.random((4, 8)) < 0.8
    try:
        geometry = traced(grid, tolerance_cells)
    except OccupancyError as error:
        assert "too narrow" in str(error)
        return
    assert_conservative(grid, (geometry.outline, geometry.obstacles), resolution_m=1.0, tolerance_cells=tolerance_cells)

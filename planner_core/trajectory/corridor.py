"""Relevant obstacles near the chosen path (paper, Sec. III-B, "Obstacle Constraint Calculation").

The paper bounds the circles of radius ``r_i`` around the safe path's GVD nodes by a box and tests
each obstacle's bounding box against it (``C_h``, ``C_v``), then calls the obstacles that pass
*unnecessary*. That is the opposite of the intent (they are the ones the trajectory can reach), so
we keep the obstacles meeting the box and drop the others. Departure: the trajectory is not confined
to the circles, so the box is grown by ``pad_m`` (it may swing wide in a turn). Walls are not
obstacles here: the OCP keeps the point inside the free box with plain bounds.
"""

from __future__ import annotations

import numpy as np

from planner_core.map.geometry import ConvexSet, polygon_edges, segment_distances

DEFAULT_PAD_M = 0.5
Box = tuple[float, float, float, float]


def path_clearance_m(path_xy: np.ndarray, inflated_parts: list[np.ndarray], free_box: Box) -> np.ndarray:
    """The r_i of the path nodes: distance to the nearest inflated part or free-box wall, 0 inside one.

    The same quantity as :meth:`FloorMap.clearance`, from plain arrays so that a worker process
    holding only a floor task can compute it.
    """
    path_xy = np.atleast_2d(np.asarray(path_xy, dtype=float))
    x_min, y_min, x_max, y_max = free_box
    walls = np.column_stack([path_xy[:, 0] - x_min, x_max - path_xy[:, 0], path_xy[:, 1] - y_min, y_max - path_xy[:, 1]])
    distance = np.maximum(walls.min(axis=1), 0.0)
    if inflated_parts:
        parts = [np.asarray(part, dtype=float) for part in inflated_parts]
        starts, ends = polygon_edges(parts)
        distance = np.minimum(distance, segment_distances(path_xy, starts, ends).min(axis=1))
        distance[ConvexSet(parts).inside(path_xy).any(axis=1)] = 0.0
    return distance


def corridor_box(path_xy: np.ndarray, radii_m: np.ndarray, pad_m: float = DEFAULT_PAD_M) -> Box:
    """Bounding box (x_min, y_min, x_max, y_max) of the circles of radius r_i + pad_m around the path nodes."""
    path_xy = np.atleast_2d(np.asarray(path_xy, dtype=float))
    radii_m = np.asarray(radii_m, dtype=float) + pad_m
    return (
        float(np.min(path_xy[:, 0] - radii_m)),
        float(np.min(path_xy[:, 1] - radii_m)),
        float(np.max(path_xy[:, 0] + radii_m)),
        float(np.max(path_xy[:, 1] + radii_m)),
    )


def relevant_parts(vertices_list: list[np.ndarray], box: Box) -> list[int]:
    """Indices of the convex parts whose bounding box meets ``box`` (the paper's C_h and C_v, kept)."""
    x_min, y_min, x_max, y_max = box
    kept = []
    for index, vertices in enumerate(vertices_list):
        vertices = np.asarray(vertices, dtype=float)
        meets_horizontally = vertices[:, 0].min() <= x_max and vertices[:, 0].max() >= x_min
        meets_vertically = vertices[:, 1].min() <= y_max and vertices[:, 1].max() >= y_min
        if meets_horizontally and meets_vertically:
            kept.append(index)
    return kept

"""Why two poses of a floor are not joined: the narrowest passage of the widest way between them.

A leg is refused when the floor grown for the vehicle (``floor_map.inflation_radius_m``) leaves
its ends in separate free regions. That alone does not tell a caller what to change. Here the
floor's raw GVD (obstacles not grown) is searched for the way whose narrowest point is the widest
(a bottleneck path: the largest clearance at which both ends stay connected, by bisection over the
GVD nodes' clearances with scipy's connected components); that point is where the vehicle's
grown body does not pass.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components, dijkstra

from planner_core.map.building import Floor
from planner_core.map.floor_map import prepare_floor
from planner_core.map.gvd import floor_gvd
from planner_core.selection.search import connect_point


@dataclass(frozen=True)
class Passage:
    """The narrowest point of the widest way between two points: its width [m] (twice the GVD's clearance) and where it is."""

    width_m: float
    x_m: float
    y_m: float


def narrowest_passage(floor: Floor, a: tuple[float, float], b: tuple[float, float]) -> Passage | None:
    """The narrowest point of the widest way from ``a`` to ``b`` on the raw floor; None when no way joins them at all."""
    floor_map = prepare_floor(floor, 0.0)
    gvd = floor_gvd(floor_map)
    links = [connect_point(gvd, floor_map, np.asarray(point, dtype=float)) for point in (a, b)]
    if not links[0] or not links[1] or len(gvd.edges) == 0:
        return None
    ends = [np.array([node for node, _ in terminal]) for terminal in links]
    count = len(gvd.positions)
    clearance = gvd.clearance_m

    def wide(threshold_m: float) -> tuple[np.ndarray, np.ndarray]:
        """Which nodes have at least this clearance, and the GVD edges between two of them."""
        keep = clearance >= threshold_m
        return keep, gvd.edges[keep[gvd.edges[:, 0]] & keep[gvd.edges[:, 1]]]

    def joined(threshold_m: float) -> bool:
        """Whether the ends meet through GVD nodes of at least this clearance."""
        keep, edges = wide(threshold_m)
        graph = coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(count, count))
        labels = connected_components(graph, directed=False)[1]
        first = set(labels[ends[0][keep[ends[0]]]].tolist())
        return bool(first & set(labels[ends[1][keep[ends[1]]]].tolist()))

    levels = np.unique(clearance)
    if not joined(float(levels[0])):
        return None
    low, high = 0, len(levels) - 1  # joined at levels[low]; find the largest such index
    while low < high:
        middle = (low + high + 1) // 2
        low, high = (middle, high) if joined(float(levels[middle])) else (low, middle - 1)
    threshold_m = float(levels[low])
    # Where it narrows: the tightest node on the shortest way through nodes of at least that clearance.
    keep, edges = wide(threshold_m)
    lengths = np.maximum(np.linalg.norm(gvd.positions[edges[:, 0]] - gvd.positions[edges[:, 1]], axis=1), 1e-12)
    graph = coo_matrix((lengths, (edges[:, 0], edges[:, 1])), shape=(count, count)).tocsr()
    sources = ends[0][keep[ends[0]]]
    distances, predecessors, _ = dijkstra(graph, directed=False, indices=sources, return_predecessors=True, min_only=True)
    targets = ends[1][keep[ends[1]]]
    node = int(targets[np.argmin(distances[targets])])
    tightest = node
    while predecessors[node] >= 0:
        node = int(predecessors[node])
        tightest = node if clearance[node] < clearance[tightest] else tightest
    x_m, y_m = gvd.positions[tightest]
    return Passage(2.0 * float(clearance[tightest]), float(x_m), float(y_m))

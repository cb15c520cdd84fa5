"""Shortest paths on a floor's GVD between poses (paper, Algorithm 1, ``AstarFind``).

A point is joined to the GVD by straight collision-free segments to every visible node among
its ``LINK_CANDIDATES`` nearest (further ones only when none of those is visible), so a path
leaves and reaches its poses exactly and the search picks the best way onto the graph.

Where we depart from the paper: it runs A* once per (pose, exit) pair. A leg table needs every
path from one terminal to several, so we run one Dijkstra search (scipy's compiled csgraph) per
source terminal instead. The paths are the same shortest paths A* finds; there are fewer
searches, and the cached GVD is never copied or changed, which keeps queries safe under
concurrent requests.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from planner_core.errors import NoPathError
from planner_core.floor_map import FloorMap
from planner_core.geometry import polyline_length_m
from planner_core.gvd import Gvd

LINK_CANDIDATES = 12
# A target this close to the source is the source: its path is the two points, without the GVD.
COINCIDENT_M = 1e-9


@dataclass(frozen=True)
class GvdPath:
    """A polyline from one point to another through GVD nodes; ``node_ids`` index the GVD."""

    points: np.ndarray
    node_ids: tuple[int, ...]
    node_clearance_m: np.ndarray
    length_m: float


def connect_point(gvd: Gvd, floor_map: FloorMap, point: np.ndarray) -> list[tuple[int, float]]:
    """The near GVD nodes reachable from ``point`` by a free segment, with their distances [m]."""
    distances = np.linalg.norm(gvd.positions - point, axis=1)
    order = np.argsort(distances, kind="stable")
    for batch_start in range(0, len(order), LINK_CANDIDATES):
        batch = order[batch_start : batch_start + LINK_CANDIDATES]
        starts = np.repeat(point[None, :], len(batch), axis=0)
        visible = batch[floor_map.segments_free(starts, gvd.positions[batch])]
        if len(visible):
            return [(int(node), float(distances[node])) for node in visible]
    return []


def shortest_paths(
    gvd: Gvd,
    source: tuple[float, float],
    source_links: list[tuple[int, float]],
    targets: list[tuple[float, float]],
    target_links: list[list[tuple[int, float]]],
) -> list[GvdPath | str]:
    """The shortest GVD path from ``source`` to each target, or the reason there is none.

    The links are :func:`connect_point`'s, passed in so that callers can reuse a terminal's. The
    reasons do not name the level: floors with the same layout share searches.
    """
    if not source_links:
        return [f"({source[0]}, {source[1]}) cannot reach the GVD"] * len(targets)
    node_count = len(gvd.positions)
    # Directed: GVD edges both ways, links only out of the source and into a target, so no
    # path can pass through another pose.
    rows = [gvd.edges[:, 0], gvd.edges[:, 1]]
    cols = [gvd.edges[:, 1], gvd.edges[:, 0]]
    weights = [gvd.edge_length_m, gvd.edge_length_m]
    for offset, links in enumerate([source_links, *target_links]):
        if links:
            nodes, lengths = zip(*links)
            terminal = np.full(len(nodes), node_count + offset)
            rows.append(terminal if offset == 0 else np.array(nodes))
            cols.append(np.array(nodes) if offset == 0 else terminal)
            # A zero weight would read as "no edge" in a sparse matrix; a pose on a node is 1e-12 m away.
            weights.append(np.maximum(np.array(lengths), 1e-12))
    size = node_count + 1 + len(targets)
    graph = coo_matrix((np.concatenate(weights), (np.concatenate(rows), np.concatenate(cols))), shape=(size, size))
    distances, predecessors = dijkstra(graph.tocsr(), directed=True, indices=node_count, return_predecessors=True)

    source_point = np.asarray(source, dtype=float)
    results: list[GvdPath | str] = []
    for offset, (target, links) in enumerate(zip(targets, target_links), start=1):
        terminal = node_count + offset
        target_point = np.asarray(target, dtype=float)
        if np.linalg.norm(target_point - source_point) <= COINCIDENT_M:
            # Already there (e.g. a start on the stop it leaves by): nothing to drive, no GVD node.
            results.append(GvdPath(np.vstack([source_point, target_point]), (), np.zeros(0), 0.0))
        elif not links:
            results.append(f"({target[0]}, {target[1]}) cannot reach the GVD")
        elif not np.isfinite(distances[terminal]):
            results.append(
                f"no path from ({source[0]}, {source[1]}) to ({target[0]}, {target[1]}): "
                "they lie in separate free regions"
            )
        else:
            nodes = []
            node = predecessors[terminal]
            while node != node_count:
                nodes.append(int(node))
                node = predecessors[node]
            nodes.reverse()
            points = np.vstack([source_point, gvd.positions[nodes], target_point])
            results.append(GvdPath(points, tuple(nodes), gvd.clearance_m[nodes], polyline_length_m(points)))
    return results


def find_path(gvd: Gvd, floor_map: FloorMap, start: tuple[float, float], goal: tuple[float, float]) -> GvdPath:
    """The shortest GVD path between two points; :class:`NoPathError` when there is none."""
    links = [connect_point(gvd, floor_map, np.asarray(point, dtype=float)) for point in (start, goal)]
    (result,) = shortest_paths(gvd, start, links[0], [goal], [links[1]])
    if isinstance(result, str):
        raise NoPathError(f"level {floor_map.level}: {result}", subject=f"level {floor_map.level}")
    return result

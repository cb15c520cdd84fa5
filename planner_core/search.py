"""A* on a floor's GVD between two points (paper, Algorithm 1, ``AstarFind``).

A point is joined to the GVD by straight collision-free segments to every visible node among
its ``LINK_CANDIDATES`` nearest (further ones only when none of those is visible), so the path
leaves and reaches the poses exactly and A* picks the best way onto the graph. The search runs over
the cached GVD graph with the two points as virtual nodes: the shared graph is never copied or
changed, which keeps a query cheap and safe under concurrent requests.
"""

from __future__ import annotations

import heapq
import itertools
import math
from dataclasses import dataclass

import numpy as np

from planner_core.errors import NoPathError
from planner_core.floor_map import FloorMap
from planner_core.gvd import Gvd

LINK_CANDIDATES = 64
_START, _GOAL = -1, -2


@dataclass(frozen=True)
class GvdPath:
    """A polyline from one point to another through GVD nodes; ``node_ids`` index the GVD."""

    points: np.ndarray
    node_ids: tuple[int, ...]
    node_clearance_m: np.ndarray
    length_m: float

    def reversed(self) -> GvdPath:
        """The same path travelled the other way."""
        return GvdPath(self.points[::-1].copy(), self.node_ids[::-1], self.node_clearance_m[::-1].copy(), self.length_m)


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


def find_path(gvd: Gvd, floor_map: FloorMap, start: tuple[float, float], goal: tuple[float, float]) -> GvdPath:
    """The shortest GVD path between two points; :class:`NoPathError` when there is none."""
    start_point, goal_point = np.asarray(start, dtype=float), np.asarray(goal, dtype=float)
    start_links = connect_point(gvd, floor_map, start_point)
    if not start_links:
        raise NoPathError(f"({start[0]}, {start[1]}) on level {floor_map.level} cannot reach the GVD", subject="start")
    goal_links = connect_point(gvd, floor_map, goal_point)
    if not goal_links:
        raise NoPathError(f"({goal[0]}, {goal[1]}) on level {floor_map.level} cannot reach the GVD", subject="goal")
    node_ids = _astar(gvd, start_links, dict(goal_links), goal_point)
    if node_ids is None:
        raise NoPathError(
            f"no path on level {floor_map.level} from ({start[0]}, {start[1]}) to ({goal[0]}, {goal[1]}): "
            "they lie in separate free regions",
            subject=f"level {floor_map.level}",
        )
    points = np.vstack([start_point, gvd.positions[list(node_ids)], goal_point])
    length_m = float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())
    return GvdPath(points, tuple(node_ids), gvd.clearance_m[list(node_ids)], length_m)


def _astar(
    gvd: Gvd, start_links: list[tuple[int, float]], goal_links: dict[int, float], goal_point: np.ndarray
) -> tuple[int, ...] | None:
    """A* from a virtual start node to a virtual goal node; returns the GVD nodes in between."""
    adjacency = gvd.graph.adj
    positions = gvd.positions

    def heuristic(node: int) -> float:
        return math.dist(positions[node], goal_point)

    tie = itertools.count()
    best_cost: dict[int, float] = {}
    parent: dict[int, int] = {}
    frontier: list[tuple[float, int, float, int, int]] = []
    for node, distance in start_links:
        if distance < best_cost.get(node, math.inf):
            best_cost[node] = distance
            parent[node] = _START
            heapq.heappush(frontier, (distance + heuristic(node), next(tie), distance, node, _START))
    closed: set[int] = set()
    best_goal_cost, best_goal_node = math.inf, None
    while frontier:
        estimate, _, cost, node, _ = heapq.heappop(frontier)
        if estimate >= best_goal_cost:
            break
        if node in closed:
            continue
        closed.add(node)
        if node in goal_links and cost + goal_links[node] < best_goal_cost:
            best_goal_cost, best_goal_node = cost + goal_links[node], node
        for neighbour, edge in adjacency[node].items():
            new_cost = cost + edge["length_m"]
            if new_cost < best_cost.get(neighbour, math.inf):
                best_cost[neighbour] = new_cost
                parent[neighbour] = node
                heapq.heappush(frontier, (new_cost + heuristic(neighbour), next(tie), new_cost, neighbour, node))
    if best_goal_node is None:
        return None
    path = [best_goal_node]
    while parent[path[-1]] != _START:
        path.append(parent[path[-1]])
    return tuple(reversed(path))

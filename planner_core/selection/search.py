"""Shortest paths on a floor's GVD between poses (paper, Algorithm 1, ``AstarFind``).

A point is joined to the GVD by straight collision-free segments to every visible node among its
``LINK_CANDIDATES`` nearest (further ones only when none is visible), so a path leaves and reaches
its poses exactly. Departure: the paper runs A* once per (pose, exit) pair; a leg table needs every
path from one terminal to several, so we run one Dijkstra (scipy csgraph) per source terminal: the
same shortest paths, fewer searches, and the cached GVD is never changed (safe under concurrency).
Beyond the paper: :func:`aligned_path`, the shortest path that leaves and reaches the poses along
their headings, the last resort of :mod:`planner_core.trajectory.hierarchical` for a goal the
shortest path reaches facing the wrong way; it searches a trimmed copy of the arrays.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from planner_core.errors import NoPathError
from planner_core.map.floor_map import FloorMap
from planner_core.map.geometry import polyline_length_m, segment_distances
from planner_core.map.gvd import Gvd

LINK_CANDIDATES = 12
# A target this close to the source is the source: its path is the two points, without the GVD.
COINCIDENT_M = 1e-9
# aligned_path: an end is misaligned when the path's direction over its first ALIGN_PROBE_M is
# more than ALIGN_MAX_GAP_RAD off the pose's heading; the aligned path links such an end only to
# GVD nodes within ALIGN_CONE_RAD of the heading.
ALIGN_PROBE_M = 1.0
ALIGN_MAX_GAP_RAD = math.pi / 2
ALIGN_CONE_RAD = math.pi / 4
ALIGN_CUT_MAX_M = 1.0


@dataclass(frozen=True)
class GvdPath:
    """A polyline from one point to another through GVD nodes; ``node_ids`` index the GVD."""

    points: np.ndarray
    node_ids: tuple[int, ...]
    node_clearance_m: np.ndarray
    length_m: float


# Why a leg between two poses linked to the GVD has no path (selection.legs adds the passage too narrow).
SEPARATE_REGIONS = "they lie in separate free regions"


def connect_point(
    gvd: Gvd,
    floor_map: FloorMap,
    point: np.ndarray,
    allowed: np.ndarray | None = None,
    keep_out: list[tuple[np.ndarray, float]] | None = None,
) -> list[tuple[int, float]]:
    """The near GVD nodes reachable from ``point`` by a free segment, with their distances [m]:
    the nearest batch of ``LINK_CANDIDATES`` that has any. Only ``allowed`` nodes (a mask; all by
    default) and segments passing no nearer than its radius to each ``keep_out`` centre count."""
    distances = np.linalg.norm(gvd.positions - point, axis=1)
    candidates = np.arange(len(distances)) if allowed is None else np.flatnonzero(allowed)
    order = candidates[np.argsort(distances[candidates], kind="stable")]
    for batch_start in range(0, len(order), LINK_CANDIDATES):
        batch = order[batch_start : batch_start + LINK_CANDIDATES]
        starts = np.repeat(point[None, :], len(batch), axis=0)
        usable = floor_map.segments_free(starts, gvd.positions[batch])
        for centre, radius_m in keep_out or []:
            usable &= segment_distances(centre[None, :], starts, gvd.positions[batch])[0] >= radius_m
        if usable.any():
            return [(int(node), float(distances[node])) for node in batch[usable]]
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
            results.append(f"no path from ({source[0]}, {source[1]}) to ({target[0]}, {target[1]}): {SEPARATE_REGIONS}")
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


def _pose_direction(heading_rad: float) -> np.ndarray:
    """The unit vector of a heading."""
    return np.array([math.cos(heading_rad), math.sin(heading_rad)])


def _end_direction(points: np.ndarray) -> np.ndarray | None:
    """The unit direction from ``points[0]`` to the path's point ``ALIGN_PROBE_M`` along it (its end if shorter)."""
    steps = np.linalg.norm(np.diff(points, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(steps)])
    if arc[-1] <= COINCIDENT_M:
        return None
    probe = min(ALIGN_PROBE_M, float(arc[-1]))
    target = np.array([np.interp(probe, arc, points[:, 0]), np.interp(probe, arc, points[:, 1])])
    offset = target - points[0]
    return offset / np.linalg.norm(offset)


def misaligned_ends(path_xy: np.ndarray, start_heading_rad: float | None, goal_heading_rad: float | None) -> tuple[bool, bool]:
    """Whether the path leaves the start, and reaches the goal, more than ``ALIGN_MAX_GAP_RAD`` off
    the pose's heading (driven forward); an end without a heading is never misaligned."""
    path_xy = np.asarray(path_xy, dtype=float)
    flags = []
    for points, heading_rad, sign in ((path_xy, start_heading_rad, 1.0), (path_xy[::-1], goal_heading_rad, -1.0)):
        direction = _end_direction(points)
        if heading_rad is None or direction is None:
            flags.append(False)
            continue
        flags.append(bool(sign * float(direction @ _pose_direction(heading_rad)) < math.cos(ALIGN_MAX_GAP_RAD)))
    return flags[0], flags[1]


def aligned_path(
    gvd: Gvd,
    floor_map: FloorMap,
    start: tuple[float, float],
    start_heading_rad: float | None,
    goal: tuple[float, float],
    goal_heading_rad: float | None,
    path_xy: np.ndarray,
) -> GvdPath | None:
    """The shortest GVD path that leaves the start and reaches the goal along their headings, when
    ``path_xy`` (the shortest path) does not at one end; None when it does at both or no such path exists.

    A goal facing away from the shortest path's arrival (an aisle entered from the other end, a
    dock) is met only by backing in, which a slow steering rate or a tight corridor may forbid:
    then the way round, entering the aisle from its far end, is the one to drive. Both ends with
    a heading are held to it (the way round may turn the other end too); when that leaves no
    path (a start facing a wall, to be left in reverse), only a misaligned goal is, else only a
    misaligned start.
    """
    start_off, goal_off = misaligned_ends(path_xy, start_heading_rad, goal_heading_rad)
    if not (start_off or goal_off):
        return None
    with_heading = (start_heading_rad is not None, goal_heading_rad is not None)
    for held in dict.fromkeys([with_heading, (False, goal_off), (start_off, False)]):
        if not any(held):
            continue
        result = _path_held_to_headings(gvd, floor_map, (start, start_heading_rad), (goal, goal_heading_rad), held)
        if result is not None:
            return result
    return None


def _path_held_to_headings(
    gvd: Gvd,
    floor_map: FloorMap,
    start: tuple[tuple[float, float], float | None],
    goal: tuple[tuple[float, float], float | None],
    held: tuple[bool, bool],
) -> GvdPath | None:
    """The shortest GVD path whose held ends leave (start) or reach (goal) along the pose's heading.

    Each held pose gets a disc cut out of the GVD: its radius is the nearest node's distance plus
    that node's clearance (which spans the passage through the pose), at most ``ALIGN_CUT_MAX_M``.
    No node inside a disc, no edge and no link through one is used but the pose's own links out of
    its disc, so the path cannot pass through a held pose. A held pose is linked only to nodes
    within ``ALIGN_CONE_RAD`` of its heading: ahead of the start, behind the goal.
    """
    points = [np.asarray(start[0], dtype=float), np.asarray(goal[0], dtype=float)]
    removed = np.zeros(len(gvd.positions), dtype=bool)
    cuts: list[tuple[np.ndarray, float] | None] = []
    for point, (_, heading_rad), is_held in zip(points, (start, goal), held):
        if not is_held or heading_rad is None:
            cuts.append(None)
            continue
        distances = np.linalg.norm(gvd.positions - point, axis=1)
        nearest = int(np.argmin(distances))
        radius_m = min(float(distances[nearest] + gvd.clearance_m[nearest]), ALIGN_CUT_MAX_M)
        removed |= distances < radius_m
        cuts.append((point, radius_m))
    links = []
    for index, (point, (_, heading_rad), sign) in enumerate(zip(points, (start, goal), (1.0, -1.0))):
        allowed = ~removed
        if cuts[index] is not None:
            offsets = gvd.positions - point
            allowed &= offsets @ (sign * _pose_direction(heading_rad)) >= math.cos(ALIGN_CONE_RAD) * np.linalg.norm(offsets, axis=1)
        other = cuts[1 - index]
        links.append(connect_point(gvd, floor_map, point, allowed, [] if other is None else [other]))
    keep = ~(removed[gvd.edges[:, 0]] | removed[gvd.edges[:, 1]])
    for cut in cuts:
        if cut is not None:
            centre, radius_m = cut
            keep &= segment_distances(centre[None, :], gvd.positions[gvd.edges[:, 0]], gvd.positions[gvd.edges[:, 1]])[0] >= radius_m
    trimmed = replace(gvd, edges=gvd.edges[keep], edge_length_m=gvd.edge_length_m[keep])
    (result,) = shortest_paths(trimmed, start[0], links[0], [goal[0]], [links[1]])
    return None if isinstance(result, str) else result

"""Generalized Voronoi diagram of a floor (paper, Sec. III-A, the sets T_ij, TT_ij and F_ij).

For the point robot of the inflated map (:mod:`planner_core.map.floor_map`), the objects are the
inflated convex parts clipped to the free box and the box's four walls (an empty room still has a
GVD). Their boundaries are sampled at ``resolution_m`` (samples inside another object dropped, the
rest sorted so obstacle order does not matter) and the ordinary Voronoi diagram of the samples
(scipy/Qhull) approximates the GVD: ridges between samples of different objects are pieces of some
F_ij. Nodes carry their exact clearance ``r_i``; nodes below ``min_clearance_m`` and edges leaving
free space are pruned, and degree-2 chains are thinned to about one node per ``node_spacing_m``
(the dense chain only adds cost). The sampling bounds the equidistance error by about
``resolution_m``. GVDs are cached by the floor's content hash, the inflation radius and the resolution.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from dataclasses import dataclass
from functools import cached_property

import networkx as nx
import numpy as np
from scipy.spatial import QhullError, Voronoi

from planner_core.errors import InvalidBuildingError
from planner_core.map.floor_map import FloorMap
from planner_core.map.geometry import ConvexSet, sample_ring

DEFAULT_RESOLUTION_M = 0.1
DEFAULT_MIN_CLEARANCE_M = 0.01
DEFAULT_NODE_SPACING_M = 0.25
MAX_BOUNDARY_SAMPLES = 200_000
_CACHE_SIZE = 512


@dataclass(frozen=True)
class Gvd:
    """A floor's GVD: a networkx graph whose node ``i`` sits at ``positions[i]`` with clearance ``clearance_m[i]``.

    The searches use the arrays; ``graph`` is built from them on first use (networkx is the
    slowest part of the construction and most callers never need it): edges carry
    ``length_m``, nodes ``xy`` and ``clearance_m``.
    """

    positions: np.ndarray
    clearance_m: np.ndarray
    edges: np.ndarray
    edge_length_m: np.ndarray
    resolution_m: float

    @cached_property
    def graph(self) -> nx.Graph:
        """The GVD as a networkx graph."""
        graph = nx.Graph()
        graph.add_nodes_from(
            (index, {"xy": (float(x), float(y)), "clearance_m": float(r)})
            for index, ((x, y), r) in enumerate(zip(self.positions, self.clearance_m))
        )
        graph.add_edges_from((int(a), int(b), {"length_m": float(length)}) for (a, b), length in zip(self.edges, self.edge_length_m))
        return graph


def build_gvd(
    floor_map: FloorMap,
    resolution_m: float = DEFAULT_RESOLUTION_M,
    min_clearance_m: float = DEFAULT_MIN_CLEARANCE_M,
    node_spacing_m: float = DEFAULT_NODE_SPACING_M,
) -> Gvd:
    """Compute the GVD of one floor from its sampled object boundaries (see the module docstring)."""
    _check_sample_budget(floor_map, resolution_m)
    samples, labels = _boundary_samples(floor_map, resolution_m)
    try:
        voronoi = Voronoi(samples)
    except QhullError as error:
        raise InvalidBuildingError(
            f"level {floor_map.level}: its free space is too thin or too small for a GVD", subject=f"level {floor_map.level}"
        ) from error
    ridge_points = voronoi.ridge_points
    ridge_vertices = np.asarray(voronoi.ridge_vertices)  # in the plane every ridge has two vertices (-1: at infinity)
    keep = (labels[ridge_points[:, 0]] != labels[ridge_points[:, 1]]) & np.all(ridge_vertices >= 0, axis=1)
    ridge_vertices = ridge_vertices[keep]

    used = np.unique(ridge_vertices)
    clearance = np.zeros(len(voronoi.vertices))
    clearance[used] = floor_map.clearance(voronoi.vertices[used])
    good_node = clearance >= min_clearance_m
    ridge_vertices = ridge_vertices[good_node[ridge_vertices[:, 0]] & good_node[ridge_vertices[:, 1]]]
    starts, ends = voronoi.vertices[ridge_vertices[:, 0]], voronoi.vertices[ridge_vertices[:, 1]]
    free = floor_map.segments_free(starts, ends)
    ridge_vertices = ridge_vertices[free]

    node_ids, edges = np.unique(ridge_vertices, return_inverse=True)
    positions = voronoi.vertices[node_ids]
    kept, edges = _thin_chains(positions, edges.reshape(-1, 2), floor_map, node_spacing_m)
    positions = positions[kept]
    node_clearance = clearance[node_ids][kept]
    lengths = np.linalg.norm(positions[edges[:, 0]] - positions[edges[:, 1]], axis=1)

    return Gvd(positions, node_clearance, edges, lengths, resolution_m)


def _check_sample_budget(floor_map: FloorMap, resolution_m: float) -> None:
    """Refuse floors whose boundaries would need more than ``MAX_BOUNDARY_SAMPLES`` samples.

    A floor given in millimetres by mistake (12000 x 8000) would otherwise take minutes and
    gigabytes before answering.
    """
    x_min, y_min, x_max, y_max = floor_map.free_box
    perimeter_m = 2.0 * ((x_max - x_min) + (y_max - y_min))
    for part in floor_map.clipped_inflated_parts:
        perimeter_m += float(np.linalg.norm(np.diff(np.vstack([part.vertices, part.vertices[:1]]), axis=0), axis=1).sum())
    estimate = perimeter_m / resolution_m
    if not np.isfinite(estimate) or estimate > MAX_BOUNDARY_SAMPLES:
        raise InvalidBuildingError(
            f"level {floor_map.level}: walls and obstacles are {perimeter_m:.4g} m long in all, too large for a GVD "
            f"at {resolution_m} m resolution (at most {MAX_BOUNDARY_SAMPLES * resolution_m:.0f} m); are the units metres?",
            subject=f"level {floor_map.level}",
        )


def _thin_chains(positions: np.ndarray, edges: np.ndarray, floor_map: FloorMap, spacing_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Keep junctions, ends and one node per ``spacing_m`` along each chain of degree-2 nodes.

    Returns the kept node indices and the edges between them (renumbered). A chord that would
    leave free space keeps the chain's nodes between its ends instead.
    """
    node_count = len(positions)
    neighbours: list[list[tuple[int, int]]] = [[] for _ in range(node_count)]  # (node, edge id)
    for edge_id, (a, b) in enumerate(edges.tolist()):
        neighbours[a].append((b, edge_id))
        neighbours[b].append((a, edge_id))
    is_key = [len(n) != 2 for n in neighbours]
    seen = bytearray(len(edges))
    chains: list[list[int]] = []

    def walk(start: int, first: int, edge_id: int) -> list[int]:
        seen[edge_id] = 1
        chain = [start, first]
        while not is_key[chain[-1]] and chain[-1] != start:
            (n0, e0), (n1, e1) = neighbours[chain[-1]]
            following, edge = (n1, e1) if seen[e0] else (n0, e0)
            seen[edge] = 1
            chain.append(following)
        return chain

    for start in (node for node in range(node_count) if is_key[node]):
        for first, edge_id in neighbours[start]:
            if not seen[edge_id]:
                chains.append(walk(start, first, edge_id))
    for edge_id in range(len(edges)):  # what is left are pure cycles
        if not seen[edge_id]:
            start, first = edges[edge_id]
            chains.append(walk(int(start), int(first), edge_id))

    chords: list[tuple[int, int]] = []
    pieces: list[list[int]] = []
    for chain in chains:
        step_m = np.linalg.norm(np.diff(positions[chain], axis=0), axis=1)
        arc_m = np.concatenate([[0.0], np.cumsum(step_m)])
        marks = np.floor(arc_m / spacing_m)
        keep = [0] + [i for i in range(1, len(chain) - 1) if marks[i] != marks[i - 1]] + [len(chain) - 1]
        for i, j in zip(keep[:-1], keep[1:]):
            chords.append((chain[i], chain[j]))
            pieces.append(chain[i : j + 1])
    chord_array = np.array(chords, dtype=int).reshape(-1, 2)
    free = floor_map.segments_free(positions[chord_array[:, 0]], positions[chord_array[:, 1]])
    kept_edges = [chord for chord, ok in zip(chords, free) if ok and chord[0] != chord[1]]
    for piece, ok in zip(pieces, free):
        if not ok:
            kept_edges.extend(zip(piece[:-1], piece[1:]))
    kept_nodes, renumbered = np.unique(np.array(kept_edges, dtype=int).reshape(-1, 2), return_inverse=True)
    return kept_nodes, renumbered.reshape(-1, 2)


def _boundary_samples(floor_map: FloorMap, resolution_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Sorted boundary samples of every object with the object's label (parts 0.., walls -1..-4)."""
    parts = [part.vertices for part in floor_map.clipped_inflated_parts]
    x_min, y_min, x_max, y_max = floor_map.free_box
    corners = np.array([[x_min, y_min], [x_max, y_min], [x_max, y_max], [x_min, y_max]])
    chunks: list[np.ndarray] = []
    chunk_labels: list[np.ndarray] = []
    for wall in range(4):
        wall_samples = sample_ring(np.array([corners[wall], corners[(wall + 1) % 4]]), resolution_m, closed=False)
        chunks.append(wall_samples)
        chunk_labels.append(np.full(len(wall_samples), -1 - wall))
    for index, part in enumerate(parts):
        part_samples = sample_ring(part, resolution_m)
        chunks.append(part_samples)
        chunk_labels.append(np.full(len(part_samples), index))
    samples = np.vstack(chunks)
    labels = np.concatenate(chunk_labels)

    parts_set = ConvexSet(parts)
    # Walls lose the samples an obstacle covers or touches; parts lose those strictly inside another.
    covered = parts_set.inside_any(samples, margin_m=-1e-9)  # inside or on some part
    inside_sample, inside_part = parts_set.inside_pairs(samples, margin_m=1e-9)
    inside_other = np.zeros(len(samples), dtype=bool)
    inside_other[inside_sample[labels[inside_sample] != inside_part]] = True
    on_free_boundary = ~np.where(labels < 0, covered, inside_other)
    samples, labels = samples[on_free_boundary], labels[on_free_boundary]

    rounded = np.round(samples, 9)
    order = np.lexsort((labels, rounded[:, 1], rounded[:, 0]))
    rounded, labels = rounded[order], labels[order]
    repeated = np.zeros(len(rounded), dtype=bool)
    repeated[1:] = np.all(rounded[1:] == rounded[:-1], axis=1)  # touching parts share boundary points
    return rounded[~repeated], labels[~repeated]


_cache: OrderedDict[tuple[str, float, float, float], Gvd] = OrderedDict()
_cache_lock = threading.Lock()


def floor_gvd(
    floor_map: FloorMap,
    resolution_m: float = DEFAULT_RESOLUTION_M,
    min_clearance_m: float = DEFAULT_MIN_CLEARANCE_M,
) -> Gvd:
    """The floor's GVD, computed once per (content hash, inflation radius, resolution) and cached."""
    key = (floor_map.content_hash, floor_map.inflation_radius_m, resolution_m, min_clearance_m)
    with _cache_lock:
        if key in _cache:
            _cache.move_to_end(key)
            return _cache[key]
    gvd = build_gvd(floor_map, resolution_m, min_clearance_m)
    with _cache_lock:
        _cache[key] = gvd
        while len(_cache) > _CACHE_SIZE:
            _cache.popitem(last=False)
    return gvd


def clear_gvd_cache() -> None:
    """Forget every cached GVD (benchmarks use it to time cold starts)."""
    with _cache_lock:
        _cache.clear()

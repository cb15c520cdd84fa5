"""Generalized Voronoi diagram of a floor (paper, Sec. III-A, the sets T_ij, TT_ij and F_ij).

Construction, for the point robot of the inflated map (:mod:`planner_core.floor_map`):

1. The objects are the inflated convex parts clipped to the free box, and the free box's four
   walls, each its own object (a room with no obstacles still has a GVD: the walls' bisectors).
2. Each object's boundary is sampled at ``resolution_m``; samples that lie inside another object
   are not on the free-space boundary and are dropped. Samples are sorted before use, so the
   result does not depend on the order of the obstacles.
3. The ordinary Voronoi diagram of the samples (scipy/Qhull) approximates the GVD: a Voronoi
   ridge between samples of *different* objects is a piece of some F_ij; ridges between samples
   of one object are artefacts of the sampling and are dropped.
4. Ridge endpoints become nodes carrying their true clearance ``r_i`` (exact distance to the
   inflated obstacles and walls, not the distance to the samples). Nodes below
   ``min_clearance_m`` and edges whose segment is not in free space are pruned.

The equidistance error is of the order of the sampling: a node is equidistant from its two
nearest objects to within ``resolution_m``. GVDs are cached by the floor's content hash, the
inflation radius and the resolution.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from dataclasses import dataclass

import networkx as nx
import numpy as np
from scipy.spatial import Voronoi

from planner_core.floor_map import FloorMap
from planner_core.geometry import points_in_convex, sample_ring

DEFAULT_RESOLUTION_M = 0.1
DEFAULT_MIN_CLEARANCE_M = 0.01
_CACHE_SIZE = 512


@dataclass(frozen=True)
class Gvd:
    """A floor's GVD: a networkx graph whose node ``i`` sits at ``positions[i]`` with clearance ``clearance_m[i]``.

    Edges carry ``length_m``. Node attributes ``xy`` and ``clearance_m``, and the edge arrays
    ``edges``/``edge_length_m``, repeat the graph as arrays for the vectorised searches.
    """

    graph: nx.Graph
    positions: np.ndarray
    clearance_m: np.ndarray
    edges: np.ndarray
    edge_length_m: np.ndarray
    resolution_m: float


def build_gvd(
    floor_map: FloorMap,
    resolution_m: float = DEFAULT_RESOLUTION_M,
    min_clearance_m: float = DEFAULT_MIN_CLEARANCE_M,
) -> Gvd:
    """Compute the GVD of one floor from its sampled object boundaries (see the module docstring)."""
    samples, labels = _boundary_samples(floor_map, resolution_m)
    voronoi = Voronoi(samples)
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
    edges = edges.reshape(-1, 2)
    positions = voronoi.vertices[node_ids]
    node_clearance = clearance[node_ids]
    lengths = np.linalg.norm(positions[edges[:, 0]] - positions[edges[:, 1]], axis=1)

    graph = nx.Graph()
    graph.add_nodes_from(
        (index, {"xy": (float(x), float(y)), "clearance_m": float(r)})
        for index, ((x, y), r) in enumerate(zip(positions, node_clearance))
    )
    graph.add_edges_from((int(a), int(b), {"length_m": float(length)}) for (a, b), length in zip(edges, lengths))
    return Gvd(graph, positions, node_clearance, edges, lengths, resolution_m)


def _boundary_samples(floor_map: FloorMap, resolution_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Sorted boundary samples of every object with the object's label (parts 0.., walls -1..-4)."""
    parts = [part.vertices for part in floor_map.clipped_inflated_parts()]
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

    on_free_boundary = np.ones(len(samples), dtype=bool)
    for index, part in enumerate(parts):
        # Walls lose the samples an obstacle covers or touches; parts lose those strictly inside another.
        inside = points_in_convex(samples, part, margin_m=-1e-9) & (labels < 0)
        inside |= points_in_convex(samples, part, margin_m=1e-9) & (labels >= 0) & (labels != index)
        on_free_boundary &= ~inside
    samples, labels = samples[on_free_boundary], labels[on_free_boundary]

    rounded = np.round(samples, 9)
    order = np.lexsort((labels, rounded[:, 1], rounded[:, 0]))
    rounded, labels = rounded[order], labels[order]
    _, first = np.unique(rounded, axis=0, return_index=True)
    first.sort()
    return rounded[first], labels[first]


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

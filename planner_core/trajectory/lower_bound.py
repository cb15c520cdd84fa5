"""A certified lower bound on a floor's minimum time ``t_f`` (issue 5, item 4; paper Eq. 8's ``J``).

``T_lb = T_1D(L_min)``: the least time to drive, from rest to rest under the speed, acceleration
and jerk limits, the shortest length ``L_min`` the rear-axle midpoint can travel. That point (Eq. 1)
moves at exactly ``|v|``, and a collision-free footprint keeps it ``rho = min(rear_overhang,
width / 2, wheelbase + front_overhang)`` from the raw obstacles and walls, so ``L_min`` is the
visibility-graph shortest path (Dijkstra) among the obstacles grown by ``rho``; their chorded
corners and the ``1e-6 m`` edge tolerance can only shorten it (straight-line distance if an end is
inside a grown obstacle or the graph is disconnected). ``T_1D`` inverts ``D_env(T)``, the farthest
any admissible ``|v(t)|`` can go in ``T``: it is bounded pointwise by the time-optimal S-curve from
either end, and equals :func:`s_curve_min_time_s` for distances ``>= V t_acc``.

Departures: Table I has no jerk bound, so the profile's ``jerk_max_m_s3`` is used; the bound
ignores the steering-rate limit and headings, so ``J* / T_lb`` is well above 1 on twisty floors.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np
import shapely
from scipy.optimize import brentq
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra
from shapely.geometry import LineString, Point, Polygon, box

from planner_core.tasks import FloorTask
from planner_core.vehicle import VehicleProfile

logger = logging.getLogger(__name__)

EDGE_TEST_SHRINK_M = 1e-6
ARC_SEGMENTS_PER_QUARTER = 4


@dataclass(frozen=True)
class LowerBound:
    """The certified bound of one floor and how it was obtained."""

    time_s: float
    path_length_m: float
    growth_m: float
    path: list[tuple[float, float]]
    is_straight_line_fallback: bool


def growth_radius_m(vehicle: VehicleProfile) -> float:
    """Smallest distance [m] from the rear-axle midpoint to the footprint's edge."""
    return min(vehicle.rear_overhang_m, 0.5 * vehicle.width_m, vehicle.wheelbase_m + vehicle.front_overhang_m)


# 1-D minimum time -----------------------------------------------------------------------------


def _acceleration_phase(v_max_m_s: float, a_max_m_s2: float, jerk_max_m_s3: float) -> tuple[float, float, float]:
    """Jerk-phase duration, peak acceleration reached and total duration of the rest-to-V S-curve."""
    if v_max_m_s * jerk_max_m_s3 >= a_max_m_s2**2:
        jerk_time_s = a_max_m_s2 / jerk_max_m_s3
        return jerk_time_s, a_max_m_s2, v_max_m_s / a_max_m_s2 + jerk_time_s
    jerk_time_s = math.sqrt(v_max_m_s / jerk_max_m_s3)
    return jerk_time_s, jerk_max_m_s3 * jerk_time_s, 2.0 * jerk_time_s


def s_curve_min_time_s(distance_m: float, v_max_m_s: float, a_max_m_s2: float, jerk_max_m_s3: float) -> float:
    """Exact minimum time [s] to move ``distance_m`` forward from rest to rest (jerk-limited S-curve)."""
    if distance_m <= 0:
        return 0.0
    _, _, acceleration_time_s = _acceleration_phase(v_max_m_s, a_max_m_s2, jerk_max_m_s3)
    if distance_m >= v_max_m_s * acceleration_time_s:
        return acceleration_time_s + distance_m / v_max_m_s
    # No cruise: the peak speed v_p solves distance = v_p * (time to reach v_p).
    a, j = a_max_m_s2, jerk_max_m_s3
    if distance_m >= 2.0 * a**3 / j**2:
        peak_m_s = 0.5 * a * (-a / j + math.sqrt((a / j) ** 2 + 4.0 * distance_m / a))
        return 2.0 * (peak_m_s / a + a / j)
    peak_m_s = (0.5 * distance_m * math.sqrt(j)) ** (2.0 / 3.0)
    return 4.0 * math.sqrt(peak_m_s / j)


def _distance_under_acceleration_m(time_s: float, v_max_m_s: float, a_max_m_s2: float, jerk_max_m_s3: float) -> float:
    """Integral over [0, time_s] of F, the rest-to-V S-curve speed (F = V after it ends)."""
    jerk_time_s, peak_m_s2, total_s = _acceleration_phase(v_max_m_s, a_max_m_s2, jerk_max_m_s3)
    j = jerk_max_m_s3
    hold_end_s = total_s - jerk_time_s
    v_at_jerk_end = 0.5 * j * jerk_time_s**2
    v_at_hold_end = v_at_jerk_end + peak_m_s2 * (hold_end_s - jerk_time_s)

    def phase_one(t: float) -> float:
        return j * t**3 / 6.0

    def phase_two(t: float) -> float:
        dt = t - jerk_time_s
        return phase_one(jerk_time_s) + v_at_jerk_end * dt + 0.5 * peak_m_s2 * dt**2

    def phase_three(t: float) -> float:
        dt = t - hold_end_s
        return phase_two(hold_end_s) + v_at_hold_end * dt + 0.5 * peak_m_s2 * dt**2 - j * dt**3 / 6.0

    if time_s <= jerk_time_s:
        return phase_one(time_s)
    if time_s <= hold_end_s:
        return phase_two(time_s)
    if time_s <= total_s:
        return phase_three(time_s)
    return phase_three(total_s) + v_max_m_s * (time_s - total_s)


def envelope_distance_m(time_s: float, v_max_m_s: float, a_max_m_s2: float, jerk_max_m_s3: float) -> float:
    """D_env(T): the farthest any admissible rest-to-rest motion of duration T can travel [m]."""
    _, _, acceleration_time_s = _acceleration_phase(v_max_m_s, a_max_m_s2, jerk_max_m_s3)
    if time_s >= 2.0 * acceleration_time_s:
        return v_max_m_s * (time_s - acceleration_time_s)
    return 2.0 * _distance_under_acceleration_m(0.5 * time_s, v_max_m_s, a_max_m_s2, jerk_max_m_s3)


def min_time_s(distance_m: float, v_max_m_s: float, a_max_m_s2: float, jerk_max_m_s3: float) -> float:
    """Certified minimum time [s] to travel ``distance_m`` (reversals allowed): the inverse of D_env."""
    if distance_m <= 0:
        return 0.0
    _, _, acceleration_time_s = _acceleration_phase(v_max_m_s, a_max_m_s2, jerk_max_m_s3)
    if distance_m >= v_max_m_s * acceleration_time_s:
        return acceleration_time_s + distance_m / v_max_m_s
    return brentq(
        lambda t: envelope_distance_m(t, v_max_m_s, a_max_m_s2, jerk_max_m_s3) - distance_m,
        0.0,
        2.0 * acceleration_time_s,
        xtol=1e-12,
    )


# Shortest path of the reference point ---------------------------------------------------------


def shortest_path(
    bounds: tuple[float, float, float, float],
    raw_parts: list[np.ndarray],
    start_xy: tuple[float, float],
    goal_xy: tuple[float, float],
    growth_m: float,
) -> tuple[float, list[tuple[float, float]], bool]:
    """Length [m] and vertices of the shortest path avoiding raw parts grown by ``growth_m``; fallback flag."""
    straight_m = math.dist(start_xy, goal_xy)
    fallback = (straight_m, [tuple(start_xy), tuple(goal_xy)], True)
    x_min, y_min, x_max, y_max = bounds
    grown = shapely.union_all([Polygon(part).buffer(growth_m, quad_segs=ARC_SEGMENTS_PER_QUARTER) for part in raw_parts if len(part) >= 3])
    test_obstacles = grown.buffer(-EDGE_TEST_SHRINK_M, quad_segs=ARC_SEGMENTS_PER_QUARTER)
    test_box = box(
        x_min + growth_m - EDGE_TEST_SHRINK_M,
        y_min + growth_m - EDGE_TEST_SHRINK_M,
        x_max - growth_m + EDGE_TEST_SHRINK_M,
        y_max - growth_m + EDGE_TEST_SHRINK_M,
    )
    free = test_box.difference(test_obstacles)
    shapely.prepare(free)
    if not (free.covers(Point(start_xy)) and free.covers(Point(goal_xy))):
        logger.info("lower bound: start or goal inside a grown obstacle; straight-line distance used")
        return fallback
    if free.covers(LineString([start_xy, goal_xy])):
        return straight_m, [tuple(start_xy), tuple(goal_xy)], False
    corners = np.array(
        [
            xy
            for polygon in getattr(grown, "geoms", [grown])
            if not polygon.is_empty
            for ring in (polygon.exterior, *polygon.interiors)
            for xy in ring.coords[:-1]
        ],
        dtype=float,
    ).reshape(-1, 2)
    if len(corners):
        corners = corners[shapely.covers(free, shapely.points(corners))]
    nodes = np.vstack([np.asarray([start_xy, goal_xy], dtype=float), corners])
    first, second = np.triu_indices(len(nodes), k=1)
    lines = shapely.linestrings(np.stack([nodes[first], nodes[second]], axis=1))
    visible = shapely.covers(free, lines)
    first, second = first[visible], second[visible]
    weights = np.linalg.norm(nodes[first] - nodes[second], axis=1)
    graph = csr_matrix((weights, (first, second)), shape=(len(nodes), len(nodes)))
    distances, predecessors = dijkstra(graph, directed=False, indices=0, return_predecessors=True)
    if not math.isfinite(distances[1]):
        logger.info("lower bound: goal not reachable in the grown map; straight-line distance used")
        return fallback
    path, node = [], 1
    while node >= 0:
        path.append(tuple(nodes[node]))
        node = predecessors[node]
    return float(distances[1]), path[::-1], False


def floor_lower_bound(task: FloorTask | dict) -> LowerBound:
    """The certified lower bound on ``t_f`` of one floor task (see the module docstring)."""
    task_model = task if isinstance(task, FloorTask) else FloorTask.model_validate(task)
    vehicle = task_model.vehicle
    growth_m = growth_radius_m(vehicle)
    length_m, path, is_fallback = shortest_path(
        task_model.bounds,
        [np.asarray(part, dtype=float) for part in task_model.raw_parts],
        (task_model.start.x, task_model.start.y),
        (task_model.goal.x, task_model.goal.y),
        growth_m,
    )
    speed_limit_m_s = max(vehicle.v_max_m_s, -vehicle.v_min_m_s)
    time_s = min_time_s(length_m, speed_limit_m_s, vehicle.a_max_m_s2, vehicle.jerk_max_m_s3)
    return LowerBound(time_s=time_s, path_length_m=length_m, growth_m=growth_m, path=path, is_straight_line_fallback=is_fallback)


def lower_bound_s(task: FloorTask | dict) -> float:
    """Certified lower bound [s] on the minimum ``t_f`` of a floor task."""
    return floor_lower_bound(task).time_s

"""A mission result as a VDA 5050 order (release 2.1.0): nodes, edges, one map per floor, NURBS paths.

Choices (the standard leaves them to the integrator):

- **One order for the whole mission.** Each floor contributes its start node, a node at every
  change of travel direction (a cusp: VDA 5050 edges have one orientation each) and its end node,
  all on the floor's map (``mapId``: the floor's name, else ``level-N``). Nodes and edges are
  numbered by ``sequenceId`` as the standard does, 0, 1, 2, ... alternating node and edge.
- **The lift ride** is the node action ``liftRide`` (blocking ``HARD``) on the node at the
  connector's stop of the floor left, with the connector, the levels and the target ``mapId`` as
  parameters, then an edge without a trajectory to the connector's stop on the floor reached (a
  change of ``mapId`` between the two ends). VDA 5050 2.1 has no standard lift action, so the type
  is ours; a vehicle that rides lifts otherwise can map it.
- **Each drive edge's ``trajectory``** is a NURBS (all weights 1: a clamped B-spline of degree 3)
  fitted to the planned positions with scipy's smoothing splines, with the smoothing lowered
  until the curve stays within ``tolerance_m`` (default 5 cm) of the planned path both ways,
  checked on dense samples; its knots run over [0, 1] as the standard asks. ``maxSpeed`` is the
  planned top speed on the edge, ``orientation`` 0 (forwards) or pi (backwards) along the tangent.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Any

import numpy as np
import shapely
from scipy.interpolate import BSpline, splprep
from shapely.geometry import LineString

from planner_core.tasks import FloorResult, MissionResult, Ride

# FITPACK warns when a small smoothing cannot be met ("s too small"); the deviation check below
# judges every fit, so the warning says nothing here. (A filter, not catch_warnings: requests fit
# curves in several threads at once, and catch_warnings is not thread-safe.)
warnings.filterwarnings("ignore", message=r"\s*The maximal number of iterations", category=RuntimeWarning, module="scipy.interpolate")

VDA5050_VERSION = "2.1.0"
DEFAULT_TOLERANCE_M = 0.05
NURBS_DEGREE = 3
# Stretches of travel shorter than this [m] are not edges of their own (a reversal of millimetres).
MIN_EDGE_M = 0.01
# Fewer distinct positions than this on an edge: the polyline (degree 1).
_MIN_SPLINE_POINTS = NURBS_DEGREE + 1
# Smoothing tries, each with an eighth of the last one's smoothing, before the exact polyline.
_SMOOTHING_STEPS = 6


@dataclass(frozen=True)
class Nurbs:
    """A NURBS as VDA 5050 writes it: degree, knots in [0, 1] (control points + degree + 1 of them), control points (weight 1)."""

    degree: int
    knots: list[float]
    control_points: list[tuple[float, float]]

    def as_vda5050(self) -> dict[str, Any]:
        return {
            "degree": self.degree,
            "knotVector": self.knots,
            "controlPoints": [{"x": x, "y": y, "weight": 1.0} for x, y in self.control_points],
        }

    def evaluate(self, u: np.ndarray) -> np.ndarray:
        """Points of the curve at parameters ``u`` in [0, 1] (scipy's B-spline: all weights are 1)."""
        return BSpline(np.asarray(self.knots), np.asarray(self.control_points), self.degree)(np.clip(u, 0.0, 1.0))


def fit_nurbs(points: np.ndarray, tolerance_m: float = DEFAULT_TOLERANCE_M) -> Nurbs:
    """A clamped B-spline from ``points[0]`` to ``points[-1]`` (shape (n, 2)) within ``tolerance_m`` of their polyline, both ways.

    Cubic smoothing splines (scipy's FITPACK) with less and less smoothing; if none keeps within the
    tolerance (sharp zig-zags make even the interpolating cubic overshoot), the polyline itself as
    a NURBS of degree 1, which is exact.
    """
    points = _distinct(np.asarray(points, dtype=float))
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    if len(points) < _MIN_SPLINE_POINTS:
        return _polyline(points, arc)
    u = arc / arc[-1]
    path = LineString(points)
    smoothing = len(points) * (tolerance_m / 3.0) ** 2
    for _ in range(_SMOOTHING_STEPS):
        (knots, coefficients, degree), _ = splprep(points.T, u=u, k=NURBS_DEGREE, s=smoothing)
        count = len(knots) - degree - 1
        control = np.column_stack([coefficients[0][:count], coefficients[1][:count]])
        control[0], control[-1] = points[0], points[-1]  # a clamped curve starts and ends at its end control points: the nodes
        curve = Nurbs(degree, [float(k) for k in knots], [(float(x), float(y)) for x, y in control])
        if _deviation_m(curve, path, points) <= tolerance_m:
            return curve
        smoothing /= 8.0
    return _polyline(points, arc)


def _polyline(points: np.ndarray, arc: np.ndarray) -> Nurbs:
    """The polyline through ``points`` as a NURBS of degree 1: knots 0, then each point's arc-length fraction, then 1."""
    if len(points) == 1 or arc[-1] <= 0:
        points, arc = np.vstack([points[0], points[-1]]), np.array([0.0, 1.0])
    fractions = [float(f) for f in arc / arc[-1]]
    return Nurbs(1, [0.0, *fractions, 1.0], [(float(x), float(y)) for x, y in points])


def _distinct(points: np.ndarray) -> np.ndarray:
    """The points without consecutive repeats (a spline's parameter must increase)."""
    keep = np.concatenate([[True], np.linalg.norm(np.diff(points, axis=0), axis=1) > 1e-9])
    return points[keep]


def _deviation_m(curve: Nurbs, path: LineString, points: np.ndarray) -> float:
    """The larger of: the farthest a dense sample of the curve lies from the path, and the farthest a path point lies from the curve."""
    samples = curve.evaluate(np.linspace(0.0, 1.0, max(400, 16 * len(points))))
    away = float(np.max(shapely.distance(path, shapely.points(samples))))
    back = float(np.max(shapely.distance(LineString(samples), shapely.points(points))))
    return max(away, back)


def _wrapped(theta_rad: float) -> float:
    """An angle in [-pi, pi] (VDA 5050 node orientations)."""
    return math.atan2(math.sin(theta_rad), math.cos(theta_rad))


def _segments(floor: FloorResult, v_max_m_s: float) -> list[tuple[int, int, bool]]:
    """The floor's drive split where the direction of travel changes: (first node, last node, reversing).

    A sample moves when ``|v|`` exceeds a thousandth of the speed limit (solver noise round a stop
    is not a reversal); the cusp is the slowest sample between the two directions, and a stretch
    shorter than :data:`MIN_EDGE_M` joins its neighbour.
    """
    trajectory = floor.trajectory
    assert trajectory is not None
    v = np.asarray(trajectory.v, dtype=float)
    xy = np.column_stack([trajectory.x, trajectory.y])
    moving = np.flatnonzero(np.abs(v) > 1e-3 * v_max_m_s)
    if moving.size == 0:
        return [(0, len(v) - 1, False)]
    cuts, directions = [0], [bool(v[moving[0]] < 0)]
    for before, after in zip(moving[:-1], moving[1:]):
        if bool(v[after] < 0) != directions[-1]:
            cuts.append(int(before + np.argmin(np.abs(v[before : after + 1]))))
            directions.append(bool(v[after] < 0))
    cuts.append(len(v) - 1)
    segments = [(first, last, reversing) for first, last, reversing in zip(cuts[:-1], cuts[1:], directions)]
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))])
    merged: list[tuple[int, int, bool]] = []
    for first, last, reversing in segments:
        if merged and arc[last] - arc[first] < MIN_EDGE_M:
            merged[-1] = (merged[-1][0], last, merged[-1][2])
        elif merged and arc[merged[-1][1]] - arc[merged[-1][0]] < MIN_EDGE_M:
            merged[-1] = (merged[-1][0], last, reversing)
        else:
            merged.append((first, last, reversing))
    return merged


def vda5050_order(
    result: MissionResult,
    *,
    order_id: str,
    manufacturer: str,
    serial_number: str,
    map_ids: list[str | None] | None = None,
    header_id: int = 0,
    timestamp: datetime | None = None,
    tolerance_m: float = DEFAULT_TOLERANCE_M,
) -> dict[str, Any]:
    """The result as one VDA 5050 2.1.0 order (see the module); every floor must have its trajectory."""
    refused = [
        f"level {floor.level} " + (floor.status if floor.trajectory is not None else "without trajectory")
        for floor in result.floors
        if floor.status != "optimal" or floor.trajectory is None
    ]
    if refused:
        raise ValueError(f"only optimal, verified floors are exported: {', '.join(refused)}")
    if len(result.rides) != len(result.floors) - 1:
        raise ValueError("the result has no rides between its floors (planned before rides were recorded); plan it again")
    map_ids = _unique_map_ids(map_ids, result)
    builder = _OrderBuilder(tolerance_m, result.vehicle.v_max_m_s, order_id)
    for index, floor in enumerate(result.floors):
        ride = result.rides[index] if index < len(result.rides) else None
        next_map = map_ids[index + 1] if ride is not None else None
        builder.add_floor(floor, map_ids[index], ride, next_map)
    return {
        "headerId": header_id,
        "timestamp": (timestamp or datetime.now(UTC)).isoformat(timespec="milliseconds").replace("+00:00", "Z"),
        "version": VDA5050_VERSION,
        "manufacturer": manufacturer,
        "serialNumber": serial_number,
        "orderId": order_id,
        "orderUpdateId": 0,
        "nodes": builder.nodes,
        "edges": builder.edges,
    }


def _unique_map_ids(map_ids: list[str | None] | None, result: MissionResult) -> list[str]:
    """The floors' map ids: the names given, else (and where two floors share one) ``level-N``."""
    names = list(map_ids) if map_ids is not None else [None] * len(result.floors)
    repeated = {name for name in names if name is not None and names.count(name) > 1}
    return [name if name is not None and name not in repeated else f"level-{floor.level}" for name, floor in zip(names, result.floors)]


class _OrderBuilder:
    """Nodes and edges in travel order, numbered by ``sequenceId``: node 0, edge 1, node 2, ... (an edge before the node it reaches)."""

    def __init__(self, tolerance_m: float, v_max_m_s: float, order_id: str) -> None:
        self.tolerance_m = tolerance_m
        self.v_max_m_s = v_max_m_s
        self.order_id = order_id
        self.nodes: list[dict[str, Any]] = []
        self.edges: list[dict[str, Any]] = []
        self.ride_from: tuple[str, str] | None = None  # (node id, description) of a ride still to arrive

    def _sequence(self) -> int:
        return len(self.nodes) + len(self.edges)

    def _node(self, node_id: str, x: float, y: float, theta: float, map_id: str, actions: list[dict[str, Any]] | None = None) -> None:
        self.nodes.append(
            {
                "nodeId": node_id,
                "sequenceId": self._sequence(),
                "released": True,
                "nodePosition": {"x": x, "y": y, "theta": _wrapped(theta), "mapId": map_id},
                "actions": actions or [],
            }
        )

    def _edge(self, start: str, end: str, **fields: Any) -> None:
        edge = {
            "edgeId": f"edge-{self._sequence()}",
            "sequenceId": self._sequence(),
            "released": True,
            "startNodeId": start,
            "endNodeId": end,
        }
        self.edges.append(edge | fields | {"actions": []})

    def add_floor(self, floor: FloorResult, map_id: str, ride: Ride | None, next_map_id: str | None) -> None:
        """The floor's start node (reached by the pending ride's edge, if any), its drive edges and their end nodes."""
        trajectory = floor.trajectory
        assert trajectory is not None
        x, y, theta, v = (np.asarray(values, dtype=float) for values in (trajectory.x, trajectory.y, trajectory.theta, trajectory.v))
        previous = f"level-{floor.level}-start"
        if self.ride_from is not None:
            self._edge(self.ride_from[0], previous, edgeDescription=self.ride_from[1])
            self.ride_from = None
        self._node(previous, float(x[0]), float(y[0]), float(theta[0]), map_id)
        segments = _segments(floor, self.v_max_m_s)
        for number, (first, last, reversing) in enumerate(segments, start=1):
            final = number == len(segments)
            node_id = f"level-{floor.level}-end" if final else f"level-{floor.level}-cusp-{number}"
            points = np.column_stack([x[first : last + 1], y[first : last + 1]])
            self._edge(
                previous,
                node_id,
                maxSpeed=float(np.max(np.abs(v[first : last + 1]))),
                orientation=math.pi if reversing else 0.0,
                orientationType="TANGENTIAL",
                length=float(np.sum(np.linalg.norm(np.diff(points, axis=0), axis=1))),
                trajectory=fit_nurbs(points, self.tolerance_m).as_vda5050(),
            )
            actions = _ride_action(ride, next_map_id, self.order_id) if final and ride is not None else None
            self._node(node_id, float(x[last]), float(y[last]), float(theta[last]), map_id, actions)
            previous = node_id
        if ride is not None:
            self.ride_from = (previous, f"lift ride on {ride.connector} from level {ride.from_level} to level {ride.to_level}")


def _ride_action(ride: Ride, next_map_id: str | None, order_id: str) -> list[dict[str, Any]]:
    """The ``liftRide`` node action (ours: VDA 5050 2.1 has no lift action) at the stop the vehicle leaves from."""
    parameters = {
        "connector": ride.connector,
        "fromLevel": ride.from_level,
        "toLevel": ride.to_level,
        "toMapId": next_map_id,
        "durationS": ride.duration_s,
    }
    return [
        {
            "actionType": "liftRide",
            "actionId": f"{order_id}-ride-{ride.connector}-{ride.from_level}-{ride.to_level}",
            "actionDescription": f"ride {ride.connector} from level {ride.from_level} to level {ride.to_level}",
            "blockingType": "HARD",
            "actionParameters": [{"key": key, "value": value} for key, value in parameters.items()],
        }
    ]

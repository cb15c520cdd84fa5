"""OMPL peer: sampling-based Reeds-Shepp planning, then the fastest rest-to-rest speed profile.

The planner a practitioner would reach for instead of the paper's OCP (issue 5, item 5): OMPL's
``ReedsSheppStateSpace`` with the rear axle's minimum turning radius ``L / tan(phi_max)`` (Table I:
0.62 m), cusps allowed; validity is the OCP's point model (paper, Sec. II-D: the footprint centre in
the free box and outside every inflated part); RRT* (default) or BIT* minimises the length within
``time_budget_s`` of wall time. Each cusp-free piece is timed rest to rest by
:func:`~planner_core.trajectory.lower_bound.s_curve_min_time_s` under the same ``v_max, a_max, jerk_max``.
Departure, in the peer's favour: Reeds-Shepp paths switch curvature instantly, which the steering-rate
limit forbids, so ``duration_s`` is optimistic (``steering_rate_feasible`` only for a path that never
turns). Without the ``ompl`` package :data:`OMPL_AVAILABLE` is false and :func:`plan_floor` says so.
"""

from __future__ import annotations

import importlib.util
import logging
import math
import time

import numpy as np

from planner_core.tasks import FloorTask
from planner_core.trajectory.lower_bound import s_curve_min_time_s
from planner_core.vehicle import VehicleProfile

logger = logging.getLogger(__name__)

# Imported only when a plan is asked for: loading the bindings is slow and they report leaks at exit.
OMPL_AVAILABLE = importlib.util.find_spec("ompl") is not None

PLANNERS = ("rrtstar", "bitstar")
INTERPOLATION_SPACING_M = 0.01


class _CentreValidity:
    """The OCP's point model: footprint centre in the free box and outside every inflated part."""

    def __init__(self, task: FloorTask, vehicle: VehicleProfile) -> None:
        x_min, y_min, x_max, y_max = task.bounds
        r = task.inflation_radius_m
        self.free_box = (x_min + r, y_min + r, x_max - r, y_max - r)
        self.offset_m = vehicle.center_offset_m
        self.parts = []
        for part in task.inflated_parts:
            vertices = np.asarray(part, dtype=float)
            edges = np.roll(vertices, -1, axis=0) - vertices
            normals = np.column_stack([edges[:, 1], -edges[:, 0]])
            self.parts.append((normals, np.einsum("ij,ij->i", normals, vertices)))

    def is_free(self, x_m: float, y_m: float, heading_rad: float) -> bool:
        cx, cy = x_m + self.offset_m * math.cos(heading_rad), y_m + self.offset_m * math.sin(heading_rad)
        x_min, y_min, x_max, y_max = self.free_box
        if not (x_min <= cx <= x_max and y_min <= cy <= y_max):
            return False
        point = np.array([cx, cy])
        # Outward normals of a CCW part: inside when every edge has the point on its inner side.
        return not any(np.all(normals @ point < offsets) for normals, offsets in self.parts)


def _cusp_free_pieces(xy: np.ndarray, heading_rad: np.ndarray) -> list[float]:
    """Lengths [m] of the pieces between direction reversals of a densely interpolated path."""
    steps = np.diff(xy, axis=0)
    step_lengths = np.linalg.norm(steps, axis=1)
    forward = steps[:, 0] * np.cos(heading_rad[:-1]) + steps[:, 1] * np.sin(heading_rad[:-1])
    moving = step_lengths > 1e-12
    signs = np.sign(forward[moving])
    lengths = step_lengths[moving]
    if len(lengths) == 0:
        return []
    pieces, current = [], lengths[0]
    for previous_sign, sign, length in zip(signs[:-1], signs[1:], lengths[1:]):
        if sign != previous_sign:
            pieces.append(current)
            current = 0.0
        current += length
    pieces.append(current)
    return [float(piece) for piece in pieces]


def _is_straight(xy: np.ndarray, heading_rad: np.ndarray, turning_radius_m: float) -> bool:
    """Whether the path never turns: the only Reeds-Shepp path the steering-rate limit allows from phi = 0.

    A Reeds-Shepp path is made of straight pieces and arcs of radius ``turning_radius_m``; entering
    an arc from rest with ``phi = 0`` (or switching arcs) needs an instant steering change.
    """
    steps = np.linalg.norm(np.diff(xy, axis=0), axis=1)
    turns = np.abs(np.diff(np.unwrap(heading_rad)))
    moving = steps > 1e-9
    return bool(np.all(turns[moving] < 0.5 * steps[moving] / turning_radius_m))


def plan_floor(
    task: dict, *, time_budget_s: float = 2.0, planner: str = "rrtstar", seed: int = 0, validity_resolution: float = 0.002
) -> dict:
    """Plan one floor task with OMPL; plain dict with success, planning time, path length, duration."""
    task_model = FloorTask.model_validate(task)
    report = {"level": task_model.level, "planner": planner, "time_budget_s": time_budget_s, "available": OMPL_AVAILABLE}
    unavailable = {**report, "available": False, "success": False, "message": "ompl is not installed (pip install 'agv-planner[peer]')"}
    if not OMPL_AVAILABLE:
        return unavailable
    try:
        from ompl import base as ompl_base
        from ompl import geometric as ompl_geometric
        from ompl import util as ompl_util
    except ImportError as error:
        return {**unavailable, "message": f"ompl does not import: {error}"}
    if planner not in PLANNERS:
        raise ValueError(f"planner: expected one of {PLANNERS}, got {planner!r}")
    vehicle = task_model.vehicle
    ompl_util.setLogLevel(ompl_util.LogLevel.LOG_ERROR)
    ompl_util.RNG.setSeed(seed)
    space = ompl_base.ReedsSheppStateSpace(vehicle.min_turning_radius_m)
    x_min, y_min, x_max, y_max = task_model.bounds
    bounds = ompl_base.RealVectorBounds(2)
    bounds.setLow(0, x_min)
    bounds.setHigh(0, x_max)
    bounds.setLow(1, y_min)
    bounds.setHigh(1, y_max)
    space.setBounds(bounds)
    setup = ompl_geometric.SimpleSetup(space)
    validity = _CentreValidity(task_model, vehicle)
    setup.setStateValidityChecker(lambda state: validity.is_free(state.getX(), state.getY(), state.getYaw()))
    start, goal = space.allocState(), space.allocState()
    start.setX(task_model.start.x)
    start.setY(task_model.start.y)
    start.setYaw(task_model.start.heading or 0.0)
    goal.setX(task_model.goal.x)
    goal.setY(task_model.goal.y)
    goal.setYaw(task_model.goal.heading or 0.0)
    setup.setStartAndGoalStates(start, goal)
    information = setup.getSpaceInformation()
    information.setStateValidityCheckingResolution(validity_resolution)
    setup.setPlanner(ompl_geometric.RRTstar(information) if planner == "rrtstar" else ompl_geometric.BITstar(information))
    setup.setup()
    cpu_started, wall_started = time.process_time(), time.perf_counter()
    status = setup.solve(time_budget_s)
    cpu_s, wall_s = time.process_time() - cpu_started, time.perf_counter() - wall_started
    success = bool(status) and setup.haveExactSolutionPath()
    report.update({"success": success, "status": status.asString(), "planning_time_s": wall_s, "cpu_time_s": cpu_s})
    if not success:
        return {**report, "path_length_m": None, "duration_s": None, "cusps": None, "steering_rate_feasible": None}
    path = setup.getSolutionPath()
    length_m = float(path.length())
    path.interpolate(max(2, int(length_m / INTERPOLATION_SPACING_M) + 2))
    states = [path.getState(i) for i in range(path.getStateCount())]
    xy = np.array([(state.getX(), state.getY()) for state in states])
    heading_rad = np.array([state.getYaw() for state in states])
    # Chords of the dense interpolation are a hair shorter than the arcs: rescale to OMPL's exact length.
    pieces_m = _cusp_free_pieces(xy, heading_rad)
    pieces_m = [piece * length_m / sum(pieces_m) for piece in pieces_m]
    speed_m_s = max(vehicle.v_max_m_s, -vehicle.v_min_m_s)
    duration_s = sum(s_curve_min_time_s(piece, speed_m_s, vehicle.a_max_m_s2, vehicle.jerk_max_m_s3) for piece in pieces_m)
    return {
        **report,
        "path_length_m": length_m,
        "duration_s": duration_s,
        "cusps": max(0, len(pieces_m) - 1),
        "steering_rate_feasible": _is_straight(xy, heading_rad, vehicle.min_turning_radius_m),
        "path": np.vstack([xy[: -1 : max(1, len(xy) // 200)], xy[-1:]]).tolist(),
    }

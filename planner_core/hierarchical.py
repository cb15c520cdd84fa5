"""Hierarchical trajectory optimisation (paper, Sec. III-B) and the two baselines it is compared with.

Methods (the paper's names in brackets):
* ``"hierarchical"`` (M0): stage 1, the simplified model at low precision (tolerance 1e-3) with
  the smoothed ``integral |v| dt`` objective, warm-started from ``m`` points sampled uniformly (by
  arc length) on the GVD path: headings from the path's tangent unwrapped from the start
  heading, a constant cruise speed, steering from the path's curvature limited to the steering
  rate from the start's steering angle, ``t_f`` guessed from the length; the whole path is
  guessed in reverse when the poses' headings agree better with that. Stage 2, the full model
  at high precision (1e-6), minimum ``t_f``, warm-started from stage 1 interpolated onto its grid.
* ``"direct"`` (M1): stage 2 alone from the same kind of guess built on the straight segment
  from start to goal.
* ``"two-stage"`` (M2): stage 1 from the straight-segment guess, then stage 2.

All three share stage 2's exact NLP (same N, obstacles, margin, caps), so the comparison is fair.
Departure: the paper samples ``m - 2`` interior GVD nodes; we sample ``m`` points including both
ends uniformly along the whole path, which also covers the segments joining the poses to the GVD.
When stage 1 does not end ``optimal`` its own warm start is handed to stage 2 instead of an
iterate of unknown quality; the stage report still tells what happened.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from planner_core.ocp import (
    IpoptCaps,
    OcpGuess,
    OcpInstance,
    OcpSolution,
    OcpStructure,
    n_obstacles_bucket,
    n_vertices_bucket,
    solve_ocp,
)
from planner_core.vehicle import VehicleProfile

METHODS = ("hierarchical", "direct", "two-stage")
CRUISE_FRACTION = 0.7
HEADING_SMOOTHING_NODES = 5


@dataclass
class StageReport:
    """What one stage did: the FloorResult's ``stages[*]`` entry."""

    name: str
    status: str
    ipopt_status: str
    iterations: int
    cpu_time_s: float
    wall_time_s: float
    build_time_s: float


@dataclass
class MethodOutcome:
    """The last stage's solution, every stage's report and the CPU time spent on warm starts."""

    solution: OcpSolution
    stages: list[StageReport]
    guess_cpu_time_s: float


def sample_path(path_xy: np.ndarray, count: int) -> np.ndarray:
    """``count`` points spaced uniformly by arc length along the polyline, both ends included."""
    path_xy = np.asarray(path_xy, dtype=float)
    steps = np.linalg.norm(np.diff(path_xy, axis=0), axis=1)
    keep = np.concatenate([[True], steps > 1e-9])
    path_xy = path_xy[keep]
    if len(path_xy) == 1:
        return np.repeat(path_xy, count, axis=0)
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path_xy, axis=0), axis=1))])
    targets = np.linspace(0.0, arc[-1], count)
    return np.column_stack([np.interp(targets, arc, path_xy[:, 0]), np.interp(targets, arc, path_xy[:, 1])])


def unwrap_from(angles_rad: np.ndarray, reference_rad: float) -> np.ndarray:
    """Unwrap a heading sequence and shift it by 2*pi*k so that it starts nearest ``reference_rad``."""
    unwrapped = np.unwrap(angles_rad)
    return unwrapped + 2.0 * math.pi * round((reference_rad - unwrapped[0]) / (2.0 * math.pi))


def nearest_equivalent_heading(heading_rad: float, reference_rad: float) -> float:
    """``heading_rad + 2*pi*k`` closest to ``reference_rad``."""
    return heading_rad + 2.0 * math.pi * round((reference_rad - heading_rad) / (2.0 * math.pi))


def time_guess_s(length_m: float, vehicle: VehicleProfile) -> float:
    """A final-time guess: cruise at a fraction of v_max plus the time to speed up and slow down."""
    return length_m / (CRUISE_FRACTION * vehicle.v_max_m_s) + vehicle.v_max_m_s / vehicle.a_max_m_s2


def _rate_limited(targets_rad: np.ndarray, start_rad: float, end_rad: float, step_rad: float) -> np.ndarray:
    """A steering sequence near ``targets_rad`` that moves at most ``step_rad`` per node and meets both ends."""
    values = np.array(targets_rad, dtype=float)
    values[0] = start_rad
    for k in range(1, len(values)):
        values[k] = np.clip(values[k], values[k - 1] - step_rad, values[k - 1] + step_rad)
    values[-1] = end_rad
    for k in range(len(values) - 2, -1, -1):
        values[k] = np.clip(values[k], values[k + 1] - step_rad, values[k + 1] + step_rad)
    values[0] = start_rad
    return values


def _moving_average(values: np.ndarray, window: int) -> np.ndarray:
    """Centred moving average with the ends held (rounds the path's corners in the guess)."""
    if window <= 1 or len(values) < window:
        return values.copy()
    padded = np.concatenate([np.full(window // 2, values[0]), values, np.full(window // 2, values[-1])])
    return np.convolve(padded, np.ones(window) / window, mode="valid")[: len(values)]


def _heading_gap_rad(a_rad: float, b_rad: float) -> float:
    return abs((a_rad - b_rad + math.pi) % (2.0 * math.pi) - math.pi)


def _drives_in_reverse(segment_headings: np.ndarray, start_heading_rad: float | None, goal_heading_rad: float | None) -> bool:
    """Whether the poses' headings agree better with driving the whole path backwards.

    A start facing away from the path (or a goal to be reached facing back along it) is met
    most cheaply in reverse; a forward guess would open with a heading jump of up to pi, a defect
    IPOPT spends hundreds of iterations closing.
    """
    forward = reverse = 0.0
    for heading, tangent in ((start_heading_rad, segment_headings[0]), (goal_heading_rad, segment_headings[-1])):
        if heading is not None:
            forward += _heading_gap_rad(heading, tangent)
            reverse += _heading_gap_rad(heading, tangent + math.pi)
    return reverse < forward


def path_guess(
    path_xy: np.ndarray,
    *,
    start_heading_rad: float | None,
    start_phi_rad: float,
    goal_heading_rad: float | None = None,
    vehicle: VehicleProfile,
    n_intervals: int,
    m_points: int,
) -> OcpGuess:
    """The stage-1 warm start (simplified model) from ``m_points`` sampled on the path."""
    samples = sample_path(path_xy, max(2, m_points))
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(samples, axis=0), axis=1))])
    length_m = float(arc[-1])
    t_f_s = time_guess_s(length_m, vehicle)
    node_arc = np.linspace(0.0, length_m, n_intervals + 1)
    xs, ys = np.interp(node_arc, arc, samples[:, 0]), np.interp(node_arc, arc, samples[:, 1])
    segment_headings = np.arctan2(np.diff(samples[:, 1]), np.diff(samples[:, 0])) if length_m > 1e-9 else np.zeros(1)
    is_reverse = _drives_in_reverse(segment_headings, start_heading_rad, goal_heading_rad)
    if is_reverse:
        segment_headings = segment_headings + math.pi
    reference = start_heading_rad if start_heading_rad is not None else float(segment_headings[0])
    segment_headings = unwrap_from(segment_headings, reference)
    segment_index = np.clip(np.searchsorted(arc, node_arc, side="right") - 1, 0, len(segment_headings) - 1)
    thetas = _moving_average(segment_headings[segment_index], HEADING_SMOOTHING_NODES)
    if start_heading_rad is not None:
        thetas[0] = start_heading_rad
    dt_s = t_f_s / n_intervals
    ds_m = length_m / n_intervals
    curvature = np.gradient(thetas, ds_m) if ds_m > 1e-9 else np.zeros_like(thetas)
    gear = -1.0 if is_reverse else 1.0
    phi_targets = np.clip(np.arctan(gear * vehicle.wheelbase_m * curvature), -vehicle.phi_max_rad, vehicle.phi_max_rad)
    phis = _rate_limited(phi_targets, start_phi_rad, 0.0, vehicle.omega_max_rad_s * dt_s)
    speeds = np.full(n_intervals + 1, gear * min(length_m / t_f_s, vehicle.v_max_m_s))
    speeds[0] = speeds[-1] = 0.0
    states = np.vstack([xs, ys, thetas, speeds, phis])
    controls = np.vstack(
        [
            np.clip(np.diff(speeds) / dt_s, -vehicle.a_max_m_s2, vehicle.a_max_m_s2),
            np.clip(np.diff(phis) / dt_s, -vehicle.omega_max_rad_s, vehicle.omega_max_rad_s),
        ]
    )
    return OcpGuess(states, controls, t_f_s)


def full_guess_from_simple(simple: OcpGuess, n_intervals: int, vehicle: VehicleProfile) -> OcpGuess:
    """Interpolate a simplified-model trajectory onto the full model's grid (normalised time)."""
    n_simple = simple.controls.shape[1]
    s_simple = np.linspace(0.0, 1.0, n_simple + 1)
    s_full = np.linspace(0.0, 1.0, n_intervals + 1)
    x, y, theta, v, phi = (np.interp(s_full, s_simple, row) for row in simple.states)
    interval_mid = (np.arange(n_simple) + 0.5) / n_simple
    a = np.interp(s_full, interval_mid, simple.controls[0])
    a[0] = a[-1] = 0.0
    dt_s = simple.t_f_s / n_intervals
    jerk = np.clip(np.diff(a) / dt_s, -vehicle.jerk_max_m_s3, vehicle.jerk_max_m_s3)
    omega = np.clip(np.diff(phi) / dt_s, -vehicle.omega_max_rad_s, vehicle.omega_max_rad_s)
    return OcpGuess(np.vstack([x, y, v, a, theta, phi]), np.vstack([jerk, omega]), simple.t_f_s)


def _report(name: str, solution: OcpSolution) -> StageReport:
    return StageReport(
        name=name,
        status=solution.status,
        ipopt_status=solution.ipopt_status,
        iterations=solution.iterations,
        cpu_time_s=solution.cpu_time_s,
        wall_time_s=solution.wall_time_s,
        build_time_s=solution.build_time_s,
    )


def solve_method(
    method: str,
    instance: OcpInstance,
    path_xy: np.ndarray,
    *,
    n_intervals: int,
    n_intervals_stage1: int,
    m_points: int,
    obstacle_model: str,
    stage1_caps: IpoptCaps,
    stage2_caps: IpoptCaps,
) -> MethodOutcome:
    """Run ``method`` on one floor; ``path_xy`` is the GVD path (used by ``hierarchical`` only)."""
    if method not in METHODS:
        raise ValueError(f"unknown method '{method}'; expected one of {METHODS}")
    n_slots = n_obstacles_bucket(len(instance.obstacles))
    n_vertices = n_vertices_bucket(instance.obstacles)
    stage1 = OcpStructure("simplified", n_intervals_stage1, n_slots, n_vertices, obstacle_model)
    stage2 = OcpStructure("full", n_intervals, n_slots, n_vertices, obstacle_model)
    vehicle = instance.vehicle
    straight = np.array([instance.start_xy, instance.goal_xy], dtype=float)
    guide = np.asarray(path_xy, dtype=float) if method == "hierarchical" else straight
    guess_cpu_started = time.process_time()
    stages: list[StageReport] = []
    stage1_guess = path_guess(
        guide,
        start_heading_rad=instance.start_heading_rad,
        start_phi_rad=instance.start_phi_rad,
        goal_heading_rad=instance.goal_heading_rad,
        vehicle=vehicle,
        n_intervals=n_intervals_stage1,
        m_points=m_points if method == "hierarchical" else 2,
    )
    end_reference = float(stage1_guess.states[2, -1])
    if instance.goal_heading_rad is not None:
        instance.goal_heading_rad = nearest_equivalent_heading(instance.goal_heading_rad, end_reference)
        stage1_guess.states[2, -1] = instance.goal_heading_rad
    guess_cpu_s = time.process_time() - guess_cpu_started
    if method == "direct":
        stage2_guess = full_guess_from_simple(stage1_guess, n_intervals, vehicle)
    else:
        first = solve_ocp(stage1, instance, stage1_guess, stage1_caps)
        stages.append(_report("stage-1", first))
        chosen = OcpGuess(first.states, first.controls, first.t_f_s) if first.status == "optimal" else stage1_guess
        guess_cpu_started = time.process_time()
        stage2_guess = full_guess_from_simple(chosen, n_intervals, vehicle)
        guess_cpu_s += time.process_time() - guess_cpu_started
    second = solve_ocp(stage2, instance, stage2_guess, stage2_caps)
    stages.append(_report("stage-2", second))
    return MethodOutcome(second, stages, guess_cpu_s)

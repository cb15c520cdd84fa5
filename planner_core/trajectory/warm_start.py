"""Stage 1's warm start along a path (paper, Sec. III-B), and stage 2's from stage 1's answer.

The paper warm-starts stage 1 from ``m - 2`` interior GVD nodes. Departures, and why:

* ``m`` points are sampled uniformly by arc length over the whole path, both ends included, which
  also covers the segments joining the poses to the GVD (:func:`sample_path`);
* the polyline through them is smoothed (:func:`smooth_path`) and driven as fast as the speed,
  acceleration and steering-rate limits allow (:func:`speed_profile`), so the guess slows down
  where the wheel must turn and its ``t_f`` is that drive's duration; through tight corners the
  true steering rate makes it crawl, so it may be relaxed (``GUESS_STEERING_RATE_FACTOR``);
* headings are unwrapped from the start heading and turned into the goal heading over the last
  nodes (``GOAL_HEADING_BLEND_FRACTION``), and the whole path is driven in reverse when the poses'
  headings agree better with that (:mod:`planner_core.trajectory.headings`).

Stage 2 starts from stage 1's trajectory interpolated onto its grid (:func:`full_guess_from_simple`).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.ndimage import gaussian_filter1d

from planner_core.map.geometry import polyline_length_m
from planner_core.trajectory.headings import _drives_in_reverse, _gear_misfits_rad, nearest_equivalent_heading, unwrap_from
from planner_core.trajectory.ocp import OcpGuess
from planner_core.vehicle import VehicleProfile

# time_guess_s cruises at this fraction of v_max.
CRUISE_FRACTION = 0.7
# The guess's headings after a given start heading are smoothed over this many nodes.
HEADING_SMOOTHING_NODES = 5
# The warm start's path: resampled every GUESS_STEP_M and smoothed with a Gaussian of SMOOTHING_SIGMA_M.
GUESS_STEP_M = 0.02
SMOOTHING_SIGMA_M = 0.3
# The warm start is driven at the true steering rate, or at the least relaxation of it (up to
# GUESS_STEERING_RATE_FACTOR times) whose drive fits in GUESS_CAP_FRACTION of the t_f cap. Through
# tight corners the true rate makes it crawl (about 0.02 m/s): on a slalom between pillars stage 1
# ended infeasible from it, so a failed stage 1 is tried again from the 10x-relaxed guess.
GUESS_STEERING_RATE_FACTOR = 10.0
GUESS_CAP_FRACTION = 0.9
# Bisection steps (on a log scale) for the least relaxation that fits the cap.
GUESS_RELAXATION_STEPS = 12
# The guess turns from the path's arrival heading into the goal heading over this fraction of its
# nodes (the GVD path arrives 1.8 rad off it on Scenario 2 level 1).
GOAL_HEADING_BLEND_FRACTION = 0.2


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


def time_guess_s(length_m: float, vehicle: VehicleProfile) -> float:
    """A quick final-time estimate from the length alone (sizes N): cruise at a fraction of v_max, plus speeding up and slowing down."""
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


def _blend_into_goal(headings_rad: np.ndarray, goal_heading_rad: float, fraction: float) -> np.ndarray:
    """The headings with the last ``fraction`` of them turned linearly into the goal's nearest equivalent.

    Setting the last node alone leaves one interval to turn the whole gap between the path's
    arrival and the goal heading (1.8 rad on Scenario 2 level 1), a defect stage 1 removed in tens
    of short steps; spread out, it cost 7 % fewer iterations on the tuning set. Only the headings
    turn: positions and steering still follow the path, so the turn leaves smaller defects in
    ``x``, ``y`` and ``theta`` over those intervals for stage 1 to remove.
    """
    goal_rad = nearest_equivalent_heading(goal_heading_rad, float(headings_rad[-1]))
    count = max(1, round(fraction * (len(headings_rad) - 1)))
    blended = headings_rad.copy()
    blended[-count - 1 :] += (goal_rad - headings_rad[-1]) * np.linspace(0.0, 1.0, count + 1)
    blended[-1] = goal_rad
    return blended


def _moving_average(values: np.ndarray, window: int) -> np.ndarray:
    """Centred moving average with the ends held (rounds the path's corners in the guess)."""
    if window <= 1 or len(values) < window:
        return values.copy()
    padded = np.concatenate([np.full(window // 2, values[0]), values, np.full(window // 2, values[-1])])
    return np.convolve(padded, np.ones(window) / window, mode="valid")[: len(values)]


def smooth_path(path_xy: np.ndarray, step_m: float, sigma_m: float) -> np.ndarray:
    """The polyline resampled every ``step_m`` and Gaussian-smoothed with ``sigma_m``; ends and end tangents kept.

    The ends are padded by point reflection, so the smoothing neither pulls them inwards nor
    bends the first and last segments.
    """
    path_xy = np.asarray(path_xy, dtype=float)
    dense = sample_path(path_xy, max(3, math.ceil(polyline_length_m(path_xy) / step_m) + 1))
    pad = min(len(dense) - 1, math.ceil(3.0 * sigma_m / step_m))
    if pad < 1 or sigma_m <= 0.0:
        return dense
    head = 2.0 * dense[0] - dense[1 : pad + 1][::-1]
    tail = 2.0 * dense[-1] - dense[-pad - 1 : -1][::-1]
    padded = np.vstack([head, dense, tail])
    curve = gaussian_filter1d(padded, sigma_m / step_m, axis=0, mode="nearest", truncate=pad * step_m / sigma_m)[pad:-pad]
    curve[0], curve[-1] = dense[0], dense[-1]
    return curve


def speed_profile(
    arc_m: np.ndarray, steering_rad: np.ndarray, speed_max_m_s: float, vehicle: VehicleProfile, steering_rate_factor: float = 1.0
) -> np.ndarray:
    """The fastest speeds along a fixed path (at rest at both ends) within the speed, acceleration and steering-rate limits.

    Following the path's steering angle ``phi(s)`` at speed ``v`` turns the wheel at
    ``|dphi/ds| * v``, so the steering-rate bound caps the speed where the curvature changes
    (times ``steering_rate_factor``); the acceleration bound is then met by the usual
    forward and backward passes on ``v^2``.
    """
    return _fastest_speeds(arc_m, _steering_change_per_m(arc_m, steering_rad), speed_max_m_s, vehicle, steering_rate_factor)


def _steering_change_per_m(arc_m: np.ndarray, steering_rad: np.ndarray) -> np.ndarray:
    """``|dphi/ds|`` along the path [rad/m]: what the steering-rate bound caps the speed by."""
    return np.abs(np.gradient(steering_rad, arc_m)) if len(arc_m) > 1 else np.zeros_like(arc_m)


def _fastest_speeds(
    arc_m: np.ndarray, steering_per_m: np.ndarray, speed_max_m_s: float, vehicle: VehicleProfile, steering_rate_factor: float | np.ndarray
) -> np.ndarray:
    """:func:`speed_profile` from the path's ``|dphi/ds|``, which the relaxation search reuses."""
    ds_m = np.diff(arc_m)
    cap = np.minimum(speed_max_m_s, steering_rate_factor * vehicle.omega_max_rad_s / np.maximum(steering_per_m, 1e-9))
    cap[0] = cap[-1] = 0.0
    # In v^2 both passes are running minima: v_k^2 = min(cap_k^2, v_(k-1)^2 + 2 a ds) becomes
    # v_k^2 - S_k = min over j <= k of (cap_j^2 - S_j), S the running sum of 2 a ds (and mirrored).
    reach = np.concatenate([[0.0], np.cumsum(2.0 * vehicle.a_max_m_s2 * ds_m)])
    squared = np.minimum.accumulate(cap**2 - reach) + reach
    squared = np.minimum.accumulate((squared + reach)[::-1])[::-1] - reach
    return np.minimum(np.sqrt(np.maximum(squared, 0.0)), cap)  # the cap again: rounding in the sums


def _drive(
    arc_m: np.ndarray, steering_per_m: np.ndarray, speed_max_m_s: float, vehicle: VehicleProfile, steering_rate_factor: float | np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The speed profile along the path and the time at each of its points."""
    speeds = _fastest_speeds(arc_m, steering_per_m, speed_max_m_s, vehicle, steering_rate_factor)
    mean_speeds = 0.5 * (speeds[:-1] + speeds[1:])
    return speeds, np.concatenate([[0.0], np.cumsum(np.diff(arc_m) / np.maximum(mean_speeds, 1e-6))])


def guide_curve(path_xy: np.ndarray, m_points: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The smoothed polyline through ``m_points`` samples of the path: its points, arc length and tangent headings."""
    samples = sample_path(path_xy, max(2, m_points))
    curve = smooth_path(samples, GUESS_STEP_M, SMOOTHING_SIGMA_M)
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(curve, axis=0), axis=1))])
    # Smoothing a path that doubles back on itself within a few centimetres (a pose on an exit's
    # stop reaches the GVD and returns) repeats points; the derivatives along arc need distinct ones.
    distinct = np.concatenate([[True], np.diff(arc) > 1e-12])
    curve, arc = curve[distinct], arc[distinct]
    if arc[-1] <= 1e-9:
        curve, arc = curve[[0, -1]], np.array([0.0, 1e-9])
    return curve, arc, np.arctan2(np.gradient(curve[:, 1]), np.gradient(curve[:, 0]))


def path_gear_misfits_rad(
    path_xy: np.ndarray, m_points: int, start_heading_rad: float | None, goal_heading_rad: float | None
) -> tuple[float, float]:
    """The poses' summed heading gaps to the guess's path driven forward and in reverse; :func:`path_guess` takes the smaller when not told."""
    tangents = guide_curve(path_xy, m_points)[2]
    return _gear_misfits_rad(tangents[[0, -1]], start_heading_rad, goal_heading_rad)


def path_guess(
    path_xy: np.ndarray,
    *,
    start_heading_rad: float | None,
    start_phi_rad: float,
    goal_heading_rad: float | None = None,
    vehicle: VehicleProfile,
    n_intervals: int,
    m_points: int,
    t_f_max_s: float = math.inf,
    steering_rate_factor: float = 1.0,
    reverse: bool | None = None,
) -> OcpGuess:
    """The stage-1 warm start (simplified model) from ``m_points`` sampled on the path.

    The polyline through the samples is smoothed (:func:`smooth_path`), its tangent gives the
    headings and its curvature the steering angles, and the speeds along it are the fastest the
    limits allow (:func:`speed_profile`), including the steering rate (times
    ``steering_rate_factor``): so the guess turns slowly where the vehicle must, and its final time
    is that of driving the path. When that drive exceeds ``GUESS_CAP_FRACTION`` of the cap
    ``t_f_max_s`` (IPOPT would clip t_f, and the nodes would no longer follow each other), the
    steering rate is relaxed by the least factor up to ``GUESS_STEERING_RATE_FACTOR`` that fits;
    should even that not fit, the drive is sped up uniformly, speeds clipped at the limit (then
    the guess is only roughly consistent). The nodes are then placed uniformly in time, as the
    transcription's are. Given a goal heading, the last ``GOAL_HEADING_BLEND_FRACTION`` of the
    nodes turn into its equivalent nearest the path's arrival heading, which ends the guess.
    The whole path is driven in reverse when ``reverse`` says so; ``None`` chooses the gear whose
    headings fit the poses' best (:func:`path_gear_misfits_rad`).
    """
    curve, arc, tangents = guide_curve(path_xy, m_points)
    is_reverse = _drives_in_reverse(tangents[[0, -1]], start_heading_rad, goal_heading_rad) if reverse is None else reverse
    gear = -1.0 if is_reverse else 1.0
    headings = tangents + (math.pi if is_reverse else 0.0)
    reference = start_heading_rad if start_heading_rad is not None else float(headings[0])
    headings = unwrap_from(headings, reference)
    curvature = np.gradient(headings, arc)
    steering = np.clip(np.arctan(gear * vehicle.wheelbase_m * curvature), -vehicle.phi_max_rad, vehicle.phi_max_rad)
    speed_max = vehicle.v_max_m_s if not is_reverse else -vehicle.v_min_m_s
    steering_per_m = _steering_change_per_m(arc, steering)
    speeds, times = _drive(arc, steering_per_m, speed_max, vehicle, steering_rate_factor)
    longest_s = GUESS_CAP_FRACTION * t_f_max_s
    top = max(steering_rate_factor, GUESS_STEERING_RATE_FACTOR)
    if times[-1] > longest_s and top > steering_rate_factor:
        low, high = steering_rate_factor, top
        for _ in range(GUESS_RELAXATION_STEPS):
            middle = math.sqrt(low * high)
            low, high = (middle, high) if _drive(arc, steering_per_m, speed_max, vehicle, middle)[1][-1] > longest_s else (low, middle)
        speeds, times = _drive(arc, steering_per_m, speed_max, vehicle, high)
    speed_up = max(1.0, float(times[-1]) / longest_s)
    times, speeds = times / speed_up, np.minimum(speeds * speed_up, speed_max)
    t_f_s = max(float(times[-1]), 1e-3)
    node_times = np.linspace(0.0, t_f_s, n_intervals + 1)
    node_arc = np.interp(node_times, times, arc)
    xs, ys = np.interp(node_arc, arc, curve[:, 0]), np.interp(node_arc, arc, curve[:, 1])
    thetas = np.interp(node_arc, arc, headings)
    if start_heading_rad is not None:
        thetas[0] = start_heading_rad
        thetas = _moving_average(thetas, HEADING_SMOOTHING_NODES)
        thetas[0] = start_heading_rad
    if goal_heading_rad is not None:
        thetas = _blend_into_goal(thetas, goal_heading_rad, GOAL_HEADING_BLEND_FRACTION)
    dt_s = t_f_s / n_intervals
    phis = _rate_limited(np.interp(node_arc, arc, steering), start_phi_rad, 0.0, vehicle.omega_max_rad_s * dt_s)
    node_speeds = gear * np.interp(node_times, times, speeds)
    node_speeds[0] = node_speeds[-1] = 0.0
    states = np.vstack([xs, ys, thetas, node_speeds, phis])
    controls = np.vstack(
        [
            np.clip(np.diff(node_speeds) / dt_s, -vehicle.a_max_m_s2, vehicle.a_max_m_s2),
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

"""Hierarchical trajectory optimisation (paper, Sec. III-B) and the two baselines it is compared with.

Methods (the paper's names in brackets):
* ``"hierarchical"`` (M0): stage 1, the simplified model at low precision (tolerance 1e-3) with
  the smoothed ``integral |v| dt`` objective, warm-started from ``m`` points sampled uniformly (by
  arc length) on the GVD path and driven along the smoothed polyline through them as fast as the
  speed, acceleration and steering-rate limits allow (so the guess slows down where the wheel must
  turn, and its ``t_f`` is that drive's duration; see :func:`path_guess`); headings unwrapped
  from the start heading and turned into the goal heading over the last nodes; the whole path is
  guessed in reverse when the poses' headings agree better with that. Stage 2, the full model
  at high precision (1e-6), minimum ``t_f``, warm-started from stage 1 interpolated onto its grid.
* ``"direct"`` (M1): stage 2 alone from the same kind of guess built on the straight segment
  from start to goal.
* ``"two-stage"`` (M2): stage 1 from the straight-segment guess, then stage 2.

All three share stage 2's exact NLP (same N, obstacles, margin, caps), so the comparison is fair.
Departure: the paper samples ``m - 2`` interior GVD nodes; we sample ``m`` points including both
ends uniformly along the whole path, which also covers the segments joining the poses to the GVD.
Stage 1's retries, within its caps but for the two last resorts (every attempt is a stage of its own in the report):
* A gear whose headings miss the poses' by more than ``GEAR_RETRY_MISFIT_RAD`` in total is
  doubtful. Stage 1 then gets ``GEAR_RETRY_ITERATIONS`` in it first; without an optimum by then it
  is tried from the other gear's guess (``stage-1 (reverse guess)`` or ``(forward guess)``), then,
  when the start's heading fits one gear and the goal's the other (a goal to be backed into), from
  the gear-change guess (``stage-1 (gear-change guess)``, :func:`gear_change_guess`), each with at
  most ``GEAR_RETRY_ITERATIONS``; then a first gear stopped by its iteration cap goes on from its
  last iterate (``stage-1 (resumed)``), as briefly when an alternative has an optimum to compare
  with, else with what is left.
* A stage 1 still without an optimum is tried from a guess whose speed profile allows
  ``GUESS_STEERING_RATE_FACTOR`` times the steering rate (``stage-1 (relaxed guess)``), and, in a
  gear that was not doubtful, then from the other gear's guess (at most ``GEAR_RETRY_ITERATIONS``).
* When no guess along the GVD path converged, stage 1 is tried from the straight segment's guess
  (two-stage's), with stage 1's caps afresh (``stage-1 (straight guess)``): on
  warehouse-one-floor it leads round the racks' far end, which the path passes the other way.
* Where the GVD path leaves or reaches a pose against its heading, stage 1 is then tried along
  the GVD path held to the headings (``stage-1 (aligned path)``, with caps afresh;
  :func:`planner_core.search.aligned_path`) when driving it could be quicker than any optimum so
  far: its least time (from rest to rest at full speed along it) is below their t_f, and within
  the grid's t_f cap (the shortest path sized the grid; a longer detour waits for a longer one).
  A goal facing down an aisle that the shortest path enters from below is then reached round the
  racks and down the aisle, where backing in failed (two of the four warehouse hard starts that
  failed for every method) or crawled (48.3 s reversing at 0.3 m/s, 32.6 s round; docs/benchmarks.md).
The optimum of the shortest ``t_f`` goes on to stage 2 (the stage-1 t_f ranked the final J*
right wherever both gears converged, docs/benchmarks.md). When the aligned path and another
attempt both converged, stage 2 runs from each (``stage-2`` and ``stage-2 (aligned path)``) and
the shorter optimum is the answer (the other is kept in ``MethodOutcome.alternatives``, for a
verifier that refuses it): stage 1's t_f ranked one such pair wrong (48.3 s against 36.5 s).
When no attempt is optimal, the first gear's last warm start is handed to stage 2 instead of an
iterate of unknown quality. The retries are the hierarchical method's: the baselines stay the
paper's single attempts.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
from scipy.ndimage import gaussian_filter1d

from planner_core.corridor import path_clearance_m
from planner_core.floor_task import StageResult
from planner_core.geometry import polyline_length_m
from planner_core.lower_bound import s_curve_min_time_s
from planner_core.ocp import (
    IpoptCaps,
    OcpGuess,
    OcpInstance,
    OcpSolution,
    OcpStructure,
    n_slots_for,
    n_vertices_bucket,
    solve_ocp,
)
from planner_core.vehicle import VehicleProfile

METHODS = ("hierarchical", "direct", "two-stage")
CRUISE_FRACTION = 0.7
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
# nodes (the GVD path arrives 1.8 rad off it on Scenario 2 level 1; docs/benchmarks.md, session 5).
GOAL_HEADING_BLEND_FRACTION = 0.2
# The gear is chosen from the poses' headings alone (_drives_in_reverse), which misjudges starts
# facing across the path: there stage 1 fails or labours (96-410 iterations on random starts) and
# settles in the wrong gear's optimum (J* 2-80 % longer), while in the right gear it converged
# within 26-62 iterations; on the nominal floors of the tuning and validation sets it needs at most
# 57, except warehouse-one-floor (101, in a gear that is not doubtful). So a gear whose headings
# miss the poses' by more than GEAR_RETRY_MISFIT_RAD in total (the misjudged starts above missed by
# 1.67-3.12 rad, warehouse-one-floor's nominal floor by 1.27 rad) gets GEAR_RETRY_ITERATIONS before
# the alternatives are tried, each with as many (docs/benchmarks.md, sessions 6 and 7).
GEAR_RETRY_ITERATIONS = 80
GEAR_RETRY_MISFIT_RAD = math.pi / 2
# The gear-change guess: the turn is found over this many path samples on each side of a sample,
# and each of its two parts is driven on this many intervals before the whole is resampled.
CUSP_WINDOW_SAMPLES = 2
GEAR_CHANGE_PART_INTERVALS = 200
# No gear change where the path turns less than this (warehouse-one-floor's aisle corners turn
# 1.3-1.4 rad over the window; on hospital-upward's gentle bends, 0.7-0.8 rad, the gear-change
# guess led to longer trips than a single gear: docs/benchmarks.md, session 7).
CUSP_MIN_TURN_RAD = math.pi / 3
# The name tags of stage 1's last resorts, which have caps of their own (the grid refinement's bound counts them).
ALIGNED_PATH_TAG = "(aligned path)"
STRAIGHT_GUESS_TAG = "(straight guess)"
FRESH_CAPS_TAGS = (ALIGNED_PATH_TAG, STRAIGHT_GUESS_TAG)
# A leg too short to turn on, whose poses' headings differ by TURN_GUIDE_MIN_TURN_RAD or more, is
# guided by a loop (:func:`turning_guide`) of TURN_GUIDE_SIZE_RADII least turning radii out and
# across, sampled at TURN_GUIDE_SAMPLES points.
TURN_GUIDE_MIN_TURN_RAD = math.pi / 4
TURN_GUIDE_SIZE_RADII = 2.0
TURN_GUIDE_SAMPLES = 41


@dataclass
class MethodOutcome:
    """The last stage's solution, every stage's report and the CPU time spent on warm starts;
    ``alternatives`` are the other optimal stage-2 answers, shortest first, for a caller whose
    verifier refuses ``solution``."""

    solution: OcpSolution
    stages: list[StageResult]
    guess_cpu_time_s: float
    alternatives: tuple[OcpSolution, ...] = ()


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


def _heading_gap_rad(a_rad: float, b_rad: float) -> float:
    return abs((a_rad - b_rad + math.pi) % (2.0 * math.pi) - math.pi)


def _end_gaps_rad(segment_headings: np.ndarray, start_heading_rad: float | None, goal_heading_rad: float | None) -> list[tuple[float, float]]:
    """Each given pose's heading gap to the path's end tangent, driven forward and in reverse."""
    return [
        (_heading_gap_rad(heading, tangent), _heading_gap_rad(heading, tangent + math.pi))
        for heading, tangent in ((start_heading_rad, segment_headings[0]), (goal_heading_rad, segment_headings[-1]))
        if heading is not None
    ]


def _gear_misfits_rad(segment_headings: np.ndarray, start_heading_rad: float | None, goal_heading_rad: float | None) -> tuple[float, float]:
    """How far the poses' headings are from the path's ends driven forward and in reverse (summed gaps)."""
    gaps = _end_gaps_rad(segment_headings, start_heading_rad, goal_heading_rad)
    return sum(forward for forward, _ in gaps), sum(reverse for _, reverse in gaps)


def _drives_in_reverse(segment_headings: np.ndarray, start_heading_rad: float | None, goal_heading_rad: float | None) -> bool:
    """Whether the poses' headings agree better with driving the whole path backwards.

    A start facing away from the path (or a goal to be reached facing back along it) is met
    most cheaply in reverse; a forward guess would open with a heading jump of up to pi, a defect
    IPOPT spends hundreds of iterations closing.
    """
    forward, reverse = _gear_misfits_rad(segment_headings, start_heading_rad, goal_heading_rad)
    return reverse < forward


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
    arc_m: np.ndarray, steering_per_m: np.ndarray, speed_max_m_s: float, vehicle: VehicleProfile, steering_rate_factor: float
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
    arc_m: np.ndarray, steering_per_m: np.ndarray, speed_max_m_s: float, vehicle: VehicleProfile, steering_rate_factor: float
) -> tuple[np.ndarray, np.ndarray]:
    """The speed profile along the path and the time at each of its points."""
    speeds = _fastest_speeds(arc_m, steering_per_m, speed_max_m_s, vehicle, steering_rate_factor)
    mean_speeds = 0.5 * (speeds[:-1] + speeds[1:])
    return speeds, np.concatenate([[0.0], np.cumsum(np.diff(arc_m) / np.maximum(mean_speeds, 1e-6))])


def _guide_curve(path_xy: np.ndarray, m_points: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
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


def path_gear_misfits_rad(path_xy: np.ndarray, m_points: int, start_heading_rad: float | None, goal_heading_rad: float | None) -> tuple[float, float]:
    """The poses' summed heading gaps to the guess's path driven forward and in reverse; :func:`path_guess` takes the smaller when not told."""
    tangents = _guide_curve(path_xy, m_points)[2]
    return _gear_misfits_rad(tangents[[0, -1]], start_heading_rad, goal_heading_rad)


def gear_change_start_reverse(path_xy: np.ndarray, m_points: int, start_heading_rad: float | None, goal_heading_rad: float | None) -> bool | None:
    """When the start's heading fits one gear along the path and the goal's the other (a goal to be
    backed into, say), whether the start's is reverse; None when one gear fits both or a heading is free."""
    gaps = _end_gaps_rad(_guide_curve(path_xy, m_points)[2], start_heading_rad, goal_heading_rad)
    if len(gaps) < 2 or (gaps[0][1] < gaps[0][0]) == (gaps[1][1] < gaps[1][0]):
        return None
    return bool(gaps[0][1] < gaps[0][0])


def sharpest_turn(samples_xy: np.ndarray) -> tuple[int, float]:
    """The interior sample (of at least 3) where the polyline turns most, and that turn [rad]: the
    direction over ``CUSP_WINDOW_SAMPLES`` before it against the one after it."""
    best_index, best_turn_rad = 1, -1.0
    last = len(samples_xy) - 1
    for index in range(1, last):
        before = samples_xy[index] - samples_xy[max(0, index - CUSP_WINDOW_SAMPLES)]
        after = samples_xy[min(last, index + CUSP_WINDOW_SAMPLES)] - samples_xy[index]
        turn_rad = _heading_gap_rad(math.atan2(after[1], after[0]), math.atan2(before[1], before[0]))
        if turn_rad > best_turn_rad:
            best_index, best_turn_rad = index, turn_rad
    return best_index, best_turn_rad


def turning_guide(
    path_xy: np.ndarray,
    start_xy: tuple[float, float],
    start_heading_rad: float | None,
    goal_xy: tuple[float, float],
    goal_heading_rad: float | None,
    vehicle: VehicleProfile,
    inflated_parts: list[np.ndarray],
    free_box: tuple[float, float, float, float],
) -> np.ndarray | None:
    """A loop to guide a leg too short to turn on, or None when the GVD path will do.

    A vehicle that must turn round where it stands (a mission starting on the stop of the lift it
    leaves by, facing away) has a GVD path of zero length: every guess along it sits on one
    point and stage 1 declares the leg infeasible. A leg needs the loop when its poses' headings
    differ by ``TURN_GUIDE_MIN_TURN_RAD`` or more and its path is shorter than the chord of the
    tightest arc that turns by that much, ``2 R sin(turn / 2)`` (a longer leg may turn on one
    arc; a loop made it 54-85 % slower there). The loop drives out along the start heading
    (or back from it), swings round and returns to the goal arriving the other way:
    ``q(s) = start + s (goal - start) + L sin(pi s) d + l(s) n`` for ``s`` in [0, 1], ``d`` the
    direction of departure, ``n`` its side and ``L`` twice the least turning radius ``R``. The
    loop to one side, ``l(s) = 2 R sin^2(pi s)``, needs ``2 R`` of room beside the poses; in a
    corridor narrower than that on both sides (a 2-3 m hospital corridor with the vehicle in its
    middle), the loop out on one side and back on the other, ``l(s) = -R sin(2 pi s)``, is ``R``
    wide either side, and is used only when no loop to one side fits (it was 6 % slower in a
    4 m corridor). It is a guide for stage 1, not a drivable path: it leaves and arrives 45
    degrees off the poses' headings and bends at 0.42 R at its tip; stage 1 makes it drivable.
    Of the loops of a kind (ahead or behind, left or right) that keep clear of the inflated
    obstacles and the free box's walls, the one whose middle passes farthest from them is taken
    (near its ends every loop is as close as the poses themselves); None if none does.
    """
    if start_heading_rad is None or goal_heading_rad is None:
        return None
    turn_rad = _heading_gap_rad(start_heading_rad, goal_heading_rad)
    if turn_rad < TURN_GUIDE_MIN_TURN_RAD or polyline_length_m(path_xy) >= 2.0 * vehicle.min_turning_radius_m * math.sin(turn_rad / 2.0):
        return None
    start, goal = np.asarray(start_xy, dtype=float), np.asarray(goal_xy, dtype=float)
    reach_m = TURN_GUIDE_SIZE_RADII * vehicle.min_turning_radius_m
    s = np.linspace(0.0, 1.0, TURN_GUIDE_SAMPLES)[:, None]
    ahead = np.array([math.cos(start_heading_rad), math.sin(start_heading_rad)])
    middle = slice(TURN_GUIDE_SAMPLES // 4, -(TURN_GUIDE_SAMPLES // 4))
    for lateral_m in (reach_m * np.sin(math.pi * s) ** 2, -0.5 * reach_m * np.sin(2.0 * math.pi * s)):
        loops = []
        for direction in (ahead, -ahead):
            for side in (1.0, -1.0):
                normal = side * np.array([-direction[1], direction[0]])
                loop = start + s * (goal - start) + reach_m * np.sin(math.pi * s) * direction + lateral_m * normal
                clearance_m = path_clearance_m(loop, inflated_parts, free_box)
                if np.all(clearance_m > 0.0):
                    loops.append((float(np.min(clearance_m[middle])), loop))
        if loops:
            return max(loops, key=lambda item: item[0])[1]
    return None


def gear_change_guess(
    path_xy: np.ndarray,
    *,
    start_heading_rad: float | None,
    start_phi_rad: float,
    goal_heading_rad: float | None,
    vehicle: VehicleProfile,
    n_intervals: int,
    m_points: int,
    t_f_max_s: float = math.inf,
) -> OcpGuess | None:
    """The stage-1 warm start for poses that want different gears: the start's gear to the path's
    sharpest turn, the other gear after it; None when one gear fits both poses or the path never
    turns by ``CUSP_MIN_TURN_RAD``.

    A goal facing back along the path's arrival (a dock or an aisle to be backed into) is met by
    no single-gear guess; the vehicle stops at the turn (a cusp) and changes gear there, which is
    where a driver would (on a straight path the cusp would leave a half turn on the spot). Each
    part is :func:`path_guess`'s drive at a fine resolution; the two are joined, the second's
    headings made continuous with the first's (the jump left at the cusp, pi less the turn, is
    stage 1's to remove), and the whole is sped up uniformly to fit ``GUESS_CAP_FRACTION`` of
    ``t_f_max_s``, resampled onto ``n_intervals`` equal intervals, and its steering rate-limited
    again at the final step.
    """
    start_reverse = gear_change_start_reverse(path_xy, m_points, start_heading_rad, goal_heading_rad)
    samples = sample_path(path_xy, max(3, m_points))
    cusp, turn_rad = sharpest_turn(samples)
    if start_reverse is None or turn_rad < CUSP_MIN_TURN_RAD:
        return None
    parts = []
    for piece, heading_rad, phi_rad, goal_rad, reverse in (
        (samples[: cusp + 1], start_heading_rad, start_phi_rad, None, start_reverse),
        (samples[cusp:], None, 0.0, goal_heading_rad, not start_reverse),
    ):
        parts.append(
            path_guess(
                piece, start_heading_rad=heading_rad, start_phi_rad=phi_rad, goal_heading_rad=goal_rad, vehicle=vehicle,
                n_intervals=GEAR_CHANGE_PART_INTERVALS, m_points=len(piece), reverse=reverse,
            )
        )
    first, second = parts
    second_states = second.states.copy()
    second_states[2] += 2.0 * math.pi * round((first.states[2, -1] - second_states[2, 0]) / (2.0 * math.pi))
    times = np.concatenate([np.linspace(0.0, first.t_f_s, GEAR_CHANGE_PART_INTERVALS + 1), first.t_f_s + np.linspace(0.0, second.t_f_s, GEAR_CHANGE_PART_INTERVALS + 1)[1:]])
    rows = np.hstack([first.states, second_states[:, 1:]])
    drive_s = first.t_f_s + second.t_f_s
    speed_up = max(1.0, drive_s / (GUESS_CAP_FRACTION * t_f_max_s))
    t_f_s = max(drive_s / speed_up, 1e-3)
    states = np.vstack([np.interp(np.linspace(0.0, drive_s, n_intervals + 1), times, row) for row in rows])
    states[3] = np.clip(states[3] * speed_up, vehicle.v_min_m_s, vehicle.v_max_m_s)
    states[3, 0] = states[3, -1] = 0.0
    dt_s = t_f_s / n_intervals
    states[4] = _rate_limited(states[4], start_phi_rad, 0.0, vehicle.omega_max_rad_s * dt_s)
    controls = np.vstack(
        [
            np.clip(np.diff(states[3]) / dt_s, -vehicle.a_max_m_s2, vehicle.a_max_m_s2),
            np.clip(np.diff(states[4]) / dt_s, -vehicle.omega_max_rad_s, vehicle.omega_max_rad_s),
        ]
    )
    return OcpGuess(states, controls, t_f_s)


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
    curve, arc, tangents = _guide_curve(path_xy, m_points)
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


def _aligned_could_be_quicker(path_xy: np.ndarray, instance: OcpInstance, answers: list[OcpSolution]) -> bool:
    """Whether stage 1 should try the aligned path: its least drive time fits the grid's t_f cap
    (the shortest path sized the grid; a longer detour waits for a longer one) and is below every
    stage-1 optimum found so far (none, or a slow reverse into an aisle).

    The least time is the jerk-limited one from rest to rest at full speed along the GVD polyline
    (:func:`~planner_core.lower_bound.s_curve_min_time_s`). It is no strict bound for stage 1, whose
    model has no jerk limit and whose trajectory cuts the polyline's corners (an aligned stage 1
    reached t_f 32.0 s against 33.4 s), but a looser one (0.9 of the length, no jerk limit) made
    the nominal warehouse floor and 5 of 120 hard starts run the attempt for nothing, with no J*
    gained (docs/benchmarks.md, session 10)."""
    vehicle = instance.vehicle
    least_s = s_curve_min_time_s(polyline_length_m(path_xy), vehicle.v_max_m_s, vehicle.a_max_m_s2, vehicle.jerk_max_m_s3)
    quickest_s = min((answer.t_f_s for answer in answers if answer.status == "optimal"), default=math.inf)
    return least_s <= instance.t_f_max_s and least_s < quickest_s


def _left_after(caps: IpoptCaps, spent: list[OcpSolution]) -> IpoptCaps:
    """What is left of a stage's caps after these attempts."""
    return caps.left_after(sum(s.iterations for s in spent), sum(s.cpu_time_s for s in spent), sum(s.wall_time_s for s in spent))


def _report(name: str, solution: OcpSolution) -> StageResult:
    """The result's ``stages[*]`` entry: the solution's statistics under the stage's name."""
    return StageResult(name=name, **{field: getattr(solution, field) for field in StageResult.model_fields if field != "name"})


def solve_method(
    method: str,
    instance: OcpInstance,
    path_xy: np.ndarray,
    *,
    n_intervals: int,
    n_intervals_stage1: int,
    m_points: int,
    obstacle_model: str,
    obstacle_slots: int,
    stage1_caps: IpoptCaps,
    stage2_caps: IpoptCaps,
    aligned_xy: np.ndarray | None = None,
) -> MethodOutcome:
    """Run ``method`` on one floor; ``path_xy`` is the GVD path and ``aligned_xy`` the one held to
    the poses' headings (:func:`planner_core.search.aligned_path`), both used by ``hierarchical`` only."""
    if method not in METHODS:
        raise ValueError(f"unknown method '{method}'; expected one of {METHODS}")
    n_slots = n_slots_for(len(instance.obstacles), obstacle_slots)
    n_vertices = n_vertices_bucket(instance.obstacles)
    stage1 = OcpStructure("simplified", n_intervals_stage1, n_slots, n_vertices, obstacle_model)
    stage2 = OcpStructure("full", n_intervals, n_slots, n_vertices, obstacle_model)
    vehicle = instance.vehicle
    straight = np.array([instance.start_xy, instance.goal_xy], dtype=float)
    guide = np.asarray(path_xy, dtype=float) if method == "hierarchical" else straight
    stages: list[StageResult] = []

    m_guide = m_points if method == "hierarchical" else 2
    guess_cpu_started = time.process_time()
    # The gear is decided once, from the poses as given: each guess rewrites the goal heading to
    # its equivalent, and on a tie the rounding of the rewritten one could flip a later decision.
    forward_rad, reverse_rad = path_gear_misfits_rad(guide, m_guide, instance.start_heading_rad, instance.goal_heading_rad)
    first_reverse = reverse_rad < forward_rad
    guess_cpu_s = time.process_time() - guess_cpu_started

    def timed_guess(build: Callable[[], OcpGuess | None]) -> OcpGuess | None:
        """A stage-1 warm start (or None); the goal heading becomes its end's equivalent, and its CPU time counts."""
        nonlocal guess_cpu_s
        started = time.process_time()
        guess = build()
        if guess is not None and instance.goal_heading_rad is not None:
            instance.goal_heading_rad = float(guess.states[2, -1])
        guess_cpu_s += time.process_time() - started
        return guess

    def along_guide() -> dict:
        """What every stage-1 guess along the guide is built from (the goal heading as it stands now)."""
        return {
            "start_heading_rad": instance.start_heading_rad,
            "start_phi_rad": instance.start_phi_rad,
            "goal_heading_rad": instance.goal_heading_rad,
            "vehicle": vehicle,
            "n_intervals": n_intervals_stage1,
            "m_points": m_guide,
            "t_f_max_s": instance.t_f_max_s,
        }

    def stage1_guess_at(steering_rate_factor: float, reverse: bool) -> OcpGuess:
        """The warm start along the guide in one gear."""
        return timed_guess(lambda: path_guess(guide, **along_guide(), steering_rate_factor=steering_rate_factor, reverse=reverse))

    stage1_guess = stage1_guess_at(1.0, first_reverse)
    # Stage 2's starts: (stage name, simplified-model trajectory, the goal heading it ended on).
    starts: list[tuple[str, OcpGuess, float | None]]
    if method == "direct":
        starts = [("stage-2", stage1_guess, instance.goal_heading_rad)]
    else:
        retries = method == "hierarchical"  # the baselines stay the paper's single attempts
        doubtful = retries and min(forward_rad, reverse_rad) > GEAR_RETRY_MISFIT_RAD
        first_gear_goal_rad = instance.goal_heading_rad
        answers: list[tuple[OcpSolution, float | None]] = []  # each attempt's answer and the goal heading its guess ended on
        aligned_answer: OcpSolution | None = None

        def attempt(name: str, guess: OcpGuess, max_iter: int | None = None, *, afresh: bool = False) -> None:
            """Stage 1 from ``guess`` within what is left of its caps (all of them ``afresh``), at most ``max_iter``."""
            caps = stage1_caps if afresh else _left_after(stage1_caps, [answer for answer, _ in answers])
            if max_iter is not None:
                caps = replace(caps, max_iter=min(caps.max_iter, max_iter))
            # Only caps that recur from floor to floor (the first attempt's, or all of them) keep their IPOPT instance.
            answer = solve_ocp(stage1, instance, guess, caps, cache_solver=afresh or not answers)
            stages.append(_report(name, answer))
            answers.append((answer, instance.goal_heading_rad))

        def has_optimum() -> bool:
            return any(answer.status == "optimal" for answer, _ in answers)

        def room_left() -> bool:
            """Whether stage 1's caps leave room for another attempt."""
            return _left_after(stage1_caps, [answer for answer, _ in answers]).exhausted_status() is None

        def go_on() -> bool:
            """Whether no attempt has an optimum yet and stage 1's caps leave room for another."""
            return not has_optimum() and room_left()

        other_gear = f"stage-1 ({'forward' if first_reverse else 'reverse'} guess)"
        attempt("stage-1", stage1_guess, GEAR_RETRY_ITERATIONS if doubtful else None)
        if doubtful and go_on():
            # The gear was doubtful and gave no quick optimum: the other gear, then (for poses that
            # want different gears at the two ends) the gear-change guess, then the first gear resumed.
            first = answers[0][0]
            attempt(other_gear, stage1_guess_at(1.0, not first_reverse), GEAR_RETRY_ITERATIONS)
            if go_on():
                instance.goal_heading_rad = first_gear_goal_rad
                change = timed_guess(lambda: gear_change_guess(guide, **along_guide()))
                if change is not None:
                    attempt("stage-1 (gear-change guess)", change, GEAR_RETRY_ITERATIONS)
            # A first gear stopped by its 80 iterations (not refused by IPOPT) goes on from its last
            # iterate (IPOPT restarts its barrier there): as briefly as the others when one of them
            # has an optimum to compare with (it may be slower but better), else with all that is left.
            if first.ipopt_status == "Maximum_Iterations_Exceeded" and room_left():
                instance.goal_heading_rad = first_gear_goal_rad
                attempt("stage-1 (resumed)", OcpGuess(first.states, first.controls, first.t_f_s), GEAR_RETRY_ITERATIONS if has_optimum() else None)
        # Only the GVD path turns: a straight guide gives the same guess at any steering rate.
        if retries and go_on():
            instance.goal_heading_rad = first_gear_goal_rad
            stage1_guess = stage1_guess_at(GUESS_STEERING_RATE_FACTOR, first_reverse)
            first_gear_goal_rad = instance.goal_heading_rad
            attempt("stage-1 (relaxed guess)", stage1_guess)
        if retries and not doubtful and go_on():
            attempt(other_gear, stage1_guess_at(1.0, not first_reverse), GEAR_RETRY_ITERATIONS)
        if retries and not has_optimum():
            # Every guess along the GVD path failed: the straight segment's guess (two-stage's), which
            # can lead round obstacles the path passes the other way, with a budget of its own.
            instance.goal_heading_rad = first_gear_goal_rad
            straight_guess = timed_guess(lambda: path_guess(straight, **{**along_guide(), "m_points": 2}))  # its gear from its own misfits
            # A path that is the straight segment (start and goal at one place) gave this guess already.
            if not (np.array_equal(straight_guess.states, stage1_guess.states) and straight_guess.t_f_s == stage1_guess.t_f_s):
                attempt(f"stage-1 {STRAIGHT_GUESS_TAG}", straight_guess, afresh=True)
        if retries and aligned_xy is not None and _aligned_could_be_quicker(aligned_xy, instance, [answer for answer, _ in answers]):
            # The GVD path that leaves and arrives along the poses' headings (the aisle entered from
            # its far end), with a budget of its own: when nothing converged, or the best optimum is
            # slower than the least time of driving it (a slow reverse into the aisle).
            instance.goal_heading_rad = first_gear_goal_rad
            aligned_guess = timed_guess(lambda: path_guess(aligned_xy, **along_guide()))
            attempt(f"stage-1 {ALIGNED_PATH_TAG}", aligned_guess, afresh=True)
            aligned_answer = answers[-1][0]
        optimal = [(answer, goal_rad) for answer, goal_rad in answers if answer.status == "optimal"]
        aligned = [item for item in optimal if item[0] is aligned_answer]
        others = [item for item in optimal if item[0] is not aligned_answer]
        if aligned and others:
            # Both routes converged: stage 2 decides between them, since stage 1's t_f misjudged the
            # pair (an aligned t_f shorter, and its J* 48.3 s against 36.5 s; docs/benchmarks.md).
            picks = [("stage-2", min(others, key=lambda item: item[0].t_f_s)), (f"stage-2 {ALIGNED_PATH_TAG}", aligned[0])]
        elif optimal:
            picks = [("stage-2", min(optimal, key=lambda item: item[0].t_f_s))]  # the earliest among equals
        else:
            picks = []
        # With no optimum, the first gear's last warm start goes on rather than an iterate of unknown quality.
        starts = [(name, OcpGuess(best.states, best.controls, best.t_f_s), goal_rad) for name, (best, goal_rad) in picks]
        starts = starts or [("stage-2", stage1_guess, first_gear_goal_rad)]
    finals: list[tuple[OcpSolution, float | None]] = []
    for name, chosen, goal_rad in starts:
        instance.goal_heading_rad = goal_rad
        guess_cpu_started = time.process_time()
        stage2_guess = full_guess_from_simple(chosen, n_intervals, vehicle)
        guess_cpu_s += time.process_time() - guess_cpu_started
        second = solve_ocp(stage2, instance, stage2_guess, stage2_caps)
        stages.append(_report(name, second))
        finals.append((second, goal_rad))
    solved = sorted((item for item in finals if item[0].status == "optimal"), key=lambda item: item[0].t_f_s)
    second, instance.goal_heading_rad = solved[0] if solved else finals[0]
    return MethodOutcome(second, stages, guess_cpu_s, tuple(answer for answer, _ in solved[1:]))

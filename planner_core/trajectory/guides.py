"""Guides for stage 1 where the GVD path gives none: a turning loop for legs too short to turn on,
and the sharpest turn of a path (where a gear change goes).

Not in the paper, which assumes a GVD path long enough to drive along (Sec. III-B). A vehicle that
must turn round where it stands (a mission starting on the stop of the lift it leaves by, facing
away) has a GVD path of zero length, on which every guess sits on one point and stage 1 fails;
:func:`turning_guide` gives it a loop to follow instead.
"""

from __future__ import annotations

import math

import numpy as np

from planner_core.map.geometry import polyline_length_m
from planner_core.trajectory.corridor import path_clearance_m
from planner_core.trajectory.headings import _heading_gap_rad
from planner_core.vehicle import VehicleProfile

# The sharpest turn is measured over this many path samples on each side of a sample.
CUSP_WINDOW_SAMPLES = 2
# A leg too short to turn on, whose poses' headings differ by TURN_GUIDE_MIN_TURN_RAD or more, is
# guided by a loop (:func:`turning_guide`) of TURN_GUIDE_SIZE_RADII least turning radii out and
# across, sampled at TURN_GUIDE_SAMPLES points.
TURN_GUIDE_MIN_TURN_RAD = math.pi / 4
TURN_GUIDE_SIZE_RADII = 2.0
TURN_GUIDE_SAMPLES = 41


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

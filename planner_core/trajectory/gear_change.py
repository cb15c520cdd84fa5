"""The stage-1 warm start that changes gear once, for poses that want different gears.

Not in the paper (Sec. III-B guesses a single forward drive). Departure, and why: a goal facing
back along the path's arrival (a dock or an aisle to be backed into) is met by no single-gear
guess, and stage 1 failed from both gears there; this guess drives the start's gear to the path's
sharpest turn (:func:`planner_core.trajectory.guides.sharpest_turn`), stops there (a cusp) and
drives the other gear on, which is where a driver would change gear.
"""

from __future__ import annotations

import math

import numpy as np

from planner_core.trajectory.guides import sharpest_turn
from planner_core.trajectory.headings import _end_gaps_rad
from planner_core.trajectory.ocp import OcpGuess
from planner_core.trajectory.warm_start import GUESS_CAP_FRACTION, _rate_limited, guide_curve, path_guess, sample_path
from planner_core.vehicle import VehicleProfile

# Each of the guess's two parts is driven on this many intervals before the whole is resampled.
GEAR_CHANGE_PART_INTERVALS = 200
# No gear change where the path turns less than this: on gentle bends the gear-change guess led to
# longer trips than a single gear (docs/benchmarks.md).
CUSP_MIN_TURN_RAD = math.pi / 3


def gear_change_start_reverse(
    path_xy: np.ndarray, m_points: int, start_heading_rad: float | None, goal_heading_rad: float | None
) -> bool | None:
    """When the start's heading fits one gear along the path and the goal's the other (a goal to be
    backed into, say), whether the start's is reverse; None when one gear fits both or a heading is free."""
    gaps = _end_gaps_rad(guide_curve(path_xy, m_points)[2], start_heading_rad, goal_heading_rad)
    if len(gaps) < 2 or (gaps[0][1] < gaps[0][0]) == (gaps[1][1] < gaps[1][0]):
        return None
    return bool(gaps[0][1] < gaps[0][0])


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
                piece,
                start_heading_rad=heading_rad,
                start_phi_rad=phi_rad,
                goal_heading_rad=goal_rad,
                vehicle=vehicle,
                n_intervals=GEAR_CHANGE_PART_INTERVALS,
                m_points=len(piece),
                reverse=reverse,
            )
        )
    first, second = parts
    second_states = second.states.copy()
    second_states[2] += 2.0 * math.pi * round((first.states[2, -1] - second_states[2, 0]) / (2.0 * math.pi))
    times = np.concatenate(
        [
            np.linspace(0.0, first.t_f_s, GEAR_CHANGE_PART_INTERVALS + 1),
            first.t_f_s + np.linspace(0.0, second.t_f_s, GEAR_CHANGE_PART_INTERVALS + 1)[1:],
        ]
    )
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

"""Heading arithmetic for the warm starts, and the choice of gear from the poses' headings.

Not in the paper, whose warm start (Sec. III-B) samples GVD nodes and drives forward. Departure,
and why: a start facing away from the path (or a goal to be reached facing back along it) is met
most cheaply in reverse, and a forward guess would open with a heading jump of up to pi that IPOPT
spends hundreds of iterations closing; so the gear whose headings miss the poses' least is taken
(:func:`_drives_in_reverse`).
"""

from __future__ import annotations

import math

import numpy as np


def unwrap_from(angles_rad: np.ndarray, reference_rad: float) -> np.ndarray:
    """Unwrap a heading sequence and shift it by 2*pi*k so that it starts nearest ``reference_rad``."""
    unwrapped = np.unwrap(angles_rad)
    return unwrapped + 2.0 * math.pi * round((reference_rad - unwrapped[0]) / (2.0 * math.pi))


def nearest_equivalent_heading(heading_rad: float, reference_rad: float) -> float:
    """``heading_rad + 2*pi*k`` closest to ``reference_rad``."""
    return heading_rad + 2.0 * math.pi * round((reference_rad - heading_rad) / (2.0 * math.pi))


def _heading_gap_rad(a_rad: float, b_rad: float) -> float:
    """The angle between two headings, in [0, pi]."""
    return abs((a_rad - b_rad + math.pi) % (2.0 * math.pi) - math.pi)


def _end_gaps_rad(
    segment_headings: np.ndarray, start_heading_rad: float | None, goal_heading_rad: float | None
) -> list[tuple[float, float]]:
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

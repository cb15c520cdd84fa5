"""A long leg whose end pose faces across or against the way: a manoeuvre of the real body there, the path between.

Not in the paper. Between poses farther apart than a parking manoeuvre
(``floor_solve.PARKING_REACH_RADII``) the rectangle model warm-starts along the GVD path in one
gear. A pose that faces away from the path, such as a robot parked facing the far wall of an
alcove whose opening is at its side, is left or reached only by backing and filling, which no
guess along the path holds (the office's pantry facing +x: every guess ended infeasible after 37-46
s of CPU). Such an end, when it has no room to turn, gets a route of the real body
(:class:`~planner_core.trajectory.parking.ParkingRoutes`, searched in a window round the manoeuvre)
between the pose and the first pose along the smoothed path, from ``MANOEUVRE_REACH_RADII``
turning radii on, with ``MANOEUVRE_END_ROOM_RADII`` of room, facing along it; the leg's route is
the start's manoeuvre, the path driven forward, and the goal's manoeuvre. The path is backed
instead where that needs fewer manoeuvres and fits every end that forward fits: Scenario 2's
level 2 from exit 3 to the lift at (1, 7) starts facing against the path, without room to turn,
and ends facing across it, with room. Driven forward, its route turned at the start, and stage 1
from it converged to a 158.5 s trip; backed, no end needs a manoeuvre, so no route is made, and
the guesses along the path give 62.8 s. Backing a leg that needs the same manoeuvres either way
was slower: into an alcove from the open, 106.9 s against 69.9 s.
"""

from __future__ import annotations

import math
import time

import numpy as np
import shapely

from planner_core.trajectory.headings import _heading_gap_rad, unwrap_from
from planner_core.trajectory.ocp.boxes import FreeSpace
from planner_core.trajectory.parking import ParkingRoutes, Route, RouteSource
from planner_core.trajectory.warm_start import GUESS_STEERING_RATE_FACTOR, guide_curve
from planner_core.vehicle import VehicleProfile

# A leg gets manoeuvres when, in either gear, an end's heading is more than this far from the
# path's direction there (a turn the drive along the path cannot make on the spot); the path is then
# driven (forward, or backed where that needs fewer manoeuvres), with a manoeuvre at each end that misfits it so.
MANOEUVRE_MISFIT_RAD = 0.4 * math.pi
# The manoeuvre ends at least this many least turning radii along the path (in steps of half a
# radius further on while the body is not clear, or has no room), but always within the path's
# first (or last) MANOEUVRE_MAX_FRACTION ...
MANOEUVRE_REACH_RADII = 4.0
# ... and where no obstacle is nearer its footprint centre than this many turning radii plus the
# half-diagonal: in the open, where stage 1 follows the path freely. The office's pantry: ending
# where one radius of room was left, J* 78 s and 2.2 s of CPU; with three, 51 s and 0.6 s (two: as
# one; four: 66 s). The alcove of the tests is the same with one to four.
MANOEUVRE_END_ROOM_RADII = 3.0
MANOEUVRE_MAX_FRACTION = 0.45
# The search stays within the box round both poses of a manoeuvre grown by this many radii.
WINDOW_RADII = 5.0
# Each manoeuvre's search gives up after this many expansions (per radius and direction).
MANOEUVRE_EXPANSIONS = 1500


class EndManoeuvres(RouteSource):
    """The leg's route with a manoeuvre at each end pose that faces away from the path (``path_xy``, smoothed as the
    warm start smooths it from ``m_points`` samples) and has no room to turn; none when neither does, or when a
    manoeuvre has no route. An end that faces away but has room gets none: the route starts (or ends) there on
    the heading it drives the path with, and stage 1 turns the body while it drives.

    Searched when first asked for (the grid's size or stage 1), at most once. Not raced against the guess along the path:
    such a leg is made only when that guess misfits an end in either gear.
    """

    race_with_path = False

    def __init__(
        self,
        path_xy: np.ndarray,
        start: tuple[float, float, float | None],
        goal: tuple[float, float, float | None],
        vehicle: VehicleProfile,
        space: FreeSpace,
        m_points: int,
    ) -> None:
        super().__init__()
        self.path_xy, self.start, self.goal = path_xy, start, goal
        self.vehicle, self.space, self.m_points = vehicle, space, m_points
        self.searched = False

    def _search_next(self) -> bool:
        if self.searched:
            return False
        self.searched = True
        started = time.process_time()
        route = self._route()
        self.cpu_time_s += time.process_time() - started
        if route is None:
            return False
        self.found.append(route)
        return True

    def _route(self) -> Route | None:
        """The start's manoeuvre (if any), the path driven forward or backed, the goal's manoeuvre (if any)."""
        curve, arc, tangents = guide_curve(self.path_xy, self.m_points)
        radius_m = self.vehicle.min_turning_radius_m
        start_heading, goal_heading = self.start[2], self.goal[2]
        forward = [_misfit_rad(start_heading, float(tangents[0])), _misfit_rad(goal_heading, float(tangents[-1]))]
        backward = [_misfit_rad(start_heading, float(tangents[0]) + math.pi), _misfit_rad(goal_heading, float(tangents[-1]) + math.pi)]
        if min(max(forward), max(backward)) <= MANOEUVRE_MISFIT_RAD:
            return None  # the path driven in one gear or the other fits both ends: hierarchical's guesses along it serve
        ends = (self.start, self.goal)
        # Room is looked for only at an end that some gear misfits.
        rooms = [max(f, b) <= MANOEUVRE_MISFIT_RAD or self._has_room_to_turn(end) for f, b, end in zip(forward, backward, ends)]
        turns_forward, turns_backward = (
            [misfit > MANOEUVRE_MISFIT_RAD and not room for misfit, room in zip(misfits, rooms)] for misfits in (forward, backward)
        )
        # Backed only where that needs fewer manoeuvres and fits every end that forward fits.
        backed = sum(turns_backward) < sum(turns_forward) and all(
            b <= MANOEUVRE_MISFIT_RAD for f, b in zip(forward, backward) if f <= MANOEUVRE_MISFIT_RAD
        )
        gear = -1.0 if backed else 1.0
        if backed:
            tangents = tangents + math.pi
        turn_at_start, turn_at_goal = turns_backward if backed else turns_forward
        if not (turn_at_start or turn_at_goal):
            return None  # in the open: stage 1 turns while it drives
        first, last = 0, len(curve) - 1
        pieces: list[Route] = []
        if turn_at_start:
            first = self._clear_index(curve, arc, tangents, radius_m, forward=True)
            if first is None:
                return None
            manoeuvre = self._manoeuvre((self.start[0], self.start[1], start_heading), _pose(curve, tangents, first))
            if manoeuvre is None:
                return None
            pieces.append(manoeuvre)
        goal_manoeuvre = None
        if turn_at_goal:
            last = self._clear_index(curve, arc, tangents, radius_m, forward=False)
            if last is None or last <= first:
                return None
            goal_manoeuvre = self._manoeuvre(_pose(curve, tangents, last), (self.goal[0], self.goal[1], goal_heading))
            if goal_manoeuvre is None:
                return None
        middle = np.column_stack([curve[first : last + 1], tangents[first : last + 1]])
        if len(middle) >= 2:
            pieces.append(Route(middle, np.full(len(middle) - 1, gear), np.full(len(middle), GUESS_STEERING_RATE_FACTOR)))
        if goal_manoeuvre is not None:
            pieces.append(goal_manoeuvre)
        return _joined(pieces)

    def _has_room_to_turn(self, pose: tuple[float, float, float | None], radii: float = 1.0) -> bool:
        """Whether every part is farther from the pose's footprint centre than ``radii`` least turning radii plus the
        half-diagonal: room for the body to turn while it drives (the paper's open floors), where an alcove has none."""
        vehicle = self.vehicle
        if pose[2] is None:
            return True
        centre = shapely.Point(*vehicle.footprint_centre(pose[0], pose[1], pose[2]))
        nearest_m = float(shapely.distance(centre, self.space.polygons).min())
        return nearest_m > radii * vehicle.min_turning_radius_m + vehicle.half_diagonal_m

    def _clear_index(self, curve: np.ndarray, arc: np.ndarray, tangents: np.ndarray, radius_m: float, *, forward: bool) -> int | None:
        """The index of the curve's pose where the manoeuvre ends (``forward``: from the start; else from the goal): the
        first from ``MANOEUVRE_REACH_RADII`` radii on, in steps of half a radius, with ``MANOEUVRE_END_ROOM_RADII`` of
        room, else the first whose body is clear, within ``MANOEUVRE_MAX_FRACTION`` of the path; None without either."""
        length_m = float(arc[-1])
        reach_m = MANOEUVRE_REACH_RADII * radius_m
        first_clear = None
        while reach_m <= MANOEUVRE_MAX_FRACTION * length_m:
            at_m = reach_m if forward else length_m - reach_m
            index = int(np.clip(np.searchsorted(arc, at_m), 1, len(arc) - 2))
            pose = _pose(curve, tangents, index)
            if self.space.body_is_free(self.vehicle, *pose):
                if self._has_room_to_turn(pose, MANOEUVRE_END_ROOM_RADII):
                    return index
                first_clear = index if first_clear is None else first_clear
            reach_m += 0.5 * radius_m
        return first_clear

    def _manoeuvre(self, start: tuple[float, float, float], goal: tuple[float, float, float]) -> Route | None:
        """The real body's route between two poses, searched in the window round both."""
        margin_m = WINDOW_RADII * self.vehicle.min_turning_radius_m
        window = (
            min(start[0], goal[0]) - margin_m,
            min(start[1], goal[1]) - margin_m,
            max(start[0], goal[0]) + margin_m,
            max(start[1], goal[1]) + margin_m,
        )
        routes = ParkingRoutes(start, goal, self.vehicle, self.space, max_expansions=MANOEUVRE_EXPANSIONS, window=window)
        return routes.first()


def _misfit_rad(heading_rad: float | None, tangent_rad: float) -> float:
    """How far a pose's heading is from the path's direction (0 for a free heading)."""
    return 0.0 if heading_rad is None else _heading_gap_rad(heading_rad, tangent_rad)


def _pose(curve: np.ndarray, tangents: np.ndarray, index: int) -> tuple[float, float, float]:
    return float(curve[index, 0]), float(curve[index, 1]), float(tangents[index])


def _joined(pieces: list[Route]) -> Route:
    """One route through pieces that meet end to start (each later piece's first pose dropped), headings unwrapped."""
    poses = np.vstack([pieces[0].poses, *(piece.poses[1:] for piece in pieces[1:])])
    gears = np.concatenate([piece.gears for piece in pieces])
    factors = [np.ones(len(piece.poses)) if piece.steering_rate_factors is None else piece.steering_rate_factors for piece in pieces]
    poses[:, 2] = unwrap_from(poses[:, 2], float(poses[0, 2]))
    return Route(poses, gears, np.concatenate([factors[0], *(f[1:] for f in factors[1:])]))

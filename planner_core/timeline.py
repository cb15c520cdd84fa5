"""A mission's timeline: every drive and ride in travel order, with start and end times.

A drive lasts its floor's J* (the OCP's minimum time, rest to rest); a ride lasts its connector's
``wait_s + 2 door_s + per_level_s * levels``. Times run from the mission's start [s].
"""

from __future__ import annotations

import itertools

from planner_core.errors import PlannerError
from planner_core.map.building import Building
from planner_core.tasks import MissionResult, Ride, TimelineEvent


class NoTimelineError(PlannerError):
    """The result has no timeline: a floor without a trajectory, or a plan stored before rides were."""


def rides_of(building: Building, driven_levels: list[int], exits: list[str]) -> list[Ride]:
    """The rides between consecutive driven floors, timed by their connectors.

    ``exits`` has one connector per level change; a connector taken twice in a row is one ride
    over both levels (the vehicle stays in the cabin and drives nothing on the level between), so
    there is one ride per run of equal exits, and one fewer than the floors driven.
    """
    order = building.levels()
    runs = [connector for connector, _ in itertools.groupby(exits)]
    rides = []
    for connector_id, here, there in zip(runs, driven_levels[:-1], driven_levels[1:]):
        passed = abs(order.index(there) - order.index(here))
        timing = building.connector(connector_id).timing
        rides.append(Ride(connector=connector_id, from_level=here, to_level=there, levels=passed, duration_s=timing.ride_s(passed)))
    return rides


def mission_timeline(result: MissionResult) -> list[TimelineEvent]:
    """The drives and rides of ``result`` end to end; :class:`NoTimelineError` when a floor has no J*."""
    unsolved = [floor.level for floor in result.floors if floor.j_star is None]
    if unsolved:
        raise NoTimelineError(f"level(s) {', '.join(map(str, unsolved))} have no trajectory, so no timeline", subject="floors")
    if len(result.rides) != len(result.floors) - 1:
        raise NoTimelineError("the job was planned before rides were recorded; submit it again for a timeline", subject="rides")
    events: list[TimelineEvent] = []
    clock_s = 0.0
    for index, floor in enumerate(result.floors):
        drive_s = floor.j_star or 0.0
        events.append(TimelineEvent(kind="drive", level=floor.level, start_s=clock_s, end_s=clock_s + drive_s))
        clock_s += drive_s
        if index < len(result.rides):
            ride = result.rides[index]
            events.append(
                TimelineEvent(
                    kind="ride",
                    connector=ride.connector,
                    from_level=ride.from_level,
                    to_level=ride.to_level,
                    start_s=clock_s,
                    end_s=clock_s + ride.duration_s,
                )
            )
            clock_s += ride.duration_s
    return events

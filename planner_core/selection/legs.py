"""Legs of a mission: the floors of its level chain and every drive on them, searched once.

A leg is the drive on one level between two terminals: the start, the goal, or a connector's
stop. Every plan is a sequence of legs, so :class:`LegTable` searches the legs leaving each
(level, arrival) once, all departures in one search, and plans are summed from the table.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np

from planner_core.errors import InvalidBuildingError, InvalidMissionError, NoFeasiblePlanError
from planner_core.map.building import Building, Connector, Mission, Pose
from planner_core.map.floor_map import FloorMap, check_point_free, check_pose_free, inflation_radius_m, prepare_floor
from planner_core.map.gvd import Gvd, floor_gvd
from planner_core.selection.openness import OpennessParameters, node_openness
from planner_core.selection.passages import narrowest_passage
from planner_core.selection.search import SEPARATE_REGIONS, GvdPath, connect_point, shortest_paths
from planner_core.trajectory.verify import BOUND_TOLERANCE
from planner_core.vehicle import VehicleProfile

# Terminal names that no connector id can take (ids are user strings, so plain words could clash).
START, GOAL = "<start>", "<goal>"


@dataclass(frozen=True)
class LegCost:
    """What a leg adds to a plan: its path and its share of the openness sum."""

    path: GvdPath
    openness_sum_m: float
    node_count: int


@dataclass
class LegTable:
    """The floors of a mission's level chain and their legs, each searched at most once."""

    building: Building
    mission: Mission
    chain: list[int]
    candidates: list[list[str]]
    floor_maps: dict[int, FloorMap]
    gvds: dict[int, Gvd]
    openness: OpennessParameters
    vehicle: VehicleProfile = field(default_factory=VehicleProfile)
    collision_model: str = "disc"
    radius_m: float = 0.0  # what the floors were grown by (floor_map.inflation_radius_m)
    _legs: dict[tuple[int, str, str], LegCost | str] = field(default_factory=dict)
    _searches: dict[tuple, list[LegCost | str]] = field(default_factory=dict)
    _link_cache: dict[tuple, list[tuple[int, float]]] = field(default_factory=dict)
    # The legs whose ends lie in separate free regions: their level and ends, for explained().
    _apart: dict[str, tuple[int, tuple[float, float], tuple[float, float]]] = field(default_factory=dict)

    def pose(self, level: int, terminal: str) -> Pose:
        """The start, the goal or a connector's stop on ``level`` as a pose."""
        if terminal == START:
            return self.mission.start
        if terminal == GOAL:
            return self.mission.goal
        stop = self.building.connector(terminal).stop_on(level)
        assert stop is not None, "candidates only hold connectors serving both levels"
        return Pose(level=level, x=stop.x, y=stop.y, heading=stop.heading)

    def leg(self, index: int, arrival: str, departure: str) -> LegCost | str:
        """The leg on ``chain[index]`` from ``arrival`` to ``departure``, or why there is none."""
        key = (index, arrival, departure)
        if key not in self._legs:
            self._search_from(index, arrival)
        return self._legs[key]

    def _search_from(self, index: int, arrival: str) -> None:
        """Search every leg leaving ``arrival`` on ``chain[index]`` at once (one search per source).

        Floors with the same content share their searches: tall buildings repeat a few layouts.
        """
        level = self.chain[index]
        floor_map = self.floor_maps[level]
        departures = [d for d in self.departures(index) if d != arrival]
        source = self.pose(level, arrival)
        targets = [(pose.x, pose.y) for pose in (self.pose(level, d) for d in departures)]
        memo_key = (floor_map.content_hash, (source.x, source.y), tuple(targets))
        if memo_key not in self._searches:
            links = [self._links(level, point) for point in [(source.x, source.y), *targets]]
            paths = shortest_paths(self.gvds[level], (source.x, source.y), links[0], targets, links[1:])
            costs: list[LegCost | str] = []
            for path in paths:
                if isinstance(path, str):
                    costs.append(path)
                else:
                    values = node_openness(path.node_clearance_m, self.openness)
                    costs.append(LegCost(path, float(values.sum()), int(values.size)))
            self._searches[memo_key] = costs
        for departure, target, cost in zip(departures, targets, self._searches[memo_key]):
            if isinstance(cost, str) and SEPARATE_REGIONS in cost:
                self._apart[f"level {level}: {cost}"] = (level, (source.x, source.y), target)
            self._legs[(index, arrival, departure)] = f"level {level}: {cost}" if isinstance(cost, str) else cost

    def explained(self, reason: str) -> str:
        """A leg's reason, with the passage too narrow for the grown body where its ends lie in separate free regions.

        Computed only for a refusal (on the raw floor's GVD, :mod:`planner_core.selection.passages`), not for every
        candidate leg an exit selection meets on its way to a plan that can be driven."""
        if reason not in self._apart:
            return reason
        level, source, target = self._apart[reason]
        passage = narrowest_passage(self.building.floor(level), source, target)
        needed_m = 2 * self.radius_m
        if passage is None or passage.width_m >= needed_m:
            return reason
        grown = f"where the {self.collision_model} model's map, grown by {self.radius_m:.3f} m, needs {needed_m:.2f} m"
        text = (
            f"{reason}; the widest way between them narrows to {passage.width_m:.2f} m at ({passage.x_m:.2f}, {passage.y_m:.2f}), {grown}"
        )
        if self.collision_model == "disc" and passage.width_m > self.vehicle.width_m:
            text += f" (the vehicle's rectangle is {self.vehicle.width_m:g} m wide: collision_model 'rectangle' may pass it)"
        return text

    def _links(self, level: int, point: tuple[float, float]) -> list[tuple[int, float]]:
        """A terminal's links onto the GVD, computed once per floor layout and point."""
        key = (self.floor_maps[level].content_hash, point)
        if key not in self._link_cache:
            self._link_cache[key] = connect_point(self.gvds[level], self.floor_maps[level], np.asarray(point))
        return self._link_cache[key]

    def arrivals(self, index: int) -> list[str]:
        """Where the vehicle can appear on ``chain[index]``."""
        return [START] if index == 0 else self.candidates[index - 1]

    def departures(self, index: int) -> list[str]:
        """Where the vehicle can leave ``chain[index]``."""
        return [GOAL] if index == len(self.chain) - 1 else self.candidates[index]


def level_chain(building: Building, mission: Mission) -> list[int]:
    """The levels driven through, from the start's level to the goal's, in travel order."""
    mission = mission.resolved(building)
    levels = building.levels()
    for name, pose in (("start", mission.start), ("goal", mission.goal)):
        if pose.level not in levels:
            raise InvalidMissionError(f"{name} is on level {pose.level}, which the building does not have", subject=name)
    low, high = sorted((mission.start.level, mission.goal.level))
    chain = [level for level in levels if low <= level <= high]
    return chain if mission.start.level <= mission.goal.level else chain[::-1]


def check_mission_poses(building: Building, mission: Mission) -> None:
    """Refuse a mission no vehicle can start: a level the building lacks, a pose off its floor or
    inside an obstacle (what depends on the vehicle, its room from the walls, is left to the solve)."""
    mission = mission.resolved(building)
    level_chain(building, mission)
    for name, pose in (("start", mission.start), ("goal", mission.goal)):
        check_point_free(prepare_floor(building.floor(pose.level), 0.0), pose.x, pose.y, what=name)


def start_steering_refusal(phi_rad: float, vehicle: VehicleProfile) -> str | None:
    """Why no trajectory can start with this steering angle, or None when the vehicle can have it."""
    if abs(phi_rad) > vehicle.phi_max_rad + BOUND_TOLERANCE:
        return f"the start's steering angle phi = {phi_rad:.6g} rad is beyond the vehicle's phi_max_rad = {vehicle.phi_max_rad:.6g}"
    return None


def check_start_steering(mission: Mission, vehicle: VehicleProfile) -> None:
    """Refuse a start whose steering angle the vehicle cannot have (no trajectory starts there)."""
    refusal = start_steering_refusal(mission.start.phi, vehicle)
    if refusal is not None:
        raise InvalidMissionError(refusal, subject="start.phi")


def build_leg_table(
    building: Building,
    mission: Mission,
    vehicle: VehicleProfile | None = None,
    openness: OpennessParameters | None = None,
    collision_model: str = "disc",
) -> LegTable:
    """Validate the mission against the building and the vehicle, and prepare every floor of its level chain.

    Places the mission names are resolved here: every search and plan starts from this table.
    """
    mission = mission.resolved(building)
    vehicle = vehicle or VehicleProfile()
    check_start_steering(mission, vehicle)
    radius_m = inflation_radius_m(building, vehicle, collision_model)
    chain = level_chain(building, mission)
    floor_maps = {level: prepare_floor(building.floor(level), radius_m) for level in chain}
    for what, pose in (("start", mission.start), ("goal", mission.goal)):
        check_pose_free(floor_maps[pose.level], pose.x, pose.y, pose.heading, vehicle, what=what, collision_model=collision_model)
    candidates: list[list[str]] = []
    for here, there in itertools.pairwise(chain):
        serving = [c for c in building.connectors if c.stop_on(here) and c.stop_on(there)]
        if not serving:
            raise NoFeasiblePlanError(f"no connector joins level {here} to level {there}", subject=f"level {here}", reasons=[])
        for connector in serving:
            for level in (here, there):
                check_stop(floor_maps[level], connector, level)
        candidates.append([c.id for c in serving])
    gvds = {level: floor_gvd(floor_maps[level]) for level in chain}
    return LegTable(
        building, mission, chain, candidates, floor_maps, gvds, openness or OpennessParameters(), vehicle, collision_model, radius_m
    )


def check_stop(floor_map: FloorMap, connector: Connector, level: int) -> None:
    """A connector's stop on a level must be free (its rear axle: a stop whose footprint centre is not
    free for some vehicle leaves that vehicle's plans through it infeasible, not the building invalid)."""
    stop = connector.stop_on(level)
    assert stop is not None
    try:
        check_point_free(floor_map, stop.x, stop.y, what=f"connector '{connector.id}' stop")
    except InvalidMissionError as error:
        raise InvalidBuildingError(str(error), subject=connector.id) from error


@dataclass(frozen=True)
class PlanValue:
    """A plan's legs (driven ones only) and objectives, or the reason it is infeasible."""

    exits: tuple[str, ...]
    legs: tuple[tuple[int, str, str], ...] = ()
    length_m: float = math.nan
    openness_sum_m: float = 0.0
    node_count: int = 0
    reason: str | None = None


def evaluate(table: LegTable, exits: tuple[str, ...]) -> PlanValue:
    """Sum a plan's legs; a repeated connector drives nothing on the level in between."""
    terminals = (START, *exits, GOAL)
    driven: list[tuple[int, str, str]] = []
    length_m, openness_sum_m, node_count = 0.0, 0.0, 0
    for index in range(len(table.chain)):
        arrival, departure = terminals[index], terminals[index + 1]
        if arrival == departure:
            continue
        cost = table.leg(index, arrival, departure)
        if isinstance(cost, str):
            return PlanValue(exits, reason=cost)
        driven.append((index, arrival, departure))
        length_m += cost.path.length_m
        openness_sum_m += cost.openness_sum_m
        node_count += cost.node_count
    return PlanValue(exits, tuple(driven), length_m, openness_sum_m, node_count)


def plans_total(table: LegTable) -> int:
    """How many plans the connectors allow, feasible or not."""
    return math.prod(len(c) for c in table.candidates)

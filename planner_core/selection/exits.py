"""Exit plans across floors and their selection (paper, Algorithm 1 and Table II).

Travelling from level ``s`` to level ``g`` the vehicle leaves every level between them once; a
plan names the connector used to leave each of those levels, in order. Using the same connector
twice in a row means staying in it: nothing is driven on the level in between (paper, Scenario
2, plan (1, 1)). Each floor's legs (pose to stop, stop to stop, stop to pose) are searched once
and shared by every plan, so evaluating many plans costs little. Small plan sets are enumerated
(cases numbered as in Table II); large ones go to the exact label-setting search of
:mod:`planner_core.selection.label_setting`.
"""

from __future__ import annotations

import itertools

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from planner_core.errors import NoFeasiblePlanError
from planner_core.map.building import Building, Mission, Pose
from planner_core.map.floor_map import inflation_radius_m, prepare_floor
from planner_core.map.gvd import Gvd, floor_gvd
from planner_core.selection.label_setting import pareto_plans
from planner_core.selection.legs import LegTable, PlanValue, build_leg_table, check_stop, evaluate, plans_total
from planner_core.selection.openness import OpennessParameters, openness_from_sum
from planner_core.selection.pareto import Rule, RuleWeights, choose, pareto_mask
from planner_core.timeline import rides_of
from planner_core.trajectory.lower_bound import min_time_s
from planner_core.vehicle import VehicleProfile

# Enumeration answers with every plan and its leg paths; past this many, the label-setting
# search answers with the front alone (10 levels x 3 lifts enumerated took 43 s and 1.2 GB).
ENUMERATION_LIMIT = 2_000


class Leg(BaseModel):
    """The drive on one level: from a pose to a pose along a GVD path [m]."""

    model_config = ConfigDict(populate_by_name=True)

    level: int
    from_pose: Pose = Field(alias="from")
    to: Pose
    length_m: float
    path: list[tuple[float, float]]


class ExitOption(BaseModel):
    """One feasible exit plan with its objectives (a row of Table II)."""

    case: int
    exits: list[str]
    length_m: float
    openness: float
    time_s: float = Field(
        description="Estimated mission time [s]: each leg's rest-to-rest time over its GVD length at the vehicle's limits, plus the rides "
        "(connector timing). What rule 'fastest' minimises."
    )
    pareto_optimal: bool
    legs: list[Leg]


class InfeasiblePlan(BaseModel):
    """A plan that cannot be driven, and why."""

    exits: list[str]
    reason: str


class ExitSelection(BaseModel):
    """Every option, the Pareto front (case numbers) and the case the rule chose."""

    options: list[ExitOption]
    pareto_front: list[int]
    chosen: int
    rule: Rule
    plans_total: int
    search: str = Field(description="'enumeration' (every plan listed) or 'label-setting' (only the front listed)")
    infeasible: list[InfeasiblePlan] = Field(default_factory=list)

    def chosen_option(self) -> ExitOption:
        """The option the rule chose."""
        return next(option for option in self.options if option.case == self.chosen)


def select_exits(
    building: Building,
    mission: Mission,
    *,
    vehicle: VehicleProfile | None = None,
    openness: OpennessParameters | None = None,
    rule: Rule = "utopia",
    weights: RuleWeights | None = None,
    enumeration_limit: int = ENUMERATION_LIMIT,
    comparison_limit: int | None = None,
    collision_model: str = "disc",
) -> ExitSelection:
    """Every exit plan with length and openness, the Pareto front and the rule's choice.

    Up to ``enumeration_limit`` plans are enumerated; beyond, the label-setting search finds the
    front, within ``comparison_limit`` dominance comparisons (default
    :data:`~planner_core.selection.label_setting.COMPARISON_LIMIT`; beyond, :class:`SearchTooLargeError`).
    The floors are grown for ``collision_model`` (:func:`~planner_core.map.floor_map.inflation_radius_m`).
    """
    table = build_leg_table(building, mission, vehicle, openness, collision_model)
    total = plans_total(table)
    if total <= enumeration_limit:
        values = [evaluate(table, exits) for exits in itertools.product(*table.candidates)]
        search = "enumeration"
    else:
        values = pareto_plans(table, comparison_limit)
        search = "label-setting"
    feasible = [value for value in values if value.reason is None]
    infeasible = [InfeasiblePlan(exits=list(v.exits), reason=v.reason or "") for v in values if v.reason is not None]
    if not feasible:
        raise NoFeasiblePlanError(
            f"none of the {total} exit plans from level {table.chain[0]} to level {table.chain[-1]} can be driven",
            subject="mission",
            reasons=[f"{list(p.exits)}: {table.explained(p.reason)}" for p in infeasible],
        )
    params = table.openness
    lengths = np.array([v.length_m for v in feasible])
    opens = np.array([_plan_openness(v, params) for v in feasible])
    legs = [_legs(table, value) for value in feasible]
    times = np.array(
        [estimated_time_s(building, plan_legs, value.exits, vehicle or VehicleProfile()) for plan_legs, value in zip(legs, feasible)]
    )
    on_front = pareto_mask(lengths, opens)
    chosen_index = choose(lengths, opens, rule, weights, times)
    options = [
        ExitOption(
            case=case,
            exits=list(value.exits),
            length_m=float(lengths[case - 1]),
            openness=float(opens[case - 1]),
            time_s=float(times[case - 1]),
            pareto_optimal=bool(on_front[case - 1]),
            legs=legs[case - 1],
        )
        for case, value in enumerate(feasible, start=1)
    ]
    return ExitSelection(
        options=options,
        pareto_front=[option.case for option in options if option.pareto_optimal],
        chosen=chosen_index + 1,
        rule=rule,
        plans_total=total,
        search=search,
        infeasible=infeasible,
    )


def evaluate_plan(
    building: Building,
    mission: Mission,
    exits: list[str],
    *,
    vehicle: VehicleProfile | None = None,
    openness: OpennessParameters | None = None,
    collision_model: str = "disc",
) -> ExitOption:
    """An explicit plan as an option (case 1); :class:`NoFeasiblePlanError` when it cannot be driven."""
    table = build_leg_table(building, mission, vehicle, openness, collision_model)
    if len(exits) != len(table.candidates):
        raise NoFeasiblePlanError(
            f"a plan from level {table.chain[0]} to level {table.chain[-1]} names {len(table.candidates)} connector(s), got {len(exits)}",
            subject="exits",
        )
    for index, connector_id in enumerate(exits):
        if connector_id not in table.candidates[index]:
            raise NoFeasiblePlanError(
                f"connector '{connector_id}' does not join level {table.chain[index]} to level {table.chain[index + 1]}",
                subject=connector_id,
            )
    value = evaluate(table, tuple(exits))
    if value.reason is not None:
        reason = table.explained(value.reason)
        raise NoFeasiblePlanError(f"plan {exits} cannot be driven: {reason}", subject="exits", reasons=[reason])
    legs = _legs(table, value)
    return ExitOption(
        case=1,
        exits=list(exits),
        length_m=value.length_m,
        openness=_plan_openness(value, table.openness),
        time_s=estimated_time_s(building, legs, list(exits), vehicle or VehicleProfile()),
        pareto_optimal=True,
        legs=legs,
    )


def estimated_time_s(building: Building, legs: list[Leg], exits: list[str], vehicle: VehicleProfile) -> float:
    """A plan's estimated mission time [s]: each leg driven rest to rest along its GVD length at the
    vehicle's speed, acceleration and jerk limits (an S-curve, no turns), plus each ride's timing.

    It ignores turning and steering, so it underestimates twisty legs; ``docs/benchmarks.md``
    measures how well it ranks plans against the solved J*.
    """
    drive_s = sum(min_time_s(leg.length_m, vehicle.v_max_m_s, vehicle.a_max_m_s2, vehicle.jerk_max_m_s3) for leg in legs)
    return drive_s + sum(ride.duration_s for ride in rides_of(building, [leg.level for leg in legs], exits))


def prepare_building_gvds(building: Building, vehicle: VehicleProfile | None = None, collision_model: str = "disc") -> dict[int, Gvd]:
    """Compute (and cache) every floor's GVD, checking that each connector stop is usable."""
    radius_m = inflation_radius_m(building, vehicle or VehicleProfile(), collision_model)
    floor_maps = {floor.level: prepare_floor(floor, radius_m) for floor in building.floors}
    for connector in building.connectors:
        for stop in connector.stops:
            check_stop(floor_maps[stop.level], connector, stop.level)
    return {level: floor_gvd(floor_map) for level, floor_map in floor_maps.items()}


def _plan_openness(value: PlanValue, parameters: OpennessParameters) -> float:
    if value.node_count == 0:
        return -1.0  # a plan that touches no GVD node has no openness evidence: treat it as closed
    return openness_from_sum(value.openness_sum_m, value.node_count, parameters)


def _legs(table: LegTable, value: PlanValue) -> list[Leg]:
    legs = []
    for index, arrival, departure in value.legs:
        cost = table.leg(index, arrival, departure)
        assert not isinstance(cost, str)
        level = table.chain[index]
        legs.append(
            Leg(
                level=level,
                from_pose=table.pose(level, arrival),
                to=table.pose(level, departure),
                length_m=cost.path.length_m,
                path=cost.path.points.tolist(),
            )
        )
    return legs

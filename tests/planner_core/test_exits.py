"""Exit plans on the scenarios and on small hand-made buildings: counts, legs, objectives, refusals."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest

from planner_core.errors import InvalidBuildingError, InvalidMissionError, NoFeasiblePlanError
from planner_core.map.building import Building, Mission, load_scenario
from planner_core.map.floor_map import prepare_floor
from planner_core.map.gvd import floor_gvd
from planner_core.selection.exits import evaluate_plan, select_exits
from planner_core.selection.openness import OpennessParameters, path_openness
from planner_core.vehicle import VehicleProfile
from tests.planner_core.strategies import building_dict

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
RADIUS_M = VehicleProfile().half_diagonal_m


def _scenario(name: str):
    scenario = load_scenario(SCENARIOS / f"{name}.json")
    return scenario.building(), scenario.mission


def _mission(start_level: int, start_xy, goal_level: int, goal_xy) -> Mission:
    return Mission.model_validate(
        {
            "start": {"level": start_level, "x": start_xy[0], "y": start_xy[1], "heading": 0.0},
            "goal": {"level": goal_level, "x": goal_xy[0], "y": goal_xy[1], "heading": 0.0},
        }
    )


def _check_options(building: Building, mission: Mission, selection) -> None:
    """Every leg joins its poses by a free polyline of its stated length; objectives add up."""
    params = OpennessParameters()
    for option in selection.options:
        clearances = []
        for leg in option.legs:
            floor_map = prepare_floor(building.floor(leg.level), RADIUS_M)
            path = np.array(leg.path)
            assert tuple(path[0]) == (leg.from_pose.x, leg.from_pose.y)
            assert tuple(path[-1]) == (leg.to.x, leg.to.y)
            assert floor_map.segments_free(path[:-1], path[1:]).all()
            assert leg.length_m == pytest.approx(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
            clearances.extend(floor_map.clearance(path[1:-1]))  # the GVD nodes, not the poses
        assert option.length_m == pytest.approx(sum(leg.length_m for leg in option.legs))
        assert option.openness == pytest.approx(path_openness(np.array(clearances), params))
        first, last = option.legs[0], option.legs[-1]
        assert (first.level, first.from_pose.x, first.from_pose.y) == (mission.start.level, mission.start.x, mission.start.y)
        assert (last.level, last.to.x, last.to.y) == (mission.goal.level, mission.goal.x, mission.goal.y)


def test_scenario_one_has_four_plans_and_chooses_exit_one_then_two():
    building, mission = _scenario("scenario-1")
    selection = select_exits(building, mission)
    assert [option.exits for option in selection.options] == [list(plan) for plan in itertools.product(["exit-1", "exit-2"], repeat=2)]
    assert selection.chosen_option().exits == ["exit-1", "exit-2"]  # the paper's choice (1, 2)
    assert selection.pareto_front == [selection.chosen]
    _check_options(building, mission, selection)


def test_scenario_two_has_sixteen_plans_and_same_lift_twice_drives_nothing_on_level_two():
    building, mission = _scenario("scenario-2")
    selection = select_exits(building, mission)
    assert len(selection.options) == 16 and selection.plans_total == 16 and not selection.infeasible
    for option in selection.options:
        levels = [leg.level for leg in option.legs]
        if option.exits[0] == option.exits[1]:
            assert levels == [3, 1]
        else:
            assert levels == [3, 2, 1]
    assert selection.chosen in selection.pareto_front
    _check_options(building, mission, selection)


def test_same_floor_mission_is_one_plan_without_connectors():
    building, mission = _scenario("warehouse-one-floor")
    selection = select_exits(building, mission)
    assert len(selection.options) == 1
    assert selection.options[0].exits == [] and [leg.level for leg in selection.options[0].legs] == [0]
    _check_options(building, mission, selection)


def test_upward_mission_uses_only_connectors_serving_both_levels_and_each_ramp_stop():
    building, mission = _scenario("hospital-upward")
    selection = select_exits(building, mission)
    plans = {tuple(option.exits) for option in selection.options}
    assert plans == set(itertools.product(["ramp-a", "service-lift", "main-lift"], ["main-lift", "stairs-lift"]))
    ramp = next(option for option in selection.options if option.exits == ["ramp-a", "stairs-lift"])
    assert [(leg.level, leg.to.x, leg.to.y) for leg in ramp.legs[:2]] == [(1, 11.0, 1.0), (2, 11.0, 1.0)]
    assert (ramp.legs[1].from_pose.x, ramp.legs[1].from_pose.y) == (1.0, 7.0)  # the ramp arrives elsewhere on level 2
    _check_options(building, mission, selection)


def test_walled_off_stop_makes_its_plans_infeasible_with_a_reason():
    connectors = [
        {"id": "lift-a", "stops": [{"level": lv, "x": 1.0, "y": 7.0} for lv in (1, 2)]},
        {"id": "lift-b", "stops": [{"level": lv, "x": 11.0, "y": 7.0} for lv in (1, 2)]},
    ]
    walls = {2: [{"id": "cage", "rect": [9.6, 5.6, 12.0, 6.0]}, {"id": "cage-side", "rect": [9.6, 5.6, 10.0, 8.0]}]}
    building = Building.model_validate(building_dict((1, 2), obstacles=walls, connectors=connectors))
    selection = select_exits(building, _mission(2, (3.0, 2.0), 1, (6.0, 4.0)))
    assert [option.exits for option in selection.options] == [["lift-a"]]
    assert [plan.exits for plan in selection.infeasible] == [["lift-b"]]
    assert "separate free regions" in selection.infeasible[0].reason
    with pytest.raises(NoFeasiblePlanError, match="cannot be driven"):
        evaluate_plan(building, _mission(2, (3.0, 2.0), 1, (6.0, 4.0)), ["lift-b"])


def test_no_drivable_plan_is_a_domain_error_with_reasons():
    connectors = [{"id": "lift-b", "stops": [{"level": lv, "x": 11.0, "y": 7.0} for lv in (1, 2)]}]
    walls = {2: [{"id": "cage", "rect": [9.6, 5.6, 12.0, 6.0]}, {"id": "cage-side", "rect": [9.6, 5.6, 10.0, 8.0]}]}
    building = Building.model_validate(building_dict((1, 2), obstacles=walls, connectors=connectors))
    with pytest.raises(NoFeasiblePlanError) as error:
        select_exits(building, _mission(2, (3.0, 2.0), 1, (6.0, 4.0)))
    assert error.value.reasons and "lift-b" in error.value.reasons[0]


def test_bad_missions_and_stops_name_the_object():
    building = Building.model_validate(building_dict((1, 2), obstacles={1: [{"id": "crate", "rect": [4, 3, 6, 5]}]}))
    with pytest.raises(InvalidMissionError, match="crate"):
        select_exits(building, _mission(2, (3.0, 2.0), 1, (5.0, 4.0)))
    with pytest.raises(InvalidMissionError, match="level 9"):
        select_exits(building, _mission(9, (3.0, 2.0), 1, (2.0, 2.0)))
    blocked = building_dict((1, 2), obstacles={2: [{"id": "pallet", "rect": [0.5, 6.5, 1.5, 7.8]}]})
    with pytest.raises(InvalidBuildingError, match="lift-1.*pallet"):
        select_exits(Building.model_validate(blocked), _mission(2, (3.0, 2.0), 1, (2.0, 2.0)))
    with pytest.raises(NoFeasiblePlanError, match="no connector joins level 2 to level 1"):
        select_exits(Building.model_validate(building_dict((1, 2), connectors=[])), _mission(2, (3, 2), 1, (2, 2)))


def test_explicit_plan_equals_its_enumerated_option():
    building, mission = _scenario("scenario-2")
    selection = select_exits(building, mission)
    for option in selection.options[:5]:
        explicit = evaluate_plan(building, mission, option.exits)
        assert explicit.length_m == pytest.approx(option.length_m)
        assert explicit.openness == pytest.approx(option.openness)
        assert [leg.path for leg in explicit.legs] == [leg.path for leg in option.legs]
    with pytest.raises(NoFeasiblePlanError, match="names 2 connector"):
        evaluate_plan(building, mission, ["exit-1"])
    with pytest.raises(NoFeasiblePlanError, match="exit-9"):
        evaluate_plan(building, mission, ["exit-9", "exit-1"])


def test_every_rule_chooses_a_front_member_and_the_json_matches_the_contract():
    building, mission = _scenario("scenario-2")
    for rule in ("utopia", "weighted", "shortest", "most-open"):
        selection = select_exits(building, mission, rule=rule)
        assert selection.rule == rule and selection.chosen in selection.pareto_front
    body = select_exits(building, mission).model_dump(mode="json", by_alias=True)
    assert {"options", "pareto_front", "chosen", "rule"} <= body.keys()
    leg = body["options"][0]["legs"][0]
    assert set(leg) == {"level", "from", "to", "length_m", "path"}
    assert set(body["options"][0]) >= {"case", "exits", "length_m", "openness", "pareto_optimal", "legs"}


def test_gvds_of_a_stored_building_are_cached_for_selection():
    building, mission = _scenario("scenario-1")
    floor_map = prepare_floor(building.floor(2), RADIUS_M)
    assert floor_gvd(floor_map) is floor_gvd(prepare_floor(building.floor(2), RADIUS_M))


def test_an_infeasible_plan_names_the_level_where_its_leg_fails_even_on_repeated_layouts():
    # Review finding: identical floors share their searches, and the shared reason named the
    # first floor searched instead of the one where the plan's leg fails.
    def floor(level):
        return {"level": level, "bounds": {"x_min": 0, "y_min": 0, "x_max": 12, "y_max": 8},
                "obstacles": [{"id": "wall", "rect": [5, 0, 5.5, 8]}]}  # fmt: skip

    lifts = [{"id": lift, "stops": [{"level": lv, "x": x, "y": 7} for lv in (1, 2, 3, 4)]} for lift, x in (("A", 1), ("B", 11))]
    building = Building.model_validate({"floors": [floor(lv) for lv in (1, 2, 3, 4)], "connectors": lifts})
    selection = select_exits(building, _mission(4, (1, 1), 1, (2, 1)))
    reasons = {tuple(plan.exits): plan.reason for plan in selection.infeasible}
    assert reasons[("A", "B", "A")].startswith("level 3:")
    assert reasons[("A", "A", "B")].startswith("level 2:")


def test_a_start_on_the_stop_it_leaves_by_is_a_zero_length_leg_without_gvd_nodes():
    """It used to run a few centimetres to the nearest GVD node and back; the plan's openness comes from the other legs."""
    building, mission = _scenario("scenario-1")
    stop = building.connector("exit-1").stop_on(mission.start.level)
    mission = mission.model_copy(update={"start": mission.start.model_copy(update={"x": stop.x, "y": stop.y, "heading": stop.heading})})
    selection = select_exits(building, mission)
    via_exit_1 = [option for option in selection.options if option.exits[0] == "exit-1"]
    assert via_exit_1
    for option in via_exit_1:
        first = option.legs[0]
        assert first.level == mission.start.level and first.length_m == 0.0
        assert np.allclose(first.path, [[stop.x, stop.y], [stop.x, stop.y]])
        assert option.length_m == pytest.approx(sum(leg.length_m for leg in option.legs[1:]))
        assert -1.0 < option.openness < 1.0

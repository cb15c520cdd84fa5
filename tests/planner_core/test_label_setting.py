"""The label-setting search equals enumeration where both run, and handles the 30-level tower."""

from __future__ import annotations

import json
import math
import random
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from planner_core.errors import SearchTooLargeError
from planner_core.map.building import Building, Mission, load_scenario
from planner_core.selection.exits import evaluate_plan, select_exits
from planner_core.selection.label_setting import _Incumbents, pareto_plans
from planner_core.selection.legs import build_leg_table, plans_total
from planner_core.selection.openness import OpennessParameters

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
LIFT_SPOTS = [(1.0, 7.0), (1.0, 1.0), (11.0, 1.0), (11.0, 7.0), (6.0, 7.2), (6.0, 0.8)]


def _front(selection) -> list[float]:
    """The front's distinct objectives, flattened (length, openness, length, ...) in order of length.

    Plans with equal objectives (switching lifts on one of two identical floors or the other) are
    one point of the front; the label-setting search keeps one plan per point.
    """
    pairs = sorted({(round(o.length_m, 9), round(o.openness, 9)) for o in selection.options if o.pareto_optimal})
    return [value for pair in pairs for value in pair]


@st.composite
def small_buildings(draw):
    """3-4 levels, 2-4 lifts (some skipping levels), a few random crates per level."""
    level_count = draw(st.integers(3, 4))
    levels = list(range(1, level_count + 1))
    floors = []
    for level in levels:
        obstacles = []
        for index in range(draw(st.integers(0, 3))):
            x, y = draw(st.floats(2.5, 8.5)), draw(st.floats(2.2, 4.0))  # clear of the start and goal
            w, h = draw(st.floats(0.3, 1.5)), draw(st.floats(0.3, 1.2))
            obstacles.append({"id": f"crate-{index}", "rect": [x, y, x + w, y + h]})
        floors.append({"level": level, "bounds": {"x_min": 0, "y_min": 0, "x_max": 12, "y_max": 8}, "obstacles": obstacles})
    connectors = []
    for index in range(draw(st.integers(2, 4))):
        x, y = LIFT_SPOTS[index]
        served = levels if index < 2 else draw(st.lists(st.sampled_from(levels), min_size=2, unique=True))
        connectors.append({"id": f"lift-{index}", "stops": [{"level": lv, "x": x, "y": y} for lv in sorted(served)]})
    building = Building.model_validate({"floors": floors, "connectors": connectors})
    mission = Mission.model_validate({"start": {"level": level_count, "x": 6.0, "y": 1.5}, "goal": {"level": 1, "x": 6.0, "y": 6.5}})
    return building, mission


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(case=small_buildings())
def test_label_setting_front_equals_enumeration(case):
    building, mission = case
    enumerated = select_exits(building, mission)
    labelled = select_exits(building, mission, enumeration_limit=0)
    assert labelled.search == "label-setting" and enumerated.search == "enumeration"
    assert labelled.plans_total == enumerated.plans_total
    assert _front(labelled) == pytest.approx(_front(enumerated), abs=1e-9)
    assert all(option.pareto_optimal for option in labelled.options)


@pytest.mark.parametrize("name", ["scenario-1", "scenario-2", "hospital-upward"])
def test_label_setting_matches_enumeration_on_the_scenarios(name):
    scenario = load_scenario(SCENARIOS / f"{name}.json")
    building = scenario.building()
    enumerated = select_exits(building, scenario.mission)
    labelled = select_exits(building, scenario.mission, enumeration_limit=0)
    assert _front(labelled) == pytest.approx(_front(enumerated), abs=1e-9)
    chosen = enumerated.chosen_option()
    assert labelled.chosen_option().length_m == pytest.approx(chosen.length_m)


def test_thirty_level_tower_returns_its_front_and_plan_count():
    scenario = load_scenario(SCENARIOS / "tower-30.json")
    building = scenario.building()
    selection = select_exits(building, scenario.mission)
    transitions = [sum(1 for c in building.connectors if c.stop_on(level) and c.stop_on(level - 1)) for level in range(30, 1, -1)]
    assert selection.search == "label-setting"
    assert selection.plans_total == math.prod(transitions) > 10**20
    assert selection.options and all(option.pareto_optimal for option in selection.options)
    lengths = [option.length_m for option in selection.options]
    opennesses = [option.openness for option in selection.options]
    assert lengths == sorted(lengths) and opennesses == sorted(opennesses)  # a front: longer only if more open
    for option in selection.options[:3]:
        explicit = evaluate_plan(building, scenario.mission, option.exits)
        assert explicit.length_m == pytest.approx(option.length_m)
        assert explicit.openness == pytest.approx(option.openness)


def _rounding_case(name: str):
    data = json.loads((Path(__file__).parent / "data" / name).read_text())
    return Building.model_validate(data["b"]), Mission.model_validate(data["m"]), OpennessParameters(**data["op"])


def test_a_plan_is_never_pruned_by_its_own_incumbent_summed_in_another_order():
    # A review found this building: every node saturated at e_upper_m = 0.7, whose sums differ by
    # one rounding error between the incumbent and the label; label setting then lost every plan.
    building, mission, openness = _rounding_case("rounding-label-setting.json")
    enumerated = select_exits(building, mission, openness=openness)
    labelled = select_exits(building, mission, openness=openness, enumeration_limit=0)
    assert _front(labelled) == pytest.approx(_front(enumerated), abs=1e-9)
    incumbents = _Incumbents()
    incumbents.add(12.1906815776612, 9.1, 13)
    assert not incumbents.beats(12.190681577661202, 0.7)


def test_label_setting_and_enumeration_choose_the_same_plan_under_rounding_ties():
    building, mission, openness = _rounding_case("rounding-openness-tie.json")
    for rule in ("utopia", "most-open", "shortest"):
        enumerated = select_exits(building, mission, openness=openness, rule=rule).chosen_option()
        labelled = select_exits(building, mission, openness=openness, rule=rule, enumeration_limit=0).chosen_option()
        assert labelled.length_m == pytest.approx(enumerated.length_m)


def test_a_plan_through_no_gvd_node_is_on_both_searches_fronts():
    """Start and goal on the same lift's stops: staying in it drives nothing (openness -1); label setting dropped it."""
    building = load_scenario(SCENARIOS / "scenario-1.json").building()
    top, bottom = (building.connector("exit-1").stop_on(level) for level in (3, 1))
    mission = Mission.model_validate(
        {
            "start": {"level": 3, "x": top.x, "y": top.y, "heading": top.heading},
            "goal": {"level": 1, "x": bottom.x, "y": bottom.y, "heading": bottom.heading},
        }
    )
    enumerated = select_exits(building, mission)
    labelled = select_exits(building, mission, enumeration_limit=0)
    assert _front(labelled) == pytest.approx(_front(enumerated), abs=1e-9)
    stay = next(option for option in enumerated.options if option.exits == ["exit-1", "exit-1"])
    assert stay.length_m == 0.0 and stay.openness == -1.0 and stay.pareto_optimal
    assert labelled.chosen_option().exits == enumerated.chosen_option().exits


def _tall_building(levels: int, lifts: int, crates_seed: int | None) -> tuple[Building, Mission]:
    """``levels`` floors of 20 m x 10 m, ``lifts`` lifts stopping on every one; six random crates a
    floor (seeded), or one pillar (every node fully open) when ``crates_seed`` is None."""
    rng = random.Random(crates_seed)
    floors = []
    for level in range(1, levels + 1):
        if crates_seed is None:
            obstacles = [{"id": "pillar", "rect": [9.0, 4.0, 11.0, 6.0]}]
        else:
            obstacles = []
            for index in range(6):
                x, y, w, h = rng.uniform(3, 16), rng.uniform(2.5, 6.5), rng.uniform(0.3, 1.5), rng.uniform(0.3, 1.5)
                obstacles.append({"id": f"crate-{index}", "rect": [x, y, x + w, y + h]})
        floors.append({"level": level, "bounds": {"x_min": 0, "y_min": 0, "x_max": 20, "y_max": 10}, "obstacles": obstacles})
    connectors = [
        {"id": f"lift-{k}", "stops": [{"level": level, "x": 1 + 2.2 * k, "y": 9, "heading": 1.5708} for level in range(1, levels + 1)]}
        for k in range(lifts)
    ]
    mission = {"start": {"level": levels, "x": 2, "y": 1, "heading": 0}, "goal": {"level": 1, "x": 18, "y": 1, "heading": 0}}
    return Building.model_validate({"floors": floors, "connectors": connectors}), Mission.model_validate(mission)


def test_floors_open_everywhere_keep_few_partial_plans():
    """Every node at E_u: every partial plan's mean can still reach E_u, and the search kept them all
    (12 levels x 8 lifts: 11 s in a review). E_u bounds the mean, so a shorter plan prunes the rest."""
    building, mission = _tall_building(12, 8, crates_seed=None)
    selection = select_exits(building, mission, comparison_limit=1_000)
    assert selection.search == "label-setting" and selection.plans_total == 8**11
    assert [option.exits for option in selection.options] == [["lift-4"] * 11]  # stay in the lift nearest both poses


def test_the_chord_bound_keeps_a_crowded_tall_building_within_a_few_million_comparisons():
    """Crates on every floor: the first failing grid mean was too coarse a bound (400,000 labels, 117 s)."""
    building, mission = _tall_building(12, 8, crates_seed=1)
    selection = select_exits(building, mission, comparison_limit=5_000_000)
    assert len(selection.options) >= 3 and all(option.pareto_optimal for option in selection.options)
    explicit = evaluate_plan(building, mission, selection.options[0].exits)
    assert explicit.length_m == pytest.approx(selection.options[0].length_m)


def test_a_search_past_its_comparison_limit_is_refused_naming_the_connectors():
    building, mission = _tall_building(12, 8, crates_seed=1)
    with pytest.raises(SearchTooLargeError, match="passed its limit of 1,000 label comparisons") as refusal:
        select_exits(building, mission, comparison_limit=1_000)
    assert refusal.value.subject == "connectors"


def test_a_plan_through_no_node_does_not_prune_a_closed_plan_through_nodes():
    """Start and goal on one lift's stops, every node closed (E_l above every clearance): staying
    aboard ends at openness -1, a drive through closed nodes at tanh(-k x0 / 2) > -1 (here 0)."""
    building = load_scenario(SCENARIOS / "scenario-1.json").building()
    top, bottom = (building.connector("exit-1").stop_on(level) for level in (3, 1))
    mission = Mission.model_validate({"start": {"level": 3, "x": top.x, "y": top.y}, "goal": {"level": 1, "x": bottom.x, "y": bottom.y}})
    closed = OpennessParameters(e_lower_m=2.7, e_upper_m=3.0, x0_m=0.0)
    enumerated = select_exits(building, mission, openness=closed)
    labelled = select_exits(building, mission, openness=closed, enumeration_limit=0)
    assert any(option.openness == 0.0 and option.pareto_optimal for option in enumerated.options)
    assert _front(labelled) == pytest.approx(_front(enumerated), abs=1e-9)


def test_the_refusal_of_a_search_over_more_plans_than_a_float_holds_still_says_how_many():
    building, mission = _tall_building(345, 8, crates_seed=None)
    table = build_leg_table(building, mission)
    assert plans_total(table) > 10**308
    with pytest.raises(SearchTooLargeError, match=r"over about 1e310 exit plans"):
        pareto_plans(table, comparison_limit=-1)  # refused at the first label: only the message is under test

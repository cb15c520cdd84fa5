"""The SVG pictures from planner data: what each shows, and what it leaves out."""

from __future__ import annotations

import xml.etree.ElementTree as ElementTree
from pathlib import Path

import numpy as np
import pytest

from planner_core import Scenario, import_open_rmf_file, load_scenario, prepare_building_gvds, select_exits
from planner_core.map.floor_map import OUTSIDE_OUTLINE_ID, prepare_floor
from planner_core.pictures import building_floor_picture, floor_svg, pareto_svg
from planner_core.pictures.svg import MAX_LABELLED_MARKERS

ROOT = Path(__file__).resolve().parents[2]
SVG = "{http://www.w3.org/2000/svg}"


def texts(svg: bytes) -> list[str]:
    return ["".join(element.itertext()) for element in ElementTree.fromstring(svg).iter(f"{SVG}text")]


@pytest.fixture(scope="module")
def clinic():
    return Scenario.model_validate(import_open_rmf_file(ROOT / "scenarios" / "open-rmf" / "clinic.building.yaml").document).building()


def test_an_outlined_floor_draws_its_outline_not_the_parts_outside_it(clinic):
    floor = next(floor for floor in clinic.floors if floor.outline is not None)
    picture = building_floor_picture(clinic, floor.level)
    floor_map = prepare_floor(floor, 0.0)  # the raw parts do not depend on the radius
    outside = [part for part in floor_map.raw_parts if part.obstacle_id == OUTSIDE_OUTLINE_ID]
    assert outside, "the clinic's outline leaves parts outside it"
    assert len(picture.raw_parts) == len(floor_map.raw_parts) - len(outside)
    np.testing.assert_allclose(picture.outline, np.asarray(floor.outline, dtype=float))
    svg = floor_svg(picture)
    assert "outline" in texts(svg)


def test_many_markers_go_unlabelled(clinic):
    floor = clinic.floors[0]
    picture = building_floor_picture(clinic, floor.level)
    markers = len(picture.stops) + len(picture.places)
    names = {marker.label for marker in (*picture.stops, *picture.places)}
    shown = names & set(texts(floor_svg(picture)))
    assert shown == (names if markers <= MAX_LABELLED_MARKERS else set())


def test_the_gvd_is_drawn_as_a_few_paths_however_many_edges():
    scenario = load_scenario(ROOT / "scenarios" / "scenario-1.json")
    building = scenario.building()
    prepare_building_gvds(building, scenario.vehicle)
    picture = building_floor_picture(building, 3, scenario.vehicle)
    assert picture.gvd is not None and len(picture.gvd.edges) > 100
    paths = list(ElementTree.fromstring(floor_svg(picture)).iter(f"{SVG}path"))
    assert len(paths) < len(picture.gvd.edges) / 2


def test_the_pareto_plot_labels_every_plan_and_the_rule():
    scenario = load_scenario(ROOT / "scenarios" / "scenario-1.json")
    selection = select_exits(scenario.building(), scenario.mission, vehicle=scenario.vehicle)
    labels = texts(pareto_svg(selection))
    assert any("rule utopia" in label for label in labels)
    for option in selection.options:
        assert f"{option.case} ({', '.join(name.replace('exit-', '') for name in option.exits)})" in labels

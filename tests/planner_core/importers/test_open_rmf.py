"""The Open-RMF importer against the files' own numbers: scale, y negation, fiducial fit, walls, lifts, places."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import shapely
import yaml
from shapely.geometry import LineString, Point, Polygon

from planner_core import Scenario, select_exits
from planner_core.importers.open_rmf import DOOR_STOP_DISTANCE_M, SHAFT_GAP_M, import_open_rmf, import_open_rmf_file
from planner_core.importers.result import MapImportError
from planner_core.map.building import Mission

MAPS = Path(__file__).resolve().parents[3] / "scenarios" / "open-rmf"


@pytest.fixture(scope="module")
def clinic_yaml() -> dict:
    return yaml.safe_load((MAPS / "clinic.building.yaml").read_text())


@pytest.fixture(scope="module")
def clinic() -> Scenario:
    return Scenario.model_validate(import_open_rmf_file(MAPS / "clinic.building.yaml").document)


def _reference_scale(level: dict) -> float:
    """Metres per pixel of a level, from its measurements as the file gives them (worked out here, not by the importer)."""
    ratios = []
    for a, b, params in level["measurements"]:
        (xa, ya), (xb, yb) = level["vertices"][a][:2], level["vertices"][b][:2]
        ratios.append(params["distance"][1] / math.hypot(xb - xa, yb - ya))
    return sum(ratios) / len(ratios)


def test_named_vertices_of_the_reference_level_are_scaled_pixels_with_y_negated(clinic_yaml, clinic):
    level = clinic_yaml["levels"]["L1"]
    scale = _reference_scale(level)
    assert scale == pytest.approx(0.7 / 26.001)  # measurement 0-1: 0.7 m between (1229.032, 1518.047) and (1255.033, 1518.047)
    named = [(v[3], v[0], v[1]) for v in level["vertices"] if v[3] and v[3] != "L1_sub_waiting_area_4"][:6]
    assert named
    for name, x_px, y_px in named:
        place = clinic.place(name)
        assert place.level == 1
        assert (place.x, place.y) == (pytest.approx(x_px * scale, abs=1e-9), pytest.approx(-y_px * scale, abs=1e-9))


def test_the_second_level_maps_onto_the_reference_by_shared_fiducials(clinic_yaml, clinic):
    # The clinic's two levels carry the same five fiducials at the same pixels, so L2 takes L1's scale unrotated.
    scale = _reference_scale(clinic_yaml["levels"]["L1"])
    level = clinic_yaml["levels"]["L2"]
    for name, x_px, y_px in [(v[3], v[0], v[1]) for v in level["vertices"] if v[3]][:5]:
        place = clinic.place(name)
        assert place.level == 2
        assert (place.x, place.y) == (pytest.approx(x_px * scale, abs=1e-9), pytest.approx(-y_px * scale, abs=1e-9))


def _two_level_map(turn_rad: float, zoom: float, shift_px: tuple[float, float]) -> tuple[str, list[tuple[float, float]]]:
    """A reference level and a second level drawn turned, zoomed and shifted; the second level's
    vertices are the reference's own points as the second drawing shows them."""
    reference_px = [(100.0, 100.0), (300.0, 100.0), (300.0, 250.0), (100.0, 250.0), (180.0, 170.0)]

    def drawn(x_px: float, y_px: float) -> list[float]:
        # Work in y-up coordinates (the file's y negated), turn and zoom, shift, and write y down again.
        u, v = x_px, -y_px
        c, s = math.cos(turn_rad), math.sin(turn_rad)
        return [zoom * (c * u - s * v) + shift_px[0], -(zoom * (s * u + c * v) + shift_px[1])]

    fiducials = [[x, y, f"f{i}"] for i, (x, y) in enumerate(reference_px[:4])]
    document = {
        "levels": {
            "ground": {
                "elevation": 0,
                "vertices": [[x, y, 0, f"g{i}"] for i, (x, y) in enumerate(reference_px)],
                "measurements": [[0, 1, {"distance": [3, 10.0]}]],  # 200 px = 10 m
                "fiducials": fiducials,
                "floors": [{"vertices": [0, 1, 2, 3]}],
            },
            "upper": {
                "elevation": 5,
                "vertices": [[*drawn(x, y), 0, f"u{i}"] for i, (x, y) in enumerate(reference_px)],
                "fiducials": [[*drawn(x, y), name] for x, y, name in fiducials],
                "floors": [{"vertices": [0, 1, 2, 3]}],
            },
        },
        "name": "fit",
    }
    return yaml.safe_dump(document), [(x / 20.0, -y / 20.0) for x, y in reference_px]


@pytest.mark.parametrize("turn_rad, zoom, shift_px", [(0.0, 1.0, (0.0, 0.0)), (0.6, 2.0, (40.0, -25.0)), (-2.5, 0.5, (-300.0, 80.0))])
def test_a_level_drawn_turned_zoomed_and_shifted_lands_on_the_reference(turn_rad, zoom, shift_px):
    text, metres = _two_level_map(turn_rad, zoom, shift_px)
    building = Scenario.model_validate(import_open_rmf(text).document)
    for i, (x_m, y_m) in enumerate(metres):
        ground, upper = building.place(f"g{i}"), building.place(f"u{i}")
        assert (ground.x, ground.y) == (pytest.approx(x_m, abs=1e-9), pytest.approx(y_m, abs=1e-9))
        assert (upper.level, upper.x, upper.y) == (2, pytest.approx(x_m, abs=1e-6), pytest.approx(y_m, abs=1e-6))


def test_cartesian_meters_are_taken_as_they_are():
    document = {
        "coordinate_system": "cartesian_meters",
        "levels": {
            "L1": {
                "elevation": 0,
                "vertices": [[0, 0, 0, ""], [20, 0, 0, ""], [20, 10, 0, ""], [0, 10, 0, ""], [3.5, 7.25, 0, "bay"]],
                "floors": [{"vertices": [0, 1, 2, 3]}],
                "walls": [[0, 1, {}]],
            }
        },
    }
    building = Scenario.model_validate(import_open_rmf(yaml.safe_dump(document)).document)
    assert (building.place("bay").x, building.place("bay").y) == (3.5, 7.25)
    assert Polygon(building.floor(1).outline).equals(Polygon([(0, 0), (20, 0), (20, 10), (0, 10)]))
    wall = Polygon(building.floor(1).obstacles[0].vertices())
    assert wall.bounds == pytest.approx((-0.05, -0.05, 20.05, 0.05))


def test_every_wall_segment_lies_inside_a_wall_obstacle(clinic_yaml, clinic):
    scale = _reference_scale(clinic_yaml["levels"]["L1"])
    for number, name in ((1, "L1"), (2, "L2")):
        level = clinic_yaml["levels"][name]
        walls = shapely.union_all([Polygon(o.vertices()) for o in clinic.floor(number).obstacles if o.id.startswith("wall-")])
        segments = level["walls"]
        assert len([o for o in clinic.floor(number).obstacles if o.id.startswith("wall-")]) == len(segments)
        for a, b, _ in segments:
            (xa, ya), (xb, yb) = level["vertices"][a][:2], level["vertices"][b][:2]
            segment = LineString([(xa * scale, -ya * scale), (xb * scale, -yb * scale)])
            assert walls.buffer(1e-9).contains(segment)
            # 0.1 m thick: the wall's side lies 0.05 m from its centre line.
            assert walls.buffer(-0.049).intersects(segment.interpolate(0.5, normalized=True))


def test_floor_polygons_become_the_outline(clinic_yaml, clinic):
    scale = _reference_scale(clinic_yaml["levels"]["L1"])
    level = clinic_yaml["levels"]["L1"]
    floors = shapely.union_all(
        [
            Polygon([(level["vertices"][i][0] * scale, -level["vertices"][i][1] * scale) for i in floor["vertices"]])
            for floor in level["floors"]
        ]
    )
    outline = Polygon(clinic.floor(1).outline)
    assert outline.symmetric_difference(Polygon(floors.exterior)).area < 0.01 * floors.area
    assert clinic.floor(1).elevation_m == 0 and clinic.floor(2).elevation_m == 10
    assert [f.name for f in clinic.floors] == ["L1", "L2"]


def test_lift_stops_stand_in_front_of_the_shaft_door_facing_the_cabin(clinic_yaml, clinic):
    lifts = clinic_yaml["lifts"]
    scale = _reference_scale(clinic_yaml["levels"]["L1"])
    assert sorted(c.id for c in clinic.connectors) == sorted(lifts)
    for connector in clinic.connectors:
        lift = lifts[connector.id]
        centre = np.array([lift["x"] * scale, -lift["y"] * scale])
        assert sorted(stop.level for stop in connector.stops) == [1, 2]
        shaft = next(o for o in clinic.floor(1).obstacles if o.id == f"{connector.id}-shaft")
        assert Polygon(shaft.vertices()).area == pytest.approx((lift["width"] + 2 * SHAFT_GAP_M) * (lift["depth"] + 2 * SHAFT_GAP_M))
        for stop in connector.stops:
            to_cabin = centre - np.array([stop.x, stop.y])
            assert np.dot(to_cabin / np.linalg.norm(to_cabin), [math.cos(stop.heading), math.sin(stop.heading)]) > 0.999
            # Doors on the cabin's front (y = 1.62 or 1.63 m of a 3 m deep cabin): the stop is that far out, plus the gap and the distance.
            door = next(iter(lift["doors"].values()))
            assert np.linalg.norm(to_cabin) == pytest.approx(lift["depth"] / 2 + SHAFT_GAP_M + DOOR_STOP_DISTANCE_M, abs=1e-6)
            assert abs(door["x"]) < 1e-9
            assert not Polygon(shaft.vertices()).contains(Point(stop.x, stop.y))


def test_cabin_stops_sit_inside_an_open_cabin():
    building = Scenario.model_validate(import_open_rmf_file(MAPS / "clinic.building.yaml", lift_stop="cabin").document)
    for connector in building.connectors:
        for stop in connector.stops:
            floor = building.floor(stop.level)
            assert Polygon(floor.outline).contains(Point(stop.x, stop.y))
            assert not any(Polygon(o.vertices()).contains(Point(stop.x, stop.y)) for o in floor.obstacles)
            assert not any(o.id == f"{connector.id}-shaft" for o in floor.obstacles)


def test_an_exit_selection_between_places_of_the_imported_clinic(clinic):
    mission = Mission.model_validate({"start": {"place": "L1_left_treatment_1"}, "goal": {"place": "L2_right_nurse_center"}})
    selection = select_exits(clinic.building(), mission)
    assert {tuple(option.exits) for option in selection.options} <= {(c.id,) for c in clinic.connectors}
    assert selection.options and all(option.length_m > 10 for option in selection.options)


def test_repeated_vertex_names_are_renamed_with_a_warning():
    imported = import_open_rmf_file(MAPS / "airport_terminal.building.yaml")
    names = [place["name"] for place in imported.document["places"]]
    assert len(names) == len(set(names))
    assert "n13" in names and "n13-2" in names
    assert any("n13-2" in warning for warning in imported.warnings)
    assert any("models" in warning and "lanes" in warning for warning in imported.warnings)


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda d: d["levels"]["L1"].pop("measurements"), "level 'L1'.*no measurements"),
        (lambda d: d["levels"]["L2"].update(fiducials=[[1, 2, "elsewhere"]]), "level 'L2'.*shares 0 fiducial"),
        (lambda d: d["lifts"]["lift_1"]["level_doors"].update(L9=["lift_1_door"]), "lift 'lift_1'.*level 'L9'"),
        (lambda d: d["lifts"]["lift_1"]["level_doors"].update(L2=["no_such_door"]), "lift 'lift_1'.*door 'no_such_door'"),
        (lambda d: d["levels"]["L1"]["walls"].append([0, 99999, {}]), "level 'L1', walls\\[.*\\].*vertex 99999"),
        (lambda d: d.update(coordinate_system="web_mercator"), "coordinate_system 'web_mercator'"),
    ],
)
def test_bad_maps_are_refused_naming_the_file_level_and_element(clinic_yaml, edit, message):
    document = yaml.safe_load(yaml.safe_dump(clinic_yaml))
    edit(document)
    with pytest.raises(MapImportError, match=f"clinic.building.yaml.*{message}"):
        import_open_rmf(yaml.safe_dump(document), file_name="clinic.building.yaml")


def test_malformed_yaml_is_refused_with_its_line():
    with pytest.raises(MapImportError, match=r"x.building.yaml: malformed YAML at line \d+, column \d+"):
        import_open_rmf("levels:\n  L1: [unclosed\n", file_name="x.building.yaml")
    with pytest.raises(MapImportError, match="no 'levels'"):
        import_open_rmf("name: nothing\n", file_name="x.building.yaml")

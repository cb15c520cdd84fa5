"""The Open-RMF importer against the files' own numbers: scale, y negation, fiducial fit, walls, lifts, places."""

from __future__ import annotations

import copy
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
        covering, core = walls.buffer(1e-9), walls.buffer(-0.049)
        shapely.prepare(covering)
        shapely.prepare(core)
        segments = level["walls"]
        assert len([o for o in clinic.floor(number).obstacles if o.id.startswith("wall-")]) == len(segments)
        for a, b, _ in segments:
            (xa, ya), (xb, yb) = level["vertices"][a][:2], level["vertices"][b][:2]
            segment = LineString([(xa * scale, -ya * scale), (xb * scale, -yb * scale)])
            assert covering.contains(segment)
            # 0.1 m thick: the wall's side lies 0.05 m from its centre line.
            assert core.intersects(segment.interpolate(0.5, normalized=True))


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
    document = _clinic_edit(clinic_yaml, edit)
    with pytest.raises(MapImportError, match=f"clinic.building.yaml.*{message}"):
        import_open_rmf(_dump(document), file_name="clinic.building.yaml")


def test_malformed_yaml_is_refused_with_its_line():
    with pytest.raises(MapImportError, match=r"x.building.yaml: malformed YAML at line \d+, column \d+"):
        import_open_rmf("levels:\n  L1: [unclosed\n", file_name="x.building.yaml")
    with pytest.raises(MapImportError, match="no 'levels'"):
        import_open_rmf("name: nothing\n", file_name="x.building.yaml")


def _clinic_edit(clinic_yaml: dict, edit) -> dict:
    document = copy.deepcopy(clinic_yaml)
    edit(document)
    return document


def _dump(document: dict) -> str:
    """YAML text of a document, through libyaml (PyYAML's pure-Python dumper takes seconds on the clinic)."""
    return yaml.dump(document, Dumper=getattr(yaml, "CSafeDumper", yaml.SafeDumper))


def _level(document: dict, name: str = "L1") -> dict:
    return document["levels"][name]


@pytest.mark.parametrize(
    "edit, message",
    [
        (
            lambda d: _level(d)["measurements"].__setitem__(0, [0, 1, {"distance": [3, float("nan")]}]),
            "distance: must be a positive number, not nan",
        ),
        (
            lambda d: _level(d, "L2")["fiducials"].__setitem__(0, [float("inf"), 0, 1]),
            "level 'L2', fiducials\\[0\\]: must be a finite number",
        ),
        (lambda d: d.__setitem__("lifts", [1, 2]), "lifts: must be a mapping"),
        (lambda d: _level(d).__setitem__("walls", 5), "walls: must be a list"),
        (lambda d: _level(d)["measurements"].__setitem__(0, {"a": 1}), "an edge is \\[vertex, vertex, parameters\\]"),
        (lambda d: _level(d).__setitem__("floors", [{"vertices": [0, 0, 0]}]), "floor polygons enclose no area"),
        (lambda d: _level(d, "L2").__setitem__("fiducials", [[1, 1, 1], [1, 1, 2]]), "two shared fiducials sit at one point"),
        (lambda d: d["lifts"]["lift_1"].__setitem__("x", float("nan")), "lift 'lift_1': x: must be a finite number"),
        (lambda d: d["lifts"]["lift_1"].__setitem__("level_doors", {"L1": 5}), "level_doors: must be a list"),
        (lambda d: _level(d)["walls"].__setitem__(0, [1.5, 2, {}]), "walls\\[0\\]: vertex indices must be integers, not 1.5"),
        (lambda d: _level(d)["walls"].__setitem__(0, [True, 2, {}]), "vertex indices must be integers, not True"),
        (lambda d: d.__setitem__("levels", {1: _level(d), "1": _level(d, "L2")}), "level '1': two levels have this name"),
        (lambda d: _level(d).__setitem__("elevation", "high"), "elevation: must be a finite number"),
    ],
)
def test_malformed_elements_are_refused_by_name_never_raised_raw(clinic_yaml, edit, message):
    # NaN reaching GEOS crashed the process (a segfault); every other shape error is a MapImportError too.
    with pytest.raises(MapImportError, match=message):
        import_open_rmf(_dump(_clinic_edit(clinic_yaml, edit)), file_name="c.yaml")


def test_yaml_aliases_are_refused_and_yaml_1_2_numbers_read():
    bomb = "a: &a [x, x, x, x, x, x, x, x, x]\nb: &b [*a, *a, *a, *a, *a, *a, *a, *a, *a]\nname: *b\nlevels: {L1: {}}\n"
    with pytest.raises(MapImportError, match="YAML aliases are not accepted \\(line 2\\)"):
        import_open_rmf(bomb)
    text, _ = _two_level_map(0.0, 1.0, (0.0, 0.0))
    assert Scenario.model_validate(
        import_open_rmf(text.replace("distance:\n      - 3\n      - 10.0", "distance:\n      - 3\n      - 1e1")).document
    )


def test_the_reference_level_and_a_lift_default_to_reference_level_name():
    text, metres = _two_level_map(0.6, 2.0, (40.0, -25.0))
    document = yaml.safe_load(text)
    document["reference_level_name"] = "upper"
    document["levels"]["upper"]["measurements"] = [[0, 1, {"distance": [3, 10.0]}]]
    document["levels"]["ground"].pop("measurements")
    # A lift without reference_floor_name sits at the reference level's pixels (upper's): there, its vertex 4.
    x_px, y_px = document["levels"]["upper"]["vertices"][4][:2]
    document["lifts"] = {
        "lift": {
            "x": x_px,
            "y": y_px,
            "yaw": 0.0,
            "width": 2.0,
            "depth": 2.0,
            "doors": {"d": {"x": 0, "y": 1.0, "width": 1.0}},
            "level_doors": {"ground": ["d"], "upper": ["d"]},
        }
    }
    building = Scenario.model_validate(import_open_rmf(yaml.safe_dump(document)).document)
    shaft = next(o for o in building.floor(1).obstacles if o.id == "lift-shaft")
    centre = Polygon(shaft.vertices()).centroid
    upper_centre = building.place("u4")
    assert (centre.x, centre.y) == (pytest.approx(upper_centre.x, abs=1e-9), pytest.approx(upper_centre.y, abs=1e-9))
    # The reference scale comes from upper's measurement: 200 of its pixels (twice zoomed) are 10 m.
    assert math.dist((building.place("u0").x, building.place("u0").y), (building.place("u1").x, building.place("u1").y)) == pytest.approx(
        10.0
    )
    assert [f.name for f in building.floors] == ["ground", "upper"]
    assert metres


def _one_level_with_lift(**lift) -> dict:
    level = {
        "elevation": 0,
        "vertices": [[0, 0, 0, ""], [400, 0, 0, ""], [400, 400, 0, ""], [0, 400, 0, ""], [50, 50, 0, ""], [90, 50, 0, ""], [90, 90, 0, ""]],
        "measurements": [[0, 1, {"distance": [3, 20.0]}]],  # 20 px per metre
        "floors": [{"vertices": [0, 1, 2, 3]}],
        "holes": [{"vertices": [4, 5, 6]}],
    }
    levels = {
        "L1": level,
        "L2": {**yaml.safe_load(yaml.safe_dump(level)), "elevation": 5},
        "L3": {**yaml.safe_load(yaml.safe_dump(level)), "elevation": 10},
    }
    for name in ("L2", "L3"):
        levels[name]["fiducials"] = [[0, 0, "a"], [400, 0, "b"], [400, 400, "c"]]
    levels["L1"]["fiducials"] = [[0, 0, "a"], [400, 0, "b"], [400, 400, "c"]]
    base = {
        "x": 200,
        "y": 200,
        "yaw": 0.0,
        "width": 2.0,
        "depth": 2.0,
        "doors": {"front": {"x": 0.0, "y": 1.0, "width": 1.0}, "back": {"x": 0.0, "y": -1.0, "width": 1.0}},
    }
    return {"levels": levels, "lifts": {"lift": {**base, **lift}}}


def test_a_lift_shaft_blocks_the_levels_it_passes_and_holes_are_obstacles():
    document = _one_level_with_lift(level_doors={"L1": ["front"], "L3": ["front", "back"]})
    imported = import_open_rmf(yaml.safe_dump(document))
    building = Scenario.model_validate(imported.document)
    for level in (1, 2, 3):  # L2 is passed, not served: its shaft is still there
        assert any(o.id == "lift-shaft" for o in building.floor(level).obstacles)
    hole = next(o for o in building.floor(1).obstacles if o.id == "not-floor-0")
    assert Polygon(hole.vertices()).area == pytest.approx(0.5 * 2.0 * 2.0)  # 40 px legs: 2 m
    assert [s.level for s in building.connector("lift").stops] == [1, 3]
    assert any("level 'L3' has 2 doors; its stop uses the first, 'front'" in w for w in imported.warnings)
    limited = Scenario.model_validate(
        import_open_rmf(yaml.safe_dump(_one_level_with_lift(level_doors={"L1": ["front"], "L2": ["front"]}, highest_floor="L2"))).document
    )
    assert not any(o.id == "lift-shaft" for o in limited.floor(3).obstacles)


def test_a_turned_lift_puts_its_door_stop_on_the_turned_side():
    building = Scenario.model_validate(
        import_open_rmf(yaml.safe_dump(_one_level_with_lift(yaw=math.pi / 2, level_doors={"L1": ["front"], "L2": ["front"]}))).document
    )
    stop = building.connector("lift").stops[0]
    # The cabin's front (+y in its frame) turned a quarter: -x in the world; the stop 1 + 0.05 + 1.0 m out, facing +x.
    assert (stop.x, stop.y) == (pytest.approx(10.0 - 2.05, abs=1e-9), pytest.approx(-10.0, abs=1e-9))
    assert stop.heading == pytest.approx(0.0, abs=1e-9)


def test_separate_floor_regions_keep_the_largest_with_a_warning():
    text, _ = _two_level_map(0.0, 1.0, (0.0, 0.0))
    document = yaml.safe_load(text)
    ground = document["levels"]["ground"]
    ground["vertices"] += [[400, 100, 0, ""], [450, 100, 0, ""], [450, 150, 0, ""]]
    ground["floors"].append({"vertices": [5, 6, 7]})
    imported = import_open_rmf(yaml.safe_dump(document))
    assert any("form 2 separate regions" in w for w in imported.warnings)
    assert Polygon(imported.document["floors"][0]["outline"]).area == pytest.approx(10.0 * 7.5)


def test_lift_timing_comes_from_open_rmf_plugin_defaults(clinic):
    # lift.py: door panels slide half the 1.4 m door at 0.3 m/s, 0.2 m/s^2; the cabin 10 m (L1 -> L2) at 2 m/s, 1.2 m/s^2.
    door_s = 0.7 / 0.3 + 0.3 / 0.2
    travel_s = 10.0 / 2.0 + 2.0 / 1.2
    for connector in clinic.connectors:
        assert connector.timing.door_s == pytest.approx(door_s, abs=1e-3)
        assert connector.timing.per_level_s == pytest.approx(travel_s, abs=1e-3)
        assert connector.timing.wait_s == 0.0

"""ROS map_server maps through a ``ros-maps/1`` manifest: nav2's depot and warehouse checked against
an independent reading of their files, synthetic maps of every mode, and the refusals."""

from __future__ import annotations

import io
import json
import math
import re
from collections.abc import Callable
from itertools import combinations
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import shapely
import yaml
from PIL import Image
from scipy import ndimage

import planner_core
from planner_core.importers.result import ImportedBuilding, MapImportError
from planner_core.importers.ros_maps import import_ros_maps, import_ros_maps_file
from tests.planner_core.importers.test_occupancy import assert_conservative

MAPS = Path(__file__).resolve().parents[3] / "scenarios" / "ros-maps"
MANIFEST = MAPS / "depot-warehouse.manifest.yaml"


# --- an independent reading of the files -------------------------------------------------------


def read_pgm(data: bytes) -> np.ndarray:
    """A binary (P5) 8-bit PGM's pixels, row 0 at the top: header tokens (comments skipped), then width*height bytes."""
    token = re.compile(rb"(?:\s|#[^\n]*\n)*(\S+)")
    position, fields = 0, []
    for _ in range(4):
        match = token.match(data, position)
        fields.append(match.group(1))
        position = match.end()
    magic, width, height, maxval = fields[0], int(fields[1]), int(fields[2]), int(fields[3])
    assert magic == b"P5" and maxval == 255
    pixels = np.frombuffer(data, dtype=np.uint8, count=width * height, offset=position + 1)
    return pixels.reshape(height, width)


def not_free_of(map_name: str) -> tuple[np.ndarray, dict[str, Any]]:
    """The map's cells classified by hand (trinary, not negated: free iff (255 - v) / 255 < free_thresh), row 0 at the bottom."""
    meta = yaml.safe_load((MAPS / f"{map_name}.yaml").read_text())
    assert meta["mode"] == "trinary" and meta["negate"] == 0
    pixels = read_pgm((MAPS / meta["image"]).read_bytes()).astype(float)
    free = (255 - pixels) / 255 < meta["free_thresh"]
    return np.flipud(~free), meta


@pytest.fixture(scope="module")
def imported() -> ImportedBuilding:
    return import_ros_maps_file(MANIFEST)


def floor_of(result: ImportedBuilding, level: int) -> dict[str, Any]:
    return next(floor for floor in result.document["floors"] if floor["level"] == level)


def polygons(floor: dict[str, Any]) -> tuple[list, list[list]]:
    return floor["outline"], [obstacle["polygon"] for obstacle in floor["obstacles"]]


# --- nav2's maps -------------------------------------------------------------------------------


def test_the_manifest_imports_as_a_two_level_scenario(imported: ImportedBuilding):
    scenario = planner_core.Scenario.model_validate(imported.document)
    assert [(f.level, f.name, f.elevation_m) for f in scenario.floors] == [(1, "depot", 0.0), (2, "warehouse", 4.0)]
    assert imported.document["source"] == "ROS map_server maps: depot.yaml, warehouse.yaml"
    assert [c.id for c in scenario.connectors] == ["lift-1"]
    assert {p.name for p in scenario.places} == {"depot-dock", "depot-east", "warehouse-aisle-a", "warehouse-far"}
    # The depot's grey band outside its walls is free at its free_thresh (0.25) but joined to the
    # inside only through gaps of a cell or two; the boxes' grey insides are closed off.
    assert any("depot.yaml (level 'depot'): 4804 free cells" in warning for warning in imported.warnings)
    assert not any("warehouse.yaml" in warning for warning in imported.warnings)


def test_the_depot_covers_every_non_free_cell_and_keeps_the_free_space(imported: ImportedBuilding):
    not_free, meta = not_free_of("depot")
    floor = floor_of(imported, 1)
    seen = assert_conservative(not_free, polygons(floor), resolution_m=meta["resolution"], origin=tuple(meta["origin"]))
    assert seen.not_free_cells == 5947 and seen.far_free_cells_checked > 160_000
    assert seen.cut_off_cells < 0.02 * seen.far_free_cells_checked  # the band outside the walls
    height, width = not_free.shape
    assert (width, height) == (604, 307)
    assert floor["bounds"] == pytest.approx({"x_min": 0.0, "y_min": 0.0, "x_max": 604 * 0.05, "y_max": 307 * 0.05})


def test_a_known_depot_cell_lies_where_computed_by_hand(imported: ImportedBuilding):
    # Pixels (row 46, columns 484 and 485) of depot.pgm are a lone black speck in open floor (nothing
    # else within 6 cells). Rows count from the top of 307: row 307 - 1 - 46 = 260 from the bottom,
    # so with the origin at (0, 0) and 5 cm cells the speck covers [24.20, 24.30] x [13.00, 13.05].
    pixels = read_pgm((MAPS / "depot.pgm").read_bytes())
    assert pixels[46, 484] == pixels[46, 485] == 0 and (pixels[40:53, 478:492] == 0).sum() == 2
    outline_m, obstacles_m = polygons(floor_of(imported, 1))
    outline, obstacles = shapely.Polygon(outline_m), [shapely.Polygon(polygon) for polygon in obstacles_m]
    speck = shapely.box(24.20 + 1e-9, 13.00 + 1e-9, 24.30 - 1e-9, 13.05 - 1e-9)
    assert sum(obstacle.contains(speck) for obstacle in obstacles) == 1
    four_cells_east = shapely.Point(24.30 + 3.5 * 0.05, 13.025)
    assert outline.contains(four_cells_east) and not any(obstacle.intersects(four_cells_east) for obstacle in obstacles)


def test_the_warehouse_covers_every_non_free_cell_and_keeps_the_free_space(imported: ImportedBuilding):
    not_free, meta = not_free_of("warehouse")
    floor = floor_of(imported, 2)
    seen = assert_conservative(not_free, polygons(floor), resolution_m=meta["resolution"], origin=tuple(meta["origin"]), free_stride=5)
    assert seen.not_free_cells == 30951 + 230801 and seen.cut_off_cells < 1e-3 * seen.far_free_cells_checked
    assert not_free.shape == (1674, 1006)
    expected = {"x_min": -15.1, "y_min": -25.0, "x_max": -15.1 + 1006 * 0.03, "y_max": -25.0 + 1674 * 0.03}
    assert floor["bounds"] == pytest.approx(expected)
    # Pixels (602, 99) and (602, 100) are a lone speck: row 1674 - 1 - 602 = 1071 from the bottom,
    # so x in -15.1 + [99, 101] * 0.03, y in -25 + [1071, 1072] * 0.03.
    speck = shapely.box(-15.1 + 99 * 0.03 + 1e-9, -25 + 1071 * 0.03 + 1e-9, -15.1 + 101 * 0.03 - 1e-9, -25 + 1072 * 0.03 - 1e-9)
    assert any(shapely.Polygon(polygon).contains(speck) for polygon in polygons(floor)[1])


def test_the_lift_stops_and_places_are_free_with_room_to_spare(imported: ImportedBuilding):
    manifest = yaml.safe_load(MANIFEST.read_text())
    points = {1: [], 2: []}
    for stop in manifest["connectors"][0]["stops"]:
        points[stop["level"]].append(("lift-1", stop["x"], stop["y"]))
    for place in manifest["places"]:
        points[place["level"]].append((place["name"], place["x"], place["y"]))
    for level, map_name in ((1, "depot"), (2, "warehouse")):
        outline, obstacles = polygons(floor_of(imported, level))
        outline_shape = shapely.Polygon(outline)
        obstacle_union = shapely.union_all([shapely.Polygon(p) for p in obstacles])
        clearance_m = clearance_map(map_name)
        for name, x_m, y_m in points[level]:
            point = shapely.Point(x_m, y_m)
            assert outline_shape.contains(point) and not obstacle_union.intersects(point), name
            assert min(outline_shape.exterior.distance(point), obstacle_union.distance(point)) > 1.0, name
            assert clearance_m(x_m, y_m) >= 2.0, name  # as the README says: 2 m to the nearest non-free cell
        for (a, ax, ay), (b, bx, by) in combinations(points[level], 2):
            assert math.dist((ax, ay), (bx, by)) > 10.0, (a, b)


def clearance_map(map_name: str) -> Callable[[float, float], float]:
    """A lower bound of the distance [m] from a point's cell to the nearest cell that is not free (or outside the map)."""
    not_free, meta = not_free_of(map_name)
    resolution_m, (x0, y0, _) = meta["resolution"], meta["origin"]
    centre_to_centre = ndimage.distance_transform_edt(np.pad(~not_free, 1))[1:-1, 1:-1]
    lower_bound_m = (centre_to_centre - math.sqrt(2)) * resolution_m  # from anywhere in one cell to anywhere in the other

    def clearance_m(x_m: float, y_m: float) -> float:
        return float(lower_bound_m[math.floor((y_m - y0) / resolution_m), math.floor((x_m - x0) / resolution_m)])

    return clearance_m


# --- synthetic maps ------------------------------------------------------------------------------


def pgm(pixels: np.ndarray) -> bytes:
    """A binary PGM of 8-bit pixels, row 0 at the top."""
    height, width = pixels.shape
    return f"P5\n# synthetic\n{width} {height}\n255\n".encode() + np.asarray(pixels, dtype=np.uint8).tobytes()


def png(pixels: np.ndarray, mode: str) -> bytes:
    buffer = io.BytesIO()
    Image.fromarray(np.asarray(pixels, dtype=np.uint8), mode=mode).save(buffer, format="PNG")
    return buffer.getvalue()


def map_yaml(**fields: Any) -> bytes:
    """A map YAML with nav2's usual fields; a field given as None is left out."""
    data = {"image": "m.pgm", "resolution": 0.1, "origin": [0.0, 0.0, 0.0], "negate": 0, "occupied_thresh": 0.65, "free_thresh": 0.25}
    data |= fields
    return yaml.safe_dump({key: value for key, value in data.items() if value is not None}).encode()


def manifest(**fields: Any) -> dict[str, Any]:
    return {"format": "ros-maps/1", "name": "test", "levels": [{"level": 1, "name": "ground", "map": "m.yaml"}]} | fields


def reader(files: dict[str, bytes]) -> Callable[[str], bytes]:
    def read_file(path: str) -> bytes:
        if path not in files:
            raise FileNotFoundError(path)
        return files[path]

    return read_file


def import_synthetic(files: dict[str, bytes], manifest_data: dict[str, Any] | None = None, **options: Any) -> ImportedBuilding:
    text = json.dumps(manifest_data or manifest())
    return import_ros_maps(text, reader(files), manifest_name="test.manifest.json", **options)


def free_image(width: int = 20, height: int = 12, value: int = 254) -> np.ndarray:
    return np.full((height, width), value, dtype=np.uint8)


def assert_imports_as(files: dict[str, bytes], expected_not_free_image: np.ndarray, origin=(0.0, 0.0, 0.0), **options: Any) -> dict:
    """Import the one-level map; check it conservative against the expected non-free pixels (row 0 at the top)."""
    result = import_synthetic(files, **options)
    planner_core.Scenario.model_validate(result.document)
    floor = result.document["floors"][0]
    assert_conservative(np.flipud(expected_not_free_image), polygons(floor), resolution_m=0.1, origin=origin)
    return floor


def test_a_lone_occupied_pixel_is_an_obstacle_where_computed_by_hand():
    image = free_image()
    image[3, 5] = 0
    floor = assert_imports_as({"m.yaml": map_yaml(origin=[1.0, 2.0, 0.0]), "m.pgm": pgm(image)}, image == 0, origin=(1.0, 2.0, 0.0))
    # Row 3 from the top of 12 is row 8 from the bottom: [1.5, 1.6] x [2.8, 2.9].
    (obstacle,) = floor["obstacles"]
    assert obstacle["id"] == "cells-1" and shapely.Polygon(obstacle["polygon"]).contains(shapely.box(1.5, 2.8, 1.6, 2.9))
    assert floor["bounds"] == pytest.approx({"x_min": 1.0, "y_min": 2.0, "x_max": 3.0, "y_max": 3.2})


def test_an_ascii_pgm_reads_like_a_binary_one():
    image = free_image()
    image[3, 5] = 0
    ascii_pgm = b"P2\n20 12\n255\n" + " ".join(str(v) for v in image.ravel()).encode() + b"\n"
    binary = import_synthetic({"m.yaml": map_yaml(), "m.pgm": pgm(image)}).document
    assert import_synthetic({"m.yaml": map_yaml(), "m.pgm": ascii_pgm}).document == binary


def test_unknown_and_occupied_trinary_pixels_are_obstacles():
    image = free_image()
    image[2:5, 3:6] = 128  # p = 0.498: neither free nor occupied
    image[8, 12:16] = 0
    image[8, 4] = 200  # p = 0.216 < 0.25: free
    floor = assert_imports_as({"m.yaml": map_yaml(), "m.pgm": pgm(image)}, (image == 128) | (image == 0))
    assert len(floor["obstacles"]) == 2


def test_negate_reads_dark_as_free():
    image = free_image()
    image[2:5, 3:6] = 128
    image[8, 12:16] = 0
    plain = import_synthetic({"m.yaml": map_yaml(), "m.pgm": pgm(image)}).document
    negated = import_synthetic({"m.yaml": map_yaml(negate=1), "m.pgm": pgm(255 - image)}).document
    assert negated == plain


def test_scale_mode_treats_probabilities_and_transparency_as_not_free():
    grey = free_image(value=255)
    alpha = np.full_like(grey, 255)
    grey[2, 2:6] = 200  # p = 0.216: free
    grey[6, 3] = 150  # p = 0.41: a probability, not free
    alpha[9, 10:13] = 0  # transparent white: unknown
    alpha[3, 15] = 128  # half transparent: unknown too
    files = {"m.yaml": map_yaml(mode="scale", image="m.png"), "m.png": png(np.dstack([grey, alpha]), "LA")}
    assert_imports_as(files, (grey == 150) | (alpha < 255))


def test_raw_mode_reads_percent_and_ignores_negate_with_a_warning():
    image = np.zeros((12, 20), dtype=np.uint8)  # 0 %: free
    image[2, 3] = 20  # 20 % < 25 %: free
    image[4, 3:6] = 30  # 30 %: not free
    image[7, 10] = 100
    image[9, 14:17] = 101  # above 100: unknown
    image[10, 2] = 255
    expected = image >= 30
    assert_imports_as({"m.yaml": map_yaml(mode="raw"), "m.pgm": pgm(image)}, expected)
    result = import_synthetic({"m.yaml": map_yaml(mode="raw", negate=1), "m.pgm": pgm(image)})
    assert result.warnings[0] == "m.yaml (level 'ground'): negate is ignored in raw mode, as nav2_map_server does"
    assert_conservative(np.flipud(expected), polygons(result.document["floors"][0]), resolution_m=0.1)


def test_a_turned_map_puts_its_corners_and_cells_where_computed_by_hand():
    image = free_image()
    image[3, 5] = 0
    yaw = 0.5
    files = {"m.yaml": map_yaml(origin=[1.0, 2.0, yaw]), "m.pgm": pgm(image)}
    floor = assert_imports_as(files, image == 0, origin=(1.0, 2.0, yaw))
    c, s = math.cos(yaw), math.sin(yaw)
    # The map is 2.0 m x 1.2 m; its corners (0, 0), (2, 0), (2, 1.2), (0, 1.2) turned by yaw about the origin.
    corners = [(1.0, 2.0), (1.0 + 2 * c, 2.0 + 2 * s), (1.0 + 2 * c - 1.2 * s, 2.0 + 2 * s + 1.2 * c), (1.0 - 1.2 * s, 2.0 + 1.2 * c)]
    xs, ys = zip(*corners)
    assert floor["bounds"] == pytest.approx({"x_min": min(xs), "y_min": min(ys), "x_max": max(xs), "y_max": max(ys)})
    # The occupied cell's centre: (0.55, 0.85) in the map frame.
    centre = (1.0 + 0.55 * c - 0.85 * s, 2.0 + 0.55 * s + 0.85 * c)
    assert shapely.Polygon(floor["obstacles"][0]["polygon"]).contains(shapely.Point(centre))


def test_a_colour_png_averages_its_channels():
    rgb = np.full((12, 20, 3), 254, dtype=np.uint8)
    rgb[2, 3] = (255, 0, 0)  # mean 85: p = 0.667, occupied
    rgb[5, 8:11] = (0, 255, 255)  # mean 170: p = 0.333, unknown
    rgb[9, 15] = (250, 250, 200)  # mean 233.3: p = 0.085, free
    files = {"m.yaml": map_yaml(image="m.png"), "m.png": png(rgb, "RGB")}
    floor = assert_imports_as(files, rgb.mean(axis=2) < 200)
    assert len(floor["obstacles"]) == 2


def test_a_trinary_png_averages_its_alpha_in_as_nav2_does():
    rgba = np.full((12, 20, 4), 255, dtype=np.uint8)
    rgba[3, 4:7, 3] = 0  # transparent white: (3 * 255 + 0) / 4 = 191.25, p = 0.25, not below free_thresh
    rgba[8, 12, 3] = 200  # (3 * 255 + 200) / 4 = 241.25, p = 0.054: free
    files = {"m.yaml": map_yaml(image="m.png"), "m.png": png(rgba, "RGBA")}
    floor = assert_imports_as(files, rgba[..., 3] == 0)
    assert len(floor["obstacles"]) == 1


def test_a_sixteen_bit_pgm_is_scaled_to_eight_bits():
    image = np.full((12, 20), 65535, dtype=">u2")
    image[6, 6:9] = 20000  # 20000 / 257 = 77.8: p = 0.695, occupied
    data = b"P5\n20 12\n65535\n" + image.tobytes()
    assert_imports_as({"m.yaml": map_yaml(), "m.pgm": data}, image == 20000)


def test_connectors_and_places_pass_through_and_a_description_is_kept():
    image = free_image()
    connectors = [{"id": "lift-1", "kind": "lift", "stops": [{"level": 1, "x": 0.5, "y": 0.5}, {"level": 2, "x": 0.5, "y": 0.5}]}]
    places = [{"name": "dock", "level": 2, "x": 1.0, "y": 0.6, "heading": 0.5}]
    levels = [{"level": 1, "map": "m.yaml"}, {"level": 2, "name": "upper", "map": "sub/m.yaml", "elevation_m": 3.5}]
    files = {"m.yaml": map_yaml(), "m.pgm": pgm(image), "sub/m.yaml": map_yaml(image="../m.pgm")}
    data = manifest(levels=levels, connectors=connectors, places=places, description="two copies")
    document = import_synthetic(files, data).document
    assert document["connectors"] == connectors and document["places"] == places and document["description"] == "two copies"
    assert [sorted(floor) for floor in document["floors"]] == [
        ["bounds", "level", "obstacles", "outline"],
        ["bounds", "elevation_m", "level", "name", "obstacles", "outline"],
    ]
    planner_core.Scenario.model_validate(document)


# --- refusals -------------------------------------------------------------------------------------


def good_files() -> dict[str, bytes]:
    image = free_image()
    image[4:6, 4:6] = 0
    return {"m.yaml": map_yaml(), "m.pgm": pgm(image)}


TWO_LEVELS = [{"level": 1, "name": "ground", "map": "m.yaml"}, {"level": 1, "name": "upper", "map": "m.yaml"}]
LIFT_TO_LEVEL_3 = [{"id": "lift-9", "stops": [{"level": 1, "x": 1, "y": 1}, {"level": 3, "x": 1, "y": 1}]}]
# (case, files changed, manifest changed or raw manifest text, error's file, level, element, words of the message)
REFUSALS = [
    ("malformed manifest", {}, "format: [ros-maps/1", "test.manifest.json", None, None, "malformed YAML at line 2"),
    ("wrong format", {}, manifest(format="ros-maps/2"), "test.manifest.json", None, None, "format must be 'ros-maps/1'"),
    ("unknown key", {}, manifest(floors=[]), "test.manifest.json", None, None, "unknown keys floors"),
    ("level twice", {}, manifest(levels=TWO_LEVELS), "test.manifest.json", "upper", "levels[1]", "level 1 is listed twice"),
    ("level not a number", {}, manifest(levels=[{"level": "1", "map": "m.yaml"}]), "test.manifest.json", None, "levels[0]", "integer"),
    (
        "map missing",
        {},
        manifest(levels=[{"level": 1, "name": "ground", "map": "x.yaml"}]),
        "test.manifest.json",
        "ground",
        "map 'x.yaml'",
        "not found",
    ),
    ("malformed map YAML", {"m.yaml": b"image: [m.pgm\n"}, None, "m.yaml", "ground", None, "malformed YAML"),
    ("map YAML not a mapping", {"m.yaml": b"- m.pgm\n"}, None, "m.yaml", "ground", None, "must be a mapping"),
    ("missing keys", {"m.yaml": map_yaml(negate=None, free_thresh=None)}, None, "m.yaml", "ground", None, "missing negate, free_thresh"),
    ("zero resolution", {"m.yaml": map_yaml(resolution=0)}, None, "m.yaml", "ground", None, "resolution must be positive"),
    ("negative resolution", {"m.yaml": map_yaml(resolution=-0.05)}, None, "m.yaml", "ground", None, "resolution must be positive"),
    (
        "resolution not a number",
        {"m.yaml": map_yaml(resolution="fine")},
        None,
        "m.yaml",
        "ground",
        None,
        "resolution must be a finite number",
    ),
    ("short origin", {"m.yaml": map_yaml(origin=[0, 0])}, None, "m.yaml", "ground", None, "origin must be [x, y, yaw]"),
    (
        "threshold above 1",
        {"m.yaml": map_yaml(occupied_thresh=1.5)},
        None,
        "m.yaml",
        "ground",
        None,
        "occupied_thresh must be within [0, 1]",
    ),
    ("threshold below 0", {"m.yaml": map_yaml(free_thresh=-0.1)}, None, "m.yaml", "ground", None, "free_thresh must be within [0, 1]"),
    ("free above occupied", {"m.yaml": map_yaml(free_thresh=0.7)}, None, "m.yaml", "ground", None, "free_thresh (0.7) must be below"),
    ("unknown mode", {"m.yaml": map_yaml(mode="ternary")}, None, "m.yaml", "ground", None, "mode must be one of trinary, scale, raw"),
    ("bad negate", {"m.yaml": map_yaml(negate=2)}, None, "m.yaml", "ground", None, "negate must be 0 or 1"),
    ("absolute image", {"m.yaml": map_yaml(image="/maps/m.pgm")}, None, "m.yaml", "ground", None, "relative to the map YAML"),
    ("image missing", {"m.yaml": map_yaml(image="other.pgm")}, None, "m.yaml", "ground", "image 'other.pgm'", "'other.pgm' not found"),
    ("image undecodable", {"m.pgm": b"not an image at all"}, None, "m.pgm", "ground", None, "cannot decode the image"),
    ("PGM truncated", {"m.pgm": b"P5\n20 12\n255\n" + bytes(100)}, None, "m.pgm", "ground", None, "truncated"),
    ("image too large", {"m.pgm": b"P5\n6000 5000\n255\n"}, None, "m.pgm", "ground", None, "6000 x 5000 cells, more than 25000000"),
    ("no free cell", {"m.pgm": pgm(np.zeros((12, 20)))}, None, "m.pgm", "ground", None, "no free cell"),
    ("stop on unknown level", {}, manifest(connectors=LIFT_TO_LEVEL_3), "test.manifest.json", None, "connector 'lift-9'", "level 3"),
    (
        "place on unknown level",
        {},
        manifest(places=[{"name": "dock", "level": 2, "x": 1, "y": 1}]),
        "test.manifest.json",
        None,
        "place 'dock'",
        "level 2",
    ),
    (
        "two places, one name",
        {},
        manifest(places=[{"name": "dock", "level": 1, "x": 1, "y": 1}, {"name": "dock", "level": 1, "x": 1.5, "y": 1}]),
        "test.manifest.json",
        None,
        "place 'dock'",
        "used by two places",
    ),
]


@pytest.mark.parametrize(
    ("files_changed", "manifest_data", "file", "level", "element", "words"),
    [case[1:] for case in REFUSALS],
    ids=[case[0] for case in REFUSALS],
)
def test_bad_input_is_refused_naming_the_file_level_and_element(files_changed, manifest_data, file, level, element, words):
    files = good_files() | files_changed
    text = manifest_data if isinstance(manifest_data, str) else json.dumps(manifest_data or manifest())
    with pytest.raises(MapImportError) as caught:
        import_ros_maps(text, reader(files), manifest_name="test.manifest.json")
    error = caught.value
    message = str(error)
    assert words in message
    assert (error.file, error.level, error.element) == (file, level, element)
    assert message.startswith(file)
    for part in (level, element):
        assert part is None or part in message


def test_the_good_synthetic_files_import():
    assert len(import_synthetic(good_files()).document["floors"][0]["obstacles"]) == 1


def test_a_missing_manifest_file_is_refused(tmp_path: Path):
    with pytest.raises(MapImportError, match="absent.yaml: cannot read the file"):
        import_ros_maps_file(tmp_path / "absent.yaml")

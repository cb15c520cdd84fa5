"""Open-RMF building maps (``*.building.yaml``) into ``agv-building/1``.

Coordinates are the metres Open-RMF's own tools (``rmf_building_map_tools``) give, so that a
trajectory can go back to an Open-RMF system unchanged:

- ``reference_image`` (the default): pixels with y pointing down. y is negated; the reference
  level (``reference_level_name``, else the first) is scaled by the mean of its measurements
  (metres over pixel length); every other level is mapped onto it by the fiducials the two share:
  rotation the negated circular mean of the bearing differences, scale the reference scale over
  the mean distance ratio, translation the mean offset of the rotated, rescaled fiducials.
- ``cartesian_meters``: taken as it is.

Levels are numbered 1, 2, ... by elevation (ties in file order), their names kept. Walls become
raw obstacles 0.1 m thick, reaching half a thickness past each end as Open-RMF draws them. A
level's floor polygons, united, become its ``outline`` (holes in it and ``holes`` become
obstacles). Doors are gaps in the walls, so passable. Each lift becomes a ``lift`` connector with a
stop per level of its ``level_doors``: ``door`` (default) in front of the shaft door, facing the
cabin, :data:`DOOR_STOP_DISTANCE_M` out; or ``cabin``, at the cabin's centre facing the door.
With ``door`` stops the shaft is an obstacle on every level it passes; with ``cabin`` stops the
cabin is drivable and its walls, open at the doors of the level, are obstacles. Named vertices
become places. Models, lanes and the rest are named in warnings.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
import shapely
from shapely.geometry import LineString, Polygon

from planner_core.importers.result import ImportedBuilding, MapImportError
from planner_core.importers.yaml_source import finite_number, load_yaml, short
from planner_core.map.building import MAX_OUTLINE_VERTICES

logger = logging.getLogger(__name__)
LiftStop = Literal["door", "cabin"]
WALL_THICKNESS_M = 0.1  # Open-RMF's wall.py
SHAFT_GAP_M = 0.05  # lift.py: the gap between the cabin and its shaft on every side
# A ``door`` stop's rear axle, out from the shaft door: our default vehicle's footprint centre is
# then 0.8 m out, 0.47 m more than its half-diagonal.
DOOR_STOP_DISTANCE_M = 1.0
# Open-RMF's lift plugin defaults (lift.py): each door panel slides half the door's width at
# 0.3 m/s, 0.2 m/s^2; the cabin travels at 2 m/s, 1.2 m/s^2. The files carry no motion parameters,
# so a lift's ``timing`` is worked out from these, its doors' widths and its levels' elevations.
DOOR_SPEED_M_S, DOOR_ACCELERATION_M_S2 = 0.3, 0.2
CABIN_SPEED_M_S, CABIN_ACCELERATION_M_S2 = 2.0, 1.2
# Bounds reach this far past everything a level holds.
BOUNDS_MARGIN_M = 1.0
# Outline vertices closer than this to the straight line of their neighbours are dropped: the
# outline shrinks or grows by at most this, far below any door's width.
OUTLINE_SIMPLIFY_M = 0.01
# What a level may hold that the planner does not use (drawings and layers are pictures only).
_UNUSED_LEVEL_KEYS = ("models", "lanes", "human_lanes", "constraints", "features", "rois")


@dataclass(frozen=True)
class _Transform:
    """Open-RMF's level transform: ``rotation(p) * scale + translation`` (transform.py)."""

    scale: float = 1.0
    rotation_rad: float = 0.0
    translation: tuple[float, float] = (0.0, 0.0)

    def apply(self, points: np.ndarray) -> np.ndarray:
        c, s = math.cos(self.rotation_rad), math.sin(self.rotation_rad)
        rotated = points @ np.array([[c, s], [-s, c]])
        return rotated * self.scale + np.asarray(self.translation)


@dataclass
class _Level:
    """One level as read: its name, elevation, vertices (already y-flipped) and raw yaml."""

    name: str
    elevation_m: float
    vertices: np.ndarray
    names: list[str]
    data: dict[str, Any]
    transform: _Transform = _Transform()


def import_open_rmf(
    text: str | bytes,
    *,
    file_name: str = "building.yaml",
    lift_stop: LiftStop = "door",
    door_stop_distance_m: float = DOOR_STOP_DISTANCE_M,
) -> ImportedBuilding:
    """Read an Open-RMF ``.building.yaml`` (its text); :class:`MapImportError` names what it refuses."""
    reader = _Reader(file_name)
    root = reader.load(text)
    try:
        return reader.building(root, lift_stop, door_stop_distance_m)
    except (TypeError, ValueError, KeyError, IndexError, AttributeError, ZeroDivisionError, shapely.errors.GEOSException) as error:
        # The typed reads below refuse what they expect; anything else malformed still gets a clear refusal, not a 500.
        logger.warning("Open-RMF import of %s refused by a fallback: %r", file_name, error)
        raise reader.fail(f"malformed map: {short(str(error))}") from error


def import_open_rmf_file(path: str | Path, **options: Any) -> ImportedBuilding:
    """:func:`import_open_rmf` of a file on disk."""
    path = Path(path)
    try:
        text = path.read_bytes()
    except OSError as error:
        raise MapImportError(f"cannot read the file: {error.strerror}", file=str(path)) from error
    return import_open_rmf(text, file_name=path.name, **options)


class _Reader:
    """The state of one import: the file name for messages and the warnings so far."""

    def __init__(self, file_name: str) -> None:
        self.file = file_name
        self.warnings: list[str] = []

    def fail(self, message: str, level: str | None = None, element: str | None = None) -> MapImportError:
        return MapImportError(message, file=self.file, level=level, element=element)

    def load(self, text: str | bytes) -> dict[str, Any]:
        root = load_yaml(text, file=self.file)
        if not isinstance(root, dict) or not isinstance(root.get("levels"), dict) or not root["levels"]:
            raise self.fail("not an Open-RMF building map: no 'levels' mapping")
        return root

    # Typed reads of client data: each refuses, naming where, what is not of the form Open-RMF writes.

    def mapping(self, value: Any, what: str, level: str | None = None) -> dict[str, Any]:
        if value is None:
            return {}
        if not isinstance(value, dict):
            raise self.fail(f"must be a mapping, not {short(value)}", level=level, element=what)
        return value

    def sequence(self, value: Any, what: str, level: str | None = None) -> list[Any]:
        if value is None:
            return []
        if not isinstance(value, list):
            raise self.fail(f"must be a list, not {short(value)}", level=level, element=what)
        return value

    def number(self, value: Any, what: str, level: str | None = None, *, positive: bool = False) -> float:
        number = finite_number(value)
        if number is None or (positive and number <= 0):
            kind = "a positive number" if positive else "a finite number"
            raise self.fail(f"must be {kind}, not {short(value)}", level=level, element=what)
        return number

    def name(self, value: Any, what: str, level: str | None = None) -> str:
        if isinstance(value, bool) or not isinstance(value, str | int) or len(str(value)) > 200:
            raise self.fail(f"must be a name (a string), not {short(value)}", level=level, element=what)
        return str(value)

    def index(self, value: Any, count: int, what: str, level: str | None = None) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(f"vertex indices must be integers, not {short(value)}", level=level, element=what)
        if not 0 <= value < count:
            raise self.fail(f"names vertex {value}, but the level has {count}", level=level, element=what)
        return value

    def building(self, root: dict[str, Any], lift_stop: LiftStop, door_stop_distance_m: float) -> ImportedBuilding:
        system = root.get("coordinate_system", "reference_image")
        if system not in ("reference_image", "cartesian_meters"):
            raise self.fail(f"coordinate_system {short(system)} is not supported (reference_image or cartesian_meters)")
        y_flip = -1.0 if system == "reference_image" else 1.0
        levels: dict[str, _Level] = {}
        for key, data in root["levels"].items():
            name = self.name(key, "levels")
            if name in levels:
                raise self.fail("two levels have this name", level=name)
            levels[name] = self.level(name, data, y_flip)
        reference_name = self.name(root.get("reference_level_name") or next(iter(levels)), "reference_level_name")
        if reference_name not in levels:
            raise self.fail(f"reference_level_name '{reference_name}' names no level")
        if system == "reference_image":
            self.fit_levels(levels, reference_name)
        numbers = {level.name: number for number, level in enumerate(sorted(levels.values(), key=lambda lv: lv.elevation_m), start=1)}
        lifts_data = self.mapping(root.get("lifts"), "lifts")
        lifts = [self.lift(self.name(name, "lifts"), data, levels, reference_name, y_flip) for name, data in lifts_data.items()]
        floors = [self.floor(level, numbers[level.name], lifts, lift_stop) for level in levels.values()]
        elevations = {level.name: level.elevation_m for level in levels.values()}
        connectors = [c for c in (lift.connector(numbers, elevations, lift_stop, door_stop_distance_m) for lift in lifts) if c is not None]
        places = self.places(levels, numbers)
        self.set_bounds(floors, connectors, places)
        floors.sort(key=lambda floor: floor["level"])
        document = {
            "format": "agv-building/1",
            "name": self.name(root.get("name") or root.get("building_name") or Path(self.file).name.split(".")[0], "name")[:200],
            "source": f"Open-RMF building map {self.file} ({system}; lift stops: {lift_stop})",
            "floors": floors,
            "connectors": connectors,
            "places": places,
        }
        return ImportedBuilding(document, self.warnings)

    def set_bounds(self, floors: list[dict[str, Any]], connectors: list[dict[str, Any]], places: list[dict[str, Any]]) -> None:
        """Set each floor's bounds: everything on it (vertices, walls, outline, stops, places) plus :data:`BOUNDS_MARGIN_M`."""
        for floor in floors:
            points = [point for obstacle in floor["obstacles"] for point in obstacle["polygon"]] + list(floor.get("outline") or [])
            points += [[s["x"], s["y"]] for c in connectors for s in c["stops"] if s["level"] == floor["level"]]
            points += [[p["x"], p["y"]] for p in places if p["level"] == floor["level"]]
            extent = floor.pop("_extent")
            if extent is not None:
                points += extent
            if not points:
                raise MapImportError("the level has nothing on it (no vertices)", file=self.file, level=floor["name"])
            array = np.array(points)
            low, high = array.min(axis=0) - BOUNDS_MARGIN_M, array.max(axis=0) + BOUNDS_MARGIN_M
            floor["bounds"] = {"x_min": float(low[0]), "y_min": float(low[1]), "x_max": float(high[0]), "y_max": float(high[1])}

    def level(self, name: str, data: Any, y_flip: float) -> _Level:
        data = self.mapping(data, "the level", level=name)
        coordinates: list[list[float]] = []
        names: list[str] = []
        for index, vertex in enumerate(self.sequence(data.get("vertices"), "vertices", name)):
            what = f"vertices[{index}]"
            if not isinstance(vertex, list) or len(vertex) < 2:
                raise self.fail(f"a vertex is [x, y, z, name], not {short(vertex)}", level=name, element=what)
            coordinates.append([self.number(vertex[0], what, name), self.number(vertex[1], what, name) * y_flip])
            label = vertex[3] if len(vertex) > 3 and vertex[3] is not None else ""
            names.append(self.name(label, what, name) if label != "" else "")
        vertices = np.array(coordinates, dtype=float).reshape(-1, 2)
        elevation = self.number(data.get("elevation", 0.0), "elevation", name)
        unused = [key for key in _UNUSED_LEVEL_KEYS if data.get(key)]
        if unused:
            counts = ", ".join(f"{key} ({len(data[key]) if hasattr(data[key], '__len__') else 1})" for key in unused)
            self.warnings.append(f"level '{name}': not used by the planner: {counts}")
        return _Level(name, elevation, vertices, names, data)

    def fit_levels(self, levels: dict[str, _Level], reference_name: str) -> None:
        """Scale the reference level by its measurements and map every other level onto it by shared fiducials."""
        reference = levels[reference_name]
        ratios = []
        for index, edge in enumerate(self.sequence(reference.data.get("measurements"), "measurements", reference.name)):
            what = f"measurements[{index}]"
            a, b = self.edge_ends(reference, edge, what)
            distance = self.number(_param(edge, "distance"), f"{what}: distance", reference.name, positive=True)
            length = float(np.linalg.norm(reference.vertices[a] - reference.vertices[b]))
            if length <= 0:
                raise self.fail("a measurement needs two distinct vertices", level=reference.name, element=what)
            ratios.append(distance / length)
        if not ratios:
            raise self.fail(
                "the reference level has no measurements, so no scale (metres per pixel)", level=reference.name, element="measurements"
            )
        reference.transform = _Transform(scale=sum(ratios) / len(ratios))
        for level in levels.values():
            if level is not reference:
                level.transform = self.fiducial_fit(reference, level)

    def fiducial_fit(self, reference: _Level, level: _Level) -> _Transform:
        """transform.py's ``set_from_fiducials``: the level's transform from the fiducials it shares with the reference."""
        ours = self.fiducials(level)
        pairs = [(np.array(ref_xy), np.array(ours[name])) for name, ref_xy in self.fiducials(reference).items() if name in ours]
        if len(pairs) < 2:
            raise self.fail(
                f"shares {len(pairs)} fiducial(s) with the reference level '{reference.name}'; at least 2 are needed to place it",
                level=level.name,
                element="fiducials",
            )
        sin_sum = cos_sum = ratio_sum = 0.0
        count = 0
        for i in range(len(pairs)):
            for j in range(i + 1, len(pairs)):
                ref_d, our_d = pairs[j][0] - pairs[i][0], pairs[j][1] - pairs[i][1]
                if np.linalg.norm(ref_d) <= 1e-9 or np.linalg.norm(our_d) <= 1e-9:
                    raise self.fail(
                        "two shared fiducials sit at one point, so they cannot place the level", level=level.name, element="fiducials"
                    )
                turn = math.atan2(our_d[1], our_d[0]) - math.atan2(ref_d[1], ref_d[0])
                sin_sum, cos_sum = sin_sum + math.sin(turn), cos_sum + math.cos(turn)
                ratio_sum += float(np.linalg.norm(our_d) / np.linalg.norm(ref_d))
                count += 1
        rotation = -math.atan2(sin_sum, cos_sum)
        ratio = ratio_sum / count
        ref_scale = reference.transform.scale
        c, s = math.cos(rotation), math.sin(rotation)
        offsets = [np.array([[c, -s], [s, c]]) @ (ours_xy / ratio) - ref_xy for ref_xy, ours_xy in pairs]
        translation = -ref_scale * np.mean(offsets, axis=0)
        return _Transform(scale=ref_scale / ratio, rotation_rad=rotation, translation=(float(translation[0]), float(translation[1])))

    def fiducials(self, level: _Level) -> dict[str, tuple[float, float]]:
        """A level's fiducials by name, y negated (``[x, y, name]`` in pixels)."""
        found: dict[str, tuple[float, float]] = {}
        for index, fiducial in enumerate(self.sequence(level.data.get("fiducials"), "fiducials", level.name)):
            what = f"fiducials[{index}]"
            if not isinstance(fiducial, list) or len(fiducial) < 3:
                raise self.fail(f"a fiducial is [x, y, name], not {short(fiducial)}", level=level.name, element=what)
            found[self.name(fiducial[2], what, level.name)] = (
                self.number(fiducial[0], what, level.name),
                -self.number(fiducial[1], what, level.name),
            )
        return found

    def edge_ends(self, level: _Level, edge: Any, element: str) -> tuple[int, int]:
        if not isinstance(edge, list) or len(edge) < 2:
            raise self.fail(f"an edge is [vertex, vertex, parameters], not {short(edge)}", level=level.name, element=element)
        count = len(level.vertices)
        return self.index(edge[0], count, element, level.name), self.index(edge[1], count, element, level.name)

    def polygon(self, level: _Level, spec: Any, element: str) -> shapely.Geometry:
        indices = self.mapping(spec, element, level.name).get("vertices")
        if not isinstance(indices, list) or len(indices) < 3:
            raise self.fail("a polygon needs at least 3 vertex indices", level=level.name, element=element)
        rows = [self.index(i, len(level.vertices), element, level.name) for i in indices]
        return shapely.make_valid(Polygon(level.transform.apply(level.vertices[rows])))

    def floor(self, level: _Level, number: int, lifts: list[_Lift], lift_stop: LiftStop) -> dict[str, Any]:
        points = level.transform.apply(level.vertices) if len(level.vertices) else level.vertices
        obstacles: list[dict[str, Any]] = []
        for index, wall in enumerate(self.sequence(level.data.get("walls"), "walls", level.name)):
            a, b = self.edge_ends(level, wall, f"walls[{index}]")
            if np.allclose(points[a], points[b]):
                self.warnings.append(f"level '{level.name}': walls[{index}] has zero length; skipped")
                continue
            footprint = LineString([points[a], points[b]]).buffer(WALL_THICKNESS_M / 2, cap_style="square", join_style="mitre")
            obstacles.append({"id": f"wall-{index}", "polygon": _ring(footprint)})
        floor_specs = self.sequence(level.data.get("floors"), "floors", level.name)
        floor_area = shapely.union_all([self.polygon(level, spec, f"floors[{i}]") for i, spec in enumerate(floor_specs)])
        for index, spec in enumerate(self.sequence(level.data.get("holes"), "holes", level.name)):
            floor_area = floor_area.difference(self.polygon(level, spec, f"holes[{index}]"))
        for lift in lifts:
            if lift.passes(level):
                if lift_stop == "cabin" and lift.serves(level.name):
                    if not floor_area.is_empty:  # without floor polygons the whole level is drivable already
                        # Open-RMF's floors have the shaft cut out: the cabin and its door openings join the floor.
                        floor_area = floor_area.union(lift.cabin).union(shapely.union_all(lift.door_openings(level.name)))
                    obstacles += [
                        {"id": f"{lift.name}-wall-{i}", "polygon": _ring(part)} for i, part in enumerate(lift.cabin_walls(level.name))
                    ]
                else:
                    obstacles.append({"id": f"{lift.name}-shaft", "polygon": _ring(lift.shaft)})
        floor: dict[str, Any] = {"level": number, "name": level.name, "elevation_m": level.elevation_m, "obstacles": obstacles}
        if not floor_area.is_empty:
            outline, inner = self.outline(level, floor_area)
            floor["outline"] = outline
            obstacles += [{"id": f"not-floor-{i}", "polygon": hole} for i, hole in enumerate(inner)]
        else:
            self.warnings.append(f"level '{level.name}': no floor polygons; the whole of its bounds is drivable")
        floor["_extent"] = [points.min(axis=0).tolist(), points.max(axis=0).tolist()] if len(points) else None
        return floor

    def outline(self, level: _Level, area: shapely.Geometry) -> tuple[list[list[float]], list[list[list[float]]]]:
        """The largest part of the floor area as the outline (others named in a warning) and its holes as obstacles."""
        parts = sorted((p for p in shapely.get_parts(area) if isinstance(p, Polygon) and p.area > 0), key=lambda p: -p.area)
        if not parts:
            raise self.fail("its floor polygons enclose no area", level=level.name, element="floors")
        if len(parts) > 1:
            lost = sum(p.area for p in parts[1:])
            self.warnings.append(
                f"level '{level.name}': the floor polygons form {len(parts)} separate regions; the largest is the outline, "
                f"the other {len(parts) - 1} ({lost:.1f} m2) cannot be reached and count as obstacles"
            )
        main = parts[0].simplify(OUTLINE_SIMPLIFY_M)
        if len(main.exterior.coords) - 1 > MAX_OUTLINE_VERTICES:
            raise self.fail(
                f"the floor outline has {len(main.exterior.coords) - 1} vertices, more than {MAX_OUTLINE_VERTICES}", level=level.name
            )
        holes = [_ring(Polygon(ring)) for ring in main.interiors if Polygon(ring).area > 1e-9]
        return _ring(Polygon(main.exterior)), holes

    def lift(self, name: str, data: Any, levels: dict[str, _Level], reference_level: str, y_flip: float) -> _Lift:
        """A lift in metres; its position is in its ``reference_floor_name``'s pixels (default: the reference level's)."""
        what = f"lift '{name}'"
        data = self.mapping(data, what)

        def level_named(key: str) -> str:
            level_name = self.name(data[key], f"{what}: {key}")
            if level_name not in levels:
                raise self.fail(f"its {key} names level '{level_name}', which the file does not have", element=what)
            return level_name

        reference = level_named("reference_floor_name") if data.get("reference_floor_name") else reference_level
        x_px, y_px = self.number(data.get("x"), f"{what}: x"), self.number(data.get("y"), f"{what}: y")
        centre = levels[reference].transform.apply(np.array([[x_px, y_px * y_flip]]))[0]
        width = self.number(data.get("width"), f"{what}: width", positive=True)
        depth = self.number(data.get("depth"), f"{what}: depth", positive=True)
        yaw = self.number(data.get("yaw", 0.0), f"{what}: yaw")
        doors: dict[str, tuple[float, float, float]] = {}
        for door, spec in self.mapping(data.get("doors"), f"{what}: doors").items():
            door_what = f"{what}: door {short(door)}"
            spec = self.mapping(spec, door_what)
            doors[self.name(door, door_what)] = (
                self.number(spec.get("x"), f"{door_what}: x"),
                self.number(spec.get("y"), f"{door_what}: y"),
                self.number(spec.get("width", 1.0), f"{door_what}: width", positive=True),
            )
        level_doors: dict[str, list[str]] = {}
        for level_key, names in self.mapping(data.get("level_doors"), f"{what}: level_doors").items():
            level_name = self.name(level_key, f"{what}: level_doors")
            if level_name not in levels:
                raise self.fail(f"its level_doors names level '{level_name}', which the file does not have", element=what)
            level_doors[level_name] = [self.name(door, f"{what}: level_doors") for door in self.sequence(names, f"{what}: level_doors")]
            for door in level_doors[level_name]:
                if door not in doors:
                    raise self.fail(f"level_doors names door '{door}' on '{level_name}', which the lift does not have", element=what)
        low = levels[level_named("lowest_floor")].elevation_m if data.get("lowest_floor") else -math.inf
        high = levels[level_named("highest_floor")].elevation_m if data.get("highest_floor") else math.inf
        return _Lift(name, centre, width, depth, yaw, doors, level_doors, (low, high), self)

    def places(self, levels: dict[str, _Level], numbers: dict[str, int]) -> list[dict[str, Any]]:
        """Named vertices as places. Real maps reuse a name (the airport terminal has seven, on vertices
        metres apart): the first keeps it, later ones get ``-2``, ``-3``, ... and a warning names them."""
        places: list[dict[str, Any]] = []
        taken = {name for level in levels.values() for name in level.names if name}
        seen: set[str] = set()
        renamed: list[str] = []
        for level in levels.values():
            points = level.transform.apply(level.vertices) if len(level.vertices) else level.vertices
            for index, name in enumerate(level.names):
                if not name:
                    continue
                unique = name
                suffix = 2
                while unique in seen or (unique != name and unique in taken):
                    unique, suffix = f"{name}-{suffix}", suffix + 1
                if unique != name:
                    renamed.append(f"'{name}' (level '{level.name}', vertices[{index}]) as '{unique}'")
                seen.add(unique)
                x, y = points[index]
                places.append({"name": unique, "level": numbers[level.name], "x": float(x), "y": float(y)})
        if renamed:
            self.warnings.append(f"vertex names used more than once, the later ones renamed: {', '.join(renamed)}")
        return places


class _Lift:
    """A lift in metres: its cabin and shaft rectangles, its doors in the cabin's frame, the levels it serves."""

    def __init__(
        self,
        name: str,
        centre: np.ndarray,
        width_m: float,
        depth_m: float,
        yaw_rad: float,
        doors: dict[str, tuple[float, float, float]],
        level_doors: dict[str, list[str]],
        elevations_m: tuple[float, float],
        reader: _Reader,
    ) -> None:
        self.name, self.centre, self.width_m, self.depth_m, self.yaw_rad = name, centre, width_m, depth_m, yaw_rad
        self.doors, self.level_doors, self.elevations_m, self.reader = doors, level_doors, elevations_m, reader
        self.cabin = self._rectangle(width_m / 2, depth_m / 2)
        self.shaft = self._rectangle(width_m / 2 + SHAFT_GAP_M, depth_m / 2 + SHAFT_GAP_M)

    def _world(self, local: np.ndarray) -> np.ndarray:
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        return np.atleast_2d(local) @ np.array([[c, s], [-s, c]]) + self.centre

    def _rectangle(self, half_x: float, half_y: float, centre: tuple[float, float] = (0.0, 0.0)) -> Polygon:
        cx, cy = centre
        return Polygon(
            self._world(
                np.array([[cx - half_x, cy - half_y], [cx + half_x, cy - half_y], [cx + half_x, cy + half_y], [cx - half_x, cy + half_y]])
            )
        )

    def serves(self, level_name: str) -> bool:
        return bool(self.level_doors.get(level_name))

    def passes(self, level: _Level) -> bool:
        """Whether the shaft is on this level, as Open-RMF's ``set_lift_vert_lists`` decides: the lift serves
        some level and this one lies between its lowest and highest floor (unbounded when not given)."""
        low, high = self.elevations_m
        return bool(self.level_doors) and low <= level.elevation_m <= high

    def door_frame(self, door: str) -> tuple[np.ndarray, np.ndarray, float]:
        """The shaft door's centre and outward normal in the cabin frame (lift.py's side rule), and its width."""
        x, y, width = self.doors[door]
        if abs(abs(x) - self.width_m / 2) <= abs(abs(y) - self.depth_m / 2):
            normal = np.array([1.0 if x > 0 else -1.0, 0.0])
            centre = np.array([normal[0] * (self.width_m / 2 + SHAFT_GAP_M), y])
        else:
            normal = np.array([0.0, 1.0 if y > 0 else -1.0])
            centre = np.array([x, normal[1] * (self.depth_m / 2 + SHAFT_GAP_M)])
        return centre, normal, width

    def door_openings(self, level_name: str) -> list[Polygon]:
        """Each door of this level as a strip across the shaft's ring (door wide, reaching a gap beyond either side)."""
        openings = []
        for door in self.level_doors.get(level_name, []):
            centre, normal, width = self.door_frame(door)
            along = np.array([-normal[1], normal[0]])
            corners = [
                centre + sign_a * along * width / 2 + sign_n * normal * SHAFT_GAP_M * 2
                for sign_a, sign_n in ((-1, -1), (1, -1), (1, 1), (-1, 1))
            ]
            openings.append(Polygon(self._world(np.array(corners))))
        return openings

    def cabin_walls(self, level_name: str) -> list[Polygon]:
        """The shaft's ring round the cabin, open at the doors of this level."""
        walls = self.shaft.difference(self.cabin).difference(shapely.union_all(self.door_openings(level_name)))
        return [part for part in shapely.get_parts(walls) if isinstance(part, Polygon) and part.area > 1e-9]

    def connector(
        self, numbers: dict[str, int], elevations_m: dict[str, float], lift_stop: LiftStop, distance_m: float
    ) -> dict[str, Any] | None:
        stops = []
        for level_name, doors in self.level_doors.items():
            if not doors:
                continue
            if len(doors) > 1:
                self.reader.warnings.append(
                    f"lift '{self.name}': level '{level_name}' has {len(doors)} doors; its stop uses the first, '{doors[0]}'"
                )
            centre, normal, _ = self.door_frame(doors[0])
            c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
            normal_world = np.array([c * normal[0] - s * normal[1], s * normal[0] + c * normal[1]])
            if lift_stop == "door":
                x, y = self._world(centre + normal * distance_m)[0]
                heading = math.atan2(-normal_world[1], -normal_world[0])
            else:
                x, y = self.centre
                heading = math.atan2(normal_world[1], normal_world[0])
            stops.append({"level": numbers[level_name], "x": float(x), "y": float(y), "heading": heading})
        if len(stops) < 2:
            self.reader.warnings.append(f"lift '{self.name}' serves {len(stops)} level(s); a connector needs 2, so it is left out")
            return None
        stops.sort(key=lambda stop: stop["level"])
        return {"id": self.name, "kind": "lift", "stops": stops, "timing": self.timing(elevations_m)}

    def timing(self, elevations_m: dict[str, float]) -> dict[str, float]:
        """Door and travel times from Open-RMF's plugin defaults: the widest door of the lift, the mean height between served levels."""
        widest_m = max((width for _, _, width in self.doors.values()), default=0.0)
        heights = sorted(elevations_m[level] for level, doors in self.level_doors.items() if doors)
        gaps = [high - low for low, high in zip(heights[:-1], heights[1:])]
        per_level_m = sum(gaps) / len(gaps) if gaps else 0.0
        return {
            "door_s": round(_trapezoid_s(widest_m / 2, DOOR_SPEED_M_S, DOOR_ACCELERATION_M_S2), 3),
            "per_level_s": round(_trapezoid_s(per_level_m, CABIN_SPEED_M_S, CABIN_ACCELERATION_M_S2), 3),
            "wait_s": 0.0,
        }


def _trapezoid_s(distance_m: float, speed_m_s: float, acceleration_m_s2: float) -> float:
    """Rest-to-rest time over ``distance_m`` with a speed and an acceleration limit (a trapezoid, or a triangle when short)."""
    if distance_m <= 0:
        return 0.0
    if distance_m >= speed_m_s**2 / acceleration_m_s2:
        return distance_m / speed_m_s + speed_m_s / acceleration_m_s2
    return 2.0 * math.sqrt(distance_m / acceleration_m_s2)


def _param(edge: list[Any], name: str) -> Any:
    """An Open-RMF edge parameter's value as written (``{distance: [3, 0.7]}``: type code, value), or None."""
    params = edge[2] if len(edge) > 2 and isinstance(edge[2], dict) else {}
    value = params.get(name)
    return value[1] if isinstance(value, list) and len(value) > 1 else None


def _ring(polygon: Polygon) -> list[list[float]]:
    """A polygon's exterior as ``[[x, y], ...]`` without the closing repeat."""
    return [[float(x), float(y)] for x, y in list(polygon.exterior.coords)[:-1]]

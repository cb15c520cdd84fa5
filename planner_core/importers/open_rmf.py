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

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
import shapely
import yaml
from shapely.geometry import LineString, Polygon

from planner_core.importers.result import ImportedBuilding, MapImportError
from planner_core.map.building import MAX_OUTLINE_VERTICES

LiftStop = Literal["door", "cabin"]
WALL_THICKNESS_M = 0.1  # Open-RMF's wall.py
SHAFT_GAP_M = 0.05  # lift.py: the gap between the cabin and its shaft on every side
# A ``door`` stop's rear axle, out from the shaft door: our default vehicle's footprint centre is
# then 0.8 m out, 0.47 m more than its half-diagonal.
DOOR_STOP_DISTANCE_M = 1.0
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
    return reader.building(root, lift_stop, door_stop_distance_m)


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
        try:
            root = yaml.load(text, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))
        except yaml.YAMLError as error:
            mark = getattr(error, "problem_mark", None)
            where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
            raise self.fail(f"malformed YAML{where}: {getattr(error, 'problem', None) or error}") from error
        if not isinstance(root, dict) or not isinstance(root.get("levels"), dict) or not root["levels"]:
            raise self.fail("not an Open-RMF building map: no 'levels' mapping")
        return root

    def building(self, root: dict[str, Any], lift_stop: LiftStop, door_stop_distance_m: float) -> ImportedBuilding:
        system = root.get("coordinate_system", "reference_image")
        if system not in ("reference_image", "cartesian_meters"):
            raise self.fail(f"coordinate_system '{system}' is not supported (reference_image or cartesian_meters)")
        y_flip = -1.0 if system == "reference_image" else 1.0
        levels = {name: self.level(str(name), data, y_flip) for name, data in root["levels"].items()}
        if system == "reference_image":
            self.fit_levels(levels, str(root.get("reference_level_name") or next(iter(levels))))
        numbers = {level.name: number for number, level in enumerate(sorted(levels.values(), key=lambda lv: lv.elevation_m), start=1)}
        lifts = [self.lift(str(name), data, levels, y_flip) for name, data in (root.get("lifts") or {}).items()]
        floors = [self.floor(level, numbers[level.name], lifts, lift_stop) for level in levels.values()]
        connectors = [c for c in (lift.connector(numbers, lift_stop, door_stop_distance_m) for lift in lifts) if c is not None]
        places = self.places(levels, numbers)
        self.set_bounds(floors, connectors, places)
        floors.sort(key=lambda floor: floor["level"])
        document = {
            "format": "agv-building/1",
            "name": str(root.get("name") or root.get("building_name") or Path(self.file).name.split(".")[0]),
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
        if not isinstance(data, dict):
            raise self.fail("a level must be a mapping", level=name)
        raw = data.get("vertices") or []
        try:
            vertices = np.array([[float(v[0]), float(v[1]) * y_flip] for v in raw], dtype=float).reshape(-1, 2)
            names = [str(v[3]) if len(v) > 3 and v[3] is not None else "" for v in raw]
            elevation = float(data.get("elevation", 0.0))
        except (TypeError, ValueError, IndexError) as error:
            raise self.fail(f"vertices must be [x, y, z, name] with numbers: {error}", level=name, element="vertices") from error
        if not np.all(np.isfinite(vertices)):
            raise self.fail("a vertex has a non-finite coordinate", level=name, element="vertices")
        unused = [key for key in _UNUSED_LEVEL_KEYS if data.get(key)]
        if unused:
            counts = ", ".join(f"{key} ({len(data[key]) if hasattr(data[key], '__len__') else 1})" for key in unused)
            self.warnings.append(f"level '{name}': not used by the planner: {counts}")
        return _Level(name, elevation, vertices, names, data)

    def fit_levels(self, levels: dict[str, _Level], reference_name: str) -> None:
        """Scale the reference level by its measurements and map every other level onto it by shared fiducials."""
        if reference_name not in levels:
            raise self.fail(f"reference_level_name '{reference_name}' names no level")
        reference = levels[reference_name]
        ratios = []
        for index, edge in enumerate(reference.data.get("measurements") or []):
            a, b = self.edge_ends(reference, edge, f"measurements[{index}]")
            distance = _param(edge, "distance")
            length = float(np.linalg.norm(reference.vertices[a] - reference.vertices[b]))
            if distance is None or length <= 0:
                raise self.fail(
                    "a measurement needs a distance and two distinct vertices", level=reference.name, element=f"measurements[{index}]"
                )
            ratios.append(float(distance) / length)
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
        ours = _fiducials(level)
        pairs = [(np.array(ref_xy), np.array(ours[name])) for name, ref_xy in _fiducials(reference).items() if name in ours]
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

    def edge_ends(self, level: _Level, edge: Any, element: str) -> tuple[int, int]:
        try:
            a, b = int(edge[0]), int(edge[1])
        except (TypeError, ValueError, IndexError) as error:
            raise self.fail("an edge must start with two vertex indices", level=level.name, element=element) from error
        if not (0 <= a < len(level.vertices) and 0 <= b < len(level.vertices)):
            raise self.fail(f"names vertex {max(a, b)}, but the level has {len(level.vertices)}", level=level.name, element=element)
        return a, b

    def polygon(self, level: _Level, spec: Any, element: str) -> Polygon:
        indices = spec.get("vertices") if isinstance(spec, dict) else None
        if not isinstance(indices, list) or len(indices) < 3:
            raise self.fail("a polygon needs at least 3 vertex indices", level=level.name, element=element)
        if any(not isinstance(i, int) or not 0 <= i < len(level.vertices) for i in indices):
            raise self.fail(f"names a vertex the level does not have ({len(level.vertices)} vertices)", level=level.name, element=element)
        return shapely.make_valid(Polygon(level.transform.apply(level.vertices[indices])))

    def floor(self, level: _Level, number: int, lifts: list[_Lift], lift_stop: LiftStop) -> dict[str, Any]:
        points = level.transform.apply(level.vertices) if len(level.vertices) else level.vertices
        obstacles: list[dict[str, Any]] = []
        for index, wall in enumerate(level.data.get("walls") or []):
            a, b = self.edge_ends(level, wall, f"walls[{index}]")
            if np.allclose(points[a], points[b]):
                self.warnings.append(f"level '{level.name}': walls[{index}] has zero length; skipped")
                continue
            footprint = LineString([points[a], points[b]]).buffer(WALL_THICKNESS_M / 2, cap_style="square", join_style="mitre")
            obstacles.append({"id": f"wall-{index}", "polygon": _ring(footprint)})
        floor_area = shapely.union_all([self.polygon(level, spec, f"floors[{i}]") for i, spec in enumerate(level.data.get("floors") or [])])
        for index, spec in enumerate(level.data.get("holes") or []):
            floor_area = floor_area.difference(self.polygon(level, spec, f"holes[{index}]"))
        for lift in lifts:
            if lift.passes(level):
                if lift_stop == "cabin" and lift.serves(level.name):
                    if not floor_area.is_empty:  # without floor polygons the whole level is drivable already
                        floor_area = floor_area.union(lift.cabin)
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

    def lift(self, name: str, data: Any, levels: dict[str, _Level], y_flip: float) -> _Lift:
        if not isinstance(data, dict):
            raise self.fail("a lift must be a mapping", element=f"lift '{name}'")
        reference = str(data.get("reference_floor_name") or next(iter(levels)))
        if reference not in levels:
            raise self.fail(f"its reference_floor_name '{reference}' names no level", element=f"lift '{name}'")
        for key in ("level_doors", "lowest_floor", "highest_floor"):
            named = data.get(key) or {}
            for level_name in named if isinstance(named, dict) else [named]:
                if str(level_name) not in levels:
                    raise self.fail(f"its {key} names level '{level_name}', which the file does not have", element=f"lift '{name}'")
        try:
            centre = levels[reference].transform.apply(np.array([[float(data["x"]), float(data["y"]) * y_flip]]))[0]
            width, depth, yaw = float(data["width"]), float(data["depth"]), float(data.get("yaw", 0.0))
            doors = {
                str(door): (float(spec["x"]), float(spec["y"]), float(spec.get("width", 1.0)))
                for door, spec in (data.get("doors") or {}).items()
            }
        except (KeyError, TypeError, ValueError) as error:
            raise self.fail(f"needs numeric x, y, width, depth and doors with x, y: {error}", element=f"lift '{name}'") from error
        level_doors = {str(level): [str(d) for d in names or []] for level, names in (data.get("level_doors") or {}).items()}
        for level_name, names in level_doors.items():
            for door in names:
                if door not in doors:
                    raise self.fail(
                        f"level_doors names door '{door}' on '{level_name}', which the lift does not have", element=f"lift '{name}'"
                    )
        elevations = [
            levels[str(data[key])].elevation_m if data.get(key) else bound
            for key, bound in (("lowest_floor", -math.inf), ("highest_floor", math.inf))
        ]
        return _Lift(name, centre, width, depth, yaw, doors, level_doors, (elevations[0], elevations[1]), self)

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
        """Whether the shaft is on this level: a level it serves, or one between its lowest and highest floor."""
        low, high = self.elevations_m
        return self.serves(level.name) or (low <= level.elevation_m <= high and math.isfinite(low + high))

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

    def cabin_walls(self, level_name: str) -> list[Polygon]:
        """The shaft's ring round the cabin, open at the doors of this level."""
        walls = self.shaft.difference(self.cabin)
        for door in self.level_doors.get(level_name, []):
            centre, normal, width = self.door_frame(door)
            along = np.array([-normal[1], normal[0]])
            corners = [
                centre + sign_a * along * width / 2 + sign_n * normal * SHAFT_GAP_M * 2
                for sign_a, sign_n in ((-1, -1), (1, -1), (1, 1), (-1, 1))
            ]
            walls = walls.difference(Polygon(self._world(np.array(corners))))
        return [part for part in shapely.get_parts(walls) if isinstance(part, Polygon) and part.area > 1e-9]

    def connector(self, numbers: dict[str, int], lift_stop: LiftStop, distance_m: float) -> dict[str, Any] | None:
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
        return {"id": self.name, "kind": "lift", "stops": stops}


def _fiducials(level: _Level) -> dict[str, tuple[float, float]]:
    return {str(f[2]): (float(f[0]), -float(f[1])) for f in level.data.get("fiducials") or [] if len(f) > 2}


def _param(edge: Any, name: str) -> float | None:
    """An Open-RMF edge parameter's value (``{distance: [3, 0.7]}``: type code, value)."""
    params = edge[2] if len(edge) > 2 and isinstance(edge[2], dict) else {}
    value = params.get(name)
    try:
        return float(value[1]) if isinstance(value, list) else None
    except (TypeError, ValueError):
        return None


def _ring(polygon: Polygon) -> list[list[float]]:
    """A polygon's exterior as ``[[x, y], ...]`` without the closing repeat."""
    return [[float(x), float(y)] for x, y in list(polygon.exterior.coords)[:-1]]

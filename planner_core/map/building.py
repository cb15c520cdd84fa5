"""Building, floor, obstacle, connector and mission models (format ``agv-building/1``).

These pydantic models are the planner's input and the service's request bodies. They check what
can be checked without geometry: finite numbers, ordered bounds, unique ids and levels, stops on
existing levels and inside their floor, simple non-degenerate polygons. Checks that need the
vehicle's footprint (a pose inside an inflated obstacle) live in :mod:`planner_core.map.floor_map`.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any, Literal, NoReturn, Self

from pydantic import BaseModel, ConfigDict, Field, Strict, TypeAdapter, ValidationError, model_validator
from pydantic_core import InitErrorDetails, PydanticCustomError
from shapely.geometry import Polygon as ShapelyPolygon

from planner_core.errors import InvalidMissionError
from planner_core.selection.openness import OpennessParameters
from planner_core.vehicle import VehicleProfile

BUILDING_FORMAT = "agv-building/1"
# A level number: a JSON integer only (lax pydantic would read true as level 1 and "2" as 2).
Level = Annotated[int, Strict()]
# Coordinates [m] within 1e10 m of the origin: room for projected coordinates (the TPCAP cases sit
# near 4.5e9 m) while the geometry's arithmetic stays finite (an obstacle reaching 1e300 m made
# inflation divide by zero). Obstacles must also stay near their floor (Floor._check_obstacles_near):
# an obstacle 1e12 m long read as free space where it was not.
MAX_COORDINATE_M = 1e10
# How far outside its floor's bounds an obstacle may reach: the floor's larger side, at least this
# (TPCAP case 18 has an obstacle 0.88 of its planning area's size outside it).
MIN_OBSTACLE_REACH_M = 100.0
# Numbers are strict (a JSON int or float): lax pydantic read "heading": true as 1 rad and "1.5" as 1.5.
# Each with a realistic example: a schema's documentation page otherwise shows its lower bound
# (x: -10000000000) as the example value.
Coordinate = Annotated[float, Strict(), Field(ge=-MAX_COORDINATE_M, le=MAX_COORDINATE_M, examples=[2.5])]
# Vertices per polygon obstacle and per floor, which bound what one request's convex decomposition
# can cost: about 0.3 s for a 500-vertex star (before the merge followed shared edges, a 200-vertex
# star kept a request busy for minutes); rectangles count 4.
MAX_POLYGON_VERTICES = 500
MAX_FLOOR_VERTICES = 5000
# A floor's outline: real floors (imported Open-RMF floor polygons, traced occupancy grids) have
# hundreds to thousands of vertices; what lies outside it is decomposed like an obstacle.
MAX_OUTLINE_VERTICES = 5000
# Places (named poses) per building.
MAX_PLACES = 2000
# Levels and connectors per building, obstacles per floor (their vertices are capped above too):
# what one request can ask of the exit search and the GVDs.
MAX_LEVELS = 500  # a 345-level building is still a clear SearchTooLargeError (tests), not a 422
MAX_CONNECTORS = 2000
MAX_OBSTACLES = 2500
# Headings [rad] are angles modulo 2*pi, written as any real within 1e4 rad: 1e308 made the warm
# start's unwrapping NaN (a 500), and beyond about 1e15 rad a float no longer resolves a degree.
MAX_HEADING_RAD = 1e4
Heading = Annotated[float, Strict(), Field(ge=-MAX_HEADING_RAD, le=MAX_HEADING_RAD, examples=[0.0])]
# A steering angle [rad] is within a quarter turn (each vehicle's own phi_max_rad is checked where
# vehicle and mission meet, in planner_core.selection.legs.check_start_steering).
SteeringAngle = Annotated[float, Strict(), Field(gt=-math.pi / 2, lt=math.pi / 2, examples=[0.0])]


Location = tuple[str | int, ...]


def dotted_location(loc: Location) -> str:
    """``("stops", 3, "heading")`` -> ``stops[3].heading``: a pydantic location as the problem responses write it."""
    return "".join(f"[{part}]" if isinstance(part, int) else f".{part}" for part in loc).lstrip(".")


def _line_error(loc: Location, message: str, value: Any, error_type: str = "value_error") -> InitErrorDetails:
    """One error of a ValidationError: ``message`` verbatim, at ``loc`` below the model being validated."""
    return InitErrorDetails(type=PydanticCustomError(error_type, "{message}", {"message": message}), loc=loc, input=value)


Problem = tuple[Location, str, Any]


def _refuse_all(problems: list[Problem]) -> None:
    """Refuse the model being validated, each problem (location within it, message, value) apiece; nothing when none.

    A ValueError from a model validator is located at the model itself (``floors[1]`` for a floor
    whose ``bounds.x_max`` is wrong); a ValidationError keeps its locations, which pydantic
    prefixes with the model's own.
    """
    _raise_errors([_line_error(loc, message, value) for loc, message, value in problems])


def _repeats(keys: list[Any], problem: Callable[[int, Any], Problem]) -> list[Problem]:
    """``problem(index, key)`` for every key that an earlier one already had (duplicate ids and levels)."""
    seen: set[Any] = set()
    problems = []
    for index, key in enumerate(keys):
        if key in seen:
            problems.append(problem(index, key))
        seen.add(key)
    return problems


def _refuse(loc: Location, message: str, value: Any) -> NoReturn:
    """Refuse the model being validated at ``loc`` within it (see :func:`_refuse_all`)."""
    raise ValidationError.from_exception_data("agv-building", [_line_error(loc, message, value)])


def _errors_naming_owner(owner: str, loc: Location, validate: Callable[[Any], Any], value: Any) -> list[InitErrorDetails]:
    """Validate a part of a model's raw input; its errors, each with a message naming ``owner``.

    Pydantic's own messages locate a bad number by list index only (``floors[0].bounds.x_max``); the
    building format promises messages that name the object by id or level. Locations stay exact.
    """
    try:
        validate(value)
    except ValidationError as error:
        return [
            _line_error(loc + item["loc"], f"{owner}: {dotted_location(loc + item['loc'])}: {item['msg']}", item["input"], item["type"])
            for item in error.errors()
        ]
    return []


def _relocated(item: Any, prefix: Location) -> InitErrorDetails:
    """One of pydantic's errors (``ValidationError.errors()``) again, its location below ``prefix``."""
    details = InitErrorDetails(type=item["type"], loc=prefix + tuple(item["loc"]), input=item["input"])
    if "ctx" in item:
        details["ctx"] = item["ctx"]
    return details


def _raise_errors(errors: list[InitErrorDetails]) -> None:
    """Refuse the model being validated with these errors (nothing when there are none)."""
    if errors:
        raise ValidationError.from_exception_data("agv-building", errors)


class StrictModel(BaseModel):
    """Base for every input model: unknown keys and non-finite numbers are refused."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class Bounds(StrictModel):
    """The floor's rectangle [m]; its walls count as obstacles."""

    x_min: Coordinate = Field(description="Left edge [m].")
    y_min: Coordinate = Field(description="Bottom edge [m].")
    x_max: Coordinate = Field(description="Right edge [m].")
    y_max: Coordinate = Field(description="Top edge [m].")

    @model_validator(mode="after")
    def _check_order(self) -> Self:
        problems: list[Problem] = []
        if self.x_max <= self.x_min:
            problems.append((("x_max",), f"x_max ({self.x_max}) must be greater than x_min ({self.x_min})", self.x_max))
        if self.y_max <= self.y_min:
            problems.append((("y_max",), f"y_max ({self.y_max}) must be greater than y_min ({self.y_min})", self.y_max))
        _refuse_all(problems)
        return self

    def contains(self, x_m: float, y_m: float) -> bool:
        """Whether the point lies inside the rectangle or on its edge."""
        return self.x_min <= x_m <= self.x_max and self.y_min <= y_m <= self.y_max


def _drop_repeated_vertices(points: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """Remove consecutive repeated vertices (and a closing repeat of the first vertex)."""
    cleaned: list[tuple[float, float]] = []
    for point in points:
        if not cleaned or math.dist(point, cleaned[-1]) > 1e-12:
            cleaned.append(point)
    if len(cleaned) > 1 and math.dist(cleaned[0], cleaned[-1]) <= 1e-12:
        cleaned.pop()
    return cleaned


def _counter_clockwise(points: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """A validated ring without repeated vertices, turned counter-clockwise."""
    vertices = _drop_repeated_vertices(points)
    return vertices if ShapelyPolygon(vertices).exterior.is_ccw else vertices[::-1]


_FINITE = ConfigDict(allow_inf_nan=False)
_RECT = TypeAdapter(tuple[Coordinate, Coordinate, Coordinate, Coordinate], config=_FINITE)
_POLYGON = TypeAdapter(list[tuple[Coordinate, Coordinate]], config=_FINITE)


class Obstacle(StrictModel):
    """An obstacle given either as an axis-aligned ``rect`` [x_min, y_min, x_max, y_max] or a simple ``polygon``."""

    id: str = Field(min_length=1, max_length=200)
    rect: tuple[Coordinate, Coordinate, Coordinate, Coordinate] | None = None
    polygon: list[tuple[Coordinate, Coordinate]] | None = None

    @model_validator(mode="before")
    @classmethod
    def _name_bad_coordinates(cls, data: Any) -> Any:
        if isinstance(data, dict):
            owner = f"obstacle '{data.get('id')}'"
            _raise_errors(
                [
                    error
                    for field, adapter in (("rect", _RECT), ("polygon", _POLYGON))
                    if data.get(field) is not None
                    for error in _errors_naming_owner(owner, (field,), adapter.validate_python, data[field])
                ]
            )
        return data

    @model_validator(mode="after")
    def _check_shape(self) -> Self:
        if (self.rect is None) == (self.polygon is None):
            _refuse((), f"obstacle '{self.id}' needs exactly one of 'rect' or 'polygon'", self.id)
        if self.rect is not None:
            x_min, y_min, x_max, y_max = self.rect
            if x_max <= x_min or y_max <= y_min:
                _refuse(("rect",), f"obstacle '{self.id}': rect must be [x_min, y_min, x_max, y_max] with positive size", list(self.rect))
            return self
        if len(self.polygon or []) > MAX_POLYGON_VERTICES:
            _refuse(
                ("polygon",),
                f"obstacle '{self.id}': polygon has {len(self.polygon or [])} vertices, more than {MAX_POLYGON_VERTICES}",
                len(self.polygon or []),
            )
        _check_simple_ring(list(self.polygon or []), f"obstacle '{self.id}'", ("polygon",))
        return self

    def vertices(self) -> list[tuple[float, float]]:
        """The outline as a counter-clockwise vertex list without repeats."""
        if self.rect is not None:
            x_min, y_min, x_max, y_max = self.rect
            return [(x_min, y_min), (x_max, y_min), (x_max, y_max), (x_min, y_max)]
        return _counter_clockwise(list(self.polygon or []))


def _check_simple_ring(points: list[tuple[float, float]], what: str, loc: Location) -> list[tuple[float, float]]:
    """The ring without repeated vertices; refused when it has fewer than 3, no area or crosses itself."""
    vertices = _drop_repeated_vertices(points)
    if len(vertices) < 3:
        _refuse(loc, f"{what}: polygon needs at least 3 distinct vertices", points)
    shape = ShapelyPolygon(vertices)
    # GEOS calls a zero-area ring invalid too: test collinear outlines first, so they are
    # reported as degenerate rather than as self-intersecting.
    if shape.convex_hull.area <= 1e-12:
        _refuse(loc, f"{what}: polygon is degenerate (zero area)", points)
    if not shape.is_valid:
        _refuse(loc, f"{what}: polygon is self-intersecting", points)
    if shape.area <= 1e-12:
        _refuse(loc, f"{what}: polygon is degenerate (zero area)", points)
    return vertices


class Floor(StrictModel):
    """One level of the building: a rectangle with obstacles and, optionally, the outline of its drivable region."""

    level: Level
    name: str | None = None
    elevation_m: Coordinate | None = Field(None, description="Height of the floor [m] (imported maps carry it; planning does not use it).")
    bounds: Bounds
    outline: list[tuple[Coordinate, Coordinate]] | None = Field(
        None,
        description="The drivable region, a simple polygon [[x, y], ...] [m] inside the bounds; what lies outside it is an obstacle.",
    )
    obstacles: list[Obstacle] = Field(default_factory=list, max_length=MAX_OBSTACLES)

    @model_validator(mode="before")
    @classmethod
    def _name_bad_bounds(cls, data: Any) -> Any:
        if isinstance(data, dict) and "bounds" in data:
            _raise_errors(_errors_naming_owner(f"level {data.get('level')}", ("bounds",), Bounds.model_validate, data["bounds"]))
        return data

    @model_validator(mode="after")
    def _check_outline(self) -> Self:
        """Refuse an outline with too many vertices, one that is not a simple polygon, or one reaching outside the bounds."""
        if self.outline is None:
            return self
        what = f"level {self.level}: outline"
        if len(self.outline) > MAX_OUTLINE_VERTICES:
            _refuse(("outline",), f"{what} has {len(self.outline)} vertices, more than {MAX_OUTLINE_VERTICES}", len(self.outline))
        _check_simple_ring(list(self.outline), what, ("outline",))
        outside = [(x_m, y_m) for x_m, y_m in self.outline if not self.bounds.contains(x_m, y_m)]
        if outside:
            _refuse(("outline",), f"{what}: vertex ({outside[0][0]:g}, {outside[0][1]:g}) is outside the floor's bounds", list(outside[0]))
        return self

    def outline_vertices(self) -> list[tuple[float, float]] | None:
        """The outline as a counter-clockwise vertex list without repeats, or None when the floor has none."""
        return None if self.outline is None else _counter_clockwise(list(self.outline))

    @model_validator(mode="after")
    def _check_obstacles(self) -> Self:
        """Refuse more obstacle vertices than ``MAX_FLOOR_VERTICES``, repeated obstacle ids, and
        obstacles reaching farther outside the bounds than the floor is large (a unit slip and a
        precision trap); all of them at once."""
        problems: list[Problem] = []
        vertex_count = sum(4 if obstacle.rect is not None else len(obstacle.polygon or []) for obstacle in self.obstacles)
        if vertex_count > MAX_FLOOR_VERTICES:
            problems.append(
                (("obstacles",), f"level {self.level}: {vertex_count} obstacle vertices, more than {MAX_FLOOR_VERTICES}", vertex_count)
            )
        problems += _repeats(
            [obstacle.id for obstacle in self.obstacles],
            lambda index, id_: (("obstacles", index, "id"), f"level {self.level}: duplicate obstacle id '{id_}'", id_),
        )
        b = self.bounds
        reach_m = max(b.x_max - b.x_min, b.y_max - b.y_min, MIN_OBSTACLE_REACH_M)
        for index, obstacle in enumerate(self.obstacles):
            far = [
                (x_m, y_m)
                for x_m, y_m in obstacle.vertices()
                if not (b.x_min - reach_m <= x_m <= b.x_max + reach_m and b.y_min - reach_m <= y_m <= b.y_max + reach_m)
            ]
            if far:
                problems.append(
                    (
                        ("obstacles", index),
                        f"level {self.level}: obstacle '{obstacle.id}' reaches ({far[0][0]:g}, {far[0][1]:g}), more than {reach_m:g} m "
                        "outside the floor's bounds; are the units right?",
                        obstacle.id,
                    )
                )
        _refuse_all(problems)
        return self

    def content_hash(self) -> str:
        """A hash of the floor's geometry, the key under which its GVD is cached."""
        # A floor without an outline hashes as it did before outlines existed (cached GVDs stay valid).
        excluded = {"name", "level", "elevation_m"} | ({"outline"} if self.outline is None else set())
        payload = self.model_dump(mode="json", exclude=excluded)
        return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()


class Pose(StrictModel):
    """A position [m] on a level with an optional heading [rad]."""

    level: Level = Field(description="The level the pose is on.")
    x: Coordinate = Field(description="Rear-axle midpoint x [m].")
    y: Coordinate = Field(description="Rear-axle midpoint y [m].")
    heading: Heading | None = Field(None, description="Heading [rad], counter-clockwise from +x; null leaves it free.")


class Stop(Pose):
    """Where a connector can be boarded on one level; ``heading`` [rad] is optional."""


class Place(StrictModel):
    """A named pose robots are sent to (``{"place": "lobby"}`` in a mission); ``heading`` [rad] is optional."""

    name: str = Field(min_length=1, max_length=200, description="Unique within the building.")
    level: Level = Field(description="The level the place is on.")
    x: Coordinate = Field(description="x [m].")
    y: Coordinate = Field(description="y [m].")
    heading: Heading | None = Field(None, description="Heading [rad], counter-clockwise from +x; null leaves it free.")


# A ride's parts [s]: at most a day each (a unit slip, milliseconds for seconds, is refused).
Duration = Annotated[float, Strict(), Field(ge=0, le=86_400)]


class ConnectorTiming(StrictModel):
    """How long a ride takes [s]: ``wait_s + 2 door_s + per_level_s * levels`` (all 0 by default, the paper's case)."""

    door_s: Duration = Field(0.0, description="Doors opening or closing, once each way [s].")
    per_level_s: Duration = Field(0.0, description="Travel per level passed [s].")
    wait_s: Duration = Field(0.0, description="Waiting for the cabin [s].")

    def ride_s(self, levels: int) -> float:
        """The time of a ride over ``levels`` levels [s]."""
        return self.wait_s + 2.0 * self.door_s + self.per_level_s * levels


class Connector(StrictModel):
    """A lift, stair or ramp joining the levels it has stops on."""

    id: str = Field(min_length=1, max_length=200)
    kind: Literal["lift", "stairs", "ramp", "other"] = "lift"
    stops: list[Stop] = Field(min_length=2)
    timing: ConnectorTiming = Field(default_factory=ConnectorTiming, description="How long a ride takes; default 0 s (the paper's case).")

    @model_validator(mode="before")
    @classmethod
    def _name_bad_stops(cls, data: Any) -> Any:
        if isinstance(data, dict) and isinstance(data.get("stops"), list):
            owner = f"connector '{data.get('id')}'"
            _raise_errors(
                [
                    error
                    for index, stop in enumerate(data["stops"])
                    for error in _errors_naming_owner(owner, ("stops", index), Stop.model_validate, stop)
                ]
            )
        return data

    @model_validator(mode="after")
    def _check_stops(self) -> Self:
        _refuse_all(
            _repeats(
                [stop.level for stop in self.stops],
                lambda index, level: (("stops", index, "level"), f"connector '{self.id}' has two stops on one level ({level})", level),
            )
        )
        return self

    def stop_on(self, level: int) -> Stop | None:
        """The stop on ``level``, or None when the connector does not serve it."""
        return next((stop for stop in self.stops if stop.level == level), None)


class Building(StrictModel):
    """A multi-floor building in format ``agv-building/1``."""

    format: Literal["agv-building/1"] = BUILDING_FORMAT
    name: str = Field(default="building", max_length=200)
    obstacles_inflated: Annotated[bool, Strict()] = False
    source: str | None = None
    description: str | None = None
    floors: list[Floor] = Field(min_length=1, max_length=MAX_LEVELS)
    connectors: list[Connector] = Field(default_factory=list, max_length=MAX_CONNECTORS)
    places: list[Place] = Field(
        default_factory=list, max_length=MAX_PLACES, description="Named poses a mission can name instead of coordinates."
    )

    @model_validator(mode="after")
    def _check_places(self) -> Self:
        """Refuse two places with one name, and a place on a missing level or outside its floor's bounds."""
        problems = _repeats(
            [place.name for place in self.places], lambda index, name: (("places", index, "name"), f"duplicate place name '{name}'", name)
        )
        floors = {floor.level: floor for floor in reversed(self.floors)}
        for index, place in enumerate(self.places):
            floor = floors.get(place.level)
            if floor is None:
                problems.append(
                    (("places", index, "level"), f"place '{place.name}' is on level {place.level}, which does not exist", place.level)
                )
            elif not floor.bounds.contains(place.x, place.y):
                problems.append(
                    (("places", index), f"place '{place.name}' ({place.x}, {place.y}) is outside level {place.level}", [place.x, place.y])
                )
        _refuse_all(problems)
        return self

    @model_validator(mode="after")
    def _check_references(self) -> Self:
        problems = _repeats(
            [floor.level for floor in self.floors],
            lambda index, level: (("floors", index, "level"), f"duplicate floor level {level}", level),
        )
        floors = {floor.level: floor for floor in reversed(self.floors)}  # the first of a repeated level
        problems += _repeats(
            [c.id for c in self.connectors], lambda index, id_: (("connectors", index, "id"), f"duplicate connector id '{id_}'", id_)
        )
        for index, connector in enumerate(self.connectors):
            for stop_index, stop in enumerate(connector.stops):
                floor = floors.get(stop.level)
                where: Location = ("connectors", index, "stops", stop_index)
                if floor is None:
                    problems.append(
                        (
                            where + ("level",),
                            f"connector '{connector.id}' has a stop on level {stop.level}, which does not exist",
                            stop.level,
                        )
                    )
                elif not floor.bounds.contains(stop.x, stop.y):
                    problems.append(
                        (where, f"connector '{connector.id}': stop ({stop.x}, {stop.y}) is outside level {stop.level}", [stop.x, stop.y])
                    )
        _refuse_all(problems)
        return self

    def floor(self, level: int) -> Floor:
        """The floor at ``level``; KeyError when there is none."""
        for floor in self.floors:
            if floor.level == level:
                return floor
        raise KeyError(level)

    def levels(self) -> list[int]:
        """The building's levels in ascending order."""
        return sorted(floor.level for floor in self.floors)

    def place(self, name: str) -> Place:
        """The place called ``name``; KeyError when there is none."""
        for place in self.places:
            if place.name == name:
                return place
        raise KeyError(name)

    def connector(self, connector_id: str) -> Connector:
        """The connector with ``connector_id``; KeyError when there is none."""
        for connector in self.connectors:
            if connector.id == connector_id:
                return connector
        raise KeyError(connector_id)


class StartPose(Pose):
    """The mission's start; it may carry the initial steering angle ``phi`` [rad] (the Monte Carlo perturbs it)."""

    phi: SteeringAngle = 0.0


class PlaceGoal(StrictModel):
    """A pose given by the name of one of the building's places; ``heading`` [rad], when given, replaces the place's."""

    place: str = Field(min_length=1, max_length=200, description="The name of a place of the building.")
    heading: Heading | None = Field(None, description="Heading [rad]; default: the place's own (which may be free).")

    def resolve(self, building: Building, what: str) -> dict[str, Any]:
        """The pose's fields from the place; InvalidMissionError naming ``what`` when the building has no such place."""
        try:
            place = building.place(self.place)
        except KeyError:
            known = ", ".join(f"'{p.name}'" for p in building.places[:10]) or "none"
            raise InvalidMissionError(
                f"{what}: the building has no place '{self.place}' (its places: {known})", subject=f"{what}.place"
            ) from None
        heading = self.heading if self.heading is not None else place.heading
        return {"level": place.level, "x": place.x, "y": place.y, "heading": heading}


class PlaceStart(PlaceGoal):
    """A start given by a place's name; it may carry the initial steering angle ``phi`` [rad]."""

    phi: SteeringAngle = 0.0


class Mission(StrictModel):
    """Drive from ``start`` to ``goal``, possibly on another level; either may name a place of the building."""

    # The planner works on coordinates: resolved() replaces places by their poses, and every entry
    # point of the planner (the leg table, the pose checks) calls it first.

    start: StartPose | PlaceStart
    goal: Pose | PlaceGoal

    @model_validator(mode="before")
    @classmethod
    def _validate_poses(cls, data: Any) -> Any:
        """Validate each pose as the one form it takes (``place`` or coordinates), so an error names
        the pose's own field (``start.x``) rather than both forms of the union."""
        if not isinstance(data, dict):
            return data
        errors: list[InitErrorDetails] = []
        validated = dict(data)
        for name, by_place, by_coordinates in (("start", PlaceStart, StartPose), ("goal", PlaceGoal, Pose)):
            value = data.get(name)
            if not isinstance(value, dict):
                continue
            model = by_place if "place" in value else by_coordinates
            try:
                validated[name] = model.model_validate(value)
            except ValidationError as error:
                errors += [_relocated(item, (name,)) for item in error.errors()]
        _raise_errors(errors)
        return validated

    def resolved(self, building: Building) -> Mission:
        """The mission with every place replaced by its pose (itself when it names none)."""
        if not isinstance(self.start, PlaceStart) and not isinstance(self.goal, PlaceGoal):
            return self
        start = self.start
        if isinstance(start, PlaceStart):
            start = StartPose(**start.resolve(building, "start"), phi=start.phi)
        goal = self.goal
        if isinstance(goal, PlaceGoal):
            goal = Pose(**goal.resolve(building, "goal"))
        return Mission(start=start, goal=goal)

    @property
    def start_pose(self) -> StartPose:
        """The start as coordinates (a resolved mission's); TypeError while it still names a place."""
        if not isinstance(self.start, StartPose):
            raise TypeError(f"the mission's start names place '{self.start.place}': resolve the mission against its building first")
        return self.start

    @property
    def goal_pose(self) -> Pose:
        """The goal as coordinates (a resolved mission's); TypeError while it still names a place."""
        if not isinstance(self.goal, Pose):
            raise TypeError(f"the mission's goal names place '{self.goal.place}': resolve the mission against its building first")
        return self.goal


class Scenario(Building):
    """A building file with an optional default mission, vehicle and openness parameters."""

    mission: Mission | None = None
    vehicle: VehicleProfile | None = None
    openness: OpennessParameters | None = None

    @model_validator(mode="after")
    def _check_mission_places(self) -> Self:
        """Refuse a default mission naming a place the building does not have."""
        if self.mission is not None:
            try:
                self.mission.resolved(self)
            except InvalidMissionError as error:
                _refuse(("mission", *(error.subject or "").split(".")), str(error), None)
        return self

    def building(self) -> Building:
        """The building part alone, without the scenario's defaults."""
        return Building.model_validate(self.model_dump(exclude={"mission", "vehicle", "openness"}))


def load_scenario(path: str | Path) -> Scenario:
    """Read a building or scenario JSON file."""
    return Scenario.model_validate_json(Path(path).read_text())


def load_mission(path: str | Path) -> Mission:
    """Read a mission JSON file."""
    return Mission.model_validate_json(Path(path).read_text())

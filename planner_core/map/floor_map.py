"""A floor prepared for planning: convex raw parts, inflated parts and free-space queries.

The paper (Sec. II-D) inflates obstacles so that the vehicle becomes a point. We inflate every
convex part by the footprint's half-diagonal and shrink the floor's rectangle by the same radius
(the walls count as obstacles), so the *point* in this map is the centre of the footprint's
enclosing disc. Buildings that say ``obstacles_inflated`` are taken as given (radius 0).
The raw parts are kept: they are what the verifier checks the real footprint against.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property, lru_cache

import numpy as np
import shapely
from shapely.geometry import Polygon as ShapelyPolygon

from planner_core.errors import InvalidBuildingError, InvalidMissionError
from planner_core.map.building import Building, Floor
from planner_core.map.geometry import (
    ConvexSet,
    clip_convex_to_box,
    convex_decomposition,
    inflate_convex,
    nearest_segment_distances,
    polygon_edges,
    region_convex_parts,
)
from planner_core.vehicle import VehicleProfile

_FREE_TOLERANCE_M = 1e-9
SEAM_CLOSURE_M = 1e-6
# The obstacle id of the parts outside a floor's outline (not a valid id of the user's: ids are
# non-empty strings, and this one is reserved by the messages that name it).
OUTSIDE_OUTLINE_ID = "(outside the outline)"


@dataclass(frozen=True)
class ConvexPart:
    """One convex piece of an obstacle, with the id of the obstacle it came from."""

    obstacle_id: str
    vertices: np.ndarray


@dataclass(frozen=True)
class FloorMap:
    """Geometry of one floor for a point robot, built by :func:`prepare_floor`."""

    level: int
    bounds: tuple[float, float, float, float]
    inflation_radius_m: float
    raw_parts: tuple[ConvexPart, ...]
    inflated_parts: tuple[ConvexPart, ...]
    content_hash: str
    edge_starts: np.ndarray = field(repr=False)
    edge_ends: np.ndarray = field(repr=False)
    inflated_set: ConvexSet = field(repr=False)

    @property
    def free_box(self) -> tuple[float, float, float, float]:
        """The rectangle the point must stay in: the bounds shrunk by the inflation radius."""
        x_min, y_min, x_max, y_max = self.bounds
        r = self.inflation_radius_m
        return (x_min + r, y_min + r, x_max - r, y_max - r)

    @cached_property
    def clipped_inflated_parts(self) -> list[ConvexPart]:
        """Inflated parts clipped to the free box (parts wholly outside it are dropped)."""
        clipped = []
        for part in self.inflated_parts:
            vertices = clip_convex_to_box(part.vertices, self.free_box)
            if vertices is not None:
                clipped.append(ConvexPart(part.obstacle_id, vertices))
        return clipped

    def clearance(self, points: np.ndarray) -> np.ndarray:
        """Distance [m] from each point to the nearest inflated obstacle or wall; 0 when not free."""
        points = np.atleast_2d(np.asarray(points, dtype=float))
        x_min, y_min, x_max, y_max = self.free_box
        walls = np.min(
            np.column_stack([points[:, 0] - x_min, x_max - points[:, 0], points[:, 1] - y_min, y_max - points[:, 1]]),
            axis=1,
        )
        distance = np.maximum(walls, 0.0)
        if len(self.edge_starts):
            distance = np.minimum(distance, nearest_segment_distances(points, self.edge_starts, self.edge_ends))
        return np.where(self.is_free(points), distance, 0.0)

    def is_free(self, points: np.ndarray) -> np.ndarray:
        """Mask of points inside the free box and outside every inflated obstacle's interior."""
        points = np.atleast_2d(np.asarray(points, dtype=float))
        x_min, y_min, x_max, y_max = self.free_box
        tol = _FREE_TOLERANCE_M
        free = (points[:, 0] >= x_min - tol) & (points[:, 0] <= x_max + tol) & (points[:, 1] >= y_min - tol) & (points[:, 1] <= y_max + tol)
        return free & ~self.inflated_set.inside_any(points, margin_m=tol)

    def segments_free(self, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
        """Mask of segments whose points all lie in free space (both ends free, no obstacle crossed)."""
        starts = np.atleast_2d(np.asarray(starts, dtype=float))
        ends = np.atleast_2d(np.asarray(ends, dtype=float))
        free = self.is_free(starts) & self.is_free(ends)  # the box is convex: free ends keep the segment in it
        candidates = np.flatnonzero(free)
        if candidates.size:
            crossed = self.inflated_set.crossed_any(starts[candidates], ends[candidates])
            free[candidates[crossed]] = False
        return free

    def obstacle_id_at(self, x_m: float, y_m: float) -> str | None:
        """The id of an inflated obstacle containing the point, or None."""
        _, parts = self.inflated_set.inside_pairs(np.array([[x_m, y_m]]), margin_m=_FREE_TOLERANCE_M)
        return self.inflated_parts[int(parts.min())].obstacle_id if parts.size else None


# The rectangle model's guide map is grown this much less than the radius that keeps every free body's rear axle free.
_GUIDE_SLACK_M = 1e-3


def inflation_radius_m(building: Building, vehicle: VehicleProfile, collision_model: str = "disc") -> float:
    """The radius obstacles are grown by for the GVD, the search and the exits: 0 for pre-inflated buildings;
    for the disc model the half-diagonal (the point is then the disc's centre); for the rectangle
    model, whose trajectory keeps the real body in free boxes, the map is only a guide, grown by
    the least distance from the rear axle to the body's edge (half the width, or the rear overhang),
    so that every pose whose body is free has a free rear axle and every passage the body fits
    through stays open."""
    if building.obstacles_inflated:
        return 0.0
    if collision_model == "rectangle":
        return max(0.0, min(0.5 * vehicle.width_m, vehicle.rear_overhang_m) - _GUIDE_SLACK_M)
    return vehicle.half_diagonal_m


def prepare_floor(floor: Floor, radius_m: float) -> FloorMap:
    """Decompose, inflate and index one floor; cached by its content hash and the radius."""
    return _prepare_floor_cached(floor.content_hash(), round(radius_m, 12), floor.model_dump_json())


@lru_cache(maxsize=512)
def _prepare_floor_cached(content_hash: str, radius_m: float, floor_json: str) -> FloorMap:
    floor = Floor.model_validate_json(floor_json)
    raw_parts: list[ConvexPart] = []
    for obstacle in floor.obstacles:
        try:
            parts = convex_decomposition(obstacle.vertices())
        except Exception as error:  # GEOS refusing a polygon the model accepted
            raise InvalidBuildingError(
                f"level {floor.level}: obstacle '{obstacle.id}' cannot be split into convex parts: {error}",
                subject=obstacle.id,
            ) from error
        raw_parts.extend(ConvexPart(obstacle.id, part) for part in parts)
    raw_parts.extend(ConvexPart(OUTSIDE_OUTLINE_ID, part) for part in outside_outline_parts(floor))
    # Parts of one obstacle, and obstacles that touch, share edges; each part is open, so with no
    # inflation a shared edge would read as free space (a path could run along the seam).
    # A micrometre of growth closes such seams.
    growth_m = max(radius_m, SEAM_CLOSURE_M)
    inflated = [ConvexPart(part.obstacle_id, inflate_convex(part.vertices, growth_m)) for part in raw_parts]
    b = floor.bounds
    bounds = (b.x_min, b.y_min, b.x_max, b.y_max)
    if b.x_max - b.x_min <= 2 * radius_m or b.y_max - b.y_min <= 2 * radius_m:
        raise InvalidBuildingError(
            f"level {floor.level}: the floor is narrower than the vehicle ({2 * radius_m:.3f} m)", subject=f"level {floor.level}"
        )
    starts, ends = polygon_edges([part.vertices for part in inflated])
    return FloorMap(
        floor.level,
        bounds,
        radius_m,
        tuple(raw_parts),
        tuple(inflated),
        content_hash,
        starts,
        ends,
        ConvexSet([part.vertices for part in inflated]),
    )


def outside_outline_parts(floor: Floor) -> list[np.ndarray]:
    """Convex parts covering what lies inside the floor's bounds but outside its outline (none without one)."""
    outline = floor.outline_vertices()
    if outline is None:
        return []
    b = floor.bounds
    return region_convex_parts(shapely.box(b.x_min, b.y_min, b.x_max, b.y_max).difference(ShapelyPolygon(outline)))


def _not_free(floor_map: FloorMap, x_m: float, y_m: float) -> str | None:
    """Why the point is not in free space ("outside level 3", "inside (inflated) obstacle 'x'",
    "closer to a wall than ..."), or None when it is."""
    x_min, y_min, x_max, y_max = floor_map.bounds
    if not (x_min <= x_m <= x_max and y_min <= y_m <= y_max):
        return f"outside level {floor_map.level}"
    obstacle_id = floor_map.obstacle_id_at(x_m, y_m)
    if obstacle_id == OUTSIDE_OUTLINE_ID:
        margin = (
            f" or closer to it than the vehicle's half-diagonal ({floor_map.inflation_radius_m:.3f} m)"
            if floor_map.inflation_radius_m > 0
            else ""
        )
        return f"outside the outline of level {floor_map.level}{margin}"
    if obstacle_id is not None:
        return f"inside (inflated) obstacle '{obstacle_id}'"
    if not floor_map.is_free(np.array([[x_m, y_m]]))[0]:
        return f"closer to a wall than the vehicle's half-diagonal ({floor_map.inflation_radius_m:.3f} m)"
    return None


def check_point_free(floor_map: FloorMap, x_m: float, y_m: float, *, what: str) -> None:
    """Raise :class:`InvalidMissionError` naming ``what`` when the point is outside free space."""
    reason = _not_free(floor_map, x_m, y_m)
    if reason is None:
        return
    where = "" if reason.startswith("outside") else f" on level {floor_map.level}"
    raise InvalidMissionError(f"{what} ({x_m}, {y_m}){where} is {reason}", subject=what)


def rectangle_overlap(floor_map: FloorMap, vehicle: VehicleProfile, x_m: float, y_m: float, heading_rad: float) -> str | None:
    """What the vehicle's real rectangle at this pose overlaps: a raw obstacle's id, "the floor's edge", or None when clear
    (touching is clear)."""
    corners = np.asarray(vehicle.footprint_corners(x_m, y_m, heading_rad))
    x_min, y_min, x_max, y_max = floor_map.bounds
    if corners[:, 0].min() < x_min or corners[:, 0].max() > x_max or corners[:, 1].min() < y_min or corners[:, 1].max() > y_max:
        return "the floor's edge"
    body = ShapelyPolygon(corners)
    low, high = corners.min(axis=0), corners.max(axis=0)
    for part in floor_map.raw_parts:
        if (part.vertices.min(axis=0) > high).any() or (part.vertices.max(axis=0) < low).any():
            continue
        if body.intersection(ShapelyPolygon(part.vertices)).area > 1e-9:
            return "the outline" if part.obstacle_id == OUTSIDE_OUTLINE_ID else f"obstacle '{part.obstacle_id}'"
    return None


def _body_note(floor_map: FloorMap, vehicle: VehicleProfile, x_m: float, y_m: float, heading_rad: float | None) -> str:
    """For a refused pose with a heading: whether the real rectangle fits there, so the refusal says whose limit it is."""
    if heading_rad is None or floor_map.inflation_radius_m == 0:
        return ""
    overlap = rectangle_overlap(floor_map, vehicle, x_m, y_m, heading_rad)
    if overlap is not None:
        return f"; the vehicle's rectangle there overlaps {overlap}"
    return (
        "; the vehicle's rectangle there is clear of every obstacle: it is the planner's disc model (obstacles grown by "
        f"the half-diagonal, {floor_map.inflation_radius_m:.3f} m) that refuses it"
    )


def check_pose_free(
    floor_map: FloorMap,
    x_m: float,
    y_m: float,
    heading_rad: float | None,
    vehicle: VehicleProfile,
    *,
    what: str,
    collision_model: str = "disc",
) -> None:
    """:func:`check_point_free` for a pose's rear axle and, given a heading, for its footprint
    centre (:meth:`VehicleProfile.footprint_centre`): the point the planner drives through the
    inflated map, so a pose whose centre is not free cannot be planned from, however free its axle.
    A refusal with a heading also says whether the real rectangle fits there (the model's limit, or the body's).
    For the rectangle model a pose with a heading is refused only when its rectangle overlaps an
    obstacle or leaves the floor (naming which), however near it is."""
    if collision_model == "rectangle" and heading_rad is not None:
        overlap = rectangle_overlap(floor_map, vehicle, x_m, y_m, heading_rad)
        if overlap is not None:
            raise InvalidMissionError(
                f"{what} ({x_m}, {y_m}) on level {floor_map.level} with heading {heading_rad:.4g} rad: the vehicle's rectangle "
                f"({vehicle.length_m:g} m x {vehicle.width_m:g} m) there overlaps {overlap}",
                subject=what,
            )
        check_point_free(floor_map, x_m, y_m, what=what)
        return
    try:
        check_point_free(floor_map, x_m, y_m, what=what)
    except InvalidMissionError as error:
        raise InvalidMissionError(f"{error}{_body_note(floor_map, vehicle, x_m, y_m, heading_rad)}", subject=what) from None
    if heading_rad is None:
        return
    centre = vehicle.footprint_centre(x_m, y_m, heading_rad)
    reason = _not_free(floor_map, *centre)
    if reason is None:
        return
    raise InvalidMissionError(
        f"{what} ({x_m}, {y_m}) on level {floor_map.level} with heading {heading_rad:.4g} rad puts the footprint centre "
        f"({centre[0]:.3f}, {centre[1]:.3f}), {vehicle.center_offset_m:g} m ahead of the rear axle, {reason}; the planner keeps that centre in free space"
        f"{_body_note(floor_map, vehicle, x_m, y_m, heading_rad)}",
        subject=what,
    )

"""The rectangle model's safe travel corridor: per interval one box, free of every raw obstacle, that holds the body.

DESIGN.md step 10 (not in the paper, whose point model keeps the footprint centre out of parts
inflated by the half-diagonal). Each interval ``k`` gets a rectangle of free space (a "box"),
grown along the warm start's heading at node ``k`` from the vehicle's real rectangles at nodes ``k``
and ``k + 1`` of the warm start until it meets a raw obstacle or the floor's edge, then given the one
of its four equal frames (quarter turns apart) nearest its nodes' headings (:func:`interval_boxes`).
The NLP keeps the body at both nodes inside the box (:mod:`.blocks`: every corner against every side,
or in stage 2 the two corners that reach each side first, with the nodes' headings bounded by
:func:`heading_ranges`): a box is convex, so the body moved along the chord between the two poses
stays inside too, and so clear of every obstacle. Why boxes rather than obstacle rows: the rows per
interval are 32 (16 in stage 2) linear-in-corner ones whatever the floor holds (long legs past many
obstacles cost no more), and the real rectangle passes doors and docks that a disc round the body
cannot.

The body's true path bulges beyond the chord between nodes; the box is shrunk by ``margin_m`` for
that, except where that would cut into a fixed end pose's rectangle (a dock 3 cm from a wall, with
which the vehicle cannot gain the margin in one step). The verifier still checks the real
rectangle against every raw obstacle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
import shapely

from planner_core.vehicle import VehicleProfile

# How far a side moves per growth round [m]: the sides take turns, so that one does not claim the
# free space another needs.
BOX_STEP_M = 0.3
# How far a side may move beyond the body it was grown from [m]: room for the optimiser, while
# the boxes stay local (the warm start's route is kept).
BOX_REACH_M = 5.0
# Parameters per box: four half-planes (unit normal, offset).
BOX_WIDTH = 12
# A box side this close to an obstacle counts as touching it [m].
_TOUCH_M = 1e-9
# Thickness of the walls put round the floor's bounds for the growth [m].
_WALL_M = 1.0


def body_extent(vehicle: VehicleProfile) -> tuple[float, float, float]:
    """The body in its own frame at the rear axle: (rear, front, half width), rear negative [m]."""
    return -vehicle.rear_overhang_m, vehicle.wheelbase_m + vehicle.front_overhang_m, 0.5 * vehicle.width_m


def body_corners(vehicle: VehicleProfile, poses: np.ndarray) -> np.ndarray:
    """The body's corners at rear-axle poses ``(M, 3)`` of ``x, y, theta``: shape (M, 4, 2)."""
    rear, front, half = body_extent(vehicle)
    local = np.array([(rear, -half), (front, -half), (front, half), (rear, half)])
    cos_h, sin_h = np.cos(poses[:, 2])[:, None], np.sin(poses[:, 2])[:, None]
    xs = poses[:, 0, None] + cos_h * local[:, 0] - sin_h * local[:, 1]
    ys = poses[:, 1, None] + sin_h * local[:, 0] + cos_h * local[:, 1]
    return np.stack([xs, ys], axis=2)


@dataclass(frozen=True)
class Box:
    """A rectangle of free space in the frame at ``origin`` turned by ``heading_rad``: ``u`` along it, ``w`` across."""

    origin: tuple[float, float]
    heading_rad: float
    u_min: float
    u_max: float
    w_min: float
    w_max: float

    def axes(self) -> tuple[np.ndarray, np.ndarray]:
        """The frame's unit vectors along (u) and across (w)."""
        c, s = math.cos(self.heading_rad), math.sin(self.heading_rad)
        return np.array([c, s]), np.array([-s, c])

    def local(self, points: np.ndarray) -> np.ndarray:
        """World points (..., 2) in this frame (..., 2) as (u, w)."""
        e, f = self.axes()
        d = np.asarray(points, dtype=float) - np.asarray(self.origin)
        return np.stack([d @ e, d @ f], axis=-1)

    def corners(self) -> np.ndarray:
        """The box's corners in the world, counter-clockwise, shape (4, 2)."""
        e, f = self.axes()
        o = np.asarray(self.origin)
        local = [(self.u_min, self.w_min), (self.u_max, self.w_min), (self.u_max, self.w_max), (self.u_min, self.w_max)]
        return np.array([o + u * e + w * f for u, w in local])

    def half_planes(self) -> np.ndarray:
        """``(n_x, n_y, b)`` of its four sides, ``n . p <= b`` inside, flattened (``BOX_WIDTH`` numbers)."""
        e, f = self.axes()
        o = np.asarray(self.origin)
        rows = [(e, self.u_max + e @ o), (-e, -self.u_min - e @ o), (f, self.w_max + f @ o), (-f, -self.w_min - f @ o)]
        return np.array([[n[0], n[1], b] for n, b in rows]).ravel()

    def quarter_turned(self) -> Box:
        """The same rectangle in its frame turned by a quarter turn (``u`` along the old ``w``, ``w`` along the old ``-u``)."""
        return Box(self.origin, self.heading_rad + 0.5 * math.pi, self.w_min, self.w_max, -self.u_max, -self.u_min)

    def facing(self, heading_rad: float) -> Box:
        """The same rectangle in the one of its four frames whose heading is nearest ``heading_rad`` (within a quarter
        turn's half): the NLP's rows hold only while a body's heading is within a quarter turn of its box's frame."""
        turns = round((heading_rad - self.heading_rad) / (0.5 * math.pi)) % 4
        box = self
        for _ in range(turns):
            box = box.quarter_turned()
        # The frame's heading as the unwrapped equivalent nearest the body's, so that the heading ranges are too.
        return replace(box, heading_rad=heading_rad + math.remainder(box.heading_rad - heading_rad, 2.0 * math.pi))

    def holds(self, points: np.ndarray, tolerance_m: float = 1e-9) -> bool:
        """Whether every world point lies in the box."""
        uw = self.local(points).reshape(-1, 2)
        (u_low, w_low), (u_high, w_high) = uw.min(axis=0), uw.max(axis=0)
        return bool(
            u_low >= self.u_min - tolerance_m
            and u_high <= self.u_max + tolerance_m
            and w_low >= self.w_min - tolerance_m
            and w_high <= self.w_max + tolerance_m
        )


class FreeSpace:
    """The raw obstacles and the floor's edge, as edges for the boxes' growth and polygons for their checks."""

    def __init__(self, obstacles: list[np.ndarray], bounds: tuple[float, float, float, float]) -> None:
        self.bounds = bounds
        x_min, y_min, x_max, y_max = bounds
        walls = [
            np.array(
                [(x_min - _WALL_M, y_min - _WALL_M), (x_max + _WALL_M, y_min - _WALL_M), (x_max + _WALL_M, y_min), (x_min - _WALL_M, y_min)]
            ),
            np.array(
                [(x_min - _WALL_M, y_max), (x_max + _WALL_M, y_max), (x_max + _WALL_M, y_max + _WALL_M), (x_min - _WALL_M, y_max + _WALL_M)]
            ),
            np.array([(x_min - _WALL_M, y_min), (x_min, y_min), (x_min, y_max), (x_min - _WALL_M, y_max)]),
            np.array([(x_max, y_min), (x_max + _WALL_M, y_min), (x_max + _WALL_M, y_max), (x_max, y_max)]),
        ]
        self.parts = [np.asarray(part, dtype=float) for part in obstacles] + walls
        self.polygons = np.array([shapely.Polygon(part) for part in self.parts], dtype=object)
        self.tree = shapely.STRtree(self.polygons)
        self.edge_starts = np.concatenate(self.parts)
        self.edge_ends = np.concatenate([np.roll(part, -1, axis=0) for part in self.parts])
        self.edge_part = np.concatenate([np.full(len(part), i) for i, part in enumerate(self.parts)])

    def near(self, box: Box, reach_m: float) -> np.ndarray:
        """Indices of the parts whose bounding boxes meet the bounding box of the box grown by ``reach_m``.

        The tree compares bounding boxes only, so the grown box's own is the query: its corners'
        extent, without building the polygon and its buffer (a tenth of the boxes' time)."""
        grown = Box(box.origin, box.heading_rad, box.u_min - reach_m, box.u_max + reach_m, box.w_min - reach_m, box.w_max + reach_m)
        corners = grown.corners()
        (x_min, y_min), (x_max, y_max) = corners.min(axis=0), corners.max(axis=0)
        return self.tree.query(shapely.box(x_min, y_min, x_max, y_max))

    def body_is_free(self, vehicle: VehicleProfile, x_m: float, y_m: float, heading_rad: float) -> bool:
        """Whether the vehicle's rectangle at this rear-axle pose is on the floor and overlaps no part (touching is free)."""
        body = Box((x_m, y_m), heading_rad, *body_extent(vehicle)[:2], -0.5 * vehicle.width_m, 0.5 * vehicle.width_m)
        return self.box_is_free(body, self.near(body, 0.0))

    def box_is_free(self, box: Box, parts: np.ndarray) -> bool:
        """Whether the box overlaps none of these parts (touching is free)."""
        if len(parts) == 0:
            return True
        overlap = shapely.area(shapely.intersection(shapely.Polygon(box.corners()), self.polygons[parts]))
        return bool(np.all(overlap <= 1e-12))


class _StripEdges:
    """The obstacle edges near a seed in its frame, for the sides that move along one axis (0) of a strip on the
    other (1): their ends' coordinates and steps, prepared once per growth."""

    def __init__(self, a: np.ndarray, b: np.ndarray) -> None:
        self.a0, self.a1 = a[:, 0], a[:, 1]
        self.d0 = b[:, 0] - a[:, 0]
        d1 = b[:, 1] - a[:, 1]
        self.flat = d1 == 0
        self.d1 = np.where(self.flat, 1.0, d1)  # flat edges' steps are never divided by
        # The latest strip's clipped ends: the two sides moving along axis 0 share a strip, and keep it once
        # the sides across have stopped (a fifth of the clips).
        self._strip: tuple[float, float] | None = None
        self._ends = np.zeros(0)

    def clipped_ends(self, low: float, high: float) -> np.ndarray:
        """The axis-0 coordinates of the ends of each edge's part inside the strip ``low <= axis 1 <= high``."""
        if self._strip == (low, high):
            return self._ends
        t_low = (low - self.a1) / self.d1
        t_high = (high - self.a1) / self.d1
        t_in = np.maximum(0.0, np.minimum(t_low, t_high))
        t_out = np.minimum(1.0, np.maximum(t_low, t_high))
        # A flat edge lies in the strip whole or not at all.
        flat_in = self.flat & (self.a1 >= low) & (self.a1 <= high)
        t_in[self.flat] = 0.0
        t_out[self.flat] = np.where(flat_in[self.flat], 1.0, -1.0)
        inside = t_in <= t_out
        a0, d0 = self.a0[inside], self.d0[inside]
        self._strip, self._ends = (low, high), np.concatenate([a0 + t_in[inside] * d0, a0 + t_out[inside] * d0])
        return self._ends

    def room(self, low: float, high: float, edge: float, outward: float) -> float:
        """How far the side at ``edge`` may move ``outward`` (+1 or -1) along axis 0 before it meets an edge, for a box
        spanning ``[low, high]`` on axis 1.

        The part of each edge inside the strip is found by clipping; a part of a convex obstacle within
        the strip lies wholly on one side of a free box, so the nearest clipped end ahead of the side is
        where the side stops.
        """
        ends = self.clipped_ends(low, high)
        if len(ends) == 0:
            return math.inf
        ahead = outward * (ends - edge)
        ahead = ahead[ahead >= -_TOUCH_M]
        return float(max(0.0, ahead.min())) if len(ahead) else math.inf


def grow_box(space: FreeSpace, seed: Box, reach_m: float = BOX_REACH_M, step_m: float = BOX_STEP_M) -> Box:
    """The seed box (free) grown side by side, ``step_m`` a turn, until each side meets an obstacle or ``reach_m``."""
    parts = space.near(seed, reach_m)
    mask = np.isin(space.edge_part, parts)
    a, b = seed.local(space.edge_starts[mask]), seed.local(space.edge_ends[mask])
    limits = {"u_max": seed.u_max + reach_m, "u_min": seed.u_min - reach_m, "w_max": seed.w_max + reach_m, "w_min": seed.w_min - reach_m}
    sides = dict(u_min=seed.u_min, u_max=seed.u_max, w_min=seed.w_min, w_max=seed.w_max)
    along_u, along_w = _StripEdges(a, b), _StripEdges(a[:, ::-1], b[:, ::-1])
    growing = set(sides)
    while growing:
        for side in ("u_max", "w_max", "u_min", "w_min"):
            if side not in growing:
                continue
            outward = 1.0 if side.endswith("max") else -1.0
            if side.startswith("u"):
                room = along_u.room(sides["w_min"], sides["w_max"], sides[side], outward)
            else:
                room = along_w.room(sides["u_min"], sides["u_max"], sides[side], outward)
            left = abs(limits[side] - sides[side])
            move = min(room, step_m, left)
            sides[side] += outward * move
            if move < step_m or move >= left:
                growing.discard(side)
    return Box(seed.origin, seed.heading_rad, **sides)


def _seed(
    space: FreeSpace, origin: np.ndarray, heading_rad: float, bodies: list[np.ndarray], wider: list[np.ndarray] | None = None
) -> Box | None:
    """The smallest box in this frame holding the ``wider`` corners (if given), or the bodies, or the first body
    alone, or either of the last two shrunk towards the origin, whichever is free first; None when not even the
    origin is free."""
    frame = Box((float(origin[0]), float(origin[1])), heading_rad, 0.0, 0.0, 0.0, 0.0)
    # Whole bodies before shrunk ones: a box grown from less than a body may be too small to hold one
    # (it ended stage 1 infeasible in a tight turn where the two bodies' hull met an obstacle).
    candidates = [(corners, 1.0) for corners in wider or []]
    candidates += [(corners, scale) for scale in (1.0, 0.5, 0.25, 0.0) for corners in (np.concatenate(bodies), bodies[0])]
    for corners, scale in candidates:
        uw = frame.local(corners)
        lo, hi = scale * uw.min(axis=0), scale * uw.max(axis=0)
        box = Box(frame.origin, heading_rad, float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1]))
        if space.box_is_free(box, space.near(box, 0.0)):
            return box
    return None


def _shrunk(box: Box, margin_m: float, keep: np.ndarray | None) -> Box:
    """The box with each side moved ``margin_m`` inwards, but never past the points ``keep`` (world) nor past its centre."""
    sides = {"u_min": box.u_min + margin_m, "u_max": box.u_max - margin_m, "w_min": box.w_min + margin_m, "w_max": box.w_max - margin_m}
    if keep is not None and len(keep):
        uw = box.local(keep)
        sides["u_min"], sides["w_min"] = (min(sides[k], float(v)) for k, v in zip(("u_min", "w_min"), uw.min(axis=0)))
        sides["u_max"], sides["w_max"] = (max(sides[k], float(v)) for k, v in zip(("u_max", "w_max"), uw.max(axis=0)))
    for low, high in (("u_min", "u_max"), ("w_min", "w_max")):
        if sides[low] > sides[high]:
            middle = 0.5 * (getattr(box, low) + getattr(box, high))
            sides[low] = sides[high] = middle
    return Box(box.origin, box.heading_rad, **sides)


def interval_boxes(
    poses: np.ndarray,
    vehicle: VehicleProfile,
    space: FreeSpace,
    margin_m: float,
    fixed_ends: tuple[np.ndarray | None, np.ndarray | None],
    end_intervals: tuple[np.ndarray, np.ndarray],
    slack_nodes: int = 0,
) -> list[Box]:
    """One free box per interval of the warm start's rear-axle ``poses`` (N + 1, 3), each holding the body at both its nodes.

    A box is reused for the next interval while it holds that interval's bodies (straight runs need
    few growths). Where the warm start's bodies overlap an obstacle, the box is grown from as much
    of them as is free, and the NLP must move the body into it; where not even the footprint's
    origin is free, the previous box serves (or the next one found). ``fixed_ends`` are the corners
    of the start and goal poses the boxes of the intervals in ``end_intervals`` (masks) may not cut
    into when shrunk by ``margin_m``. With ``slack_nodes``, a box is seeded by the bodies of that many nodes
    before and after its interval too, where they fit in a free box together (room for the nodes to shift in time).
    """
    bodies = body_corners(vehicle, poses)
    n = len(poses) - 1
    raw: list[Box | None] = []
    current: Box | None = None
    for k in range(n):
        # With slack, a box is reused only while it holds the neighbouring nodes' bodies too.
        held = np.concatenate(bodies[max(0, k - slack_nodes) : k + 2 + slack_nodes])
        if current is not None and current.holds(held, -margin_m) and abs(poses[k, 2] - current.heading_rad) < math.pi / 8:
            raw.append(current)
            continue
        centre = bodies[k].mean(axis=0)
        seed = _seed(space, centre, float(poses[k, 2]), [bodies[k], bodies[k + 1]], wider=[held] if slack_nodes else None)
        current = None if seed is None else grow_box(space, seed)
        raw.append(current)
    known = [i for i, box in enumerate(raw) if box is not None]
    boxes: list[Box] = []
    for k, box in enumerate(raw):
        if box is None:
            if not known:
                centre = bodies[k].mean(axis=0)
                box = Box((float(centre[0]), float(centre[1])), float(poses[k, 2]), 0.0, 0.0, 0.0, 0.0)
            else:
                box = raw[min(known, key=lambda i: abs(i - k))]
        keep = [corners for corners, mask in zip(fixed_ends, end_intervals) if corners is not None and mask[k]]
        boxes.append(_shrunk(box, margin_m, np.concatenate(keep) if keep else None).facing(0.5 * (poses[k, 2] + poses[k + 1, 2])))
    return boxes


def heading_ranges(boxes: list[Box], headings_rad: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per node (N + 1), the headings within a quarter turn of the frames of both boxes that hold it (intervals k - 1
    and k): stage 2 checks each side only against the corners that reach it first, which is exact there
    (ocp.blocks.REACHING_CORNER_SIDES). A node whose two frames leave no common range (its warm start turning by more
    than about a quarter turn across two intervals) gets infinite bounds; the solve then keeps every corner against
    every side (ocp.solve)."""
    frames = np.array([box.heading_rad for box in boxes])
    quarter = 0.5 * math.pi
    nodes = np.arange(len(boxes) + 1)
    headings_rad = np.asarray(headings_rad, dtype=float)
    # The frames of intervals k - 1 and k (the first node's and the last's one frame twice), each range taken at
    # the equivalent nearest the node's warm-start heading.
    before, after = (
        headings_rad + np.remainder(frames[index] - headings_rad + math.pi, 2.0 * math.pi) - math.pi
        for index in (np.maximum(nodes - 1, 0), np.minimum(nodes, len(boxes) - 1))
    )
    low, high = np.maximum(before - quarter, after - quarter), np.minimum(before + quarter, after + quarter)
    common = low <= high
    return np.where(common, low, -np.inf), np.where(common, high, np.inf)

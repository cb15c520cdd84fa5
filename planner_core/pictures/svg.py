"""SVG pictures of a building's floor, a solved floor, a job's profiles and an exit selection's Pareto plot.

A :class:`FloorPicture` holds what one floor's picture shows; :func:`building_floor_picture` and
:func:`job_floor_picture` fill it from a stored building (with its cached GVD) or from a job's
stored floor task and result. The renderers return SVG bytes drawn with matplotlib's SVG canvas.
Rendering holds a lock: matplotlib's text and font caches are not documented as thread safe, the
service renders on its worker threads, and the SVG style is set in matplotlib's (global) rcParams
for the duration of a render.
"""

from __future__ import annotations

import io
import threading
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from matplotlib import rc_context
from matplotlib.axes import Axes
from matplotlib.backends.backend_svg import FigureCanvasSVG
from matplotlib.figure import Figure

from planner_core.map.building import Building
from planner_core.map.floor_map import OUTSIDE_OUTLINE_ID, inflation_radius_m, prepare_floor
from planner_core.map.gvd import Gvd, floor_gvd
from planner_core.pictures import draw
from planner_core.selection.exits import ExitSelection
from planner_core.tasks import FloorResult, FloorTask, MissionResult, Trajectory
from planner_core.vehicle import VehicleProfile

SVG_MEDIA_TYPE = "image/svg+xml"
# Bump when a picture's drawing changes: the service's ETags include it, so caches refetch.
PICTURE_VERSION = "1"
_RENDER_LOCK = threading.Lock()
# Text as SVG text (not glyph outlines: smaller and quicker to write) and ids salted by the version
# (the same picture is the same bytes).
_SVG_STYLE = {"svg.fonttype": "none", "svg.hashsalt": f"agv-planner-{PICTURE_VERSION}"}


@dataclass(frozen=True)
class Marker:
    """A labelled pose on a floor (a connector's stop, a place, a start or a goal)."""

    label: str
    x_m: float
    y_m: float
    heading_rad: float | None = None


@dataclass(frozen=True)
class FloorPicture:
    """Everything one floor's picture shows; what is absent is not drawn."""

    title: str
    bounds: tuple[float, float, float, float]
    raw_parts: Sequence[np.ndarray]
    inflated_parts: Sequence[np.ndarray]
    outline: np.ndarray | None = None
    gvd: Gvd | None = None
    stops: Sequence[Marker] = ()
    places: Sequence[Marker] = ()
    path: np.ndarray | None = None
    trajectory: Trajectory | None = None
    vehicle: VehicleProfile | None = None
    start: Marker | None = None
    goal: Marker | None = None
    footprints: int = field(default=12)


def building_floor_picture(building: Building, level: int, vehicle: VehicleProfile | None = None) -> FloorPicture:
    """A stored building's floor: obstacles raw and inflated for ``vehicle``, outline, GVD, stops and places.

    KeyError when the building has no such level. The GVD comes from the cache the building's
    PUT filled (for the building's own vehicle), so only the drawing costs time.
    """
    floor = building.floor(level)
    floor_map = prepare_floor(floor, inflation_radius_m(building, vehicle or VehicleProfile()))
    inside = [part for part in floor_map.raw_parts if part.obstacle_id != OUTSIDE_OUTLINE_ID]
    stops = [
        Marker(connector.id, stop.x, stop.y, stop.heading)
        for connector in building.connectors
        for stop in connector.stops
        if stop.level == level
    ]
    places = [Marker(place.name, place.x, place.y, place.heading) for place in building.places if place.level == level]
    name = f" ({floor.name})" if floor.name else ""
    return FloorPicture(
        title=f"{building.name}: level {level}{name}",
        bounds=floor_map.bounds,
        raw_parts=[part.vertices for part in inside],
        inflated_parts=[part.vertices for part in floor_map.inflated_parts if part.obstacle_id != OUTSIDE_OUTLINE_ID],
        outline=None if floor.outline is None else np.asarray(floor.outline, dtype=float),
        gvd=floor_gvd(floor_map),
        stops=stops,
        places=places,
    )


def job_floor_picture(task: FloorTask, result: FloorResult | None, *, title: str) -> FloorPicture:
    """A job's floor from its stored task (the geometry it was solved on, the GVD path) and its result."""
    return FloorPicture(
        title=title,
        bounds=task.bounds,
        raw_parts=[np.asarray(part, dtype=float) for part in task.raw_parts],
        inflated_parts=[np.asarray(part, dtype=float) for part in task.inflated_parts],
        path=np.asarray(task.path, dtype=float),
        trajectory=None if result is None else result.trajectory,
        vehicle=task.vehicle,
        start=Marker("start", task.start.x, task.start.y, task.start.heading),
        goal=Marker("goal", task.goal.x, task.goal.y, task.goal.heading),
    )


def _svg(figure: Figure) -> bytes:
    buffer = io.BytesIO()
    FigureCanvasSVG(figure)
    figure.savefig(buffer, format="svg", metadata={"Date": None})
    return buffer.getvalue()


# A floor picture's frame [inches]: the floor's axes 6.4 wide (its height follows the floor's aspect),
# margins for the labels, the legend below and the GVD's colour bar on the right. Placed by hand: a
# layout engine measured every label of a large floor and took half the rendering time.
_AXES_WIDTH_IN, _LEFT_IN, _BOTTOM_IN, _TOP_IN, _RIGHT_IN = 6.4, 0.8, 1.1, 0.45, 1.2
# Beyond this many stops and places the markers go unlabelled (an airport's hundred names hide its floor).
MAX_LABELLED_MARKERS = 40


def _floor_figure(bounds: Sequence[float]) -> tuple[Figure, Axes, Axes]:
    """The figure, the floor's axes and the colour bar's axes."""
    x_min, y_min, x_max, y_max = bounds
    aspect = min(max((y_max - y_min) / max(x_max - x_min, 1e-9), 0.25), 2.0)
    axes_height_in = _AXES_WIDTH_IN * aspect
    width_in, height_in = _LEFT_IN + _AXES_WIDTH_IN + _RIGHT_IN, _BOTTOM_IN + axes_height_in + _TOP_IN
    figure = Figure(figsize=(width_in, height_in))
    axes = figure.add_axes((_LEFT_IN / width_in, _BOTTOM_IN / height_in, _AXES_WIDTH_IN / width_in, axes_height_in / height_in))
    colour_bar = figure.add_axes(
        ((_LEFT_IN + _AXES_WIDTH_IN + 0.2) / width_in, _BOTTOM_IN / height_in, 0.14 / width_in, axes_height_in / height_in)
    )
    return figure, axes, colour_bar


def floor_svg(picture: FloorPicture) -> bytes:
    """The floor's picture as SVG: shading outside the outline, inflated then raw obstacles, GVD, markers,
    path and trajectory with the vehicle's rectangle, legend below the floor."""
    with _RENDER_LOCK, rc_context(_SVG_STYLE):
        figure, axes, colour_bar = _floor_figure(picture.bounds)
        draw.floor_axes(axes, picture.bounds)
        if picture.outline is not None:
            draw.draw_outline(axes, picture.outline, picture.bounds)
        draw.draw_parts(axes, picture.inflated_parts, inflated=True, label="inflated obstacles")
        draw.draw_parts(axes, picture.raw_parts, inflated=False, label="obstacles")
        if picture.gvd is not None:
            draw.draw_gvd(axes, picture.gvd.positions, picture.gvd.edges, picture.gvd.clearance_m, colourbar_axes=colour_bar)
        else:
            colour_bar.set_visible(False)
        if picture.path is not None:
            draw.draw_path(axes, picture.path)
        if picture.trajectory is not None and picture.vehicle is not None:
            draw.draw_trajectory(
                axes,
                picture.trajectory.model_dump(),
                picture.vehicle,
                colour=draw.TRAJECTORY_COLOUR,
                label="trajectory (vehicle every few nodes)",
                footprints=picture.footprints,
            )
        labelled = len(picture.stops) + len(picture.places) <= MAX_LABELLED_MARKERS
        for markers, colour, marker, label in (
            (picture.stops, draw.STOP_COLOUR, "s", "connector stops"),
            (picture.places, draw.PLACE_COLOUR, "D", "places"),
        ):
            for index, item in enumerate(markers):
                draw.draw_marker(
                    axes, item.x_m, item.y_m, item.heading_rad, colour=colour, marker=marker, label=label if index == 0 else None
                )
                if labelled:
                    axes.annotate(item.label, (item.x_m, item.y_m), fontsize=6, xytext=(4, 4), textcoords="offset points", color=colour)
        if picture.start is not None:
            draw.draw_marker(
                axes, picture.start.x_m, picture.start.y_m, picture.start.heading_rad, colour="green", marker="o", label="start"
            )
        if picture.goal is not None:
            draw.draw_marker(axes, picture.goal.x_m, picture.goal.y_m, picture.goal.heading_rad, colour="red", marker="^", label="goal")
        axes.set_title(picture.title)
        draw.legend_below(axes)
        return _svg(figure)


def profiles_svg(result: MissionResult, *, title: str) -> bytes:
    """Speed, acceleration, steering angle and rate against time for every floor with a trajectory, the
    vehicle's limits dashed. ValueError when no floor has one."""
    floors = [floor for floor in result.floors if floor.trajectory is not None]
    if not floors:
        raise ValueError("no floor has a trajectory")
    with _RENDER_LOCK, rc_context(_SVG_STYLE):
        figure = Figure(figsize=(8.0, 8.0), layout="constrained")
        rows = figure.subplots(len(draw.PROFILE_BOUNDS), 1, sharex=True)
        for axes, (key, label, limits) in zip(rows, draw.PROFILE_BOUNDS):
            for floor in floors:
                trajectory = floor.trajectory
                assert trajectory is not None
                draw.draw_profile(axes, trajectory.t, getattr(trajectory, key), label=f"level {floor.level}")
            draw.draw_bounds(axes, result.vehicle, limits)
            axes.set_ylabel(label)
            axes.grid(alpha=0.3)
        rows[-1].set_xlabel("t [s] (from each floor's start)")
        rows[0].legend(loc="upper right", fontsize=7, ncol=min(len(floors), 4))
        figure.suptitle(f"{title} (limits dashed)")
        return _svg(figure)


def pareto_svg(selection: ExitSelection, *, title: str = "Exit plans: length against openness") -> bytes:
    """The exit selection's plans: dominated, the Pareto front and the chosen plan (``case (exits)`` labels)."""
    with _RENDER_LOCK, rc_context(_SVG_STYLE):
        figure = Figure(figsize=(6.5, 4.8))
        axes = figure.add_axes((0.11, 0.2, 0.85, 0.72))
        draw.draw_pareto(axes, [option.model_dump() for option in selection.options], selection.chosen)
        axes.set_title(f"{title} (rule {selection.rule})")
        draw.legend_below(axes, columns=3)
        return _svg(figure)

"""Drawing primitives on matplotlib axes, shared by the SVG pictures and the benchmark's PNG figures.

Every function draws on the axes it is given (matplotlib's object API, no pyplot, no global
backend): obstacles and outlines as polygon collections, the GVD as one line collection coloured
by clearance, the vehicle's rectangle along a trajectory, the Pareto plot and the profiles with
their bounds. Coordinates are metres in the floor's frame.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.cm import ScalarMappable
from matplotlib.colors import BoundaryNorm
from matplotlib.patches import PathPatch
from matplotlib.patches import Polygon as PolygonPatch
from matplotlib.path import Path

from planner_core.vehicle import VehicleProfile

RAW_FACE, RAW_EDGE = "0.35", "0.2"
INFLATED_FACE, INFLATED_EDGE = "0.9", "0.75"
OUTSIDE_FACE = "0.97"
GVD_COLOURMAP = "viridis"
# The GVD's clearance in this many bands: one path per band keeps a 16,000-edge GVD a few paths (an
# SVG element per edge took a second to write and weighed 3 MB).
GVD_CLEARANCE_BANDS = 8
PATH_COLOUR = "purple"
TRAJECTORY_COLOUR = "tab:blue"
STOP_COLOUR, PLACE_COLOUR = "tab:red", "tab:green"
# The four profiles a person checks against the vehicle's limits: key, label, the limits' field names.
PROFILE_BOUNDS = (
    ("v", "v [m/s]", ("v_min_m_s", "v_max_m_s")),
    ("a", "a [m/s²]", ("a_max_m_s2",)),
    ("phi", "φ [rad]", ("phi_max_rad",)),
    ("omega", "ω [rad/s]", ("omega_max_rad_s",)),
)


def floor_axes(axes: Axes, bounds: Sequence[float]) -> None:
    """Equal-aspect axes over the floor's bounds, in metres."""
    x_min, y_min, x_max, y_max = bounds
    axes.set_xlim(x_min, x_max)
    axes.set_ylim(y_min, y_max)
    axes.set_aspect("equal")
    axes.set_xlabel("x [m]")
    axes.set_ylabel("y [m]")


def compound_path(polylines: Sequence[Any], *, closed: bool) -> Path:
    """Many polygons or polylines as one path (one SVG element, however many pieces)."""
    vertices, codes = [], []
    for line in polylines:
        points = np.asarray(line, dtype=float)
        if closed:
            points = np.vstack([points, points[:1]])
        vertices.append(points)
        piece = np.full(len(points), Path.LINETO, dtype=Path.code_type)
        piece[0] = Path.MOVETO
        if closed:
            piece[-1] = Path.CLOSEPOLY
        codes.append(piece)
    return Path(np.vstack(vertices), np.concatenate(codes))


def add_fixed(axes: Axes, patch: PathPatch) -> None:
    """Add a patch that neither moves the axes' limits nor takes part in the layout: the floor's
    limits are set beforehand, and walking every Bezier piece of a large path for its extent cost
    more than drawing it."""
    patch.set_in_layout(False)
    axes.add_artist(patch)


def draw_parts(axes: Axes, parts: Sequence[Any], *, inflated: bool, label: str | None = None) -> None:
    """Convex parts (counter-clockwise) as one filled path: raw obstacles dark, inflated ones light (drawn first, beneath)."""
    if not len(parts):
        return
    face, edge = (INFLATED_FACE, INFLATED_EDGE) if inflated else (RAW_FACE, RAW_EDGE)
    add_fixed(axes, PathPatch(compound_path(parts, closed=True), facecolor=face, edgecolor=edge, linewidth=0.5, label=label))


def draw_outline(axes: Axes, outline: Any, bounds: Sequence[float]) -> None:
    """The floor's outline as a line, with what lies outside it (in the bounds) shaded."""
    ring = np.asarray(outline, dtype=float)
    x_min, y_min, x_max, y_max = bounds
    frame = np.array([[x_min, y_min], [x_max, y_min], [x_max, y_max], [x_min, y_max]])
    outside = PolygonPatch(np.vstack([frame, frame[:1], ring[::-1], ring[-1:]]), closed=True, facecolor=OUTSIDE_FACE, edgecolor="none")
    axes.add_patch(outside)
    axes.add_patch(PolygonPatch(ring, closed=True, fill=False, edgecolor="black", linewidth=1.0, label="outline"))


def draw_gvd(
    axes: Axes, positions: np.ndarray, edges: np.ndarray, clearance_m: np.ndarray | None = None, *, colourbar_axes: Axes | None = None
) -> None:
    """The GVD's edges coloured by the clearance of their ends, in bands (their colour bar in ``colourbar_axes``); plain orange
    without clearances."""
    if not len(edges):
        return
    segments = positions[np.asarray(edges)]
    if clearance_m is None:
        add_fixed(
            axes,
            PathPatch(compound_path(segments, closed=False), fill=False, edgecolor="tab:orange", linewidth=0.4, alpha=0.6, label="GVD"),
        )
        return
    values = clearance_m[np.asarray(edges)].mean(axis=1)
    boundaries = np.linspace(0.0, max(float(values.max()), 1e-9), GVD_CLEARANCE_BANDS + 1)
    norm = BoundaryNorm(boundaries, ncolors=256)
    colours = ScalarMappable(norm=norm, cmap=GVD_COLOURMAP)
    band_of = np.clip(np.searchsorted(boundaries, values, side="right") - 1, 0, GVD_CLEARANCE_BANDS - 1)
    for band in np.unique(band_of):
        middle = 0.5 * (boundaries[band] + boundaries[band + 1])
        path = compound_path(segments[band_of == band], closed=False)
        add_fixed(
            axes,
            PathPatch(path, fill=False, edgecolor=colours.to_rgba(middle), linewidth=0.8, label="GVD" if band == band_of.min() else None),
        )
    if colourbar_axes is not None:
        axes.figure.colorbar(colours, cax=colourbar_axes, label="GVD clearance [m]")


def draw_path(axes: Axes, path: Any, *, label: str = "GVD path") -> None:
    """A planned path (the GVD leg) as a thick translucent line."""
    points = np.asarray(path, dtype=float)
    axes.plot(points[:, 0], points[:, 1], color=PATH_COLOUR, linewidth=2.0, alpha=0.6, label=label)


def draw_trajectory(
    axes: Axes, trajectory: Mapping[str, Sequence[float]], vehicle: VehicleProfile, *, colour: str, label: str, footprints: int = 8
) -> None:
    """The rear axle's track and the vehicle's rectangle at ``footprints`` nodes spread evenly over it."""
    x, y, theta = (np.asarray(trajectory[key], dtype=float) for key in ("x", "y", "theta"))
    axes.plot(x, y, color=colour, linewidth=1.4, label=label)
    indices = np.unique(np.linspace(0, len(x) - 1, max(footprints, 2)).astype(int))
    rectangles = [vehicle.footprint_corners(float(x[i]), float(y[i]), float(theta[i])) for i in indices]
    axes.add_patch(PathPatch(compound_path(rectangles, closed=True), fill=False, edgecolor=colour, linewidth=0.6))


def draw_marker(
    axes: Axes, x_m: float, y_m: float, heading_rad: float | None, *, colour: str, marker: str, label: str | None = None
) -> None:
    """A pose: a marker, and an arrow along its heading when it has one."""
    axes.plot([x_m], [y_m], marker=marker, color=colour, markersize=6, linestyle="none", label=label)
    if heading_rad is not None:
        length_m = 0.04 * float(np.diff(axes.get_xlim())[0])
        arrow = axes.annotate(
            "",
            xy=(x_m + length_m * np.cos(heading_rad), y_m + length_m * np.sin(heading_rad)),
            xytext=(x_m, y_m),
            arrowprops={"arrowstyle": "->", "color": colour, "linewidth": 1.0},
        )
        arrow.set_in_layout(False)


def legend_below(axes: Axes, columns: int = 4) -> None:
    """The axes' legend at the foot of the figure, where it covers neither the floor, its end markers nor the axis label."""
    handles, labels = axes.get_legend_handles_labels()
    if handles:
        axes.figure.legend(handles, labels, loc="lower center", bbox_to_anchor=(0.5, 0.005), ncol=columns, fontsize=7, frameon=False)


def draw_pareto(axes: Axes, options: Sequence[Mapping[str, Any]], chosen_case: int | None) -> None:
    """Length against openness of every exit plan: dominated grey, the front joined, the chosen one ringed."""
    lengths = np.array([option["length_m"] for option in options], dtype=float)
    openness = np.array([option["openness"] for option in options], dtype=float)
    on_front = np.array([option["pareto_optimal"] for option in options], dtype=bool)
    if (~on_front).any():
        axes.scatter(lengths[~on_front], openness[~on_front], color="0.6", label="dominated")
    order = np.argsort(lengths[on_front])
    axes.plot(lengths[on_front][order], openness[on_front][order], "o-", color="tab:blue", label="Pareto front")
    for option in options:
        exits = ", ".join(str(name).replace("exit-", "") for name in option["exits"])
        axes.annotate(
            f"{option['case']} ({exits})", (option["length_m"], option["openness"]), fontsize=7, xytext=(3, 3), textcoords="offset points"
        )
        if option["case"] == chosen_case:
            axes.plot(option["length_m"], option["openness"], "o", markersize=14, fillstyle="none", color="tab:red", label="chosen")
    axes.margins(0.12)
    axes.set_xlabel("length L [m]")
    axes.set_ylabel("openness P_O")
    axes.grid(alpha=0.3)


def draw_profile(axes: Axes, t: Sequence[float], values: Sequence[float], *, label: str) -> None:
    """One state against time; a control (one value per interval) as a step held over its interval."""
    t_s, series = np.asarray(t, dtype=float), np.asarray(values, dtype=float)
    if len(series) == len(t_s) - 1:
        axes.step(t_s, np.append(series, series[-1:]), where="post", label=label, linewidth=1.0)
    else:
        axes.plot(t_s, series, label=label, linewidth=1.0)


def draw_bounds(axes: Axes, vehicle: VehicleProfile, fields: Sequence[str]) -> None:
    """The vehicle's limits on one profile as dashed lines (a single ``|x| <= limit`` field gives both signs)."""
    limits = [getattr(vehicle, name) for name in fields]
    levels = limits if len(limits) == 2 else [-limits[0], limits[0]]
    for level in levels:
        axes.axhline(level, color="tab:red", linestyle="--", linewidth=0.8)

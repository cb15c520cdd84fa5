"""PNG figures of the paper's Sec. IV from plain benchmark data (issue 5, item 6).

* :func:`plot_floors`: per scenario, each driven floor with its obstacles (raw and inflated), the
  GVD, the chosen plan's GVD path and the optimised trajectory with a few footprints (the
  paper's Figs. 7-8: left, middle and right columns in one panel per floor);
* :func:`plot_pareto`: length against openness of every exit plan, Pareto front and choice
  (Table II as a plot);
* :func:`plot_profiles`: states and controls against time (Figs. 9-10);
* :func:`plot_method_comparison`: the three methods on one floor (Fig. 11).

The paper's figures are blank in its source, so these are what it describes, not copies. Drawn with
:mod:`planner_core.pictures.draw` (shared with the service's SVG pictures) on matplotlib's Agg
canvas (no pyplot, no global backend switch). Inputs are
plain dicts and lists as written to ``paper.json``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from planner_core.pictures import draw
from planner_core.vehicle import VehicleProfile

METHOD_COLOURS = {"hierarchical": "tab:blue", "direct": "tab:red", "two-stage": "tab:green"}
METHOD_LABELS = {"hierarchical": "M0 hierarchical", "direct": "M1 direct", "two-stage": "M2 two-stage"}
PROFILE_ROWS = (
    ("v", "v [m/s]"),
    ("a", "a [m/s²]"),
    ("theta", "θ [rad]"),
    ("phi", "φ [rad]"),
    ("jerk", "jerk [m/s³]"),
    ("omega", "ω [rad/s]"),
)


def _save(figure: Figure, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    FigureCanvasAgg(figure)
    figure.savefig(path, dpi=110, bbox_inches="tight")
    return path


def _draw_floor(axes, floor: dict) -> None:
    draw.floor_axes(axes, floor["bounds"])
    draw.draw_parts(axes, floor["inflated_parts"], inflated=True, label="inflated obstacles")
    draw.draw_parts(axes, floor["raw_parts"], inflated=False, label="obstacles")
    if floor.get("gvd_edges"):
        draw.draw_gvd(axes, np.asarray(floor["gvd_positions"], dtype=float), np.asarray(floor["gvd_edges"]))


def plot_floors(path: Path, *, title: str, floors: list[dict]) -> Path:
    """One panel per floor: obstacles, GVD, the chosen GVD path (purple) and the trajectory."""
    figure = Figure(figsize=(5.2 * len(floors), 4.2))
    for column, floor in enumerate(floors, start=1):
        axes = figure.add_subplot(1, len(floors), column)
        _draw_floor(axes, floor)
        leg = np.asarray(floor["leg_path"], dtype=float)
        draw.draw_path(axes, leg)
        if floor.get("trajectory"):
            vehicle = VehicleProfile.model_validate(floor["vehicle"])
            draw.draw_trajectory(axes, floor["trajectory"], vehicle, colour=draw.TRAJECTORY_COLOUR, label="trajectory")
        axes.plot(leg[0, 0], leg[0, 1], "go", markersize=5, label="start")
        axes.plot(leg[-1, 0], leg[-1, 1], "r^", markersize=6, label="goal")
        status = floor.get("status", "")
        j_star = floor.get("j_star")
        axes.set_title(f"level {floor['level']}: {status}" + (f", J* = {j_star:.2f} s" if j_star is not None else ""))
    draw.legend_below(figure.axes[0], columns=7)  # below the panels: a legend inside one covered its end markers
    figure.suptitle(title)
    figure.subplots_adjust(bottom=0.2)
    return _save(figure, path)


def plot_pareto(path: Path, *, options_by_scenario: dict[str, list[dict]]) -> Path:
    """Length against openness of every plan; the Pareto front joined, the chosen plan ringed."""
    figure = Figure(figsize=(5.5 * len(options_by_scenario), 4.2), layout="constrained")
    for column, (scenario, options) in enumerate(options_by_scenario.items(), start=1):
        axes = figure.add_subplot(1, len(options_by_scenario), column)
        chosen = next((option["case"] for option in options if option["chosen"]), None)
        draw.draw_pareto(axes, options, chosen)
        axes.set_title(scenario)
        axes.legend(fontsize=7)
    return _save(figure, path)


def plot_profiles(path: Path, *, title: str, trajectories: dict[str, dict]) -> Path:
    """States and controls against time, one line per labelled trajectory (Figs. 9-10)."""
    figure = Figure(figsize=(10, 8), layout="constrained")
    for row, (key, label) in enumerate(PROFILE_ROWS, start=1):
        axes = figure.add_subplot(3, 2, row)
        for name, trajectory in trajectories.items():
            draw.draw_profile(axes, trajectory["t"], trajectory[key], label=name)
        axes.set_ylabel(label)
        axes.set_xlabel("t [s]")
        axes.grid(alpha=0.3)
    figure.axes[0].legend(fontsize=7)
    figure.suptitle(title)
    return _save(figure, path)


def plot_method_comparison(path: Path, *, title: str, floor: dict, trajectories: dict[str, dict], statuses: dict[str, str]) -> Path:
    """The methods' paths on the floor, and their speed and steering against time (Fig. 11).

    A method whose status is not ``optimal`` is drawn dashed: its last iterate, not a solution.
    """
    figure = Figure(figsize=(13, 4.2), layout="constrained")
    axes = figure.add_subplot(1, 3, 1)
    _draw_floor(axes, floor)
    vehicle = VehicleProfile.model_validate(floor["vehicle"])

    def label(method: str, trajectory: dict) -> str:
        status = statuses.get(method, "optimal")
        outcome = f"t_f = {trajectory['t'][-1]:.2f} s" if status == "optimal" else f"{status}, last iterate"
        return f"{METHOD_LABELS.get(method, method)} ({outcome})"

    for method, trajectory in trajectories.items():
        draw.draw_trajectory(
            axes, trajectory, vehicle, colour=METHOD_COLOURS.get(method, "k"), label=label(method, trajectory), footprints=4
        )
    axes.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2, frameon=False)  # below: inside, it hid the GVD
    for column, (key, name) in enumerate((("v", "v [m/s]"), ("phi", "φ [rad]")), start=2):
        axes = figure.add_subplot(1, 3, column)
        for method, trajectory in trajectories.items():
            style = "-" if statuses.get(method, "optimal") == "optimal" else "--"
            axes.plot(trajectory["t"], trajectory[key], style, color=METHOD_COLOURS.get(method, "k"), label=label(method, trajectory))
        axes.set_xlabel("t [s]")
        axes.set_ylabel(name)
        axes.grid(alpha=0.3)
        axes.legend(fontsize=7)
    figure.suptitle(title)
    return _save(figure, path)

"""PNG figures of the paper's Sec. IV from plain benchmark data (issue 5, item 6).

* :func:`plot_floors`: per scenario, each driven floor with its obstacles (raw and inflated), the
  GVD, the chosen plan's GVD path and the optimised trajectory with a few footprints (the
  paper's Figs. 7-8: left, middle and right columns in one panel per floor);
* :func:`plot_pareto`: length against openness of every exit plan, Pareto front and choice
  (Table II as a plot);
* :func:`plot_profiles`: states and controls against time (Figs. 9-10);
* :func:`plot_method_comparison`: the three methods on one floor (Fig. 11).

The paper's figures are blank in its source, so these are what it describes, not copies. Uses
matplotlib's object API with the Agg canvas (no pyplot, no global backend switch). Inputs are
plain dicts and lists as written to ``paper.json``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Polygon as PolygonPatch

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
    x_min, y_min, x_max, y_max = floor["bounds"]
    for part in floor["inflated_parts"]:
        axes.add_patch(PolygonPatch(part, closed=True, facecolor="0.9", edgecolor="0.75", linewidth=0.5))
    for part in floor["raw_parts"]:
        axes.add_patch(PolygonPatch(part, closed=True, facecolor="0.35", edgecolor="0.2", linewidth=0.5))
    positions = np.asarray(floor.get("gvd_positions") or np.zeros((0, 2)), dtype=float)
    for first, second in floor.get("gvd_edges") or []:
        axes.plot(*positions[[first, second]].T, color="tab:orange", linewidth=0.4, alpha=0.6)
    axes.set_xlim(x_min, x_max)
    axes.set_ylim(y_min, y_max)
    axes.set_aspect("equal")
    axes.set_xlabel("x [m]")
    axes.set_ylabel("y [m]")


def _draw_trajectory(axes, trajectory: dict, vehicle: VehicleProfile, colour: str, label: str, footprints: int = 8) -> None:
    axes.plot(trajectory["x"], trajectory["y"], color=colour, linewidth=1.4, label=label)
    count = len(trajectory["x"])
    for index in np.linspace(0, count - 1, footprints).astype(int):
        corners = vehicle.footprint_corners(trajectory["x"][index], trajectory["y"][index], trajectory["theta"][index])
        axes.add_patch(PolygonPatch(corners, closed=True, fill=False, edgecolor=colour, linewidth=0.6))


def plot_floors(path: Path, *, title: str, floors: list[dict]) -> Path:
    """One panel per floor: obstacles, GVD, the chosen GVD path (purple) and the trajectory."""
    figure = Figure(figsize=(5.2 * len(floors), 4.2))
    for column, floor in enumerate(floors, start=1):
        axes = figure.add_subplot(1, len(floors), column)
        _draw_floor(axes, floor)
        leg = np.asarray(floor["leg_path"], dtype=float)
        axes.plot(leg[:, 0], leg[:, 1], color="purple", linewidth=2.0, alpha=0.6, label="GVD path")
        if floor.get("trajectory"):
            _draw_trajectory(axes, floor["trajectory"], VehicleProfile.model_validate(floor["vehicle"]), "tab:blue", "trajectory")
        axes.plot(leg[0, 0], leg[0, 1], "go", markersize=5)
        axes.plot(leg[-1, 0], leg[-1, 1], "r^", markersize=6)
        status = floor.get("status", "")
        j_star = floor.get("j_star")
        axes.set_title(f"level {floor['level']}: {status}" + (f", J* = {j_star:.2f} s" if j_star is not None else ""))
        axes.legend(loc="upper right", fontsize=7)
    figure.suptitle(title)
    return _save(figure, path)


def plot_pareto(path: Path, *, options_by_scenario: dict[str, list[dict]]) -> Path:
    """Length against openness of every plan; the Pareto front joined, the chosen plan ringed."""
    figure = Figure(figsize=(5.5 * len(options_by_scenario), 4.2))
    for column, (scenario, options) in enumerate(options_by_scenario.items(), start=1):
        axes = figure.add_subplot(1, len(options_by_scenario), column)
        lengths = np.array([option["length_m"] for option in options])
        openness = np.array([option["openness"] for option in options])
        on_front = np.array([option["pareto_optimal"] for option in options])
        axes.scatter(lengths[~on_front], openness[~on_front], color="0.6", label="dominated")
        order = np.argsort(lengths[on_front])
        axes.plot(lengths[on_front][order], openness[on_front][order], "o-", color="tab:blue", label="Pareto front")
        for option in options:
            axes.annotate(
                f"{option['case']} ({', '.join(e.replace('exit-', '') for e in option['exits'])})",
                (option["length_m"], option["openness"]),
                fontsize=7,
                xytext=(3, 3),
                textcoords="offset points",
            )
            if option["chosen"]:
                axes.plot(option["length_m"], option["openness"], "o", markersize=14, fillstyle="none", color="tab:red", label="chosen")
        axes.set_xlabel("length L [m]")
        axes.set_ylabel("openness P_O")
        axes.set_title(scenario)
        axes.legend(fontsize=7)
    return _save(figure, path)


def plot_profiles(path: Path, *, title: str, trajectories: dict[str, dict]) -> Path:
    """States and controls against time, one line per labelled trajectory (Figs. 9-10)."""
    figure = Figure(figsize=(10, 8))
    for row, (key, label) in enumerate(PROFILE_ROWS, start=1):
        axes = figure.add_subplot(3, 2, row)
        for name, trajectory in trajectories.items():
            t = np.asarray(trajectory["t"])
            values = np.asarray(trajectory[key])
            if len(values) == len(t) - 1:  # controls are held over each interval
                axes.step(t, np.append(values, values[-1]), where="post", label=name, linewidth=1.0)
            else:
                axes.plot(t, values, label=name, linewidth=1.0)
        axes.set_ylabel(label)
        axes.set_xlabel("t [s]")
        axes.grid(alpha=0.3)
    figure.axes[0].legend(fontsize=7)
    figure.suptitle(title)
    figure.tight_layout()
    return _save(figure, path)


def plot_method_comparison(path: Path, *, title: str, floor: dict, trajectories: dict[str, dict], statuses: dict[str, str]) -> Path:
    """The methods' paths on the floor, and their speed and steering against time (Fig. 11).

    A method whose status is not ``optimal`` is drawn dashed: its last iterate, not a solution.
    """
    figure = Figure(figsize=(13, 4.2))
    axes = figure.add_subplot(1, 3, 1)
    _draw_floor(axes, floor)
    vehicle = VehicleProfile.model_validate(floor["vehicle"])

    def label(method: str, trajectory: dict) -> str:
        status = statuses.get(method, "optimal")
        outcome = f"t_f = {trajectory['t'][-1]:.2f} s" if status == "optimal" else f"{status}, last iterate"
        return f"{METHOD_LABELS.get(method, method)} ({outcome})"

    for method, trajectory in trajectories.items():
        _draw_trajectory(axes, trajectory, vehicle, METHOD_COLOURS.get(method, "k"), label(method, trajectory), footprints=4)
    axes.legend(fontsize=7)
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

"""Variable and constraint bounds of the OCP: boundary conditions, state and control limits, the floor.

* Boundary conditions (paper, Eq. 2) as variable bounds: rest (``v = a = 0``) at both ends, ``phi``
  the start's steering angle at the start and 0 at the goal, a heading fixed only where the pose
  gives one. Departure: the paper fixes ``phi = 0`` at the start; a perturbed start may carry one.
* State and control bounds (Eqs. 3-4), ``t_f`` in ``[t_f_min, t_f_max]`` (the caller sizes
  ``t_f_max`` so that no step can jump the thinnest obstacle and one RK4 step stays accurate);
  in the full model also the speed's middle Bernstein coefficient per interval (the speed is
  quadratic between nodes, so bounding the nodes alone let it pass its bounds in between).
* The floor: the rear axle inside the floor's bounds, the footprint centre inside the free box
  (the floor shrunk by the inflation radius) and ``margin_m`` inside it between the two ends.
* Departure, near a fixed end pose within ``margin_m`` of a wall or part (a docked start): the check
  points of a short window after it need come no nearer than the pose is (:func:`end_windows`,
  :func:`_centre_box_bounds`, :func:`end_allowance`), since from rest the vehicle cannot gain the
  margin in one step, and the problem was infeasible on every grid without it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from planner_core.trajectory.ocp.obstacles import obstacle_values
from planner_core.trajectory.ocp.problem import OcpInstance, OcpStructure

if TYPE_CHECKING:
    from planner_core.trajectory.ocp.nlp import _CompiledNlp


# Near a fixed end pose whose footprint centre is within margin_m of a wall or part, the check points
# within this many times the time needed from rest to move margin_m need come no nearer to it than
# the pose is (end_windows).
END_RELAX_FACTOR = 4.0


def _variable_bounds(structure: OcpStructure, instance: OcpInstance) -> tuple[np.ndarray, np.ndarray]:
    """lbx and ubx: the state and control bounds (Eqs. 3-4) on every node, the end poses (Eq. 2) fixed, t_f in its range."""
    n = structure.n_intervals
    vehicle = instance.vehicle
    x_min, y_min, x_max, y_max = instance.bounds
    limits = {
        "x": (x_min, x_max),
        "y": (y_min, y_max),
        "v": (vehicle.v_min_m_s, vehicle.v_max_m_s),
        "a": (-vehicle.a_max_m_s2, vehicle.a_max_m_s2),
        "theta": (-np.inf, np.inf),
        "phi": (-vehicle.phi_max_rad, vehicle.phi_max_rad),
        "jerk": (-vehicle.jerk_max_m_s3, vehicle.jerk_max_m_s3),
        "omega": (-vehicle.omega_max_rad_s, vehicle.omega_max_rad_s),
    }
    start = {"x": instance.start_xy[0], "y": instance.start_xy[1], "v": 0.0, "a": 0.0, "phi": instance.start_phi_rad}
    goal = {"x": instance.goal_xy[0], "y": instance.goal_xy[1], "v": 0.0, "a": 0.0, "phi": 0.0}
    if instance.start_heading_rad is not None:
        start["theta"] = instance.start_heading_rad
    if instance.goal_heading_rad is not None:
        goal["theta"] = instance.goal_heading_rad
    state_lower = np.empty((len(structure.state_names), n + 1))
    state_upper = np.empty_like(state_lower)
    for row, name in enumerate(structure.state_names):
        state_lower[row, :], state_upper[row, :] = limits[name]
        for node, fixed in ((0, start), (n, goal)):
            if name in fixed:
                state_lower[row, node] = state_upper[row, node] = fixed[name]
    control_lower = np.empty((len(structure.control_names), n))
    control_upper = np.empty_like(control_lower)
    for row, name in enumerate(structure.control_names):
        control_lower[row, :], control_upper[row, :] = limits[name]
    lower = np.concatenate([state_lower.ravel(order="F"), control_lower.ravel(order="F"), [instance.t_f_min_s]])
    upper = np.concatenate([state_upper.ravel(order="F"), control_upper.ravel(order="F"), [instance.t_f_max_s]])
    return lower, upper


def _end_centres(instance: OcpInstance) -> tuple[np.ndarray | None, np.ndarray | None]:
    """The footprint centres of the fixed start and goal poses; None for a pose whose heading is free."""
    vehicle = instance.vehicle
    return tuple(
        None if heading_rad is None else np.array(vehicle.footprint_centre(x, y, heading_rad))
        for (x, y), heading_rad in ((instance.start_xy, instance.start_heading_rad), (instance.goal_xy, instance.goal_heading_rad))
    )


def end_windows(n: int, t_f_s: float, instance: OcpInstance) -> tuple[np.ndarray, np.ndarray]:
    """Masks of the check points (the nodes, then the chord midpoints) that may keep a docked
    start's, and goal's, deficit: those within ``END_RELAX_FACTOR`` times the time the vehicle needs
    from rest to move ``margin_m`` under its jerk limit, timed at ``t_f_s`` (the warm start's).
    Sized in time, not intervals: a window of 5 intervals made IPOPT stretch t_f until they lasted
    that long (a 0.5 m reverse took 7.1 s instead of 3.4 s)."""
    window_s = END_RELAX_FACTOR * (6.0 * instance.margin_m / instance.vehicle.jerk_max_m_s3) ** (1.0 / 3.0)
    dt_s = max(t_f_s, 1e-9) / n
    times_s = np.concatenate([np.arange(n + 1), np.arange(n) + 0.5]) * dt_s
    return times_s <= window_s, n * dt_s - times_s <= window_s


def _centre_box_bounds(instance: OcpInstance, n: int, t_f_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Bounds of the node centres, (x, y) per node: the free box, shrunk by ``margin_m`` between the ends.

    The margin keeps the footprint on the floor between nodes, where the path bulges beyond the
    chord (by up to about 2.5 cm at the smallest turning radius and dt = 0.6 s; a Monte Carlo start
    left the floor by 1 mm without it); the two fixed end poses need only the free box itself.
    Near an end whose centre lies within the margin of a wall, the nodes of a short window
    (:func:`end_windows`) need come no nearer to it than the pose is: from rest the vehicle
    cannot gain the margin in one step.
    """
    fx_min, fy_min, fx_max, fy_max = instance.free_box
    lower = np.tile([fx_min + instance.margin_m, fy_min + instance.margin_m], (n + 1, 1))
    upper = np.tile([fx_max - instance.margin_m, fy_max - instance.margin_m], (n + 1, 1))
    for centre, window in zip(_end_centres(instance), end_windows(n, t_f_s, instance)):
        if centre is not None:
            nodes = window[: n + 1]
            lower[nodes] = np.minimum(lower[nodes], centre)
            upper[nodes] = np.maximum(upper[nodes], centre)
    lower[[0, -1]], upper[[0, -1]] = (fx_min, fy_min), (fx_max, fy_max)
    return lower.ravel(), upper.ravel()


def end_allowance(structure: OcpStructure, instance: OcpInstance, rows: np.ndarray, t_f_s: float) -> np.ndarray:
    """The least obstacle value allowed per check point and part, shape (points, parts): 0, except
    near a fixed end whose footprint centre is within ``margin_m`` of a part.

    There the end's own check point (a constant) and the points of a short window after it
    (:func:`end_windows`) need come no nearer to that part than the pose is: from rest the
    vehicle cannot gain the margin in one step, and a start docked 5 mm from an obstacle was
    infeasible on every grid. The margin no longer covers the footprint's sweep between those
    points: turning there, a corner may touch the raw obstacle, and the verifier, which still
    checks the true footprint against the raw obstacles, then refuses the answer (an ``error``;
    1 of 100 random starts docked round a 12-gon pillar).
    """
    n = structure.n_intervals
    allowance = np.zeros((2 * n + 1, len(rows)))
    if len(rows) == 0:
        return allowance
    for centre, window in zip(_end_centres(instance), end_windows(n, t_f_s, instance)):
        if centre is not None:
            deficit = np.minimum(obstacle_values(structure, instance, rows, centre[:, None])[0], 0.0)
            allowance[window] = np.minimum(allowance[window], deficit)
    return allowance


def _constraint_bounds(
    compiled: _CompiledNlp, instance: OcpInstance, obstacle_lower: np.ndarray, t_f_s: float
) -> tuple[np.ndarray, np.ndarray]:
    """lbg and ubg: defects equal zero, centres inside the (shrunk) free box, speed control points
    within the speed bounds, obstacle values >= ``obstacle_lower`` (0 but near a tight end)."""
    box_lower, box_upper = _centre_box_bounds(instance, compiled.structure.n_intervals, t_f_s)
    vehicle = instance.vehicle
    lbg = np.concatenate([np.zeros(compiled.g_defects), box_lower, np.full(compiled.g_speeds, vehicle.v_min_m_s), obstacle_lower])
    ubg = np.concatenate(
        [np.zeros(compiled.g_defects), box_upper, np.full(compiled.g_speeds, vehicle.v_max_m_s), np.full(compiled.g_obstacles, np.inf)]
    )
    return lbg, ubg

"""One interval of the transcribed OCP (paper, Eq. 8) and its symbolic derivatives.

Transcription: ``N`` intervals of equal length ``dt = t_f / N`` with free ``t_f``, controls held
over each interval, RK4 multiple shooting (one step per interval; the step defects are equality
constraints) on the full bicycle model (stage 2, Eq. 1) or the simplified stage-1 model of
:mod:`planner_core.trajectory.dynamics`. The NLP (:mod:`.nlp`) is assembled from these blocks.

Objectives: stage 2 ``t_f`` (Eq. 8); stage 1 ``integral sqrt(v^2 + eps_v^2) dt + w_time * t_f``,
the paper's ``integral |v| dt`` smoothed. Departures, and why: the time term, because with a
steering-rate bound the path length alone does not determine ``t_f`` (a slower vehicle turns
tighter); and in both stages ``w_reg / N * sum((u_1 / u_1max)^2 + (u_2 / u_2max)^2)``, since the
minimum-time problem leaves the controls undetermined on arcs where no bound is active.

The Lagrangian Hessian block leaves out the obstacle rows (an approximation; gradient and
Jacobian stay exact, so an answer is a KKT point of the same problem): with their multipliers
they add negative curvature, and IPOPT regularised and refactorised far more often with them
(docs/benchmarks.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from planner_core.trajectory.dynamics import full_rhs_casadi, rk4_step_casadi, simple_rhs_casadi
from planner_core.trajectory.ocp.boxes import BOX_WIDTH
from planner_core.trajectory.ocp.obstacles import _SX_OPTIONS, _obstacle_function, _obstacle_width
from planner_core.trajectory.ocp.problem import OcpInstance, OcpStructure

_GLOBAL_PARAMETERS = (
    "wheelbase_m",
    "center_offset_m",
    "w_reg",
    "w_time",
    "eps_v",
    "eps_area",
    "kappa",
    "u1_max",
    "u2_max",
    "rear_m",
    "front_m",
    "half_width_m",
)
# The rectangle model's rows per node and box, as (corner, side); corners 0-3: rear right, front right, front
# left, rear left; sides 0-3: u_max, u_min, w_max, w_min (Box.half_planes). By default every corner against
# every side. With OcpStructure.reaching_rows (stage 2), each side against the two corners that reach it first
# while the body's heading is within a quarter turn of the box's frame (ocp.boxes.heading_ranges): the front
# corners against u_max, the rear ones against u_min, the left ones against w_max, the right ones against
# w_min. All sixteen made each IPOPT iteration 1.35-1.45x as slow on the paper's and the hospital's floors.
ALL_CORNER_SIDES = tuple((corner, side) for corner in range(4) for side in range(4))
REACHING_CORNER_SIDES = ((1, 0), (2, 0), (0, 1), (3, 1), (2, 2), (3, 2), (0, 3), (1, 3))


def box_corner_sides(structure: OcpStructure) -> tuple[tuple[int, int], ...]:
    """The (corner, side) pairs of a node's box rows for this structure."""
    return REACHING_CORNER_SIDES if structure.reaching_rows else ALL_CORNER_SIDES


def box_rows_per_node(structure: OcpStructure) -> int:
    """How many box rows constrain each node in each of its boxes."""
    return len(box_corner_sides(structure))


@dataclass(frozen=True)
class _Pieces:
    """The per-interval SX functions that the NLP and its derivatives are all made of."""

    step: ca.Function  # (x, u, dt, wheelbase) -> RK4 step
    centre: ca.Function  # (x, center_offset) -> footprint centre
    cost: ca.Function  # (x_k, u_k, x_k+1, t_f, p_global) -> the objective's share of interval k
    obstacle: ca.Function  # (point, part data, eps_area, kappa) -> clear when >= 0
    speed: ca.Function  # (x, dt) -> the speed control point(s) of the interval from x (none in stage 1)
    box_rows: ca.Function  # (x, box data, p_global) -> the body's corners inside the box when all >= 0


def _global_symbols() -> tuple[ca.SX, dict[str, ca.SX]]:
    """The ``_GLOBAL_PARAMETERS`` as one SX vector, and its entries by name."""
    global_sym = ca.SX.sym("p_global", len(_GLOBAL_PARAMETERS))
    return global_sym, {name: global_sym[i] for i, name in enumerate(_GLOBAL_PARAMETERS)}


def _pieces(structure: OcpStructure) -> _Pieces:
    """The SX functions of one interval for this structure: RK4 step, centre, cost share, obstacle and speed rows."""
    n = structure.n_intervals
    nx, nu = len(structure.state_names), len(structure.control_names)
    x0, u, x1 = ca.SX.sym("x0", nx), ca.SX.sym("u", nu), ca.SX.sym("x1", nx)
    t_f, dt, wheelbase, offset = ca.SX.sym("tf"), ca.SX.sym("dt"), ca.SX.sym("L"), ca.SX.sym("d")
    global_sym, global_p = _global_symbols()
    rhs = full_rhs_casadi if structure.stage == "full" else simple_rhs_casadi
    step = ca.Function("rk4", [x0, u, dt, wheelbase], [rk4_step_casadi(rhs, x0, u, dt, wheelbase)], _SX_OPTIONS)
    theta = x0[structure.state_names.index("theta")]
    centre = ca.Function("centre", [x0, offset], [ca.vertcat(x0[0] + offset * ca.cos(theta), x0[1] + offset * ca.sin(theta))])
    cost = global_p["w_reg"] / n * ((u[0] / global_p["u1_max"]) ** 2 + (u[1] / global_p["u2_max"]) ** 2)
    if structure.stage == "full":
        cost += t_f / n
    else:
        # Trapezoidal integral of the smoothed |v|, plus the time term.
        v_index = structure.state_names.index("v")
        speeds = [ca.sqrt(x[v_index] ** 2 + global_p["eps_v"] ** 2) for x in (x0, x1)]
        cost += t_f / n * 0.5 * (speeds[0] + speeds[1]) + global_p["w_time"] * t_f / n
    box = ca.SX.sym("box", BOX_WIDTH)
    corners = []
    cos_h, sin_h = ca.cos(theta), ca.sin(theta)
    for u_local, w_sign in (("rear_m", -1), ("front_m", -1), ("front_m", 1), ("rear_m", 1)):
        u_m, w_m = global_p[u_local], w_sign * global_p["half_width_m"]
        corners.append((x0[0] + cos_h * u_m - sin_h * w_m, x0[1] + sin_h * u_m + cos_h * w_m))
    # Side j holds n_j . p <= b_j: the rows are b_j - n_j . corner for the corners that can reach it.
    rows = [box[3 * j + 2] - box[3 * j] * corners[c][0] - box[3 * j + 1] * corners[c][1] for c, j in box_corner_sides(structure)]
    return _Pieces(
        step=step,
        centre=centre,
        cost=ca.Function("cost", [x0, u, x1, t_f, global_sym], [cost], _SX_OPTIONS),
        obstacle=_obstacle_function(structure),
        speed=ca.Function("speed", [x0, dt], [_speed_control_point(structure, x0, dt)], _SX_OPTIONS),
        box_rows=ca.Function("box_rows", [x0, box, global_sym], [ca.vertcat(*rows)], _SX_OPTIONS),
    )


def _speed_rows_per_interval(structure: OcpStructure) -> int:
    """1 for the full model, whose speed is quadratic between nodes; 0 for stage 1's (linear)."""
    return 1 if structure.stage == "full" else 0


def _speed_control_point(structure: OcpStructure, x0: ca.SX, dt: ca.SX) -> ca.SX:
    """The middle Bernstein coefficient of the interval's speed, ``v + a dt / 2`` (full model only).

    With the jerk held, ``v`` is a quadratic over the interval, and a quadratic stays within the
    hull of its Bernstein coefficients ``v_k``, ``v_k + a_k dt / 2`` and ``v_k+1``. The nodes bound
    the outer two; bounding this one too keeps ``v`` within its bounds everywhere between them,
    not only at the nodes (where it passed v_max by up to ``jerk_max dt^2 / 8``, 2 % on Scenario 2).
    """
    if not _speed_rows_per_interval(structure):
        return ca.SX(0, 1)
    names = structure.state_names
    return x0[names.index("v")] + 0.5 * dt * x0[names.index("a")]


@dataclass(frozen=True)
class _Blocks:
    """Symbolic derivatives of one interval's terms, and where their entries go in the whole NLP's.

    Interval ``k`` owns the variables ``z = (x_k, u_k, x_k+1, t_f)`` and the constraints
    ``(defect k, centre of node k, speed control point k (full model), collision rows)``, the
    collision rows being the obstacles of node k and of midpoint k (disc model) or the corners of
    nodes k and k+1 in box k (rectangle model); node N's centre (and obstacles) form a last,
    smaller block in ``x_N``. Each block function returns the
    structural nonzeros of its derivative, the gradient and Jacobian blocks after the values they
    differentiate (cost, constraints); ``local[name]`` holds the nonzeros' (rows, columns) in the block.
    """

    cost_gradient: ca.Function
    constraint_jacobian: ca.Function
    final_jacobian: ca.Function
    lagrangian_hessian: ca.Function
    final_hessian: ca.Function
    local: dict


def collision_rows_per_interval(structure: OcpStructure) -> int:
    """The collision rows interval k owns: its node's and chord midpoint's slots (disc), or the corners of both its nodes in its box (rectangle)."""
    return 2 * box_rows_per_node(structure) if structure.rectangle else 2 * structure.n_slots


def _blocks(structure: OcpStructure, pieces: _Pieces) -> _Blocks:
    """The interval's (and node N's) values and derivatives as SX functions of their own variables; see :class:`_Blocks`."""
    n, k_slots = structure.n_intervals, structure.n_slots
    nx, nu, width = len(structure.state_names), len(structure.control_names), _obstacle_width(structure)
    x0, u, x1, t_f = ca.SX.sym("x0", nx), ca.SX.sym("u", nu), ca.SX.sym("x1", nx), ca.SX.sym("tf")
    n_speed = _speed_rows_per_interval(structure)
    sigma, lam_defect, mu, lam_speed = ca.SX.sym("sigma"), ca.SX.sym("lam_defect", nx), ca.SX.sym("mu", 2), ca.SX.sym("lam_speed", n_speed)
    global_sym, global_p = _global_symbols()

    def obstacles(point: ca.SX, data: ca.SX) -> ca.SX:
        """The point's obstacle value against each of its slots' parts."""
        values = [
            pieces.obstacle(point, data[s * width : (s + 1) * width], global_p["eps_area"], global_p["kappa"]) for s in range(k_slots)
        ]
        return ca.vertcat(*values) if values else ca.SX(0, 1)

    c0, c1 = pieces.centre(x0, global_p["center_offset_m"]), pieces.centre(x1, global_p["center_offset_m"])
    if structure.rectangle:
        data_box = ca.SX.sym("data_box", BOX_WIDTH)
        collision_data, final_data = [data_box], []
        collision = ca.vertcat(pieces.box_rows(x0, data_box, global_sym), pieces.box_rows(x1, data_box, global_sym))
        final_collision = ca.SX(0, 1)
    else:
        data_node, data_mid = ca.SX.sym("data_node", width * k_slots), ca.SX.sym("data_mid", width * k_slots)
        collision_data, final_data = [data_node, data_mid], [data_node]
        collision = ca.vertcat(obstacles(c0, data_node), obstacles(0.5 * (c0 + c1), data_mid))
        final_collision = obstacles(c0, data_node)
    z = ca.vertcat(x0, u, x1, t_f)
    cost = pieces.cost(x0, u, x1, t_f, global_sym)
    constraints = ca.vertcat(x1 - pieces.step(x0, u, t_f / n, global_p["wheelbase_m"]), c0, pieces.speed(x0, t_f / n), collision)
    final_constraints = ca.vertcat(c0, final_collision)
    # The disc model's obstacle rows are left out of the Lagrangian's Hessian (see the module
    # docstring); the rectangle model's box rows are in it.
    lagrangian = sigma * cost + ca.dot(ca.vertcat(lam_defect, mu, lam_speed), constraints[: nx + 2 + n_speed])
    hessian_inputs = []
    if structure.rectangle:
        lam_box = ca.SX.sym("lam_box", 2 * box_rows_per_node(structure))
        lagrangian += ca.dot(lam_box, collision)
        hessian_inputs = [lam_box, data_box]
    final_lagrangian = ca.dot(mu, c0)
    derivatives = {
        "cost_gradient": ca.gradient(cost, z),
        "constraint_jacobian": ca.jacobian(constraints, z),
        "final_jacobian": ca.jacobian(final_constraints, x0),
        "lagrangian_hessian": ca.triu(ca.hessian(lagrangian, z)[0]),
        "final_hessian": ca.triu(ca.hessian(final_lagrangian, x0)[0]),
    }
    inputs = {
        "cost_gradient": [x0, u, x1, t_f, global_sym],
        "constraint_jacobian": [x0, u, x1, t_f, *collision_data, global_sym],
        "final_jacobian": [x0, *final_data, global_sym],
        "lagrangian_hessian": [x0, u, x1, t_f, sigma, lam_defect, mu, lam_speed, *hessian_inputs, global_sym],
        "final_hessian": [x0, mu, global_sym],
    }
    # The gradient and Jacobian blocks return the values they differentiate first: IPOPT asks
    # for both at once, and computed together they share their subexpressions.
    values = {"cost_gradient": cost, "constraint_jacobian": constraints, "final_jacobian": final_constraints}
    functions, local = {}, {}
    for name, derivative in derivatives.items():
        derivative = ca.SX(derivative)
        local[name] = derivative.sparsity().get_triplet()
        outputs = [ca.vertcat(*derivative.nonzeros()) if derivative.nnz() else ca.SX(0, 1)]
        if name in values:
            outputs.insert(0, values[name])
        functions[name] = ca.Function(name, inputs[name], outputs, _SX_OPTIONS)
    return _Blocks(local=local, **functions)


def _global_parameters(structure: OcpStructure, instance: OcpInstance) -> np.ndarray:
    """The values of ``_GLOBAL_PARAMETERS`` for this instance (the controls' scales depend on the stage)."""
    vehicle = instance.vehicle
    u_max = (vehicle.jerk_max_m_s3, vehicle.omega_max_rad_s) if structure.stage == "full" else (vehicle.a_max_m_s2, vehicle.omega_max_rad_s)
    values = {
        "wheelbase_m": vehicle.wheelbase_m,
        "center_offset_m": vehicle.center_offset_m,
        "w_reg": instance.w_reg,
        "w_time": instance.w_time,
        "eps_v": instance.eps_v_m_s,
        "eps_area": instance.eps_area,
        "kappa": instance.kappa_per_m,
        "u1_max": u_max[0],
        "u2_max": u_max[1],
        "rear_m": -vehicle.rear_overhang_m,
        "front_m": vehicle.wheelbase_m + vehicle.front_overhang_m,
        "half_width_m": 0.5 * vehicle.width_m,
    }
    return np.array([values[name] for name in _GLOBAL_PARAMETERS], dtype=float)

"""The per-floor optimal control problem (paper, Eq. 8) transcribed for IPOPT with CasADi.

Transcription: ``N`` intervals of equal length ``dt = t_f / N`` with free ``t_f``; controls held
constant over each interval; RK4 multiple shooting (one RK4 step per interval, the nodes' states
are decision variables and the step defects are equality constraints). Two models share the
machinery: the full bicycle model (stage 2, Eq. 1) and the simplified stage-1 model of
:mod:`planner_core.dynamics`.

Constraints:
* boundary conditions (Eq. 2) as variable bounds: rest (``v = a = 0``) at both ends, ``phi`` the
  start's steering angle at the start (the paper fixes 0; a perturbed start may carry one) and 0
  at the goal; a heading is fixed only when the pose gives one;
* state and control bounds (Eqs. 3-4); in the full model also the speed's middle Bernstein
  coefficient ``v + a dt / 2`` per interval (:func:`_speed_control_point`), so that the speed,
  quadratic between nodes, never passes its bounds there; the rear axle inside the floor, and
  the footprint centre ``(x + d cos(theta), y + d sin(theta))`` inside the free box (the floor
  shrunk by the inflation radius), and ``margin_m`` inside it between the two fixed ends, as
  from obstacles; near a fixed end whose centre is within the margin of a wall or part, the
  points of a short window need come no nearer than the pose is (:func:`end_allowance`,
  :func:`_centre_box_bounds`);
* obstacles for the footprint centre against the inflated convex parts, at every node and at the
  chord midpoint of every interval (nodes alone let the chord cut corners: 2 cm at N = 100 and
  7 cm at N = 50 in the feasibility study). Each of these check points is constrained against
  its ``n_slots`` nearest parts only (nearest at the warm start; the part data are per-point
  parameters), not against every part near the path: a point is only ever near a few parts, so
  this cuts the constraints (and the IPOPT iteration's linear algebra) 2-4x on the benchmark
  floors, and the NLP no longer depends on the floor's obstacle count, so floors share it. A
  solve whose answer meets a part outside a point's slots is repeated with the slots refilled
  (:func:`solve_ocp`), and the verifier still checks every raw obstacle. Two models:
  - ``"area"``, the paper's triangle-area condition (Eqs. 6/20) with each triangle's area
    divided by its base (the obstacle edge): ``sum_i (|h_i| - h_i) >= margin_m``, ``h_i = S_i / l_i``
    the signed half height of the point over edge ``i`` (positive inside). Inside a convex part
    every ``h_i >= 0`` and the sum is 0; outside, it is the sum of the distances beyond the
    violated edges, so ``margin_m`` is the distance beyond an edge for every convex part (near a
    vertex of interior angle ``a`` two edges share it: the clearance there is
    ``margin_m / (2 sin(a / 2))``, 0.71 of it at a rectangle's corner). Departures, and why:
    with raw areas the excess of a point at distance ``h`` outside edge ``e`` is ``l_e * h``, so a
    margin in area units means a different distance at every edge (scaled by the longest edge it
    cost 9 cm at the short end of a thin wall and closed narrow gaps); per unit base the excess is
    ``h`` itself. The linear ``sum_i h_i`` is subtracted explicitly: it is constant only for
    centrally symmetric parts (rectangles: ``(width + height) / 2``), and the earlier threshold at
    its largest value, a vertex, kept a point 0.35 m away from a right triangle and 1.2 m from a
    thin one. ``|.|`` is smoothed as ``sqrt(.^2 + eps^2)`` so IPOPT sees a differentiable
    function; that over-estimates each term by at most ``eps``, and the right-hand side adds
    ``V * eps``, keeping the condition conservative.
  - ``"lse"``, a smooth maximum of the half-plane distances ``n_i . p - b_i``,
    ``logsumexp(kappa * s) / kappa >= margin_m + log(V) / kappa``; the log term makes it
    conservative as well (log-sum-exp exceeds the max by at most ``log(V) / kappa``).
* ``t_f`` in ``[t_f_min, t_f_max]``; the caller sizes ``t_f_max`` so that no step is longer than
  1.5 times the thinnest constrained obstacle (with the midpoint checks no wall can be jumped)
  and no interval longer than ``dt_max_s`` (one RK4 step stays accurate to 1e-3). Inflated parts
  are not clipped to the floor, so an obstacle touching a wall already extends past it.

Objectives: stage 2 ``t_f`` (Eq. 8); stage 1 ``integral sqrt(v^2 + eps_v^2) dt + w_time * t_f``
(the paper's ``integral |v| dt``, smoothed; departure: the time term, because the path length
alone does not determine ``t_f`` with a steering-rate bound: a slower vehicle turns tighter. With
the default weight 10 m/s stage 1 is nearly time-optimal, which gave stage 2 the best starts in
docs/benchmarks.md). Both add ``w_reg / N * sum((u_1 / u_1max)^2 + (u_2 / u_2max)^2)``: the minimum-time
problem leaves the controls undetermined on arcs where a bound is not active.

Speed by construction: each NLP is built once per :class:`OcpStructure` (stage, N, obstacle
slots per check point, vertices per obstacle, model) and cached in-process with its IPOPT
instances (one per option set), the ``NLP_CACHE_SIZE`` most recently used; poses, limits and
obstacles are parameters or bounds of the call. The NLP is assembled from small SX functions of
one interval, and IPOPT gets its objective gradient, constraint Jacobian and Lagrangian Hessian
(``grad_f``, ``jac_g``, ``hess_lag``) assembled from each interval's symbolic derivative
(:class:`_Blocks`) rather than derived by CasADi from the whole NLP (building stage 2 at N = 100
took 0.73 s that way); tests check the three against CasADi's own. Up to
``SX_ASSEMBLY_MAX_INTERVALS`` intervals (and ``SX_ASSEMBLY_MAX_SLOTS`` obstacle slots) the blocks
are inlined into one SX graph per function: 0.22-0.38 s to build at N = 70-100, and 12 % fewer
instructions per solve than MX graphs calling the blocks mapped over the intervals, which larger
NLPs use (0.03-0.13 s to build).
The Hessian is an approximation: it leaves out the obstacle rows. Both obstacle functions
are convex in the check point, so with their (at convergence non-positive) multipliers they add
negative curvature in the point's coordinates; the centre map ``(x + d cos(theta), y + d
sin(theta))`` adds a heading term of either sign. With those rows IPOPT regularised and
refactorised the KKT system on about a third of the iterations, without them on 6 %; the 30
solves of the tuning set took 13 % fewer iterations and 29 % less CPU time, with the same or a
better J* on the six nominal floors (docs/benchmarks.md). The gradient and the Jacobian stay
exact, so an answer is a KKT point of the same problem; only the steps towards it change. Each
triangle's half height is written as ``c0 + c1 x + c2 y`` with coefficients precomputed per
obstacle. IPOPT runs the monotone barrier strategy, which needed fewer iterations from warm
starts.
"""

from __future__ import annotations

import functools
import logging
import math
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass, field, replace

import casadi as ca
import numpy as np

from planner_core.dynamics import (
    FULL_CONTROLS,
    FULL_STATES,
    SIMPLE_CONTROLS,
    SIMPLE_STATES,
    full_rhs_casadi,
    rk4_step_casadi,
    simple_rhs_casadi,
)
from planner_core.vehicle import VehicleProfile

logger = logging.getLogger(__name__)

OBSTACLE_MODELS = ("area", "lse")
STAGES = ("simplified", "full")
_GLOBAL_PARAMETERS = ("wheelbase_m", "center_offset_m", "w_reg", "w_time", "eps_v", "eps_area", "kappa", "u1_max", "u2_max")
# The per-interval SX functions merge common subexpressions: 10-14 % fewer operations in the
# constraint Jacobian and Hessian blocks, evaluated some hundred times per solve.
_SX_OPTIONS = {"cse": True}
# NLPs of at most this many intervals and obstacle slots per check point are assembled as SX
# graphs (fewer instructions per evaluation), the others as MX graphs calling the blocks. SX took
# 0.22-0.38 s to build with its IPOPT instance at N = 70-100 and 2 slots in bench ocp and holds
# 20-30 MB; with every part in the slots (the last slot round) it grew to 0.55 s at 10 slots and
# 1.05 s at 20 (MX: 0.03-0.13 s and 1-3 MB).
SX_ASSEMBLY_MAX_INTERVALS = 100
SX_ASSEMBLY_MAX_SLOTS = 3
# NLPs kept per process (each with its IPOPT instances): the most recently used.
NLP_CACHE_SIZE = 16
# Either kind of CasADi symbol: the NLP is assembled the same way from both.
Symbolic = ca.SX | ca.MX
# A solve whose points meet a part outside their slots is repeated with slots from its answer, at most this often.
SLOT_ROUNDS = 3
# Near a fixed end pose whose footprint centre is within margin_m of a wall or part, the check points
# within this many times the time needed from rest to move margin_m need come no nearer to it than
# the pose is (end_windows).
END_RELAX_FACTOR = 4.0


@dataclass(frozen=True)
class OcpStructure:
    """Everything that changes the NLP's symbols; one compiled NLP per value (``n_slots``: obstacles per check point)."""

    stage: str
    n_intervals: int
    n_slots: int
    n_vertices: int
    obstacle_model: str

    @property
    def state_names(self) -> tuple[str, ...]:
        return FULL_STATES if self.stage == "full" else SIMPLE_STATES

    @property
    def control_names(self) -> tuple[str, ...]:
        return FULL_CONTROLS if self.stage == "full" else SIMPLE_CONTROLS


@dataclass(frozen=True)
class IpoptCaps:
    """IPOPT tolerance and the caps of one stage."""

    tol: float
    max_iter: int
    max_cpu_time_s: float
    max_wall_time_s: float

    def left_after(self, iterations: int, cpu_time_s: float, wall_time_s: float) -> IpoptCaps:
        """What is left of these caps after spending this much (a cap at or below zero has run out)."""
        return IpoptCaps(self.tol, self.max_iter - iterations, self.max_cpu_time_s - cpu_time_s, self.max_wall_time_s - wall_time_s)

    def exhausted_status(self) -> str | None:
        """IPOPT's return status for the first cap that has run out (CPU, wall, iterations); None while all are left."""
        if self.max_cpu_time_s <= 0:
            return "Maximum_CpuTime_Exceeded"
        if self.max_wall_time_s <= 0:
            return "Maximum_WallTime_Exceeded"
        if self.max_iter <= 0:
            return "Maximum_Iterations_Exceeded"
        return None


@dataclass
class OcpInstance:
    """The numbers of one solve: poses, limits, obstacles (inflated convex parts) and weights."""

    bounds: tuple[float, float, float, float]
    free_box: tuple[float, float, float, float]
    vehicle: VehicleProfile
    start_xy: tuple[float, float]
    start_heading_rad: float | None
    start_phi_rad: float
    goal_xy: tuple[float, float]
    goal_heading_rad: float | None
    obstacles: list[np.ndarray]
    t_f_min_s: float
    t_f_max_s: float
    margin_m: float = 0.02
    eps_area: float = 2e-3
    kappa_per_m: float = 20.0
    w_reg: float = 1e-2
    w_time: float = 0.5
    eps_v_m_s: float = 0.02


@dataclass
class OcpGuess:
    """A warm start: states (n_states, N + 1), controls (n_controls, N), final time [s]."""

    states: np.ndarray
    controls: np.ndarray
    t_f_s: float


@dataclass
class OcpSolution:
    """IPOPT's answer with honest statistics."""

    states: np.ndarray
    controls: np.ndarray
    t_f_s: float
    status: str
    ipopt_status: str
    iterations: int
    cpu_time_s: float
    wall_time_s: float
    build_time_s: float
    t_f_max_s: float = math.inf  # the upper bound of t_f it was solved under

    @property
    def n_intervals(self) -> int:
        """The intervals of the grid it was solved on."""
        return int(self.controls.shape[1])


@dataclass
class _CompiledNlp:
    structure: OcpStructure
    nlp: dict
    n_w: int
    g_defects: int
    g_speeds: int
    g_obstacles: int
    build_time_s: float
    derivatives: dict  # IPOPT's grad_f, jac_g and hess_lag functions
    solvers: dict = field(default_factory=dict)  # IPOPT instances by thread and caps


# The most recently used NLPs, at most NLP_CACHE_SIZE (an SX-assembled one holds 20-30 MB), behind
# a lock: a Dask worker may run several floors in threads.
_NLP_CACHE: OrderedDict[OcpStructure, _CompiledNlp] = OrderedDict()
_NLP_CACHE_LOCK = threading.Lock()


def n_vertices_bucket(obstacles: list[np.ndarray]) -> int:
    """Vertices per obstacle in the structure: the largest part's count (at least 3)."""
    return max([3] + [len(part) for part in obstacles])


def n_slots_for(obstacle_count: int, slots_per_point: int) -> int:
    """Obstacle slots per check point in the structure: ``slots_per_point``, fewer on a floor with fewer obstacles.

    Not padded up: dummy obstacles cost as much per IPOPT iteration as real ones.
    """
    return min(obstacle_count, slots_per_point)


def _obstacle_width(structure: OcpStructure) -> int:
    return 3 * structure.n_vertices + 1


def _obstacle_function(structure: OcpStructure) -> ca.Function:
    """``(point (2), obstacle data, eps_area, kappa) -> value``, >= 0 when the point is clear."""
    return _obstacle_function_for(structure.obstacle_model, structure.n_vertices)


@functools.lru_cache(maxsize=None)
def _obstacle_function_for(obstacle_model: str, v: int) -> ca.Function:
    point = ca.SX.sym("point", 2)
    data = ca.SX.sym("obstacle", 3 * v + 1)
    eps_area, kappa = ca.SX.sym("eps_area"), ca.SX.sym("kappa")
    if obstacle_model == "area":
        total = 0
        for i in range(v):
            # Half the signed height of P over edge i (the triangle's area divided by its base) is
            # linear in P: its three coefficients are precomputed per obstacle.
            half_height = data[3 * i] + data[3 * i + 1] * point[0] + data[3 * i + 2] * point[1]
            total = total + ca.sqrt(half_height * half_height + eps_area**2) - half_height
        value = total - data[3 * v]
    else:
        scaled = ca.vertcat(*[kappa * (data[2 * i] * point[0] + data[2 * i + 1] * point[1] - data[2 * v + i]) for i in range(v)])
        value = ca.logsumexp(scaled) / kappa - data[3 * v]
    return ca.Function("obstacle", [point, data, eps_area, kappa], [value], _SX_OPTIONS)


@dataclass(frozen=True)
class _Pieces:
    """The per-interval SX functions that the NLP and its derivatives are all made of."""

    step: ca.Function  # (x, u, dt, wheelbase) -> RK4 step
    centre: ca.Function  # (x, center_offset) -> footprint centre
    cost: ca.Function  # (x_k, u_k, x_k+1, t_f, p_global) -> the objective's share of interval k
    obstacle: ca.Function  # (point, part data, eps_area, kappa) -> clear when >= 0
    speed: ca.Function  # (x, dt) -> the speed control point(s) of the interval from x (none in stage 1)


def _global_symbols() -> tuple[ca.SX, dict[str, ca.SX]]:
    """The ``_GLOBAL_PARAMETERS`` as one SX vector, and its entries by name."""
    global_sym = ca.SX.sym("p_global", len(_GLOBAL_PARAMETERS))
    return global_sym, {name: global_sym[i] for i, name in enumerate(_GLOBAL_PARAMETERS)}


def _pieces(structure: OcpStructure) -> _Pieces:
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
    return _Pieces(
        step=step,
        centre=centre,
        cost=ca.Function("cost", [x0, u, x1, t_f, global_sym], [cost], _SX_OPTIONS),
        obstacle=_obstacle_function(structure),
        speed=ca.Function("speed", [x0, dt], [_speed_control_point(structure, x0, dt)], _SX_OPTIONS),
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
    ``(defect k, centre of node k, speed control point k (full model), obstacles of node k,
    obstacles of midpoint k)``; node N's
    centre and obstacles form a last, smaller block in ``x_N``. Each block function returns the
    structural nonzeros of its derivative, the gradient and Jacobian blocks after the values they
    differentiate (cost, constraints); ``local[name]`` holds the nonzeros' (rows, columns) in the block.
    """

    cost_gradient: ca.Function
    constraint_jacobian: ca.Function
    final_jacobian: ca.Function
    lagrangian_hessian: ca.Function
    final_hessian: ca.Function
    local: dict


def _blocks(structure: OcpStructure, pieces: _Pieces) -> _Blocks:
    n, k_slots = structure.n_intervals, structure.n_slots
    nx, nu, width = len(structure.state_names), len(structure.control_names), _obstacle_width(structure)
    x0, u, x1, t_f = ca.SX.sym("x0", nx), ca.SX.sym("u", nu), ca.SX.sym("x1", nx), ca.SX.sym("tf")
    n_speed = _speed_rows_per_interval(structure)
    sigma, lam_defect, mu, lam_speed = ca.SX.sym("sigma"), ca.SX.sym("lam_defect", nx), ca.SX.sym("mu", 2), ca.SX.sym("lam_speed", n_speed)
    data_node, data_mid = ca.SX.sym("data_node", width * k_slots), ca.SX.sym("data_mid", width * k_slots)
    global_sym, global_p = _global_symbols()

    def obstacles(point: ca.SX, data: ca.SX) -> ca.SX:
        values = [pieces.obstacle(point, data[s * width : (s + 1) * width], global_p["eps_area"], global_p["kappa"]) for s in range(k_slots)]
        return ca.vertcat(*values) if values else ca.SX(0, 1)

    c0, c1 = pieces.centre(x0, global_p["center_offset_m"]), pieces.centre(x1, global_p["center_offset_m"])
    z = ca.vertcat(x0, u, x1, t_f)
    cost = pieces.cost(x0, u, x1, t_f, global_sym)
    constraints = ca.vertcat(
        x1 - pieces.step(x0, u, t_f / n, global_p["wheelbase_m"]),
        c0,
        pieces.speed(x0, t_f / n),
        obstacles(c0, data_node),
        obstacles(0.5 * (c0 + c1), data_mid),
    )
    final_constraints = ca.vertcat(c0, obstacles(c0, data_node))
    # The obstacle rows are left out of the Lagrangian's Hessian (see the module docstring).
    lagrangian = sigma * cost + ca.dot(ca.vertcat(lam_defect, mu, lam_speed), constraints[: nx + 2 + n_speed])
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
        "constraint_jacobian": [x0, u, x1, t_f, data_node, data_mid, global_sym],
        "final_jacobian": [x0, data_node, global_sym],
        "lagrangian_hessian": [x0, u, x1, t_f, sigma, lam_defect, mu, lam_speed, global_sym],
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


def _scatter(parts: list[tuple[Symbolic, np.ndarray, np.ndarray]], shape: tuple[int, int], upper: bool = False) -> Symbolic:
    """A sparse matrix from block entries ``(values, rows, columns)``; entries meeting in one place are summed.

    With ``upper`` the entries are folded into the upper triangle (a symmetric matrix's storage).
    """
    rows = np.concatenate([part[1] for part in parts]).astype(int)
    cols = np.concatenate([part[2] for part in parts]).astype(int)
    if upper:
        rows, cols = np.minimum(rows, cols), np.maximum(rows, cols)
    # Column-major keys, so that the unique keys come in the sparsity's own nonzero order.
    keys, position = np.unique(cols * shape[0] + rows, return_inverse=True)
    summation = ca.DM(ca.Sparsity.triplet(len(keys), len(position), position.tolist(), list(range(len(position)))), 1.0)
    values = ca.mtimes(summation, ca.vertcat(*[part[0] for part in parts]))
    sparsity = ca.Sparsity.triplet(shape[0], shape[1], (keys % shape[0]).tolist(), (keys // shape[0]).tolist())
    return type(values)(sparsity, values)


def _build_nlp(structure: OcpStructure) -> _CompiledNlp:
    """The NLP and IPOPT's derivative functions, all assembled from per-interval SX blocks.

    The gradient, constraint Jacobian and Lagrangian Hessian are placed from each block's
    symbolic derivative (:class:`_Blocks`) instead of being derived from the whole graph, so
    building is cheap. The blocks are inlined into SX graphs up to ``SX_ASSEMBLY_MAX_INTERVALS``
    intervals and ``SX_ASSEMBLY_MAX_SLOTS`` slots, and called from MX graphs (mapped over the
    intervals) beyond.
    """
    started = time.perf_counter()
    n, k_slots = structure.n_intervals, structure.n_slots
    nx, nu = len(structure.state_names), len(structure.control_names)
    n_global, width, n_points = len(_GLOBAL_PARAMETERS), _obstacle_width(structure), 2 * n + 1
    n_w = nx * (n + 1) + nu * n + 1
    speed_rows = _speed_rows_per_interval(structure)
    n_speed = speed_rows * n
    n_g = nx * n + 2 * (n + 1) + n_speed + k_slots * n_points
    pieces = _pieces(structure)
    blocks = _blocks(structure, pieces)

    symbolic = ca.SX if n <= SX_ASSEMBLY_MAX_INTERVALS and k_slots <= SX_ASSEMBLY_MAX_SLOTS else ca.MX
    w, p = symbolic.sym("x", n_w), symbolic.sym("p", n_global + width * n_points * k_slots)
    lam_f, lam_g = symbolic.sym("lam_f"), symbolic.sym("lam_g", n_g)
    states = ca.reshape(w[: nx * (n + 1)], nx, n + 1)
    controls = ca.reshape(w[nx * (n + 1) : -1], nu, n)
    t_f, global_p = w[-1], p[:n_global]
    block = width * n_points
    slot_data = [ca.reshape(p[n_global + s * block : n_global + (s + 1) * block], width, n_points) for s in range(k_slots)]
    wheelbase, offset, eps_area, kappa = (global_p[_GLOBAL_PARAMETERS.index(name)] for name in ("wheelbase_m", "center_offset_m", "eps_area", "kappa"))

    def data_columns(first: int, last: int) -> Symbolic:
        """Points first..last-1 of every slot, stacked: one column per point."""
        return ca.vertcat(*[data[:, first:last] for data in slot_data]) if k_slots else symbolic(0, last - first)

    # The NLP: layout of g = (defects by interval, centres by node, speed control points by
    # interval (full model), obstacle values by slot then point).
    defects = ca.vec(states[:, 1:] - pieces.step.map(n)(states[:, :-1], controls, t_f / n, wheelbase))
    speeds = ca.vec(pieces.speed.map(n)(states[:, :-1], t_f / n))
    centres = pieces.centre.map(n + 1)(states, offset)
    check_points = ca.horzcat(centres, 0.5 * (centres[:, :-1] + centres[:, 1:]))
    obstacle_values = [ca.vec(pieces.obstacle.map(n_points)(check_points, data, eps_area, kappa)) for data in slot_data]
    objective = ca.sum2(pieces.cost.map(n)(states[:, :-1], controls, states[:, 1:], t_f, global_p))
    g = ca.vertcat(defects, ca.vec(centres), speeds, *obstacle_values)

    # Global positions of every interval's variables and constraints.
    speed_offset = nx * n + 2 * (n + 1)
    obstacle_offset = speed_offset + n_speed
    variable_index = [
        np.concatenate([k * nx + np.arange(nx), nx * (n + 1) + k * nu + np.arange(nu), (k + 1) * nx + np.arange(nx), [n_w - 1]])
        for k in range(n)
    ]
    constraint_index = [
        np.concatenate(
            [
                k * nx + np.arange(nx),
                nx * n + 2 * k + np.arange(2),
                speed_offset + k * speed_rows + np.arange(speed_rows),
                obstacle_offset + np.arange(k_slots) * n_points + k,
                obstacle_offset + np.arange(k_slots) * n_points + n + 1 + k,
            ]
        )
        for k in range(n)
    ]
    final_variables = n * nx + np.arange(nx)
    final_constraints = np.concatenate([nx * n + 2 * n + np.arange(2), obstacle_offset + np.arange(k_slots) * n_points + n])

    def placed(values: Symbolic, name: str, row_index: list[np.ndarray], col_index: list[np.ndarray]) -> tuple[Symbolic, np.ndarray, np.ndarray]:
        local_rows, local_cols = (np.asarray(i, dtype=int) for i in blocks.local[name])
        return (
            ca.vec(values),
            np.concatenate([index[local_rows] for index in row_index]),
            np.concatenate([index[local_cols] for index in col_index]),
        )

    interval_z = [states[:, :-1], controls, states[:, 1:], t_f]
    data_node, data_mid = data_columns(0, n), data_columns(n + 1, n_points)
    costs, cost_gradients = blocks.cost_gradient.map(n)(*interval_z, global_p)
    gradient = _scatter([placed(cost_gradients, "cost_gradient", variable_index, [np.zeros(1, dtype=int)] * n)], (n_w, 1))
    interval_values, interval_jacobians = blocks.constraint_jacobian.map(n)(*interval_z, data_node, data_mid, global_p)
    final_values, final_jacobian = blocks.final_jacobian(states[:, n], data_columns(n, n + 1), global_p)
    jacobian = _scatter(
        [
            placed(interval_jacobians, "constraint_jacobian", constraint_index, variable_index),
            placed(final_jacobian, "final_jacobian", [final_constraints], [final_variables]),
        ],
        (n_g, n_w),
    )
    # g again, from the same block calls as its Jacobian: every row belongs to exactly one block.
    g_order = np.argsort(np.concatenate(constraint_index + [final_constraints]), kind="stable")
    g_from_blocks = ca.vertcat(ca.vec(interval_values), final_values)[g_order.tolist()]
    lam_defects = ca.reshape(lam_g[: nx * n], nx, n)
    mus = ca.reshape(lam_g[nx * n : speed_offset], 2, n + 1)
    lam_speeds = ca.reshape(lam_g[speed_offset:obstacle_offset], speed_rows, n)
    hessian = _scatter(
        [
            placed(
                blocks.lagrangian_hessian.map(n)(*interval_z, lam_f, lam_defects, mus[:, :n], lam_speeds, global_p),
                "lagrangian_hessian",
                variable_index,
                variable_index,
            ),
            placed(blocks.final_hessian(states[:, n], mus[:, n], global_p), "final_hessian", [final_variables], [final_variables]),
        ],
        (n_w, n_w),
        upper=True,
    )
    derivatives = {
        "grad_f": ca.Function("nlp_grad_f", [w, p], [ca.sum2(costs), gradient]),
        "jac_g": ca.Function("nlp_jac_g", [w, p], [g_from_blocks, jacobian]),
        "hess_lag": ca.Function("nlp_hess_l", [w, p, lam_f, lam_g], [hessian]),
    }
    return _CompiledNlp(
        structure,
        {"x": w, "p": p, "f": objective, "g": g},
        n_w=n_w,
        g_defects=nx * n,
        g_speeds=n_speed,
        g_obstacles=k_slots * n_points,
        build_time_s=time.perf_counter() - started,
        derivatives=derivatives,
    )


def _solver_for(compiled: _CompiledNlp, caps: IpoptCaps, cache: bool = True) -> tuple[ca.Function, float]:
    """The IPOPT instance for these caps and the time spent creating it now (0 when cached).

    ``cache=False`` for one-off caps (what is left of a stage's budget), which would only fill the cache.
    Instances are kept per thread: one instance solving in two threads at once crashed the process
    (a Dask worker runs floors in threads), while the NLP's functions are safe to share. So memory
    grows with the threads that solve, about 4 MB per instance; a finished thread's instances
    stay until its NLP leaves the cache (a thread pool reuses its threads' identities).
    """
    key = (threading.get_ident(), caps.tol, caps.max_iter, caps.max_cpu_time_s, caps.max_wall_time_s)
    if cache and key in compiled.solvers:
        return compiled.solvers[key], 0.0
    started = time.perf_counter()
    options = {
        "print_time": False,
        # Only the primal answer is read. CasADi's default recomputes f, g and the multipliers after
        # IPOPT from a reverse-mode gradient of the Lagrangian in x and p, which it builds with
        # every instance: 90 % of an instance's creation (0.12 -> 0.012 s at N = 90).
        "no_nlp_grad": True,
        "calc_f": False,
        "calc_g": False,
        "calc_lam_x": False,
        "calc_lam_p": False,
        "ipopt": {
            "print_level": 0,
            "sb": "yes",
            "linear_solver": "mumps",
            # MUMPS with the AMD ordering, and each Newton step taken as MUMPS returns it: no
            # residual check and no iterative refinement, and so none of the recoveries a poor
            # residual triggers (a higher pivot tolerance, extra regularisation); inertia
            # correction still runs. 19 % fewer instructions per solve on the benchmark floors and
            # hierarchical's iterates unchanged on the tuning set (callgrind; docs/benchmarks.md).
            "mumps_pivot_order": 0,
            "fast_step_computation": "yes",
            "tol": caps.tol,
            # A stage stops at its own tolerance in every measure, not only the dual one (IPOPT's
            # defaults keep 1e-4 for the constraint and complementarity ones), and not before:
            # IPOPT's early stop after a few "acceptable" iterates (then within 1e-2) ended 5 of
            # the 6 benchmark floors' stage 2 there. An acceptable point, reported only when IPOPT
            # can make no more progress, must be within 10x the tolerance in every measure.
            "constr_viol_tol": caps.tol,
            "compl_inf_tol": caps.tol,
            "acceptable_iter": 0,
            "acceptable_tol": 10 * caps.tol,
            "acceptable_constr_viol_tol": 10 * caps.tol,
            "acceptable_compl_inf_tol": 10 * caps.tol,
            "max_iter": caps.max_iter,
            "max_cpu_time": caps.max_cpu_time_s,
            "max_wall_time": caps.max_wall_time_s,
            "mu_strategy": "monotone",
        },
    }
    options.update(compiled.derivatives)
    solver = ca.nlpsol(f"ocp_{compiled.structure.stage}", "ipopt", compiled.nlp, options)
    if cache:
        compiled.solvers[key] = solver
    return solver, time.perf_counter() - started


def compiled_nlp(structure: OcpStructure) -> tuple[_CompiledNlp, float]:
    """The cached NLP for ``structure`` and the build time spent now (0 when cached)."""
    with _NLP_CACHE_LOCK:
        cached = _NLP_CACHE.get(structure)
        if cached is not None:
            _NLP_CACHE.move_to_end(structure)
            return cached, 0.0
        compiled = _build_nlp(structure)
        _NLP_CACHE[structure] = compiled
        while len(_NLP_CACHE) > NLP_CACHE_SIZE:
            _NLP_CACHE.popitem(last=False)
    logger.debug("built %s in %.3f s", structure, compiled.build_time_s)
    return compiled, compiled.build_time_s


def _obstacle_rows(structure: OcpStructure, instance: OcpInstance) -> np.ndarray:
    """One row of obstacle data per inflated part, laid out as :func:`_obstacle_function` reads it."""
    v = structure.n_vertices
    rows = []
    for part in instance.obstacles:
        part = np.asarray(part, dtype=float)
        # Repeated vertices would give zero-length edges (no normal): drop them.
        part = part[np.linalg.norm(np.roll(part, -1, axis=0) - part, axis=1) > 1e-12]
        ends = np.roll(part, -1, axis=0)
        edges = ends - part
        lengths = np.linalg.norm(edges, axis=1)
        if structure.obstacle_model == "area":
            # (A - P) x (B - P) / (2 l) = (A x B - P x (B - A)) / (2 l): constant, x and y coefficients.
            coefficients = 0.5 * np.column_stack(
                [part[:, 0] * ends[:, 1] - part[:, 1] * ends[:, 0], -edges[:, 1], edges[:, 0]]
            ) / lengths[:, None]
            # Padding edges have zero coefficients: each adds eps_area, which the right-hand side covers.
            coefficients = np.vstack([coefficients, np.zeros((v - len(part), 3))])
            rhs = instance.margin_m + v * instance.eps_area
            rows.append(np.concatenate([coefficients.ravel(), [rhs]]))
        else:
            normals = np.column_stack([edges[:, 1], -edges[:, 0]]) / lengths[:, None]
            offsets = np.einsum("ij,ij->i", normals, part)
            extra = v - len(part)
            normals = np.vstack([normals, np.repeat(normals[-1:], extra, axis=0)])
            offsets = np.concatenate([offsets, np.repeat(offsets[-1:], extra)])
            threshold = instance.margin_m + math.log(v) / instance.kappa_per_m
            rows.append(np.concatenate([normals.ravel(), offsets, [threshold]]))
    return np.array(rows).reshape(len(rows), _obstacle_width(structure))


def check_points(structure: OcpStructure, states: np.ndarray, center_offset_m: float) -> np.ndarray:
    """The footprint centres the NLP constrains, shape (2, 2N + 1): the nodes, then the chord midpoints."""
    theta = states[structure.state_names.index("theta")]
    centres = np.vstack([states[0] + center_offset_m * np.cos(theta), states[1] + center_offset_m * np.sin(theta)])
    return np.hstack([centres, 0.5 * (centres[:, :-1] + centres[:, 1:])])


def obstacle_values(structure: OcpStructure, instance: OcpInstance, rows: np.ndarray, points: np.ndarray) -> np.ndarray:
    """The NLP's obstacle constraint of every point against every part, shape (points, parts); >= 0 is clear."""
    n_points, n_parts = points.shape[1], len(rows)
    if n_parts == 0:
        return np.zeros((n_points, 0))
    values = _obstacle_function(structure)(
        np.tile(points, n_parts), np.repeat(rows.T, n_points, axis=1), instance.eps_area, instance.kappa_per_m
    )
    return np.asarray(values).reshape(n_parts, n_points).T


def nearest_slots(values: np.ndarray, n_slots: int) -> np.ndarray:
    """Per check point, the ``n_slots`` parts with the smallest constraint values (the nearest ones).

    Both models' values grow roughly like a distance outside a part (the area model's like the
    sum of the distances beyond the edges facing the point), so ranking by value ranks by
    nearness; for long irregular parts only roughly, and a part ranked too far is caught by the
    re-solve of :func:`solve_ocp` once a point enters it.
    """
    return np.argsort(values, axis=1, kind="stable")[:, :n_slots]


def meets_parts_outside_slots(values: np.ndarray, slots: np.ndarray) -> bool:
    """Whether some point violates the constraint of a part that is not in its slots (so it was not constrained)."""
    outside = np.ones_like(values, dtype=bool)
    np.put_along_axis(outside, slots, False, axis=1)
    return bool(np.any(outside & (values < 0.0)))


def _slot_parameters(rows: np.ndarray, slots: np.ndarray) -> np.ndarray:
    """The obstacle parameters: for each slot, every check point's part data, column by column."""
    return np.concatenate([rows[slots[:, k]].ravel() for k in range(slots.shape[1])]) if slots.size else np.zeros(0)


def _variable_bounds(structure: OcpStructure, instance: OcpInstance) -> tuple[np.ndarray, np.ndarray]:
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


def ipopt_status_to_status(ipopt_status: str) -> str:
    """Map IPOPT's return status onto the result's status vocabulary."""
    if ipopt_status in ("Solve_Succeeded", "Solved_To_Acceptable_Level"):
        return "optimal"
    if ipopt_status in ("Infeasible_Problem_Detected", "Restoration_Failed", "Not_Enough_Degrees_Of_Freedom"):
        return "infeasible"
    if ipopt_status == "Maximum_Iterations_Exceeded":
        return "iteration-limit"
    if ipopt_status in ("Maximum_CpuTime_Exceeded", "Maximum_WallTime_Exceeded"):
        return "time-limit"
    return "error"


def solve_ocp(structure: OcpStructure, instance: OcpInstance, guess: OcpGuess, caps: IpoptCaps, *, cache_solver: bool = True) -> OcpSolution:
    """Solve one OCP from ``guess``; build (or reuse) the NLP and its IPOPT instance first.

    ``cache_solver=False`` for one-off caps (what is left of a stage's budget): the IPOPT instance
    made for them is not kept, and the time spent making it counts as this solve's, not as a build.

    The obstacle slots of every check point are filled with its nearest parts at the guess. When
    the answer meets a part outside its slots, the problem is solved again from the guess with
    each point's slots refilled from the parts nearest to it at the guess or in the answer, within
    what is left of the stage's caps; the last of the ``SLOT_ROUNDS`` rounds constrains every part
    at every point, so it cannot miss one. The iterations and times reported are those of all
    rounds together (builds apart).
    """
    if structure.n_slots > len(instance.obstacles):
        raise ValueError(f"{structure.n_slots} obstacle slots per point but only {len(instance.obstacles)} obstacles; see n_slots_for")
    n, nx = structure.n_intervals, len(structure.state_names)
    vehicle = instance.vehicle
    global_parameters = _global_parameters(structure, instance)
    rows = _obstacle_rows(structure, instance)
    lbx, ubx = _variable_bounds(structure, instance)
    w = np.concatenate([guess.states.ravel(order="F"), guess.controls.ravel(order="F"), [guess.t_f_s]])
    w = np.clip(w, lbx, ubx)
    n_state_values = nx * (n + 1)

    def states_of(values: np.ndarray) -> np.ndarray:
        return values[:n_state_values].reshape((nx, n + 1), order="F")

    # The builds are timed apart on both clocks: their wall time exceeds their CPU time on a busy
    # machine, and subtracting it from the CPU time made a floor's cpu_time_s negative.
    iterations, build_time_s, build_cpu_s = 0, 0.0, 0.0
    cpu_started, wall_started = time.process_time(), time.perf_counter()
    active, round_caps = structure, caps
    d = vehicle.center_offset_m
    nearness = obstacle_values(structure, instance, rows, check_points(structure, states_of(w), d))
    t_f_guess_s = float(w[-1])  # the docked ends' windows are timed on the (clipped) warm start
    allowance = end_allowance(structure, instance, rows, t_f_guess_s)
    start_w = w
    for round_index in range(SLOT_ROUNDS):
        if round_index == SLOT_ROUNDS - 1:
            active = replace(structure, n_slots=len(rows))
        build_cpu_started = time.process_time()
        compiled, build_nlp_s = compiled_nlp(active)
        build_cpu_s += time.process_time() - build_cpu_started
        build_time_s += build_nlp_s
        keep_solver = cache_solver and round_index == 0
        solver_cpu_started = time.process_time()
        solver, build_solver_s = _solver_for(compiled, round_caps, cache=keep_solver)
        if keep_solver:  # made once for these caps and kept: a one-time build; a one-off instance is this solve's cost
            build_cpu_s += time.process_time() - solver_cpu_started
            build_time_s += build_solver_s
        slots = nearest_slots(nearness, active.n_slots)
        obstacle_lower = np.take_along_axis(allowance, slots, axis=1).T.ravel()  # slot-major, as the rows are
        lbg, ubg = _constraint_bounds(compiled, instance, obstacle_lower, t_f_guess_s)
        result = solver(x0=start_w, p=np.concatenate([global_parameters, _slot_parameters(rows, slots)]), lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        stats = solver.stats()
        iterations += int(stats.get("iter_count", 0))
        ipopt_status = str(stats.get("return_status", "unknown"))
        w = np.asarray(result["x"]).ravel()
        if ipopt_status_to_status(ipopt_status) != "optimal" or active.n_slots == len(rows):
            break
        answer = obstacle_values(active, instance, rows, check_points(active, states_of(w), d))
        if not meets_parts_outside_slots(answer - allowance, slots):
            break
        round_caps = caps.left_after(
            iterations, time.process_time() - cpu_started - build_cpu_s, time.perf_counter() - wall_started - build_time_s
        )
        if round_caps.exhausted_status() is not None:
            ipopt_status = round_caps.exhausted_status()
            break
        # Again from the same start, each point now constrained against the parts nearest to it at
        # the start or in the answer: an answer inside a part is a poor start (the area model is
        # flat inside), while the start was clear of it.
        logger.debug("%s: round %d met parts outside the slots; solving again", structure, round_index + 1)
        nearness = np.minimum(nearness, answer)
    states = states_of(w)
    controls = w[n_state_values:-1].reshape((len(structure.control_names), n), order="F")
    return OcpSolution(
        states=states,
        controls=controls,
        t_f_s=float(w[-1]),
        status=ipopt_status_to_status(ipopt_status),
        ipopt_status=ipopt_status,
        iterations=iterations,
        cpu_time_s=time.process_time() - cpu_started - build_cpu_s,
        wall_time_s=time.perf_counter() - wall_started - build_time_s,
        build_time_s=build_time_s,
        t_f_max_s=instance.t_f_max_s,
    )


def _global_parameters(structure: OcpStructure, instance: OcpInstance) -> np.ndarray:
    """The values of ``_GLOBAL_PARAMETERS`` for this instance (the controls' scales depend on the stage)."""
    vehicle = instance.vehicle
    u_max = (
        (vehicle.jerk_max_m_s3, vehicle.omega_max_rad_s)
        if structure.stage == "full"
        else (vehicle.a_max_m_s2, vehicle.omega_max_rad_s)
    )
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
    }
    return np.array([values[name] for name in _GLOBAL_PARAMETERS], dtype=float)


def _constraint_bounds(compiled: _CompiledNlp, instance: OcpInstance, obstacle_lower: np.ndarray, t_f_s: float) -> tuple[np.ndarray, np.ndarray]:
    """lbg and ubg: defects equal zero, centres inside the (shrunk) free box, speed control points
    within the speed bounds, obstacle values >= ``obstacle_lower`` (0 but near a tight end)."""
    box_lower, box_upper = _centre_box_bounds(instance, compiled.structure.n_intervals, t_f_s)
    vehicle = instance.vehicle
    lbg = np.concatenate([np.zeros(compiled.g_defects), box_lower, np.full(compiled.g_speeds, vehicle.v_min_m_s), obstacle_lower])
    ubg = np.concatenate([np.zeros(compiled.g_defects), box_upper, np.full(compiled.g_speeds, vehicle.v_max_m_s), np.full(compiled.g_obstacles, np.inf)])
    return lbg, ubg

"""The whole NLP of one :class:`~planner_core.trajectory.ocp.problem.OcpStructure`, its cache and IPOPT instances.

Not in the paper, which states the OCP (Eq. 8) but not how it is built; this module is about
speed. Each NLP is built once per structure (stage, N, obstacle slots per check point, vertices
per obstacle, model) and cached in-process with its IPOPT instances, the ``NLP_CACHE_SIZE`` most
recently used; poses, limits and obstacles are parameters or bounds of the call. IPOPT gets its
objective gradient, constraint Jacobian and Lagrangian Hessian placed from each interval's
symbolic derivative (:class:`~planner_core.trajectory.ocp.blocks._Blocks`) rather than derived by
CasADi from the whole graph, which made building several times slower; tests check the three
against CasADi's own. Small NLPs inline the blocks into one SX graph per function (fewer
instructions per solve), larger ones call them from MX graphs mapped over the intervals (quicker
to build and smaller; docs/benchmarks.md).
"""

from __future__ import annotations

import logging
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from planner_core.trajectory.ocp.blocks import _GLOBAL_PARAMETERS, _blocks, _pieces, _speed_rows_per_interval, collision_rows_per_interval
from planner_core.trajectory.ocp.boxes import BOX_WIDTH
from planner_core.trajectory.ocp.obstacles import _obstacle_width
from planner_core.trajectory.ocp.problem import IpoptCaps, OcpStructure

logger = logging.getLogger(__name__)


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


@dataclass
class _CompiledNlp:
    """An NLP of one structure with the sizes of its constraint groups, its derivatives and IPOPT instances."""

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
    n, k_slots, rectangle = structure.n_intervals, structure.n_slots, structure.rectangle
    nx, nu = len(structure.state_names), len(structure.control_names)
    n_global, width, n_points = len(_GLOBAL_PARAMETERS), _obstacle_width(structure), 2 * n + 1
    n_w = nx * (n + 1) + nu * n + 1
    speed_rows = _speed_rows_per_interval(structure)
    n_speed = speed_rows * n
    n_collision = collision_rows_per_interval(structure) * n + (0 if rectangle else k_slots)
    n_g = nx * n + 2 * (n + 1) + n_speed + n_collision
    pieces = _pieces(structure)
    blocks = _blocks(structure, pieces)

    small = n <= SX_ASSEMBLY_MAX_INTERVALS and (rectangle or k_slots <= SX_ASSEMBLY_MAX_SLOTS)
    symbolic = ca.SX if small else ca.MX
    n_p = n_global + (BOX_WIDTH * n if rectangle else width * n_points * k_slots)
    w, p = symbolic.sym("x", n_w), symbolic.sym("p", n_p)
    lam_f, lam_g = symbolic.sym("lam_f"), symbolic.sym("lam_g", n_g)
    states = ca.reshape(w[: nx * (n + 1)], nx, n + 1)
    controls = ca.reshape(w[nx * (n + 1) : -1], nu, n)
    t_f, global_p = w[-1], p[:n_global]
    block = width * n_points
    slot_data = (
        [] if rectangle else [ca.reshape(p[n_global + s * block : n_global + (s + 1) * block], width, n_points) for s in range(k_slots)]
    )
    box_data = ca.reshape(p[n_global:], BOX_WIDTH, n) if rectangle else None
    wheelbase, offset, eps_area, kappa = (
        global_p[_GLOBAL_PARAMETERS.index(name)] for name in ("wheelbase_m", "center_offset_m", "eps_area", "kappa")
    )

    def data_columns(first: int, last: int) -> Symbolic:
        """Points first..last-1 of every slot, stacked: one column per point."""
        return ca.vertcat(*[data[:, first:last] for data in slot_data]) if k_slots else symbolic(0, last - first)

    # The NLP: layout of g = (defects by interval, centres by node, speed control points by
    # interval (full model), then the collision rows: obstacle values by slot then point (disc
    # model), or the corners of both nodes in each interval's box, interval by interval (rectangle).
    defects = ca.vec(states[:, 1:] - pieces.step.map(n)(states[:, :-1], controls, t_f / n, wheelbase))
    speeds = ca.vec(pieces.speed.map(n)(states[:, :-1], t_f / n))
    centres = pieces.centre.map(n + 1)(states, offset)
    if rectangle:
        box_rows = pieces.box_rows.map(n)
        collision_values = [ca.vec(ca.vertcat(box_rows(states[:, :-1], box_data, global_p), box_rows(states[:, 1:], box_data, global_p)))]
    else:
        check_points = ca.horzcat(centres, 0.5 * (centres[:, :-1] + centres[:, 1:]))
        collision_values = [ca.vec(pieces.obstacle.map(n_points)(check_points, data, eps_area, kappa)) for data in slot_data]
    objective = ca.sum2(pieces.cost.map(n)(states[:, :-1], controls, states[:, 1:], t_f, global_p))
    g = ca.vertcat(defects, ca.vec(centres), speeds, *collision_values)

    # Global positions of every interval's variables and constraints.
    speed_offset = nx * n + 2 * (n + 1)
    obstacle_offset = speed_offset + n_speed
    variable_index = [
        np.concatenate([k * nx + np.arange(nx), nx * (n + 1) + k * nu + np.arange(nu), (k + 1) * nx + np.arange(nx), [n_w - 1]])
        for k in range(n)
    ]
    per_interval = collision_rows_per_interval(structure)

    def collision_index(k: int) -> np.ndarray:
        """Where interval k's collision rows are in g."""
        if rectangle:
            return obstacle_offset + k * per_interval + np.arange(per_interval)
        return np.concatenate(
            [obstacle_offset + np.arange(k_slots) * n_points + k, obstacle_offset + np.arange(k_slots) * n_points + n + 1 + k]
        )

    constraint_index = [
        np.concatenate(
            [
                k * nx + np.arange(nx),
                nx * n + 2 * k + np.arange(2),
                speed_offset + k * speed_rows + np.arange(speed_rows),
                collision_index(k),
            ]
        )
        for k in range(n)
    ]
    final_variables = n * nx + np.arange(nx)
    final_collision = np.zeros(0, dtype=int) if rectangle else obstacle_offset + np.arange(k_slots) * n_points + n
    final_constraints = np.concatenate([nx * n + 2 * n + np.arange(2), final_collision])

    def placed(
        values: Symbolic, name: str, row_index: list[np.ndarray], col_index: list[np.ndarray]
    ) -> tuple[Symbolic, np.ndarray, np.ndarray]:
        """A block's nonzeros with their rows and columns in the whole NLP's matrix."""
        local_rows, local_cols = (np.asarray(i, dtype=int) for i in blocks.local[name])
        return (
            ca.vec(values),
            np.concatenate([index[local_rows] for index in row_index]),
            np.concatenate([index[local_cols] for index in col_index]),
        )

    interval_z = [states[:, :-1], controls, states[:, 1:], t_f]
    interval_data = [box_data] if rectangle else [data_columns(0, n), data_columns(n + 1, n_points)]
    final_data = [] if rectangle else [data_columns(n, n + 1)]
    costs, cost_gradients = blocks.cost_gradient.map(n)(*interval_z, global_p)
    gradient = _scatter([placed(cost_gradients, "cost_gradient", variable_index, [np.zeros(1, dtype=int)] * n)], (n_w, 1))
    interval_values, interval_jacobians = blocks.constraint_jacobian.map(n)(*interval_z, *interval_data, global_p)
    final_values, final_jacobian = blocks.final_jacobian(states[:, n], *final_data, global_p)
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
    hessian_data = [ca.reshape(lam_g[obstacle_offset:], per_interval, n), box_data] if rectangle else []
    hessian = _scatter(
        [
            placed(
                blocks.lagrangian_hessian.map(n)(*interval_z, lam_f, lam_defects, mus[:, :n], lam_speeds, *hessian_data, global_p),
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
        g_obstacles=n_collision,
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

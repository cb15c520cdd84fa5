"""The OCP's time grid: how many intervals N, the bounds of t_f, and when a longer grid is worth a try.

The paper fixes N per floor by hand; real floors differ in length by 10x, so N is sized from a
time guess along the GVD path (``dt <= dt_max_s`` keeps one RK4 step accurate to the verifier's
1e-3) and doubled when the grid, not the floor, stopped a solve. Every decision counts IPOPT
iterations weighted by N, never CPU seconds, so the same floor is decided alike on any machine.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from planner_core.map.geometry import polyline_length_m
from planner_core.tasks import FloorTask, SolverOptions, StageResult, Verification
from planner_core.trajectory.hierarchical import FRESH_CAPS_TAGS
from planner_core.trajectory.ocp import OcpInstance, OcpSolution, OcpStructure
from planner_core.trajectory.parking import RouteSource
from planner_core.trajectory.verify import DEFECT_TOLERANCE
from planner_core.trajectory.warm_start import time_guess_s
from planner_core.vehicle import VehicleProfile

TUNNELLING_STEP_FACTOR = 1.5
# N is a multiple of INTERVAL_STEP, so that floors of similar length share an NLP.
INTERVAL_STEP = 10
MAX_INTERVALS = 400
# The t_f cap N * dt_max must exceed the path's time guess by this factor: the optimum was up to
# 1.6x the guess on the benchmark floors (slow steering makes turns long).
T_F_HEADROOM = 2.0
# Stage 2's grid fitted to its start holds this many times the start's t_f (Stage2Grid): stage 2's
# optimum was within 3 % of stage 1's on the real buildings' floors.
STAGE2_T_F_HEADROOM = 1.5
FIXED_GRID_NOTE = "the grid is fixed (auto_intervals is false): raise n_intervals or dt_max_s"


@dataclass(frozen=True)
class Stage2Grid:
    """Stage 2's grid fitted to its start: ``STAGE2_T_F_HEADROOM`` times the start's t_f in steps of at most ``dt_max_s``,
    at least ``min_intervals`` and at most the floor's grid. For the rectangle model, whose boxes need no
    tunnelling bound: the floor's grid is sized before any solve, from a time guess and with twice the
    room (``time_grid.T_F_HEADROOM``), while stage 1's t_f foretells stage 2's within a few per cent."""

    dt_max_s: float
    min_intervals: int

    def fitted(self, structure: OcpStructure, instance: OcpInstance, t_f_start_s: float) -> tuple[OcpStructure, OcpInstance]:
        """The stage-2 structure and instance (its t_f cap) for a start of this t_f."""
        needed = math.ceil(STAGE2_T_F_HEADROOM * t_f_start_s / self.dt_max_s / INTERVAL_STEP) * INTERVAL_STEP
        n = min(structure.n_intervals, max(self.min_intervals, needed))
        if n == structure.n_intervals:
            return structure, instance
        return replace(structure, n_intervals=n), replace(instance, t_f_max_s=min(instance.t_f_max_s, n * self.dt_max_s))


class GridRefusal(Exception):
    """A floor whose time caps cannot hold its least time; the message says why (it is ``infeasible``)."""


def choose_intervals(
    path_xy: np.ndarray, vehicle: VehicleProfile, options: SolverOptions, route_time_guess_s: float = 0.0
) -> tuple[int, int]:
    """Stage-2 and stage-1 interval counts for this floor.

    With ``dt <= dt_max_s`` the final time is capped at ``N * dt_max_s``, so N must cover
    ``T_F_HEADROOM`` times the time guess from the path length and the vehicle's limits: the
    smallest multiple of 10 that does, at least ``n_intervals`` and at most 400. No larger: every
    IPOPT iteration costs about in proportion to N. Stage 1 scales in proportion
    (``n_intervals_stage1 / n_intervals``). A parking route's time guess (its pieces driven rest to
    rest, :func:`route_time_guess_s`, the first route's) counts when it is longer: backing and filling takes longer than the GVD path.
    """
    n_base, n_stage1 = options.n_intervals, options.n_intervals_stage1
    if not options.auto_intervals:
        return n_base, n_stage1
    guess_s = max(time_guess_s(polyline_length_m(path_xy), vehicle), route_time_guess_s)
    needed = math.ceil(T_F_HEADROOM * guess_s / options.dt_max_s / INTERVAL_STEP) * INTERVAL_STEP
    n = min(max(n_base, needed), MAX_INTERVALS)
    return n, stage1_intervals(n, options)


def stage1_intervals(n: int, options: SolverOptions) -> int:
    """Stage 1's interval count for stage 2's ``n``: in the configured proportion, within the limits."""
    return min(MAX_INTERVALS, max(5, round(n * options.n_intervals_stage1 / options.n_intervals)))


def route_time_guess_s(routes: RouteSource | None, vehicle: VehicleProfile) -> float:
    """The time guess of the first parking route: each cusp-free piece's, summed, and the time the wheel needs at each
    cusp to swing between the arcs there at the steering-rate limit (0 without a route)."""
    route = None if routes is None else routes.first()
    if route is None:
        return 0.0
    drive_s = sum(time_guess_s(polyline_length_m(route.poses[first : last + 1, :2]), vehicle) for first, last in route.pieces())
    # At each cusp the vehicle stands while the wheel swings from the arc it arrived on to the one it
    # leaves on, at the steering-rate limit.
    steps_m = np.maximum(np.linalg.norm(np.diff(route.poses[:, :2], axis=0), axis=1), 1e-9)
    steering = np.arctan(vehicle.wheelbase_m * np.diff(route.poses[:, 2]) / steps_m * route.gears)
    cusps = route.cusp_steps()
    swings_rad = np.abs(steering[cusps] - steering[cusps - 1]).sum() if len(cusps) else 0.0
    return drive_s + float(swings_rad) / vehicle.omega_max_rad_s


def time_grid(task: FloorTask, obstacles: list[np.ndarray], routes: RouteSource | None = None) -> tuple[int, int, float, float]:
    """N, stage-1 N, and the bounds of t_f for this floor.

    ``t_f`` is at least the straight-line time at full speed and at most the smallest of the
    option ``t_f_max_s``, ``N * dt_max_s`` and the tunnelling bound (no step longer than
    ``TUNNELLING_STEP_FACTOR`` times the thinnest part). When the last two would not leave
    ``T_F_HEADROOM`` times the least time (a thin part on a long floor), N is raised in steps of 10
    up to 400; a floor whose caps still cannot hold the least time is refused.
    """
    options, start, goal, vehicle = task.solver, task.start, task.goal, task.vehicle
    n, n_stage1 = choose_intervals(np.asarray(task.path, dtype=float), vehicle, options, route_time_guess_s(routes, vehicle))
    top_speed = max(vehicle.v_max_m_s, -vehicle.v_min_m_s)
    t_f_min_s = max(0.1, math.hypot(goal.x - start.x, goal.y - start.y) / top_speed)
    thinnest_m = _min_width_m(obstacles)

    def cap_s(intervals: int) -> float:
        return min(options.t_f_max_s, intervals * options.dt_max_s, TUNNELLING_STEP_FACTOR * intervals * thinnest_m / top_speed)

    if options.auto_intervals and cap_s(n) < T_F_HEADROOM * t_f_min_s < options.t_f_max_s:
        while n < MAX_INTERVALS and cap_s(n) < T_F_HEADROOM * t_f_min_s:
            n = min(MAX_INTERVALS, n + INTERVAL_STEP)
        n_stage1 = stage1_intervals(n, options)
    if cap_s(n) < t_f_min_s:
        raise GridRefusal(
            f"the final time is capped at {cap_s(n):.3g} s (t_f_max_s, N * dt_max_s or steps no longer than the thinnest "
            f"obstacle), below the {t_f_min_s:.3g} s the straight line needs at full speed; raise n_intervals or t_f_max_s"
        )
    return n, n_stage1, t_f_min_s, cap_s(n)


def _min_width_m(parts: list[np.ndarray]) -> float:
    """The thinnest extent of any part across its edge normals (its minimum width)."""
    widths = []
    for part in parts:
        edges = np.roll(part, -1, axis=0) - part
        normals = np.column_stack([edges[:, 1], -edges[:, 0]]) / np.linalg.norm(edges, axis=1, keepdims=True)
        projections = part @ normals.T
        widths.append(float(np.min(projections.max(axis=0) - projections.min(axis=0))))
    return min(widths) if widths else math.inf


def coarse_grid(task: FloorTask, solution: OcpSolution, verification: Verification) -> str | None:
    """Why this floor's answer is the grid's fault rather than the floor's, or None.

    Two cases: an optimal trajectory the verifier refused for its RK4 defect (a fast vehicle covers
    more ground per step; twice the intervals cut the defect about 30x), and an ``infeasible`` that
    ended with t_f held at a cap that grows with N: ``N * dt_max_s`` (a vehicle slower than the
    time guess assumes, e.g. reversing slowly or steering little, needs longer than the grid
    allows) or the tunnelling bound (a fast vehicle: no step longer than 1.5 times the thinnest
    part). A floor that is infeasible for another reason can end at the cap too, and then pays for
    the longer grids, which :func:`refinement_refusal` bounds.
    """
    options, n = task.solver, solution.controls.shape[1]
    # The rectangle model keeps the body in its boxes at the nodes; between them it bulges beyond the
    # chord, by about a quarter as much on twice the intervals.
    hit = any(problem.startswith("footprint meets an obstacle") for problem in verification.problems)
    if options.collision_model == "rectangle" and solution.status == "optimal" and hit:
        return f"the body met an obstacle between the nodes at N = {n}"
    # A stage-2 tol looser than the verifier's defect tolerance leaves defects that no grid removes.
    if solution.status == "optimal" and has_defect_problem(verification) and not tol_too_loose(options):
        return f"RK4 defect over the verifier's tolerance at N = {n}"
    grid_cap_s = solution.t_f_max_s
    at_cap = solution.t_f_s >= (1.0 - 1e-3) * grid_cap_s and grid_cap_s < options.t_f_max_s
    if solution.status == "infeasible" and at_cap:
        return f"infeasible with t_f at the grid's cap of {grid_cap_s:.3g} s (N * dt_max_s or the tunnelling bound, N = {n})"
    return None


def has_defect_problem(verification: Verification) -> bool:
    """Whether the verifier refused the trajectory's RK4 defect."""
    return any(problem.startswith("dynamics defect") for problem in verification.problems)


def tol_too_loose(options: SolverOptions) -> bool:
    """Whether stage 2 may stop with node defects beyond the verifier's tolerance (IPOPT closes its
    constraints only to ``tol``)."""
    return options.stage2.tol > DEFECT_TOLERANCE


def interval_iterations(stages: list[StageResult]) -> int:
    """The stages' IPOPT iterations, each weighted by its grid's intervals.

    A measure of the optimisation's work that does not depend on the machine or its load (an
    iteration costs about in proportion to N): the same floor gets the same decisions everywhere.
    """
    return sum(stage.iterations * stage.n_intervals for stage in stages)


def _times(count: int) -> str:
    """How often a cap is granted, for a message: '', 'twice ' or 'N times '."""
    return {1: "", 2: "twice "}.get(count, f"{count} times ")


def refinement_refusal(task: FloorTask, n_intervals: int, stages: list[StageResult], last_attempt: list[StageResult]) -> str | None:
    """Why the floor is not solved again on a longer grid, or None.

    Not beyond ``MAX_INTERVALS``, and not when the floor's work so far and the next attempt's,
    guessed as the last attempt's iterations on twice the intervals, would pass the iteration
    caps of one attempt (``stage1.max_iter``, once more for each of stage 1's last resorts with
    caps of their own that ran, and ``stage2.max_iter``, twice when stage 2 also ran from the
    aligned path) on twice the floor's first grid, all weighted by :func:`interval_iterations`.
    That bounds what a floor infeasible for another reason pays for longer grids, and unlike a
    CPU-time budget it decides alike on a busy machine, unless a stage stopped at its CPU or
    wall-time cap.
    """
    if n_intervals >= MAX_INTERVALS:
        return f"N = {n_intervals} is the most intervals allowed"
    refined_n = min(MAX_INTERVALS, 2 * n_intervals)
    work_after_next = interval_iterations(stages) + interval_iterations(last_attempt) * refined_n / n_intervals
    # The first grid of each stage the method runs (``direct`` has no stage 1), and how many budgets
    # each had there: stage 1's last resorts (aligned path, straight segment) have caps of their own.
    first_grid: dict[str, int] = {}
    fresh_tags: dict[str, set[str]] = {"stage-1": set(), "stage-2": set()}
    for stage in stages:
        kind = stage.name[: len("stage-1")]
        first_grid.setdefault(kind, stage.n_intervals)
        if stage.n_intervals == first_grid[kind]:
            fresh_tags[kind].update(tag for tag in FRESH_CAPS_TAGS if tag in stage.name)
    budgets = {kind: 1 + len(tags) for kind, tags in fresh_tags.items()}
    caps = {"stage-1": task.solver.stage1, "stage-2": task.solver.stage2}
    budget = sum(budgets[kind] * caps[kind].max_iter * 2 * n for kind, n in first_grid.items())
    if work_after_next > budget:
        stated = ", ".join(
            f"{_times(budgets[kind])}solver.stage{kind[-1]}.max_iter = {caps[kind].max_iter} at N = {2 * n}"
            for kind, n in first_grid.items()
        )
        return (
            f"with N = {refined_n} the floor's iterations, each weighted by its grid's intervals, would pass the "
            f"iteration caps of one attempt on twice its first grid ({stated})"
        )
    return None


def with_intervals(task: FloorTask, n_intervals: int) -> FloorTask:
    """The task on a fixed grid of ``n_intervals`` (stage 1 in the configured proportion)."""
    options = task.solver
    solver = options.model_copy(
        update={"n_intervals": n_intervals, "n_intervals_stage1": stage1_intervals(n_intervals, options), "auto_intervals": False}
    )
    return task.model_copy(update={"solver": solver})

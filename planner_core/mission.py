"""Whole missions in-process: exit selection, one floor task per driven leg, solves, the result.

DESIGN.md steps 7-9. Floors are independent once the exits are chosen (paper, Remark 1), so
:func:`solve_floor` is a pure function of plain data: the service maps it over a process pool or
a Dask cluster, and :func:`plan_mission` simply runs it in a loop.

Status of a floor: stage 2's IPOPT outcome (``optimal``, ``infeasible``, ``iteration-limit``,
``time-limit``, ``error``), except that a trajectory failing :func:`verify_trajectory` is never
``optimal``: it becomes ``error`` with the verifier's problems in ``message``. A start or goal
whose footprint centre is not free (e.g. a heading facing a wall it is too close to) is
``infeasible`` before any solve. Only the obstacles near the path are constrained (see
:mod:`planner_core.corridor`); when the verifier finds the footprint on an obstacle while the
corridor had left some out, the floor is solved once more with every obstacle (its stages are
reported with the suffix "(all obstacles)"). When the grid rather than the floor stopped the
solve (:func:`_coarse_grid`: an RK4 defect over the verifier's tolerance, or ``infeasible`` with
t_f at a cap that grows with N: ``N * dt_max_s`` or the tunnelling bound), the floor is solved
again with twice the intervals, up to ``MAX_INTERVALS`` (suffix e.g. "(N = 120)" after 60) and
within a bound on its IPOPT iterations (:func:`refinement_refusal`, so that the same floor is decided alike on any machine):
N is sized from a time guess that knows the speed limits but not the steering rate or a slow
reverse. ``cpu_time_s`` is the process CPU time of the optimisation (preparation, stages and
warm starts, ``time.process_time``); the one-time NLP build is reported apart in
``build_time_s`` and the verifier's own time in ``verification.cpu_time_s``. A floor whose start
already is its goal pose (a zero-length leg) is not solved: its trajectory is the single node
``t = [0]``, optimal with J* 0 when the verifier passes it (with both headings free, facing the
direction that fits best; the OCP decides when none does).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import replace

import numpy as np
from pydantic import BaseModel, ConfigDict

from planner_core.building import Building, Mission
from planner_core.corridor import corridor_box, path_clearance_m, relevant_parts
from planner_core.exits import evaluate_plan, select_exits
from planner_core.floor_map import inflation_radius_m, prepare_floor
from planner_core.gvd import floor_gvd
from planner_core.floor_task import FloorResult, FloorTask, GoalState, MissionResult, SolverOptions, StageResult, StartState
from planner_core.geometry import polyline_length_m
from planner_core.hierarchical import FRESH_CAPS_TAGS, METHODS, MethodOutcome, solve_method, time_guess_s, turning_guide
from planner_core.legs import start_steering_refusal
from planner_core.ocp import IpoptCaps, OcpInstance, OcpSolution
from planner_core.openness import OpennessParameters
from planner_core.pareto import RuleWeights
from planner_core.search import aligned_path
from planner_core.verify import BOUND_TOLERANCE, DEFECT_TOLERANCE, HEADING_TOLERANCE_RAD, POSE_TOLERANCE_M, verify_trajectory
from planner_core.vehicle import VehicleProfile

logger = logging.getLogger(__name__)

TUNNELLING_STEP_FACTOR = 1.5
# N is a multiple of INTERVAL_STEP, so that floors of similar length share an NLP.
INTERVAL_STEP = 10
MAX_INTERVALS = 400
# The t_f cap N * dt_max must exceed the path's time guess by this factor: the optimum was up to
# 1.6x the guess on the benchmark floors (slow steering makes turns long).
T_F_HEADROOM = 2.0
# Directions tried for a vehicle that stays on its start with both headings free.
STANDING_HEADINGS = 16


def choose_intervals(path_xy: np.ndarray, vehicle: VehicleProfile, options: SolverOptions) -> tuple[int, int]:
    """Stage-2 and stage-1 interval counts for this floor.

    With ``dt <= dt_max_s`` the final time is capped at ``N * dt_max_s``, so N must cover
    ``T_F_HEADROOM`` times the time guess from the path length and the vehicle's limits: the
    smallest multiple of 10 that does, at least ``n_intervals`` and at most 400. No larger: every
    IPOPT iteration costs about in proportion to N (docs/benchmarks.md). Stage 1 scales in
    proportion (``n_intervals_stage1 / n_intervals``).
    """
    n_base, n_stage1 = options.n_intervals, options.n_intervals_stage1
    if not options.auto_intervals:
        return n_base, n_stage1
    needed = math.ceil(T_F_HEADROOM * time_guess_s(polyline_length_m(path_xy), vehicle) / options.dt_max_s / INTERVAL_STEP) * INTERVAL_STEP
    n = min(max(n_base, needed), MAX_INTERVALS)
    return n, _stage1_intervals(n, options)


def _stage1_intervals(n: int, options: SolverOptions) -> int:
    """Stage 1's interval count for stage 2's ``n``: in the configured proportion, within the limits."""
    return min(MAX_INTERVALS, max(5, round(n * options.n_intervals_stage1 / options.n_intervals)))


class _Refused(Exception):
    """A floor that cannot be solved as posed; the message says why (the result is ``infeasible``)."""


def _time_grid(task: FloorTask, vehicle: VehicleProfile, obstacles: list[np.ndarray]) -> tuple[int, int, float, float]:
    """N, stage-1 N, and the bounds of t_f for this floor.

    ``t_f`` is at least the straight-line time at full speed and at most the smallest of the
    option ``t_f_max_s``, ``N * dt_max_s`` and the tunnelling bound (no step longer than
    ``TUNNELLING_STEP_FACTOR`` times the thinnest part). When the last two would not leave
    ``T_F_HEADROOM`` times the least time (a thin part on a long floor), N is raised in steps of 10
    up to 400; a floor whose caps still cannot hold the least time is refused.
    """
    options, start, goal = task.solver, task.start, task.goal
    n, n_stage1 = choose_intervals(np.asarray(task.path, dtype=float), vehicle, options)
    top_speed = max(vehicle.v_max_m_s, -vehicle.v_min_m_s)
    t_f_min_s = max(0.1, math.hypot(goal.x - start.x, goal.y - start.y) / top_speed)
    thinnest_m = _min_width_m(obstacles)

    def cap_s(intervals: int) -> float:
        return min(options.t_f_max_s, intervals * options.dt_max_s, TUNNELLING_STEP_FACTOR * intervals * thinnest_m / top_speed)

    if options.auto_intervals and cap_s(n) < T_F_HEADROOM * t_f_min_s < options.t_f_max_s:
        while n < MAX_INTERVALS and cap_s(n) < T_F_HEADROOM * t_f_min_s:
            n = min(MAX_INTERVALS, n + INTERVAL_STEP)
        n_stage1 = _stage1_intervals(n, options)
    if cap_s(n) < t_f_min_s:
        raise _Refused(
            f"the final time is capped at {cap_s(n):.3g} s (t_f_max_s, N * dt_max_s or steps no longer than the thinnest "
            f"obstacle), below the {t_f_min_s:.3g} s the straight line needs at full speed; raise n_intervals or t_f_max_s"
        )
    return n, n_stage1, t_f_min_s, cap_s(n)


class MissionPlan(BaseModel):
    """The chosen exits and one task per driven floor, ready to be solved anywhere."""

    model_config = ConfigDict(extra="forbid")

    exits: list[str]
    method: str
    vehicle: dict
    chosen_case: int | None
    floor_tasks: list[FloorTask]


def prepare_mission(
    building: Building,
    mission: Mission,
    *,
    vehicle: VehicleProfile | None = None,
    method: str = "hierarchical",
    exits: list[str] | None = None,
    openness: OpennessParameters | None = None,
    rule: str = "utopia",
    weights: RuleWeights | None = None,
    solver: SolverOptions | None = None,
) -> MissionPlan:
    """Choose (or evaluate the given) exits and build one :class:`FloorTask` per driven leg."""
    if method not in METHODS:
        raise ValueError(f"method {method!r} is not one of {', '.join(METHODS)}")
    vehicle = vehicle or VehicleProfile()
    if exits is None:
        selection = select_exits(building, mission, vehicle=vehicle, openness=openness, rule=rule, weights=weights)
        option, chosen_case = selection.chosen_option(), selection.chosen
    else:
        option, chosen_case = evaluate_plan(building, mission, exits, vehicle=vehicle, openness=openness), None
    radius_m = inflation_radius_m(building, vehicle)
    tasks = []
    for leg in option.legs:
        floor_map = prepare_floor(building.floor(leg.level), radius_m)
        aligned = None
        if method == "hierarchical":  # the baselines stay the paper's single attempts
            found = aligned_path(
                floor_gvd(floor_map), floor_map, (leg.from_pose.x, leg.from_pose.y), leg.from_pose.heading,
                (leg.to.x, leg.to.y), leg.to.heading, np.asarray(leg.path, dtype=float),
            )
            aligned = None if found is None else [tuple(point) for point in found.points.tolist()]
        tasks.append(
            FloorTask(
                level=leg.level,
                bounds=floor_map.bounds,
                raw_parts=[part.vertices.tolist() for part in floor_map.raw_parts],
                inflated_parts=[part.vertices.tolist() for part in floor_map.inflated_parts],
                inflation_radius_m=radius_m,
                start=StartState(
                    x=leg.from_pose.x, y=leg.from_pose.y, heading=leg.from_pose.heading, phi=getattr(leg.from_pose, "phi", 0.0)
                ),
                goal=GoalState(x=leg.to.x, y=leg.to.y, heading=leg.to.heading),
                path=[tuple(point) for point in leg.path],
                aligned_path=aligned,
                vehicle=vehicle.model_dump(),
                method=method,
                solver=solver or SolverOptions(),
            )
        )
    return MissionPlan(
        exits=list(option.exits), method=method, vehicle=vehicle.model_dump(), chosen_case=chosen_case, floor_tasks=tasks
    )


def _min_width_m(parts: list[np.ndarray]) -> float:
    """The thinnest extent of any part across its edge normals (its minimum width)."""
    widths = []
    for part in parts:
        edges = np.roll(part, -1, axis=0) - part
        normals = np.column_stack([edges[:, 1], -edges[:, 0]]) / np.linalg.norm(edges, axis=1, keepdims=True)
        projections = part @ normals.T
        widths.append(float(np.min(projections.max(axis=0) - projections.min(axis=0))))
    return min(widths) if widths else math.inf


def _centre_is_free(
    pose: StartState | GoalState, free_box: tuple[float, float, float, float], inflated: list[np.ndarray], vehicle: VehicleProfile
) -> bool:
    """Whether a pose's footprint centre is free in the inflated map (unknown heading: assumed so)."""
    if pose.heading is None:
        return True
    cx, cy = vehicle.footprint_centre(pose.x, pose.y, pose.heading)
    if not (free_box[0] <= cx <= free_box[2] and free_box[1] <= cy <= free_box[3]):
        return False
    return bool(path_clearance_m(np.array([[cx, cy]]), inflated, free_box)[0] > 0)


def _nothing_to_drive(start: StartState, goal: GoalState) -> bool:
    """The start already is the goal pose (within the verifier's tolerances) with the wheel straight.

    A zero-length leg, e.g. a mission that starts on the stop of the lift it leaves by: the
    vehicle stays where it is, J* is 0, and no OCP is solved (its least t_f would be reported).
    """
    if math.hypot(goal.x - start.x, goal.y - start.y) > POSE_TOLERANCE_M or abs(start.phi) > BOUND_TOLERANCE:
        return False
    if start.heading is None or goal.heading is None:
        return True
    return abs((goal.heading - start.heading + math.pi) % (2.0 * math.pi) - math.pi) <= HEADING_TOLERANCE_RAD


def _standing(task: FloorTask, vehicle: VehicleProfile) -> tuple[dict, dict] | None:
    """The one-node trajectory of a vehicle staying on its start, and its verification; None when it must drive.

    Its heading is the poses' when one is given. With both free it is, of ``STANDING_HEADINGS``
    directions, the one whose footprint the verifier passes with the most clearance from the raw
    obstacles and the floor's edge (heading 0 put the vehicle through a wall, and a check of the
    footprint centre proves nothing on a pre-inflated floor); when none fits, the OCP decides.
    """
    start, goal = task.start, task.goal
    given = next((heading for heading in (start.heading, goal.heading) if heading is not None), None)
    if given is not None:
        trajectory = _standing_trajectory(start, given)
        return trajectory, _verify(task, vehicle, trajectory)
    candidates = [_standing_trajectory(start, heading) for heading in np.linspace(0.0, 2.0 * math.pi, STANDING_HEADINGS, endpoint=False)]
    checked = [(trajectory, _verify(task, vehicle, trajectory)) for trajectory in candidates]
    fitting = [pair for pair in checked if pair[1]["passed"]]
    return max(fitting, key=lambda pair: pair[1]["min_clearance_m"]) if fitting else None


def _standing_trajectory(start: StartState, heading_rad: float) -> dict:
    """The one-node trajectory of a vehicle at rest on its start pose (``t = [0]``, no intervals)."""
    return {"t": [0.0], "x": [start.x], "y": [start.y], "v": [0.0], "a": [0.0], "theta": [heading_rad], "phi": [start.phi], "jerk": [], "omega": []}


def _pose(level: int, state: StartState | GoalState) -> dict:
    return {"level": level, **state.model_dump()}


def _solve_and_verify(
    task: FloorTask,
    vehicle: VehicleProfile,
    free_box: tuple[float, float, float, float],
    obstacles: list[np.ndarray],
    path_xy: np.ndarray,
    aligned_xy: np.ndarray | None,
) -> tuple[MethodOutcome, dict, dict]:
    """Run the task's method with these (inflated) obstacles, then verify against the raw ones."""
    options, start, goal = task.solver, task.start, task.goal
    # Sized from the task's GVD path for every method, so that all three share stage 2's NLP.
    n, n_stage1, t_f_min_s, t_f_max_s = _time_grid(task, vehicle, obstacles)
    instance = OcpInstance(
        bounds=task.bounds,
        free_box=free_box,
        vehicle=vehicle,
        start_xy=(start.x, start.y),
        start_heading_rad=start.heading,
        start_phi_rad=start.phi,
        goal_xy=(goal.x, goal.y),
        goal_heading_rad=goal.heading,
        obstacles=obstacles,
        t_f_min_s=t_f_min_s,
        t_f_max_s=t_f_max_s,
        margin_m=options.margin_m,
        w_time=options.stage1_time_weight,
    )
    outcome = solve_method(
        task.method,
        instance,
        path_xy,
        n_intervals=n,
        n_intervals_stage1=n_stage1,
        m_points=options.m_points,
        obstacle_model=options.obstacle_model,
        obstacle_slots=options.obstacle_slots,
        stage1_caps=IpoptCaps(**options.stage1.model_dump()),
        stage2_caps=IpoptCaps(**options.stage2.model_dump()),
        aligned_xy=aligned_xy,
    )
    trajectory = _trajectory(outcome.solution)
    verification = _verify(task, vehicle, trajectory)
    for alternative in outcome.alternatives:
        # The shorter of two stage-2 optima was refused: the other may pass (a docked end's corner).
        if verification["passed"]:
            break
        other = _trajectory(alternative)
        other_verification = _verify(task, vehicle, other)
        if other_verification["passed"]:
            logger.info("level %s: the shorter stage-2 answer failed the verifier; the other one passed", task.level)
            outcome, trajectory, verification = replace(outcome, solution=alternative), other, other_verification
    return outcome, trajectory, verification


def _trajectory(solution: OcpSolution) -> dict:
    """The result's ``trajectory``: states at the N + 1 nodes, controls per interval."""
    n = solution.controls.shape[1]
    return {
        "t": np.linspace(0.0, solution.t_f_s, n + 1).tolist(),
        **{name: solution.states[row].tolist() for row, name in enumerate(("x", "y", "v", "a", "theta", "phi"))},
        "jerk": solution.controls[0].tolist(),
        "omega": solution.controls[1].tolist(),
    }


def _verify(task: FloorTask, vehicle: VehicleProfile, trajectory: dict) -> dict:
    """The verifier's report on this floor's trajectory against its raw obstacles and poses, with its CPU time."""
    verify_started = time.process_time()
    verification = verify_trajectory(
        trajectory,
        vehicle=vehicle,
        raw_parts=[np.asarray(part, dtype=float) for part in task.raw_parts],
        bounds=task.bounds,
        start=task.start.model_dump(),
        goal=task.goal.model_dump(),
    )
    verification["cpu_time_s"] = time.process_time() - verify_started
    return verification


FIXED_GRID_NOTE = "the grid is fixed (auto_intervals is false): raise n_intervals or dt_max_s"
# IPOPT's "infeasible" means no feasible point near its iterates from this start, not a proof that none exists.
LOCAL_INFEASIBILITY_NOTE = "a local verdict: IPOPT found no feasible point from its start; another method or start may find one"

# An RK4 step's error falls like dt^5 (32x when dt halves); a refinement by a factor r must cut the
# verifier's defect by at least r^DEFECT_SHRINK_EXPONENT, or the defect is the model's, not the grid's.
DEFECT_SHRINK_EXPONENT = 3.0


def _coarse_grid(task: FloorTask, solution: OcpSolution, verification: dict) -> str | None:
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
    problems = verification["problems"]
    # A stage-2 tol looser than the verifier's defect tolerance leaves defects that no grid removes.
    if solution.status == "optimal" and _has_defect_problem(problems) and not _tol_too_loose(options):
        return f"RK4 defect over the verifier's tolerance at N = {n}"
    grid_cap_s = solution.t_f_max_s
    at_cap = solution.t_f_s >= (1.0 - 1e-3) * grid_cap_s and grid_cap_s < options.t_f_max_s
    if solution.status == "infeasible" and at_cap:
        return f"infeasible with t_f at the grid's cap of {grid_cap_s:.3g} s (N * dt_max_s or the tunnelling bound, N = {n})"
    return None


def _has_defect_problem(problems: list[str]) -> bool:
    return any(problem.startswith("dynamics defect") for problem in problems)


def _tol_too_loose(options: SolverOptions) -> bool:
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
    wall-time cap (docs/benchmarks.md, session 7).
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


def _with_intervals(task: FloorTask, n_intervals: int) -> FloorTask:
    """The task on a fixed grid of ``n_intervals`` (stage 1 in the configured proportion)."""
    options = task.solver
    solver = options.model_copy(update={"n_intervals": n_intervals, "n_intervals_stage1": _stage1_intervals(n_intervals, options), "auto_intervals": False})
    return task.model_copy(update={"solver": solver})


def solve_floor(task: dict) -> dict:
    """Solve one floor task (plain data in, a ``result.floors[*]`` dict out); never raises for a bad solve."""
    task_model = FloorTask.model_validate(task)
    wall_started = time.perf_counter()
    cpu_started = time.process_time()
    vehicle = VehicleProfile.model_validate(task_model.vehicle)
    options = task_model.solver
    x_min, y_min, x_max, y_max = task_model.bounds
    r = task_model.inflation_radius_m
    free_box = (x_min + r, y_min + r, x_max - r, y_max - r)
    inflated = [np.asarray(part, dtype=float) for part in task_model.inflated_parts]
    path_xy = np.asarray(task_model.path, dtype=float)
    start, goal = task_model.start, task_model.goal
    # A leg too short to turn on (turning round on a lift's stop) is guided by a loop instead.
    loop = turning_guide(path_xy, (start.x, start.y), start.heading, (goal.x, goal.y), goal.heading, vehicle, inflated, free_box)
    if loop is not None:
        logger.info("level %s: the path is too short to turn round on; guided by a loop", task_model.level)
        path_xy = loop
    box = corridor_box(path_xy, path_clearance_m(path_xy, inflated, free_box), options.corridor_pad_m)
    # Hierarchical's retry along the path held to the poses' headings. The corridor stays the GVD
    # path's: an obstacle the retry's answer meets outside it is caught like any other (all obstacles).
    aligned_xy = np.asarray(task_model.aligned_path, dtype=float) if task_model.aligned_path else None
    used = [inflated[i] for i in relevant_parts(inflated, box)]
    base = {
        "level": task_model.level,
        "from": _pose(task_model.level, task_model.start),
        "to": _pose(task_model.level, task_model.goal),
        "obstacles": {"total": len(inflated), "used": len(used)},
    }

    def without_solve(status: str, message: str | None, *, j_star: float | None = None, trajectory: dict | None = None, verification: dict | None = None) -> dict:
        """A result reached without an OCP solve: a refusal, or a vehicle that stays where it is."""
        if message:
            logger.info("level %s: %s", task_model.level, message)
        result = {
            **base,
            "status": status,
            "message": message,
            "j_star": j_star,
            "cpu_time_s": time.process_time() - cpu_started,
            "wall_time_s": time.perf_counter() - wall_started,
            "build_time_s": 0.0,
            "stages": [],
            "trajectory": trajectory,
            "verification": verification,
        }
        return FloorResult.model_validate(result).model_dump(by_alias=True)

    def refused(message: str) -> dict:
        """An ``infeasible`` result without a solve."""
        return without_solve("infeasible", message)

    steering_refusal = start_steering_refusal(start.phi, vehicle)
    if steering_refusal is not None:
        return refused(steering_refusal)
    for label, pose in (("start", start), ("goal", goal)):
        if not _centre_is_free(pose, free_box, inflated, vehicle):
            return refused(f"the {label} pose puts the footprint centre inside an inflated obstacle or too close to a wall")
    standing = _standing(task_model, vehicle) if _nothing_to_drive(start, goal) else None
    if standing is not None:
        trajectory, verification = standing
        if verification["passed"]:
            return without_solve("optimal", None, j_star=0.0, trajectory=trajectory, verification=verification)
        message = "the vehicle's pose fails the verifier: " + "; ".join(verification["problems"])
        return without_solve("error", message, trajectory=trajectory, verification=verification)
    prep_cpu_s = time.process_time() - cpu_started
    stages: list[StageResult] = []
    guess_cpu_s, attempt_first_stage = 0.0, 0

    def attempt(grid_task: FloorTask, grid_tag: str | None) -> tuple[MethodOutcome, dict, dict]:
        """Solve on this grid with the corridor's obstacles, then with every obstacle if the answer hit one left out.

        Once the corridor has missed an obstacle, longer grids constrain every obstacle from the
        start: each repeated the corridor's whole attempt and its miss, and one that then missed
        nothing was reported with every obstacle used.
        """
        nonlocal guess_cpu_s, attempt_first_stage, used
        attempt_first_stage = len(stages)
        obstacles = used
        tags = (["all obstacles"] if used is inflated else []) + ([grid_tag] if grid_tag else [])
        while True:
            outcome, trajectory, verification = _solve_and_verify(grid_task, vehicle, free_box, obstacles, path_xy, aligned_xy)
            suffix = f" ({', '.join(tags)})" if tags else ""
            stages.extend(stage.model_copy(update={"name": stage.name + suffix}) for stage in outcome.stages)
            guess_cpu_s += outcome.guess_cpu_time_s
            hit_obstacle = any(problem.startswith("footprint meets an obstacle") for problem in verification["problems"])
            if outcome.solution.status != "optimal" or not hit_obstacle or obstacles is inflated or len(used) == len(inflated):
                return outcome, trajectory, verification
            # An obstacle the corridor left out was hit: solve again with every obstacle constrained.
            logger.info("level %s: collision outside the corridor; solving again with all obstacles", task_model.level)
            obstacles = used = inflated
            tags = ["all obstacles", *tags]
            base["obstacles"]["used"] = len(inflated)

    model_error = grid_note = None
    try:
        outcome, trajectory, verification = attempt(task_model, None)
        grid_task = task_model
        while True:
            n_before = outcome.solution.controls.shape[1]
            refined_n = min(MAX_INTERVALS, 2 * n_before)
            reason = _coarse_grid(grid_task, outcome.solution, verification)
            if reason is None:
                break
            # A fixed grid (auto_intervals off) is the caller's choice, e.g. to compare methods at one N.
            refusal = FIXED_GRID_NOTE if not options.auto_intervals else refinement_refusal(task_model, n_before, stages, stages[attempt_first_stage:])
            if refusal is not None:
                grid_note = f"{reason}, not solved again on a longer grid: {refusal}"
                break
            # The grid, not the floor, stopped the solve: solve again with twice the intervals.
            logger.info("level %s: %s; solving again at N = %d", task_model.level, reason, refined_n)
            defect_before = verification["max_defect"]
            grid_task = _with_intervals(task_model, refined_n)
            outcome, trajectory, verification = attempt(grid_task, f"N = {refined_n}")
            shrink = defect_before / max(verification["max_defect"], 1e-300)
            expected = (refined_n / n_before) ** DEFECT_SHRINK_EXPONENT
            # Only a refined answer the verifier still refuses can be the model's fault: one it passes
            # is a valid trajectory, however the defect's maximum moved between two local optima.
            refused_again = not verification["passed"]
            if reason.startswith("RK4 defect") and outcome.solution.status == "optimal" and refused_again and shrink < expected:
                model_error = (
                    f"the RK4 defect shrank only {shrink:.1f}x ({defect_before:.2e} -> {verification['max_defect']:.2e}) "
                    f"from N = {n_before} to {refined_n}: not a grid effect"
                )
                break
    except _Refused as error:
        return refused(str(error))
    solution = outcome.solution
    status, message = solution.status, None
    if model_error:
        status, message = "error", model_error
    elif status == "optimal" and not verification["passed"]:
        status, message = "error", "IPOPT converged but the verifier refused the trajectory: " + "; ".join(verification["problems"])
        if _has_defect_problem(verification["problems"]) and _tol_too_loose(task_model.solver):
            message += (
                f" (solver.stage2.tol = {task_model.solver.stage2.tol:g} is looser than the verifier's defect tolerance"
                f" {DEFECT_TOLERANCE:g}: IPOPT closes the defects only to its tol; tighten it)"
            )
    elif status != "optimal":
        # An infeasible at the grid's cap has its grid note below; otherwise the verdict is IPOPT's, from its start.
        local = f" ({LOCAL_INFEASIBILITY_NOTE})" if status == "infeasible" and not grid_note else ""
        message = f"stage 2 ended with IPOPT status {solution.ipopt_status}{local}"
    if message and grid_note:
        message = f"{message} ({grid_note})"
    if message:
        logger.info("level %s: %s", task_model.level, message)
    result = FloorResult.model_validate(
        {
            **base,
            "status": status,
            "message": message,
            "j_star": solution.t_f_s if status == "optimal" else None,
            "cpu_time_s": prep_cpu_s + guess_cpu_s + sum(stage.cpu_time_s for stage in stages),
            "wall_time_s": time.perf_counter() - wall_started,
            "build_time_s": sum(stage.build_time_s for stage in stages),
            "stages": [stage.model_dump() for stage in stages],
            "trajectory": trajectory,
            "verification": verification,
        }
    )
    return result.model_dump(by_alias=True)


def assemble_result(plan: MissionPlan, floor_results: list[dict], backend: str) -> dict:
    """The DESIGN.md ``result``; ``j_star_total`` is null unless every floor is optimal."""
    all_optimal = all(floor["status"] == "optimal" for floor in floor_results)
    result = MissionResult(
        exits=list(plan.exits),
        method=plan.method,
        backend=backend,
        j_star_total=sum(floor["j_star"] for floor in floor_results) if all_optimal else None,
        cpu_time_s_total=sum(floor["cpu_time_s"] for floor in floor_results),
        vehicle=VehicleProfile.model_validate(plan.vehicle),
        floors=[FloorResult.model_validate(floor) for floor in floor_results],
    )
    return result.model_dump(mode="json", by_alias=True)


def undriveable_floors(result: dict) -> str | None:
    """Why a mission result cannot be driven: each floor that is not ``optimal``, with its status
    and message; None when every floor has its trajectory."""
    floors = [floor for floor in result["floors"] if floor["status"] != "optimal"]
    if not floors:
        return None
    return "; ".join(f"level {floor['level']} {floor['status']}" + (f": {floor['message']}" if floor.get("message") else "") for floor in floors)


def plan_mission(
    building: Building,
    mission: Mission,
    method: str = "hierarchical",
    vehicle: VehicleProfile | None = None,
    *,
    exits: list[str] | None = None,
    openness: OpennessParameters | None = None,
    rule: str = "utopia",
    weights: RuleWeights | None = None,
    solver: SolverOptions | None = None,
) -> dict:
    """Prepare, solve every floor in this process, and assemble the result (backend ``in-process``)."""
    plan = prepare_mission(
        building, mission, vehicle=vehicle, method=method, exits=exits, openness=openness, rule=rule, weights=weights, solver=solver
    )
    results = [solve_floor(task.model_dump()) for task in plan.floor_tasks]
    return assemble_result(plan, results, "in-process")

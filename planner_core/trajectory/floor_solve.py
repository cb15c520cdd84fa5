"""One floor's solve: the task's method on the corridor's obstacles, verified, refined where the grid failed.

DESIGN.md steps 7-8 for one floor, with what the paper leaves out. A floor's status is stage 2's
IPOPT outcome, except that a trajectory the independent verifier refuses is never ``optimal``
(``error``, with the verifier's problems). Only the obstacles near the path are constrained
(paper, "Obstacle Constraint Calculation"); an answer that meets one left out is solved again
with every obstacle ("(all obstacles)"). An answer the grid rather than the floor spoiled (see
:func:`~planner_core.trajectory.time_grid.coarse_grid`) is solved again on twice the intervals
("(N = 120)"), within :func:`~planner_core.trajectory.time_grid.refinement_refusal`. A leg whose
start already is its goal is not solved: the vehicle stays, J* 0. ``cpu_time_s`` is the process
CPU time of preparation, warm starts (parking routes' searches included) and stages; NLP builds and the verifier are reported apart.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field, replace

import numpy as np

from planner_core.map.building import Pose, StartPose
from planner_core.map.geometry import inflate_convex
from planner_core.selection.legs import start_steering_refusal
from planner_core.tasks import FloorResult, FloorTask, ObstacleCount, StageResult, Status, Trajectory, Verification
from planner_core.trajectory import time_grid
from planner_core.trajectory.corridor import corridor_box, path_clearance_m, relevant_parts
from planner_core.trajectory.end_manoeuvres import EndManoeuvres
from planner_core.trajectory.guides import turning_guide
from planner_core.trajectory.hierarchical import DiscStage1, MethodOutcome, solve_method
from planner_core.trajectory.ocp import IpoptCaps, OcpInstance, OcpSolution
from planner_core.trajectory.ocp.boxes import FreeSpace
from planner_core.trajectory.ocp.solve import BOX_ROUNDS, JOURNEY_BOX_ROUNDS
from planner_core.trajectory.parking import ParkingRoutes, RouteSource
from planner_core.trajectory.verify import BOUND_TOLERANCE, DEFECT_TOLERANCE, HEADING_TOLERANCE_RAD, POSE_TOLERANCE_M, verify_trajectory
from planner_core.vehicle import VehicleProfile

logger = logging.getLogger(__name__)

# Directions tried for a vehicle that stays on its start with both headings free.
STANDING_HEADINGS = 16
# IPOPT's "infeasible" means no feasible point near its iterates from this start, not a proof that none exists.
LOCAL_INFEASIBILITY_NOTE = "a local verdict: IPOPT found no feasible point from its start; another method or start may find one"
# An RK4 step's error falls like dt^5 (32x when dt halves); a refinement by a factor r must cut the
# verifier's defect by at least r^DEFECT_SHRINK_EXPONENT, or the defect is the model's, not the grid's.
DEFECT_SHRINK_EXPONENT = 3.0

FreeBox = tuple[float, float, float, float]
# Parking routes are searched only between poses at most this many least turning radii apart: a
# manoeuvre, not a journey (TPCAP's are 1.1-11.6 apart; the real buildings' legs 40-220, where a
# search of 2,500 expansions per radius found nothing and cost up to 3 s).
PARKING_REACH_RADII = 12.0
# The rectangle model's first stage 1 is the disc model's (hierarchical.DiscStage1) only with at most
# this many grown parts in the corridor: each iteration's cost grows with them (the depot's floors,
# 244-539 parts: 5.7-6.5 s and time-limit; the clinic's first leg, 117 parts: 0.66 s, J* 60.6 s
# against 78.1 s from the boxes' own stage 1).
DISC_STAGE1_MAX_PARTS = 150
# The rectangle's guide path is refused where it is narrower than the body by more than this [m]
# (the GVD's nodes sample the medial axis, so the narrowest point may fall between two of them).
NARROW_TOLERANCE_M = 0.01


def solve_floor(task: FloorTask) -> FloorResult:
    """Solve one floor; never raises for a bad solve (the result's status and message say what happened)."""
    return _FloorSolve(task).run()


def _centre_is_free(pose: Pose, free_box: FreeBox, inflated: list[np.ndarray], vehicle: VehicleProfile) -> bool:
    """Whether a pose's footprint centre is free in the inflated map (unknown heading: assumed so)."""
    if pose.heading is None:
        return True
    cx, cy = vehicle.footprint_centre(pose.x, pose.y, pose.heading)
    if not (free_box[0] <= cx <= free_box[2] and free_box[1] <= cy <= free_box[3]):
        return False
    return bool(path_clearance_m(np.array([[cx, cy]]), inflated, free_box)[0] > 0)


def _nothing_to_drive(start: StartPose, goal: Pose) -> bool:
    """The start already is the goal pose (within the verifier's tolerances) with the wheel straight.

    A zero-length leg, e.g. a mission that starts on the stop of the lift it leaves by: the
    vehicle stays where it is, J* is 0, and no OCP is solved (its least t_f would be reported).
    """
    if math.hypot(goal.x - start.x, goal.y - start.y) > POSE_TOLERANCE_M or abs(start.phi) > BOUND_TOLERANCE:
        return False
    if start.heading is None or goal.heading is None:
        return True
    return abs((goal.heading - start.heading + math.pi) % (2.0 * math.pi) - math.pi) <= HEADING_TOLERANCE_RAD


def _standing(task: FloorTask) -> tuple[Trajectory, Verification] | None:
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
        return trajectory, _verify(task, trajectory)
    candidates = [_standing_trajectory(start, heading) for heading in np.linspace(0.0, 2.0 * math.pi, STANDING_HEADINGS, endpoint=False)]
    checked = [(trajectory, _verify(task, trajectory)) for trajectory in candidates]
    fitting = [pair for pair in checked if pair[1].passed]
    return max(fitting, key=lambda pair: pair[1].min_clearance_m) if fitting else None


def _standing_trajectory(start: StartPose, heading_rad: float) -> Trajectory:
    """The one-node trajectory of a vehicle at rest on its start pose (``t = [0]``, no intervals)."""
    return Trajectory(t=[0.0], x=[start.x], y=[start.y], v=[0.0], a=[0.0], theta=[float(heading_rad)], phi=[start.phi], jerk=[], omega=[])


def _trajectory(solution: OcpSolution) -> Trajectory:
    """The result's ``trajectory``: states at the N + 1 nodes, controls per interval.

    Not validated here: a diverged answer (NaN) must reach the verifier, which refuses it, and a
    later attempt may replace it; the floor's result validates the trajectory it keeps.
    """
    n = solution.controls.shape[1]
    return Trajectory.model_construct(
        t=np.linspace(0.0, solution.t_f_s, n + 1).tolist(),
        **{name: solution.states[row].tolist() for row, name in enumerate(("x", "y", "v", "a", "theta", "phi"))},
        jerk=solution.controls[0].tolist(),
        omega=solution.controls[1].tolist(),
    )


def _verify(task: FloorTask, trajectory: Trajectory) -> Verification:
    """The verifier's report on this floor's trajectory against its raw obstacles and poses, with its CPU time."""
    verify_started = time.process_time()
    verification = verify_trajectory(
        trajectory,
        vehicle=task.vehicle,
        raw_parts=[np.asarray(part, dtype=float) for part in task.raw_parts],
        bounds=task.bounds,
        start=task.start,
        goal=task.goal,
    )
    return verification.model_copy(update={"cpu_time_s": time.process_time() - verify_started})


@dataclass
class _Answer:
    """One attempt's outcome with its trajectory and the verifier's report."""

    outcome: MethodOutcome
    trajectory: Trajectory
    verification: Verification


@dataclass
class _FloorSolve:
    """The state of one floor's solve: its corridor, the stages so far and the time they took."""

    task: FloorTask
    wall_started: float = field(default_factory=time.perf_counter)
    cpu_started: float = field(default_factory=time.process_time)
    stages: list[StageResult] = field(default_factory=list)
    guess_cpu_s: float = 0.0
    grid_intervals: int = 0  # N of the latest grid solved on
    attempt_first_stage: int = 0

    def __post_init__(self) -> None:
        task = self.task
        x_min, y_min, x_max, y_max = task.bounds
        r = task.inflation_radius_m
        self.free_box: FreeBox = (x_min + r, y_min + r, x_max - r, y_max - r)
        self.inflated = [np.asarray(part, dtype=float) for part in task.inflated_parts]
        self.path_xy = np.asarray(task.path, dtype=float)
        start, goal = task.start, task.goal
        # A leg too short to turn on (turning round on a lift's stop) is guided by a loop instead.
        loop = turning_guide(
            self.path_xy, (start.x, start.y), start.heading, (goal.x, goal.y), goal.heading, task.vehicle, self.inflated, self.free_box
        )
        if loop is not None:
            logger.info("level %s: the path is too short to turn round on; guided by a loop", task.level)
            self.path_xy = loop
        box = corridor_box(self.path_xy, path_clearance_m(self.path_xy, self.inflated, self.free_box), task.solver.corridor_pad_m)
        # Hierarchical's retry along the path held to the poses' headings. The corridor stays the GVD
        # path's: an obstacle the retry's answer meets outside it is caught like any other (all obstacles).
        self.aligned_xy = np.asarray(task.aligned_path, dtype=float) if task.aligned_path else None
        self.rectangle = task.solver.collision_model == "rectangle"
        self.space: FreeSpace | None = None
        self.routes: RouteSource | None = None
        self.disc_parts: tuple[list[np.ndarray], FreeBox] | None = None
        # Poses at most PARKING_REACH_RADII apart: a manoeuvre, not a journey.
        self.manoeuvre = math.hypot(goal.x - start.x, goal.y - start.y) <= PARKING_REACH_RADII * task.vehicle.min_turning_radius_m
        if self.rectangle:
            # The real body in free boxes (planner_core.trajectory.ocp.boxes): the raw parts, all of
            # them (each box's growth looks only at those within its reach), on the floor's bounds,
            # prepared once for every solve's boxes and the parking routes.
            self.solve_box: FreeBox = task.bounds
            self.used = [np.asarray(part, dtype=float) for part in task.raw_parts]
            self.space = FreeSpace(self.used, task.bounds)
            # Routes with cusps for hierarchical's warm starts and the grid's size (parking, docking).
            if task.method == "hierarchical":
                self.routes = self._parking_routes(self.space)
                self.disc_parts = self._disc_parts(box)
        else:
            self.solve_box = self.free_box
            self.used = [self.inflated[i] for i in relevant_parts(self.inflated, box)]
        # The rectangle model constrains the raw parts: the counts are theirs.
        self.obstacles = ObstacleCount(total=len(self.used) if self.rectangle else len(self.inflated), used=len(self.used))

    def _parking_routes(self, space: FreeSpace) -> RouteSource | None:
        """The real body's routes from start to goal, searched when asked for: for poses at most ``PARKING_REACH_RADII``
        apart, with both headings, a parking manoeuvre's (:class:`~planner_core.trajectory.parking.ParkingRoutes`);
        farther apart, the path with a manoeuvre at each end that faces away from it
        (:class:`~planner_core.trajectory.end_manoeuvres.EndManoeuvres`)."""
        start, goal, vehicle = self.task.start, self.task.goal, self.task.vehicle
        if not self.manoeuvre:
            ends = ((start.x, start.y, start.heading), (goal.x, goal.y, goal.heading))
            return EndManoeuvres(self.path_xy, *ends, vehicle, space, self.task.solver.m_points)
        if start.heading is None or goal.heading is None:
            return None
        return ParkingRoutes((start.x, start.y, start.heading), (goal.x, goal.y, goal.heading), vehicle, space)

    def _disc_parts(self, corridor: FreeBox) -> tuple[list[np.ndarray], FreeBox] | None:
        """The disc model's obstacles in the corridor (raw parts grown by the half-diagonal) and free box, for a first
        stage 1 with them (:meth:`_disc_grid`): on a manoeuvre whose poses' discs are free, with at most ``DISC_STAGE1_MAX_PARTS`` in the
        corridor. Not on journeys: there it shortened J* (the clinic's first leg 78.1 -> 60.6 s, the office's
        first 31.3 -> 26.7 s) but failed on others after 80 iterations, and the real buildings' median CPU
        rose from 0.40 to 0.52 s."""
        task, vehicle = self.task, self.task.vehicle
        if not self.manoeuvre or task.inflation_radius_m == 0.0:  # pre-inflated: no raw parts to grow
            return None
        r = vehicle.half_diagonal_m
        x_min, y_min, x_max, y_max = task.bounds
        free_box = (x_min + r, y_min + r, x_max - r, y_max - r)
        grown = [inflate_convex(part, r) for part in self.used]
        if not all(_centre_is_free(pose, free_box, grown, vehicle) for pose in (task.start, task.goal)):
            return None
        near = [grown[i] for i in relevant_parts(grown, corridor)]
        return (near, free_box) if len(near) <= DISC_STAGE1_MAX_PARTS else None

    def _disc_grid(self, grid_task: FloorTask) -> DiscStage1 | None:
        """The disc model's stage 1 on the grid and t_f cap the disc model would have on this floor (its tunnelling bound
        included): the rectangle's floor grid is sized for the parking routes' drives. None where there is no disc
        stage 1, or where the disc's caps cannot hold the least time (the rectangle's may)."""
        if self.disc_parts is None:
            return None
        obstacles, free_box = self.disc_parts
        try:
            _, n_stage1, _, t_f_max_s = time_grid.time_grid(grid_task, obstacles)
        except time_grid.GridRefusal:
            return None
        return DiscStage1(obstacles, free_box, n_stage1, t_f_max_s)

    def _too_narrow(self) -> str | None:
        """Why the rectangle cannot follow its guide, if it cannot: the GVD path's narrowest node (twice its clearance
        from the raw obstacles) is narrower than the body. The task's GVD path (not a turning loop), its end links
        and the nodes within a body length of either pose left out: near a pose backed against a wall a node's
        clearance is the pose's, not a passage's."""
        task, vehicle = self.task, self.task.vehicle
        nodes = np.asarray(task.path, dtype=float)[1:-1]
        body_m = vehicle.wheelbase_m + vehicle.front_overhang_m + vehicle.rear_overhang_m
        ends = np.array([(task.start.x, task.start.y), (task.goal.x, task.goal.y)])
        nodes = nodes[np.linalg.norm(nodes[:, None, :] - ends[None, :, :], axis=2).min(axis=1) > body_m] if len(nodes) else nodes
        if len(nodes) == 0:
            return None
        widths_m = 2.0 * path_clearance_m(nodes, self.used, task.bounds)
        tightest = int(np.argmin(widths_m))
        width_m = float(widths_m[tightest])
        if width_m >= vehicle.width_m - NARROW_TOLERANCE_M:
            return None
        x_m, y_m = nodes[tightest]
        return (
            f"the shortest guide path narrows to {width_m:.2f} m at ({x_m:.2f}, {y_m:.2f}): too narrow for the vehicle's "
            f"rectangle, {vehicle.width_m:g} m wide"
        )

    def _route_cpu_s(self) -> float:
        """The CPU time the parking routes' searches took (they run when a grid or stage 1 first asks for a route)."""
        return 0.0 if self.routes is None else self.routes.cpu_time_s

    def run(self) -> FloorResult:
        """Refuse what cannot be solved, stay where nothing is to be driven, else solve and refine."""
        task, start, goal = self.task, self.task.start, self.task.goal
        steering_refusal = start_steering_refusal(start.phi, task.vehicle)
        if steering_refusal is not None:
            return self._without_solve("infeasible", steering_refusal)
        for label, pose in (("start", start), ("goal", goal)):
            if (
                self.space is not None
                and pose.heading is not None
                and not self.space.body_is_free(task.vehicle, pose.x, pose.y, pose.heading)
            ):
                return self._without_solve(
                    "infeasible", f"the vehicle's rectangle at the {label} pose overlaps an obstacle or the floor's edge"
                )
            if not self.rectangle and not _centre_is_free(pose, self.free_box, self.inflated, task.vehicle):
                return self._without_solve(
                    "infeasible", f"the {label} pose puts the footprint centre inside an inflated obstacle or too close to a wall"
                )
        narrow = self._too_narrow() if self.rectangle else None
        if narrow is not None:
            return self._without_solve("infeasible", narrow)
        standing = _standing(task) if _nothing_to_drive(start, goal) else None
        if standing is not None:
            trajectory, verification = standing
            if verification.passed:
                return self._without_solve("optimal", None, j_star=0.0, trajectory=trajectory, verification=verification)
            message = "the vehicle's pose fails the verifier: " + "; ".join(verification.problems)
            return self._without_solve("error", message, trajectory=trajectory, verification=verification)
        prep_cpu_s = time.process_time() - self.cpu_started
        try:
            answer, model_error, grid_note = self._solve_refining()
        except time_grid.GridRefusal as error:
            return self._without_solve("infeasible", str(error))
        return self._result(answer, prep_cpu_s, model_error, grid_note)

    def _without_solve(
        self,
        status: Status,
        message: str | None,
        *,
        j_star: float | None = None,
        trajectory: Trajectory | None = None,
        verification: Verification | None = None,
    ) -> FloorResult:
        """A result reached without an OCP solve: a refusal, or a vehicle that stays where it is."""
        if message:
            logger.info("level %s: %s", self.task.level, message)
        return self._floor_result(
            status=status,
            message=message,
            j_star=j_star,
            cpu_time_s=time.process_time() - self.cpu_started,
            build_time_s=0.0,
            stages=[],
            trajectory=trajectory,
            verification=verification,
        )

    def _floor_result(self, **fields: object) -> FloorResult:
        task = self.task
        return FloorResult.model_validate(
            {
                "level": task.level,
                "from": task.start.model_copy(update={"level": task.level}),
                "to": task.goal.model_copy(update={"level": task.level}),
                "obstacles": self.obstacles,
                "wall_time_s": time.perf_counter() - self.wall_started,
                **fields,
            }
        )

    def _solve_and_verify(self, grid_task: FloorTask, obstacles: list[np.ndarray]) -> _Answer:
        """Run the task's method with these (inflated) obstacles, then verify against the raw ones."""
        options, start, goal = grid_task.solver, grid_task.start, grid_task.goal
        # Sized from the task's GVD path for every method, so that all three share stage 2's NLP.
        # The boxes hold both ends of every interval: no step can jump an obstacle, so no tunnelling bound.
        n, n_stage1, t_f_min_s, t_f_max_s = time_grid.time_grid(grid_task, [] if self.rectangle else obstacles, self.routes)
        self.grid_intervals = n
        instance = OcpInstance(
            bounds=grid_task.bounds,
            free_box=self.solve_box,
            vehicle=grid_task.vehicle,
            start_xy=(start.x, start.y),
            start_heading_rad=start.heading,
            start_phi_rad=start.phi,
            goal_xy=(goal.x, goal.y),
            goal_heading_rad=goal.heading,
            obstacles=obstacles,
            t_f_min_s=t_f_min_s,
            t_f_max_s=t_f_max_s,
            margin_m=options.margin_m,
            free_space=self.space,
            w_time=options.stage1_time_weight,
            box_rounds=BOX_ROUNDS if self.manoeuvre else JOURNEY_BOX_ROUNDS,
        )
        outcome = solve_method(
            grid_task.method,
            instance,
            self.path_xy,
            n_intervals=n,
            n_intervals_stage1=n_stage1,
            m_points=options.m_points,
            obstacle_model=options.obstacle_model,
            obstacle_slots=options.obstacle_slots,
            stage1_caps=IpoptCaps(**options.stage1.model_dump()),
            stage2_caps=IpoptCaps(**options.stage2.model_dump()),
            aligned_xy=self.aligned_xy,
            collision_model=options.collision_model,
            routes=self.routes,
            stage2_grid=time_grid.Stage2Grid(options.dt_max_s, options.n_intervals) if self.rectangle and options.auto_intervals else None,
            disc_stage1=self._disc_grid(grid_task),
        )
        trajectory = _trajectory(outcome.solution)
        answer = _Answer(outcome, trajectory, _verify(grid_task, trajectory))
        for alternative in outcome.alternatives:
            # The shorter of two stage-2 optima was refused: the other may pass (a docked end's corner).
            if answer.verification.passed:
                break
            other = _trajectory(alternative)
            other_verification = _verify(grid_task, other)
            if other_verification.passed:
                logger.info("level %s: the shorter stage-2 answer failed the verifier; the other one passed", grid_task.level)
                answer = _Answer(replace(outcome, solution=alternative), other, other_verification)
        return answer

    def _attempt(self, grid_task: FloorTask, grid_tag: str | None) -> _Answer:
        """Solve on this grid with the corridor's obstacles, then with every obstacle if the answer hit one left out.

        Once the corridor has missed an obstacle, longer grids constrain every obstacle from the
        start: each repeated the corridor's whole attempt and its miss, and one that then missed
        nothing was reported with every obstacle used.
        """
        self.attempt_first_stage = len(self.stages)
        obstacles = self.used
        tags = (["all obstacles"] if self.used is self.inflated else []) + ([grid_tag] if grid_tag else [])
        while True:
            answer = self._solve_and_verify(grid_task, obstacles)
            suffix = f" ({', '.join(tags)})" if tags else ""
            self.stages.extend(stage.model_copy(update={"name": stage.name + suffix}) for stage in answer.outcome.stages)
            self.guess_cpu_s += answer.outcome.guess_cpu_time_s
            hit_obstacle = any(problem.startswith("footprint meets an obstacle") for problem in answer.verification.problems)
            if (
                answer.outcome.solution.status != "optimal"
                or not hit_obstacle
                or obstacles is self.inflated
                or self.rectangle  # every raw part already, in boxes
                or len(self.used) == len(self.inflated)
            ):
                return answer
            # An obstacle the corridor left out was hit: solve again with every obstacle constrained.
            logger.info("level %s: collision outside the corridor; solving again with all obstacles", grid_task.level)
            obstacles = self.used = self.inflated
            tags = ["all obstacles", *tags]
            self.obstacles = ObstacleCount(total=len(self.inflated), used=len(self.inflated))

    def _solve_refining(self) -> tuple[_Answer, str | None, str | None]:
        """The answer on the first grid, or on longer ones while the grid is at fault; with why refinement stopped."""
        task = self.task
        answer = self._attempt(task, None)
        grid_task = task
        while True:
            # Twice the floor's grid (stage 2's may have been fitted to stage 1's answer, time_grid.Stage2Grid).
            n_before = max(answer.outcome.solution.controls.shape[1], self.grid_intervals)
            refined_n = min(time_grid.MAX_INTERVALS, 2 * n_before)
            reason = time_grid.coarse_grid(grid_task, answer.outcome.solution, answer.verification)
            if reason is None:
                return answer, None, None
            # A fixed grid (auto_intervals off) is the caller's choice, e.g. to compare methods at one N.
            refusal = (
                time_grid.FIXED_GRID_NOTE
                if not task.solver.auto_intervals
                else time_grid.refinement_refusal(task, n_before, self.stages, self.stages[self.attempt_first_stage :])
            )
            if refusal is not None:
                return answer, None, f"{reason}, not solved again on a longer grid: {refusal}"
            # The grid, not the floor, stopped the solve: solve again with twice the intervals.
            logger.info("level %s: %s; solving again at N = %d", task.level, reason, refined_n)
            defect_before = answer.verification.max_defect
            grid_task = time_grid.with_intervals(task, refined_n)
            answer = self._attempt(grid_task, f"N = {refined_n}")
            defect_after = answer.verification.max_defect
            shrink = defect_before / max(defect_after, 1e-300)
            expected = (refined_n / n_before) ** DEFECT_SHRINK_EXPONENT
            # Only a refined answer the verifier still refuses can be the model's fault: one it passes
            # is a valid trajectory, however the defect's maximum moved between two local optima.
            refused_again = not answer.verification.passed
            if reason.startswith("RK4 defect") and answer.outcome.solution.status == "optimal" and refused_again and shrink < expected:
                model_error = (
                    f"the RK4 defect shrank only {shrink:.1f}x ({defect_before:.2e} -> {defect_after:.2e}) "
                    f"from N = {n_before} to {refined_n}: not a grid effect"
                )
                return answer, model_error, None

    def _result(self, answer: _Answer, prep_cpu_s: float, model_error: str | None, grid_note: str | None) -> FloorResult:
        """The floor's result from its last answer: its status and why it is not ``optimal``."""
        task, solution, verification = self.task, answer.outcome.solution, answer.verification
        status, message = solution.status, None
        if model_error:
            status, message = "error", model_error
        elif status == "optimal" and not verification.passed:
            status, message = "error", "IPOPT converged but the verifier refused the trajectory: " + "; ".join(verification.problems)
            if time_grid.has_defect_problem(verification) and time_grid.tol_too_loose(task.solver):
                message += (
                    f" (solver.stage2.tol = {task.solver.stage2.tol:g} is looser than the verifier's defect tolerance"
                    f" {DEFECT_TOLERANCE:g}: IPOPT closes the defects only to its tol; tighten it)"
                )
        elif status != "optimal":
            # An infeasible at the grid's cap has its grid note below; otherwise the verdict is IPOPT's, from its start.
            local = f" ({LOCAL_INFEASIBILITY_NOTE})" if status == "infeasible" and not grid_note else ""
            message = f"stage 2 ended with IPOPT status {solution.ipopt_status}{local}"
        if message and grid_note:
            message = f"{message} ({grid_note})"
        if message:
            logger.info("level %s: %s", task.level, message)
        return self._floor_result(
            status=status,
            message=message,
            j_star=solution.t_f_s if status == "optimal" else None,
            cpu_time_s=prep_cpu_s + self.guess_cpu_s + self._route_cpu_s() + sum(stage.cpu_time_s for stage in self.stages),
            build_time_s=sum(stage.build_time_s for stage in self.stages),
            stages=self.stages,
            trajectory=answer.trajectory.model_dump(),
            verification=verification,
        )

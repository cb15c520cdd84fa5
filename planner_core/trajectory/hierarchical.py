"""Hierarchical trajectory optimisation (paper, Sec. III-B) and the two baselines it is compared with.

Methods (the paper's names in brackets), all sharing stage 2's exact NLP (same N, obstacles,
margin, caps) so that the comparison is fair:

* ``"hierarchical"`` (M0): stage 1, the simplified model at low precision (1e-3) with the smoothed
  ``integral |v| dt`` objective, from a warm start along the GVD path
  (:func:`planner_core.trajectory.warm_start.path_guess`); then stage 2, the full model at high
  precision (1e-6), minimum ``t_f``, from stage 1's answer interpolated onto its grid;
* ``"direct"`` (M1): stage 2 alone from the same kind of guess on the straight segment;
* ``"two-stage"`` (M2): stage 1 from the straight-segment guess, then stage 2.

Departure, hierarchical only (the baselines stay the paper's single attempts): stage 1 is retried
where its first attempt has no optimum, in this order (:class:`_MethodRun`): when the first gear
misses the poses' headings by more than ``GEAR_RETRY_MISFIT_RAD`` it gets only
``GEAR_RETRY_ITERATIONS``, then the other gear, the gear-change guess and the first gear resumed
are tried; then the guess with a relaxed steering rate and (for a gear that was not doubtful) the
other gear; then, with fresh caps, the straight segment's guess, and the path held to the poses'
headings when driving it could be quicker than every optimum so far. Why: the gear chosen from the
headings alone misjudges starts facing across the path, tight corners make the guess crawl, and
some goals are reached only round the far end of the racks (docs/benchmarks.md). The optimum of
the shortest ``t_f`` goes on to stage 2; when the aligned path and another attempt both converged,
stage 2 runs from each and the shorter answer wins, since stage 1's ``t_f`` ranked such a pair
wrong. With no optimum, the first gear's last warm start goes to stage 2.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any, NamedTuple, TypeVar

import numpy as np

from planner_core.map.geometry import polyline_length_m
from planner_core.tasks import METHODS, StageResult
from planner_core.trajectory.gear_change import gear_change_guess, gear_change_start_reverse
from planner_core.trajectory.lower_bound import s_curve_min_time_s
from planner_core.trajectory.ocp import (
    IpoptCaps,
    OcpGuess,
    OcpInstance,
    OcpSolution,
    OcpStructure,
    n_slots_for,
    n_vertices_bucket,
    solve_ocp,
)
from planner_core.trajectory.parking import Route, RouteSource, route_guess
from planner_core.trajectory.warm_start import (
    GUESS_STEERING_RATE_FACTOR,
    full_guess_from_simple,
    path_gear_misfits_rad,
    path_guess,
)

if TYPE_CHECKING:
    from planner_core.trajectory.time_grid import Stage2Grid

__all__ = [
    "ALIGNED_PATH_TAG",
    "FRESH_CAPS_TAGS",
    "GEAR_RETRY_ITERATIONS",
    "GEAR_RETRY_MISFIT_RAD",
    "STRAIGHT_GUESS_TAG",
    "MethodOutcome",
    "solve_method",
]

# The gear chosen from the poses' headings alone misjudges starts facing across the path: there
# stage 1 laboured or failed and settled in the wrong gear's optimum, while in the right gear it
# converged within a few dozen iterations. So a gear whose headings miss the poses' by more than
# GEAR_RETRY_MISFIT_RAD in total gets GEAR_RETRY_ITERATIONS before the alternatives are tried,
# each with as many (docs/benchmarks.md).
GEAR_RETRY_ITERATIONS = 80
GEAR_RETRY_MISFIT_RAD = math.pi / 2
# The name tags of stage 1's last resorts, which have caps of their own (the grid refinement's bound counts them).
ALIGNED_PATH_TAG = "(aligned path)"
STRAIGHT_GUESS_TAG = "(straight guess)"
ROUTE_TAG = "(parking route)"
DISC_TAG = "(disc)"
# Stage 2 from the first guess along the path, raced against a parking route that converged.
PATH_GUESS_TAG = "(path guess)"
# Stage 1 from a parking route converged within 30-70 iterations on TPCAP, and spent 120-300 where it
# ended infeasible: each route gets this many, so that the others and the GVD guesses keep some of the caps.
ROUTE_ITERATIONS = 150
FRESH_CAPS_TAGS = (ALIGNED_PATH_TAG, STRAIGHT_GUESS_TAG)
# A warm start, or None where none could be made (the gear-change guess).
_Guess = TypeVar("_Guess", bound=OcpGuess | None)


@dataclass
class MethodOutcome:
    """The last stage's solution, every stage's report and the CPU time spent on warm starts;
    ``alternatives`` are the other optimal stage-2 answers, shortest first, for a caller whose
    verifier refuses ``solution``."""

    solution: OcpSolution
    stages: list[StageResult]
    guess_cpu_time_s: float
    alternatives: tuple[OcpSolution, ...] = ()


def _aligned_could_be_quicker(path_xy: np.ndarray, instance: OcpInstance, answers: list[OcpSolution]) -> bool:
    """Whether stage 1 should try the aligned path: its least drive time fits the grid's t_f cap
    (the shortest path sized the grid; a longer detour waits for a longer one) and is below every
    stage-1 optimum found so far (none, or a slow reverse into an aisle).

    The least time is the jerk-limited one from rest to rest at full speed along the GVD polyline
    (:func:`~planner_core.trajectory.lower_bound.s_curve_min_time_s`). It is no strict bound for stage 1, whose
    model has no jerk limit and whose trajectory cuts the polyline's corners, but a looser one ran
    the attempt for nothing on floors where it gained no J* (docs/benchmarks.md)."""
    vehicle = instance.vehicle
    least_s = s_curve_min_time_s(polyline_length_m(path_xy), vehicle.v_max_m_s, vehicle.a_max_m_s2, vehicle.jerk_max_m_s3)
    quickest_s = min((answer.t_f_s for answer in answers if answer.status == "optimal"), default=math.inf)
    return least_s <= instance.t_f_max_s and least_s < quickest_s


def _left_after(caps: IpoptCaps, spent: list[OcpSolution]) -> IpoptCaps:
    """What is left of a stage's caps after these attempts."""
    return caps.left_after(sum(s.iterations for s in spent), sum(s.cpu_time_s for s in spent), sum(s.wall_time_s for s in spent))


def _report(name: str, solution: OcpSolution) -> StageResult:
    """The result's ``stages[*]`` entry: the solution's statistics under the stage's name."""
    return StageResult(name=name, **{field: getattr(solution, field) for field in StageResult.model_fields if field != "name"})


@dataclass(frozen=True)
class DiscStage1:
    """The disc model's obstacles (raw parts grown by the half-diagonal) and free box, for the rectangle's first stage 1,
    with the disc model's own stage-1 grid and t_f cap for them (the rectangle's floor grid is sized for parking
    routes and has no tunnelling bound)."""

    obstacles: list[np.ndarray]
    free_box: tuple[float, float, float, float]
    n_intervals: int
    t_f_max_s: float


class _Stage2Start(NamedTuple):
    """Where stage 2 starts from: its stage name, a simplified-model trajectory, the goal heading that ends on, and
    whether it is a stage-1 optimum (else a warm start, whose t_f foretells little)."""

    name: str
    trajectory: OcpGuess
    goal_heading_rad: float | None
    converged: bool = False


class _MethodRun:
    """One method's attempts on one floor, in order: the instance as the latest guess left it, the
    stage reports so far, stage 1's answers (what is spent of its caps) and the warm starts' CPU time.

    Each guess along a path rewrites the goal heading to the equivalent (``2 pi k`` away) its own
    end arrives at, and the attempt from it is solved with that heading; ``instance`` is replaced
    with :func:`dataclasses.replace`, never changed, so the caller's stays as given.
    """

    def __init__(
        self,
        instance: OcpInstance,
        guide_xy: np.ndarray,
        m_guide: int,
        stage1: OcpStructure,
        stage1_caps: IpoptCaps,
        routes: RouteSource | None = None,
        disc_stage1: DiscStage1 | None = None,
        obstacle_slots: int = 1,
    ) -> None:
        self.instance = instance
        self.routes = routes
        self.disc_stage1, self.obstacle_slots = disc_stage1, obstacle_slots
        self.guide_xy = guide_xy
        self.m_guide = m_guide
        self.stage1 = stage1
        self.stage1_caps = stage1_caps
        self.stages: list[StageResult] = []
        self.attempts: list[tuple[OcpSolution, float | None]] = []  # stage 1's answers and the goal heading each guess ended on
        started = time.process_time()
        # The gear is decided once, from the poses as given: each guess rewrites the goal heading to
        # its equivalent, and on a tie the rounding of the rewritten one could flip a later decision.
        self.forward_misfit_rad, self.reverse_misfit_rad = path_gear_misfits_rad(
            guide_xy, m_guide, instance.start_heading_rad, instance.goal_heading_rad
        )
        self.first_reverse = self.reverse_misfit_rad < self.forward_misfit_rad
        self.guess_cpu_s = time.process_time() - started
        # The first gear's latest guess (the retry at the other steering rate replaces it) and the goal heading it ends on.
        # The rectangle model's first guess is driven at the relaxed rate: its boxes hold each node near
        # the guess's, so the crawl through the GVD path's corners at the true rate held the answer to
        # it (the office's first mission: J* 56.8 s from the true rate's guess, 33.8 s from the relaxed one).
        self.first_rate_factor = GUESS_STEERING_RATE_FACTOR if stage1.rectangle else 1.0
        self.guess = self.guess_along_guide(self.first_rate_factor, self.first_reverse)
        self.first_gear_goal_rad = self.instance.goal_heading_rad
        self.other_gear_name = f"stage-1 ({'forward' if self.first_reverse else 'reverse'} guess)"

    def _set_goal_heading(self, goal_heading_rad: float | None) -> None:
        """The instance from now on: a copy with this goal heading."""
        self.instance = replace(self.instance, goal_heading_rad=goal_heading_rad)

    def timed_guess(self, build: Callable[[], _Guess]) -> _Guess:
        """A stage-1 warm start (or None); the goal heading becomes its end's equivalent, and its CPU time counts."""
        started = time.process_time()
        guess = build()
        if guess is not None and self.instance.goal_heading_rad is not None:
            self._set_goal_heading(float(guess.states[2, -1]))
        self.guess_cpu_s += time.process_time() - started
        return guess

    def along_guide(self) -> dict[str, Any]:
        """What every stage-1 guess along the guide is built from (the goal heading as it stands now)."""
        return {
            "start_heading_rad": self.instance.start_heading_rad,
            "start_phi_rad": self.instance.start_phi_rad,
            "goal_heading_rad": self.instance.goal_heading_rad,
            "vehicle": self.instance.vehicle,
            "n_intervals": self.stage1.n_intervals,
            "m_points": self.m_guide,
            "t_f_max_s": self.instance.t_f_max_s,
        }

    def guess_along_guide(self, steering_rate_factor: float, reverse: bool) -> OcpGuess:
        """The warm start along the guide in one gear."""
        return self.timed_guess(
            lambda: path_guess(self.guide_xy, **self.along_guide(), steering_rate_factor=steering_rate_factor, reverse=reverse)
        )

    def answers(self) -> list[OcpSolution]:
        """Stage 1's answers so far."""
        return [answer for answer, _ in self.attempts]

    def caps_left(self) -> IpoptCaps:
        """What is left of stage 1's caps."""
        return _left_after(self.stage1_caps, self.answers())

    def has_optimum(self) -> bool:
        """Whether some stage-1 attempt is optimal."""
        return any(answer.status == "optimal" for answer, _ in self.attempts)

    def room_left(self) -> bool:
        """Whether stage 1's caps leave room for another attempt."""
        return self.caps_left().exhausted_status() is None

    def go_on(self) -> bool:
        """Whether no attempt has an optimum yet and stage 1's caps leave room for another."""
        return not self.has_optimum() and self.room_left()

    def attempt(self, name: str, guess: OcpGuess, max_iter: int | None = None, *, afresh: bool = False) -> OcpSolution:
        """Stage 1 from ``guess`` within what is left of its caps (all of them ``afresh``), at most ``max_iter``."""
        caps = self.stage1_caps if afresh else self.caps_left()
        if max_iter is not None:
            caps = replace(caps, max_iter=min(caps.max_iter, max_iter))
        # Only caps that recur from floor to floor (the first attempt's, or all of them) keep their IPOPT instance.
        answer = solve_ocp(self.stage1, self.instance, guess, caps, cache_solver=afresh or not self.attempts)
        self.stages.append(_report(name, answer))
        self.attempts.append((answer, self.instance.goal_heading_rad))
        return answer

    def stage1_starts(self, *, retries: bool, straight_xy: np.ndarray, aligned_xy: np.ndarray | None) -> list[_Stage2Start]:
        """Stage 1's attempts (with ``retries``, hierarchical's ladder), and where stage 2 starts from."""
        # On an open manoeuvre, the disc model's stage 1 first (DiscStage1); then the rectangle model's
        # parking routes: first when they change gear (no guess along the GVD path
        # does), else once the guesses along the path have failed. One that converges is raced against
        # the GVD path's first guess, briefly: in the open a route with cusps was twice as slow as the drive
        # along the path (Scenario 2 level 3).
        if retries and self.disc_stage1 is not None and (self.try_disc_stage1().status == "optimal" or not self.room_left()):
            return self.stage2_starts(None)
        routes = self.routes if retries and self.routes is not None else ()
        for route in (route for route in routes if route.cusps):
            self.try_route(route)
            if not self.go_on():
                if self.room_left() and self.routes is not None and self.routes.race_with_path:
                    raced = self.attempt_first_guess(GEAR_RETRY_ITERATIONS)
                    return self.stage2_starts(raced, PATH_GUESS_TAG)
                return self.stage2_starts(None)
        doubtful = retries and min(self.forward_misfit_rad, self.reverse_misfit_rad) > GEAR_RETRY_MISFIT_RAD
        # With the rectangle model, poses that want different gears (a goal to be backed into) try the
        # gear-change guess first: the boxes hold the body's heading near a single gear's guess, which turns
        # on the spot at the far end (Scenario 2 level 3 to the lift at (1, 7): neither gear converged, 160
        # iterations at N = 65 before the gear change did). The disc turns freely: there the first gear's
        # optimum was the quicker (Scenario 1 levels 3 and 1: 26.9 and 27.5 s; 28.0 and 35.8 s changing gear).
        change_first = (
            doubtful
            and self.stage1.rectangle
            and gear_change_start_reverse(self.guide_xy, self.m_guide, self.instance.start_heading_rad, self.instance.goal_heading_rad)
            is not None
        )
        if change_first:
            self.try_gear_change()
        if not self.has_optimum():
            first = self.attempt_first_guess(GEAR_RETRY_ITERATIONS if doubtful else None)
            if doubtful and self.go_on():
                self.try_other_gears(first, gear_change=not change_first)
        # Only the GVD path turns: a straight guide gives the same guess at any steering rate.
        if retries and self.go_on():
            self.try_relaxed_guess()
        if retries and not doubtful and self.go_on():
            self.attempt(self.other_gear_name, self.guess_along_guide(1.0, not self.first_reverse), GEAR_RETRY_ITERATIONS)
        for route in (route for route in routes if not route.cusps):
            if self.go_on():
                self.try_route(route)
        if retries and not self.has_optimum():
            self.try_straight_guess(straight_xy)
        aligned_answer = None
        if retries and aligned_xy is not None and _aligned_could_be_quicker(aligned_xy, self.instance, self.answers()):
            aligned_answer = self.try_aligned_path(aligned_xy)
        return self.stage2_starts(aligned_answer)

    def attempt_first_guess(self, max_iter: int | None) -> OcpSolution:
        """Stage 1 from the first gear's guess along the guide, with the goal heading that guess ends on (an attempt
        before it, a parking route's or the gear change's, may have left another equivalent)."""
        self._set_goal_heading(self.first_gear_goal_rad)
        return self.attempt("stage-1", self.guess, max_iter)

    def try_disc_stage1(self) -> OcpSolution:
        """Stage 1 with the disc model (the footprint centre out of parts grown by the half-diagonal), from the guess at
        the true steering rate, briefly: its answer keeps the body clear, and stage 2 boxes the real body along it."""
        disc = self.disc_stage1
        assert disc is not None, "only asked for with the disc model's obstacles"
        # The "area" obstacle model: the rectangle's structures keep no obstacle-model choice (solve_method).
        n_slots = n_slots_for(len(disc.obstacles), self.obstacle_slots)
        structure = OcpStructure("simplified", disc.n_intervals, n_slots, n_vertices_bucket(disc.obstacles), "area", "disc")
        t_f_max_s = min(self.instance.t_f_max_s, disc.t_f_max_s)
        along = {**self.along_guide(), "n_intervals": disc.n_intervals, "t_f_max_s": t_f_max_s}
        guess = self.timed_guess(lambda: path_guess(self.guide_xy, **along, steering_rate_factor=1.0, reverse=self.first_reverse))
        # Solved with the goal heading the guess ends on (timed_guess set it).
        instance = replace(self.instance, obstacles=disc.obstacles, free_box=disc.free_box, t_f_max_s=t_f_max_s)
        left = self.caps_left()
        caps = replace(left, max_iter=min(left.max_iter, GEAR_RETRY_ITERATIONS))
        answer = solve_ocp(structure, instance, guess, caps)
        self.stages.append(_report(f"stage-1 {DISC_TAG}", answer))
        self.attempts.append((answer, instance.goal_heading_rad))
        self._set_goal_heading(self.first_gear_goal_rad)
        return answer

    def try_route(self, route: Route) -> None:
        """Stage 1 from the parking route's drive, with what is left of its caps."""
        self._set_goal_heading(self.first_gear_goal_rad)
        guess = self.timed_guess(
            lambda: route_guess(
                route,
                start_phi_rad=self.instance.start_phi_rad,
                goal_heading_rad=self.instance.goal_heading_rad,
                vehicle=self.instance.vehicle,
                n_intervals=self.stage1.n_intervals,
                t_f_max_s=self.instance.t_f_max_s,
            )
        )
        self.attempt(f"stage-1 {ROUTE_TAG}", guess, ROUTE_ITERATIONS)

    def try_gear_change(self) -> None:
        """Stage 1 from the gear-change guess (for poses that want different gears at the two ends), briefly."""
        self._set_goal_heading(self.first_gear_goal_rad)
        change = self.timed_guess(lambda: gear_change_guess(self.guide_xy, **self.along_guide()))
        if change is not None:
            self.attempt("stage-1 (gear-change guess)", change, GEAR_RETRY_ITERATIONS)

    def try_other_gears(self, first: OcpSolution, *, gear_change: bool = True) -> None:
        """The gear was doubtful and gave no quick optimum: the other gear, then (for poses that want
        different gears at the two ends, unless tried already) the gear-change guess, then the first gear resumed."""
        self.attempt(self.other_gear_name, self.guess_along_guide(1.0, not self.first_reverse), GEAR_RETRY_ITERATIONS)
        if gear_change and self.go_on():
            self.try_gear_change()
        # A first gear stopped by its iteration cap (not refused by IPOPT) goes on from its last
        # iterate (IPOPT restarts its barrier there): as briefly as the others when one of them has
        # an optimum to compare with (it may be slower but better), else with all that is left.
        if first.ipopt_status == "Maximum_Iterations_Exceeded" and self.room_left():
            self._set_goal_heading(self.first_gear_goal_rad)
            resumed = OcpGuess(first.states, first.controls, first.t_f_s)
            self.attempt("stage-1 (resumed)", resumed, GEAR_RETRY_ITERATIONS if self.has_optimum() else None)

    def try_relaxed_guess(self) -> None:
        """The first gear again from the guess driven at the other steering rate (relaxed, or the true one after a relaxed
        first guess), which becomes the first gear's guess."""
        self._set_goal_heading(self.first_gear_goal_rad)
        relaxed = self.first_rate_factor == 1.0
        self.guess = self.guess_along_guide(GUESS_STEERING_RATE_FACTOR if relaxed else 1.0, self.first_reverse)
        self.first_gear_goal_rad = self.instance.goal_heading_rad
        self.attempt("stage-1 (relaxed guess)" if relaxed else "stage-1 (true-rate guess)", self.guess)

    def try_straight_guess(self, straight_xy: np.ndarray) -> None:
        """Every guess along the GVD path failed: the straight segment's guess (two-stage's), which can
        lead round obstacles the path passes the other way, with stage 1's caps afresh."""
        self._set_goal_heading(self.first_gear_goal_rad)
        straight_guess = self.timed_guess(
            lambda: path_guess(straight_xy, **{**self.along_guide(), "m_points": 2})
        )  # its gear from its own misfits
        # A path that is the straight segment (start and goal at one place) gave this guess already.
        if not (np.array_equal(straight_guess.states, self.guess.states) and straight_guess.t_f_s == self.guess.t_f_s):
            self.attempt(f"stage-1 {STRAIGHT_GUESS_TAG}", straight_guess, afresh=True)

    def try_aligned_path(self, aligned_xy: np.ndarray) -> OcpSolution:
        """The GVD path that leaves and arrives along the poses' headings (an aisle entered from its far
        end), with stage 1's caps afresh; its answer."""
        self._set_goal_heading(self.first_gear_goal_rad)
        aligned_guess = self.timed_guess(lambda: path_guess(aligned_xy, **self.along_guide()))
        return self.attempt(f"stage-1 {ALIGNED_PATH_TAG}", aligned_guess, afresh=True)

    def stage2_starts(self, second: OcpSolution | None, second_tag: str = ALIGNED_PATH_TAG) -> list[_Stage2Start]:
        """The optimum of the shortest t_f (and ``second``, the aligned path's or the path guess raced against a
        parking route, when both converged, tagged ``second_tag``); with none, the first gear's last warm start
        rather than an iterate of unknown quality."""
        optimal = [(answer, goal_rad) for answer, goal_rad in self.attempts if answer.status == "optimal"]
        seconds = [item for item in optimal if item[0] is second]
        others = [item for item in optimal if item[0] is not second]
        if seconds and others:
            # Both routes converged: stage 2 decides between them, since stage 1's t_f misjudged such pairs
            # (Scenario 1 level 1, before the disc's stage 1 came first there: the parking route's stage 1 the
            # quicker, its stage 2 31.9 s; 27.2 s from both).
            picks = [("stage-2", min(others, key=lambda item: item[0].t_f_s)), (f"stage-2 {second_tag}", seconds[0])]
        elif optimal:
            picks = [("stage-2", min(optimal, key=lambda item: item[0].t_f_s))]  # the earliest among equals
        else:
            picks = []
        starts = [_Stage2Start(name, OcpGuess(best.states, best.controls, best.t_f_s), goal_rad, True) for name, (best, goal_rad) in picks]
        return starts or [_Stage2Start("stage-2", self.guess, self.first_gear_goal_rad)]

    def stage2(self, starts: list[_Stage2Start], structure: OcpStructure, caps: IpoptCaps, grid: Stage2Grid | None = None) -> MethodOutcome:
        """Stage 2 from each start (on a grid fitted to it, given ``grid``); the shortest optimum is the answer, the other
        optima its alternatives."""
        finals: list[OcpSolution] = []
        for name, trajectory, goal_heading_rad, converged in starts:
            instance = replace(self.instance, goal_heading_rad=goal_heading_rad)
            grid_structure = structure
            if grid is not None and converged:
                grid_structure, instance = grid.fitted(structure, instance, trajectory.t_f_s)
            started = time.process_time()
            guess = full_guess_from_simple(trajectory, grid_structure.n_intervals, instance.vehicle)
            self.guess_cpu_s += time.process_time() - started
            solution = solve_ocp(grid_structure, instance, guess, caps)
            self.stages.append(_report(name, solution))
            finals.append(solution)
        solved = sorted((solution for solution in finals if solution.status == "optimal"), key=lambda solution: solution.t_f_s)
        return MethodOutcome(solved[0] if solved else finals[0], self.stages, self.guess_cpu_s, tuple(solved[1:]))


def solve_method(
    method: str,
    instance: OcpInstance,
    path_xy: np.ndarray,
    *,
    n_intervals: int,
    n_intervals_stage1: int,
    m_points: int,
    obstacle_model: str,
    obstacle_slots: int,
    stage1_caps: IpoptCaps,
    stage2_caps: IpoptCaps,
    aligned_xy: np.ndarray | None = None,
    collision_model: str = "disc",
    routes: RouteSource | None = None,
    stage2_grid: Stage2Grid | None = None,
    disc_stage1: DiscStage1 | None = None,
) -> MethodOutcome:
    """Run ``method`` on one floor; ``path_xy`` is the GVD path, ``aligned_xy`` the one held to
    the poses' headings (:func:`planner_core.selection.search.aligned_path`) and ``routes`` the
    rectangle model's parking routes (:class:`planner_core.trajectory.parking.ParkingRoutes`), all used by ``hierarchical`` only;
    ``stage2_grid`` fits stage 2's grid to its start (:class:`Stage2Grid`)."""
    if method not in METHODS:
        raise ValueError(f"unknown method '{method}'; expected one of {METHODS}")
    if collision_model == "rectangle":  # boxes instead of obstacle slots: the slot fields are unused
        n_slots, n_vertices, obstacle_model = 0, 3, "area"
    else:
        n_slots, n_vertices = n_slots_for(len(instance.obstacles), obstacle_slots), n_vertices_bucket(instance.obstacles)
    stage1 = OcpStructure("simplified", n_intervals_stage1, n_slots, n_vertices, obstacle_model, collision_model)
    stage2 = OcpStructure(
        "full", n_intervals, n_slots, n_vertices, obstacle_model, collision_model, reaching_rows=collision_model == "rectangle"
    )
    hierarchical = method == "hierarchical"
    straight_xy = np.array([instance.start_xy, instance.goal_xy], dtype=float)
    guide_xy = np.asarray(path_xy, dtype=float) if hierarchical else straight_xy
    disc = disc_stage1 if hierarchical else None
    run = _MethodRun(instance, guide_xy, m_points if hierarchical else 2, stage1, stage1_caps, routes, disc, obstacle_slots)
    if method == "direct":
        starts = [_Stage2Start("stage-2", run.guess, run.instance.goal_heading_rad)]
    else:
        starts = run.stage1_starts(retries=hierarchical, straight_xy=straight_xy, aligned_xy=aligned_xy)
    return run.stage2(starts, stage2, stage2_caps, stage2_grid)

"""Solving one OCP with IPOPT: warm start, obstacle slot rounds, statistics and status.

The paper solves each stage's OCP once (Sec. III-B). Departure, and why: every check point is
constrained against only its nearest parts (:mod:`.obstacles`), so an answer may meet a part
outside a point's slots; :func:`solve_ocp` then solves again from the same warm start with the
slots refilled, within what is left of the stage's caps, and its last round constrains every part
at every point, so no part is missed. The verifier still checks every raw obstacle.
"""

from __future__ import annotations

import logging
import time
from dataclasses import replace

import numpy as np

from planner_core.trajectory.ocp.blocks import _global_parameters
from planner_core.trajectory.ocp.bounds import _constraint_bounds, _variable_bounds, end_allowance, end_windows
from planner_core.trajectory.ocp.boxes import Box, FreeSpace, body_corners, heading_ranges, interval_boxes
from planner_core.trajectory.ocp.nlp import _solver_for, compiled_nlp
from planner_core.trajectory.ocp.obstacles import (
    _obstacle_rows,
    _slot_parameters,
    check_points,
    meets_parts_outside_slots,
    nearest_slots,
    obstacle_values,
)
from planner_core.trajectory.ocp.problem import IpoptCaps, OcpGuess, OcpInstance, OcpSolution, OcpStructure

logger = logging.getLogger(__name__)


# A solve whose points meet a part outside their slots is repeated with slots from its answer, at most this often.
SLOT_ROUNDS = 3
# A manoeuvre's stage 2 (OcpInstance.box_rounds) is solved again in boxes grown along its answer, at most
# this often in all (a journey's at most JOURNEY_BOX_ROUNDS), while each round shortens t_f by more than this
# fraction. On TPCAP the rounds shortened J* by up to 10 %; on a journey, a second round after a first
# answer that left its start shortened Scenario 2's level 3 to the lift at (1, 7) by 3.8 % and the hospital's
# level 1 by 3.3 %; a third gained 2.8-4.7 % more for 43 iterations more each (docs/benchmarks.md).
BOX_ROUNDS = 3
JOURNEY_BOX_ROUNDS = 2
BOX_ROUND_GAIN = 0.005
# No round after a first one whose t_f is within this fraction of its start's (stage 1's optimum): on the paper's
# floors and the hospital's such a first round (0.3-2.3 % off) was followed by rounds gaining 0-0.15 %; the rounds
# that gained 4-15 % on TPCAP and Scenario 2 followed first rounds 3-52 % off; a journey's second round gained
# 3.3-3.8 % after first rounds 5-23 % off.
SETTLED_T_F_FRACTION = 0.025
# A node's heading this close to a bound of its boxes' frames is held there (OcpStructure.reaching_rows).
HEADING_BOUND_TOLERANCE_RAD = 1e-5
# Stage 2's boxes are seeded, where that is free, by the warm start's bodies this many nodes before and
# after their interval too: the full model's jerk-limited stops at a cusp shift its nodes in time
# against stage 1's, and boxes seeded by two nodes alone held them there (TPCAP cases 3 and 19 ended
# infeasible in stage 2 after stage 1 had converged; both optimal with the wider seeds).
STAGE2_SLACK_NODES = 1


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


def solve_ocp(
    structure: OcpStructure, instance: OcpInstance, guess: OcpGuess, caps: IpoptCaps, *, cache_solver: bool = True
) -> OcpSolution:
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
    if structure.rectangle:
        return _solve_in_boxes(structure, instance, guess, caps, cache_solver=cache_solver)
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
        """The state rows of a vector of NLP variables."""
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
        result = solver(
            x0=start_w, p=np.concatenate([global_parameters, _slot_parameters(rows, slots)]), lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg
        )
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


def corridor_of(structure: OcpStructure, instance: OcpInstance, states: np.ndarray, t_f_s: float) -> list[Box]:
    """The rectangle model's boxes for a trajectory's states (the warm start's): one per interval (:mod:`.boxes`)."""
    n, names = structure.n_intervals, structure.state_names
    poses = np.column_stack([states[names.index("x")], states[names.index("y")], states[names.index("theta")]])
    vehicle = instance.vehicle
    fixed = tuple(
        None if heading_rad is None else body_corners(vehicle, np.array([[x, y, heading_rad]]))[0]
        for (x, y), heading_rad in ((instance.start_xy, instance.start_heading_rad), (instance.goal_xy, instance.goal_heading_rad))
    )
    node_windows = [window[: n + 1] for window in end_windows(n, t_f_s, instance)]
    interval_windows = tuple(window[:-1] | window[1:] for window in node_windows)
    space = instance.free_space or FreeSpace(instance.obstacles, instance.bounds)
    slack = STAGE2_SLACK_NODES if structure.stage == "full" else 0
    return interval_boxes(poses, vehicle, space, instance.margin_m, fixed, interval_windows, slack_nodes=slack)


def _meets_heading_bounds(theta: np.ndarray, low: np.ndarray, high: np.ndarray, pose_low: np.ndarray, pose_high: np.ndarray) -> bool:
    """Whether some node's heading is at a bound of its boxes' frames (not at the bounds the poses set)."""
    at_low = (theta - low < HEADING_BOUND_TOLERANCE_RAD) & (low > pose_low)
    at_high = (high - theta < HEADING_BOUND_TOLERANCE_RAD) & (high < pose_high)
    return bool(np.any(at_low | at_high))


def _solve_in_boxes(structure: OcpStructure, instance: OcpInstance, guess: OcpGuess, caps: IpoptCaps, *, cache_solver: bool) -> OcpSolution:
    """:func:`solve_ocp` for the rectangle model: the boxes grown along the guess, then a solve; in stage 2, again
    with boxes grown along the answer while that shortens ``t_f`` by more than ``BOX_ROUND_GAIN`` (at most
    ``instance.box_rounds`` solves within the stage's caps, and none after a first answer within
    ``SETTLED_T_F_FRACTION`` of the start's ``t_f``): the boxes hold the answer near the warm start, which
    stage 1's shorter grid and looser objective placed. With ``reaching_rows`` the nodes' headings are bounded to
    a quarter turn of their boxes' frames; an answer held at those bounds is solved again in the same boxes with
    every corner against every side, unbounded, and the rounds go on so."""
    n, nx = structure.n_intervals, len(structure.state_names)
    lbx, ubx = _variable_bounds(structure, instance)
    w = np.clip(np.concatenate([guess.states.ravel(order="F"), guess.controls.ravel(order="F"), [guess.t_f_s]]), lbx, ubx)
    n_state_values = nx * (n + 1)
    theta_rows = np.arange(n + 1) * nx + structure.state_names.index("theta")
    # As in the slot rounds: the NLP's build, and the IPOPT instance's when it is kept, are timed apart.
    cpu_started, wall_started = time.process_time(), time.perf_counter()
    build_time_s = build_cpu_s = 0.0
    iterations = 0

    def caps_left() -> IpoptCaps:
        """What is left of the stage's caps after the solves so far (builds apart)."""
        return caps.left_after(
            iterations, time.process_time() - cpu_started - build_cpu_s, time.perf_counter() - wall_started - build_time_s
        )

    def solve_once(active: OcpStructure, boxes: list[Box], x0: np.ndarray, first: bool) -> tuple[np.ndarray, str, bool, OcpStructure]:
        """One IPOPT solve in these boxes: the answer, IPOPT's status, whether it is held at its heading bounds, and the
        structure solved (every corner against every side where the eight rows could not be exact at some node)."""
        nonlocal build_time_s, build_cpu_s, iterations
        solve_lbx, solve_ubx = lbx.copy(), ubx.copy()
        if active.reaching_rows:
            # Each node's heading within a quarter turn of its boxes' frames, where these rows are exact; a node
            # whose frames leave no common range, or whose fixed heading lies outside it, needs every row.
            low, high = heading_ranges(boxes, x0[theta_rows])
            fixed = lbx[theta_rows] == ubx[theta_rows]
            if np.any(np.isinf(low)) or np.any(fixed & ((lbx[theta_rows] < low) | (ubx[theta_rows] > high))):
                active = replace(active, reaching_rows=False)
            else:
                solve_lbx[theta_rows] = np.maximum(lbx[theta_rows], low)
                solve_ubx[theta_rows] = np.minimum(ubx[theta_rows], high)
        build_started = time.process_time()
        compiled, build_s = compiled_nlp(active)
        build_cpu_s += time.process_time() - build_started
        build_time_s += build_s
        keep = cache_solver and first
        solver_started = time.process_time()
        solver, solver_build_s = _solver_for(compiled, caps if first else caps_left(), cache=keep)
        if keep:  # made once for these caps and kept: a one-time build; a one-off instance is this solve's cost
            build_cpu_s += time.process_time() - solver_started
            build_time_s += solver_build_s
        lbg, ubg = _constraint_bounds(compiled, instance, np.zeros(compiled.g_obstacles), t_f_guess_s)
        parameters = np.concatenate([_global_parameters(active, instance), np.concatenate([box.half_planes() for box in boxes])])
        result = solver(x0=np.clip(x0, solve_lbx, solve_ubx), p=parameters, lbx=solve_lbx, ubx=solve_ubx, lbg=lbg, ubg=ubg)
        stats = solver.stats()
        iterations += int(stats.get("iter_count", 0))
        status = str(stats.get("return_status", "unknown"))
        answer = np.asarray(result["x"]).ravel()
        held = active.reaching_rows and _meets_heading_bounds(
            answer[theta_rows], solve_lbx[theta_rows], solve_ubx[theta_rows], lbx[theta_rows], ubx[theta_rows]
        )
        logger.debug(
            "%s: box solve %s after %d iterations, t_f %.3f s%s",
            active,
            status,
            stats.get("iter_count", 0),
            answer[-1],
            " (held at its heading bounds)" if held else "",
        )
        return answer, status, held, active

    t_f_guess_s = float(w[-1])
    rounds = instance.box_rounds if structure.stage == "full" else 1
    active = structure
    for round_index in range(rounds):
        boxes = corridor_of(structure, instance, w[:n_state_values].reshape((nx, n + 1), order="F"), t_f_guess_s)
        answer, status, held, active = solve_once(active, boxes, w, round_index == 0)
        converged = ipopt_status_to_status(status) == "optimal"
        # The heading bounds, not the floor, held the answer (the hospital's level 1 turned 1.6 rad from its warm
        # start), or the last iterate of a first solve that found none: the same boxes with every corner against
        # every side, unbounded, from here on; from the held answer, or afresh from the warm start.
        if active.reaching_rows and held and (converged or not round_index) and caps_left().exhausted_status() is None:
            active = replace(active, reaching_rows=False)
            exact, exact_status, _, _ = solve_once(active, boxes, answer if converged else w, False)
            if ipopt_status_to_status(exact_status) == "optimal" and (not converged or exact[-1] <= answer[-1]):
                answer, status = exact, exact_status
        if round_index and (ipopt_status_to_status(status) != "optimal" or answer[-1] >= w[-1]):
            break  # the earlier round's optimum stands
        small_gain = round_index and answer[-1] > (1.0 - BOX_ROUND_GAIN) * w[-1]
        # A first answer this close to its start's t_f stayed near the warm start the boxes were grown along:
        # boxes regrown along it would be about the same.
        settled = not round_index and abs(answer[-1] / t_f_guess_s - 1.0) <= SETTLED_T_F_FRACTION
        w, ipopt_status = answer, status
        if ipopt_status_to_status(status) != "optimal" or small_gain or settled or caps_left().exhausted_status() is not None:
            break
    cpu_s = time.process_time() - cpu_started - build_cpu_s
    wall_s = time.perf_counter() - wall_started - build_time_s
    return OcpSolution(
        states=w[:n_state_values].reshape((nx, n + 1), order="F"),
        controls=w[n_state_values:-1].reshape((len(structure.control_names), n), order="F"),
        t_f_s=float(w[-1]),
        status=ipopt_status_to_status(ipopt_status),
        ipopt_status=ipopt_status,
        iterations=iterations,
        cpu_time_s=cpu_s,
        wall_time_s=wall_s,
        build_time_s=build_time_s,
        t_f_max_s=instance.t_f_max_s,
    )

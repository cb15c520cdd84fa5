import math
from pathlib import Path

import numpy as np
import pytest

from planner_core.map.building import load_scenario
from planner_core.map.floor_map import prepare_floor
from planner_core.mission import prepare_mission, solve_floor_data
from planner_core.trajectory import hierarchical
from planner_core.trajectory.gear_change import gear_change_guess, gear_change_start_reverse
from planner_core.trajectory.guides import sharpest_turn
from planner_core.trajectory.headings import unwrap_from
from planner_core.trajectory.hierarchical import GEAR_RETRY_ITERATIONS, GEAR_RETRY_MISFIT_RAD
from planner_core.trajectory.ocp import IpoptCaps, OcpInstance, OcpSolution
from planner_core.trajectory.warm_start import (
    GOAL_HEADING_BLEND_FRACTION,
    GUESS_CAP_FRACTION,
    GUESS_STEERING_RATE_FACTOR,
    path_gear_misfits_rad,
    path_guess,
    sample_path,
    smooth_path,
    speed_profile,
)
from planner_core.vehicle import VehicleProfile
from tests.planner_core.trajectory_cases import HARD_OBSTACLES, HARD_PATH, floor_task, twelve_by_eight

VEHICLE = VehicleProfile()
SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"


def test_samples_are_uniform_in_arc_length_and_keep_both_ends():
    samples = sample_path(np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0]]), 5)
    assert np.allclose(samples, [[0, 0], [1, 0], [2, 0], [2, 1], [2, 2]])


def test_headings_are_unwrapped_from_the_start_heading():
    headings = unwrap_from(np.array([3.0, -3.0, -2.5]), 3.0 + 2 * math.pi)
    assert headings[0] == pytest.approx(3.0 + 2 * math.pi)
    assert np.all(np.abs(np.diff(headings)) < math.pi)


def test_the_path_warm_start_respects_the_steering_rate_and_the_start_steering_angle():
    guess = path_guess(np.array(HARD_PATH), start_heading_rad=0.0, start_phi_rad=0.3, vehicle=VEHICLE, n_intervals=50, m_points=20)
    phi = guess.states[4]
    dt_s = guess.t_f_s / 50
    assert phi[0] == 0.3 and phi[-1] == 0.0
    assert np.max(np.abs(np.diff(phi))) <= VEHICLE.omega_max_rad_s * dt_s + 1e-12


def test_hierarchical_is_no_worse_than_direct_on_a_hard_floor():
    hierarchical = solve_floor_data(floor_task(HARD_OBSTACLES, HARD_PATH, method="hierarchical"))
    direct = solve_floor_data(floor_task(HARD_OBSTACLES, HARD_PATH, method="direct"))
    assert hierarchical["status"] == "optimal", hierarchical["message"]
    assert hierarchical["verification"]["passed"]
    # Direct's straight-line guess runs through the wall: it fails, and says so (no J*).
    assert direct["status"] in ("infeasible", "iteration-limit", "time-limit"), direct["status"]
    assert direct["j_star"] is None
    if direct["status"] == "optimal":
        assert hierarchical["j_star"] <= direct["j_star"] + 0.05
    assert [stage["name"] for stage in hierarchical["stages"]] == ["stage-1", "stage-2"]
    # Direct has no stage 1 (its failure may be tried again on longer grids: "stage-2 (N = 300)").
    assert direct["stages"] and all(stage["name"].startswith("stage-2") for stage in direct["stages"])


def test_a_start_facing_away_from_the_path_is_guessed_in_reverse():
    path = np.array([[11.0, 1.0], [6.0, 1.0], [1.0, 1.0]])
    guess = path_guess(path, start_heading_rad=0.0, start_phi_rad=0.0, goal_heading_rad=0.0, vehicle=VEHICLE, n_intervals=20, m_points=5)
    assert np.all(guess.states[3, 1:-1] < 0)
    assert np.allclose(guess.states[2], 0.0, atol=1e-9)


def test_the_guess_turns_into_the_goal_heading_over_its_last_nodes():
    """A path arriving northwards at a goal facing east: the quarter turn is spread, not left to one interval."""
    path = np.array([[1.0, 1.0], [5.0, 1.0], [5.0, 4.0]])
    n = 40
    guess = path_guess(
        path, start_heading_rad=0.0, start_phi_rad=0.0, goal_heading_rad=2.0 * math.pi, vehicle=VEHICLE, n_intervals=n, m_points=20
    )
    count = round(GOAL_HEADING_BLEND_FRACTION * n)
    turns = np.diff(guess.states[2])
    assert guess.states[2, -1] == pytest.approx(0.0)  # the goal's equivalent nearest the arrival
    assert guess.states[2, -count - 2] == pytest.approx(math.pi / 2, abs=0.1)  # still arriving northwards
    assert np.max(np.abs(turns[-count:])) <= 1.2 * (math.pi / 2) / count
    assert np.all(turns[-count:] < 0)


def test_the_speed_profile_keeps_the_acceleration_and_steering_rate_limits():
    arc = np.linspace(0.0, 6.0, 301)
    steering = 0.4 * np.clip((arc - 3.0) / 0.1, 0.0, 1.0)  # straight, then steer in by 0.4 rad over 0.1 m
    speeds = speed_profile(arc, steering, VEHICLE.v_max_m_s, VEHICLE)
    assert speeds[0] == speeds[-1] == 0.0 and speeds.max() <= VEHICLE.v_max_m_s
    accelerations = np.diff(speeds**2) / (2.0 * np.diff(arc))
    assert np.max(np.abs(accelerations)) <= VEHICLE.a_max_m_s2 + 1e-9
    steering_rates = np.abs(np.gradient(steering, arc)) * speeds
    assert np.max(steering_rates) <= VEHICLE.omega_max_rad_s + 1e-9
    relaxed = speed_profile(arc, steering, VEHICLE.v_max_m_s, VEHICLE, steering_rate_factor=GUESS_STEERING_RATE_FACTOR)
    assert np.max(np.abs(np.gradient(steering, arc)) * relaxed) <= GUESS_STEERING_RATE_FACTOR * VEHICLE.omega_max_rad_s + 1e-9
    assert np.all(relaxed >= speeds - 1e-12) and relaxed.sum() > speeds.sum()
    # Where the wheel turns the speed is capped below v_max, and only there.
    assert speeds[np.searchsorted(arc, 3.05)] < VEHICLE.v_max_m_s and speeds[np.searchsorted(arc, 1.5)] == pytest.approx(
        VEHICLE.v_max_m_s, rel=1e-12
    )


def test_a_straight_warm_start_takes_as_long_as_driving_it_at_the_limits():
    guess = path_guess(
        np.array([[1.0, 1.0], [10.0, 1.0]]), start_heading_rad=0.0, start_phi_rad=0.0, vehicle=VEHICLE, n_intervals=50, m_points=10
    )
    # Speed up at a_max to v_max, cruise, slow down: 9 m / 0.6 m/s + 0.6 / 0.25 s.
    assert guess.t_f_s == pytest.approx(9.0 / 0.6 + 0.6 / 0.25, rel=0.01)
    assert np.allclose(guess.states[1], 1.0) and np.allclose(guess.states[2], 0.0)
    assert np.max(np.abs(guess.controls[0])) <= VEHICLE.a_max_m_s2 + 1e-9


ZIGZAG = np.array([[1.0, 1.0], [3.0, 3.0], [5.0, 1.0], [7.0, 3.0]])


def guess_under_cap(t_f_max_s: float):
    return path_guess(ZIGZAG, start_heading_rad=None, start_phi_rad=0.0, vehicle=VEHICLE, n_intervals=40, m_points=20, t_f_max_s=t_f_max_s)


def test_a_drive_longer_than_the_cap_relaxes_the_steering_rate_just_enough_and_stays_consistent():
    free = guess_under_cap(math.inf)
    relaxed = guess_under_cap(0.6 * free.t_f_s / GUESS_CAP_FRACTION)
    assert relaxed.t_f_s == pytest.approx(0.6 * free.t_f_s, rel=1e-3)
    # The nodes move as fast as their speeds say, and no faster than v_max (a uniform speed-up with
    # speeds clipped at v_max had the nodes move at 0.89 m/s, 0.29 m/s off their speeds, here).
    dt_s = relaxed.t_f_s / 40
    chord_speeds = np.linalg.norm(np.diff(relaxed.states[:2], axis=1), axis=0) / dt_s
    node_speeds = 0.5 * np.abs(relaxed.states[3, :-1] + relaxed.states[3, 1:])
    assert np.max(np.abs(chord_speeds - node_speeds)) <= 0.05
    assert np.max(chord_speeds) <= 1.02 * VEHICLE.v_max_m_s and np.max(np.abs(relaxed.states[3])) <= VEHICLE.v_max_m_s + 1e-12


def test_a_cap_too_short_even_for_the_relaxed_drive_speeds_it_up_to_fit():
    fastest = path_guess(
        ZIGZAG,
        start_heading_rad=None,
        start_phi_rad=0.0,
        vehicle=VEHICLE,
        n_intervals=40,
        m_points=20,
        steering_rate_factor=GUESS_STEERING_RATE_FACTOR,
    )
    squeezed = guess_under_cap(0.5 * fastest.t_f_s)
    assert squeezed.t_f_s == pytest.approx(GUESS_CAP_FRACTION * 0.5 * fastest.t_f_s)
    assert np.max(np.abs(squeezed.states[3])) <= VEHICLE.v_max_m_s + 1e-12


def test_what_is_left_of_a_stages_caps():
    caps = IpoptCaps(1e-3, 500, 5.0, 10.0)
    assert caps.left_after(120, 1.5, 2.0) == IpoptCaps(1e-3, 380, 3.5, 8.0)
    assert caps.left_after(120, 1.5, 2.0).exhausted_status() is None
    assert caps.left_after(500, 1.5, 2.0).exhausted_status() == "Maximum_Iterations_Exceeded"
    assert caps.left_after(120, 5.0, 2.0).exhausted_status() == "Maximum_CpuTime_Exceeded"
    assert caps.left_after(120, 1.5, 10.0).exhausted_status() == "Maximum_WallTime_Exceeded"


def test_a_slalom_between_pillars_is_solved_by_both_stages():
    pillars = [
        {"id": "a", "rect": [2.6, 0.0, 3.4, 2.0]},
        {"id": "b", "rect": [4.6, 2.0, 5.4, 8.0]},
        {"id": "c", "rect": [6.6, 0.0, 7.4, 2.0]},
        {"id": "d", "rect": [8.6, 2.0, 9.4, 8.0]},
    ]
    path = [(1.0, 1.0), (3.0, 3.0), (5.0, 1.0), (7.0, 3.0), (9.0, 1.0), (11.0, 3.0)]
    result = solve_floor_data(floor_task(pillars, path, goal_heading=None))
    # At the true steering rate the guess crawls through the corners and stage 1 fails; it is
    # tried again from the guess that allows 10x the rate, within what is left of its caps.
    # It laboured, but in the gear the poses' headings fit: no retry in reverse.
    stages = [(stage["name"], stage["status"]) for stage in result["stages"]]
    assert stages == [("stage-1", "infeasible"), ("stage-1 (relaxed guess)", "optimal"), ("stage-2", "optimal")], stages
    assert sum(stage["iterations"] for stage in result["stages"][:-1]) <= 500  # stage 1's max_iter
    assert result["status"] == "optimal" and result["verification"]["passed"]


def test_a_gear_can_be_imposed_on_the_path_guess():
    path = np.array([[1.0, 1.0], [5.0, 1.0], [9.0, 1.0]])
    chosen = path_guess(
        path, start_heading_rad=math.pi, start_phi_rad=0.0, goal_heading_rad=math.pi, vehicle=VEHICLE, n_intervals=30, m_points=5
    )
    assert np.all(chosen.states[3] <= 0.0)  # both poses face back along the path: reverse
    forward = path_guess(
        path,
        start_heading_rad=math.pi,
        start_phi_rad=0.0,
        goal_heading_rad=math.pi,
        vehicle=VEHICLE,
        n_intervals=30,
        m_points=5,
        reverse=False,
    )
    assert np.all(forward.states[3] >= 0.0) and np.max(forward.states[3]) > 0.1
    assert forward.states[2, 0] == math.pi and math.cos(forward.states[2, -1] - math.pi) == pytest.approx(1.0)  # the poses' headings kept
    assert abs(forward.states[2, 15]) < 0.5  # facing along the path in between


def test_a_start_facing_across_the_path_is_also_tried_in_the_other_gear():
    """Scenario 2 level 3 from a start turned 2.1 rad: the poses' headings chose a forward guess, and
    stage 1 laboured in it (320 iterations to a 40.9 s trip); from the reverse guess it converges in
    62 and the trip takes 26.5 s, within 3 % of direct's 26.0 s (26.0 against 28.4 s before the
    speed bound held between nodes). The doubtful gear gets 80 iterations first, and is resumed as
    briefly to compare."""
    scenario = load_scenario(SCENARIOS / "scenario-2.json")
    start = scenario.mission.start.model_copy(update={"x": 8.16, "y": 3.91, "heading": 2.136, "phi": 0.445})
    plan = prepare_mission(scenario.building(), scenario.mission.model_copy(update={"start": start}))
    task = plan.floor_tasks[0].model_dump()
    result = solve_floor_data(task)
    stages = [(stage["name"], stage["status"]) for stage in result["stages"]]
    assert stages[:2] == [("stage-1", "iteration-limit"), ("stage-1 (reverse guess)", "optimal")], stages
    assert stages[2:] == [("stage-1 (resumed)", stages[2][1]), ("stage-2", "optimal")], stages
    assert all(stage["iterations"] <= GEAR_RETRY_ITERATIONS for stage in result["stages"][:3])
    assert result["stages"][0]["iterations"] == GEAR_RETRY_ITERATIONS
    assert result["status"] == "optimal" and result["verification"]["passed"]
    assert result["j_star"] == pytest.approx(result["trajectory"]["t"][-1]) and result["j_star"] < 30.0
    assert min(result["trajectory"]["v"]) < -0.3  # it drives back along much of the path
    direct = solve_floor_data({**task, "method": "direct"})
    assert direct["status"] == "optimal" and result["j_star"] <= 1.03 * direct["j_star"]


L_PATH = np.array([[1.0, 1.0], [5.0, 1.0], [9.0, 1.0], [9.0, 4.0], [9.0, 7.0]])  # east along an aisle, then north into another


def test_the_cusp_is_placed_at_the_paths_sharpest_turn():
    samples = sample_path(L_PATH, 15)
    index, turn_rad = sharpest_turn(samples)
    assert np.allclose(samples[index], [9.0, 1.0]) and turn_rad == pytest.approx(math.pi / 2)


def test_no_gear_change_is_guessed_where_one_gear_fits_or_the_path_does_not_turn():
    poses = {"start_phi_rad": 0.0, "vehicle": VEHICLE, "n_intervals": 30, "m_points": 15}
    assert gear_change_guess(L_PATH, start_heading_rad=0.0, goal_heading_rad=math.pi / 2, **poses) is None  # forward fits both
    straight = np.array([[1.0, 1.0], [9.0, 1.0]])  # facing back at the start, along at the goal: but no turn to change gear at
    assert gear_change_guess(straight, start_heading_rad=math.pi, goal_heading_rad=0.0, **poses) is None


@pytest.mark.parametrize(
    ("start_heading_rad", "goal_heading_rad", "expected"),
    [
        (0.0, -math.pi / 2, False),  # facing along the path, the goal backed into: forward first
        (math.pi, math.pi / 2, True),  # facing away from the path, the goal driven into head first: reverse first
        (0.0, math.pi / 2, None),  # forward fits both
        (math.pi, -math.pi / 2, None),  # reverse fits both
        (None, -math.pi / 2, None),  # a free heading fits any gear
    ],
)
def test_a_gear_change_is_asked_for_only_when_the_ends_want_different_gears(start_heading_rad, goal_heading_rad, expected):
    assert gear_change_start_reverse(L_PATH, 15, start_heading_rad, goal_heading_rad) is expected


def test_the_gear_change_guess_drives_forward_to_the_turn_and_backs_into_the_goal():
    t_f_max_s = 30.0
    guess = gear_change_guess(
        L_PATH,
        start_heading_rad=0.0,
        start_phi_rad=0.1,
        goal_heading_rad=-math.pi / 2,
        vehicle=VEHICLE,
        n_intervals=60,
        m_points=15,
        t_f_max_s=t_f_max_s,
    )
    x, y, theta, v, phi = guess.states
    assert guess.states.shape == (5, 61) and guess.controls.shape == (2, 60)
    assert (x[0], y[0], theta[0], phi[0]) == (1.0, 1.0, 0.0, 0.1) and (x[-1], y[-1]) == pytest.approx((9.0, 7.0))
    assert math.cos(theta[-1] + math.pi / 2) == pytest.approx(1.0)  # the goal's heading, facing back along the arrival
    assert v[0] == v[-1] == 0.0 and guess.t_f_s <= GUESS_CAP_FRACTION * t_f_max_s + 1e-9
    moving = np.sign(v[np.abs(v) > 1e-9])
    assert list(moving) == sorted(moving, reverse=True) and max(v) > 0.3 and min(v) < -0.3  # one gear change, forward first
    cusp = int(np.flatnonzero(v > 0.0)[-1])
    assert np.hypot(x[cusp] - 9.0, y[cusp] - 1.0) < 0.3 and abs(v[cusp]) < 0.1  # at the turn, nearly at rest
    assert np.all(v <= VEHICLE.v_max_m_s) and np.all(v >= VEHICLE.v_min_m_s)
    # Facing east before the turn and south after it (backing north); the one jump left is at the cusp.
    assert abs(theta[cusp // 2]) < 0.2 and math.cos(theta[(cusp + 60) // 2] + math.pi / 2) > 0.95
    assert np.sum(np.abs(np.diff(theta)) > 0.3) <= 2
    dt_s = guess.t_f_s / 60  # sped up to fit the cap, the steering still turns within its rate
    assert np.all(np.abs(np.diff(phi)) <= VEHICLE.omega_max_rad_s * dt_s + 1e-12) and phi[-1] == 0.0


def test_a_goal_to_be_backed_into_is_reached_by_changing_gear():
    """warehouse-one-floor from (0.35, 0.46) facing east along the bottom aisle; the goal aisle is to
    be entered backwards (facing south). One gear fits neither pose (forward ends facing north,
    reverse starts facing west): both fail within 80 iterations, the gear-change guess converges
    in 28. The floor was infeasible before it (7.1 s); two-stage takes 33.7 s, direct fails."""
    scenario = load_scenario(SCENARIOS / "warehouse-one-floor.json")
    start = scenario.mission.start.model_copy(update={"x": 0.35, "y": 0.46, "heading": -0.1})
    plan = prepare_mission(scenario.building(), scenario.mission.model_copy(update={"start": start}))
    result = solve_floor_data(plan.floor_tasks[0].model_dump())
    stages = {stage["name"]: stage for stage in result["stages"]}
    assert stages["stage-1 (gear-change guess)"]["status"] == "optimal", result["stages"]
    assert result["status"] == "optimal" and result["verification"]["passed"], result["message"]
    assert result["j_star"] < 33.0
    speeds = np.array(result["trajectory"]["v"])
    assert speeds.max() > 0.3 and speeds.min() < -0.3  # forward along the aisle, then backwards into the goal


@pytest.mark.parametrize("path", [[[3.0, 1.5], [3.0, 1.5]], [[1.0, 1.0], [5.0, 1.0], [9.0, 2.0]]])
def test_the_gear_path_guess_chooses_is_the_one_that_misses_the_poses_headings_least(path):
    """The retry asks for the other gear from these misfits; a leg that only turns has no speeds to read it from."""
    path = np.array(path)
    poses = {
        "start_heading_rad": math.pi,
        "start_phi_rad": 0.0,
        "goal_heading_rad": math.pi / 2,
        "vehicle": VEHICLE,
        "n_intervals": 10,
        "m_points": 5,
    }
    forward_rad, reverse_rad = path_gear_misfits_rad(path, 5, math.pi, math.pi / 2)
    assert forward_rad + reverse_rad == pytest.approx(2 * math.pi)  # each pose's two gaps add up to pi
    reverse = reverse_rad < forward_rad
    chosen = path_guess(path, **poses)
    assert np.array_equal(chosen.states, path_guess(path, **poses, reverse=reverse).states)
    assert not np.array_equal(chosen.states, path_guess(path, **poses, reverse=not reverse).states)


def _box_floor_instance(start_xy, start_heading_rad, goal_xy, goal_heading_rad) -> OcpInstance:
    """An OCP on the empty 12 m x 8 m floor with one box near its top edge (5-6 m, 7-7.5 m)."""
    floor_map = prepare_floor(twelve_by_eight([]), VEHICLE.half_diagonal_m)
    return OcpInstance(
        bounds=floor_map.bounds,
        free_box=floor_map.free_box,
        vehicle=VEHICLE,
        start_xy=start_xy,
        start_heading_rad=start_heading_rad,
        start_phi_rad=0.0,
        goal_xy=goal_xy,
        goal_heading_rad=goal_heading_rad,
        obstacles=[np.array([[5.0, 7.0], [6.0, 7.0], [6.0, 7.5], [5.0, 7.5]])],
        t_f_min_s=1.0,
        t_f_max_s=60.0,
    )


def _scripted_stage_1(monkeypatch, stage_1_answers):
    """``solve_ocp`` replaced: stage 1 answers from the script in turn, stage 2 records what it was given.

    This pins solve_method's bookkeeping between attempts; the solves themselves are real elsewhere.
    """
    calls = []

    def fake_solve(structure, instance, guess, caps, **_options):
        speed_row = 2 if structure.stage == "full" else 3
        calls.append(
            {
                "stage": structure.stage,
                "goal_heading_rad": instance.goal_heading_rad,
                "guess_end_heading_rad": float(guess.states[-2 if structure.stage == "full" else 2, -1]),
                "gear": "reverse" if np.sum(guess.states[speed_row]) < 0 else "forward",
                "max_iter": caps.max_iter,
                "t_f_s": guess.t_f_s,
                "n_intervals": structure.n_intervals,
                "t_f_max_s": instance.t_f_max_s,
            }
        )
        status, t_f_s, iterations = stage_1_answers.pop(0) if structure.stage == "simplified" else ("optimal", guess.t_f_s, 10)
        ipopt_status = {
            "optimal": "Solve_Succeeded",
            "infeasible": "Infeasible_Problem_Detected",
            "iteration-limit": "Maximum_Iterations_Exceeded",
        }[status]
        return OcpSolution(guess.states, guess.controls, t_f_s, status, ipopt_status, iterations, 0.01, 0.01, 0.0)

    monkeypatch.setattr(hierarchical, "solve_ocp", fake_solve)
    return calls


def _scripted_solve(instance, path, *, m_points=9, n_intervals=40, n_intervals_stage1=20, stage1_caps=None, **options):
    """Hierarchical on ``instance`` along ``path`` with the scripted tests' grid and caps (``options``: the rest)."""
    return hierarchical.solve_method(
        "hierarchical",
        instance,
        path,
        n_intervals=n_intervals,
        n_intervals_stage1=n_intervals_stage1,
        m_points=m_points,
        obstacle_model="area",
        obstacle_slots=1,
        stage1_caps=stage1_caps or IpoptCaps(1e-3, 500, 5.0, 10.0),
        stage2_caps=IpoptCaps(1e-6, 1000, 10.0, 20.0),
        **options,
    )


FAILED, SLOW = ("infeasible", 20.0, 80), ("iteration-limit", 20.0, 80)


@pytest.mark.parametrize(
    ("answers", "names", "stage_2_from"),
    [
        # The doubtful first gear stops at 80; the other gear converges, and the first, resumed as briefly, is faster.
        ([SLOW, ("optimal", 25.0, 60), ("optimal", 20.0, 50)], ["stage-1", "stage-1 (reverse guess)", "stage-1 (resumed)"], 2),
        ([SLOW, ("optimal", 15.0, 60), ("optimal", 20.0, 50)], ["stage-1", "stage-1 (reverse guess)", "stage-1 (resumed)"], 1),
        # Neither gear converges: the poses want different gears, so the gear-change guess is tried.
        (
            [SLOW, FAILED, ("optimal", 25.0, 40), SLOW],
            ["stage-1", "stage-1 (reverse guess)", "stage-1 (gear-change guess)", "stage-1 (resumed)"],
            2,
        ),
        # Nothing converges, not even from the straight segment: the first gear's last warm start (the relaxed one) goes on.
        (
            [SLOW, FAILED, FAILED, ("infeasible", 20.0, 200), FAILED, FAILED],
            [
                "stage-1",
                "stage-1 (reverse guess)",
                "stage-1 (gear-change guess)",
                "stage-1 (resumed)",
                "stage-1 (relaxed guess)",
                "stage-1 (straight guess)",
            ],
            4,
        ),
        # A first gear IPOPT refused (not stopped by its cap) is not resumed.
        ([FAILED, ("optimal", 25.0, 60)], ["stage-1", "stage-1 (reverse guess)"], 1),
    ],
)
def test_stage_2_gets_the_goal_heading_its_warm_start_ends_on(monkeypatch, answers, names, stage_2_from):
    """East, then north into the goal, to be reached facing south: the start fits forward, the goal
    reverse. The gears end on goal headings 2 pi apart (-1.27 and 5.01 rad): stage 2 must get the one of its start."""
    instance = _box_floor_instance((1.0, 2.0), 0.2, (9.0, 6.0), -math.pi / 2 + 0.3)
    calls = _scripted_stage_1(monkeypatch, list(answers))
    outcome = _scripted_solve(instance, np.array([[1.0, 2.0], [5.0, 2.0], [9.0, 2.0], [9.0, 6.0]]))
    stage_1_calls, stage_2 = calls[:-1], calls[-1]
    assert [stage.name for stage in outcome.stages] == [*names, "stage-2"]
    # Each alternative gets at most 80 iterations; the first gear resumed with no optimum to compare gets what is left.
    assert [call["max_iter"] for call in stage_1_calls[:3]] == [GEAR_RETRY_ITERATIONS] * min(3, len(stage_1_calls))
    if "stage-1 (relaxed guess)" in names:
        assert stage_1_calls[3]["max_iter"] == 500 - 3 * 80  # resumed with what is left
    ends = {stage_1_calls[0]["guess_end_heading_rad"], stage_1_calls[1]["guess_end_heading_rad"]}
    assert max(ends) - min(ends) == pytest.approx(2 * math.pi, abs=1e-9)  # the two gears' equivalents
    assert stage_2["guess_end_heading_rad"] == pytest.approx(stage_1_calls[stage_2_from]["guess_end_heading_rad"])
    assert stage_2["goal_heading_rad"] == pytest.approx(stage_1_calls[stage_2_from]["guess_end_heading_rad"])
    assert stage_2["gear"] == stage_1_calls[stage_2_from]["gear"]


def _straight_instance(start_heading_rad, goal_heading_rad):
    """From (1, 4) to (9, 4) along the middle of the box floor."""
    return _box_floor_instance((1.0, 4.0), start_heading_rad, (9.0, 4.0), goal_heading_rad)


STRAIGHT_STAGE1_CAPS = IpoptCaps(1e-3, 500, 5.0, 10.0)


def _solve_straight(instance, stage1_caps=STRAIGHT_STAGE1_CAPS):
    return _scripted_solve(instance, np.array([[1.0, 4.0], [5.0, 4.0], [9.0, 4.0]]), m_points=5, stage1_caps=stage1_caps)


@pytest.mark.parametrize(
    ("start_heading_rad", "goal_heading_rad", "answers"),
    [
        (None, None, [("infeasible", 20.0, 100), ("infeasible", 20.0, 100), ("optimal", 25.0, 60)]),  # no headings: forward first
        # A tie (each gear misses one pose by pi), the goal written five turns away: doubtful, so the retry comes second.
        (math.pi, -10 * math.pi, [("iteration-limit", 20.0, 80), ("optimal", 25.0, 60), ("optimal", 30.0, 80)]),
    ],
)
def test_the_retry_takes_the_gear_the_first_guess_did_not(monkeypatch, start_heading_rad, goal_heading_rad, answers):
    calls = _scripted_stage_1(monkeypatch, answers)
    outcome = _solve_straight(_straight_instance(start_heading_rad, goal_heading_rad))
    names = [stage.name for stage in outcome.stages]
    gears = {name: call["gear"] for name, call in zip(names, calls)}
    retry = next(name for name in names if name in ("stage-1 (forward guess)", "stage-1 (reverse guess)"))
    assert gears[retry] != gears["stage-1"] and retry == f"stage-1 ({gears[retry]} guess)", gears
    assert all(gear == gears["stage-1"] for name, gear in gears.items() if name not in (retry, "stage-2")), gears


def test_the_retry_gets_only_what_is_left_of_stage_1s_caps(monkeypatch):
    calls = _scripted_stage_1(monkeypatch, [("infeasible", 20.0, 450), ("infeasible", 20.0, 20), ("optimal", 25.0, 30)])
    _solve_straight(_straight_instance(0.0, 0.0))
    assert [call["max_iter"] for call in calls if call["stage"] == "simplified"] == [500, 50, 30]


def test_when_every_guess_along_the_path_fails_stage_1_is_tried_from_the_straight_segment(monkeypatch):
    """Its own budget (stage 1's caps afresh), and stage 2 goes on from it. (On a path that is the
    straight segment the attempt would repeat the first: see the next test.)"""
    answers = [("infeasible", 20.0, 300), ("infeasible", 20.0, 150), ("infeasible", 20.0, 50), ("optimal", 30.0, 250)]
    calls = _scripted_stage_1(monkeypatch, answers)
    outcome = _scripted_solve(_straight_instance(0.0, 0.0), np.array([[1.0, 4.0], [5.0, 6.0], [9.0, 4.0]]), m_points=5)
    names = [stage.name for stage in outcome.stages]
    assert names == ["stage-1", "stage-1 (relaxed guess)", "stage-1 (reverse guess)", "stage-1 (straight guess)", "stage-2"]
    assert [call["max_iter"] for call in calls[:4]] == [500, 200, 50, 500]
    assert calls[-1]["t_f_s"] == 30.0 and outcome.stages[-2].status == "optimal"  # stage 2 from the straight answer


def test_with_no_optimum_stage_2_gets_the_first_gears_heading_not_the_straight_guesss(monkeypatch):
    """Facing 0.5 rad, the first gear (reverse) ends on 5.01 rad and the straight segment's guess on -1.27: 2 pi apart."""
    instance = _box_floor_instance((1.0, 2.0), 0.5, (9.0, 6.0), -math.pi / 2 + 0.3)
    calls = _scripted_stage_1(monkeypatch, [SLOW, FAILED, FAILED, ("infeasible", 20.0, 200), FAILED, FAILED])
    outcome = _scripted_solve(instance, np.array([[1.0, 2.0], [5.0, 2.0], [9.0, 2.0], [9.0, 6.0]]))
    names = [stage.name for stage in outcome.stages]
    assert names[1] == "stage-1 (forward guess)" and names[-2:] == ["stage-1 (straight guess)", "stage-2"], names
    relaxed, straight, stage_2 = calls[4], calls[5], calls[6]
    assert abs(straight["guess_end_heading_rad"] - relaxed["guess_end_heading_rad"]) == pytest.approx(2 * math.pi, abs=1e-9)
    assert stage_2["goal_heading_rad"] == pytest.approx(relaxed["guess_end_heading_rad"])
    assert stage_2["guess_end_heading_rad"] == pytest.approx(relaxed["guess_end_heading_rad"])


def test_no_straight_attempt_when_a_guess_along_the_path_converged_or_the_path_is_the_straight_segment(monkeypatch):
    calls = _scripted_stage_1(monkeypatch, [("infeasible", 20.0, 300), ("optimal", 25.0, 60)])
    outcome = _solve_straight(_straight_instance(0.0, 0.0))
    assert [stage.name for stage in outcome.stages] == ["stage-1", "stage-1 (relaxed guess)", "stage-2"] and len(calls) == 3
    calls = _scripted_stage_1(monkeypatch, [("infeasible", 20.0, 300), ("infeasible", 20.0, 150), ("infeasible", 20.0, 50)])
    outcome = _solve_straight(_straight_instance(0.0, 0.0))  # its path is the straight segment: the same guess again
    assert [stage.name for stage in outcome.stages] == ["stage-1", "stage-1 (relaxed guess)", "stage-1 (reverse guess)", "stage-2"]


def test_a_start_the_path_guesses_cannot_leave_is_solved_from_the_straight_segment():
    """warehouse-one-floor from (1, 1) facing east, the goal aisle to be entered facing south: the
    bottom aisle is too narrow for the gear change at its corner, and every guess along the GVD path
    fails (the floor was infeasible after 11 s). From the straight segment stage 1 leads round the
    racks' top end and enters the aisle forwards (32.5 s; two-stage 32.1 s; direct fails). The
    aligned path, which would lead up the first aisle (40.4 s), is not tried once that converged."""
    scenario = load_scenario(SCENARIOS / "warehouse-one-floor.json")
    start = scenario.mission.start.model_copy(update={"x": 1.0, "y": 1.0, "heading": 0.0})
    plan = prepare_mission(scenario.building(), scenario.mission.model_copy(update={"start": start}))
    assert plan.floor_tasks[0].aligned_path is not None
    result = solve_floor_data(plan.floor_tasks[0].model_dump())
    stages = {stage["name"]: stage for stage in result["stages"]}
    assert stages["stage-1 (straight guess)"]["status"] == "optimal", result["stages"]
    assert "stage-1 (aligned path)" not in stages
    assert all(stage["status"] != "optimal" for name, stage in stages.items() if name.startswith("stage-1") and "straight" not in name)
    assert result["status"] == "optimal" and result["verification"]["passed"], result["message"]
    assert result["j_star"] < 33.0 and max(result["trajectory"]["y"]) > 6.5  # round the top of the racks


@pytest.mark.parametrize(("start_heading_rad", "retried"), [(0.0, False), (2.0, True)])
def test_only_a_gear_that_misses_the_poses_is_given_a_short_first_attempt(monkeypatch, start_heading_rad, retried):
    """Facing along the path (no misfit) stage 1 has all its caps; 2 rad off it the gear is doubtful:
    80 iterations, then the other gear, then the first resumed as briefly to compare."""
    instance = _straight_instance(start_heading_rad, 0.0)
    path = np.array([[1.0, 4.0], [5.0, 4.0], [9.0, 4.0]])
    assert (min(path_gear_misfits_rad(path, 5, start_heading_rad, 0.0)) > GEAR_RETRY_MISFIT_RAD) == retried
    answers = [("iteration-limit", 20.0, 80), ("optimal", 25.0, 60), ("optimal", 20.0, 30)] if retried else [("optimal", 20.0, 100)]
    calls = _scripted_stage_1(monkeypatch, answers)
    outcome = _scripted_solve(instance, path, m_points=5)
    names = [stage.name for stage in outcome.stages]
    assert names == ["stage-1", *(["stage-1 (reverse guess)", "stage-1 (resumed)"] if retried else []), "stage-2"]
    assert calls[0]["max_iter"] == (GEAR_RETRY_ITERATIONS if retried else 500)


@pytest.mark.parametrize("length_m", [0.1, 0.3, 5.0])
def test_the_smoothed_path_keeps_both_ends(length_m):
    curve = smooth_path(np.array([[1.0, 1.0], [1.0 + length_m, 1.0], [1.0 + length_m, 1.0 + length_m]]), 0.02, 0.3)
    assert np.allclose(curve[0], [1.0, 1.0]) and np.allclose(curve[-1], [1.0 + length_m, 1.0 + length_m])


def test_a_path_doubling_back_on_itself_gives_a_finite_guess():
    """A pose on an exit's stop reaches the GVD and returns: smoothing repeats points (it gave NaN headings)."""
    path = np.array([[1.0, 7.0], [0.98, 7.02], [1.0, 7.0]])
    guess = path_guess(path, start_heading_rad=0.0, start_phi_rad=0.0, goal_heading_rad=0.0, vehicle=VEHICLE, n_intervals=60, m_points=20)
    assert np.all(np.isfinite(guess.states)) and np.all(np.isfinite(guess.controls)) and math.isfinite(guess.t_f_s)


def test_the_rectangle_starts_from_the_relaxed_guess_retries_at_the_true_rate_and_fits_stage_2_to_stage_1(monkeypatch):
    from planner_core.trajectory.time_grid import Stage2Grid

    path = np.array([[1.0, 2.0], [5.0, 2.0], [9.0, 2.0], [9.0, 6.0]])

    def solve(collision_model, grid):
        return _scripted_solve(
            _box_floor_instance((1.0, 2.0), 0.0, (9.0, 6.0), math.pi / 2),
            path,
            n_intervals=100,
            n_intervals_stage1=50,
            collision_model=collision_model,
            stage2_grid=grid,
        )

    disc_calls = _scripted_stage_1(monkeypatch, [FAILED, ("optimal", 20.0, 50)])
    assert [stage.name for stage in solve("disc", None).stages] == ["stage-1", "stage-1 (relaxed guess)", "stage-2"]
    calls = _scripted_stage_1(monkeypatch, [FAILED, ("optimal", 20.0, 50)])
    outcome = solve("rectangle", Stage2Grid(dt_max_s=0.6, min_intervals=30))
    assert [stage.name for stage in outcome.stages] == ["stage-1", "stage-1 (true-rate guess)", "stage-2"]
    # The disc's first guess is the rectangle's retry and the other way round: the relaxed one is the quicker.
    assert calls[0]["t_f_s"] == pytest.approx(disc_calls[1]["t_f_s"]) and calls[1]["t_f_s"] == pytest.approx(disc_calls[0]["t_f_s"])
    assert calls[0]["t_f_s"] < calls[1]["t_f_s"]
    # Stage 2 from stage 1's 20 s optimum: 1.5 x 20 s in steps of at most 0.6 s, and the t_f cap with it.
    assert calls[-1]["stage"] == "full" and calls[-1]["n_intervals"] == 50 and calls[-1]["t_f_max_s"] == pytest.approx(30.0)
    assert disc_calls[-1]["n_intervals"] == 100


def test_a_parking_route_and_the_path_guess_that_both_converge_each_get_a_stage_2(monkeypatch):
    from planner_core.trajectory.parking import Route, RouteSource

    class _Given(RouteSource):
        def __init__(self, routes):
            super().__init__()
            self.found = list(routes)

        def _search_next(self) -> bool:
            return False

    out = np.column_stack([np.linspace(1.0, 3.0, 41), np.full(41, 2.0), np.zeros(41)])
    back = np.column_stack([np.linspace(3.0, 2.0, 21), np.full(21, 2.0), np.zeros(21)])[1:]
    route = Route(np.vstack([out, back]), np.concatenate([np.ones(40), -np.ones(20)]))
    calls = _scripted_stage_1(monkeypatch, [("optimal", 20.0, 30), ("optimal", 25.0, 40)])
    outcome = _scripted_solve(
        _box_floor_instance((1.0, 2.0), 0.0, (2.0, 2.0), 0.0),
        np.array([[1.0, 2.0], [2.0, 2.0]]),
        collision_model="rectangle",
        routes=_Given([route]),
    )
    names = [stage.name for stage in outcome.stages]
    assert names == ["stage-1 (parking route)", "stage-1", "stage-2", "stage-2 (path guess)"], names
    # Each stage 2 starts from its own stage 1: the route's (the shorter t_f) first, then the path guess's.
    assert [call["t_f_s"] for call in calls if call["stage"] == "full"] == [20.0, 25.0]


@pytest.mark.parametrize("goal_heading_rad", [-math.pi / 2 + 0.3, -math.pi / 2 - 0.3])
@pytest.mark.parametrize(
    ("answers", "names"),
    [
        # The gear-change guess converges: neither single gear is tried.
        ([("optimal", 25.0, 40)], ["stage-1 (gear-change guess)"]),
        # It fails: the single gears follow as with the disc, without the gear change a second time.
        (
            [FAILED, SLOW, ("optimal", 25.0, 60), ("optimal", 20.0, 50)],
            ["stage-1 (gear-change guess)", "stage-1", "stage-1 (reverse guess)", "stage-1 (resumed)"],
        ),
    ],
)
def test_with_the_rectangle_poses_that_want_different_gears_try_the_gear_change_guess_first(monkeypatch, answers, names, goal_heading_rad):
    """The start fits forward, the goal reverse (as in test_stage_2_gets_the_goal_heading_its_warm_start_ends_on): the
    rectangle's boxes hold the body near a single gear's guess, which turns on the spot at the goal. Every attempt is
    solved with the goal heading its own guess ends on (the gear change's equivalent is not the first gear's)."""
    instance = _box_floor_instance((1.0, 2.0), 0.2, (9.0, 6.0), goal_heading_rad)
    calls = _scripted_stage_1(monkeypatch, list(answers))
    outcome = _scripted_solve(instance, np.array([[1.0, 2.0], [5.0, 2.0], [9.0, 2.0], [9.0, 6.0]]), collision_model="rectangle")
    assert [stage.name for stage in outcome.stages] == [*names, "stage-2"]
    assert calls[0]["max_iter"] == GEAR_RETRY_ITERATIONS
    for call in calls[:-1]:  # stage 1's, bar the resumed one (its iterate ends where its attempt did)
        assert call["goal_heading_rad"] == pytest.approx(call["guess_end_heading_rad"], abs=1e-9)

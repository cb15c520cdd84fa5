import json
import math
from pathlib import Path

import numpy as np
import pytest

from planner_core.errors import InvalidMissionError
from planner_core.map.building import Building, Mission, load_scenario
from planner_core.map.floor_map import prepare_floor
from planner_core.mission import plan_mission, prepare_mission, solve_floor_data
from planner_core.selection.exits import select_exits
from planner_core.tasks import FloorTask, SolverOptions, StageCaps, StageResult, Trajectory
from planner_core.trajectory.corridor import path_clearance_m
from planner_core.trajectory.guides import turning_guide
from planner_core.trajectory.time_grid import choose_intervals, refinement_refusal
from planner_core.trajectory.verify import verify_trajectory
from planner_core.vehicle import VehicleProfile
from tests.planner_core.strategies import floor_dict as _floor_dict
from tests.planner_core.trajectory_cases import EASY_OBSTACLES, EASY_PATH, floor_task, twelve_by_eight

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"


def test_an_easy_floor_is_optimal_verified_and_consistent():
    task = floor_task(EASY_OBSTACLES, EASY_PATH)
    result = solve_floor_data(task)
    assert result["status"] == "optimal", result["message"]
    assert result["verification"]["passed"] and result["verification"]["collision_free"]
    assert result["j_star"] == result["trajectory"]["t"][-1]
    assert result["verification"]["max_defect"] <= 1e-3
    n, _ = choose_intervals(np.array(task["path"]), VehicleProfile(), SolverOptions())
    assert len(result["trajectory"]["x"]) == n + 1 and len(result["trajectory"]["jerk"]) == n
    assert result["obstacles"] == {"total": 1, "used": 1}
    assert result["from"]["x"] == EASY_PATH[0][0] and result["to"]["level"] == 1
    # The verifier is independent: re-running it on the returned data agrees.
    again = verify_trajectory(
        Trajectory.model_validate(result["trajectory"]),
        vehicle=VehicleProfile(),
        raw_parts=[np.array(p) for p in task["raw_parts"]],
        bounds=task["bounds"],
    )
    assert again.passed


def test_a_start_heading_facing_a_wall_it_is_too_close_to_is_infeasible_not_a_crash():
    result = solve_floor_data(floor_task(EASY_OBSTACLES, [(0.45, 1.5), (5.5, 1.5), (10.0, 1.5)], start_heading=math.pi))
    assert result["status"] == "infeasible" and "start" in result["message"]
    assert result["j_star"] is None and result["trajectory"] is None


def test_a_stage_time_cap_gives_time_limit():
    caps = StageCaps(tol=1e-6, max_iter=1000, max_cpu_time_s=1e-3, max_wall_time_s=1e-3)
    result = solve_floor_data(floor_task(EASY_OBSTACLES, EASY_PATH, solver=SolverOptions(stage1=caps, stage2=caps)))
    assert result["status"] == "time-limit"
    assert result["j_star"] is None
    assert result["stages"][-1]["ipopt_status"].startswith("Maximum_")


def test_the_floor_task_is_plain_data():
    plan = prepare_mission(*_scenario("scenario-1"))
    assert plan.exits and len(plan.floor_tasks) == 3
    task = plan.floor_tasks[0].model_dump()
    assert task["start"]["x"] == 1.0 and task["method"] == "hierarchical"


def _scenario(name: str):
    scenario = load_scenario(SCENARIOS / f"{name}.json")
    return scenario.building(), scenario.mission


def test_every_driven_floor_of_scenario_1_is_optimal_and_verified():
    building, mission = _scenario("scenario-1")
    result = plan_mission(building, mission).model_dump(by_alias=True)
    assert result["backend"] == "in-process" and result["method"] == "hierarchical"
    assert [floor["level"] for floor in result["floors"]] == [3, 2, 1]
    for floor in result["floors"]:
        assert floor["status"] == "optimal", floor["message"]
        assert floor["verification"]["passed"]
        assert floor["j_star"] == floor["trajectory"]["t"][-1]
        # Solved to stage 2's own tolerance (1e-6), not stopped early at IPOPT's "acceptable" level.
        assert floor["stages"][-1]["ipopt_status"] == "Solve_Succeeded"
    assert result["j_star_total"] == pytest.approx(sum(floor["j_star"] for floor in result["floors"]))


def test_a_fast_vehicle_whose_rk4_steps_are_too_coarse_is_solved_again_on_a_finer_grid():
    """At 3 m/s one RK4 step over the default grid missed the verifier's 1e-3 on level 3 (it was an ``error``)."""
    building, mission = _scenario("scenario-2")
    fast = VehicleProfile(v_max_m_s=3.0, a_max_m_s2=2.0, jerk_max_m_s3=5.0)
    floors = {floor["level"]: floor for floor in plan_mission(building, mission, vehicle=fast).model_dump(by_alias=True)["floors"]}
    for floor in floors.values():
        assert floor["status"] == "optimal" and floor["verification"]["passed"], floor["message"]
    refined = floors[3]
    assert [stage["name"] for stage in refined["stages"]][-2:] == ["stage-1 (N = 120)", "stage-2 (N = 120)"]
    assert [stage["n_intervals"] for stage in refined["stages"]] == [30, 60, 60, 120]  # stage 1 on half stage 2's grid
    assert len(refined["trajectory"]["t"]) == 121 and refined["verification"]["max_defect"] <= 1e-3
    assert [stage["name"] for stage in floors[2]["stages"]] == ["stage-1", "stage-2"]  # fine on the first grid


def test_a_defect_that_does_not_shrink_with_the_grid_is_an_error_not_refined_away(monkeypatch):
    """A constant defect (a modelling error, injected into the verifier) must not pass once the grid is finer."""
    import planner_core.trajectory.floor_solve as floor_solve

    real_verify = floor_solve.verify_trajectory

    def verify_with_a_constant_defect(trajectory, **kwargs):
        verification = real_verify(trajectory, **kwargs)
        return verification.model_copy(
            update={"passed": False, "max_defect": 1.3e-3, "problems": ["dynamics defect 1.30e-03 exceeds 0.001"]}
        )

    monkeypatch.setattr(floor_solve, "verify_trajectory", verify_with_a_constant_defect)
    result = solve_floor_data(floor_task(EASY_OBSTACLES, EASY_PATH))
    assert result["status"] == "error" and "not a grid effect" in result["message"]
    names = [stage["name"] for stage in result["stages"]]
    assert (
        names[-1] == f"stage-2 (N = {len(result['trajectory']['t']) - 1})" and sum("(N = " in name for name in names) == 2
    )  # refined once


def test_an_infeasible_floor_not_refined_further_says_why(monkeypatch):
    """Steering at most 0.2 rad needs N = 140 on scenario-2 level 3; allowed no more than 70, the floor says so."""
    import planner_core.trajectory.time_grid as time_grid

    monkeypatch.setattr(time_grid, "MAX_INTERVALS", 70)
    building, mission = _scenario("scenario-2")
    plan = prepare_mission(building, mission, vehicle=VehicleProfile(phi_max_rad=0.2))
    task = next(task for task in plan.floor_tasks if task.level == 3)
    result = solve_floor_data(task.model_dump())
    assert result["status"] == "infeasible"
    assert "t_f at the grid's cap" in result["message"] and "N = 70 is the most intervals allowed" in result["message"]


def _stage(name: str, iterations: int, n_intervals: int, cpu_time_s: float = 0.1) -> StageResult:
    return StageResult(
        name=name,
        status="infeasible",
        ipopt_status="Infeasible_Problem_Detected",
        iterations=iterations,
        cpu_time_s=cpu_time_s,
        wall_time_s=cpu_time_s,
        build_time_s=0.0,
        n_intervals=n_intervals,
    )


def test_refinement_is_bounded_by_iterations_weighted_by_grid_not_by_the_machines_speed():
    """Caps of 500 + 1000 iterations (stage 2's pinned here); on twice the first grid (35 / 70) they allow 2 * (500 * 35 + 1000 * 70) = 175000."""
    stage2 = StageCaps(tol=1e-6, max_iter=1000, max_cpu_time_s=10.0, max_wall_time_s=20.0)
    task = FloorTask.model_validate(floor_task(EASY_OBSTACLES, EASY_PATH, solver=SolverOptions(stage2=stage2)))
    light = [_stage("stage-1", 500, 35), _stage("stage-2", 300, 70)]  # 38500 so far, 77000 more at N = 140
    assert refinement_refusal(task, 70, light, light) is None
    heavy = [_stage("stage-1", 500, 35), _stage("stage-2", 800, 70)]  # 73500 so far, 147000 more
    refusal = refinement_refusal(task, 70, heavy, heavy)
    assert refusal is not None and "with N = 140" in refusal and "solver.stage2.max_iter = 1000 at N = 140" in refusal
    # The same iterations on a machine 100x slower decide alike (a guard against a CPU-time rule coming back).
    slow = [stage.model_copy(update={"cpu_time_s": 100 * stage.cpu_time_s}) for stage in light]
    assert refinement_refusal(task, 70, slow, slow) is None
    # The work so far counts: after a first refinement (N = 140) the next one has less room.
    refined = [_stage("stage-1 (N = 140)", 100, 70), _stage("stage-2 (N = 140)", 300, 140)]  # 49000 more, 98000 at N = 280
    assert refinement_refusal(task, 140, light + refined, refined) is not None
    # ``direct`` runs no stage 1: only stage 2's caps count (2 * 1000 * 70).
    direct = [_stage("stage-2", 600, 70)]
    assert refinement_refusal(task, 70, direct, direct) is None
    assert "stage1" not in refinement_refusal(task, 70, [_stage("stage-2", 700, 70)], [_stage("stage-2", 700, 70)])
    assert refinement_refusal(task, 400, light, light) == "N = 400 is the most intervals allowed"
    # Stage 1's straight-segment last resort has caps of its own: the bound grants stage 1 twice (210000).
    with_straight = [_stage("stage-1", 500, 35), _stage("stage-1 (straight guess)", 500, 35), _stage("stage-2", 300, 70)]
    assert refinement_refusal(task, 70, with_straight, with_straight) is None  # 56000 so far, 112000 more
    heavier = [*with_straight[:2], _stage("stage-2", 600, 70)]  # 77000 so far, 154000 more
    assert "twice solver.stage1.max_iter = 500 at N = 70" in refinement_refusal(task, 70, heavier, heavier)
    # The aligned-path retry has caps of its own as well: three stage-1 budgets (245000), where two would refuse.
    with_both = [*with_straight[:2], _stage("stage-1 (aligned path)", 500, 35), _stage("stage-2", 300, 70)]  # 73500 so far, 147000 more
    assert refinement_refusal(task, 70, with_both, with_both) is None
    heaviest = [*with_both[:3], _stage("stage-2", 500, 70)]  # 87500 so far, 175000 more
    assert "3 times solver.stage1.max_iter = 500 at N = 70" in refinement_refusal(task, 70, heaviest, heaviest)


def test_a_refined_answer_the_verifier_passes_is_kept_however_little_its_defect_shrank(monkeypatch):
    """2.9e-3 at N = 60, 7.5e-4 at 120 (3.9x, less than 2^3): between two local optima the maximum moves; the answer is valid."""
    import planner_core.trajectory.floor_solve as floor_solve

    real_verify = floor_solve.verify_trajectory
    grids = []

    def verify_refusing_the_first_grid(trajectory, **kwargs):
        verification = real_verify(trajectory, **kwargs)
        grids.append(len(trajectory.t) - 1)
        if len(grids) == 1:
            return verification.model_copy(
                update={"passed": False, "max_defect": 2.9e-3, "problems": ["dynamics defect 2.90e-03 exceeds 0.001"]}
            )
        return verification.model_copy(update={"max_defect": 7.5e-4})

    monkeypatch.setattr(floor_solve, "verify_trajectory", verify_refusing_the_first_grid)
    result = solve_floor_data(floor_task(EASY_OBSTACLES, EASY_PATH))
    assert result["status"] == "optimal" and result["verification"]["passed"], result["message"]
    assert grids == [grids[0], 2 * grids[0]] and result["stages"][-1]["name"] == f"stage-2 (N = {2 * grids[0]})"


def test_a_floor_infeasible_only_for_the_grids_final_time_cap_is_solved_again_on_a_longer_grid():
    """Steering at most 0.2 rad, scenario-2 level 3 ended ``infeasible`` with t_f at the cap N * dt_max_s = 42 s (N = 70)."""
    building, mission = _scenario("scenario-2")
    floors = {
        floor["level"]: floor
        for floor in plan_mission(building, mission, vehicle=VehicleProfile(phi_max_rad=0.2)).model_dump(by_alias=True)["floors"]
    }
    floor = floors[3]
    assert floor["status"] == "optimal" and floor["verification"]["passed"], floor["message"]
    names = [stage["name"] for stage in floor["stages"]]
    first_grid = ["stage-1", "stage-1 (relaxed guess)", "stage-1 (reverse guess)", "stage-1 (straight guess)", "stage-2"]
    assert names[:5] == first_grid and names[-1] == "stage-2 (N = 140)"
    assert len(floor["trajectory"]["t"]) == 141


def test_a_mission_starting_on_an_exits_stop_is_planned():
    """The first leg is zero-length (it was a few centimetres to the GVD and back, which crashed the warm start).

    Nothing is driven there: J* is 0 (it was the OCP's least t_f, 0.1 s) and the trajectory is the one node.
    """
    building, mission = _scenario("scenario-1")
    stop = building.connector("exit-1").stop_on(mission.start.level)
    mission = mission.model_copy(update={"start": mission.start.model_copy(update={"x": stop.x, "y": stop.y, "heading": stop.heading})})
    result = plan_mission(building, mission).model_dump(by_alias=True)
    first = result["floors"][0]
    assert first["status"] == "optimal" and first["verification"]["passed"], first["message"]
    assert first["j_star"] == 0.0 == first["trajectory"]["t"][-1] and first["stages"] == []
    assert first["trajectory"]["x"] == [stop.x] and first["trajectory"]["y"] == [stop.y] and first["trajectory"]["jerk"] == []
    assert all(floor["status"] == "optimal" for floor in result["floors"][1:])
    assert result["j_star_total"] == pytest.approx(sum(floor["j_star"] for floor in result["floors"]))


def test_a_start_steering_angle_beyond_the_vehicles_limit_is_refused_with_its_name():
    """Just over phi_max it was an ``error`` from the verifier, well over an ``infeasible`` quoting IPOPT."""
    task = floor_task(EASY_OBSTACLES, EASY_PATH)
    task["start"]["phi"] = VehicleProfile().phi_max_rad + 1e-4
    result = solve_floor_data(task)
    assert result["status"] == "infeasible" and result["stages"] == [] and "phi_max_rad" in result["message"]
    building, mission = _scenario("scenario-1")
    mission = mission.model_copy(update={"start": mission.start.model_copy(update={"phi": -0.7})})
    with pytest.raises(InvalidMissionError, match="steering angle") as refusal:
        prepare_mission(building, mission)
    assert refusal.value.subject == "start.phi"
    # Exit selection alone refuses it too (it answered 200 for a start no trajectory can leave),
    # and so does a given plan; a vehicle that can steer that far is served.
    with pytest.raises(InvalidMissionError, match="steering angle"):
        select_exits(building, mission)
    with pytest.raises(InvalidMissionError, match="steering angle"):
        prepare_mission(building, mission, exits=["exit-1", "exit-1"])
    assert select_exits(building, mission, vehicle=VehicleProfile(phi_max_rad=0.8)).chosen >= 1


def test_a_vehicle_standing_with_both_headings_free_faces_where_it_fits():
    """Next to the east wall, heading 0 would put the footprint through it (the floor was an ``error``)."""
    result = solve_floor_data(floor_task(EASY_OBSTACLES, [(11.5, 1.5), (11.5, 1.5)], start_heading=None, goal_heading=None))
    assert result["status"] == "optimal" and result["verification"]["passed"], result["message"]
    assert result["j_star"] == 0.0 and result["trajectory"]["theta"][0] != 0.0 and result["verification"]["min_clearance_m"] >= 0.0


def test_a_vehicle_standing_on_a_pre_inflated_floor_faces_where_its_footprint_fits():
    """Inflation radius 0 (obstacles_inflated): the footprint centre is free at heading 0, the footprint is not (it was an ``error``)."""
    floor_map = prepare_floor(twelve_by_eight(EASY_OBSTACLES), 0.0)
    point = {"x": 11.75, "y": 4.0, "heading": None}
    task = FloorTask(
        level=1,
        bounds=floor_map.bounds,
        raw_parts=[part.vertices.tolist() for part in floor_map.raw_parts],
        inflated_parts=[part.vertices.tolist() for part in floor_map.inflated_parts],
        inflation_radius_m=0.0,
        start=point,
        goal=point,
        path=[(11.75, 4.0), (11.75, 4.0)],
        vehicle=VehicleProfile().model_dump(),
    ).model_dump()
    result = solve_floor_data(task)
    assert result["status"] == "optimal" and result["verification"]["passed"], result["message"]
    assert result["j_star"] == 0.0 and result["trajectory"]["theta"][0] != 0.0


def test_a_start_on_its_goal_with_another_heading_is_driven():
    """Same point, a quarter turn: a car cannot turn on the spot, so this is a real manoeuvre, not a standing floor."""
    result = solve_floor_data(floor_task(EASY_OBSTACLES, [(2.0, 4.0), (2.0, 4.0)], start_heading=0.0, goal_heading=math.pi / 2))
    assert result["status"] == "optimal" and result["verification"]["passed"], result["message"]
    assert result["j_star"] > 1.0 and len(result["trajectory"]["t"]) > 1


def test_a_mission_starting_on_its_lift_stop_facing_away_turns_round_there():
    """The first leg has zero length but a half turn: every guess sat on one point and the floor was ``infeasible``."""
    building, mission = _scenario("scenario-1")
    stop = building.connector("exit-1").stop_on(mission.start.level)
    away = mission.start.model_copy(update={"x": stop.x, "y": stop.y, "heading": (stop.heading or 0.0) + math.pi})
    result = plan_mission(building, mission.model_copy(update={"start": away}), exits=["exit-1", "exit-2"]).model_dump(by_alias=True)
    first = result["floors"][0]
    assert first["status"] == "optimal" and first["verification"]["passed"], first["message"]
    assert first["j_star"] > 5.0 and first["trajectory"]["x"][0] == stop.x and first["trajectory"]["x"][-1] == stop.x


@pytest.mark.parametrize(
    ("start_heading", "goal_heading", "expected"),
    [(0.0, math.pi, True), (0.0, math.pi / 2, True), (0.0, 0.1, False), (None, math.pi, False)],
)
def test_a_loop_guides_a_leg_too_short_to_turn_on(start_heading, goal_heading, expected):
    """The loop starts and ends on the poses, stays clear of the inflated parts and the walls, and is only made when needed."""
    vehicle = VehicleProfile()
    floor_map = prepare_floor(twelve_by_eight(EASY_OBSTACLES), vehicle.half_diagonal_m)
    inflated = [part.vertices for part in floor_map.inflated_parts]
    point = (2.0, 4.0)
    loop = turning_guide(np.array([point, point]), point, start_heading, point, goal_heading, vehicle, inflated, floor_map.free_box)
    assert (loop is not None) == expected
    if loop is not None:
        assert np.allclose(loop[0], point) and np.allclose(loop[-1], point)
        assert np.all(path_clearance_m(loop, inflated, floor_map.free_box) > 0.0)
        assert np.max(np.linalg.norm(loop - np.array(point), axis=1)) > 2.0 * vehicle.min_turning_radius_m


@pytest.mark.parametrize(
    ("goal", "goal_heading"),
    [
        ((3.0 + math.sin(math.pi / 3), 2.0 + 1.0 - math.cos(math.pi / 3)), math.pi / 3),  # 60 degrees on an arc of 1 m
        ((3.8, 2.8), math.pi / 2),  # 90 degrees on an arc of 0.8 m
    ],
)
def test_a_short_leg_that_one_arc_can_turn_gets_no_loop(goal, goal_heading):
    """Chords longer than the tightest arc's: a loop made these 54-85 % slower than the arc (review)."""
    vehicle = VehicleProfile()
    floor_map = prepare_floor(twelve_by_eight([]), vehicle.half_diagonal_m)
    start = (3.0, 2.0)
    assert turning_guide(np.array([start, goal]), start, 0.0, goal, goal_heading, vehicle, [], floor_map.free_box) is None
    result = solve_floor_data(floor_task([], [start, goal], start_heading=0.0, goal_heading=goal_heading))
    assert result["status"] == "optimal" and result["verification"]["passed"] and result["j_star"] < 15.0


def test_the_loop_taken_is_the_one_whose_middle_keeps_clear():
    """By a wall every loop is as close as its start, so the ends cannot rank them: a block above the loop ahead-left rules it out."""
    vehicle = VehicleProfile()
    floor_map = prepare_floor(twelve_by_eight([]), vehicle.half_diagonal_m)
    start = (4.0, 0.8)
    block = np.array([[5.0, 2.55], [6.0, 2.55], [6.0, 3.3], [5.0, 3.3]])
    loop = turning_guide(np.array([start, start]), start, 0.0, start, math.pi, vehicle, [block], floor_map.free_box)
    assert loop is not None
    assert np.min(path_clearance_m(loop, [block], (-1e9, -1e9, 1e9, 1e9))) > 1.0


def _corridor(width_m: float) -> Building:
    return Building.model_validate(
        {
            "format": "agv-building/1",
            "name": "corridor",
            "floors": [{"level": 0, "bounds": {"x_min": 0, "y_min": 0, "x_max": 30, "y_max": width_m}, "obstacles": []}],
            "connectors": [],
        }
    )


@pytest.mark.parametrize("width_m", [2.0, 3.0])
def test_a_half_turn_on_the_spot_in_the_middle_of_a_narrow_corridor_is_driven(width_m):
    """A loop to one side needs 2 R = 1.23 m beside the poses, more than either wall leaves: the floor was ``infeasible`` (review)."""
    pose = {"level": 0, "x": 5.0, "y": width_m / 2}
    mission = Mission.model_validate({"start": {**pose, "heading": 0.0}, "goal": {**pose, "heading": math.pi}})
    floor = plan_mission(_corridor(width_m), mission).model_dump(by_alias=True)["floors"][0]
    assert floor["status"] == "optimal" and floor["verification"]["passed"], floor["message"]
    assert floor["j_star"] == pytest.approx(floor["trajectory"]["t"][-1]) and floor["j_star"] < 35.0


def test_the_loop_out_and_back_on_both_sides_is_used_only_where_no_loop_to_one_side_fits():
    vehicle = VehicleProfile()
    for width_m, both_sides in ((4.0, False), (3.0, True)):
        floor_map = prepare_floor(_corridor(width_m).floor(0), vehicle.half_diagonal_m)
        point = (5.0, width_m / 2)
        loop = turning_guide(np.array([point, point]), point, 0.0, point, math.pi, vehicle, [], floor_map.free_box)
        assert loop is not None and np.all(path_clearance_m(loop, [], floor_map.free_box) > 0.0)
        offsets = loop[:, 1] - point[1]
        assert (offsets.min() < -0.1 and offsets.max() > 0.1) == both_sides, width_m


@pytest.mark.parametrize("name", ["warehouse-one-floor", "hospital-upward", "tower-30"])
def test_every_driven_floor_of_the_other_buildings_is_optimal_and_verified(name):
    scenario = load_scenario(SCENARIOS / f"{name}.json")
    result = plan_mission(scenario.building(), scenario.mission, vehicle=scenario.vehicle).model_dump(by_alias=True)
    assert result["floors"]
    for floor in result["floors"]:
        assert floor["status"] == "optimal", (floor["level"], floor["message"])
        assert floor["verification"]["passed"]
        assert floor["j_star"] == floor["trajectory"]["t"][-1]


def test_every_driven_floor_of_scenario_2_is_optimal_and_verified_and_level_3_beats_direct():
    building, mission = _scenario("scenario-2")
    result = plan_mission(building, mission).model_dump(by_alias=True)
    assert result["floors"]
    plan = prepare_mission(building, mission, method="direct")
    level_3 = next(task for task in plan.floor_tasks if task.level == 3)
    direct = solve_floor_data(level_3.model_dump())
    hierarchical = next(floor for floor in result["floors"] if floor["level"] == 3)
    # The paper: 39.67 s (M0) against 40.92 s (M1). Where direct's straight-line guess does not
    # lead to a solution it must say so (no J*) rather than report a bad trajectory.
    if direct["status"] == "optimal":
        assert direct["verification"]["passed"]
        assert hierarchical["j_star"] <= direct["j_star"] + 0.05
    else:
        assert direct["j_star"] is None
    for floor in result["floors"]:
        assert floor["status"] == "optimal", floor["message"]
        assert floor["verification"]["passed"]
        assert floor["j_star"] == floor["trajectory"]["t"][-1]


def test_a_collision_with_an_obstacle_outside_the_corridor_is_solved_again_with_every_obstacle():
    # Starting at rest facing up with a 3 deg/s steering rate, the vehicle drives up while it turns
    # towards the goal: into a crate that the corridor of the straight path (no padding) leaves out.
    crate = [{"id": "crate", "rect": [1.0, 2.6, 3.5, 3.6]}]
    task = floor_task(crate, [(2.0, 1.0), (10.0, 1.0)], start_heading=math.pi / 2, solver=SolverOptions(corridor_pad_m=0.0))
    result = solve_floor_data(task)
    assert [stage["name"] for stage in result["stages"]] == [
        "stage-1",
        "stage-2",
        "stage-1 (all obstacles)",
        "stage-2 (all obstacles)",
    ]
    assert result["status"] == "optimal", result["message"]
    assert result["verification"]["passed"] and result["verification"]["collision_free"]
    assert result["obstacles"] == {"total": 1, "used": 1}


def test_the_interval_count_grows_with_the_floor_in_steps_of_ten():
    vehicle, options = VehicleProfile(), SolverOptions()
    # 3 m: time guess 3 / 0.42 + 2.4 = 9.5 s, twice that fits in the smallest N (60 x 0.6 s = 36 s).
    assert choose_intervals(np.array([[0.0, 0.0], [3.0, 0.0]]), vehicle, options) == (60, 30)
    # 9 m: 23.8 s guessed, 47.7 s needed: N = 80 at dt <= 0.6 s; 20 m: 50 s guessed, N = 170.
    assert choose_intervals(np.array([[0.0, 0.0], [9.0, 0.0]]), vehicle, options) == (80, 40)
    assert choose_intervals(np.array([[0.0, 0.0], [20.0, 0.0]]), vehicle, options) == (170, 85)
    assert choose_intervals(np.array([[0.0, 0.0], [400.0, 0.0]]), vehicle, options) == (400, 200)
    assert choose_intervals(np.array([[0.0, 0.0], [20.0, 0.0]]), vehicle, SolverOptions(auto_intervals=False)) == (60, 30)


def test_hierarchical_is_no_worse_than_direct_where_both_succeed_on_scenario_1_level_1():
    building, mission = _scenario("scenario-1")
    tasks = {
        method: next(task for task in prepare_mission(building, mission, method=method).floor_tasks if task.level == 1)
        for method in ("hierarchical", "direct")
    }
    hierarchical, direct = (solve_floor_data(tasks[method].model_dump()) for method in ("hierarchical", "direct"))
    assert direct["status"] == "optimal" and direct["verification"]["passed"], direct["message"]
    assert hierarchical["status"] == "optimal" and hierarchical["verification"]["passed"], hierarchical["message"]
    assert hierarchical["j_star"] <= direct["j_star"] + 0.05


def test_a_long_floor_is_solved_on_the_larger_grid_and_verified():
    # 14.5 m of path: its time guess (36.9 s) doubled needs 123 intervals of 0.6 s, so N = 130.
    result = solve_floor_data(floor_task(EASY_OBSTACLES, [(1.0, 1.5), (10.5, 1.5), (10.5, 6.5)], goal_heading=math.pi / 2))
    assert result["status"] == "optimal", result["message"]
    assert result["verification"]["passed"]
    assert len(result["trajectory"]["jerk"]) == 130 and len(result["trajectory"]["x"]) == 131
    assert result["j_star"] == result["trajectory"]["t"][-1]


def test_stage_one_never_gets_more_than_the_largest_interval_count():
    options = SolverOptions(n_intervals=10, n_intervals_stage1=400)
    assert choose_intervals(np.array([[0.0, 0.0], [20.0, 0.0]]), VehicleProfile(), options) == (170, 400)


def test_a_thin_wall_beside_a_long_run_raises_n_instead_of_failing():
    # Pre-inflated 5 cm wall: steps may not exceed 1.5 x 5 cm, so N = 60 caps t_f below the 10 s
    # the straight run needs at full speed; N is raised until it leaves twice that.
    task = floor_task([], [(2.0, 4.0), (8.0, 4.0)])
    wall = [(2.0, 4.8), (8.0, 4.8), (8.0, 4.85), (2.0, 4.85)]
    task["raw_parts"], task["inflated_parts"] = [wall], [wall]
    result = solve_floor_data(task)
    assert result["status"] == "optimal", result["message"]
    assert result["verification"]["passed"]


def test_a_final_time_cap_below_the_least_time_is_refused_with_a_reason():
    result = solve_floor_data(floor_task([], [(1.0, 4.0), (10.0, 4.0)], solver=SolverOptions(t_f_max_s=5.0)))
    assert result["status"] == "infeasible" and result["stages"] == [] and result["j_star"] is None
    assert "capped at 5 s" in result["message"] and "15 s" in result["message"]


@pytest.mark.parametrize("model", ["area", "lse"])
def test_a_gap_beside_a_triangular_obstacle_is_driven_with_either_obstacle_model(model):
    """A 2.4 m gap between a wall and the point of a wedge: the area model called it infeasible (it kept the vehicle 1.2 m from thin triangles)."""
    obstacles = [{"id": "wedge", "polygon": [[4.0, 3.0], [11.0, 4.0], [4.0, 5.0]]}, {"id": "wall", "rect": [0.0, 3.5, 1.6, 4.5]}]
    task = floor_task(
        obstacles,
        [(3.0, 1.0), (3.0, 4.0), (3.0, 7.0)],
        start_heading=math.pi / 2,
        goal_heading=math.pi / 2,
        solver=SolverOptions(obstacle_model=model),
    )
    result = solve_floor_data(task)
    assert result["status"] == "optimal", result["message"]
    assert result["verification"]["passed"]
    assert result["j_star"] < 14.0  # about 12.9 s: straight through the gap


def test_an_infeasible_at_the_tunnelling_cap_is_solved_again_on_a_longer_grid():
    """A fast vehicle's t_f is capped by the tunnelling bound (steps <= 1.5 x the thinnest part) before N * dt_max_s.

    Both caps grow with N, but only the second was recognised: the floor ended ``infeasible``.
    Stage 2 on the longer grid takes about 1,270 iterations (three obstacle-slot rounds) since the
    speed bound holds between nodes too (715 before): the reason stage 2's default cap is 1,500.
    Those iterations take 7-11 s of CPU on the machines tested, about the default 10 s CPU cap, so
    the test lifts the time caps: it checks the refinement, not the machine's speed.
    """
    building, mission = _scenario("scenario-2")
    fast = VehicleProfile(phi_max_rad=0.2, v_max_m_s=3.0, a_max_m_s2=2.0, jerk_max_m_s3=5.0)
    untimed = SolverOptions(stage2=StageCaps(tol=1e-6, max_iter=1500, max_cpu_time_s=120.0, max_wall_time_s=240.0))
    task = next(task for task in prepare_mission(building, mission, vehicle=fast, solver=untimed).floor_tasks if task.level == 3)
    result = solve_floor_data(task.model_dump())
    assert result["status"] == "optimal" and result["verification"]["passed"], result["message"]
    first_stage_2 = next(stage for stage in result["stages"] if stage["name"] == "stage-2")
    assert first_stage_2["status"] == "infeasible" and first_stage_2["n_intervals"] == 60
    assert result["stages"][-1]["name"] == "stage-2 (N = 120)"


def test_a_fixed_grid_whose_cap_stops_the_solve_says_so_and_how_to_lift_it():
    """20 intervals of at most 0.6 s cap t_f at 12 s, below what Scenario 1 level 3 needs; the message said only "infeasible"."""
    building, mission = _scenario("scenario-1")
    plan = prepare_mission(building, mission, solver=SolverOptions(n_intervals=20, auto_intervals=False))
    result = solve_floor_data(next(task for task in plan.floor_tasks if task.level == 3).model_dump())
    assert result["status"] == "infeasible" and {
        stage["n_intervals"] for stage in result["stages"] if stage["name"].startswith("stage-2")
    } == {20}
    assert "t_f at the grid's cap of 12 s" in result["message"] and "the grid is fixed" in result["message"], result["message"]
    assert "local verdict" not in result["message"]


def test_after_a_miss_outside_the_corridor_longer_grids_constrain_every_obstacle():
    """A hard start whose swing hits an obstacle the corridor left out, then needs a longer grid (RK4 defect at 1.5 m/s).

    The longer grid repeated the corridor's whole attempt and its miss before solving with every obstacle.
    """
    building, mission = _scenario("scenario-2")
    start = mission.start.model_copy(
        update={"x": 7.6305544340311, "y": 3.459331803215811, "heading": -1.3255011034372366, "phi": -0.4297765004400741}
    )
    vehicle = VehicleProfile(v_max_m_s=1.5, a_max_m_s2=1.0, jerk_max_m_s3=2.0)
    task = prepare_mission(building, mission.model_copy(update={"start": start}), vehicle=vehicle).floor_tasks[0]
    result = solve_floor_data(task.model_dump())
    assert result["status"] == "optimal" and result["verification"]["passed"], result["message"]
    names = [stage["name"] for stage in result["stages"]]
    refined = [name for name in names if "N = " in name]
    assert "stage-2 (all obstacles)" in names and refined, names
    assert all("all obstacles" in name for name in refined), names
    assert result["obstacles"]["used"] == result["obstacles"]["total"]


# Two racks with an aisle between them; the goal faces down the aisle, the start is below it, and
# the vehicle reverses at 1 cm/s: backing up the aisle from below would take minutes.
AISLE_BUILDING = Building.model_validate(
    {
        "format": "agv-building/1",
        "name": "aisle",
        "floors": [_floor_dict([{"id": "rack-a", "rect": [4.0, 2.0, 5.0, 6.0]}, {"id": "rack-b", "rect": [6.5, 2.0, 7.5, 6.0]}])],
        "connectors": [],
    }
)
AISLE_MISSION = Mission.model_validate(
    {"start": {"level": 1, "x": 5.75, "y": 0.8, "heading": 0.0}, "goal": {"level": 1, "x": 5.75, "y": 4.0, "heading": -math.pi / 2}}
)
SLOW_REVERSE = VehicleProfile(v_min_m_s=-0.01)


def test_a_goal_facing_down_an_aisle_entered_from_below_is_reached_round_the_racks_by_a_vehicle_that_cannot_back_in():
    """Every guess along the shortest path (up the aisle from below) fails; the path held to the
    headings (round the racks and down the aisle) is driven."""
    building, mission, vehicle = AISLE_BUILDING, AISLE_MISSION, SLOW_REVERSE
    plan = prepare_mission(building, mission, vehicle=vehicle)
    (task,) = plan.floor_tasks
    assert task.aligned_path is not None and max(y for _, y in task.aligned_path) > 6.0
    # The baselines stay the paper's single attempts: their tasks carry no such path.
    assert prepare_mission(building, mission, vehicle=vehicle, method="direct").floor_tasks[0].aligned_path is None
    result = solve_floor_data(task.model_dump())
    assert result["status"] == "optimal", result["message"]
    assert result["verification"]["passed"]
    names = [(stage["name"], stage["status"]) for stage in result["stages"]]
    assert ("stage-1 (aligned path)", "optimal") in names
    assert all(status != "optimal" for name, status in names if name.startswith("stage-1") and "aligned" not in name)
    # Independently of the solver's report: the vehicle comes down the aisle from above, driving forward.
    y, v = np.array(result["trajectory"]["y"]), np.array(result["trajectory"]["v"])
    last_fifth = slice(-(len(v) // 5), -1)
    assert y.max() > 6.0 + task.inflation_radius_m and np.all(v[last_fifth] > 0.0) and np.all(np.diff(y[last_fifth]) < 0.0)
    assert math.remainder(result["trajectory"]["theta"][-1] + math.pi / 2, 2.0 * math.pi) == pytest.approx(0.0, abs=1e-3)


def test_an_infeasible_verdict_not_at_a_grid_cap_is_called_local_and_another_method_finds_a_trajectory():
    """With t_f at most 30 s, direct's single attempt from the straight segment ends infeasible
    (its final time is under the option's cap, not the grid's, so no refinement): the message says
    the verdict is IPOPT's from that start. Hierarchical, from other starts, finds a trajectory."""
    options = SolverOptions(t_f_max_s=30.0)
    direct = prepare_mission(AISLE_BUILDING, AISLE_MISSION, vehicle=SLOW_REVERSE, method="direct", solver=options)
    result = solve_floor_data(direct.floor_tasks[0].model_dump())
    assert result["status"] == "infeasible" and len(result["stages"]) == 1
    assert result["message"].startswith("stage 2 ended with IPOPT status Infeasible_Problem_Detected")
    assert "a local verdict" in result["message"] and "grid" not in result["message"]
    hierarchical = prepare_mission(AISLE_BUILDING, AISLE_MISSION, vehicle=SLOW_REVERSE, solver=options)
    found = solve_floor_data(hierarchical.floor_tasks[0].model_dump())
    assert found["status"] == "optimal" and found["verification"]["passed"] and found["j_star"] <= 30.0


@pytest.mark.parametrize(("heading_rad", "refused"), [(math.pi, True), (0.0, False), (None, False)])
def test_a_pose_is_checked_at_its_footprint_centre_where_it_has_a_heading(heading_rad, refused):
    """0.05 m more than the half-diagonal from the left wall: the rear axle is free, and the
    footprint centre (0.2 m ahead) is too, unless the pose faces the wall."""
    vehicle = VehicleProfile()
    building = Building.model_validate({"format": "agv-building/1", "name": "room", "floors": [_floor_dict([])], "connectors": []})
    x_m = vehicle.half_diagonal_m + 0.05
    mission = Mission.model_validate(
        {"start": {"level": 1, "x": x_m, "y": 4.0, "heading": heading_rad}, "goal": {"level": 1, "x": 9.0, "y": 4.0, "heading": 0.0}}
    )
    if not refused:
        assert prepare_mission(building, mission, vehicle=vehicle).floor_tasks
        return
    with pytest.raises(InvalidMissionError) as caught:
        prepare_mission(building, mission, vehicle=vehicle)
    assert caught.value.subject == "start"
    centre_x_m = x_m - vehicle.center_offset_m
    assert f"footprint centre ({centre_x_m:.3f}, 4.000)" in str(caught.value) and "closer to a wall" in str(caught.value)


def test_a_slow_reverse_into_the_aisle_gives_way_to_the_way_round_when_that_could_be_quicker():
    """warehouse-one-floor with a vehicle that reverses at 0.3 m/s: along the shortest path stage 1
    converges, backing up the goal's aisle (J* 48.3 s). Driving the aligned path (round the racks
    and down the aisle) takes at least 33.4 s, less than that, so it is tried too, and stage 2
    from each route decides: 32.6 s."""
    scenario = load_scenario(SCENARIOS / "warehouse-one-floor.json")
    vehicle = (scenario.vehicle or VehicleProfile()).model_copy(update={"v_min_m_s": -0.3})
    (task,) = prepare_mission(scenario.building(), scenario.mission, vehicle=vehicle).floor_tasks
    result = solve_floor_data(task.model_dump())
    assert result["status"] == "optimal" and result["verification"]["passed"], result["message"]
    status = {stage["name"]: stage["status"] for stage in result["stages"]}
    assert status["stage-1"] == "optimal" and status["stage-1 (aligned path)"] == "optimal"
    assert status["stage-2"] == "optimal" and status["stage-2 (aligned path)"] == "optimal"
    assert result["j_star"] < 36.0  # backing in took 48.3 s
    assert max(result["trajectory"]["y"]) > 6.5 and min(result["trajectory"]["v"]) > -0.05  # round the top, forwards


def test_when_the_verifier_refuses_the_shorter_of_two_stage_2_optima_the_other_is_taken(monkeypatch):
    """The slow-reverse warehouse floor has two stage-2 optima (round the racks 32.6 s, backing in
    48.3 s). Were the shorter refused (as a docked corner's sweep can be), the floor would not be an
    ``error`` while the other passes: the verifier is real, only told to refuse trajectories under 40 s."""
    import planner_core.trajectory.floor_solve as floor_solve

    real_verify = floor_solve._verify

    def refusing_short(task, trajectory):
        verification = real_verify(task, trajectory)
        if trajectory.t[-1] < 40.0:
            verification = verification.model_copy(update={"passed": False, "problems": ["refused by the test"]})
        return verification

    monkeypatch.setattr(floor_solve, "_verify", refusing_short)
    scenario = load_scenario(SCENARIOS / "warehouse-one-floor.json")
    vehicle = (scenario.vehicle or VehicleProfile()).model_copy(update={"v_min_m_s": -0.3})
    (task,) = prepare_mission(scenario.building(), scenario.mission, vehicle=vehicle).floor_tasks
    result = solve_floor_data(task.model_dump())
    assert result["status"] == "optimal" and result["verification"]["passed"], result["message"]
    assert 45.0 < result["j_star"] < 50.0 and min(result["trajectory"]["v"]) < -0.2  # the other optimum: backing in


DOCK_CRATE = {"id": "crate", "rect": [6.0, 3.0, 7.0, 5.0]}


@pytest.mark.parametrize(
    ("label", "obstacles", "gap_m"),
    [
        ("crate", [DOCK_CRATE], 0.005),
        ("crate", [DOCK_CRATE], 0.015),
        ("crate", [DOCK_CRATE, {"id": "pillar", "rect": [3.0, 5.5, 3.5, 6.0]}, {"id": "box", "rect": [8.0, 1.0, 9.0, 1.5]}], 0.005),
        ("wall", [], 0.001),
    ],
)
def test_a_start_docked_closer_than_the_margin_to_what_it_faces_is_driven_away(label, obstacles, gap_m):
    """Its footprint centre is free but within solver.margin_m (2 cm) of the inflated crate or the
    wall it faces. From rest no first step gains the margin, so the points near the start need come
    no nearer than the start is (before: infeasible on every grid, 2-7 s). With three obstacles
    each point has two slots, which the allowance must follow."""
    vehicle = VehicleProfile()
    r_m, d_m = vehicle.half_diagonal_m, vehicle.center_offset_m
    start = (
        {"level": 1, "x": 6.0 - r_m - gap_m - d_m, "y": 4.0, "heading": 0.0}
        if label == "crate"
        else {"level": 1, "x": r_m + gap_m + d_m, "y": 4.0, "heading": math.pi}
    )
    goal_y_m = 7.2 if len(obstacles) > 1 else 6.5
    building = Building.model_validate({"format": "agv-building/1", "name": "dock", "floors": [_floor_dict(obstacles)], "connectors": []})
    mission = Mission.model_validate({"start": start, "goal": {"level": 1, "x": 2.0, "y": goal_y_m, "heading": 0.0}})
    (task,) = prepare_mission(building, mission, vehicle=vehicle).floor_tasks
    result = solve_floor_data(task.model_dump())
    assert result["status"] == "optimal" and result["verification"]["passed"], result["message"]
    assert result["verification"]["min_clearance_m"] > 0.0


@pytest.mark.parametrize("end", ["start", "goal"])
def test_a_docked_end_costs_the_leg_almost_nothing(end):
    """A 0.5 m leg straight out of (or into) a dock: docked 1 mm from the crate, its J* is within
    3 % of the same leg docked 3 cm away (outside the margin). A window of a fixed count of
    intervals stretched it to 7.5 s against 3.4 s."""
    vehicle = VehicleProfile()
    r_m, d_m = vehicle.half_diagonal_m, vehicle.center_offset_m
    building = Building.model_validate(
        {"format": "agv-building/1", "name": "dock", "floors": [_floor_dict([DOCK_CRATE])], "connectors": []}
    )

    def j_star(gap_m: float) -> float:
        docked = {"level": 1, "x": 6.0 - r_m - gap_m - d_m, "y": 4.0, "heading": 0.0}
        away = {"level": 1, "x": 6.0 - r_m - 0.03 - d_m - 0.5, "y": 4.0, "heading": 0.0}
        poses = {"start": docked, "goal": away} if end == "start" else {"start": away, "goal": docked}
        (task,) = prepare_mission(building, Mission.model_validate(poses), vehicle=vehicle).floor_tasks
        result = solve_floor_data(task.model_dump())
        assert result["status"] == "optimal" and result["verification"]["passed"], result["message"]
        return result["j_star"]

    assert j_star(0.001) <= 1.03 * j_star(0.03)


def test_an_unknown_method_is_refused_before_any_exit_selection(monkeypatch):
    scenario = load_scenario(Path(__file__).resolve().parents[2] / "scenarios" / "scenario-1.json")
    monkeypatch.setattr("planner_core.mission.select_exits", lambda *args, **kwargs: pytest.fail("exits were selected"))
    with pytest.raises(ValueError, match="method 'foo' is not one of hierarchical, direct, two-stage"):
        plan_mission(scenario.building(), scenario.mission, method="foo")


def test_a_stage_2_tolerance_looser_than_the_verifiers_is_named_not_blamed_on_the_grid():
    """IPOPT closes the defects only to its tol: at 0.1, Scenario 1 level 2 leaves a 4e-3 RK4 defect.
    No longer grid helps, so none is tried, and the message says which option to tighten."""
    scenario = load_scenario(Path(__file__).resolve().parents[2] / "scenarios" / "scenario-1.json")
    loose = SolverOptions(stage2=StageCaps(tol=0.1, max_iter=1500, max_cpu_time_s=10.0, max_wall_time_s=20.0))
    plan = prepare_mission(scenario.building(), scenario.mission, solver=loose)
    floor = solve_floor_data(next(task for task in plan.floor_tasks if task.level == 2).model_dump())
    assert floor["status"] == "error", floor["message"]
    assert "solver.stage2.tol = 0.1 is looser than the verifier's defect tolerance" in floor["message"]
    assert [stage["name"] for stage in floor["stages"]] == ["stage-1", "stage-2"]


def test_a_task_stored_before_poses_carried_their_level_is_solved_as_its_level():
    """Jobs queued across the upgrade hold tasks whose start and goal have no ``level``: the task's is taken."""
    task = floor_task(EASY_OBSTACLES, EASY_PATH)
    stored = {**task, "level": 4, "start": {k: v for k, v in task["start"].items() if k != "level"}}
    stored["goal"] = {k: v for k, v in task["goal"].items() if k != "level"}
    result = solve_floor_data(json.loads(json.dumps(stored)))
    assert result["status"] == "optimal", result["message"]
    assert result["level"] == result["from"]["level"] == result["to"]["level"] == 4


def test_a_diverged_trajectory_is_refused_by_the_verifier_not_raised():
    """NaN states reach the verifier, which refuses them outright; only a trajectory kept in a result is validated."""
    trajectory = Trajectory.model_construct(
        t=[0.0, 1.0], x=[1.0, math.nan], y=[1.0, 1.0], v=[0.0, 0.0], a=[0.0, 0.0], theta=[0.0, 0.0], phi=[0.0, 0.0], jerk=[0.0], omega=[0.0]
    )
    report = verify_trajectory(trajectory, vehicle=VehicleProfile(), raw_parts=[], bounds=(0.0, 0.0, 12.0, 8.0))
    assert not report.passed and "finite" in report.problems[0]

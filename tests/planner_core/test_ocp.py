import logging
import os
import subprocess
import sys
import time
from collections import OrderedDict
from dataclasses import replace

import casadi as ca
import numpy as np
import pytest
import shapely

from planner_core.map.floor_map import prepare_floor
from planner_core.map.geometry import inflate_convex
from planner_core.mission import solve_floor_data
from planner_core.tasks import SolverOptions
from planner_core.trajectory.ocp import (
    END_RELAX_FACTOR,
    IpoptCaps,
    OcpInstance,
    OcpStructure,
    check_points,
    end_allowance,
    ipopt_status_to_status,
    meets_parts_outside_slots,
    nearest_slots,
    obstacle_values,
    solve_ocp,
)
from planner_core.trajectory.ocp import nlp as ocp_nlp
from planner_core.trajectory.ocp.bounds import _centre_box_bounds
from planner_core.trajectory.ocp.nlp import _build_nlp
from planner_core.trajectory.ocp.obstacles import _obstacle_rows
from planner_core.trajectory.warm_start import full_guess_from_simple, path_guess
from planner_core.vehicle import VehicleProfile
from tests.planner_core.trajectory_cases import EASY_OBSTACLES, EASY_PATH, HARD_OBSTACLES, HARD_PATH, floor_task, twelve_by_eight

VEHICLE = VehicleProfile()
STAGE2 = IpoptCaps(tol=1e-6, max_iter=1000, max_cpu_time_s=20.0, max_wall_time_s=40.0)


def easy_instance() -> OcpInstance:
    floor_map = prepare_floor(twelve_by_eight(EASY_OBSTACLES), VEHICLE.half_diagonal_m)
    return OcpInstance(
        bounds=floor_map.bounds,
        free_box=floor_map.free_box,
        vehicle=VEHICLE,
        start_xy=EASY_PATH[0],
        start_heading_rad=0.0,
        start_phi_rad=0.0,
        goal_xy=EASY_PATH[-1],
        goal_heading_rad=0.0,
        obstacles=[part.vertices for part in floor_map.inflated_parts],
        t_f_min_s=1.0,
        t_f_max_s=60.0,
    )


def easy_guess(n: int = 60):
    simple = path_guess(np.array(EASY_PATH), start_heading_rad=0.0, start_phi_rad=0.0, vehicle=VEHICLE, n_intervals=n, m_points=10)
    return full_guess_from_simple(simple, n, VEHICLE)


@pytest.mark.parametrize("model", ["area", "lse"])
def test_full_ocp_reaches_the_goal_at_rest_for_both_obstacle_models(model):
    structure = OcpStructure("full", 60, 1, 4, model)
    solution = solve_ocp(structure, easy_instance(), easy_guess(), STAGE2)
    assert solution.status == "optimal", solution.ipopt_status
    x, y, v, a, theta, phi = solution.states
    assert np.allclose([x[-1], y[-1], v[-1], a[-1], phi[-1]], [EASY_PATH[-1][0], EASY_PATH[-1][1], 0, 0, 0], atol=1e-6)
    # Straight 9 m at 0.6 m/s with a 0.25 m/s^2 and 0.5 m/s^3 limits: a little over 17 s.
    assert 15.0 < solution.t_f_s < 20.0


def test_the_nlp_is_built_once_per_structure_and_reused():
    structure = OcpStructure("full", 40, 1, 4, "area")
    first = solve_ocp(structure, easy_instance(), easy_guess(40), STAGE2)
    second = solve_ocp(structure, easy_instance(), easy_guess(40), STAGE2)
    assert second.build_time_s == 0.0 and first.t_f_s == pytest.approx(second.t_f_s, abs=1e-6)


def test_a_build_waiting_on_the_clock_is_not_taken_from_the_solves_cpu_time(monkeypatch):
    """The build's wall time was subtracted from the CPU time: on a busy machine cpu_time_s went negative."""
    real_pieces = ocp_nlp._pieces

    def slow_pieces(structure):
        time.sleep(0.5)  # wall time without CPU time within the build, as when it waits for a core
        return real_pieces(structure)

    monkeypatch.setattr(ocp_nlp, "_NLP_CACHE", OrderedDict())
    monkeypatch.setattr(ocp_nlp, "_pieces", slow_pieces)
    started = time.process_time()
    solution = solve_ocp(OcpStructure("full", 60, 1, 4, "area"), easy_instance(), easy_guess(), STAGE2)
    spent_s = time.process_time() - started
    assert solution.status == "optimal" and solution.build_time_s >= 0.5
    assert 0.0 < solution.cpu_time_s < spent_s and solution.wall_time_s > 0.0


def test_a_one_off_ipopt_instance_is_part_of_the_solve_not_a_build():
    """Retries on what is left of a stage's caps make their IPOPT instance anew each time: that is per-solve cost."""
    structure = OcpStructure("full", 40, 1, 4, "area")
    solve_ocp(structure, easy_instance(), easy_guess(40), STAGE2)  # the NLP is built and kept
    left = IpoptCaps(tol=1e-6, max_iter=987, max_cpu_time_s=19.0, max_wall_time_s=39.0)
    solution = solve_ocp(structure, easy_instance(), easy_guess(40), left, cache_solver=False)
    assert solution.status == "optimal" and solution.build_time_s == 0.0 and solution.cpu_time_s > 0.0


def test_a_cpu_cap_ends_in_time_limit():
    tiny = IpoptCaps(tol=1e-6, max_iter=1000, max_cpu_time_s=1e-3, max_wall_time_s=1e-3)
    solution = solve_ocp(OcpStructure("full", 60, 1, 4, "area"), easy_instance(), easy_guess(), tiny)
    assert solution.status == "time-limit"


def test_ipopt_statuses_map_to_the_result_vocabulary():
    assert ipopt_status_to_status("Solve_Succeeded") == "optimal"
    assert ipopt_status_to_status("Infeasible_Problem_Detected") == "infeasible"
    assert ipopt_status_to_status("Maximum_Iterations_Exceeded") == "iteration-limit"
    assert ipopt_status_to_status("Maximum_WallTime_Exceeded") == "time-limit"
    assert ipopt_status_to_status("Invalid_Number_Detected") == "error"


def test_each_check_point_gets_its_nearest_parts_and_misses_outside_them_are_found():
    instance = easy_instance()
    instance = replace(
        instance,
        obstacles=[
            np.array([[5.0, 3.0], [6.0, 3.0], [6.0, 8.0], [5.0, 8.0]]),
            np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]),
        ],
    )
    structure = OcpStructure("full", 10, 1, 4, "area")
    rows = _obstacle_rows(structure, instance)
    points = np.array([[5.5, 1.5, 0.5, 3.0], [2.0, 1.5, 0.5, 8.0]])
    values = obstacle_values(structure, instance, rows, points)
    assert values.shape == (4, 2)
    assert values[0, 0] > 0.9 and values[2, 1] < 0.0  # 1 m below the pillar; inside the corner box
    assert list(nearest_slots(values, 1)[:, 0]) == [0, 1, 1, 0]
    assert not meets_parts_outside_slots(values, nearest_slots(values, 1))
    assert meets_parts_outside_slots(values, np.array([[0], [0], [0], [0]]))  # point 2 is inside part 1


@pytest.mark.parametrize("slots", [2, 3])
def test_with_few_slots_per_point_the_answer_still_clears_every_part(slots):
    task = floor_task(HARD_OBSTACLES, HARD_PATH, solver=SolverOptions(obstacle_slots=slots))
    result = solve_floor_data(task)
    assert result["status"] == "optimal", result["message"]
    assert result["verification"]["passed"]
    floor_map = prepare_floor(twelve_by_eight(HARD_OBSTACLES), VEHICLE.half_diagonal_m)
    instance = easy_instance()
    instance = replace(instance, obstacles=[part.vertices for part in floor_map.inflated_parts])
    trajectory = result["trajectory"]
    states = np.array([trajectory[name] for name in ("x", "y", "v", "a", "theta", "phi")])
    structure = OcpStructure("full", states.shape[1] - 1, slots, 4, "area")
    values = obstacle_values(
        structure, instance, _obstacle_rows(structure, instance), check_points(structure, states, VEHICLE.center_offset_m)
    )
    assert values.min() >= -1e-6


@pytest.mark.parametrize(
    "structure",
    [
        OcpStructure("full", 12, 2, 4, "area"),
        OcpStructure("simplified", 8, 2, 4, "area"),
        OcpStructure("full", 10, 3, 5, "lse"),
        OcpStructure("simplified", 6, 0, 3, "area"),
        OcpStructure("full", 8, 0, 3, "area", "rectangle"),
        OcpStructure("full", 8, 0, 3, "area", "rectangle", reaching_rows=True),
        OcpStructure("simplified", 6, 0, 3, "area", "rectangle"),
    ],
    ids=str,
)
@pytest.mark.parametrize("assembly", ["SX", "MX"])
def test_the_block_assembled_derivatives_equal_casadis_own(structure, assembly, monkeypatch):
    """Gradient and Jacobian exactly; the Hessian is that of the Lagrangian without the disc model's obstacle rows, with
    the rectangle model's box rows (both assemblies)."""
    monkeypatch.setattr(ocp_nlp, "SX_ASSEMBLY_MAX_INTERVALS", 10**6 if assembly == "SX" else 0)
    compiled = _build_nlp(structure)
    nlp, derivatives = compiled.nlp, compiled.derivatives
    assert isinstance(nlp["x"], getattr(ca, assembly))
    symbolic = getattr(ca, assembly)
    lam_f, lam_g = symbolic.sym("lam_f"), symbolic.sym("lam_g", nlp["g"].numel())
    without_obstacles = nlp["g"].numel() - (0 if structure.rectangle else compiled.g_obstacles)
    lagrangian = lam_f * nlp["f"] + ca.dot(lam_g[:without_obstacles], nlp["g"][:without_obstacles])
    reference = {
        "grad_f": ca.Function("grad_f", [nlp["x"], nlp["p"]], [nlp["f"], ca.gradient(nlp["f"], nlp["x"])]),
        "jac_g": ca.Function("jac_g", [nlp["x"], nlp["p"]], [nlp["g"], ca.jacobian(nlp["g"], nlp["x"])]),
        "hess_lag": ca.Function("hess_lag", [nlp["x"], nlp["p"], lam_f, lam_g], [ca.triu(ca.hessian(lagrangian, nlp["x"])[0])]),
    }
    rng = np.random.default_rng(3)
    for _ in range(3):
        x, p = rng.normal(size=nlp["x"].numel()), np.abs(rng.normal(size=nlp["p"].numel())) + 0.1
        arguments = {"grad_f": (x, p), "jac_g": (x, p), "hess_lag": (x, p, rng.uniform(0.1, 2.0), rng.normal(size=nlp["g"].numel()))}
        for name, function in derivatives.items():
            ours, theirs = function(*arguments[name]), reference[name](*arguments[name])
            for mine, expected in zip(ours if isinstance(ours, tuple) else [ours], theirs if isinstance(theirs, tuple) else [theirs]):
                mine, expected = np.array(ca.densify(mine)).ravel(), np.array(ca.densify(expected)).ravel()
                assert np.allclose(mine, expected, rtol=1e-10, atol=1e-10 * max(1.0, np.abs(expected).max())), name


def test_interior_centres_keep_the_margin_from_the_walls_and_the_fixed_ends_need_only_the_free_box():
    instance = easy_instance()
    lower, upper = _centre_box_bounds(instance, 4, 10.0)
    fx_min, fy_min, fx_max, fy_max = instance.free_box
    lower, upper = lower.reshape(5, 2), upper.reshape(5, 2)
    assert np.allclose(lower[[0, -1]], [fx_min, fy_min]) and np.allclose(upper[[0, -1]], [fx_max, fy_max])
    assert np.allclose(lower[1:-1], [fx_min + instance.margin_m, fy_min + instance.margin_m])
    assert np.allclose(upper[1:-1], [fx_max - instance.margin_m, fy_max - instance.margin_m])


def test_near_an_end_pose_within_the_margin_of_a_wall_or_part_the_points_need_come_no_nearer_than_it():
    """A start whose footprint centre is 5 mm from the free box's left wall and 5 mm from a part:
    the check points within END_RELAX_FACTOR times the time to move margin_m from rest (jerk
    limited: (6 margin / jerk)^(1/3)) may stay that close; later ones keep the margin, and
    nothing changes near a goal with room."""
    instance = easy_instance()
    fx_min = instance.free_box[0]
    d = VEHICLE.center_offset_m
    centre_x = fx_min + 0.005
    part = np.array([[centre_x + 0.005, 0.0], [centre_x + 1.0, 0.0], [centre_x + 1.0, 3.0], [centre_x + 0.005, 3.0]])
    tight = replace(instance, start_xy=(centre_x - d, 1.5), obstacles=[part])
    n, t_f_s = 20, 10.0
    window_s = END_RELAX_FACTOR * (6.0 * tight.margin_m / VEHICLE.jerk_max_m_s3) ** (1.0 / 3.0)
    node_times_s = np.arange(n + 1) * t_f_s / n
    mid_times_s = (np.arange(n) + 0.5) * t_f_s / n
    inside = node_times_s <= window_s
    assert 2 < inside.sum() < n // 2  # the test's grid puts a few nodes in the window
    lower, _ = _centre_box_bounds(tight, n, t_f_s)
    lower = lower.reshape(n + 1, 2)
    assert np.allclose(lower[1:-1][inside[1:-1], 0], centre_x)
    assert np.allclose(lower[1:-1][~inside[1:-1], 0], fx_min + tight.margin_m)
    structure = OcpStructure("full", n, 1, 4, "area")
    rows = _obstacle_rows(structure, tight)
    allowance = end_allowance(structure, tight, rows, t_f_s)
    own = obstacle_values(structure, tight, rows, np.array([[centre_x], [1.5]]))[0, 0]
    assert own < 0.0  # the pose itself is within the margin of the part
    near = np.concatenate([node_times_s <= window_s, mid_times_s <= window_s])
    assert np.allclose(allowance[near, 0], own) and np.all(allowance[~near] == 0.0)
    # A grid twice as fine: the same time window, twice the points (not a fixed count of intervals).
    finer = end_allowance(OcpStructure("full", 2 * n, 1, 4, "area"), tight, rows, t_f_s)
    finer_node_times_s = np.arange(2 * n + 1) * t_f_s / (2 * n)
    assert np.array_equal(finer[: 2 * n + 1, 0] < 0.0, finer_node_times_s <= window_s)
    assert np.all(end_allowance(structure, instance, _obstacle_rows(structure, instance), t_f_s) == 0.0)


def test_a_part_left_out_of_the_slots_is_met_and_the_solve_is_repeated_until_the_answer_clears_it(caplog):
    # One slot per point, filled at a guess that detours far above a block on the straight line:
    # there the decoy is every point's nearest part, so the first answer drives through the block.
    obstacles = [{"id": "block", "rect": [5.0, 0.8, 6.0, 2.2]}, {"id": "decoy", "rect": [3.0, 7.3, 8.0, 7.8]}]
    floor_map = prepare_floor(twelve_by_eight(obstacles), VEHICLE.half_diagonal_m)
    instance = easy_instance()
    instance = replace(instance, obstacles=[part.vertices for part in floor_map.inflated_parts])
    detour = [(1.0, 1.5), (1.0, 6.5), (10.0, 6.5), (10.0, 1.5)]
    simple = path_guess(np.array(detour), start_heading_rad=0.0, start_phi_rad=0.0, vehicle=VEHICLE, n_intervals=60, m_points=20)
    guess = full_guess_from_simple(simple, 60, VEHICLE)
    instance = replace(instance, start_xy=detour[0], goal_xy=detour[-1], t_f_max_s=60 * 0.6)
    structure = OcpStructure("full", 60, 1, 4, "area")
    with caplog.at_level(logging.DEBUG, logger="planner_core.trajectory.ocp"):
        solution = solve_ocp(structure, instance, guess, STAGE2)
    assert "solving again" in caplog.text
    assert solution.status == "optimal", solution.ipopt_status
    rows = _obstacle_rows(structure, instance)
    values = obstacle_values(structure, instance, rows, check_points(structure, solution.states, VEHICLE.center_offset_m))
    assert values.min() >= -1e-6


def test_a_repeated_vertex_does_not_spoil_the_part_data():
    instance = easy_instance()
    instance = replace(instance, obstacles=[np.array([[5.0, 3.0], [6.0, 3.0], [6.0, 3.0], [6.0, 8.0], [5.0, 8.0]])])
    structure = OcpStructure("full", 10, 1, 5, "area")
    rows = _obstacle_rows(structure, instance)
    assert np.all(np.isfinite(rows))
    assert obstacle_values(structure, instance, rows, np.array([[5.5], [2.0]]))[0, 0] > 0.9


@pytest.mark.parametrize("preset, expected", [(None, "1"), ("2", "2")])
def test_the_ipopt_plugin_loads_single_threaded_blas_unless_told_otherwise(preset, expected):
    """Importing planner_core sets OPENBLAS_NUM_THREADS before numpy, scipy and IPOPT's plugin load OpenBLAS.

    So after a solver is built and numpy has multiplied matrices, the process has one thread (each
    OpenBLAS copy would start its own pool otherwise).
    """
    env = {key: value for key, value in os.environ.items() if key != "OPENBLAS_NUM_THREADS"}
    if preset is not None:
        env["OPENBLAS_NUM_THREADS"] = preset
    code = (
        "import os, planner_core.trajectory.ocp as ocp, numpy\n"
        "from planner_core.trajectory.ocp.nlp import _solver_for\n"
        "compiled, _ = ocp.compiled_nlp(ocp.OcpStructure('full', 4, 2, 4, 'area'))\n"
        "_solver_for(compiled, ocp.IpoptCaps(1e-6, 10, 10.0, 10.0))\n"
        "numpy.ones((300, 300)) @ numpy.ones((300, 300))\n"
        "print(os.environ['OPENBLAS_NUM_THREADS'], len(os.listdir('/proc/self/task')))"
    )
    result = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    setting, threads = result.stdout.split()
    assert setting == expected
    if preset is None:
        assert threads == "1"


def test_the_nlp_cache_keeps_the_most_recently_used_structures(monkeypatch):
    monkeypatch.setattr(ocp_nlp, "NLP_CACHE_SIZE", 2)
    monkeypatch.setattr(ocp_nlp, "_NLP_CACHE", OrderedDict())
    first, second, third = (OcpStructure("full", n, 2, 4, "area") for n in (3, 4, 5))
    ocp_nlp.compiled_nlp(first)
    ocp_nlp.compiled_nlp(second)
    assert ocp_nlp.compiled_nlp(first)[1] == 0.0  # a hit, and now the most recent
    ocp_nlp.compiled_nlp(third)
    assert list(ocp_nlp._NLP_CACHE) == [first, third]
    assert ocp_nlp.compiled_nlp(second)[1] > 0.0  # evicted, so built again


def test_floors_of_one_structure_solve_in_threads_at_once():
    """Two threads solving floors that share an NLP get the serial answers (one shared IPOPT instance crashed the process).

    Run in a subprocess so that a crash fails this test instead of ending the test session.
    """
    code = (
        "import threading\n"
        "from planner_core.map.building import load_scenario\n"
        "from planner_core.mission import prepare_mission, solve_floor_data\n"
        "scenario = load_scenario('scenarios/scenario-1.json')\n"
        "tasks = [t.model_dump() for t in prepare_mission(scenario.building(), scenario.mission).floor_tasks if t.level in (3, 1)]\n"
        "def answer(task):\n"
        "    result = solve_floor_data(task)\n"
        "    return result['status'], result['j_star'], [s['iterations'] for s in result['stages']]\n"
        "serial = [answer(task) for task in tasks]\n"
        "for _ in range(3):\n"
        "    answers = [None, None]\n"
        "    def run(i):\n"
        "        answers[i] = answer(tasks[i])\n"
        "    threads = [threading.Thread(target=run, args=(i,)) for i in range(2)]\n"
        "    [thread.start() for thread in threads]\n"
        "    [thread.join() for thread in threads]\n"
        "    assert answers == serial, (answers, serial)\n"
        "print(serial[0][0], serial[1][0])\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-2000:]
    assert result.stdout.split() == ["optimal", "optimal"]


@pytest.mark.parametrize(
    "raw",
    [
        np.array([[0.0, 0.0], [2.0, 0.0], [0.0, 2.0]]),  # a right triangle
        np.array([[0.0, 0.0], [3.0, 0.0], [0.0, 0.5]]),  # a thin one
        np.array([[0.0, 0.0], [2.0, 0.0], [3.0, 1.0], [1.0, 2.5], [-0.5, 1.0]]),  # a pentagon
    ],
)
def test_the_area_model_keeps_the_margin_from_any_inflated_part_and_little_more(raw):
    """The constraint holds a few mm beyond the margin all round the part and fails within the margin of an edge.

    Thresholding the sum of half heights at its largest value inside (a vertex) kept the vehicle
    0.35 m from a right triangle and 1.2 m from a thin one: the sum is constant only for
    centrally symmetric parts such as rectangles.
    """
    instance = easy_instance()
    part = inflate_convex(raw, VEHICLE.half_diagonal_m)
    instance = replace(instance, obstacles=[part])
    structure = OcpStructure("full", 10, 1, len(part), "area")
    rows = _obstacle_rows(structure, instance)
    shape = shapely.Polygon(part)
    beyond_m = instance.margin_m + structure.n_vertices * instance.eps_area + 5e-3
    for distance_m in (beyond_m, 0.1, 0.5):
        ring = np.array(shape.buffer(distance_m, quad_segs=32).exterior.coords)[:-1]
        assert np.all(obstacle_values(structure, instance, rows, ring.T)[:, 0] >= 0.0), distance_m
    # Half the margin out from the middle of each edge: too close.
    middles = 0.5 * (part + np.roll(part, -1, axis=0))
    edges = np.roll(part, -1, axis=0) - part
    outward = np.column_stack([edges[:, 1], -edges[:, 0]]) / np.linalg.norm(edges, axis=1)[:, None]
    near = middles + 0.5 * instance.margin_m * outward
    assert np.all(obstacle_values(structure, instance, rows, near.T)[:, 0] < 0.0)

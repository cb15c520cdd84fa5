import numpy as np
import pytest

from planner_core.floor_map import prepare_floor
from planner_core.hierarchical import full_guess_from_simple, path_guess
from planner_core.ocp import IpoptCaps, OcpInstance, OcpStructure, ipopt_status_to_status, solve_ocp
from planner_core.vehicle import VehicleProfile
from tests.planner_core.trajectory_cases import EASY_OBSTACLES, EASY_PATH, twelve_by_eight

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
    structure = OcpStructure("full", 60, 4, 4, model)
    solution = solve_ocp(structure, easy_instance(), easy_guess(), STAGE2)
    assert solution.status == "optimal", solution.ipopt_status
    x, y, v, a, theta, phi = solution.states
    assert np.allclose([x[-1], y[-1], v[-1], a[-1], phi[-1]], [EASY_PATH[-1][0], EASY_PATH[-1][1], 0, 0, 0], atol=1e-6)
    # Straight 9 m at 0.6 m/s with a 0.25 m/s^2 and 0.5 m/s^3 limits: a little over 17 s.
    assert 15.0 < solution.t_f_s < 20.0


def test_the_nlp_is_built_once_per_structure_and_reused():
    structure = OcpStructure("full", 40, 4, 4, "area")
    first = solve_ocp(structure, easy_instance(), easy_guess(40), STAGE2)
    second = solve_ocp(structure, easy_instance(), easy_guess(40), STAGE2)
    assert second.build_time_s == 0.0 and first.t_f_s == pytest.approx(second.t_f_s, abs=1e-6)


def test_a_cpu_cap_ends_in_time_limit():
    tiny = IpoptCaps(tol=1e-6, max_iter=1000, max_cpu_time_s=1e-3, max_wall_time_s=1e-3)
    solution = solve_ocp(OcpStructure("full", 60, 4, 4, "area"), easy_instance(), easy_guess(), tiny)
    assert solution.status == "time-limit"


def test_ipopt_statuses_map_to_the_result_vocabulary():
    assert ipopt_status_to_status("Solve_Succeeded") == "optimal"
    assert ipopt_status_to_status("Infeasible_Problem_Detected") == "infeasible"
    assert ipopt_status_to_status("Maximum_Iterations_Exceeded") == "iteration-limit"
    assert ipopt_status_to_status("Maximum_WallTime_Exceeded") == "time-limit"
    assert ipopt_status_to_status("Invalid_Number_Detected") == "error"

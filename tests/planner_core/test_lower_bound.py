"""The certified lower bound on t_f: exact 1-D times, the envelope, shortest paths, and J* >= bound."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner_core.map.building import load_scenario
from planner_core.mission import prepare_mission, solve_floor_data
from planner_core.tasks import FloorTask
from planner_core.trajectory.lower_bound import (
    envelope_distance_m,
    floor_lower_bound,
    growth_radius_m,
    lower_bound_s,
    min_time_s,
    s_curve_min_time_s,
    shortest_path,
)
from planner_core.vehicle import VehicleProfile
from tests.planner_core.trajectory_cases import floor_task

V_M_S, A_M_S2, J_M_S3 = 0.6, 0.25, 0.5
SCENARIOS = "scenarios"


def _integrate_jerk_schedule(schedule: list[tuple[float, float]]) -> tuple[float, float, float, float]:
    """Exact (distance, v, a, max v) after piecewise-constant jerk ``[(jerk, duration), ...]`` from rest."""
    s = v = a = 0.0
    peak = 0.0
    for jerk, duration in schedule:
        s += v * duration + a * duration**2 / 2 + jerk * duration**3 / 6
        v += a * duration + jerk * duration**2 / 2
        a += jerk * duration
        peak = max(peak, v)
    return s, v, a, peak


def _s_curve_schedule(peak_m_s: float, cruise_s: float) -> list[tuple[float, float]]:
    """Jerk schedule of the symmetric S-curve reaching ``peak_m_s`` with a cruise of ``cruise_s``."""
    if peak_m_s * J_M_S3 >= A_M_S2**2:
        jerk_s, hold_s = A_M_S2 / J_M_S3, peak_m_s / A_M_S2 - A_M_S2 / J_M_S3
    else:
        jerk_s, hold_s = math.sqrt(peak_m_s / J_M_S3), 0.0
    up = [(J_M_S3, jerk_s), (0.0, hold_s), (-J_M_S3, jerk_s)]
    return up + [(0.0, cruise_s)] + [(-j, d) for j, d in up]


@pytest.mark.parametrize("distance_m", [0.05, 0.2, 1.0, 1.74, 5.0, 17.3])
def test_s_curve_time_is_reached_by_a_bang_bang_profile_of_that_distance(distance_m: float) -> None:
    time_s = s_curve_min_time_s(distance_m, V_M_S, A_M_S2, J_M_S3)
    # Find the peak speed whose schedule lasts exactly that long and check it covers the distance at rest.
    acceleration_s = V_M_S / A_M_S2 + A_M_S2 / J_M_S3
    if time_s >= 2 * acceleration_s:
        schedule = _s_curve_schedule(V_M_S, time_s - 2 * acceleration_s)
    else:
        low, high = 0.0, V_M_S
        for _ in range(200):
            middle = 0.5 * (low + high)
            duration = sum(d for _, d in _s_curve_schedule(middle, 0.0))
            low, high = (middle, high) if duration < time_s else (low, middle)
        schedule = _s_curve_schedule(low, 0.0)
    distance, v_end, a_end, peak = _integrate_jerk_schedule(schedule)
    assert sum(d for _, d in schedule) == pytest.approx(time_s, rel=1e-9)
    assert distance == pytest.approx(distance_m, rel=1e-7)
    assert abs(v_end) < 1e-9 and abs(a_end) < 1e-9 and peak <= V_M_S + 1e-9


@pytest.mark.parametrize("distance_m", [0.01, 0.3, 1.0, 1.7, 1.74, 3.0, 20.0])
def test_certified_time_is_the_s_curve_once_cruise_is_reached_and_never_above_it(distance_m: float) -> None:
    certified_s = min_time_s(distance_m, V_M_S, A_M_S2, J_M_S3)
    exact_s = s_curve_min_time_s(distance_m, V_M_S, A_M_S2, J_M_S3)
    assert certified_s <= exact_s + 1e-12
    assert envelope_distance_m(certified_s, V_M_S, A_M_S2, J_M_S3) == pytest.approx(distance_m, rel=1e-9)
    if distance_m >= V_M_S * (V_M_S / A_M_S2 + A_M_S2 / J_M_S3):
        assert certified_s == pytest.approx(exact_s, rel=1e-12)


@settings(max_examples=60, deadline=None)
@given(
    duration_s=st.floats(0.5, 40.0),
    weights=st.lists(st.floats(-1.0, 1.0), min_size=1, max_size=6),
)
def test_no_admissible_motion_with_reversals_travels_farther_than_the_envelope(duration_s: float, weights: list[float]) -> None:
    # v = sum w_k sin^2(k pi t / T): at rest at both ends (v = a = 0), reversing when the weights differ in sign.
    t = np.linspace(0.0, duration_s, 4001)
    dt = t[1] - t[0]
    v = sum(w * np.sin((k + 1) * np.pi * t / duration_s) ** 2 for k, w in enumerate(weights))
    if not np.any(np.abs(v) > 1e-9):
        return
    a = np.gradient(v, dt)
    jerk = np.gradient(a, dt)
    scale = min(V_M_S / np.max(np.abs(v)), A_M_S2 / max(np.max(np.abs(a)), 1e-12), J_M_S3 / max(np.max(np.abs(jerk)), 1e-12))
    travelled_m = np.trapezoid(np.abs(scale * v), t)
    assert travelled_m <= envelope_distance_m(duration_s, V_M_S, A_M_S2, J_M_S3) * (1 + 1e-3)


def test_growth_is_the_distance_from_the_rear_axle_to_the_nearest_footprint_edge() -> None:
    assert growth_radius_m(VehicleProfile()) == pytest.approx(0.1)
    assert growth_radius_m(VehicleProfile(rear_overhang_m=0.3, width_m=0.4)) == pytest.approx(0.2)
    assert growth_radius_m(VehicleProfile(rear_overhang_m=0.0)) == 0.0


def test_shortest_path_wraps_the_grown_corner_of_a_wall() -> None:
    # A wall x in [5, 6], y in [0, 6]; from (2, 1) to (9, 1) the point must pass above y = 6 + growth.
    wall = np.array([[5.0, 0.0], [6.0, 0.0], [6.0, 6.0], [5.0, 6.0]])
    growth_m = 0.1
    length_m, path, is_fallback = shortest_path((0, 0, 12, 8), [wall], (2.0, 1.0), (9.0, 1.0), growth_m)
    assert not is_fallback
    # Exact: tangent from the start to the disc of radius growth at corner (5, 6), its arc, the top, and back down.
    centre_distance_m = math.hypot(3.0, 5.0)
    tangent_m = math.sqrt(centre_distance_m**2 - growth_m**2)
    arc_rad = math.atan2(5.0, 3.0) + math.asin(growth_m / centre_distance_m)
    exact_m = 2 * (tangent_m + growth_m * arc_rad) + 1.0
    # Chords inside the arcs make it a little shorter than exact, never longer.
    assert exact_m - 0.01 < length_m <= exact_m
    assert all(y <= 8 - growth_m + 1e-9 for _, y in path)


def test_straight_run_optimum_is_the_bound() -> None:
    vehicle = VehicleProfile()
    for distance_m in (1.0, 8.0):
        task = FloorTask.model_validate(floor_task([], [(1.0, 4.0), (1.0 + distance_m, 4.0)]))
        result = solve_floor_data(task.model_dump())
        assert result["status"] == "optimal"
        bound_s = lower_bound_s(task)
        exact_s = s_curve_min_time_s(distance_m, vehicle.v_max_m_s, vehicle.a_max_m_s2, vehicle.jerk_max_m_s3)
        assert bound_s <= exact_s
        assert bound_s <= result["j_star"] <= exact_s * 1.005


def test_bound_never_exceeds_j_star_on_the_solved_floors_of_scenario_1() -> None:
    scenario = load_scenario(f"{SCENARIOS}/scenario-1.json")
    plan = prepare_mission(scenario.building(), scenario.mission, vehicle=scenario.vehicle)
    for task in plan.floor_tasks:
        bound = floor_lower_bound(task)
        result = solve_floor_data(task.model_dump())
        assert result["status"] == "optimal"
        assert not bound.is_straight_line_fallback
        assert 0 < bound.time_s <= result["j_star"]

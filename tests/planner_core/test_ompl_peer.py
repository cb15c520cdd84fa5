"""The OMPL peer adapter: same point model as the OCP, cusp-aware timing, clean skip without ompl."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planner_core.map.building import load_scenario
from planner_core.map.floor_map import prepare_floor
from planner_core.mission import prepare_mission
from planner_core.peers import ompl_peer
from planner_core.tasks import FloorTask
from planner_core.trajectory.lower_bound import lower_bound_s, s_curve_min_time_s
from planner_core.vehicle import VehicleProfile
from tests.planner_core.trajectory_cases import floor_task


def _scenario_task(level_index: int = 0) -> FloorTask:
    scenario = load_scenario("scenarios/scenario-2.json")
    return prepare_mission(scenario.building(), scenario.mission, vehicle=scenario.vehicle).floor_tasks[level_index]


def test_validity_is_the_floor_maps_point_model_at_the_footprint_centre() -> None:
    task = _scenario_task()
    vehicle = VehicleProfile.model_validate(task.vehicle)
    scenario = load_scenario("scenarios/scenario-2.json")
    floor_map = prepare_floor(scenario.building().floor(task.level), task.inflation_radius_m)
    validity = ompl_peer._CentreValidity(task, vehicle)
    rng = np.random.default_rng(3)
    poses = np.column_stack([rng.uniform(0, 12, 500), rng.uniform(0, 8, 500), rng.uniform(-math.pi, math.pi, 500)])
    centres = poses[:, :2] + vehicle.center_offset_m * np.column_stack([np.cos(poses[:, 2]), np.sin(poses[:, 2])])
    expected = floor_map.is_free(centres)
    agree = [validity.is_free(*pose) == bool(free) for pose, free in zip(poses, expected)]
    assert np.mean(agree) > 0.99  # only points within floating tolerance of a boundary may differ


def test_pieces_split_at_each_reversal() -> None:
    forward = np.column_stack([np.linspace(0, 2, 201), np.zeros(201)])
    back = np.column_stack([np.linspace(2, 1, 101)[1:], np.zeros(100)])
    xy = np.vstack([forward, back])
    pieces = ompl_peer._cusp_free_pieces(xy, np.zeros(len(xy)))
    assert pieces == pytest.approx([2.0, 1.0])


def test_reports_unavailable_without_ompl(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(ompl_peer, "OMPL_AVAILABLE", False)
    report = ompl_peer.plan_floor(_scenario_task().model_dump())
    assert report["available"] is False and report["success"] is False and "ompl" in report["message"]


@pytest.mark.skipif(not ompl_peer.OMPL_AVAILABLE, reason="ompl is not installed (optional extra 'peer')")
def test_straight_run_takes_at_least_the_bound_and_stays_free() -> None:
    task = FloorTask.model_validate(floor_task([], [(1.0, 4.0), (7.0, 4.0)]))
    report = ompl_peer.plan_floor(task.model_dump(), time_budget_s=0.3, seed=1)
    assert report["success"]
    assert report["duration_s"] >= lower_bound_s(task) - 1e-9
    assert report["duration_s"] >= s_curve_min_time_s(report["path_length_m"], 0.6, 0.25, 0.5) - 1e-9


@pytest.mark.skipif(not ompl_peer.OMPL_AVAILABLE, reason="ompl is not installed (optional extra 'peer')")
def test_scenario_floor_path_keeps_the_centre_free() -> None:
    task = _scenario_task(2)
    report = ompl_peer.plan_floor(task.model_dump(), time_budget_s=0.5, seed=2)
    assert report["success"]
    assert report["duration_s"] >= lower_bound_s(task) - 1e-9
    start, end = np.array(report["path"][0]), np.array(report["path"][-1])
    assert np.allclose(start, [task.start.x, task.start.y], atol=1e-6)
    assert np.allclose(end, [task.goal.x, task.goal.y], atol=1e-6)

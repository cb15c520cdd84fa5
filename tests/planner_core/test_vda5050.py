"""VDA 5050 orders: valid against the 2.1.0 schema, NURBS within 5 cm of the plan by their own de Boor evaluation."""

from __future__ import annotations

import json
import math
from pathlib import Path

import jsonschema
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString, Point

from planner_core import load_scenario, plan_mission, vda5050_order
from planner_core.exports.vda5050 import fit_nurbs

ROOT = Path(__file__).resolve().parents[2]
SCHEMA = json.loads((ROOT / "tests" / "data" / "vda5050" / "order-2.1.0.schema").read_text())


def de_boor(knots: list[float], control: np.ndarray, degree: int, u: float) -> np.ndarray:
    """The curve point at ``u`` by de Boor's algorithm, written here apart from the exporter (weights 1)."""
    t = np.asarray(knots, dtype=float)
    n = len(control) - 1
    k = degree
    span = n if u >= t[n + 1] else int(np.searchsorted(t, u, side="right") - 1)
    span = min(max(span, k), n)
    d = [control[j + span - k].astype(float) for j in range(k + 1)]
    for r in range(1, k + 1):
        for j in range(k, r - 1, -1):
            left, right = t[j + span - k], t[j + 1 + span - r]
            alpha = 0.0 if right == left else (u - left) / (right - left)
            d[j] = (1.0 - alpha) * d[j - 1] + alpha * d[j]
    return d[k]


def curve_points(trajectory: dict, count: int = 400) -> np.ndarray:
    control = np.array([[p["x"], p["y"]] for p in trajectory["controlPoints"]])
    return np.array([de_boor(trajectory["knotVector"], control, trajectory["degree"], u) for u in np.linspace(0.0, 1.0, count)])


@pytest.fixture(scope="module")
def scenario_1_result():
    scenario = load_scenario(ROOT / "scenarios" / "scenario-1.json")
    return scenario, plan_mission(scenario.building(), scenario.mission)


def test_an_order_validates_against_the_2_1_0_schema_and_numbers_its_sequence(scenario_1_result):
    scenario, result = scenario_1_result
    names = [scenario.floor(floor.level).name for floor in result.floors]
    order = vda5050_order(result, order_id="job-1", manufacturer="acme", serial_number="agv-7", map_ids=names, header_id=3)
    jsonschema.validate(order, SCHEMA)
    assert (order["version"], order["orderId"], order["headerId"], order["manufacturer"]) == ("2.1.0", "job-1", 3, "acme")
    sequence = sorted(
        [(n["sequenceId"], "node", n) for n in order["nodes"]] + [(e["sequenceId"], "edge", e) for e in order["edges"]], key=lambda x: x[0]
    )
    assert [s for s, _, _ in sequence] == list(range(len(sequence)))
    assert [kind for _, kind, _ in sequence] == ["node", "edge"] * (len(order["edges"])) + ["node"]
    for (_, _, before), (_, _, edge), (_, _, after) in zip(sequence[::2], sequence[1::2], sequence[2::2]):
        assert (edge["startNodeId"], edge["endNodeId"]) == (before["nodeId"], after["nodeId"])
    assert {n["nodePosition"]["mapId"] for n in order["nodes"]} == set(names)


def test_nodes_sit_at_each_floors_start_stops_and_goal(scenario_1_result):
    scenario, result = scenario_1_result
    order = vda5050_order(result, order_id="o", manufacturer="m", serial_number="s")
    nodes = {n["nodeId"]: n for n in order["nodes"]}
    for floor in result.floors:
        start, end = nodes[f"level-{floor.level}-start"]["nodePosition"], nodes[f"level-{floor.level}-end"]["nodePosition"]
        assert (start["x"], start["y"]) == pytest.approx((floor.from_pose.x, floor.from_pose.y), abs=1e-6)
        assert (end["x"], end["y"]) == pytest.approx((floor.to.x, floor.to.y), abs=1e-3)
        assert math.cos(end["theta"] - floor.trajectory.theta[-1]) == pytest.approx(1.0)
        assert -math.pi <= end["theta"] <= math.pi
    rides = [n for n in order["nodes"] if n["actions"]]
    assert [a["actionType"] for n in rides for a in n["actions"]] == ["liftRide"] * len(result.rides)
    parameters = {p["key"]: p["value"] for p in rides[0]["actions"][0]["actionParameters"]}
    assert parameters["connector"] == result.exits[0] and parameters["toMapId"] == f"level-{result.floors[1].level}"


def test_every_drive_edge_follows_the_planned_path_within_5_cm_and_caps_its_speed(scenario_1_result):
    _, result = scenario_1_result
    order = vda5050_order(result, order_id="o", manufacturer="m", serial_number="s")
    drives = [e for e in order["edges"] if "trajectory" in e]
    points = {(round(x, 9), round(y, 9)) for f in result.floors for x, y in zip(f.trajectory.x, f.trajectory.y)}
    planned_paths = [LineString(np.column_stack([f.trajectory.x, f.trajectory.y])) for f in result.floors]
    for edge in drives:
        curve = curve_points(edge["trajectory"])
        knots = edge["trajectory"]["knotVector"]
        assert len(knots) == len(edge["trajectory"]["controlPoints"]) + edge["trajectory"]["degree"] + 1
        assert knots == sorted(knots) and knots[0] == 0.0 and knots[-1] == 1.0
        assert min(max(path.distance(Point(p)) for p in curve) for path in planned_paths) <= 0.05
        assert edge["maxSpeed"] <= result.vehicle.v_max_m_s + 1e-6 and edge["orientationType"] == "TANGENTIAL"
    assert len(points) > 100
    reversing = [e for e in drives if e["orientation"] == pytest.approx(math.pi)]
    assert reversing, "scenario 1 reverses on levels 3 and 1: those stretches are their own edges"


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31), st.floats(0.005, 0.1))
def test_a_fitted_curve_stays_within_its_tolerance_both_ways(seed, tolerance_m):
    rng = np.random.default_rng(seed)
    steps = rng.normal(0.0, 0.2, size=(rng.integers(5, 80), 2)) + np.array([0.3, 0.0])
    points = np.cumsum(steps, axis=0)
    curve = fit_nurbs(points, tolerance_m)
    control = np.array(curve.control_points)
    samples = np.array([de_boor(curve.knots, control, curve.degree, u) for u in np.linspace(0.0, 1.0, 40 * len(points))])
    path = LineString(points)
    # The exporter checks 16 samples per point, this test 40: the chords between samples differ by millimetres.
    assert max(path.distance(Point(p)) for p in samples) <= tolerance_m + 2e-3
    assert max(LineString(samples).distance(Point(p)) for p in points) <= tolerance_m + 2e-3
    assert np.allclose(samples[0], points[0], atol=1e-9) and np.allclose(samples[-1], points[-1], atol=1e-9)


def test_a_result_with_a_floor_without_trajectory_is_not_exported(scenario_1_result):
    _, result = scenario_1_result
    broken = result.model_copy(update={"floors": [result.floors[0].model_copy(update={"trajectory": None}), *result.floors[1:]]})
    with pytest.raises(ValueError, match="only optimal, verified floors are exported: level 3 without trajectory"):
        vda5050_order(broken, order_id="o", manufacturer="m", serial_number="s")
    # A floor the verifier refused keeps its trajectory, but no vehicle must be sent along it.
    refused = result.model_copy(update={"floors": [result.floors[0].model_copy(update={"status": "error"}), *result.floors[1:]]})
    with pytest.raises(ValueError, match="level 3 error"):
        vda5050_order(refused, order_id="o", manufacturer="m", serial_number="s")
    with pytest.raises(ValueError, match="planned before rides were recorded"):
        vda5050_order(result.model_copy(update={"rides": []}), order_id="o", manufacturer="m", serial_number="s")


def test_solver_noise_round_a_stop_is_no_reversal_and_names_repeat_safely(scenario_1_result):
    _, result = scenario_1_result
    floor = result.floors[1]  # level 2 drives forwards only
    noisy_v = list(floor.trajectory.v)
    noisy_v[1], noisy_v[2], noisy_v[-2] = 2e-6, -2e-6, -3e-6
    noisy = floor.model_copy(update={"trajectory": floor.trajectory.model_copy(update={"v": noisy_v})})
    only = result.model_copy(update={"floors": [noisy], "rides": []})
    order = vda5050_order(only, order_id="o", manufacturer="m", serial_number="s", map_ids=["L2"])
    assert [e["orientation"] for e in order["edges"]] == [0.0]
    twice = vda5050_order(result, order_id="o", manufacturer="m", serial_number="s", map_ids=["same", "same", "L1"])
    assert [n["nodePosition"]["mapId"] for n in twice["nodes"] if n["nodeId"].endswith("-start")] == ["level-3", "level-2", "L1"]
    assert all(a["actionId"].startswith("o-ride-") for n in twice["nodes"] for a in n["actions"])

"""The rectangle collision model: free boxes along the warm start, poses judged by the real body, doors and docks."""

import math
from dataclasses import replace

import numpy as np
import pytest
import shapely

from planner_core.errors import InvalidMissionError, NoFeasiblePlanError
from planner_core.map.building import Scenario
from planner_core.mission import plan_mission
from planner_core.tasks import SolverOptions
from planner_core.trajectory.ocp.blocks import _GLOBAL_PARAMETERS, _pieces
from planner_core.trajectory.ocp.boxes import BOX_REACH_M, Box, FreeSpace, body_corners, grow_box, heading_ranges, interval_boxes
from planner_core.trajectory.ocp.problem import OcpStructure
from planner_core.trajectory.ocp.solve import JOURNEY_BOX_ROUNDS
from planner_core.trajectory.verify import verify_trajectory
from planner_core.vehicle import VehicleProfile

VEHICLE = VehicleProfile()
RECTANGLE = SolverOptions(collision_model="rectangle")
DOOR_SLACK_M = 0.25  # the door is this much wider than the body
DOCK_GAP_M = 0.03  # the docked body's rear is this far from the bay's back wall


def _scenario(obstacles: list[dict], start: dict, goal: dict) -> Scenario:
    return Scenario.model_validate(
        {
            "format": "agv-building/1",
            "name": "tight",
            "floors": [{"level": 1, "bounds": {"x_min": 0, "y_min": 0, "x_max": 8, "y_max": 4}, "obstacles": obstacles}],
            "connectors": [],
            "mission": {"start": {"level": 1, **start}, "goal": {"level": 1, **goal}},
        }
    )


def door_scenario() -> Scenario:
    """A wall across the floor at x = 4 with a door DOOR_SLACK_M wider than the body."""
    half = 0.5 * (VEHICLE.width_m + DOOR_SLACK_M)
    walls = [{"id": "wall-south", "rect": [3.95, 0.0, 4.05, 2.0 - half]}, {"id": "wall-north", "rect": [3.95, 2.0 + half, 4.05, 4.0]}]
    return _scenario(walls, {"x": 1.0, "y": 2.0, "heading": 0.0}, {"x": 7.0, "y": 2.0, "heading": 0.0})


def dock_scenario(gap_m: float = DOCK_GAP_M) -> Scenario:
    """A bay 10 cm wider than the body each side at the floor's east edge; the goal backs in, its rear ``gap_m`` from the edge."""
    half = 0.5 * VEHICLE.width_m + 0.1
    bay = [{"id": "bay-south", "rect": [7.0, 0.0, 8.0, 2.0 - half]}, {"id": "bay-north", "rect": [7.0, 2.0 + half, 8.0, 4.0]}]
    goal_x = 8.0 - gap_m - VEHICLE.rear_overhang_m
    return _scenario(bay, {"x": 3.0, "y": 2.0, "heading": math.pi}, {"x": goal_x, "y": 2.0, "heading": math.pi})


def _plan(scenario: Scenario, solver: SolverOptions):
    return plan_mission(scenario.building(), scenario.mission, vehicle=VEHICLE, solver=solver)


def _verified_densely(scenario: Scenario, floor) -> None:
    """The verifier again, at 1 cm between the body's checks, against the raw obstacles of the building as given."""
    building = scenario.building()
    floor_def = building.floor(1)
    raw = [np.asarray(obstacle.vertices(), dtype=float) for obstacle in floor_def.obstacles]
    b = floor_def.bounds
    report = verify_trajectory(
        floor.trajectory,
        vehicle=VEHICLE,
        raw_parts=raw,
        bounds=(b.x_min, b.y_min, b.x_max, b.y_max),
        spacing_m=0.01,
        heading_step_rad=0.005,
    )
    assert report.passed, report.problems


def test_a_door_a_quarter_metre_wider_than_the_body_is_closed_to_the_disc_and_driven_with_the_rectangle():
    scenario = door_scenario()
    with pytest.raises(NoFeasiblePlanError):
        _plan(scenario, SolverOptions(collision_model="disc"))
    floor = _plan(scenario, RECTANGLE).floors[0]
    assert floor.status == "optimal", floor.message
    assert floor.verification.passed
    _verified_densely(scenario, floor)
    through = [y for x, y in zip(floor.trajectory.x, floor.trajectory.y) if 3.9 < x < 4.1]
    assert through and all(abs(y - 2.0) < 0.5 * DOOR_SLACK_M for y in through)


def test_a_reverse_dock_three_centimetres_from_the_wall_is_refused_by_the_disc_and_driven_with_the_rectangle():
    scenario = dock_scenario()
    with pytest.raises(InvalidMissionError, match="disc model"):
        _plan(scenario, SolverOptions(collision_model="disc"))
    floor = _plan(scenario, RECTANGLE).floors[0]
    assert floor.status == "optimal", floor.message
    _verified_densely(scenario, floor)
    trajectory = floor.trajectory
    rear_bumper_x = max(corner[0] for corner in VEHICLE.footprint_corners(trajectory.x[-1], trajectory.y[-1], trajectory.theta[-1]))
    assert rear_bumper_x == pytest.approx(8.0 - DOCK_GAP_M, abs=1e-3)
    assert min(trajectory.v) < -0.05  # it backs in


def test_with_the_rectangle_a_pose_whose_body_overlaps_an_obstacle_is_refused_naming_it():
    scenario = dock_scenario(gap_m=-0.05)  # the rear 5 cm into the floor's edge
    with pytest.raises(InvalidMissionError, match="the floor's edge"):
        _plan(scenario, RECTANGLE)
    docked = dock_scenario()
    overlapping = docked.model_copy(
        update={"mission": docked.mission.model_copy(update={"goal": docked.mission.goal.model_copy(update={"y": 1.85})})}
    )
    with pytest.raises(InvalidMissionError, match="rectangle .* overlaps obstacle 'bay-south'"):
        _plan(overlapping, RECTANGLE)


def _random_obstacles(rng: np.random.Generator, count: int) -> list[np.ndarray]:
    parts = []
    for _ in range(count):
        centre = rng.uniform([0.5, 0.5], [9.5, 5.5])
        angles = np.sort(rng.uniform(0, 2 * math.pi, size=rng.integers(3, 7)))
        radius = rng.uniform(0.1, 0.6)
        ring = centre + radius * np.column_stack([np.cos(angles), np.sin(angles)])
        hull = shapely.Polygon(ring).convex_hull
        parts.append(np.asarray(hull.exterior.coords)[:-1][::-1] if not hull.exterior.is_ccw else np.asarray(hull.exterior.coords)[:-1])
    return parts


@pytest.mark.parametrize("seed", range(6))
def test_a_grown_box_holds_its_seed_is_clear_of_every_obstacle_and_each_side_stops_at_one_or_at_its_reach(seed):
    rng = np.random.default_rng(seed)
    bounds = (0.0, 0.0, 10.0, 6.0)
    obstacles = _random_obstacles(rng, 12)
    space = FreeSpace(obstacles, bounds)
    polygons = [shapely.Polygon(part) for part in obstacles]
    grown = 0
    for _ in range(40):
        pose = np.array([*rng.uniform([1, 1], [9, 5]), rng.uniform(-math.pi, math.pi)])
        corners = body_corners(VEHICLE, pose[None])[0]
        if any(shapely.Polygon(corners).intersection(polygon).area > 0 for polygon in polygons):
            continue
        seed_box = Box((float(pose[0]), float(pose[1])), float(pose[2]), *_extent(corners, pose))
        box = grow_box(space, seed_box)
        grown += 1
        assert box.holds(corners, 1e-9)
        body = shapely.Polygon(box.corners())
        assert all(body.intersection(polygon).area < 1e-9 for polygon in polygons)
        assert shapely.box(*bounds).buffer(1e-9).contains(body)
        for side, outward in (("u_max", 1), ("u_min", -1), ("w_max", 1), ("w_min", -1)):
            reached = abs(getattr(box, side) - getattr(seed_box, side)) >= BOX_REACH_M - 1e-9
            pushed = Box(box.origin, box.heading_rad, **{**_sides(box), side: getattr(box, side) + outward * 0.01})
            blocked = any(shapely.Polygon(pushed.corners()).intersection(p).area > 1e-12 for p in polygons) or not shapely.box(
                *bounds
            ).buffer(1e-9).contains(shapely.Polygon(pushed.corners()))
            assert reached or blocked, side
    assert grown >= 10


def _extent(corners: np.ndarray, pose: np.ndarray) -> tuple[float, float, float, float]:
    frame = Box((float(pose[0]), float(pose[1])), float(pose[2]), 0, 0, 0, 0)
    uw = frame.local(corners)
    return float(uw[:, 0].min()), float(uw[:, 0].max()), float(uw[:, 1].min()), float(uw[:, 1].max())


def _sides(box: Box) -> dict:
    return {"u_min": box.u_min, "u_max": box.u_max, "w_min": box.w_min, "w_max": box.w_max}


@pytest.mark.parametrize("seed", range(3))
def test_the_parts_near_a_box_are_those_whose_bounding_boxes_meet_the_box_grown_by_the_reach(seed):
    rng = np.random.default_rng(seed)
    obstacles = _random_obstacles(rng, 12)
    space = FreeSpace(obstacles, (0.0, 0.0, 10.0, 6.0))
    for index in range(30):
        u_min, w_min = rng.uniform(-1.0, 0.0, 2)
        # Every third a point (a seed of the origin alone), whose reach still turns with its frame.
        size = (0.0, 0.0) if index % 3 == 0 else (1.0, 0.5)
        box = Box(tuple(rng.uniform([1, 1], [9, 5])), float(rng.uniform(-math.pi, math.pi)), u_min, u_min + size[0], w_min, w_min + size[1])
        for reach_m in (0.0, 0.7, BOX_REACH_M):
            grown = Box(box.origin, box.heading_rad, box.u_min - reach_m, box.u_max + reach_m, box.w_min - reach_m, box.w_max + reach_m)
            if size[0]:
                mitred = shapely.Polygon(box.corners()).buffer(reach_m, join_style="mitre")  # the grown box, as shapely grows it
                assert shapely.Polygon(grown.corners()).symmetric_difference(mitred).area < 1e-9
            envelope = shapely.box(*grown.corners().min(axis=0), *grown.corners().max(axis=0))
            expected = [i for i, polygon in enumerate(space.polygons) if shapely.box(*polygon.bounds).intersects(envelope)]
            assert sorted(space.near(box, reach_m).tolist()) == expected


def test_interval_boxes_hold_both_bodies_of_a_free_warm_start_with_the_margin_but_never_cut_a_fixed_end():
    bounds = (0.0, 0.0, 8.0, 4.0)
    wall = np.array([(0.0, 2.0 - 0.15 - 0.01), (8.0, 2.0 - 0.15 - 0.01), (8.0, 0.0), (0.0, 0.0)])[::-1]
    space = FreeSpace([wall], bounds)
    xs = np.linspace(1.0, 6.0, 21)
    poses = np.column_stack([xs, np.full_like(xs, 2.0), np.zeros_like(xs)])  # 1 cm from the wall, closer than the margin
    bodies = body_corners(VEHICLE, poses)
    n = len(poses) - 1
    ends = (np.zeros(n, dtype=bool), np.zeros(n, dtype=bool))
    ends[0][0] = ends[1][-1] = True
    boxes = interval_boxes(poses, VEHICLE, space, 0.02, (bodies[0], bodies[-1]), ends)
    assert len(boxes) == n
    for k, box in enumerate(boxes):
        clear = shapely.Polygon(box.corners()).intersection(shapely.Polygon(wall)).area
        assert clear < 1e-9
        assert box.w_min >= box.local(bodies[k])[:, 1].min() - 1e-9 or k in (0, n - 1)
    assert boxes[0].holds(bodies[0]) and boxes[-1].holds(bodies[-1])  # the fixed ends, though within the margin
    assert not boxes[n // 2].holds(bodies[n // 2])  # an interior body must keep the margin: the NLP moves it off the wall


def test_with_slack_each_box_is_free_and_holds_its_interval_s_bodies_and_the_neighbouring_nodes_too():
    bounds = (0.0, 0.0, 8.0, 4.0)
    posts = [np.array([(x, 2.3), (x + 0.1, 2.3), (x + 0.1, 2.4), (x, 2.4)]) for x in (2.0, 3.5, 5.0)]  # just clear of the run
    space = FreeSpace(posts, bounds)
    xs = np.linspace(1.0, 6.0, 21)
    poses = np.column_stack([xs, np.full_like(xs, 2.0), np.zeros_like(xs)])
    bodies = body_corners(VEHICLE, poses)
    n = len(poses) - 1
    ends = (np.zeros(n, dtype=bool), np.zeros(n, dtype=bool))
    boxes = interval_boxes(poses, VEHICLE, space, 0.0, (None, None), ends, slack_nodes=1)
    for k, box in enumerate(boxes):
        assert all(shapely.Polygon(box.corners()).intersection(shapely.Polygon(post)).area < 1e-9 for post in posts)
        assert box.holds(np.concatenate(bodies[max(0, k - 1) : k + 3]))


@pytest.mark.parametrize("heading_rad", [0.3, 2.0, -2.9, 7.5])
def test_a_box_in_each_of_its_four_frames_is_the_same_rectangle_and_faces_the_heading_asked_for(heading_rad):
    box = Box((1.0, 2.0), 0.4, -0.5, 1.5, -0.3, 0.8)
    turned = box.facing(heading_rad)
    assert abs(turned.heading_rad - heading_rad) <= 0.25 * math.pi + 1e-12  # the unwrapped equivalent nearest it
    assert shapely.Polygon(turned.corners()).symmetric_difference(shapely.Polygon(box.corners())).area < 1e-12


def _box_rows(structure: OcpStructure, pose: np.ndarray, box: Box) -> np.ndarray:
    """The NLP's box rows (>= 0 inside) of the body at a rear-axle pose, from the model's own CasADi piece."""
    pieces = _pieces(structure)
    x = np.zeros(len(structure.state_names))
    names = structure.state_names
    x[names.index("x")], x[names.index("y")], x[names.index("theta")] = pose
    values = {
        "rear_m": -VEHICLE.rear_overhang_m,
        "front_m": VEHICLE.wheelbase_m + VEHICLE.front_overhang_m,
        "half_width_m": 0.5 * VEHICLE.width_m,
    }
    global_p = np.array([values.get(name, 0.0) for name in _GLOBAL_PARAMETERS])
    return np.asarray(pieces.box_rows(x, box.half_planes(), global_p)).ravel()


def test_the_eight_box_rows_hold_exactly_when_the_body_is_in_the_box_while_its_heading_is_within_a_quarter_turn():
    """Random bodies against a box: the rows say "inside" exactly when every corner is, for headings within a quarter
    turn of the box's frame; beyond it they check the wrong corners (hence the NLP's heading bounds)."""
    structure = OcpStructure("full", 10, 0, 3, "area", "rectangle", reaching_rows=True)
    box = Box((4.0, 2.0), 0.7, -0.8, 0.9, -0.5, 0.6)
    rng = np.random.default_rng(7)
    agreed = 0
    for _ in range(400):
        offset = rng.uniform(-math.pi / 2, math.pi / 2)
        pose = np.array([*(np.array(box.origin) + rng.uniform(-0.6, 0.6, 2)), box.heading_rad + offset])
        inside = box.holds(body_corners(VEHICLE, pose[None, :])[0], 0.0)
        assert bool(np.all(_box_rows(structure, pose, box) >= 0.0)) == inside
        agreed += inside
    assert 40 < agreed < 360  # both kinds were drawn
    # Half a turn round, the rows hold for a body whose rear overhangs the box's far side (u 0.95 > 0.9).
    backwards = np.array([4.0 + 0.85 * math.cos(0.7), 2.0 + 0.85 * math.sin(0.7), 0.7 + math.pi])
    assert not box.holds(body_corners(VEHICLE, backwards[None, :])[0]) and np.all(_box_rows(structure, backwards, box) >= 0.0)


def test_each_node_s_heading_range_is_within_a_quarter_turn_of_both_its_boxes_and_holds_the_warm_start():
    bounds = (0.0, 0.0, 8.0, 4.0)
    space = FreeSpace([np.array([(3.0, 3.0), (4.0, 3.0), (4.0, 4.0), (3.0, 4.0)])], bounds)
    t = np.linspace(0.0, 1.0, 31)
    poses = np.column_stack([1.0 + 5.0 * t, 1.0 + 1.5 * t, 0.2 + 2.5 * t])  # turning through 2.5 rad
    n = len(poses) - 1
    boxes = interval_boxes(poses, VEHICLE, space, 0.02, (None, None), (np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)))
    low, high = heading_ranges(boxes, poses[:, 2])
    assert np.all(low <= poses[:, 2]) and np.all(poses[:, 2] <= high)
    for k in range(n + 1):
        for box in boxes[max(0, k - 1) : k + 1]:
            assert box.heading_rad - 0.5 * math.pi - 1e-12 <= low[k] and high[k] <= box.heading_rad + 0.5 * math.pi + 1e-12


def _tpcap_case(number: int):
    """A TPCAP case in its floor's own frame (the bench's), and the floor map of its raw parts."""
    import json
    from pathlib import Path

    from planner_core.bench.tpcap import TPCAP_DIR, _in_local_frame
    from planner_core.map.floor_map import prepare_floor

    scenario, _ = _in_local_frame(json.loads((Path(TPCAP_DIR) / f"case{number:02d}.json").read_text()))
    return scenario, prepare_floor(scenario.building().floors[0], 0.0)


def test_a_parking_route_keeps_the_real_body_clear_at_every_pose_and_joins_the_poses_with_cusps():
    from planner_core.trajectory.parking import ParkingRoutes, route_guess

    scenario, floor_map = _tpcap_case(5)
    mission, vehicle = scenario.mission, scenario.vehicle
    raw = [part.vertices for part in floor_map.raw_parts]
    routes = ParkingRoutes(
        (mission.start.x, mission.start.y, mission.start.heading),
        (mission.goal.x, mission.goal.y, mission.goal.heading),
        vehicle,
        FreeSpace(raw, floor_map.bounds),
    )
    route = routes.first()
    assert route is not None and route.cusps >= 1
    assert np.allclose(route.poses[0], [mission.start.x, mission.start.y, mission.start.heading])
    assert np.allclose(route.poses[-1, :2], [mission.goal.x, mission.goal.y], atol=1e-6)
    assert math.cos(route.poses[-1, 2] - mission.goal.heading) > 1 - 1e-9
    steps = np.linalg.norm(np.diff(route.poses[:, :2], axis=0), axis=1)
    assert steps.max() <= 0.25 * vehicle.width_m + 1e-9  # checked at most a quarter of the width apart
    polygons = [shapely.Polygon(part) for part in raw]
    for corners in body_corners(vehicle, route.poses):
        body = shapely.Polygon(corners)
        assert all(body.intersection(polygon).area < 1e-6 for polygon in polygons)
    # Each step's gear is the sign of its motion along the heading.
    along = np.einsum(
        "ij,ij->i", np.diff(route.poses[:, :2], axis=0), np.column_stack([np.cos(route.poses[:-1, 2]), np.sin(route.poses[:-1, 2])])
    )
    assert np.all(np.sign(along[np.abs(along) > 1e-9]) == route.gears[np.abs(along) > 1e-9])
    guess = route_guess(route, start_phi_rad=0.0, goal_heading_rad=mission.goal.heading, vehicle=vehicle, n_intervals=40, t_f_max_s=200.0)
    speeds = guess.states[3]
    assert speeds[0] == speeds[-1] == 0.0 and speeds.min() < 0 < speeds.max()
    assert list(routes) == routes.found  # searched once, kept


def test_a_tpcap_parking_case_is_planned_with_the_rectangle_optimal_verified_and_backing_and_filling():
    scenario, _ = _tpcap_case(5)
    with pytest.raises(InvalidMissionError, match="disc model"):
        plan_mission(scenario.building(), scenario.mission, vehicle=scenario.vehicle)
    floor = plan_mission(scenario.building(), scenario.mission, vehicle=scenario.vehicle, solver=RECTANGLE).floors[0]
    assert floor.status == "optimal", floor.message
    assert floor.verification.passed
    speeds = np.asarray(floor.trajectory.v)
    assert speeds.min() < -0.1 and speeds.max() > 0.1  # a gear change
    assert any("(parking route)" in stage.name for stage in floor.stages)
    assert all("(disc)" not in stage.name for stage in floor.stages)  # the car's disc does not fit the slot


def _door_walls(gap_m: float, centre_y: float = 2.0, x_m: float = 4.0, name: str = "wall") -> list[dict]:
    """A wall across the floor at ``x_m`` with a door ``gap_m`` wide centred on ``centre_y``."""
    half = 0.5 * gap_m
    return [
        {"id": f"{name}-south", "rect": [x_m - 0.05, 0.0, x_m + 0.05, centre_y - half]},
        {"id": f"{name}-north", "rect": [x_m - 0.05, centre_y + half, x_m + 0.05, 4.0]},
    ]


def test_with_the_rectangle_a_door_narrower_than_the_body_is_refused_naming_the_passage_without_a_solve():
    scenario = _scenario(_door_walls(VEHICLE.width_m - 0.05), {"x": 1.0, "y": 2.0, "heading": 0.0}, {"x": 7.0, "y": 2.0, "heading": 0.0})
    floor = _plan(scenario, RECTANGLE).floors[0]
    assert floor.status == "infeasible" and floor.stages == []
    assert "narrows to 0.25 m at (4.00, 2.00)" in floor.message and "0.3 m wide" in floor.message


def test_with_the_disc_an_unreachable_goal_names_the_narrowest_passage_of_the_widest_way_and_the_width_it_needs():
    with pytest.raises(NoFeasiblePlanError) as refused:
        _plan(door_scenario(), SolverOptions(collision_model="disc"))
    (reason,) = refused.value.reasons
    door_m = VEHICLE.width_m + DOOR_SLACK_M
    assert f"narrows to {door_m:.2f} m at (4.0" in reason and f"needs {2 * VEHICLE.half_diagonal_m:.2f} m" in reason
    assert "collision_model 'rectangle' may pass it" in reason


TWO_DOORS = [  # one wall at x = 4 with doors at y 0.8-1.2 (0.4 m) and 2.5-3.0 (0.5 m)
    {"id": "wall-a", "rect": [3.95, 0.0, 4.05, 0.8]},
    {"id": "wall-b", "rect": [3.95, 1.2, 4.05, 2.5]},
    {"id": "wall-c", "rect": [3.95, 3.0, 4.05, 4.0]},
]


@pytest.mark.parametrize(
    ("walls", "expected_m"),
    [
        (TWO_DOORS, 0.5),  # side by side: the wider door is the way
        (_door_walls(0.5, x_m=3.0, name="first") + _door_walls(0.4, x_m=5.0, name="second"), 0.4),  # one after the other
    ],
)
def test_the_narrowest_passage_is_that_of_the_widest_way(walls, expected_m):
    from planner_core.selection.passages import narrowest_passage

    scenario = _scenario(walls, {"x": 1.0, "y": 2.0, "heading": 0.0}, {"x": 7.0, "y": 2.0, "heading": 0.0})
    passage = narrowest_passage(scenario.building().floor(1), (1.0, 2.0), (7.0, 2.0))
    assert passage is not None and passage.width_m == pytest.approx(expected_m, abs=0.03)


def test_imported_lift_stops_inside_the_cabins_are_reached_and_left_with_the_rectangle():
    """The clinic (Open-RMF) imported with its lift stops inside the cabins: the disc's level 1 ended time-limit there."""
    from pathlib import Path

    from planner_core.importers.open_rmf import import_open_rmf_file
    from planner_core.map.building import Mission

    clinic = Path(__file__).resolve().parents[2] / "scenarios" / "open-rmf" / "clinic.building.yaml"
    building = Scenario.model_validate(import_open_rmf_file(clinic, lift_stop="cabin").document).building()
    mission = Mission.model_validate({"start": {"place": "L1_left_treatment_1"}, "goal": {"place": "L2_right_nurse_center"}})
    result = plan_mission(building, mission, solver=RECTANGLE)
    assert [floor.level for floor in result.floors] == [1, 2]
    for floor in result.floors:
        assert floor.status == "optimal", floor.message
        assert floor.verification.passed
    (lift_id,) = result.exits
    stop, cabin = building.connector(lift_id).stop_on(1), result.floors[0].to
    assert (cabin.x, cabin.y) == (stop.x, stop.y)
    end = result.floors[0].trajectory
    assert math.hypot(end.x[-1] - stop.x, end.y[-1] - stop.y) < 1e-3  # it drove into the cabin, and out of it on level 2
    start = result.floors[1].trajectory
    assert math.hypot(start.x[0] - building.connector(lift_id).stop_on(2).x, start.y[0] - building.connector(lift_id).stop_on(2).y) < 1e-3


def test_in_the_open_the_rectangle_starts_from_the_disc_model_s_stage_1_and_drives_no_longer_than_the_disc():
    """Scenario 1 (the paper's): on its manoeuvres the rectangle's stage 1 is the disc model's, and its boxes then find a
    J* no longer than the disc's own (within 1 %), verified with the real body."""
    from pathlib import Path

    from planner_core.map.building import load_scenario

    scenario = load_scenario(Path(__file__).resolve().parents[2] / "scenarios" / "scenario-1.json")
    by_model = {
        model: plan_mission(scenario.building(), scenario.mission, solver=SolverOptions(collision_model=model))
        for model in ("disc", "rectangle")
    }
    disc_floors = {(f.level, f.to.x, f.to.y): f for f in by_model["disc"].floors}
    compared = 0
    for floor in by_model["rectangle"].floors:
        assert floor.status == "optimal" and floor.verification.passed
        twin = disc_floors.get((floor.level, floor.to.x, floor.to.y))
        if floor.stages[0].name == "stage-1 (disc)" and twin is not None:
            assert floor.j_star <= 1.01 * twin.j_star
            compared += 1
    assert compared >= 2


def test_a_stage_2_answer_held_at_its_heading_bounds_is_solved_again_with_every_corner_against_every_side(monkeypatch):
    """The hospital's level 1 (rectangle): stage 2's answer turns 1.6 rad from its warm start, to the quarter-turn
    bounds the eight rows per node need; the same boxes then hold every corner against every side, unbounded, and
    that answer, quicker, is the floor's (40.2 s held, 34.0 s so)."""
    from pathlib import Path

    from planner_core.map.building import load_scenario
    from planner_core.trajectory.ocp import solve as ocp_solve

    used, held = [], []
    compiled_nlp, meets = ocp_solve.compiled_nlp, ocp_solve._meets_heading_bounds
    monkeypatch.setattr(ocp_solve, "compiled_nlp", lambda structure: used.append(structure) or compiled_nlp(structure))
    monkeypatch.setattr(ocp_solve, "_meets_heading_bounds", lambda *args: held.append(meets(*args)) or held[-1])
    scenario = load_scenario(Path(__file__).resolve().parents[2] / "scenarios" / "hospital-upward.json")
    result = plan_mission(scenario.building(), scenario.mission, solver=RECTANGLE)
    floor = next(f for f in result.floors if f.level == 1)
    assert floor.status == "optimal" and floor.verification.passed
    stage2 = [s for s in used if s.stage == "full"]
    assert any(held) and any(s.reaching_rows for s in stage2) and any(not s.reaching_rows for s in stage2)
    assert floor.j_star < 36.0


def test_heading_ranges_wrap_round_a_turn_and_are_unbounded_where_a_node_s_two_frames_share_none():
    box = Box((0.0, 0.0), 0.0, -1.0, 1.0, -1.0, 1.0)
    # Node 1 held by frames at 3.0 and -3.0 rad (0.28 rad apart across pi), its warm start at 3.1 rad.
    low, high = heading_ranges([replace(box, heading_rad=3.0), replace(box, heading_rad=-3.0)], np.array([3.0, 3.1, 3.28]))
    assert low[1] == pytest.approx(2 * math.pi - 3.0 - 0.5 * math.pi) and high[1] == pytest.approx(3.0 + 0.5 * math.pi)
    assert low[1] <= 3.1 <= high[1]
    # The same frames seen from a node facing the other way (0 rad): taken at their equivalents nearest it, 3.0 and
    # -3.0 rad, their quarter turns share no heading, and the node is left unbounded.
    low, high = heading_ranges([replace(box, heading_rad=3.0), replace(box, heading_rad=-3.0)], np.zeros(3))
    assert np.isinf(low[1]) and np.isinf(high[1]) and np.isfinite(low[0]) and np.isfinite(high[2])


def test_stage_2_regrows_its_boxes_only_after_a_first_answer_that_left_its_stage_1_start(monkeypatch):
    """Scenario 1 level 3 (rectangle): stage 2's first answer is within 2.5 % of its stage-1 start's t_f (0.4 %), so
    its boxes are not regrown (one corridor), nor the hospital's level 3's (2.3 %); Scenario 2 level 1 from the lift at (1, 7): 24 % off, so they are, and
    the rounds shorten J* (19.5 s after the first). Scenario 2 level 3 to the lift, a journey (5.2 % off): one round
    more, not two (54.7 s after the first, 52.7 s after the second)."""
    from pathlib import Path

    from planner_core.map.building import Mission, load_scenario
    from planner_core.mission import prepare_mission
    from planner_core.trajectory.floor_solve import solve_floor
    from planner_core.trajectory.ocp import solve as ocp_solve

    corridors = []
    corridor_of = ocp_solve.corridor_of
    monkeypatch.setattr(
        ocp_solve, "corridor_of", lambda structure, *args: corridors.append(structure.stage) or corridor_of(structure, *args)
    )
    scenarios = Path(__file__).resolve().parents[2] / "scenarios"
    one = load_scenario(scenarios / "scenario-1.json")
    level_3 = Mission.model_validate(
        {
            "start": one.mission.start.model_dump(),
            "goal": {"level": 3, **one.building().connector("exit-1").stop_on(3).model_dump(exclude={"level"})},
        }
    )
    floor = plan_mission(one.building(), level_3, solver=RECTANGLE).floors[0]
    assert floor.status == "optimal" and floor.verification.passed and floor.stages[0].name == "stage-1 (disc)"
    assert corridors.count("full") == 1
    corridors.clear()
    # The hospital's level 3: 2.3 % off, within 2.5 %, so one corridor too (a round there gained nothing).
    hospital = load_scenario(scenarios / "hospital-upward.json")
    task = next(t for t in prepare_mission(hospital.building(), hospital.mission, solver=RECTANGLE).floor_tasks if t.level == 3)
    floor = solve_floor(task)
    assert floor.status == "optimal" and floor.stages[0].name == "stage-1 (disc)"
    assert corridors.count("full") == 1
    corridors.clear()
    two = load_scenario(scenarios / "scenario-2.json")
    from_lift = Mission.model_validate(
        {"start": {"level": 1, "x": 1.0, "y": 7.0, "heading": 0.0}, "goal": {"level": 1, "x": 5.0, "y": 4.0, "heading": 0.0}}
    )
    floor = plan_mission(two.building(), from_lift, solver=RECTANGLE).floors[0]
    assert floor.status == "optimal" and floor.verification.passed
    assert corridors.count("full") >= 2 and floor.j_star < 19.0
    corridors.clear()
    to_lift = Mission.model_validate(
        {
            "start": two.mission.start.model_dump(),
            "goal": {"level": 3, **two.building().connector("exit-1").stop_on(3).model_dump(exclude={"level"})},
        }
    )
    floor = plan_mission(two.building(), to_lift, solver=RECTANGLE).floors[0]
    assert floor.status == "optimal" and floor.verification.passed
    assert corridors.count("full") == 2 == JOURNEY_BOX_ROUNDS and floor.j_star < 54.0

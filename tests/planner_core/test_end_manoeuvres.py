"""Long legs of the rectangle model: a manoeuvre at an end pose that faces away from the path, stage 2's fitted grid."""

import math

import numpy as np
import pytest
import shapely

from planner_core.map.building import Scenario
from planner_core.mission import plan_mission
from planner_core.tasks import SolverOptions
from planner_core.trajectory.end_manoeuvres import EndManoeuvres
from planner_core.trajectory.ocp import OcpInstance, OcpStructure
from planner_core.trajectory.ocp.boxes import FreeSpace, body_corners
from planner_core.trajectory.parking import OMPL_AVAILABLE
from planner_core.trajectory.time_grid import STAGE2_T_F_HEADROOM, Stage2Grid
from planner_core.trajectory.verify import verify_trajectory
from planner_core.vehicle import VehicleProfile

VEHICLE = VehicleProfile()
BOUNDS = (0.0, 0.0, 16.0, 6.0)
WALL_M = 0.1
# An alcove 3 m wide and 1.5 m deep, open to the south through a 1.1 m gap (the office's pantry,
# drawn again), and a pillar on the way east.
ALCOVE = {
    "alcove-back": (3.0, 5.0, 6.0, 5.0 + WALL_M),
    "alcove-west": (3.0 - WALL_M, 3.5, 3.0, 5.0 + WALL_M),
    "alcove-east": (6.0, 3.5, 6.0 + WALL_M, 5.0 + WALL_M),
    "alcove-front-west": (3.0 - WALL_M, 3.5 - WALL_M, 4.0, 3.5),
    "alcove-front-east": (5.1, 3.5 - WALL_M, 6.0 + WALL_M, 3.5),
    "pillar": (9.0, 1.0, 10.0, 3.0),
}
START = (4.5, 4.25)  # in the alcove; heading 0 faces its east wall, the way out is south
GOAL = (14.0, 2.0, 0.0)
PATH = np.array([START, (4.55, 2.6), (8.0, 3.8), (11.0, 3.8), GOAL[:2]])

needs_ompl = pytest.mark.skipif(not OMPL_AVAILABLE, reason="the manoeuvres' routes need OMPL's Reeds-Shepp curves (the peer extra)")


def alcove_scenario(start_heading_rad: float) -> Scenario:
    obstacles = [{"id": name, "rect": list(rect)} for name, rect in ALCOVE.items()]
    x_min, y_min, x_max, y_max = BOUNDS
    return Scenario.model_validate(
        {
            "format": "agv-building/1",
            "name": "alcove",
            "floors": [{"level": 1, "bounds": {"x_min": x_min, "y_min": y_min, "x_max": x_max, "y_max": y_max}, "obstacles": obstacles}],
            "connectors": [],
            "mission": {
                "start": {"level": 1, "x": START[0], "y": START[1], "heading": start_heading_rad},
                "goal": {"level": 1, "x": GOAL[0], "y": GOAL[1], "heading": GOAL[2]},
            },
        }
    )


def _parts() -> list[np.ndarray]:
    return [np.array([(a, b), (c, b), (c, d), (a, d)]) for a, b, c, d in ALCOVE.values()]


def _manoeuvres(start_heading_rad: float, start_xy: tuple[float, float] = START) -> EndManoeuvres:
    return EndManoeuvres(PATH, (*start_xy, start_heading_rad), GOAL, VEHICLE, FreeSpace(_parts(), BOUNDS), m_points=20)


@needs_ompl
def test_a_start_facing_the_back_of_an_alcove_gets_a_manoeuvre_whose_body_stays_clear_then_the_path():
    manoeuvres = _manoeuvres(0.0)
    route = manoeuvres.first()
    assert route is not None and route.cusps >= 1
    assert list(manoeuvres) == [route]  # searched once, kept
    assert np.allclose(route.poses[0], [*START, 0.0])
    assert np.allclose(route.poses[-1, :2], GOAL[:2], atol=0.05)
    polygons = [shapely.Polygon(part) for part in _parts()]
    for corners in body_corners(VEHICLE, route.poses):
        body = shapely.Polygon(corners)
        assert all(body.intersection(polygon).area < 1e-6 for polygon in polygons)
    corners = body_corners(VEHICLE, route.poses).reshape(-1, 2)
    assert np.all(corners >= np.array(BOUNDS[:2]) - 1e-9) and np.all(corners <= np.array(BOUNDS[2:]) + 1e-9)
    # The manoeuvre backs out first.
    assert route.gears[0] == -1
    assert _moves_in_its_gears(route)
    last_cusp = int(route.cusp_steps()[-1])
    # After the manoeuvre, forward along the path (within the smoothing) to the goal.
    assert np.all(route.gears[last_cusp:] == 1)
    path_line = shapely.LineString(PATH)
    assert max(path_line.distance(shapely.Point(p)) for p in route.poses[-len(route.poses) // 2 :, :2]) < 0.3


@needs_ompl
def test_no_manoeuvre_where_a_gear_fits_the_path_or_where_the_end_has_room_to_turn():
    assert _manoeuvres(-0.5 * math.pi).first() is None  # facing the way out
    # Facing the back wall, to a goal of free heading: the path driven in reverse fits.
    assert EndManoeuvres(PATH, (*START, 0.5 * math.pi), (*GOAL[:2], None), VEHICLE, FreeSpace(_parts(), BOUNDS), 20).first() is None
    assert _manoeuvres(0.5 * math.pi).first() is not None  # but not to a goal facing east
    # Facing west in the open, the path leaving east: room to turn while driving.
    assert (
        EndManoeuvres(np.array([(12.0, 5.0), GOAL[:2]]), (12.0, 5.0, math.pi), GOAL, VEHICLE, FreeSpace(_parts(), BOUNDS), 20).first()
        is None
    )


def _moves_in_its_gears(route) -> bool:
    """Whether every step of the route moves the way its heading and gear say (forward along it, or backed)."""
    steps = np.diff(route.poses[:, :2], axis=0)
    along = steps[:, 0] * np.cos(route.poses[:-1, 2]) + steps[:, 1] * np.sin(route.poses[:-1, 2])
    moving = np.linalg.norm(steps, axis=1) > 1e-6
    return bool(np.all(along[moving] * route.gears[moving] > 0))


@needs_ompl
def test_a_start_backing_out_of_an_alcove_backs_along_the_path_to_the_manoeuvre_into_another():
    # Facing the back of one alcove, the path leaving by its opening: backed, the path fits the start,
    # driven forward it needs a turn there. The goal faces across the way into a second alcove: a
    # manoeuvre in either gear. So the path is backed, with the goal's manoeuvre only.
    second = {f"{name}-2": (a + 8.5, b, c + 8.5, d) for name, (a, b, c, d) in ALCOVE.items() if name.startswith("alcove")}
    parts = [np.array([(a, b), (c, b), (c, d), (a, d)]) for a, b, c, d in [*ALCOVE.values(), *second.values()] if (a, b) != (9.0, 1.0)]
    goal = (13.05, 4.25, 0.0)
    path = np.array([START, (4.55, 2.6), (13.05, 2.6), goal[:2]])
    space = FreeSpace(parts, BOUNDS)
    route = EndManoeuvres(path, (*START, 0.5 * math.pi), goal, VEHICLE, space, m_points=20).first()
    assert route is not None and route.cusps >= 1
    assert np.allclose(route.poses[0, :2], START) and np.allclose(route.poses[-1, :2], goal[:2])
    assert math.isclose(math.remainder(route.poses[-1, 2], 2.0 * math.pi), 0.0, abs_tol=1e-9)
    first_cusp = int(route.cusp_steps()[0])
    assert np.all(route.gears[:first_cusp] == -1)  # backed out and along the path
    assert first_cusp > len(route.gears) // 2  # the only manoeuvre is the goal's
    assert _moves_in_its_gears(route)
    polygons = [shapely.Polygon(part) for part in parts]
    for corners in body_corners(VEHICLE, route.poses):
        assert all(shapely.Polygon(corners).intersection(polygon).area < 1e-6 for polygon in polygons)


@needs_ompl
def test_from_the_open_into_an_alcove_the_path_is_driven_forward_as_backing_needs_the_same_manoeuvre():
    route = EndManoeuvres(PATH[::-1], (*GOAL[:2], 0.0), (*START, 0.0), VEHICLE, FreeSpace(_parts(), BOUNDS), m_points=20).first()
    assert route is not None and route.gears[0] == 1 and _moves_in_its_gears(route)


@needs_ompl
def test_a_long_leg_out_of_an_alcove_is_planned_optimal_and_verified_at_one_centimetre():
    scenario = alcove_scenario(0.0)
    floor = plan_mission(scenario.building(), scenario.mission, vehicle=VEHICLE, solver=SolverOptions(collision_model="rectangle")).floors[
        0
    ]
    assert floor.status == "optimal", floor.message
    assert floor.stages[0].name == "stage-1 (parking route)"
    raw = [np.asarray(obstacle.vertices(), dtype=float) for obstacle in scenario.building().floor(1).obstacles]
    report = verify_trajectory(floor.trajectory, vehicle=VEHICLE, raw_parts=raw, bounds=BOUNDS, spacing_m=0.01, heading_step_rad=0.005)
    assert report.passed, report.problems
    speeds = np.asarray(floor.trajectory.v)
    assert speeds[: len(speeds) // 4].min() < -0.05  # it backs out of the alcove
    # Stage 2 on a grid fitted to stage 1's answer: fewer intervals than the floor's (twice stage 1's), its cap above J*.
    stage1, stage2 = floor.stages[0], floor.stages[-1]
    assert stage2.name == "stage-2" and stage2.n_intervals < 2 * stage1.n_intervals


def _instance(t_f_max_s: float) -> OcpInstance:
    return OcpInstance(
        bounds=BOUNDS,
        free_box=BOUNDS,
        vehicle=VEHICLE,
        start_xy=START,
        start_heading_rad=0.0,
        start_phi_rad=0.0,
        goal_xy=GOAL[:2],
        goal_heading_rad=0.0,
        obstacles=[],
        t_f_min_s=1.0,
        t_f_max_s=t_f_max_s,
    )


@pytest.mark.parametrize(("t_f_start_s", "expected"), [(33.0, 90), (10.0, 60), (300.0, 400), (150.0, 380)])
def test_stage_2_grid_is_fitted_to_its_start_within_the_floors_grid_and_its_t_f_cap_follows(t_f_start_s, expected):
    structure = OcpStructure("full", 400, 0, 3, "area", "rectangle")
    fitted, instance = Stage2Grid(dt_max_s=0.6, min_intervals=60).fitted(structure, _instance(240.0), t_f_start_s)
    assert fitted.n_intervals == expected
    assert fitted.n_intervals * 0.6 >= min(STAGE2_T_F_HEADROOM * t_f_start_s, 240.0) - 1e-9
    assert instance.t_f_max_s == pytest.approx(min(240.0, expected * 0.6))
    assert (fitted is structure) == (expected == 400)

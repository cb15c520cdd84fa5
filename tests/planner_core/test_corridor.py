import numpy as np

from planner_core.map.floor_map import prepare_floor
from planner_core.trajectory.corridor import corridor_box, path_clearance_m, relevant_parts
from tests.planner_core.trajectory_cases import twelve_by_eight


def test_obstacles_meeting_the_corridor_box_are_kept_and_far_ones_dropped():
    floor_map = prepare_floor(twelve_by_eight([{"id": "near", "rect": [3, 2, 4, 3]}, {"id": "far", "rect": [9, 6, 10, 7]}]), 0.3)
    parts = [part.vertices for part in floor_map.inflated_parts]
    path = np.array([[1.0, 1.0], [5.0, 1.0]])
    box = corridor_box(path, path_clearance_m(path, parts, floor_map.free_box), pad_m=0.2)
    assert relevant_parts(parts, box) == [0]


def test_path_clearance_matches_the_floor_map():
    floor_map = prepare_floor(twelve_by_eight([{"id": "a", "rect": [3, 2, 4, 3]}]), 0.3)
    points = np.array([[1.0, 1.0], [3.5, 1.2], [6.0, 6.0], [3.5, 2.5]])
    parts = [part.vertices for part in floor_map.inflated_parts]
    assert np.allclose(path_clearance_m(points, parts, floor_map.free_box), floor_map.clearance(points))

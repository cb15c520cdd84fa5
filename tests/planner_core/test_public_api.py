"""The package's public names are a deliberate set: adding or removing one is a visible change."""

import planner_core


def test_public_names_are_pinned():
    assert sorted(planner_core.__all__) == [
        "Building",
        "ExitSelection",
        "InvalidBuildingError",
        "InvalidMissionError",
        "Mission",
        "NoFeasiblePlanError",
        "NoPathError",
        "OpennessParameters",
        "PlannerError",
        "Pose",
        "Scenario",
        "StartPose",
        "VehicleProfile",
        "evaluate_plan",
        "load_mission",
        "load_scenario",
        "plan_mission",
        "select_exits",
        "verify_trajectory",
    ]
    for name in planner_core.__all__:
        assert getattr(planner_core, name) is not None


def test_domain_errors_form_one_tree():
    for error in (
        planner_core.InvalidBuildingError,
        planner_core.InvalidMissionError,
        planner_core.NoPathError,
        planner_core.NoFeasiblePlanError,
    ):
        assert issubclass(error, planner_core.PlannerError)

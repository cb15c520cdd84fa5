"""The package's public names are a deliberate set: adding or removing one is a visible change."""

import planner_core


def test_public_names_are_pinned():
    assert sorted(planner_core.__all__) == [
        "Backend",
        "Building",
        "ConnectorTiming",
        "ExitSelection",
        "FloorDone",
        "FloorResult",
        "FloorTask",
        "ImportedBuilding",
        "InvalidBuildingError",
        "InvalidMissionError",
        "LiftStop",
        "METHODS",
        "MapImportError",
        "Method",
        "Mission",
        "MissionPlan",
        "MissionResult",
        "NoFeasiblePlanError",
        "NoPathError",
        "NoTimelineError",
        "OpennessParameters",
        "Place",
        "PlaceGoal",
        "PlaceStart",
        "PlannerError",
        "Pose",
        "Ride",
        "Rule",
        "RuleWeights",
        "Scenario",
        "SearchTooLargeError",
        "SolverOptions",
        "StageCaps",
        "StageResult",
        "StartPose",
        "Status",
        "TimelineEvent",
        "Trajectory",
        "VehicleProfile",
        "Verification",
        "assemble_result",
        "check_mission_poses",
        "dotted_location",
        "evaluate_plan",
        "import_open_rmf",
        "import_open_rmf_file",
        "import_ros_maps",
        "import_ros_maps_file",
        "load_mission",
        "load_scenario",
        "mission_timeline",
        "plan_mission",
        "prepare_building_gvds",
        "prepare_mission",
        "select_exits",
        "solve_floor",
        "solve_floor_data",
        "solve_mission",
        "undriveable_floors",
        "vda5050_order",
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
        planner_core.SearchTooLargeError,
    ):
        assert issubclass(error, planner_core.PlannerError)

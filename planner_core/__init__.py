"""Multi-floor AGV planning: GVD exit selection and hierarchical minimum-time trajectories.

The public face is the names below; everything else lives in modules named for the step of the
paper's method they implement (``gvd``, ``search``, ``exits``, ``pareto``, ``ocp``, ...).
"""

import os

# Single-threaded BLAS for the OpenBLAS copies of numpy, scipy and CasADi's IPOPT plugin, each of
# which reads this once, when it is loaded: the planner runs one solve per process or worker, and
# the default thread pools only spin. They added about 0.1 s of CPU time to the first solve in a
# process and 4 % to the later ones (docs/benchmarks.md). This sets the variable for the whole
# process and its children; an explicit setting wins, and a numpy imported before planner_core
# keeps its threads.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from planner_core.building import Building, Mission, Pose, Scenario, StartPose, load_mission, load_scenario
from planner_core.errors import (
    InvalidBuildingError,
    InvalidMissionError,
    NoFeasiblePlanError,
    NoPathError,
    PlannerError,
)
from planner_core.exits import ExitSelection, evaluate_plan, select_exits
from planner_core.mission import plan_mission
from planner_core.openness import OpennessParameters
from planner_core.vehicle import VehicleProfile
from planner_core.verify import verify_trajectory

__all__ = [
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

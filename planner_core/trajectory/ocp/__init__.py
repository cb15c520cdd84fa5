"""The per-floor optimal control problem (paper, Sec. III-B, Eq. 8) transcribed for IPOPT with CasADi.

Modules, by job:

* :mod:`.problem`: the problem's types (structure, instance, caps, warm start, solution);
* :mod:`.obstacles`: the disc model's obstacles (Eqs. 6/20) at the check points, and the slots;
* :mod:`.boxes`: the rectangle model's free boxes along the warm start (DESIGN.md step 10);
* :mod:`.bounds`: boundary conditions (Eq. 2), state and control bounds (Eqs. 3-4), the floor;
* :mod:`.blocks`: one interval's dynamics (Eq. 1, RK4), objective and symbolic derivatives;
* :mod:`.nlp`: the whole NLP, its cache and IPOPT instances;
* :mod:`.solve`: :func:`solve_ocp`, the slot rounds and the status vocabulary.

Each module's docstring says where it departs from the paper and why.
"""

from planner_core.trajectory.ocp.bounds import END_RELAX_FACTOR, end_allowance, end_windows
from planner_core.trajectory.ocp.nlp import compiled_nlp
from planner_core.trajectory.ocp.obstacles import check_points, meets_parts_outside_slots, nearest_slots, obstacle_values
from planner_core.trajectory.ocp.problem import (
    OBSTACLE_MODELS,
    STAGES,
    IpoptCaps,
    OcpGuess,
    OcpInstance,
    OcpSolution,
    OcpStructure,
    n_slots_for,
    n_vertices_bucket,
)
from planner_core.trajectory.ocp.solve import SLOT_ROUNDS, ipopt_status_to_status, solve_ocp

__all__ = [
    "END_RELAX_FACTOR",
    "OBSTACLE_MODELS",
    "SLOT_ROUNDS",
    "STAGES",
    "IpoptCaps",
    "OcpGuess",
    "OcpInstance",
    "OcpSolution",
    "OcpStructure",
    "check_points",
    "compiled_nlp",
    "end_allowance",
    "end_windows",
    "ipopt_status_to_status",
    "meets_parts_outside_slots",
    "n_slots_for",
    "n_vertices_bucket",
    "nearest_slots",
    "obstacle_values",
    "solve_ocp",
]

"""The types of one per-floor optimal control problem (paper, Sec. III-B, Eq. 8) and its answer.

:class:`OcpStructure` is everything that changes the NLP's symbols (one compiled NLP per value,
:mod:`.nlp`); :class:`OcpInstance` the numbers of one solve (poses of Eq. 2, limits of Eqs. 3-4,
the inflated obstacles), passed to the NLP as parameters and bounds. Departure from the paper:
the obstacles enter per check point through a few "slots" (:mod:`.obstacles`), so the structure
counts slots per point rather than the floor's obstacles, and floors of one size share an NLP.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from planner_core.trajectory.dynamics import FULL_CONTROLS, FULL_STATES, SIMPLE_CONTROLS, SIMPLE_STATES
from planner_core.trajectory.ocp.boxes import FreeSpace
from planner_core.vehicle import VehicleProfile

OBSTACLE_MODELS = ("area", "lse")
STAGES = ("simplified", "full")


@dataclass(frozen=True)
class OcpStructure:
    """Everything that changes the NLP's symbols; one compiled NLP per value.

    ``collision_model`` ``"disc"`` (the paper's): the footprint centre against inflated parts, ``n_slots``
    of them per check point with ``n_vertices`` each, by ``obstacle_model``; ``"rectangle"``: the body's
    corners in one free box per interval (:mod:`.boxes`), where the other three are unused (0, 3, "area").
    """

    stage: str
    n_intervals: int
    n_slots: int
    n_vertices: int
    obstacle_model: str
    collision_model: str = "disc"
    # The rectangle's box rows: each side against the two corners that reach it first, with the nodes' headings
    # bounded to a quarter turn of their boxes' frames (stage 2); else every corner against every side.
    reaching_rows: bool = False

    @property
    def rectangle(self) -> bool:
        """Whether the body's real rectangle is kept in boxes (else the disc model's centre out of inflated parts)."""
        return self.collision_model == "rectangle"

    @property
    def state_names(self) -> tuple[str, ...]:
        """The stage's state rows, in order."""
        return FULL_STATES if self.stage == "full" else SIMPLE_STATES

    @property
    def control_names(self) -> tuple[str, ...]:
        """The stage's control rows, in order."""
        return FULL_CONTROLS if self.stage == "full" else SIMPLE_CONTROLS


@dataclass(frozen=True)
class IpoptCaps:
    """IPOPT tolerance and the caps of one stage."""

    tol: float
    max_iter: int
    max_cpu_time_s: float
    max_wall_time_s: float

    def left_after(self, iterations: int, cpu_time_s: float, wall_time_s: float) -> IpoptCaps:
        """What is left of these caps after spending this much (a cap at or below zero has run out)."""
        return IpoptCaps(self.tol, self.max_iter - iterations, self.max_cpu_time_s - cpu_time_s, self.max_wall_time_s - wall_time_s)

    def exhausted_status(self) -> str | None:
        """IPOPT's return status for the first cap that has run out (CPU, wall, iterations); None while all are left."""
        if self.max_cpu_time_s <= 0:
            return "Maximum_CpuTime_Exceeded"
        if self.max_wall_time_s <= 0:
            return "Maximum_WallTime_Exceeded"
        if self.max_iter <= 0:
            return "Maximum_Iterations_Exceeded"
        return None


@dataclass(frozen=True)
class OcpInstance:
    """The numbers of one solve: poses, limits, obstacles and weights.

    ``obstacles`` are the inflated convex parts for the disc model, the raw ones for the rectangle
    model (whose ``free_box`` is the floor's bounds).

    Frozen: a caller that needs other numbers (another goal heading, say) makes a copy with
    :func:`dataclasses.replace`.
    """

    bounds: tuple[float, float, float, float]
    free_box: tuple[float, float, float, float]
    vehicle: VehicleProfile
    start_xy: tuple[float, float]
    start_heading_rad: float | None
    start_phi_rad: float
    goal_xy: tuple[float, float]
    goal_heading_rad: float | None
    obstacles: list[np.ndarray]
    t_f_min_s: float
    t_f_max_s: float
    margin_m: float = 0.02
    eps_area: float = 2e-3
    kappa_per_m: float = 20.0
    w_reg: float = 1e-2
    w_time: float = 0.5
    eps_v_m_s: float = 0.02
    # The rectangle model's obstacles and bounds prepared for the boxes' growth, built once per floor
    # (None: built from them at each solve).
    free_space: FreeSpace | None = field(default=None, compare=False, repr=False)
    # How many box rounds the rectangle model's stage 2 may solve: 1 unless told (the floor solve gives
    # manoeuvres ocp.solve.BOX_ROUNDS and journeys ocp.solve.JOURNEY_BOX_ROUNDS).
    box_rounds: int = 1


@dataclass
class OcpGuess:
    """A warm start: states (n_states, N + 1), controls (n_controls, N), final time [s]."""

    states: np.ndarray
    controls: np.ndarray
    t_f_s: float


@dataclass
class OcpSolution:
    """IPOPT's answer with honest statistics."""

    states: np.ndarray
    controls: np.ndarray
    t_f_s: float
    status: str
    ipopt_status: str
    iterations: int
    cpu_time_s: float
    wall_time_s: float
    build_time_s: float
    t_f_max_s: float = math.inf  # the upper bound of t_f it was solved under

    @property
    def n_intervals(self) -> int:
        """The intervals of the grid it was solved on."""
        return int(self.controls.shape[1])


def n_vertices_bucket(obstacles: list[np.ndarray]) -> int:
    """Vertices per obstacle in the structure: the largest part's count (at least 3)."""
    return max([3] + [len(part) for part in obstacles])


def n_slots_for(obstacle_count: int, slots_per_point: int) -> int:
    """Obstacle slots per check point in the structure: ``slots_per_point``, fewer on a floor with fewer obstacles.

    Not padded up: dummy obstacles cost as much per IPOPT iteration as real ones.
    """
    return min(obstacle_count, slots_per_point)

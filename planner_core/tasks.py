"""The typed seam between the library and whoever runs it: one floor's task and result, a mission's plan and result.

DESIGN.md steps 7-9. Floors are independent once the exits are chosen (paper, Remark 1): a
:class:`FloorTask` holds only numbers and models, so it pickles and serialises freely and a process
pool or Dask worker builds its CasADi problem from it there. :class:`FloorResult` is one entry of
the HTTP result's ``floors`` and :class:`MissionResult` a trajectory job's whole ``result``.
Poses are the building format's :class:`Pose` and :class:`StartPose` throughout.
"""

from __future__ import annotations

from typing import Any, Literal, get_args

from pydantic import BaseModel, ConfigDict, Field, model_validator

from planner_core.map.building import Pose, StartPose
from planner_core.vehicle import VehicleProfile

Method = Literal["hierarchical", "direct", "two-stage"]
# The paper's method first, then its baselines M1 and M2.
METHODS: tuple[Method, ...] = get_args(Method)
Backend = Literal["process-pool", "dask", "in-process"]
Status = Literal["optimal", "infeasible", "iteration-limit", "time-limit", "error"]
# The most iterations a stage may be given: far beyond any useful solve, well inside IPOPT's int.
MAX_IPOPT_ITERATIONS = 1_000_000


class _Plain(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, populate_by_name=True)


class StageCaps(_Plain):
    """IPOPT's tolerance and caps for one stage."""

    model_config = ConfigDict(strict=True)

    tol: float = Field(gt=0)
    max_iter: int = Field(
        gt=0, le=MAX_IPOPT_ITERATIONS, description="IPOPT's max_iter (a 32-bit integer there; 2^31 was refused and 2^40 wrapped round)."
    )
    max_cpu_time_s: float = Field(gt=0)
    max_wall_time_s: float = Field(gt=0)


CollisionModel = Literal["disc", "rectangle"]
COLLISION_MODELS: tuple[str, ...] = get_args(CollisionModel)


class SolverOptions(_Plain):
    """Solver options with documented defaults (chosen by the benchmark in docs/benchmarks.md)."""

    # Strict: ``n_intervals: true`` was read as 1 and numbers given as strings were accepted.
    model_config = ConfigDict(strict=True)

    n_intervals: int = Field(60, ge=10, le=400, description="Stage-2 intervals N (the smallest N when automatic).")
    n_intervals_stage1: int = Field(30, ge=5, le=400, description="Stage-1 (coarse) intervals, scaled with N.")
    auto_intervals: bool = Field(
        True, description="Size N from the path's length so that t_f <= N * dt_max_s leaves room (see mission.choose_intervals)."
    )
    m_points: int = Field(20, ge=2, le=500, description="Warm-start points sampled on the GVD path.")
    collision_model: CollisionModel = Field(
        "disc",
        description=(
            "`disc` (the paper's): the footprint centre kept out of obstacles grown by the half-diagonal; `rectangle`: the "
            "vehicle's real rectangle kept in free boxes along the warm start (passes doors, docks and parking slots the disc cannot)."
        ),
    )
    obstacle_model: Literal["area", "lse"] = Field(
        "area",
        description="Triangle-area (paper) or log-sum-exp; `lse` is conservative by about 7 cm and closes some passages `area` drives.",
    )
    obstacle_slots: int = Field(
        2,
        ge=2,
        le=16,
        description="Obstacles constrained at each check point: its nearest ones at the warm start (1 was not robust).",
    )
    margin_m: float = Field(0.02, ge=0, le=0.5, description="Clearance kept from inflated obstacles.")
    corridor_pad_m: float = Field(0.5, ge=0, description="Growth of the relevant-obstacle box.")
    t_f_max_s: float = Field(300.0, gt=0, description="Upper bound of t_f (also bounded against tunnelling).")
    dt_max_s: float = Field(0.6, gt=0, description="Longest interval: keeps one RK4 step accurate to 1e-3.")
    stage1_time_weight: float = Field(10.0, ge=0, description="w_time of stage 1's objective [m/s].")
    stage1: StageCaps = StageCaps(tol=1e-3, max_iter=500, max_cpu_time_s=5.0, max_wall_time_s=10.0)
    stage2: StageCaps = StageCaps(tol=1e-6, max_iter=1500, max_cpu_time_s=10.0, max_wall_time_s=20.0)


class FloorTask(_Plain):
    """Everything one floor's solve needs, as plain data."""

    level: int
    bounds: tuple[float, float, float, float] = Field(description="x_min, y_min, x_max, y_max [m].")
    raw_parts: list[list[tuple[float, float]]] = Field(description="Convex parts of the obstacles, CCW.")
    inflated_parts: list[list[tuple[float, float]]] = Field(description="The same parts grown by the inflation radius.")
    inflation_radius_m: float = Field(ge=0)
    start: StartPose = Field(description="Where the floor's drive starts (the mission's start or a connector's stop).")
    goal: Pose = Field(description="Where it ends (a connector's stop or the mission's goal).")
    path: list[tuple[float, float]] = Field(min_length=2, description="The GVD path from start to goal.")
    aligned_path: list[tuple[float, float]] | None = Field(
        None,
        min_length=2,
        description="The GVD path that leaves and arrives along the poses' headings, where the shortest one does not (hierarchical's retry).",
    )
    vehicle: VehicleProfile
    method: Method = "hierarchical"
    solver: SolverOptions = SolverOptions()

    @model_validator(mode="before")
    @classmethod
    def _levelled_poses(cls, data: Any) -> Any:
        """Tasks stored before the poses carried their level (a job queued across the upgrade) get the task's."""
        if isinstance(data, dict) and "level" in data:
            for key in ("start", "goal"):
                pose = data.get(key)
                if isinstance(pose, dict) and "level" not in pose:
                    data = {**data, key: {"level": data["level"], **pose}}
        return data


class StageResult(_Plain):
    """One optimisation stage."""

    name: str = Field(
        description=(
            "'stage-1' or 'stage-2'; 'stage-1 (disc)' is the rectangle model's first stage 1 with the disc model's grown "
            "obstacles, on a manoeuvre whose poses' discs are free; 'stage-1 (parking route)' the rectangle model's stage 1 "
            "from a route of its real body with cusps (parking, docking, a manoeuvre at a long leg's end). "
            "A stage solved again says why: ' (relaxed guess)' after a failed stage 1 "
            "(' (true-rate guess)' with the rectangle model, whose first guess is the relaxed one), "
            "' (reverse guess)' or ' (forward guess)' for stage 1 tried in the other gear, ' (gear-change guess)' "
            "from a guess that changes gear at the path's sharpest turn, ' (resumed)' for the first gear going on "
            "after those, ' (straight guess)' from the straight segment when every guess along the path failed, "
            "' (aligned path)' along the GVD path held to the poses' headings when that could be quicker (and "
            "'stage-2 (aligned path)', stage 2 from it, when another stage 1 converged too; likewise 'stage-2 (path guess)' "
            "from the first guess along the path raced against a parking route that converged) "
            "(docs/trajectory.md), "
            "' (all obstacles)' after a collision while the corridor had left obstacles out, ' (N = 120)' on a grid "
            "with twice the intervals (at most 400) after an RK4 defect over the verifier's tolerance or an infeasible "
            "with t_f at the grid's cap (N * dt_max_s or the tunnelling bound); these two combine after a stage's own tag, e.g. "
            "'stage-1 (reverse guess) (all obstacles, N = 120)'."
        )
    )
    n_intervals: int = Field(description="Intervals of the stage's time grid (stage 1's is coarser than stage 2's by default).")
    status: Status
    ipopt_status: str
    iterations: int
    cpu_time_s: float
    wall_time_s: float
    build_time_s: float


class ObstacleCount(_Plain):
    """Convex obstacle parts on the floor and those constrained in the OCP."""

    total: int
    used: int


class Trajectory(_Plain):
    """States at the N + 1 nodes, controls held over the N intervals."""

    t: list[float] = Field(description="Time of each node [s], from 0 to `j_star`.")
    x: list[float] = Field(description="Rear-axle midpoint x at each node [m].")
    y: list[float] = Field(description="Rear-axle midpoint y at each node [m].")
    v: list[float] = Field(description="Speed at each node [m/s], negative in reverse.")
    a: list[float] = Field(description="Acceleration at each node [m/s^2].")
    theta: list[float] = Field(description="Heading at each node [rad], unwrapped (continuous, not reduced to (-pi, pi]).")
    phi: list[float] = Field(description="Steering angle at each node [rad].")
    jerk: list[float] = Field(description="Jerk held over each of the N intervals [m/s^3].")
    omega: list[float] = Field(description="Steering rate held over each of the N intervals [rad/s].")


class Verification(_Plain):
    """The independent check of a floor's trajectory (:func:`planner_core.verify_trajectory`)."""

    passed: bool = Field(description="Every check below holds; a floor is never `optimal` without it.")
    collision_free: bool = Field(
        description="The true footprint, swept between dense samples, meets no raw obstacle and stays on the floor."
    )
    max_defect: float | None = Field(
        description="Largest gap between a fine RK4 replay from a node and the next node (at most 1e-3 to pass)."
    )
    bounds_ok: bool = Field(description="States within their bounds at the nodes and along the replay; controls within theirs.")
    at_rest: bool = Field(description="v = a = 0 at both ends, phi = 0 at the goal.")
    poses_ok: bool = Field(description="Start and goal positions and given headings reached (headings modulo 2 pi).")
    min_clearance_m: float | None = Field(description="Smallest distance from the footprint to a raw obstacle or the floor's edge [m].")
    samples: int = Field(description="Footprint samples checked.")
    problems: list[str] = Field(description="What failed, one line each.")
    cpu_time_s: float | None = Field(None, description="CPU time of the check [s], not counted in the floor's `cpu_time_s`.")


class FloorResult(_Plain):
    """One entry of ``result.floors`` (DESIGN.md); ``message`` says why a floor is not optimal."""

    level: int = Field(description="The level driven.")
    from_pose: StartPose = Field(
        alias="from", description="Where the floor's drive starts: the mission's start or a connector's stop (pose) [m, rad]."
    )
    to: Pose = Field(description="Where it ends: a connector's stop or the mission's goal (pose) [m, rad].")
    status: Status = Field(description="`optimal` only when the solver converged and the verifier passed.")
    message: str | None = Field(None, description="Why the floor is not `optimal` (null when it is).")
    j_star: float | None = Field(description="Minimum time t_f of the floor [s]; null unless `optimal`.")
    cpu_time_s: float = Field(description="Process CPU time of the floor's solve [s] (stages and warm starts; builds and verifier apart).")
    wall_time_s: float = Field(description="Wall-clock time of the floor's solve [s].")
    build_time_s: float = Field(description="One-time NLP builds this solve needed [s] (0 when reused).")
    stages: list[StageResult]
    obstacles: ObstacleCount
    trajectory: Trajectory | None = Field(description="The trajectory (null when none was found).")
    verification: Verification | None = Field(description="The independent check (null when there is no trajectory).")


class Ride(_Plain):
    """A ride on a connector between two driven floors, and how long it takes (its ``timing``)."""

    connector: str = Field(description="The connector ridden.")
    from_level: int
    to_level: int
    levels: int = Field(description="Levels passed (1 between neighbouring levels).")
    duration_s: float = Field(description="wait_s + 2 door_s + per_level_s * levels [s].")


class TimelineEvent(_Plain):
    """One drive or ride of a mission, with its start and end time from the mission's start [s]."""

    kind: Literal["drive", "ride"]
    level: int | None = Field(None, description="drive: the level driven.")
    connector: str | None = Field(None, description="ride: the connector ridden.")
    from_level: int | None = Field(None, description="ride: where it starts.")
    to_level: int | None = Field(None, description="ride: where it ends.")
    start_s: float
    end_s: float


class MissionResult(_Plain):
    """A trajectory job's ``result`` (DESIGN.md): the exits, and each driven floor's solve in travel order."""

    exits: list[str] = Field(description="The connectors taken, one per level change.")
    method: Method
    backend: Backend = Field(description="Where the floors were solved (`in-process`: `plan_mission` and `agv-planner plan`).")
    j_star_total: float | None = Field(description="Sum of the floors' J* [s]; null unless every floor is `optimal`.")
    cpu_time_s_total: float = Field(description="Sum of the floors' CPU times [s].")
    vehicle: VehicleProfile = Field(description="The resolved vehicle profile the floors were solved for.")
    floors: list[FloorResult]
    rides: list[Ride] = Field(default_factory=list, description="The rides between the floors, in travel order.")
    mission_time_s: float | None = Field(
        None, description="Drives (J*) and rides (connector timing) end to end [s]; null unless every floor is `optimal`."
    )


class MissionPlan(_Plain):
    """The chosen exits and one task per driven floor, ready to be solved anywhere (stored with a job)."""

    exits: list[str] = Field(description="The connectors taken, one per level change.")
    method: Method
    vehicle: VehicleProfile
    chosen_case: int | None = Field(description="The exit selection's chosen case; null for an explicit plan.")
    floor_tasks: list[FloorTask]
    rides: list[Ride] = Field(default_factory=list, description="The rides between the floors (empty in plans stored before rides were).")
    floor_names: list[str | None] = Field(default_factory=list, description="Each driven floor's name, as floor_tasks (VDA 5050 map ids).")

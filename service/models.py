"""Request and response bodies of the HTTP API (the planner_core models inside them)."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from planner_core import (
    CollisionModel,
    Method,
    Mission,
    MissionResult,
    OpennessParameters,
    Rule,
    RuleWeights,
    Scenario,
    SolverOptions,
    TimelineEvent,
    VehicleProfile,
)

SelectionRule = Rule
JobStatus = Literal["queued", "running", "succeeded", "failed", "cancelled"]
BUILDING_ID_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9._-]{0,99}$"


class _Request(BaseModel):
    model_config = ConfigDict(extra="forbid")


# What BuildingSource._one_building checks, for the OpenAPI document: exactly one of the two, not null.
_ONE_BUILDING_SCHEMA = {
    "oneOf": [{"required": [name], "properties": {name: {"not": {"type": "null"}}}} for name in ("building", "building_id")]
}


class BuildingSource(_Request):
    """Exactly one of an inline ``building`` or a stored ``building_id``."""

    model_config = ConfigDict(extra="forbid", json_schema_extra=_ONE_BUILDING_SCHEMA)

    building: Scenario | None = Field(
        None, description="The building inline (format agv-building/1; a scenario file's mission and vehicle are defaults)."
    )
    building_id: str | None = Field(
        None, pattern=BUILDING_ID_PATTERN, description="Id of a building stored with PUT /v1/buildings/{building_id}."
    )
    mission: Mission | None = Field(None, description="Start and goal; default: the building file's mission.")
    vehicle: VehicleProfile | None = Field(None, description="Vehicle profile; default: the building file's, else the paper's Table I.")
    openness: OpennessParameters | None = Field(None, description="Openness parameters E_l, E_u, k, x0; default: documented defaults.")

    @model_validator(mode="after")
    def _one_building(self) -> BuildingSource:
        if (self.building is None) == (self.building_id is None):
            raise ValueError("give exactly one of 'building' or 'building_id'")
        return self


class ExitSelectionRequest(BuildingSource):
    """Body of ``POST /v1/exit-selections``."""

    rule: SelectionRule = Field("utopia", description="How the chosen plan is picked from the Pareto front.")
    weights: RuleWeights | None = Field(None, description="For rule 'weighted': weights of the normalised length and openness.")
    collision_model: CollisionModel | None = Field(
        None,
        description=(
            "The map the exits are chosen on: `disc` (obstacles grown by the half-diagonal, the paper's; the default) or "
            "`rectangle` (the guide map of the real-body model, which opens doors and docks the disc closes). For a "
            "trajectory job it is also the trajectory's, as `solver.collision_model`."
        ),
    )


class TrajectoryJobRequest(ExitSelectionRequest):
    """Body of ``POST /v1/trajectory-jobs``."""

    method: Method = Field("hierarchical", description="hierarchical (the paper's), direct (M1) or two-stage (M2).")
    exits: list[str] | None = Field(None, description="An explicit exit plan (connector ids, one per level left); default: the chosen one.")
    solver: SolverOptions | None = Field(
        None, description="Solver options (intervals N, warm-start points m, IPOPT caps); default: documented defaults."
    )

    @model_validator(mode="after")
    def _one_collision_model(self) -> TrajectoryJobRequest:
        """``collision_model`` is the solver's too; giving both, different, is refused (which one was meant?)."""
        if self.collision_model is None:
            return self
        solver = self.solver or SolverOptions()
        if self.solver is not None and "collision_model" in self.solver.model_fields_set and solver.collision_model != self.collision_model:
            raise ValueError(
                f"collision_model '{self.collision_model}' and solver.collision_model '{solver.collision_model}' differ: give one"
            )
        self.solver = solver.model_copy(update={"collision_model": self.collision_model})
        return self


class Progress(BaseModel):
    """How many of the job's floors are solved."""

    floors_done: int
    floors_total: int


class ProblemDetails(BaseModel):
    """RFC 9457 problem details (``application/problem+json``)."""

    model_config = ConfigDict(extra="allow")

    type: str = Field(examples=["urn:agv-planner:problem:validation-error"])
    title: str
    status: int
    detail: str
    errors: list[dict[str, Any]] | None = Field(None, description="Validation problems: one entry per field with its location.")
    subject: str | None = Field(None, description="Planner refusals: the object named (level, obstacle, connector).")


class Job(BaseModel):
    """A trajectory job as the API shows it."""

    id: str
    status: JobStatus
    created_at: str
    started_at: str | None = None
    finished_at: str | None = None
    progress: Progress
    error: ProblemDetails | None = Field(
        None,
        description="A problem object (RFC 9457) when the job failed: no-trajectory (some floor is not `optimal`), worker-lost, "
        "solve-failed, assemble-failed or executor-unavailable.",
    )
    result: MissionResult | None = Field(
        None,
        description="The planned trajectories once the job succeeded; also kept when it failed with no-trajectory, whose floors say why.",
    )


class JobList(BaseModel):
    """A page of jobs, newest first; pass ``next_cursor`` as ``cursor`` for the next page."""

    items: list[Job]
    next_cursor: str | None = None


class StoredBuilding(BaseModel):
    """A building as stored."""

    id: str
    name: str
    levels: list[int]
    content_hash: str
    created_at: str
    updated_at: str
    building: dict[str, Any] | None = Field(None, description="The stored building (absent in lists).")


class BuildingList(BaseModel):
    """A page of stored buildings in id order."""

    items: list[StoredBuilding]
    next_cursor: str | None = None


class Health(BaseModel):
    """Liveness."""

    status: Literal["ok"] = "ok"


class BuildingImport(BaseModel):
    """The answer of ``POST /v1/building-imports``: the building in ``agv-building/1`` and what the importer could not use."""

    building: dict[str, Any] = Field(description="The imported building (format agv-building/1), as `PUT /v1/buildings/{id}` takes it.")
    warnings: list[str] = Field(description="What the source holds that the planner does not use (models, lanes, renamed places).")
    stored: StoredBuilding | None = Field(None, description="With `building_id`: the building as stored (without its body).")


class Timeline(BaseModel):
    """A succeeded job's drives (each floor's J*) and rides (each connector's timing), end to end."""

    job_id: str
    mission_time_s: float = Field(description="When the last drive ends [s from the mission's start].")
    events: list[TimelineEvent]

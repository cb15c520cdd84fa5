"""Service settings: defaults, then ``AGV_PLANNER_*`` environment variables, then command-line flags."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Literal

from pydantic import Field, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

from service.store import is_postgres_url


def default_worker_count() -> int:
    """One pool worker per CPU the process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not on Linux
        return max(1, os.cpu_count() or 1)


class Settings(BaseSettings):
    """Everything ``agv-planner serve`` can be told; each field is also ``AGV_PLANNER_<NAME>``."""

    model_config = SettingsConfigDict(env_prefix="AGV_PLANNER_", extra="ignore")

    host: str = Field("127.0.0.1", description="Address the HTTP server binds to.")
    port: int = Field(8000, ge=0, le=65535, description="TCP port of the HTTP server.")
    db: Path | str = Field(
        Path("var/agv-planner.sqlite3"),
        description="SQLite database file (WAL mode) for jobs and buildings, or a PostgreSQL URL `postgresql://user@host/db` "
        "(several servers may share it).",
    )
    lease_s: float = Field(
        30.0,
        gt=0,
        description="PostgreSQL: how long a server's claim on a floor lasts unrenewed; a dead server's floors are taken over after it.",
    )
    workers: int = Field(default_factory=default_worker_count, ge=1, description="Process-pool workers (ignored with Dask).")
    dask_scheduler: str | None = Field(None, description="Dask scheduler address, e.g. tcp://host:8786; unset: process pool.")
    pool_context: Literal["spawn", "forkserver"] = Field("spawn", description="multiprocessing start method of the pool.")
    worker_niceness: int = Field(
        10, ge=0, le=19, description="Nice increment of pool workers, so the API stays responsive while they solve."
    )
    max_floor_attempts: int = Field(
        3, ge=1, description="Worker deaths a floor may cause before its job fails `worker-lost` (a server's own crash counts none)."
    )
    floor_time_limit_s: float = Field(
        900.0, ge=0, description="Hard limit [s] of one floor's solve; past it the worker is ended and the job fails (0: none)."
    )
    floor_memory_limit_mb: int = Field(4096, ge=0, description="Address-space cap [MiB] of each local worker process (RLIMIT_AS); 0: none.")
    retry_after_s: int = Field(1, ge=0, description="Retry-After [s] sent while a job is unfinished.")
    max_body_bytes: int = Field(
        16 * 2**20, ge=1024, description="Largest request body [bytes]; a larger one gets a 413 problem before it is parsed."
    )
    body_timeout_s: float = Field(30.0, gt=0, description="Longest wait [s] for the next part of a request body; past it, a 408 problem.")
    job_retention_s: int = Field(
        7 * 86_400,
        ge=1,
        description="How long finished jobs (and their floors and idempotency keys) are kept [s]; older ones are deleted.",
    )
    vda5050_manufacturer: str = Field(
        "agv-planner", min_length=1, max_length=200, description="VDA 5050 orders: the header's manufacturer, unless a request names one."
    )
    vda5050_serial_number: str = Field(
        "agv-1", min_length=1, max_length=200, description="VDA 5050 orders: the header's serialNumber, unless a request names one."
    )
    max_concurrent_geometry: int = Field(
        2,
        ge=1,
        description="Requests computing GVDs at once (building PUTs and imports, exit selections, job submissions); others wait, "
        "holding no worker thread.",
    )
    max_queued_jobs: int = Field(
        100, ge=1, description="Unfinished (queued or running) jobs past which POST /v1/trajectory-jobs answers 429 with Retry-After."
    )
    queue_full_retry_after_s: int = Field(5, ge=1, description="Retry-After [s] of a 429 for a full queue.")
    # Server-side caps on what a request's `solver` may ask for: beyond one, the request is a 422
    # naming the field (`{"stage2": {"max_cpu_time_s": 1e9}}` held both workers for hours).
    max_intervals: int = Field(
        200, ge=10, le=400, description="Largest `solver.n_intervals` and `solver.n_intervals_stage1` a request may set."
    )
    max_stage_iterations: int = Field(5000, ge=1, description="Largest `solver.stage1/stage2.max_iter` a request may set.")
    max_stage_cpu_time_s: float = Field(60.0, gt=0, description="Largest `solver.stage1/stage2.max_cpu_time_s` [s] a request may set.")
    max_stage_wall_time_s: float = Field(120.0, gt=0, description="Largest `solver.stage1/stage2.max_wall_time_s` [s] a request may set.")
    min_stage_tol: float = Field(1e-10, gt=0, description="Smallest `solver.stage1/stage2.tol` a request may set.")
    max_t_f_s: float = Field(3600.0, gt=0, description="Largest `solver.t_f_max_s` [s] a request may set.")
    api_keys: str = Field(
        "",
        repr=False,
        description="Comma-separated API keys; when set, every /v1 route needs `Authorization: Bearer KEY` (empty: no keys, open).",
    )
    idempotency_ttl_s: int = Field(
        86_400, ge=1, description="How long an Idempotency-Key stays bound to its job [s]; after it, the key may be used again."
    )
    log_level: Literal["critical", "error", "warning", "info", "debug"] = Field(
        "info", description="Logging level of the server and uvicorn (any case)."
    )

    @field_validator("db", mode="before")
    @classmethod
    def _file_or_url(cls, value: object) -> object:
        """A PostgreSQL URL stays a string (a Path would fold its //); anything else is a file path."""
        if isinstance(value, str) and not is_postgres_url(value):
            return Path(value)
        return value

    @property
    def api_key_list(self) -> tuple[str, ...]:
        """The configured API keys (blanks around commas ignored)."""
        return tuple(key.strip() for key in self.api_keys.split(",") if key.strip())

    @field_validator("log_level", mode="before")
    @classmethod
    def _lower_case_level(cls, value: object) -> object:
        return value.lower() if isinstance(value, str) else value

"""Service settings: defaults, then ``AGV_PLANNER_*`` environment variables, then command-line flags."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Literal

from pydantic import Field, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict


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
    db: Path = Field(Path("var/agv-planner.sqlite3"), description="SQLite database file (WAL mode) for jobs and buildings.")
    workers: int = Field(default_factory=default_worker_count, ge=1, description="Process-pool workers (ignored with Dask).")
    dask_scheduler: str | None = Field(None, description="Dask scheduler address, e.g. tcp://host:8786; unset: process pool.")
    pool_context: Literal["spawn", "forkserver"] = Field("spawn", description="multiprocessing start method of the pool.")
    worker_niceness: int = Field(
        10, ge=0, le=19, description="Nice increment of pool workers, so the API stays responsive while they solve."
    )
    max_job_attempts: int = Field(
        3, ge=1, description="Starts a job may have; a job found running at start-up beyond it fails (worker lost)."
    )
    max_floor_attempts: int = Field(3, ge=1, description="Submissions a floor may have when pool workers die under it.")
    retry_after_s: int = Field(1, ge=0, description="Retry-After [s] sent while a job is unfinished.")
    max_body_bytes: int = Field(
        16 * 2**20, ge=1024, description="Largest request body [bytes]; a larger one gets a 413 problem before it is parsed."
    )
    vda5050_manufacturer: str = Field(
        "agv-planner", min_length=1, max_length=200, description="VDA 5050 orders: the header's manufacturer, unless a request names one."
    )
    vda5050_serial_number: str = Field(
        "agv-1", min_length=1, max_length=200, description="VDA 5050 orders: the header's serialNumber, unless a request names one."
    )
    log_level: Literal["critical", "error", "warning", "info", "debug"] = Field(
        "info", description="Logging level of the server and uvicorn (any case)."
    )

    @field_validator("log_level", mode="before")
    @classmethod
    def _lower_case_level(cls, value: object) -> object:
        return value.lower() if isinstance(value, str) else value

"""The application factory: store, executor and runner wired into a FastAPI app."""

from __future__ import annotations

import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import Depends, FastAPI
from fastapi.routing import APIRoute
from fastapi_offline import FastAPIOffline

from planner_core import solve_floor_data
from service.api.auth import caller
from service.api.offload import geometry_limiter
from service.api.responses import problems
from service.api.routes import building_imports, buildings, exit_selections, health, trajectory_jobs, viewer
from service.body_limit import BodySizeLimit
from service.body_timeout import BodyTimeout
from service.jobs.executors import FloorExecutor, make_executor, warm_up_task
from service.jobs.planning import assemble_job
from service.jobs.runner import JobRunner
from service.page_policy import PagePolicy
from service.problems import install_problem_handlers
from service.settings import Settings
from service.store import open_store

logger = logging.getLogger(__name__)

API_VERSION = "1.0.0"
DESCRIPTION = """
Exit selection and minimum-time trajectories for AGVs in multi-floor buildings
(GVD + A* + openness + Pareto choice of exits, then one optimal control problem per floor,
solved in parallel). Errors are RFC 9457 `application/problem+json`.

Try it: `PUT /v1/buildings/scenario-1` with the example body, then `POST /v1/exit-selections`
and `POST /v1/trajectory-jobs` with their `stored-building` examples, and poll the job's `Location`.
"""


def _operation_id(route: APIRoute) -> str:
    """``post_exit_selection`` rather than FastAPI's ``post_exit_selection_v1_exit_selections_post``."""
    return route.name


def redacted(database: object) -> str:
    """The database setting for a log line, without a password a PostgreSQL URL may carry."""
    text = str(database)
    scheme, _, rest = text.partition("://")
    if not rest or "@" not in rest:
        return text
    credentials, _, host = rest.rpartition("@")
    return f"{scheme}://{credentials.split(':')[0]}:***@{host}" if ":" in credentials else text


def _declare_key_optional(app: FastAPI) -> None:
    """On a server without API keys, every operation's ``security`` also allows no credentials (``{}``), as the server does."""
    generate = app.openapi

    def openapi() -> dict:
        if app.openapi_schema is None:
            document = generate()
            for path in document["paths"].values():
                for operation in path.values():
                    if operation.get("security") and {} not in operation["security"]:
                        operation["security"].append({})
        return app.openapi_schema  # type: ignore[return-value]

    app.openapi = openapi  # type: ignore[method-assign]


def create_app(settings: Settings | None = None, *, executor: FloorExecutor | None = None) -> FastAPI:
    """A configured app; its store, executor and job runner start with the app's lifespan."""
    settings = settings or Settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        # SQLite: owned (locked) before recovery, so a second server on the file cannot touch its running jobs.
        with open_store(settings.db, lease_s=settings.lease_s) as store:
            store.recover()
            job_executor = executor or make_executor(
                workers=settings.workers,
                dask_scheduler=settings.dask_scheduler,
                pool_context=settings.pool_context,
                worker_niceness=settings.worker_niceness,
                task_time_limit_s=settings.floor_time_limit_s,
                memory_limit_mb=settings.floor_memory_limit_mb,
            )
            runner = JobRunner(
                store=store,
                executor=job_executor,
                task_function=solve_floor_data,
                assemble_function=assemble_job,
                max_floor_attempts=settings.max_floor_attempts,
                lease_renew_s=settings.lease_s / 3,
                retention_s=settings.job_retention_s,
            )
            app.state.store, app.state.runner, app.state.executor = store, runner, job_executor
            app.state.geometry_limiter = geometry_limiter(settings.max_concurrent_geometry)
            job_executor.warm_up(solve_floor_data, warm_up_task())
            runner.start()
            logger.info("serving with db %s and backend %s", redacted(settings.db), job_executor.backend)
            try:
                yield
            finally:
                runner.stop()
                job_executor.shutdown()
                store.release_running()

    # The docs pages' scripts and styles are served by the app itself (fastapi-offline ships them):
    # /docs and /redoc work on a closed network. Operation ids are the route functions' names.
    app = FastAPIOffline(
        title="AGV multi-floor planner",
        version=API_VERSION,
        description=DESCRIPTION.strip(),
        lifespan=lifespan,
        generate_unique_id_function=_operation_id,
    )
    app.state.settings = settings
    if not settings.api_key_list:
        _declare_key_optional(app)
    install_problem_handlers(app)
    app.add_middleware(BodySizeLimit, max_body_bytes=settings.max_body_bytes)
    app.add_middleware(BodyTimeout, timeout_s=settings.body_timeout_s)
    app.add_middleware(PagePolicy)
    for module in (health, viewer):
        app.include_router(module.router)
    # The API proper: an API key when the server has keys (service.api.auth), documented on each route.
    for module in (buildings, building_imports, exit_selections, trajectory_jobs):
        app.include_router(module.router, dependencies=[Depends(caller)], responses=problems(401))
    app.mount("/viewer", viewer.viewer_assets(), name="viewer")
    return app

"""Server-side caps on the solver limits a request may set (settings ``AGV_PLANNER_MAX_*``, ``MIN_STAGE_TOL``).

The request model bounds each field to what the planner can run at all; the server's operator
bounds what one request may cost. A request beyond a cap is a 422 ``limit-exceeded`` listing
every field over its cap with the setting that moves it, before anything is queued.
"""

from __future__ import annotations

from typing import Any

from planner_core import SolverOptions
from service.problems import ProblemError, validation_detail, validation_errors
from service.settings import Settings


def _over(loc: tuple[Any, ...], value: float, cap: float, setting: str, *, at_least: bool = False) -> dict[str, Any]:
    relation = "at least" if at_least else "at most"
    return {
        "loc": loc,
        "msg": f"{value:g} is beyond this server's limit: {relation} {cap:g} (setting AGV_PLANNER_{setting})",
        "type": "limit_exceeded",
    }


def check_solver_limits(solver: SolverOptions | None, settings: Settings) -> None:
    """Raise a 422 naming each ``solver`` field the request set beyond the server's caps.

    Only fields the request sets count: the defaults are the planner's (within the default caps),
    and a request leaving a field out must not be refused for it.
    """
    if solver is None:
        return
    prefix = ("body", "solver")
    sent = solver.model_fields_set
    errors = []
    for name in ("n_intervals", "n_intervals_stage1"):
        if name in sent and getattr(solver, name) > settings.max_intervals:
            errors.append(_over((*prefix, name), getattr(solver, name), settings.max_intervals, "MAX_INTERVALS"))
    if "t_f_max_s" in sent and solver.t_f_max_s > settings.max_t_f_s:
        errors.append(_over((*prefix, "t_f_max_s"), solver.t_f_max_s, settings.max_t_f_s, "MAX_T_F_S"))
    for stage in ("stage1", "stage2"):
        if stage not in sent:
            continue
        caps = getattr(solver, stage)
        for field, cap, setting in (
            ("max_iter", settings.max_stage_iterations, "MAX_STAGE_ITERATIONS"),
            ("max_cpu_time_s", settings.max_stage_cpu_time_s, "MAX_STAGE_CPU_TIME_S"),
            ("max_wall_time_s", settings.max_stage_wall_time_s, "MAX_STAGE_WALL_TIME_S"),
        ):
            if getattr(caps, field) > cap:
                errors.append(_over((*prefix, stage, field), getattr(caps, field), cap, setting))
        if caps.tol < settings.min_stage_tol:
            errors.append(_over((*prefix, stage, "tol"), caps.tol, settings.min_stage_tol, "MIN_STAGE_TOL", at_least=True))
    if errors:
        entries = validation_errors(errors)
        raise ProblemError(422, "limit-exceeded", "Beyond this server's limits", validation_detail(entries), errors=entries)

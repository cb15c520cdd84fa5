"""RFC 9457 problem details: one response shape for every 4xx and 5xx the service sends.

The problem ``type`` is a URN naming the kind of problem (``urn:agv-planner:problem:<slug>``);
clients switch on it, humans read ``title`` and ``detail``. Validation problems add ``errors``,
one entry per offending field with its location; planner refusals add ``subject``, the object
the planner named (a level, an obstacle id, a connector id).
"""

from __future__ import annotations

import logging
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import ValidationError
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.routing import Match

from planner_core import (
    InvalidBuildingError,
    InvalidMissionError,
    MapImportError,
    NoFeasiblePlanError,
    NoPathError,
    PlannerError,
    SearchTooLargeError,
    dotted_location,
)
from service.store.records import StoreUnavailable

logger = logging.getLogger(__name__)

PROBLEM_MEDIA_TYPE = "application/problem+json"
_TYPE_PREFIX = "urn:agv-planner:problem:"


def problem_type(slug: str) -> str:
    """The ``type`` URI of a problem kind."""
    return _TYPE_PREFIX + slug


def problem(status: int, slug: str, title: str, detail: str, **extra: Any) -> dict[str, Any]:
    """A problem object as a plain dict (also stored in a failed job's ``error``)."""
    body: dict[str, Any] = {"type": problem_type(slug), "title": title, "status": status, "detail": detail}
    body.update({key: value for key, value in extra.items() if value is not None})
    return body


class ProblemError(Exception):
    """Raised by service code to answer with a problem response."""

    def __init__(self, status: int, slug: str, title: str, detail: str, *, headers: dict[str, str] | None = None, **extra: Any) -> None:
        super().__init__(detail)
        self.body = problem(status, slug, title, detail, **extra)
        self.headers = headers


def problem_response(body: dict[str, Any], headers: dict[str, str] | None = None) -> JSONResponse:
    """Send a problem object with the problem media type."""
    return JSONResponse(body, status_code=body["status"], media_type=PROBLEM_MEDIA_TYPE, headers=headers)


def validation_errors(errors: list[dict[str, Any]], prefix: tuple[Any, ...] = ()) -> list[dict[str, Any]]:
    """Pydantic error dicts as problem ``errors`` entries: location, message, error type."""
    return [
        {
            "location": dotted_location(prefix + tuple(error.get("loc", ()))),
            "loc": list(prefix + tuple(error.get("loc", ()))),
            "message": error.get("msg", ""),
            "type": error.get("type", ""),
        }
        for error in errors
    ]


def validation_detail(entries: list[dict[str, Any]]) -> str:
    """The ``errors`` entries as one line: ``location: message; ...``."""
    return "; ".join(f"{entry['location'] or 'body'}: {entry['message']}" for entry in entries)


def field_problem(status: int, slug: str, title: str, loc: tuple[Any, ...], message: str, error_type: str) -> ProblemError:
    """A problem about one field at ``loc``, listed in ``errors`` as a validation problem lists its fields."""
    errors = validation_errors([{"loc": loc, "msg": message, "type": error_type}])
    return ProblemError(status, slug, title, validation_detail(errors), errors=errors)


def unsupported_media_type(message: str) -> ProblemError:
    """The 415 for a body of the wrong ``Content-Type``, located at the header."""
    return field_problem(
        415, "unsupported-media-type", "Unsupported media type", ("header", "content-type"), message, "unsupported_media_type"
    )


# The most invalid fields one problem lists: 12,000 bad connectors in a 1 MB body made a 9 MB answer.
MAX_LISTED_ERRORS = 100


def validation_problem(errors: list[dict[str, Any]], prefix: tuple[Any, ...] = ()) -> dict[str, Any]:
    """A 422 listing each invalid field, the first ``MAX_LISTED_ERRORS`` of them."""
    entries = validation_errors(errors[:MAX_LISTED_ERRORS], prefix)
    detail = validation_detail(entries) or "invalid request"
    if len(errors) > MAX_LISTED_ERRORS:
        detail += f"; and {len(errors) - MAX_LISTED_ERRORS} more errors not listed"
    return problem(422, "validation-error", "Request validation failed", detail, errors=entries)


_PLANNER_PROBLEMS: list[tuple[type[PlannerError], int, str, str]] = [
    (MapImportError, 422, "invalid-map", "Map cannot be imported"),  # before its base class, InvalidBuildingError
    (InvalidBuildingError, 422, "invalid-building", "Invalid building"),
    (InvalidMissionError, 422, "invalid-mission", "Invalid mission"),
    (NoPathError, 422, "no-path", "No path on the floor"),
    (NoFeasiblePlanError, 422, "no-feasible-plan", "No feasible exit plan"),
    (SearchTooLargeError, 422, "search-too-large", "Exit search too large"),
]


def malformed_body_problem(reason: str) -> dict[str, Any]:
    """A 400 for a body that is not decodable JSON at all, located at ``body``."""
    return problem(
        400,
        "malformed-body",
        "Malformed request body",
        f"body: {reason}; send JSON text in UTF-8",
        errors=[{"location": "body", "loc": ["body"], "message": reason, "type": "json_invalid"}],
    )


def planner_problem(error: PlannerError) -> dict[str, Any]:
    """A 4xx naming the object the planner refused."""
    status, slug, title = 422, "planning-refused", "Planning request refused"
    for error_type, error_status, error_slug, error_title in _PLANNER_PROBLEMS:
        if isinstance(error, error_type):
            status, slug, title = error_status, error_slug, error_title
            break
    reasons = getattr(error, "reasons", None) or None
    return problem(status, slug, title, str(error), subject=error.subject, reasons=reasons)


_HTTP_SLUGS = {404: "not-found", 405: "method-not-allowed", 409: "conflict", 413: "too-large", 415: "unsupported-media-type"}


_HTTP_METHODS = ("GET", "HEAD", "POST", "PUT", "PATCH", "DELETE", "OPTIONS")


def allowed_methods(request: Request) -> list[str]:
    """Every method some route serves at the request's path.

    Starlette's 405 names only the first route that matched the path, but FastAPI adds one route
    per method (``GET`` and ``POST /v1/trajectory-jobs``), and a 405's ``Allow`` must list them all.
    """
    routes = request.app.router.routes
    return [
        method for method in _HTTP_METHODS if any(route.matches({**request.scope, "method": method})[0] == Match.FULL for route in routes)
    ]


def install_problem_handlers(app: FastAPI) -> None:
    """Route every error the app can raise to a problem+json response."""

    @app.exception_handler(ProblemError)
    async def _problem_error(_request: Request, exc: ProblemError) -> JSONResponse:
        return problem_response(exc.body, exc.headers)

    @app.exception_handler(RequestValidationError)
    async def _request_validation(_request: Request, exc: RequestValidationError) -> JSONResponse:
        errors = list(exc.errors())
        syntax = next((error for error in errors if error.get("type") == "json_invalid"), None)
        if syntax is not None:
            # FastAPI locates a JSON syntax error at ("body", character offset), which reads like an
            # array index: it is the whole body that is not JSON.
            offset = syntax.get("loc", ("body", None))[-1]
            reason = (syntax.get("ctx") or {}).get("error", syntax.get("msg", "invalid JSON"))
            return problem_response(malformed_body_problem(f"not JSON: {reason} (char {offset})"))
        return problem_response(validation_problem(errors))

    @app.exception_handler(ValidationError)
    async def _model_validation(_request: Request, exc: ValidationError) -> JSONResponse:
        return problem_response(validation_problem(exc.errors(include_url=False), ("body",)))

    @app.exception_handler(StoreUnavailable)
    async def _store_unavailable(_request: Request, exc: StoreUnavailable) -> JSONResponse:
        body = problem(503, "store-unavailable", "Database unavailable", f"{exc}; retry shortly")
        return problem_response(body, {"Retry-After": "2"})

    @app.exception_handler(PlannerError)
    async def _planner(_request: Request, exc: PlannerError) -> JSONResponse:
        return problem_response(planner_problem(exc))

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        if exc.status_code == 400:
            # FastAPI's own refusal of a body it cannot decode (not UTF-8, too deep, an integer of
            # thousands of digits); JSON syntax errors come as validation errors (above).
            return problem_response(malformed_body_problem(str(exc.detail)))
        slug = _HTTP_SLUGS.get(exc.status_code, "http-error")
        title = slug.replace("-", " ").capitalize()
        detail = exc.detail if isinstance(exc.detail, str) else title
        headers = dict(exc.headers or {})
        if exc.status_code == 405:
            allowed = allowed_methods(request)
            headers["Allow"] = ", ".join(allowed)
            detail = f"{request.method} is not allowed on {request.url.path}; allowed: {headers['Allow']}"
        return problem_response(problem(exc.status_code, slug, title, detail), headers or None)

    @app.exception_handler(Exception)
    async def _unexpected(_request: Request, exc: Exception) -> JSONResponse:
        logger.exception("unhandled error", exc_info=exc)
        return problem_response(
            problem(500, "internal-error", "Internal server error", "the server failed to handle the request; see its log")
        )

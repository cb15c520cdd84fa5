"""Request dependencies as ``Annotated`` aliases over ``app.state``."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Header, Request

from service.jobs.runner import JobRunner
from service.problems import unsupported_media_type
from service.settings import Settings
from service.store import Store

_NOT_STARTED = (
    "the app's {what} is not open: create_app() starts it in the app's lifespan, so use the app inside it "
    "(`with TestClient(create_app(Settings(db=...))) as client:`, or serve it with uvicorn)"
)


def _store(request: Request) -> Store:
    store = getattr(request.app.state, "store", None)
    if store is None:
        raise RuntimeError(_NOT_STARTED.format(what="store"))
    return store


def _runner(request: Request) -> JobRunner:
    runner = getattr(request.app.state, "runner", None)
    if runner is None:
        raise RuntimeError(_NOT_STARTED.format(what="job runner"))
    return runner


def _settings(request: Request) -> Settings:
    return request.app.state.settings


StoreDep = Annotated[Store, Depends(_store)]
RunnerDep = Annotated[JobRunner, Depends(_runner)]
SettingsDep = Annotated[Settings, Depends(_settings)]
IfNoneMatch = Annotated[str | None, Header(description="An ETag from an earlier answer: 304 when the picture is unchanged.")]


def require_json_body(request: Request) -> None:
    """415 unless the body is declared JSON (``application/json`` or a ``+json`` type).

    A form body (curl's default for ``-d``) or text was read as one string and refused with a 422
    "Input should be a valid dictionary", about a body that held a JSON object.
    """
    content_type = request.headers.get("content-type")
    media_type = (content_type or "").split(";")[0].strip().lower()
    if media_type == "application/json" or (media_type.startswith("application/") and media_type.endswith("+json")):
        return
    sent = f"'{content_type}'" if content_type else "none"
    raise unsupported_media_type(f"the body must be sent as application/json (Content-Type was {sent})")


JsonBody = Depends(require_json_body)

"""Liveness."""

from __future__ import annotations

from fastapi import APIRouter

from service.models import Health

router = APIRouter(tags=["health"])


@router.head("/healthz", include_in_schema=False)
@router.get("/healthz", response_model=Health, summary="Liveness check")
async def healthz() -> Health:
    """Always `{"status": "ok"}` while the process serves requests (HEAD too, for probes that send it); answered on the event
    loop, so busy worker threads do not delay it."""
    return Health()

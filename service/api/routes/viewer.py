"""The viewer at ``/``: a page and its script and style, served from the package (no build step, nothing from outside)."""

from __future__ import annotations

from pathlib import Path

from fastapi import APIRouter
from fastapi.responses import FileResponse
from fastapi.staticfiles import StaticFiles

VIEWER_DIR = Path(__file__).resolve().parents[2] / "viewer"

router = APIRouter(include_in_schema=False)


@router.head("/")
@router.get("/")
def get_viewer() -> FileResponse:
    """The viewer's page; its links lead on to /docs, /redoc and /openapi.json."""
    return FileResponse(VIEWER_DIR / "index.html", media_type="text/html")


def viewer_assets() -> StaticFiles:
    """The viewer's script and style, mounted at ``/viewer``."""
    return StaticFiles(directory=VIEWER_DIR)

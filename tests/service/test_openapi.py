"""The exported OpenAPI file matches the app (re-export with `agv-planner export-openapi`)."""

from __future__ import annotations

import json

from service.cli import DEFAULT_OPENAPI_PATH, openapi_document, openapi_text
from tests.service.conftest import REPO


def test_exported_openapi_matches_the_app():
    exported = json.loads((REPO / DEFAULT_OPENAPI_PATH).read_text())
    assert exported == openapi_document(), "openapi/openapi.json drifted: run `agv-planner export-openapi`"


def test_export_is_deterministic_text():
    assert (REPO / DEFAULT_OPENAPI_PATH).read_text() == openapi_text()


def test_every_operation_documents_its_problem_responses():
    for path, operations in openapi_document()["paths"].items():
        for method, operation in operations.items():
            if path == "/healthz":
                continue
            assert any(code.startswith("4") for code in operation["responses"]), f"{method.upper()} {path}"

"""The newcomer's path: docs that load nothing from outside, readable operation ids, a clear error
without the lifespan, and `make serve PORT= DB=`."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from service.app import create_app
from service.settings import Settings

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("page", ["/docs", "/redoc"])
def test_the_docs_pages_load_only_the_apps_own_assets(client, page):
    response = client.get(page)
    assert response.status_code == 200 and response.headers["content-type"].startswith("text/html")
    html = response.text
    assert "googleapis" not in html and "cdn.jsdelivr" not in html
    urls = re.findall(r'(?:src|href)="([^"]+)"', html) + re.findall(r"url: ?'([^']+)'", html)
    assets = [url for url in urls if url.endswith((".js", ".css", ".png"))]
    assert assets, html
    for url in urls:
        assert url.startswith("/"), f"{page} refers to {url}, outside the app"
    for url in assets:
        asset = client.get(url)
        assert asset.status_code == 200 and len(asset.content) > 1000, url


def test_operation_ids_are_the_route_names(client):
    operations = [op for path in client.get("/openapi.json").json()["paths"].values() for op in path.values()]
    ids = [op["operationId"] for op in operations]
    assert len(ids) == len(set(ids))
    assert {"post_exit_selection", "put_building", "post_trajectory_job", "get_trajectory_job_timeline"} <= set(ids)
    assert not any("_v1_" in operation_id for operation_id in ids)


def test_an_app_used_without_its_lifespan_says_how_to_use_it(tmp_path):
    client = TestClient(create_app(Settings(db=tmp_path / "x.sqlite3", workers=1)))  # no `with`: the lifespan never runs
    with pytest.raises(RuntimeError, match="lifespan.*with TestClient"):
        client.get("/v1/buildings")


def test_the_test_client_imports_without_a_deprecation_warning():
    """Starlette deprecated its httpx transport; with httpx2 installed (the test extra) a user's TestClient is warning-free."""
    command = [sys.executable, "-W", "error::DeprecationWarning", "-c", "import fastapi.testclient"]
    completed = subprocess.run(command, capture_output=True, text=True)
    assert completed.returncode == 0, completed.stderr


@pytest.mark.skipif(shutil.which("make") is None, reason="needs make")
def test_make_serve_takes_a_port_and_a_database():
    def dry_run(*variables: str) -> str:
        return subprocess.run(["make", "-n", "-s", "serve", *variables], cwd=ROOT, capture_output=True, text=True, check=True).stdout

    given = dry_run("PORT=8100", "DB=var/other.sqlite3")
    assert "--port 8100" in given and "--db var/other.sqlite3" in given
    plain = dry_run()
    assert "--port" not in plain and "--db" not in plain  # so AGV_PLANNER_PORT and AGV_PLANNER_DB apply


def test_the_pool_starts_its_workers_with_the_server(tmp_path):
    """The first job must not pay for the workers' start: every worker is up before any job is sent."""
    with TestClient(create_app(Settings(db=tmp_path / "x.sqlite3", workers=2))) as client:
        executor = client.app.state.executor
        deadline = time.monotonic() + 60.0
        while len(executor.worker_pids()) < 2 and time.monotonic() < deadline:
            time.sleep(0.1)
        assert len(executor.worker_pids()) == 2
        assert client.get("/v1/trajectory-jobs").json()["items"] == []  # no job asked for them


def test_each_problem_response_shows_its_own_example(client):
    document = client.get("/openapi.json").json()
    seen = set()
    for path in document["paths"].values():
        for operation in path.values():
            for status, response in operation["responses"].items():
                example = response.get("content", {}).get("application/problem+json", {}).get("example")
                if example is not None:
                    assert example["status"] == int(status), (operation["operationId"], status)
                    seen.add(int(status))
    assert {400, 404, 409, 413, 415, 422} <= seen
    assert next(
        response["content"]["application/problem+json"]["example"]["type"]
        for response in document["paths"]["/v1/exit-selections"]["post"]["responses"].values()
        if response.get("content", {}).get("application/problem+json", {}).get("example", {}).get("status") == 400
    ).endswith(":malformed-body")


def test_wide_numeric_bounds_come_with_a_realistic_example(client):
    """Swagger UI shows a number's lower bound as its example value when it has no example: x = -10000000000 m."""
    schemas = client.get("/openapi.json").json()["components"]["schemas"]
    for name, schema in schemas.items():
        for field, spec in schema.get("properties", {}).items():
            if spec.get("type") == "number" and abs(spec.get("minimum", spec.get("exclusiveMinimum", 0.0))) >= 1e3:
                assert spec.get("examples") or "default" in spec, f"{name}.{field}"

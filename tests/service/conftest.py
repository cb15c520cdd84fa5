"""Shared fixtures: scenario files, a TestClient over a real app on a temporary database."""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from service.app import create_app
from service.settings import Settings

REPO = Path(__file__).resolve().parents[2]
SCENARIOS = REPO / "scenarios"
FINISHED = ("succeeded", "failed", "cancelled")
# A short drive on level 2 of Scenario 1: one cheap floor per job.
SHORT_MISSION = {"start": {"level": 2, "x": 2.0, "y": 4.4, "heading": 0.0}, "goal": {"level": 2, "x": 5.0, "y": 4.6, "heading": 0.0}}


def poll(client, job_id: str, *, until=FINISHED, timeout_s: float = 150.0) -> dict:
    """GET the job until its status is one of ``until``."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        job = client.get(f"/v1/trajectory-jobs/{job_id}").json()
        if job["status"] in until:
            return job
        time.sleep(0.2)
    raise AssertionError(f"job {job_id} still {job['status']} after {timeout_s} s")


def wait_for(predicate, timeout_s: float = 60.0):
    """Poll ``predicate()`` until it is truthy and return its value; AssertionError after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.02)
    raise AssertionError("condition not met in time")


def load(name: str) -> dict:
    """A scenario file as JSON."""
    return json.loads((SCENARIOS / name).read_text())


@pytest.fixture
def scenario_1() -> dict:
    return load("scenario-1.json")


@pytest.fixture
def building_1(scenario_1) -> dict:
    return {key: value for key, value in scenario_1.items() if key not in ("mission", "vehicle", "openness")}


@pytest.fixture
def mission_1(scenario_1) -> dict:
    return scenario_1["mission"]


@pytest.fixture
def settings(tmp_path) -> Settings:
    return Settings(db=tmp_path / "var" / "agv-planner.sqlite3", workers=2, retry_after_s=1)


@pytest.fixture
def client(settings):
    with TestClient(create_app(settings)) as test_client:
        yield test_client


@pytest.fixture(scope="session")
def postgres_server():
    """One real PostgreSQL server for the session (tests/service/postgres.py)."""
    from tests.service.postgres import started_server

    server = started_server()
    yield server
    server.stop()


@pytest.fixture
def postgres_url(postgres_server) -> str:
    """A fresh database on the session's PostgreSQL server."""
    return postgres_server.new_database()

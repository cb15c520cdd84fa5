"""Several real API servers on one PostgreSQL database: shared state, a crashed server's floors taken over, a clean stop."""

from __future__ import annotations

import time

import httpx
import psycopg

from service.server_process import ServerProcess
from tests.service.conftest import load, poll

LEASE = {"lease_s": "2"}


def floor_rows(url: str, job_id: str) -> list[tuple[str, int, bool]]:
    """Each floor's (status, attempts, has a result), read from the database itself."""
    with psycopg.connect(url) as connection:
        rows = connection.execute("SELECT status, attempts, result IS NOT NULL FROM job_floors WHERE job_id = %s ORDER BY idx", (job_id,))
        return [tuple(row) for row in rows.fetchall()]


def wait_until_running(client: httpx.Client, job_id: str, timeout_s: float = 60.0) -> None:
    deadline = time.monotonic() + timeout_s
    while client.get(f"/v1/trajectory-jobs/{job_id}").json()["status"] == "queued":
        assert time.monotonic() < deadline, "the job never started"
        time.sleep(0.05)


def server_solving_a_job(url: str, log_path) -> tuple[ServerProcess, str]:
    """A server on ``url`` that has started Scenario 1's three-floor job, and the job's id."""
    server = ServerProcess(db=url, workers=1, log_path=log_path, settings=LEASE).start()
    with httpx.Client(base_url=server.url, timeout=60) as client:
        assert client.put("/v1/buildings/scenario-1", json=load("scenario-1.json")).status_code == 201
        job_id = client.post("/v1/trajectory-jobs", json={"building_id": "scenario-1"}).json()["id"]
        wait_until_running(client, job_id)
    return server, job_id


def test_two_servers_share_buildings_and_jobs(postgres_url, tmp_path):
    with (
        ServerProcess(db=postgres_url, workers=1, log_path=tmp_path / "a.log", settings=LEASE) as a,
        ServerProcess(db=postgres_url, workers=1, log_path=tmp_path / "b.log", settings=LEASE) as b,
        httpx.Client(base_url=a.url, timeout=60) as to_a,
        httpx.Client(base_url=b.url, timeout=60) as to_b,
    ):
        assert to_a.put("/v1/buildings/scenario-1", json=load("scenario-1.json")).status_code == 201
        assert to_b.get("/v1/buildings/scenario-1").json()["id"] == "scenario-1"
        submitted = to_b.post("/v1/trajectory-jobs", json={"building_id": "scenario-1"}, headers={"Idempotency-Key": "shared"}).json()
        replay = to_a.post("/v1/trajectory-jobs", json={"building_id": "scenario-1"}, headers={"Idempotency-Key": "shared"})
        assert replay.json()["id"] == submitted["id"]  # the key holds across servers
        job = poll(to_a, submitted["id"])
        assert job["status"] == "succeeded", job
        assert floor_rows(postgres_url, job["id"]) == [("done", 1, True)] * 3  # each floor solved once, by one of them


def test_a_crashed_servers_floors_are_taken_over_and_recorded_once(postgres_url, tmp_path):
    crashed, job_id = server_solving_a_job(postgres_url, tmp_path / "a.log")
    crashed.kill()  # SIGKILL: its lease is neither renewed nor handed back
    assert ("running", 1, False) in floor_rows(postgres_url, job_id)
    with (
        ServerProcess(db=postgres_url, workers=1, log_path=tmp_path / "b.log", settings=LEASE) as survivor,
        httpx.Client(base_url=survivor.url, timeout=60) as to_b,
    ):
        started = time.monotonic()
        job = poll(to_b, job_id)
        assert job["status"] == "succeeded", job
        assert len(job["result"]["floors"]) == 3
    rows = floor_rows(postgres_url, job_id)
    assert all(status == "done" and has_result for status, _, has_result in rows)
    assert max(attempts for _, attempts, _ in rows) == 2  # the crashed server's floor, started again once
    assert time.monotonic() - started < 60


def test_a_stopped_server_hands_its_floors_back_uncharged(postgres_url, tmp_path):
    stopping, job_id = server_solving_a_job(postgres_url, tmp_path / "a.log")
    stopping.stop()  # SIGTERM: a clean stop
    assert all(status != "running" for status, _, _ in floor_rows(postgres_url, job_id))
    with (
        ServerProcess(db=postgres_url, workers=1, log_path=tmp_path / "b.log", settings=LEASE) as other,
        httpx.Client(base_url=other.url, timeout=60) as to_b,
    ):
        assert poll(to_b, job_id)["status"] == "succeeded"
    assert [attempts for _, attempts, _ in floor_rows(postgres_url, job_id)] == [1, 1, 1]  # the interrupted start not counted

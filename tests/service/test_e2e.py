"""End to end against a real ``agv-planner serve`` process on a loopback port, over httpx.

Also: a server killed with SIGKILL mid-job and restarted on the same database, a pool worker
killed during a solve, a Dask LocalCluster back-end, and 20 jobs submitted at once.
"""

from __future__ import annotations

import os
import signal
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import httpx
import numpy as np
import pytest

from planner_core import Pose, Scenario, StartPose, Trajectory, VehicleProfile, verify_trajectory
from planner_core.map.floor_map import inflation_radius_m, prepare_floor
from service.server_process import ServerProcess
from tests.service.conftest import SHORT_MISSION, load, poll


def verify_floors(building: Scenario, result: dict) -> None:
    """Replay every floor's trajectory with the planner_core verifier against the raw obstacles."""
    vehicle = VehicleProfile.model_validate(result["vehicle"])
    radius_m = inflation_radius_m(building.building(), vehicle)
    for floor in result["floors"]:
        assert floor["status"] == "optimal", floor.get("message")
        floor_map = prepare_floor(building.building().floor(floor["level"]), radius_m)
        verdict = verify_trajectory(
            Trajectory.model_validate(floor["trajectory"]),
            vehicle=vehicle,
            raw_parts=[np.asarray(part.vertices) for part in floor_map.raw_parts],
            bounds=floor_map.bounds,
            start=StartPose.model_validate(floor["from"]),
            goal=Pose.model_validate(floor["to"]),
        )
        assert verdict.passed, (floor["level"], verdict.problems)
        assert floor["j_star"] == pytest.approx(floor["trajectory"]["t"][-1])


@pytest.fixture
def server(tmp_path):
    with ServerProcess(db=tmp_path / "agv.sqlite3", workers=2) as process:
        yield process


def test_put_select_submit_poll_and_verify_every_floor(server):
    scenario = load("scenario-1.json")
    with httpx.Client(base_url=server.url, timeout=30) as client:
        assert client.put("/v1/buildings/scenario-1", json=scenario).status_code == 201
        selection = client.post("/v1/exit-selections", json={"building_id": "scenario-1"}).json()
        chosen = next(option for option in selection["options"] if option["case"] == selection["chosen"])
        response = client.post("/v1/trajectory-jobs", json={"building_id": "scenario-1"})
        assert response.status_code == 202
        assert client.get(response.headers["Location"]).json()["id"] == response.json()["id"]
        job = poll(client, response.json()["id"])
    assert job["status"] == "succeeded", job["error"]
    assert job["result"]["exits"] == chosen["exits"]
    assert job["result"]["backend"] == "process-pool"
    assert [floor["level"] for floor in job["result"]["floors"]] == [leg["level"] for leg in chosen["legs"]]
    verify_floors(Scenario.model_validate(scenario), job["result"])
    assert job["result"]["j_star_total"] == pytest.approx(sum(floor["j_star"] for floor in job["result"]["floors"]))


def test_sigkill_mid_job_and_restart_on_the_same_database(tmp_path):
    db = tmp_path / "agv.sqlite3"
    first = ServerProcess(db=db, workers=1).start()
    try:
        with httpx.Client(base_url=first.url, timeout=30) as client:
            job_id = client.post("/v1/trajectory-jobs", json={"building": load("scenario-1.json")}).json()["id"]
            poll(client, job_id, until=("running",), timeout_s=60)
        first.kill()
    finally:
        first.stop()
    with ServerProcess(db=db, workers=2) as second, httpx.Client(base_url=second.url, timeout=30) as client:
        assert client.get(f"/v1/trajectory-jobs/{job_id}").json()["status"] in ("queued", "running")
        job = poll(client, job_id)
    assert job["status"] == "succeeded" or (job["status"] == "failed" and job["error"]["type"].endswith("worker-lost")), job
    assert job["status"] == "succeeded", job["error"]
    assert job["progress"] == {"floors_done": 3, "floors_total": 3}


def test_pool_workers_exit_when_the_server_alone_is_killed(tmp_path):
    server = ServerProcess(db=tmp_path / "agv.sqlite3", workers=1).start()
    try:
        with httpx.Client(base_url=server.url, timeout=30) as client:
            job_id = client.post("/v1/trajectory-jobs", json={"building": load("scenario-1.json")}).json()["id"]
            poll(client, job_id, until=("running", "succeeded"), timeout_s=60)
        deadline = time.monotonic() + 30
        while not (workers := server.pool_worker_pids()) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert workers
        os.kill(server.process.pid, signal.SIGKILL)  # the server only, not its session: an OOM kill
        server.process.wait(timeout=30)

        def alive(pid: int) -> bool:
            try:
                return Path(f"/proc/{pid}/stat").read_text().split(") ")[1][0] != "Z"
            except (OSError, IndexError):
                return False

        deadline = time.monotonic() + 30
        while any(alive(pid) for pid in workers) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert not any(alive(pid) for pid in workers), "pool workers outlived their server"
    finally:
        server.stop()


def test_killing_a_pool_worker_mid_solve_does_not_lose_the_job(server):
    deadline = time.monotonic() + 60
    while server.log_path.read_text().count("warmed up") < server.workers:  # the workers hold the job's floors, not warm-ups
        assert time.monotonic() < deadline, "the pool never warmed up"
        time.sleep(0.05)
    with httpx.Client(base_url=server.url, timeout=30) as client:
        job_id = client.post("/v1/trajectory-jobs", json={"building": load("scenario-1.json")}).json()["id"]
        poll(client, job_id, until=("running",), timeout_s=60)
        deadline = time.monotonic() + 30
        while not server.pool_worker_pids() and time.monotonic() < deadline:
            time.sleep(0.02)
        victims = server.pool_worker_pids()
        assert victims, "no pool worker found"
        os.kill(victims[0], signal.SIGKILL)
        job = poll(client, job_id)
        assert job["status"] == "succeeded", job["error"]
        assert client.get("/healthz").json() == {"status": "ok"}
        again = client.post("/v1/trajectory-jobs", json={"building": load("scenario-1.json"), "mission": SHORT_MISSION}).json()
        assert poll(client, again["id"])["status"] == "succeeded"
    assert victims[0] not in server.pool_worker_pids()
    log = server.log_path.read_text()
    assert f"worker {victims[0]} died" in log
    assert f"of job {job_id} (attempt 1); re-queued" in log, "the killed worker held no floor of the job"


def test_dask_local_cluster_runs_a_job_end_to_end(tmp_path):
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None) as cluster:
        with (
            ServerProcess(db=tmp_path / "agv.sqlite3", dask_scheduler=cluster.scheduler_address) as server,
            httpx.Client(base_url=server.url, timeout=30) as client,
        ):
            scenario = load("scenario-1.json")
            job_id = client.post("/v1/trajectory-jobs", json={"building": scenario}).json()["id"]
            job = poll(client, job_id, timeout_s=180)
    assert job["status"] == "succeeded", job["error"]
    assert job["result"]["backend"] == "dask"
    verify_floors(Scenario.model_validate(scenario), job["result"])


def _submit_many(server, count: int, mission: dict | None) -> tuple[list[str], list[dict]]:
    body = {"building_id": "scenario-1", **({"mission": mission} if mission else {})}
    with httpx.Client(base_url=server.url, timeout=60) as client:
        client.put("/v1/buildings/scenario-1", json=load("scenario-1.json"))

        def submit(number: int) -> str:
            response = client.post("/v1/trajectory-jobs", json=body, headers={"Idempotency-Key": f"batch-{number}"})
            assert response.status_code == 202, response.text
            return response.json()["id"]

        with ThreadPoolExecutor(max_workers=count) as threads:
            ids = list(threads.map(submit, range(count)))
            retried = list(threads.map(submit, range(count)))
        assert retried == ids
        jobs = [poll(client, job_id, timeout_s=600) for job_id in ids]
        listed = client.get("/v1/trajectory-jobs", params={"limit": 100}).json()["items"]
    assert sorted(job["id"] for job in listed) == sorted(ids)
    return ids, jobs


def test_twenty_jobs_submitted_at_once_all_finish_none_lost_or_duplicated(server):
    ids, jobs = _submit_many(server, 20, SHORT_MISSION)
    assert len(set(ids)) == 20
    assert [job["status"] for job in jobs] == ["succeeded"] * 20
    assert all(job["progress"] == {"floors_done": 1, "floors_total": 1} for job in jobs)


@pytest.mark.slow
def test_twenty_scenario_1_jobs_at_once(server):
    ids, jobs = _submit_many(server, 20, None)
    assert len(set(ids)) == 20 and [job["status"] for job in jobs] == ["succeeded"] * 20


def test_a_real_server_refuses_an_oversized_body_and_keeps_serving(tmp_path, monkeypatch):
    monkeypatch.setenv("AGV_PLANNER_MAX_BODY_BYTES", "65536")
    building = {key: value for key, value in load("scenario-1.json").items() if key not in ("mission", "vehicle", "openness")}
    oversized = httpx.Request("PUT", "/", json={**building, "description": "x" * 100_000}).read()
    with ServerProcess(db=tmp_path / "agv.sqlite3", workers=1) as process, httpx.Client(base_url=process.url, timeout=30.0) as client:
        json_type = {"content-type": "application/json"}
        for content in (oversized, iter([oversized[:40_000], oversized[40_000:]])):  # announced, then chunked
            response = client.put("/v1/buildings/big", content=content, headers=json_type)
            assert response.status_code == 413 and response.headers["content-type"].startswith("application/problem+json")
            assert response.json()["type"] == "urn:agv-planner:problem:too-large"
            assert response.headers["connection"] == "close"  # the server stops reading the stream
        assert client.get("/v1/buildings/big").status_code == 404
        assert client.put("/v1/buildings/big", json=building).status_code == 201

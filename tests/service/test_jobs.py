"""Trajectory jobs over TestClient with the real planner: submit, poll, list, cancel, idempotency, errors."""

from __future__ import annotations

import base64
import copy
import time

import pytest

from service.jobs.service import legacy_request_hash
from service.models import TrajectoryJobRequest
from tests.service.conftest import load, poll
from tests.service.test_api import assert_problem


def job_body(building, mission, **extra):
    return {"building": building, "mission": mission, **extra}


def wait_finished(client, job_id, timeout_s=120.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        response = client.get(f"/v1/trajectory-jobs/{job_id}")
        assert response.status_code == 200
        job = response.json()
        if job["status"] in ("succeeded", "failed", "cancelled"):
            assert "Retry-After" not in response.headers
            return job
        assert int(response.headers["Retry-After"]) >= 0
        time.sleep(0.2)
    raise AssertionError(f"job {job_id} did not finish in {timeout_s} s")


def test_submitted_job_is_202_with_location_and_runs_to_a_result(client, building_1, mission_1):
    response = client.post("/v1/trajectory-jobs", json=job_body(building_1, mission_1))
    assert response.status_code == 202, response.text
    job = response.json()
    assert response.headers["Location"] == f"/v1/trajectory-jobs/{job['id']}"
    assert "Retry-After" in response.headers
    assert job["status"] in ("queued", "running")
    assert job["progress"]["floors_total"] == 3 and job["result"] is None and job["error"] is None
    finished = wait_finished(client, job["id"])
    assert finished["status"] == "succeeded", finished["error"]
    assert finished["progress"] == {"floors_done": 3, "floors_total": 3}
    assert finished["started_at"] and finished["finished_at"] >= finished["started_at"] >= finished["created_at"]
    result = finished["result"]
    assert result["backend"] == "process-pool" and result["method"] == "hierarchical"
    assert result["exits"] == ["exit-1", "exit-2"]
    assert [floor["level"] for floor in result["floors"]] == [3, 2, 1]
    for floor in result["floors"]:
        assert {
            "level",
            "from",
            "to",
            "status",
            "j_star",
            "cpu_time_s",
            "wall_time_s",
            "stages",
            "obstacles",
            "trajectory",
            "verification",
        } <= set(floor)
    assert_problem(client.post(f"/v1/trajectory-jobs/{job['id']}/cancel"), 409, "job-finished")


def test_a_job_with_a_floor_that_has_no_trajectory_fails_and_keeps_its_result(client, building_1, mission_1):
    """A vehicle too slow for the t_f cap: every floor is refused before a solve. The mission cannot be
    driven, so a fleet manager listing succeeded jobs must not see it there; the result says why."""
    response = client.post("/v1/trajectory-jobs", json=job_body(building_1, mission_1, vehicle={"v_max_m_s": 0.001}))
    assert response.status_code == 202, response.text
    finished = wait_finished(client, response.json()["id"])
    assert finished["status"] == "failed"
    error = finished["error"]
    assert error["type"] == "urn:agv-planner:problem:no-trajectory" and error["status"] == 422
    assert all(f"level {level} infeasible: the final time is capped" in error["detail"] for level in (3, 2, 1)), error["detail"]
    floors = finished["result"]["floors"]
    assert [floor["status"] for floor in floors] == ["infeasible"] * 3 and finished["result"]["j_star_total"] is None
    listed = client.get("/v1/trajectory-jobs", params={"status": "succeeded"}).json()["items"]
    assert finished["id"] not in [job["id"] for job in listed]


def test_explicit_exits_and_method_are_what_the_job_plans(client, building_1, mission_1):
    client.app.state.runner.stop()
    response = client.post("/v1/trajectory-jobs", json=job_body(building_1, mission_1, exits=["exit-2", "exit-2"], method="direct"))
    assert response.status_code == 202, response.text
    plan = client.app.state.store.get_job(response.json()["id"]).plan
    assert plan["exits"] == ["exit-2", "exit-2"] and plan["method"] == "direct"
    # Staying in exit-2 from level 3 to level 1 drives nothing on level 2.
    assert [task["level"] for task in plan["floor_tasks"]] == [3, 1]
    assert {task["method"] for task in plan["floor_tasks"]} == {"direct"}
    assert response.json()["progress"] == {"floors_done": 0, "floors_total": 2}


def test_a_job_chooses_its_exits_by_the_rule_and_weights_it_was_given(client):
    """Scenario 2 by length alone stays in exit-3 (the utopia choice leaves level 2 by exit-2); the weights were ignored."""
    client.app.state.runner.stop()
    scenario = load("scenario-2.json")
    building = {key: value for key, value in scenario.items() if key not in ("mission", "vehicle", "openness")}
    choices = set()
    for weights in ({"length": 1.0, "openness": 0.0}, {"length": 0.0, "openness": 1.0}):
        body = {"building": building, "mission": scenario["mission"], "rule": "weighted", "weights": weights}
        selection = client.post("/v1/exit-selections", json=body).json()
        expected = next(option["exits"] for option in selection["options"] if option["case"] == selection["chosen"])
        response = client.post("/v1/trajectory-jobs", json=body)
        assert response.status_code == 202, response.text
        assert client.app.state.store.get_job(response.json()["id"]).plan["exits"] == expected
        choices.add(tuple(expected))
    assert len(choices) == 2


@pytest.mark.parametrize(
    ("change", "location"),
    [
        # Each was a 202 and then a job failed with an internal 'solve-failed' (NaN or overflow inside the solve).
        (lambda body: body["mission"]["start"].update(heading=1e308), "body.mission.start.heading"),
        (lambda body: body["mission"]["goal"].update(heading=-1e308), "body.mission.goal.heading"),
        (lambda body: body.update(vehicle={"v_max_m_s": 1e308}), "body.vehicle.v_max_m_s"),
        (lambda body: body.update(vehicle={"a_max_m_s2": 1e308, "jerk_max_m_s3": 1e308}), "body.vehicle.a_max_m_s2"),
        (lambda body: body.update(vehicle={"v_max_m_s": 1e-300}), "body.vehicle.v_max_m_s"),
        # IPOPT's max_iter is a 32-bit int: 2^31 was refused by IPOPT, 2^40 wrapped round to an instant iteration-limit.
        (
            lambda body: body.update(solver={"stage1": {"tol": 1e-3, "max_iter": 2**31, "max_cpu_time_s": 5, "max_wall_time_s": 10}}),
            "body.solver.stage1.max_iter",
        ),
        (lambda body: body["mission"]["start"].update(phi=2.0), "body.mission.start.phi"),
        # Lax coercion: a boolean read as 1 interval, numbers as strings, "yes" as true.
        (lambda body: body.update(solver={"n_intervals": True}), "body.solver.n_intervals"),
        (lambda body: body.update(vehicle={"v_max_m_s": "1.2"}), "body.vehicle.v_max_m_s"),
        (lambda body: body["building"].update(obstacles_inflated="yes"), "body.building.obstacles_inflated"),
    ],
)
def test_numbers_beyond_any_vehicle_or_solver_are_refused_by_name(client, building_1, mission_1, change, location):
    body = job_body(building_1, copy.deepcopy(mission_1))
    change(body)
    problem = assert_problem(client.post("/v1/trajectory-jobs", json=body), 422, "validation-error")
    assert problem["errors"][0]["location"] == location
    assert client.get("/v1/trajectory-jobs").json()["items"] == []


def test_domain_errors_are_refused_before_queueing(client, building_1, mission_1):
    assert_problem(
        client.post("/v1/trajectory-jobs", json=job_body(building_1, mission_1, exits=["exit-9", "exit-2"])), 422, "no-feasible-plan"
    )
    mission = copy.deepcopy(mission_1)
    mission["goal"]["level"] = 7
    assert_problem(client.post("/v1/trajectory-jobs", json=job_body(building_1, mission)), 422, "invalid-mission")
    mission = copy.deepcopy(mission_1)
    mission["start"]["phi"] = 0.7  # beyond Table I's 33 deg (0.576 rad); it was queued, then infeasible
    body = assert_problem(client.post("/v1/trajectory-jobs", json=job_body(building_1, mission)), 422, "invalid-mission")
    assert body["subject"] == "start.phi" and "phi_max_rad" in body["detail"]
    body = assert_problem(
        client.post("/v1/trajectory-jobs", json=job_body(building_1, mission_1, method="fastest")), 422, "validation-error"
    )
    assert body["errors"][0]["location"] == "body.method"
    body = assert_problem(
        client.post("/v1/trajectory-jobs", json=job_body(building_1, mission_1, solver={"n_intervals": 1})), 422, "validation-error"
    )
    assert body["errors"][0]["location"] == "body.solver.n_intervals"
    assert_problem(client.post("/v1/trajectory-jobs", json={"building_id": "missing", "mission": mission_1}), 404, "building-not-found")
    assert client.get("/v1/trajectory-jobs").json()["items"] == []


def test_a_key_stored_under_the_earlier_hashing_rule_still_returns_its_job(client, building_1, mission_1):
    """Keys were hashed from the body as sent until the defaults were filled in: a retry across the upgrade was a 422."""
    client.app.state.runner.stop()
    body = job_body(building_1, mission_1)
    request = TrajectoryJobRequest.model_validate(body)
    store = client.app.state.store
    old, _ = store.create_job(
        job_id="old-job", request=body, plan={}, tasks=[], idempotency_key="order-19", body_hash=legacy_request_hash(request)
    )
    again = client.post("/v1/trajectory-jobs", json=body, headers={"Idempotency-Key": "order-19"})
    assert again.status_code == 202 and again.json()["id"] == "old-job", again.text
    other = client.post("/v1/trajectory-jobs", json={**body, "method": "direct"}, headers={"Idempotency-Key": "order-19"})
    assert_problem(other, 422, "idempotency-key-reused")


def test_idempotency_key_treats_an_explicit_default_as_the_same_body(client, building_1, mission_1):
    client.app.state.runner.stop()
    body = job_body(building_1, mission_1)
    body.pop("method", None)
    first = client.post("/v1/trajectory-jobs", json=body, headers={"Idempotency-Key": "order-18"})
    again = client.post("/v1/trajectory-jobs", json={**body, "method": "hierarchical"}, headers={"Idempotency-Key": "order-18"})
    assert first.status_code == again.status_code == 202, again.text
    assert again.json()["id"] == first.json()["id"]
    with_solver = client.post("/v1/trajectory-jobs", json={**body, "solver": {}}, headers={"Idempotency-Key": "order-18"})
    assert with_solver.status_code == 202 and with_solver.json()["id"] == first.json()["id"], with_solver.text
    assert len(client.get("/v1/trajectory-jobs").json()["items"]) == 1


def test_idempotency_key_returns_the_same_job_and_refuses_another_body(client, building_1, mission_1):
    client.app.state.runner.stop()
    body = job_body(building_1, mission_1)
    first = client.post("/v1/trajectory-jobs", json=body, headers={"Idempotency-Key": "order-17"})
    again = client.post("/v1/trajectory-jobs", json=dict(reversed(list(body.items()))), headers={"Idempotency-Key": "order-17"})
    assert first.status_code == again.status_code == 202
    assert first.json()["id"] == again.json()["id"]
    assert again.headers["Location"] == first.headers["Location"]
    other = client.post(
        "/v1/trajectory-jobs", json=job_body(building_1, mission_1, method="direct"), headers={"Idempotency-Key": "order-17"}
    )
    problem = assert_problem(other, 422, "idempotency-key-reused")
    assert problem["job_id"] == first.json()["id"]
    assert len(client.get("/v1/trajectory-jobs").json()["items"]) == 1
    # An empty key was stored as a real one, shared by every caller who sent the header empty.
    empty = assert_problem(client.post("/v1/trajectory-jobs", json=body, headers={"Idempotency-Key": ""}), 422, "validation-error")
    assert empty["errors"][0]["location"] == "header.idempotency-key"
    assert len(client.get("/v1/trajectory-jobs").json()["items"]) == 1


def test_cancel_stops_floors_that_have_not_started(client, building_1, mission_1):
    client.app.state.runner.stop()  # hold dispatching so the job is surely queued when cancelled
    job = client.post("/v1/trajectory-jobs", json=job_body(building_1, mission_1)).json()
    cancelled = client.post(f"/v1/trajectory-jobs/{job['id']}/cancel")
    assert cancelled.status_code == 200
    assert cancelled.json()["status"] == "cancelled" and cancelled.json()["result"] is None
    assert client.app.state.store.floor_statuses(job["id"]) == [("cancelled", 0)] * 3
    assert client.post(f"/v1/trajectory-jobs/{job['id']}/cancel").json()["status"] == "cancelled"
    assert_problem(client.post("/v1/trajectory-jobs/no-such-job/cancel"), 404, "job-not-found")


def test_cancel_of_a_running_job_discards_running_floors_and_skips_the_rest(client, building_1, mission_1):
    job = client.post("/v1/trajectory-jobs", json=job_body(building_1, mission_1)).json()
    deadline = time.monotonic() + 60
    while client.get(f"/v1/trajectory-jobs/{job['id']}").json()["status"] != "running" and time.monotonic() < deadline:
        time.sleep(0.05)
    response = client.post(f"/v1/trajectory-jobs/{job['id']}/cancel")
    assert response.status_code == 200 and response.json()["status"] == "cancelled"
    assert "Retry-After" not in response.headers
    finished = wait_finished(client, job["id"])
    assert finished["status"] == "cancelled" and finished["result"] is None
    # Two workers: floors 0 and 1 were handed out, floor 2 never starts.
    assert client.app.state.store.floor_statuses(job["id"])[-1] == ("cancelled", 0)
    time.sleep(0.5)
    assert client.get(f"/v1/trajectory-jobs/{job['id']}").json()["status"] == "cancelled"


def test_job_list_filters_by_status_and_pages_with_a_cursor(client, building_1, mission_1):
    client.app.state.runner.stop()
    ids = [client.post("/v1/trajectory-jobs", json=job_body(building_1, mission_1)).json()["id"] for _ in range(3)]
    client.post(f"/v1/trajectory-jobs/{ids[1]}/cancel")
    page = client.get("/v1/trajectory-jobs", params={"limit": 2}).json()
    assert [job["id"] for job in page["items"]] == [ids[2], ids[1]]
    rest = client.get("/v1/trajectory-jobs", params={"limit": 2, "cursor": page["next_cursor"]}).json()
    assert [job["id"] for job in rest["items"]] == [ids[0]] and rest["next_cursor"] is None
    assert [job["id"] for job in client.get("/v1/trajectory-jobs", params={"status": "cancelled"}).json()["items"]] == [ids[1]]
    assert [job["id"] for job in client.get("/v1/trajectory-jobs", params={"status": "queued"}).json()["items"]] == [ids[2], ids[0]]
    assert_problem(client.get("/v1/trajectory-jobs", params={"status": "done"}), 422, "validation-error")
    assert_problem(client.get("/v1/trajectory-jobs", params={"cursor": "garbage!"}), 422, "validation-error")
    # Well-formed base64 of texts this service never hands out: 27 digits reached SQLite (a 500), '-1' and ' 1' were read.
    for text in ("seq:99999999999999999999999999", "seq:-999999999999999999999", "seq:-1", "seq: 1", "seq:1_000", "seq:007", "page:3"):
        cursor = base64.urlsafe_b64encode(text.encode()).decode().rstrip("=")
        body = assert_problem(client.get("/v1/trajectory-jobs", params={"cursor": cursor}), 422, "validation-error")
        assert body["errors"][0]["location"] == "query.cursor"
    assert_problem(client.get("/v1/trajectory-jobs", params={"limit": 0}), 422, "validation-error")
    assert_problem(client.get("/v1/trajectory-jobs/unknown"), 404, "job-not-found")


def test_a_crash_loop_fails_no_job(settings, building_1, mission_1):
    """Each start-up used to charge the jobs left running an attempt: 15 server kills failed 5 of 40 jobs."""
    from fastapi.testclient import TestClient

    from service.app import create_app

    with TestClient(create_app(settings)) as client:
        client.app.state.runner.stop()
        job_id = client.post("/v1/trajectory-jobs", json=job_body(building_1, mission_1)).json()["id"]
        store = client.app.state.store
        for _ in range(5):  # five crashes, each while the floor ran
            assert store.claim_next_floor() is not None
            store.recover()
    with TestClient(create_app(settings)) as client:
        job = poll(client, job_id)
        assert job["status"] == "succeeded", job["error"]
        assert max(attempts for _, attempts in client.app.state.store.floor_statuses(job_id)) == 1


def test_a_second_server_on_the_same_database_refuses_to_start_and_leaves_the_running_job_alone(client, settings, building_1, mission_1):
    """It used to re-queue the first server's running jobs at start-up (and again when it stopped)."""
    from fastapi.testclient import TestClient

    from service.app import create_app
    from service.store import DatabaseInUse

    client.app.state.runner.stop()
    job_id = client.post("/v1/trajectory-jobs", json=job_body(building_1, mission_1)).json()["id"]
    store = client.app.state.store
    claim = store.claim_next_floor()
    assert claim is not None and store.get_job(job_id).status == "running"
    with pytest.raises(DatabaseInUse, match="one server per database"):
        with TestClient(create_app(settings)):
            pass
    assert store.get_job(job_id).status == "running" and store.get_job(job_id).attempts == 1


def test_a_symlink_to_the_database_meets_the_same_lock(tmp_path):
    """The lock is on the file, not its path: a second server through a link to it refuses to start."""
    from service.store import DatabaseInUse, owned_database

    database = tmp_path / "real" / "agv.sqlite3"
    link = tmp_path / "link.sqlite3"
    with owned_database(database):
        link.symlink_to(database)
        with pytest.raises(DatabaseInUse):
            with owned_database(link):
                pass
    with owned_database(link):  # released with the first owner
        pass

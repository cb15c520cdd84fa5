"""Server-side limits and access: solver caps (422), the queue limit (429), API keys (401), idempotency keys per caller."""

from __future__ import annotations

import time

import pytest
from fastapi.testclient import TestClient

from service.app import create_app
from service.settings import Settings
from service.store import QueueFull, SqliteStore
from tests.service.conftest import SHORT_MISSION, poll
from tests.service.test_api import assert_problem

HOSTILE_SOLVER = {
    "n_intervals": 400,
    "auto_intervals": False,
    "stage2": {"tol": 1e-300, "max_iter": 1_000_000, "max_cpu_time_s": 1e9, "max_wall_time_s": 1e9},
}


def app_client(tmp_path, **overrides) -> TestClient:
    return TestClient(create_app(Settings(db=tmp_path / "agv.sqlite3", workers=1, **overrides)))


def test_solver_limits_beyond_the_servers_caps_are_refused_naming_each_field(client, building_1):
    response = client.post("/v1/trajectory-jobs", json={"building": building_1, "mission": SHORT_MISSION, "solver": HOSTILE_SOLVER})
    body = assert_problem(response, 422, "limit-exceeded")
    assert {entry["location"] for entry in body["errors"]} == {
        "body.solver.n_intervals",
        "body.solver.stage2.tol",
        "body.solver.stage2.max_iter",
        "body.solver.stage2.max_cpu_time_s",
        "body.solver.stage2.max_wall_time_s",
    }
    assert "AGV_PLANNER_MAX_STAGE_CPU_TIME_S" in body["detail"] and "AGV_PLANNER_MIN_STAGE_TOL" in body["detail"]
    assert client.get("/v1/trajectory-jobs").json()["items"] == []  # nothing was queued


def test_caps_follow_the_settings_and_only_fields_a_request_sets(tmp_path, building_1):
    with app_client(tmp_path, max_stage_cpu_time_s=2.0) as client:
        tight = {
            "building": building_1,
            "mission": SHORT_MISSION,
            "solver": {"stage2": {"tol": 1e-6, "max_iter": 100, "max_cpu_time_s": 3.0, "max_wall_time_s": 5.0}},
        }
        body = assert_problem(client.post("/v1/trajectory-jobs", json=tight), 422, "limit-exceeded")
        assert [entry["location"] for entry in body["errors"]] == ["body.solver.stage2.max_cpu_time_s"]
        # Defaults beyond a lowered cap (stage 2's 10 s) are the planner's, not the request's: accepted.
        accepted = client.post("/v1/trajectory-jobs", json={"building": building_1, "mission": SHORT_MISSION, "solver": {"m_points": 20}})
        assert accepted.status_code == 202, accepted.text


def test_the_store_counts_the_queue_in_the_insert(tmp_path):
    store = SqliteStore(tmp_path / "agv.sqlite3")
    store.create_job(job_id="a", request={}, plan={}, tasks=[{}], max_unfinished_jobs=1)
    with pytest.raises(QueueFull, match="limit is 1"):
        store.create_job(job_id="b", request={}, plan={}, tasks=[{}], max_unfinished_jobs=1)
    store.create_job(job_id="c", request={}, plan={}, tasks=[{}], max_unfinished_jobs=2)
    assert store.get_job("b") is None and store.get_job("c") is not None
    store.close()


def test_a_full_queue_answers_429_with_retry_after_and_replays_still_answer(tmp_path, building_1, mission_1):
    slow = {"building": building_1, "mission": mission_1, "solver": {"n_intervals": 200, "auto_intervals": False}}
    with app_client(tmp_path, max_queued_jobs=1, queue_full_retry_after_s=7) as client:
        first = client.post("/v1/trajectory-jobs", json=slow, headers={"Idempotency-Key": "first"})
        assert first.status_code == 202, first.text
        second = client.post("/v1/trajectory-jobs", json={"building": building_1, "mission": SHORT_MISSION})
        assert client.get(f"/v1/trajectory-jobs/{first.json()['id']}").json()["status"] in ("queued", "running")
        body = assert_problem(second, 429, "queue-full")
        assert second.headers["retry-after"] == "7" and "AGV_PLANNER_MAX_QUEUED_JOBS" in body["detail"]
        replay = client.post("/v1/trajectory-jobs", json=slow, headers={"Idempotency-Key": "first"})
        assert replay.status_code == 202 and replay.json()["id"] == first.json()["id"]
        poll(client, first.json()["id"])
        assert client.post("/v1/trajectory-jobs", json={"building": building_1, "mission": SHORT_MISSION}).status_code == 202


def test_with_api_keys_every_v1_route_needs_one(tmp_path, building_1):
    with app_client(tmp_path, api_keys="alpha-key, beta-key") as client:
        refused = client.get("/v1/buildings")
        assert_problem(refused, 401, "unauthorized")
        assert refused.headers["www-authenticate"] == 'Bearer realm="agv-planner"'
        assert_problem(client.get("/v1/buildings", headers={"Authorization": "Bearer wrong"}), 401, "unauthorized")
        assert_problem(client.get("/v1/buildings", headers={"Authorization": "Basic YWxwaGEta2V5"}), 401, "unauthorized")
        alpha, beta = ({"Authorization": f"Bearer {key}"} for key in ("alpha-key", "beta-key"))
        assert client.put("/v1/buildings/b1", json=building_1, headers=alpha).status_code == 201
        assert_problem(client.delete("/v1/buildings/b1"), 401, "unauthorized")
        assert client.get("/v1/buildings/b1", headers=beta).status_code == 200  # still there; either key reads it
        for open_path in ("/healthz", "/docs", "/redoc", "/openapi.json", "/"):
            assert client.get(open_path).status_code == 200, open_path
        document = client.get("/openapi.json").json()
        assert document["components"]["securitySchemes"]["apiKey"] == {
            "type": "http",
            "scheme": "bearer",
            "description": document["components"]["securitySchemes"]["apiKey"]["description"],
        }
        assert document["paths"]["/v1/buildings"]["get"]["security"] == [{"apiKey": []}]
        assert "401" in document["paths"]["/v1/trajectory-jobs"]["post"]["responses"]
        assert "security" not in document["paths"]["/healthz"]["get"]


def test_without_keys_the_document_makes_the_key_optional(client):
    document = client.get("/openapi.json").json()
    assert document["paths"]["/v1/buildings"]["get"]["security"] == [{"apiKey": []}, {}]  # as the server answers: open
    assert client.get("/v1/buildings").status_code == 200


def test_idempotency_keys_are_each_callers_own(tmp_path, building_1):
    with app_client(tmp_path, api_keys="alpha-key,beta-key") as client:
        alpha = {"Authorization": "Bearer alpha-key", "Idempotency-Key": "nightly"}
        beta = {"Authorization": "Bearer beta-key", "Idempotency-Key": "nightly"}
        body = {"building": building_1, "mission": SHORT_MISSION}
        mine = client.post("/v1/trajectory-jobs", json=body, headers=alpha).json()
        other = client.post("/v1/trajectory-jobs", json={**body, "method": "direct"}, headers=beta)
        assert other.status_code == 202 and other.json()["id"] != mine["id"]  # beta's key, beta's job: no conflict, no leak
        conflict = assert_problem(
            client.post("/v1/trajectory-jobs", json={**body, "method": "direct"}, headers=alpha), 422, "idempotency-key-reused"
        )
        assert conflict["job_id"] == mine["id"] and conflict["subject"] == "nightly"


def test_idempotency_keys_expire(tmp_path, building_1):
    with app_client(tmp_path, idempotency_ttl_s=1) as client:
        body = {"building": building_1, "mission": SHORT_MISSION}
        first = client.post("/v1/trajectory-jobs", json=body, headers={"Idempotency-Key": "k"}).json()
        assert client.post("/v1/trajectory-jobs", json=body, headers={"Idempotency-Key": "k"}).json()["id"] == first["id"]
        time.sleep(1.1)
        later = client.post("/v1/trajectory-jobs", json={**body, "method": "direct"}, headers={"Idempotency-Key": "k"})
        assert later.status_code == 202 and later.json()["id"] != first["id"]  # expired: bound anew, not a conflict


@pytest.mark.parametrize("backend", ["sqlite", "postgres"])
def test_finished_jobs_are_deleted_after_their_retention(backend, tmp_path, request):
    from service.store import utc_ago
    from service.store.postgres import PostgresStore

    store = (
        SqliteStore(tmp_path / "agv.sqlite3") if backend == "sqlite" else PostgresStore(request.getfixturevalue("postgres_url"), owner="a")
    )
    store.create_job(job_id="done", request={}, plan={}, tasks=[{}], idempotency_key="k", body_hash="h")
    store.create_job(job_id="open", request={}, plan={}, tasks=[{}])
    store.succeed_job("done", {"ok": True})
    assert store.delete_finished_jobs(utc_ago(3600)) == 0  # finished just now: within any retention
    assert store.delete_finished_jobs(utc_ago(-1)) == 1
    assert store.get_job("done") is None and store.get_job("open") is not None
    assert store.find_idempotent_job("k", "other") is None  # its key went with it
    store.close()


def test_the_runner_applies_the_retention(tmp_path, building_1):
    with app_client(tmp_path, job_retention_s=1) as client:
        job = client.post("/v1/trajectory-jobs", json={"building": building_1, "mission": SHORT_MISSION}).json()
        assert poll(client, job["id"])["status"] == "succeeded"
        deadline = time.monotonic() + 30
        while client.get(f"/v1/trajectory-jobs/{job['id']}").status_code == 200:
            assert time.monotonic() < deadline, "the finished job outlived its retention"
            time.sleep(0.2)
        assert_problem(client.get(f"/v1/trajectory-jobs/{job['id']}"), 404, "job-not-found")


def test_levels_connectors_and_obstacles_per_floor_are_bounded(client, building_1):
    from planner_core.map.building import MAX_LEVELS, MAX_OBSTACLES

    floor = building_1["floors"][0]
    tall = {**building_1, "floors": [{**floor, "level": level} for level in range(MAX_LEVELS + 1)], "connectors": []}
    body = assert_problem(client.put("/v1/buildings/tall", json=tall), 422, "validation-error")
    assert body["errors"][0]["location"] == "body.floors" and str(MAX_LEVELS) in body["errors"][0]["message"]
    crowded_floor = {
        **floor,
        "obstacles": [{"id": f"o{i}", "polygon": [[0.1, 0.1], [0.2, 0.1], [0.15, 0.2]]} for i in range(MAX_OBSTACLES + 1)],
    }
    crowded = {**building_1, "floors": [crowded_floor, *building_1["floors"][1:]]}
    body = assert_problem(client.put("/v1/buildings/crowded", json=crowded), 422, "validation-error")
    assert body["errors"][0]["location"] == "body.floors[0].obstacles"

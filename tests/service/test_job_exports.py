"""A succeeded job's timeline and VDA 5050 order over HTTP; problems for unknown and unfinished jobs."""

from __future__ import annotations

import json
from pathlib import Path

import jsonschema
import pytest

from service.cli import main
from tests.service.conftest import poll
from tests.service.test_api import assert_problem

ROOT = Path(__file__).resolve().parents[2]
SCHEMA = json.loads((ROOT / "tests" / "data" / "vda5050" / "order-2.1.0.schema").read_text())


@pytest.fixture
def timed_building(building_1) -> dict:
    """Scenario 1 with lift timings: exit-1 waits 10 s, doors 4 s, 3 s a level."""
    for connector in building_1["connectors"]:
        connector["timing"] = {"door_s": 4.0, "per_level_s": 3.0, "wait_s": 10.0}
    return building_1


@pytest.fixture
def finished_job(client, timed_building, mission_1) -> dict:
    submitted = client.post("/v1/trajectory-jobs", json={"building": timed_building, "mission": mission_1})
    assert submitted.status_code == 202, submitted.text
    job = poll(client, submitted.json()["id"])
    assert job["status"] == "succeeded", job
    return job


def test_the_timeline_adds_drives_and_rides(client, finished_job):
    response = client.get(f"/v1/trajectory-jobs/{finished_job['id']}/timeline")
    assert response.status_code == 200, response.text
    body = response.json()
    floors = finished_job["result"]["floors"]
    assert [e["kind"] for e in body["events"]] == ["drive", "ride", "drive", "ride", "drive"]
    assert [e["level"] for e in body["events"] if e["kind"] == "drive"] == [f["level"] for f in floors]
    assert [e["connector"] for e in body["events"] if e["kind"] == "ride"] == finished_job["result"]["exits"]
    for before, after in zip(body["events"], body["events"][1:]):
        assert after["start_s"] == pytest.approx(before["end_s"])
    expected_s = sum(f["j_star"] for f in floors) + 2 * (10.0 + 2 * 4.0 + 3.0)
    assert body["mission_time_s"] == pytest.approx(expected_s) == finished_job["result"]["mission_time_s"]


def test_the_order_validates_and_names_each_floors_map(client, finished_job):
    response = client.get(f"/v1/trajectory-jobs/{finished_job['id']}/vda5050-order?manufacturer=acme&serial_number=agv-7&header_id=5")
    assert response.status_code == 200, response.text
    order = response.json()
    jsonschema.validate(order, SCHEMA)
    assert (order["orderId"], order["manufacturer"], order["serialNumber"], order["headerId"]) == (finished_job["id"], "acme", "agv-7", 5)
    assert [n["nodePosition"]["mapId"] for n in order["nodes"] if n["nodeId"].endswith("-start")] == ["L3", "L2", "L1"]
    defaults = client.get(f"/v1/trajectory-jobs/{finished_job['id']}/vda5050-order").json()
    assert (defaults["manufacturer"], defaults["serialNumber"]) == ("agv-planner", "agv-1")


def test_unknown_and_unfinished_jobs_are_problems(client, building_1, mission_1):
    assert_problem(client.get("/v1/trajectory-jobs/nope/timeline"), 404, "job-not-found")
    assert_problem(client.get("/v1/trajectory-jobs/nope/vda5050-order"), 404, "job-not-found")
    # A vehicle too slow for the t_f cap: every floor is refused, the job fails (deterministically, unlike a cancel race).
    body = {"building": building_1, "mission": mission_1, "vehicle": {"v_max_m_s": 0.001}}
    submitted = client.post("/v1/trajectory-jobs", json=body).json()
    assert poll(client, submitted["id"])["status"] == "failed"
    for what in ("timeline", "vda5050-order"):
        body = assert_problem(client.get(f"/v1/trajectory-jobs/{submitted['id']}/{what}"), 409, "job-not-succeeded")
        assert "is failed" in body["detail"]
    body = assert_problem(client.get(f"/v1/trajectory-jobs/{submitted['id']}/vda5050-order?header_id=-1"), 422, "validation-error")
    assert body["errors"][0]["location"] == "query.header_id"


def test_export_writes_an_order_from_a_plan_file(tmp_path, capsys):
    result_path = tmp_path / "plan.json"
    assert main(["plan", str(ROOT / "scenarios" / "hospital-upward.json"), "--out", str(result_path)]) == 0
    capsys.readouterr()
    order_path = tmp_path / "order.json"
    building = ROOT / "scenarios" / "hospital-upward.json"
    assert main(["export", "vda5050", str(result_path), "--building", str(building), "--order-id", "o-9", "--out", str(order_path)]) == 0
    order = json.loads(order_path.read_text())
    jsonschema.validate(order, SCHEMA)
    names = {f["level"]: f.get("name") or f"level-{f['level']}" for f in json.loads(building.read_text())["floors"]}
    assert order["orderId"] == "o-9" and order["nodes"][0]["nodePosition"]["mapId"] == names[1]
    assert main(["export", "vda5050", str(tmp_path / "missing.json")]) == 2

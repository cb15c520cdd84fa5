"""The HTTP contract over TestClient: buildings, exit selection, health, docs and every error path."""

from __future__ import annotations

import copy
import json
import math

import pytest
from fastapi.testclient import TestClient

from planner_core.vehicle import VehicleProfile
from service.app import create_app
from service.settings import Settings
from tests.service.conftest import load

PROBLEM = "application/problem+json"


def assert_problem(response, status, type_suffix):
    assert response.status_code == status, response.text
    assert response.headers["content-type"].startswith(PROBLEM)
    body = response.json()
    assert body["status"] == status
    assert body["type"] == f"urn:agv-planner:problem:{type_suffix}"
    assert body["title"] and body["detail"]
    return body


def test_health(client):
    assert client.head("/healthz").status_code == 200  # it was 405
    response = client.get("/healthz")
    assert response.status_code == 200 and response.json() == {"status": "ok"}


def test_docs_page_and_openapi_are_served(client):
    assert client.get("/docs").status_code == 200
    paths = client.get("/openapi.json").json()["paths"]
    assert {
        "/v1/buildings/{building_id}",
        "/v1/buildings",
        "/v1/exit-selections",
        "/v1/trajectory-jobs",
        "/v1/trajectory-jobs/{job_id}",
        "/v1/trajectory-jobs/{job_id}/cancel",
        "/healthz",
    } <= set(paths)


def test_openapi_examples_come_from_scenario_1(client, scenario_1):
    spec = client.get("/openapi.json").json()
    put_examples = spec["paths"]["/v1/buildings/{building_id}"]["put"]["requestBody"]["content"]["application/json"]["examples"]
    assert put_examples["scenario-1"]["value"] == scenario_1
    job_examples = spec["paths"]["/v1/trajectory-jobs"]["post"]["requestBody"]["content"]["application/json"]["examples"]
    assert job_examples["stored-building"]["value"]["mission"] == scenario_1["mission"]


def _matches_one_of_entry(body: dict, entry: dict) -> bool:
    """The two keywords the request schemas' oneOf entries use: ``required``, and a property that is ``not`` null."""
    return all(name in body for name in entry["required"]) and all(
        body.get(name) is not None for name, rule in entry["properties"].items() if rule == {"not": {"type": "null"}}
    )


@pytest.mark.parametrize("schema_name", ["ExitSelectionRequest", "TrajectoryJobRequest"])
def test_the_openapi_document_says_which_of_building_and_building_id_to_give(client, building_1, mission_1, schema_name):
    """Exactly one, not null: the document and the server agree on all four combinations (the schema allowed both)."""
    one_of = client.get("/openapi.json").json()["components"]["schemas"][schema_name]["oneOf"]
    client.put("/v1/buildings/b1", json=building_1)
    combinations = [
        {"building": building_1, "building_id": "b1"},
        {"building": building_1, "building_id": None},
        {"building": None, "building_id": "b1"},
        {},
    ]
    for combination in combinations:
        body = (
            {**combination, "mission": mission_1, "exits": ["exit-1", "exit-2"]}
            if schema_name == "TrajectoryJobRequest"
            else {**combination, "mission": mission_1}
        )
        schema_valid = sum(_matches_one_of_entry(body, entry) for entry in one_of) == 1
        path = "/v1/trajectory-jobs" if schema_name == "TrajectoryJobRequest" else "/v1/exit-selections"
        response = client.post(path, json=body)
        refused = response.status_code == 422 and any(error["location"] == "body" for error in response.json().get("errors", []))
        assert schema_valid != refused, (combination.keys(), response.status_code, response.text[:300])


def test_building_put_get_list_delete(client, scenario_1):
    created = client.put("/v1/buildings/scenario-1", json=scenario_1)
    assert created.status_code == 201
    assert created.json()["levels"] == [1, 2, 3]
    assert client.put("/v1/buildings/scenario-1", json=scenario_1).status_code == 200
    stored = client.get("/v1/buildings/scenario-1").json()
    assert stored["building"]["floors"][0]["obstacles"][0]["id"] == scenario_1["floors"][0]["obstacles"][0]["id"]
    assert stored["building"]["mission"]["start"]["level"] == scenario_1["mission"]["start"]["level"]
    client.put("/v1/buildings/another", json=scenario_1)
    listing = client.get("/v1/buildings", params={"limit": 1}).json()
    assert [item["id"] for item in listing["items"]] == ["another"] and listing["items"][0]["building"] is None
    second = client.get("/v1/buildings", params={"limit": 1, "cursor": listing["next_cursor"]}).json()
    assert [item["id"] for item in second["items"]] == ["scenario-1"] and second["next_cursor"] is None
    for cursor in ("!!!", "AAAA", "Li4vZXRj"):  # junk, a NUL byte, '../etc': each listed every building
        body = assert_problem(client.get("/v1/buildings", params={"cursor": cursor}), 422, "validation-error")
        assert body["errors"][0]["location"] == "query.cursor"
    assert client.delete("/v1/buildings/scenario-1").status_code == 204
    assert_problem(client.get("/v1/buildings/scenario-1"), 404, "building-not-found")
    assert_problem(client.delete("/v1/buildings/scenario-1"), 404, "building-not-found")


@pytest.mark.parametrize("field", ["level", "inside-an-obstacle"])
def test_a_building_whose_default_mission_cannot_be_served_is_refused_naming_the_mission(client, scenario_1, field):
    scenario = copy.deepcopy(scenario_1)
    start = scenario["mission"]["start"]
    if field == "level":
        start["level"] = 9
    else:
        floor = next(floor for floor in scenario["floors"] if floor["level"] == start["level"])
        x_min, y_min, x_max, y_max = floor["obstacles"][0]["rect"]
        start.update(x=(x_min + x_max) / 2, y=(y_min + y_max) / 2)
    body = assert_problem(client.put("/v1/buildings/bad-mission", json=scenario), 422, "invalid-mission")
    assert body["subject"] == "mission.start"
    assert "default mission" in body["detail"]
    assert client.get("/v1/buildings/bad-mission").status_code == 404


def test_a_default_mission_only_some_vehicles_can_start_is_stored(client, scenario_1):
    """0.25 m from a wall: too close for the default vehicle's 0.335 m half-diagonal, not for a request's smaller one (review)."""
    scenario = copy.deepcopy(scenario_1)
    scenario["mission"]["start"].update(x=0.25, y=1.0)
    assert client.put("/v1/buildings/near-wall", json=scenario).status_code == 201
    small = {"wheelbase_m": 0.2, "front_overhang_m": 0.05, "rear_overhang_m": 0.05, "width_m": 0.2}
    assert client.post("/v1/exit-selections", json={"building_id": "near-wall", "vehicle": small}).status_code == 200
    refused = assert_problem(client.post("/v1/exit-selections", json={"building_id": "near-wall"}), 422, "invalid-mission")
    assert refused["subject"] == "start" and "half-diagonal" in refused["detail"]


def test_invalid_building_lists_each_field_with_its_location(client, building_1):
    building = copy.deepcopy(building_1)
    building["floors"][0]["bounds"]["x_max"] = "wide"
    building["floors"][1]["obstacles"][0]["colour"] = "red"
    body = assert_problem(client.put("/v1/buildings/bad", json=building), 422, "validation-error")
    entries = {error["location"]: error["message"] for error in body["errors"]}
    assert "body.floors[0].bounds.x_max" in entries and "level 3" in entries["body.floors[0].bounds.x_max"]
    assert "body.floors[1].obstacles[0].colour" in entries


@pytest.mark.parametrize(
    ("change", "location", "named"),
    [
        # Each was located at the enclosing object (``body.floors[1]``, ``body``); the message still names it.
        (lambda b: b["floors"][1]["bounds"].update(x_max=-1.0), "body.floors[1].bounds.x_max", "level 2"),
        (lambda b: b["floors"][1]["bounds"].update(y_max=1e11), "body.floors[1].bounds.y_max", "level 2"),
        (lambda b: b["floors"][1]["obstacles"][0].update(rect=[5.0, 5.0, 4.0, 4.0]), "body.floors[1].obstacles[0].rect", "corridor-wall"),
        (
            lambda b: b["floors"][1]["obstacles"][0].update(rect=[500.0, 500.0, 501.0, 501.0]),
            "body.floors[1].obstacles[0]",
            "corridor-wall",
        ),
        (lambda b: b["floors"][1]["obstacles"][1].update(id="corridor-wall"), "body.floors[1].obstacles[1].id", "corridor-wall"),
        (lambda b: b["floors"][1].update(level=3), "body.floors[1].level", "level 3"),
        (lambda b: b["connectors"][1].update(id="exit-1"), "body.connectors[1].id", "exit-1"),
        (lambda b: b["connectors"][0]["stops"][0].update(level=9), "body.connectors[0].stops[0].level", "exit-1"),
        (lambda b: b["connectors"][0]["stops"][1].update(level=3), "body.connectors[0].stops[1].level", "exit-1"),
        (lambda b: b["connectors"][0]["stops"][0].update(x=100.0), "body.connectors[0].stops[0]", "exit-1"),
        (lambda b: b["connectors"][0]["stops"][0].update(heading=1e5), "body.connectors[0].stops[0].heading", "exit-1"),
    ],
)
def test_building_rule_violations_are_located_at_the_field(client, building_1, change, location, named):
    building = copy.deepcopy(building_1)
    change(building)
    body = assert_problem(client.put("/v1/buildings/bad", json=building), 422, "validation-error")
    assert body["errors"][0]["location"] == location  # a renumbered floor also strands the stops on its old level
    assert named in body["errors"][0]["message"] and body["detail"].startswith(location + ": ")
    assert_problem(client.get("/v1/buildings/bad"), 404, "building-not-found")


def test_a_problem_lists_at_most_a_hundred_invalid_fields(client, building_1):
    building = copy.deepcopy(building_1)
    building["connectors"] = [{"id": "a", "stops": [{"level": 9, "x": 1, "y": 1}, {"level": 8, "x": 1, "y": 1}]}] * 300
    body = assert_problem(client.put("/v1/buildings/bad", json=building), 422, "validation-error")
    assert len(body["errors"]) == 100 and body["detail"].endswith("; and 799 more errors not listed")


def test_every_rule_violation_of_an_object_is_listed(client, building_1):
    building = copy.deepcopy(building_1)
    building["floors"][1]["bounds"].update(x_max=-1.0, y_max=-1.0)
    body = assert_problem(client.put("/v1/buildings/bad", json=building), 422, "validation-error")
    assert [error["location"] for error in body["errors"]] == ["body.floors[1].bounds.x_max", "body.floors[1].bounds.y_max"]
    building = copy.deepcopy(building_1)
    building["connectors"][1]["id"] = "exit-1"
    building["connectors"][0]["stops"][0].update(level=9)
    building["connectors"][1]["stops"][1].update(x=100.0)
    body = assert_problem(client.put("/v1/buildings/bad", json=building), 422, "validation-error")
    assert [error["location"] for error in body["errors"]] == [
        "body.connectors[1].id",
        "body.connectors[0].stops[0].level",
        "body.connectors[1].stops[1]",
    ]
    building = copy.deepcopy(building_1)
    building["floors"][0]["obstacles"][1]["id"] = building["floors"][0]["obstacles"][0]["id"]
    building["floors"][0]["obstacles"][2]["rect"] = [1e6, 1e6, 1e6 + 1, 1e6 + 1]
    building["connectors"][0]["stops"][0]["x"] = "a"
    building["connectors"][0]["stops"][1]["x"] = "b"
    body = assert_problem(client.put("/v1/buildings/bad", json=building), 422, "validation-error")
    assert [error["location"] for error in body["errors"]] == [
        "body.floors[0].obstacles[1].id",
        "body.floors[0].obstacles[2]",
        "body.connectors[0].stops[0].x",
        "body.connectors[0].stops[1].x",
    ]


def test_building_rule_violation_names_the_object(client, building_1):
    building = copy.deepcopy(building_1)
    building["connectors"][0]["stops"][0]["level"] = 42
    body = assert_problem(client.put("/v1/buildings/bad", json=building), 422, "validation-error")
    assert building["connectors"][0]["id"] in body["detail"] and "42" in body["detail"]


def test_malformed_json_and_bad_ids_are_4xx(client):
    response = client.put("/v1/buildings/x", content=b"{not json", headers={"content-type": "application/json"})
    body = assert_problem(response, 400, "malformed-body")
    assert body["errors"][0]["location"] == "body" and "(char 1)" in body["detail"], body
    assert_problem(client.put("/v1/buildings/bad id!", json={}), 422, "validation-error")
    assert_problem(client.get("/v1/nothing-here"), 404, "not-found")
    body = assert_problem(client.patch("/v1/buildings/x", json={}), 405, "method-not-allowed")
    assert "PATCH" in body["detail"]
    # Nor bodies FastAPI cannot decode at all: a 400 located at the body (it named no field).
    for content in (b"\xff\xfe{", b"[" * 100_000 + b"]" * 100_000, b'{"a": ' + b"9" * 5000 + b"}"):
        body = assert_problem(
            client.post("/v1/exit-selections", content=content, headers={"content-type": "application/json"}), 400, "malformed-body"
        )
        assert body["errors"][0]["location"] == "body"


@pytest.mark.parametrize(
    ("path", "methods"),
    [
        ("/v1/buildings/x", {"GET", "HEAD", "PUT", "DELETE"}),
        ("/v1/trajectory-jobs", {"GET", "HEAD", "POST"}),
        ("/v1/exit-selections", {"POST"}),
    ],
)
def test_a_405_lists_every_method_of_the_resource(client, path, methods):
    # Starlette named only the first route's methods (Allow: POST on a resource that also has GET).
    response = client.request("PATCH", path, json={})
    assert_problem(response, 405, "method-not-allowed")
    assert {method.strip() for method in response.headers["allow"].split(",")} == methods


def test_head_answers_wherever_get_does_with_the_same_status_and_headers_and_no_body(client, scenario_1):
    client.put("/v1/buildings/scenario-1", json=scenario_1)
    job_id = client.post("/v1/trajectory-jobs", json={"building_id": "scenario-1"}).json()["id"]
    for path in (
        "/v1/buildings",
        "/v1/buildings/scenario-1",
        "/v1/buildings/nope",
        "/v1/trajectory-jobs",
        f"/v1/trajectory-jobs/{job_id}",
        "/v1/trajectory-jobs/nope",
    ):
        got, head = client.get(path), client.head(path)  # it was 405 (curl -I, link checkers)
        assert head.status_code == got.status_code and head.content == b"", path
        assert head.headers["content-type"] == got.headers["content-type"], path


def test_bodies_over_the_size_limit_get_413_and_store_nothing(tmp_path, building_1):
    settings = Settings(db=tmp_path / "small.sqlite3", workers=1, max_body_bytes=8192)
    big = json.dumps({**building_1, "description": "x" * 10_000}).encode()
    json_type = {"content-type": "application/json"}
    with TestClient(create_app(settings)) as small:
        # Announced by Content-Length: refused before a byte is read.
        body = assert_problem(small.put("/v1/buildings/big", content=big, headers=json_type), 413, "too-large")
        assert "8192 bytes" in body["detail"] and "AGV_PLANNER_MAX_BODY_BYTES" in body["detail"]
        # Streamed without a length (chunked): reading stops once the count passes the limit.
        streamed = small.put("/v1/buildings/big", content=iter([big[:5000], big[5000:]]), headers=json_type)
        assert_problem(streamed, 413, "too-large")
        assert streamed.headers["connection"] == "close"  # or the server reads the rest of an endless stream
        # A Content-Length of more digits than int() takes is refused the same way (it was a 500).
        assert_problem(small.put("/v1/buildings/big", content=b"{}", headers={**json_type, "content-length": "9" * 5000}), 413, "too-large")
        assert_problem(small.post("/v1/trajectory-jobs", content=iter([big]), headers=json_type), 413, "too-large")
        assert_problem(small.get("/v1/buildings/big"), 404, "building-not-found")
        assert small.get("/v1/trajectory-jobs").json()["items"] == []
        # A body under the limit, streamed or not, is served as before, a zero-padded length too.
        assert small.put("/v1/buildings/big", json=building_1).status_code == 201
        small_body = json.dumps(building_1).encode()
        padded = {**json_type, "content-length": f"{len(small_body):012d}"}
        assert small.put("/v1/buildings/big", content=small_body, headers=padded).status_code == 200
        assert small.put("/v1/buildings/big", content=iter([json.dumps(building_1).encode()]), headers=json_type).status_code == 200


def test_exit_selection_with_stored_building_uses_its_mission(client, scenario_1):
    client.put("/v1/buildings/scenario-1", json=scenario_1)
    response = client.post("/v1/exit-selections", json={"building_id": "scenario-1"})
    assert response.status_code == 200, response.text
    body = response.json()
    assert len(body["options"]) == 4 and body["rule"] == "utopia"
    assert body["chosen"] in body["pareto_front"]
    option = body["options"][0]
    assert set(option) >= {"case", "exits", "length_m", "openness", "pareto_optimal", "legs"}
    assert set(option["legs"][0]) >= {"level", "from", "to", "length_m", "path"}
    assert [option["case"] for option in body["options"] if option["pareto_optimal"]] == body["pareto_front"]


def test_exit_selection_refuses_a_start_steering_angle_beyond_the_vehicles_limit(client, building_1, mission_1):
    mission = copy.deepcopy(mission_1)
    mission["start"]["phi"] = 0.7  # beyond Table I's 33 deg (0.576 rad); trajectory jobs refused it, this answered 200
    body = assert_problem(client.post("/v1/exit-selections", json={"building": building_1, "mission": mission}), 422, "invalid-mission")
    assert body["subject"] == "start.phi" and "phi_max_rad" in body["detail"]
    steerable = {"building": building_1, "mission": mission, "vehicle": {"phi_max_rad": 0.8}}
    assert client.post("/v1/exit-selections", json=steerable).status_code == 200


def test_exit_selection_inline_equals_stored(client, scenario_1, building_1, mission_1):
    client.put("/v1/buildings/scenario-1", json=scenario_1)
    stored = client.post("/v1/exit-selections", json={"building_id": "scenario-1", "mission": mission_1, "rule": "shortest"}).json()
    inline = client.post("/v1/exit-selections", json={"building": building_1, "mission": mission_1, "rule": "shortest"}).json()
    assert stored == inline
    assert stored["rule"] == "shortest"
    assert min(o["length_m"] for o in stored["options"]) == next(o for o in stored["options"] if o["case"] == stored["chosen"])["length_m"]


def test_exit_selection_rules_and_weights(client, building_1, mission_1):
    for rule in ("utopia", "weighted", "shortest", "most-open", "fastest"):
        response = client.post(
            "/v1/exit-selections",
            json={"building": building_1, "mission": mission_1, "rule": rule, "weights": {"length": 1, "openness": 0}},
        )
        assert response.status_code == 200 and response.json()["rule"] == rule
    body = assert_problem(
        client.post("/v1/exit-selections", json={"building": building_1, "mission": mission_1, "rule": "quickest"}), 422, "validation-error"
    )
    assert body["errors"][0]["location"] == "body.rule"


@pytest.mark.parametrize(
    ("change", "type_suffix", "named"),
    [
        (lambda m: m["goal"].update(level=9), "invalid-mission", "goal"),
        (lambda m: m["start"].update(x=500.0), "invalid-mission", "start"),
    ],
)
def test_domain_errors_are_4xx_naming_the_object(client, building_1, mission_1, change, type_suffix, named):
    mission = copy.deepcopy(mission_1)
    change(mission)
    body = assert_problem(client.post("/v1/exit-selections", json={"building": building_1, "mission": mission}), 422, type_suffix)
    assert body["subject"] == named or named in body["detail"]


def test_start_inside_an_obstacle_is_named(client, building_1, mission_1):
    floor = next(floor for floor in building_1["floors"] if floor["level"] == mission_1["start"]["level"])
    obstacle = floor["obstacles"][0]
    x_min, y_min, x_max, y_max = obstacle["rect"]
    mission = copy.deepcopy(mission_1)
    mission["start"].update(x=(x_min + x_max) / 2, y=(y_min + y_max) / 2)
    body = assert_problem(client.post("/v1/exit-selections", json={"building": building_1, "mission": mission}), 422, "invalid-mission")
    assert "start" in (body.get("subject") or "") + body["detail"]


def test_a_start_facing_a_wall_it_is_too_close_to_is_refused_before_a_job_is_made(client, building_1, mission_1):
    """Its rear axle is free, but its footprint centre, which the planner keeps in free space, is
    closer to the wall than the half-diagonal: a 422 naming the start, and no job is stored."""
    vehicle = VehicleProfile()
    floor = next(floor for floor in building_1["floors"] if floor["level"] == mission_1["start"]["level"])
    mission = copy.deepcopy(mission_1)
    mission["start"].update(x=floor["bounds"]["x_min"] + vehicle.half_diagonal_m + 0.05, heading=math.pi, phi=0.0)
    jobs_before = client.get("/v1/trajectory-jobs").json()
    body = assert_problem(client.post("/v1/trajectory-jobs", json={"building": building_1, "mission": mission}), 422, "invalid-mission")
    assert body["subject"] == "start" and "footprint centre" in body["detail"] and "closer to a wall" in body["detail"]
    assert client.get("/v1/trajectory-jobs").json() == jobs_before
    # Facing away from the wall the same spot is a start like any other.
    mission["start"]["heading"] = 0.0
    assert client.post("/v1/exit-selections", json={"building": building_1, "mission": mission}).status_code == 200


@pytest.mark.parametrize("content_type", [None, "text/plain", "application/x-www-form-urlencoded"])
@pytest.mark.parametrize("route", ["PUT /v1/buildings/b1", "POST /v1/exit-selections", "POST /v1/trajectory-jobs"])
def test_a_body_not_declared_json_is_415_naming_the_header(client, building_1, mission_1, content_type, route):
    method, path = route.split()
    body = json.dumps(building_1 if method == "PUT" else {"building": building_1, "mission": mission_1})
    headers = {} if content_type is None else {"content-type": content_type}  # curl -d sends the form type
    problem = assert_problem(client.request(method, path, content=body, headers=headers), 415, "unsupported-media-type")
    assert [error["location"] for error in problem["errors"]] == ["header.content-type"]
    assert "application/json" in problem["detail"]
    assert client.get("/v1/trajectory-jobs").json()["items"] == [] and client.get("/v1/buildings/b1").status_code == 404


def test_a_json_media_type_with_parameters_or_a_json_suffix_is_accepted(client, building_1, mission_1):
    body = json.dumps({"building": building_1, "mission": mission_1})
    for content_type in ("application/json; charset=utf-8", "application/problem+json", "Application/JSON"):
        assert client.post("/v1/exit-selections", content=body, headers={"content-type": content_type}).status_code == 200, content_type


def test_openness_thresholds_in_the_wrong_order_are_located_at_e_upper(client, building_1, mission_1):
    body = {"building": building_1, "mission": mission_1, "openness": {"e_lower_m": 2.0, "e_upper_m": 1.0}}
    problem = assert_problem(client.post("/v1/exit-selections", json=body), 422, "validation-error")
    assert [error["location"] for error in problem["errors"]] == ["body.openness.e_upper_m"]
    assert "must be greater than e_lower_m" in problem["detail"]


def test_a_boolean_level_is_422_naming_the_field_not_read_as_level_1(client, building_1, mission_1):
    mission = copy.deepcopy(mission_1)
    mission["start"]["level"] = True
    body = assert_problem(client.post("/v1/exit-selections", json={"building": building_1, "mission": mission}), 422, "validation-error")
    assert [error["location"] for error in body["errors"]] == ["body.mission.start.level"]


def test_an_obstacle_reaching_1e300_m_is_422_naming_it_not_a_500(client, building_1, mission_1):
    building = copy.deepcopy(building_1)
    obstacle = building["floors"][0]["obstacles"][0]
    obstacle["rect"] = [*obstacle["rect"][:2], 1e300, obstacle["rect"][3]]
    body = assert_problem(client.post("/v1/exit-selections", json={"building": building, "mission": mission_1}), 422, "validation-error")
    assert f"obstacle '{obstacle['id']}'" in body["detail"] and "rect[2]" in body["detail"]


def test_a_stored_building_that_fails_newer_rules_is_422_naming_it_with_the_repair(client, settings, building_1, mission_1):
    from service.store import SqliteStore

    assert client.put("/v1/buildings/old-one", json=building_1).status_code == 201
    stale = copy.deepcopy(building_1)
    stale["floors"][0]["level"] = True  # accepted by older validation rules
    SqliteStore(settings.db).put_building("old-one", stale, "stale-hash")
    body = assert_problem(
        client.post("/v1/exit-selections", json={"building_id": "old-one", "mission": mission_1}), 422, "stored-building-invalid"
    )
    assert body["subject"] == "old-one" and "PUT /v1/buildings/old-one" in body["detail"]
    assert body["errors"][0]["location"].startswith("stored.old-one.floors[0]")


def test_no_feasible_plan_is_422_naming_the_level(client, building_1, mission_1):
    building = copy.deepcopy(building_1)
    for connector in building["connectors"]:
        connector["stops"] = [stop for stop in connector["stops"] if stop["level"] != 2]
    body = assert_problem(client.post("/v1/exit-selections", json={"building": building, "mission": mission_1}), 422, "no-feasible-plan")
    assert body["subject"] and "level 2" in body["detail"]


def test_an_exit_search_past_its_work_limit_is_422_naming_the_connectors_and_a_job_is_not_queued(client, monkeypatch):
    """The exact search is bounded (a 60-level, 8-lift building ran for minutes inside the request)."""
    import planner_core.selection.label_setting

    monkeypatch.setattr(planner_core.selection.label_setting, "COMPARISON_LIMIT", 10)
    tower = load("tower-30.json")
    body = assert_problem(client.post("/v1/exit-selections", json={"building": tower}), 422, "search-too-large")
    assert body["subject"] == "connectors" and "passed its limit of 10 label comparisons" in body["detail"]
    assert_problem(client.post("/v1/trajectory-jobs", json={"building": tower}), 422, "search-too-large")
    assert client.get("/v1/trajectory-jobs").json()["items"] == []


def test_exit_selection_needs_exactly_one_building_and_a_mission(client, scenario_1, building_1, mission_1):
    assert_problem(client.post("/v1/exit-selections", json={"mission": mission_1}), 422, "validation-error")
    assert_problem(
        client.post("/v1/exit-selections", json={"building": building_1, "building_id": "x", "mission": mission_1}), 422, "validation-error"
    )
    body = assert_problem(client.post("/v1/exit-selections", json={"building": building_1}), 422, "validation-error")
    assert body["errors"][0]["location"] == "body.mission"
    assert_problem(client.post("/v1/exit-selections", json={"building_id": "unknown", "mission": mission_1}), 404, "building-not-found")


def _odd_bodies(building, mission):
    def with_mission(**changes):
        odd = copy.deepcopy(mission)
        for path, value in changes.items():
            part, key = path.split("__")
            odd[part][key] = value
        return {"building": building, "mission": odd}

    return [
        with_mission(start__x=float("nan")) | {},
        with_mission(start__heading="north"),
        with_mission(goal__level=mission["start"]["level"]),
        with_mission(start__x=-3.0),
        {"building": building, "mission": mission, "vehicle": {"width_m": 9.0}},
        {"building": building, "mission": mission, "vehicle": {"width_m": 0}},
        {"building": building, "mission": mission, "openness": {"e_lower_m": 2.0, "e_upper_m": 1.0}},
        {"building": building, "mission": mission, "rule": "weighted", "weights": {"length": -1}},
        {"building": building, "mission": mission, "rule": "weighted", "weights": {"length": True}},
        with_mission(goal__heading=False),
        {"building": building, "mission": mission, "exits": []},
        {"building": building, "mission": mission, "exits": ["exit-1", "exit-1", "exit-1"]},
        {"building": building, "mission": mission, "exits": "exit-1"},
        {"building": building, "mission": mission, "method": None},
        {"building": {**building, "floors": building["floors"][:1]}, "mission": mission},
        {"building": {**building, "connectors": []}, "mission": mission},
        {"building": building, "mission": mission, "unknown": 1},
        [],
        "text",
    ]


def test_odd_requests_are_4xx_never_500(client, building_1, mission_1):
    client.app.state.runner.stop()
    for index, body in enumerate(_odd_bodies(building_1, mission_1)):
        for path in ("/v1/exit-selections", "/v1/trajectory-jobs"):
            if path == "/v1/exit-selections" and isinstance(body, dict) and ("exits" in body or "method" in body):
                continue
            content = body if not isinstance(body, dict) or "nan" not in str(body) else None
            response = (
                client.post(path, json=content)
                if content is not None
                else client.post(path, content=json.dumps(body).encode(), headers={"content-type": "application/json"})
            )
            assert 400 <= response.status_code < 500 or response.status_code in (200, 202), (index, path, response.text)
            if response.status_code >= 400:
                assert response.headers["content-type"].startswith(PROBLEM)
                assert response.json()["detail"]

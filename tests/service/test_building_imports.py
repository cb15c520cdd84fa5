"""``POST /v1/building-imports``: Open-RMF YAML bodies and ROS maps as multipart, round trips through the store."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from tests.service.conftest import poll
from tests.service.test_api import assert_problem

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
OFFICE = (SCENARIOS / "open-rmf" / "office.building.yaml").read_bytes()
ROS = SCENARIOS / "ros-maps"
YAML = {"Content-Type": "application/yaml"}


def test_an_open_rmf_import_is_stored_and_read_back(client):
    response = client.post("/v1/building-imports?format=open-rmf&building_id=office", content=OFFICE, headers=YAML)
    assert response.status_code == 201, response.text
    body = response.json()
    assert body["stored"]["id"] == "office" and body["stored"]["levels"] == [1]
    assert any("lanes" in warning for warning in body["warnings"])
    stored = client.get("/v1/buildings/office").json()["building"]
    assert stored == body["building"]
    assert {p["name"] for p in stored["places"]} >= {"pantry", "supplies"}
    again = client.post("/v1/building-imports?format=open-rmf&building_id=office", content=OFFICE, headers=YAML)
    assert again.status_code == 200 and again.json()["stored"]["content_hash"] == body["stored"]["content_hash"]


def test_an_import_without_an_id_only_converts(client):
    response = client.post("/v1/building-imports?format=open-rmf", content=OFFICE, headers=YAML)
    assert response.status_code == 200 and response.json()["stored"] is None
    assert client.get("/v1/buildings").json()["items"] == []


def test_missions_name_places_of_an_imported_building(client):
    client.post("/v1/building-imports?format=open-rmf&building_id=office", content=OFFICE, headers=YAML).raise_for_status()
    mission = {"start": {"place": "pantry"}, "goal": {"place": "supplies", "heading": 0.0}}
    selection = client.post("/v1/exit-selections", json={"building_id": "office", "mission": mission})
    assert selection.status_code == 200, selection.text
    leg = selection.json()["options"][0]["legs"][0]
    places = {p["name"]: p for p in client.get("/v1/buildings/office").json()["building"]["places"]}
    assert (leg["from"]["x"], leg["from"]["y"]) == (pytest.approx(places["pantry"]["x"]), pytest.approx(places["pantry"]["y"]))
    assert leg["to"]["heading"] == 0.0
    unknown = client.post("/v1/exit-selections", json={"building_id": "office", "mission": {**mission, "goal": {"place": "lobby"}}})
    body = assert_problem(unknown, 422, "invalid-mission")
    assert body["subject"] == "goal.place" and "'lobby'" in body["detail"]


def test_a_map_the_importer_refuses_is_a_422_naming_file_level_and_element_and_stores_nothing(client):
    document = yaml.safe_load(OFFICE)
    del document["levels"]["L1"]["measurements"]
    response = client.post("/v1/building-imports?format=open-rmf&building_id=office", content=yaml.safe_dump(document), headers=YAML)
    body = assert_problem(response, 422, "invalid-map")
    assert "level 'L1'" in body["detail"] and "measurements" in body["detail"]
    assert client.get("/v1/buildings/office").status_code == 404


@pytest.mark.parametrize(
    "content, message",
    [(b"levels:\n  L1: {walls: [1, 2\n", "malformed YAML"), (b"- just\n- a list\n", "no 'levels'"), (b"\xff\xfe\x00", "malformed YAML")],
)
def test_bad_yaml_bodies_are_refused(client, content, message):
    body = assert_problem(client.post("/v1/building-imports?format=open-rmf", content=content, headers=YAML), 422, "invalid-map")
    assert message in body["detail"]


def test_the_wrong_media_type_or_format_is_refused(client):
    assert_problem(client.post("/v1/building-imports?format=open-rmf", json={"levels": {}}), 415, "unsupported-media-type")
    assert_problem(client.post("/v1/building-imports?format=ros-maps", content=OFFICE, headers=YAML), 415, "unsupported-media-type")
    body = assert_problem(client.post("/v1/building-imports?format=dxf", content=OFFICE, headers=YAML), 422, "validation-error")
    assert body["errors"][0]["location"] == "query.format"
    body = assert_problem(
        client.post("/v1/building-imports?format=open-rmf&building_id=../x", content=OFFICE, headers=YAML), 422, "validation-error"
    )
    assert body["errors"][0]["location"] == "query.building_id"


def _ros_files(*names: str) -> list[tuple[str, tuple[str, bytes]]]:
    return [("files", (name, (ROS / name).read_bytes())) for name in names]


def test_ros_maps_come_in_as_multipart_and_round_trip(client):
    manifest = (ROS / "depot-warehouse.manifest.yaml").read_bytes()
    files = [
        ("manifest", ("depot-warehouse.manifest.yaml", manifest)),
        *_ros_files("depot.yaml", "depot.pgm", "warehouse.yaml", "warehouse.pgm"),
    ]
    response = client.post("/v1/building-imports?format=ros-maps&building_id=depot", files=files)
    assert response.status_code == 201, response.text
    body = response.json()
    assert body["stored"]["levels"] == [1, 2]
    assert client.get("/v1/buildings/depot").json()["building"] == body["building"]
    assert all(floor["outline"] for floor in body["building"]["floors"])


def test_a_ros_map_image_missing_from_the_upload_is_named(client):
    manifest = (ROS / "depot-warehouse.manifest.yaml").read_bytes()
    files = [("manifest", ("depot-warehouse.manifest.yaml", manifest)), *_ros_files("depot.yaml", "depot.pgm", "warehouse.yaml")]
    body = assert_problem(client.post("/v1/building-imports?format=ros-maps&building_id=depot", files=files), 422, "invalid-map")
    assert "warehouse.pgm" in body["detail"]
    assert client.get("/v1/buildings/depot").status_code == 404
    missing = assert_problem(client.post("/v1/building-imports?format=ros-maps", files=_ros_files("depot.yaml")), 422, "validation-error")
    assert missing["errors"][0]["location"] == "body.manifest"


def test_a_trajectory_job_between_places_of_an_imported_building(client):
    client.post("/v1/building-imports?format=open-rmf&building_id=office", content=OFFICE, headers=YAML).raise_for_status()
    mission = {"start": {"place": "pantry"}, "goal": {"place": "supplies"}}
    submitted = client.post("/v1/trajectory-jobs", json={"building_id": "office", "mission": mission})
    assert submitted.status_code == 202, submitted.text
    job = poll(client, submitted.json()["id"])
    assert job["status"] == "succeeded", job
    floor = job["result"]["floors"][0]
    places = {p["name"]: p for p in client.get("/v1/buildings/office").json()["building"]["places"]}
    assert (floor["from"]["x"], floor["from"]["y"]) == (places["pantry"]["x"], places["pantry"]["y"])
    assert floor["status"] == "optimal" and floor["verification"]["passed"]


def test_ros_parts_are_found_by_full_path_and_never_guessed_between_two(client):
    depot_yaml = (ROS / "depot.yaml").read_bytes()
    manifest = yaml.safe_dump(
        {
            "format": "ros-maps/1",
            "name": "two-folders",
            "levels": [{"level": 1, "name": "ground", "map": "ground/map.yaml"}, {"level": 2, "name": "first", "map": "first/map.yaml"}],
        }
    ).encode()
    # curl -F files=@ground/map.yaml sends the part as "map.yaml": two levels, one part, is refused.
    files = [
        ("manifest", ("m.yaml", manifest)),
        ("files", ("map.yaml", depot_yaml)),
        ("files", ("depot.pgm", (ROS / "depot.pgm").read_bytes())),
    ]
    body = assert_problem(client.post("/v1/building-imports?format=ros-maps", files=files), 422, "invalid-map")
    assert "first/map.yaml" in body["detail"] and "full paths" in body["detail"]
    files = [("manifest", ("m.yaml", manifest)), ("files", ("ground/map.yaml", depot_yaml)), ("files", ("first/map.yaml", depot_yaml))]
    files += [
        ("files", ("ground/depot.pgm", (ROS / "depot.pgm").read_bytes())),
        ("files", ("first/depot.pgm", (ROS / "depot.pgm").read_bytes())),
    ]
    response = client.post("/v1/building-imports?format=ros-maps", files=files)
    assert response.status_code == 200, response.text
    assert [f["name"] for f in response.json()["building"]["floors"]] == ["ground", "first"]
    twice = [("manifest", ("m.yaml", manifest)), ("files", ("a.pgm", b"1")), ("files", ("a.pgm", b"2"))]
    body = assert_problem(client.post("/v1/building-imports?format=ros-maps", files=twice), 422, "validation-error")
    assert "two parts are named 'a.pgm'" in body["detail"]

"""SVG pictures over HTTP: a stored floor, a finished job's floor and profiles, the Pareto plot; ETags and problems."""

from __future__ import annotations

import xml.etree.ElementTree as ElementTree

import pytest

from service.pictures import prefers_svg
from tests.service.conftest import SHORT_MISSION, poll
from tests.service.test_api import assert_problem

SVG = "{http://www.w3.org/2000/svg}"


def svg_texts(response) -> list[str]:
    """The picture parsed as XML (it must be well-formed SVG) and the text of its text elements."""
    assert response.status_code == 200, response.text
    assert response.headers["content-type"] == "image/svg+xml"
    root = ElementTree.fromstring(response.content)
    assert root.tag == f"{SVG}svg"
    return ["".join(element.itertext()) for element in root.iter(f"{SVG}text")]


@pytest.fixture
def stored(client, scenario_1) -> str:
    scenario_1["places"] = [{"name": "pharmacy", "level": 3, "x": 6.0, "y": 1.0, "heading": 0.0}]
    assert client.put("/v1/buildings/s1", json=scenario_1).status_code == 201
    return "s1"


def test_a_stored_floor_is_drawn_with_its_stops_places_and_gvd(client, stored):
    response = client.get(f"/v1/buildings/{stored}/floors/3.svg")
    texts = svg_texts(response)
    assert any("level 3" in text for text in texts)
    assert {"exit-1", "exit-2", "pharmacy"} <= set(texts)  # level 3's connector stops and its place
    assert "GVD clearance [m]" in texts
    assert "pharmacy" not in svg_texts(client.get(f"/v1/buildings/{stored}/floors/2.svg"))  # places only on their level


def test_a_floor_picture_revalidates_by_etag_until_the_building_changes(client, stored, scenario_1):
    first = client.get(f"/v1/buildings/{stored}/floors/3.svg")
    etag = first.headers["etag"]
    assert etag.startswith('"') and first.headers["cache-control"] == "no-cache"
    again = client.get(f"/v1/buildings/{stored}/floors/3.svg", headers={"If-None-Match": etag})
    assert again.status_code == 304 and again.content == b"" and again.headers["etag"] == etag
    assert client.get(f"/v1/buildings/{stored}/floors/2.svg").headers["etag"] != etag  # another level, another picture
    scenario_1["floors"][0]["obstacles"] = scenario_1["floors"][0]["obstacles"][1:]
    assert client.put(f"/v1/buildings/{stored}", json=scenario_1).status_code == 200
    changed = client.get(f"/v1/buildings/{stored}/floors/3.svg", headers={"If-None-Match": etag})
    assert changed.status_code == 200 and changed.headers["etag"] != etag


def test_unknown_levels_and_buildings_are_404_problems(client, stored):
    body = assert_problem(client.get(f"/v1/buildings/{stored}/floors/7.svg"), 404, "level-not-found")
    assert "no level 7" in body["detail"] and "1, 2, 3" in body["detail"]
    assert_problem(client.get("/v1/buildings/nowhere/floors/1.svg"), 404, "building-not-found")
    assert_problem(client.get(f"/v1/buildings/{stored}/floors/three.svg"), 422, "validation-error")


def test_head_answers_like_get_without_a_body(client, stored):
    response = client.head(f"/v1/buildings/{stored}/floors/3.svg")
    assert response.status_code == 200 and response.headers["content-type"] == "image/svg+xml" and response.content == b""


def test_an_exit_selection_answers_svg_when_asked(client, stored):
    plot = client.post("/v1/exit-selections", json={"building_id": stored}, headers={"Accept": "image/svg+xml"})
    texts = svg_texts(plot)
    chosen = client.post("/v1/exit-selections", json={"building_id": stored}).json()
    assert "length L [m]" in texts and "chosen" in texts
    for option in chosen["options"]:  # every plan labelled "case (exits)"
        assert any(text.startswith(f"{option['case']} (") for text in texts)
    assert client.post("/v1/exit-selections", json={"building_id": stored}, headers={"Accept": "*/*"}).headers["content-type"] == (
        "application/json"
    )


@pytest.mark.parametrize(
    ("accept", "svg"),
    [
        (None, False),
        ("application/json", False),
        ("*/*", False),
        ("image/svg+xml", True),
        ("image/*", True),
        ("application/json;q=0.5, image/svg+xml", True),
        ("image/svg+xml;q=0.4, application/json", False),
        ("image/svg+xml, application/json", False),  # a tie keeps JSON
        ("image/svg+xml;q=bad", False),
    ],
)
def test_content_negotiation_ranks_by_quality(accept, svg):
    assert prefers_svg(accept) is svg


def test_a_finished_jobs_floor_and_profiles_are_drawn(client, stored):
    submitted = client.post("/v1/trajectory-jobs", json={"building_id": stored, "mission": SHORT_MISSION}).json()
    job = poll(client, submitted["id"])
    assert job["status"] == "succeeded", job
    floor = job["result"]["floors"][0]
    texts = svg_texts(client.get(f"/v1/trajectory-jobs/{job['id']}/floors/{floor['level']}.svg"))
    assert any(f"J* = {floor['j_star']:.2f} s" in text for text in texts)
    assert {"start", "goal", "GVD path"} <= set(texts)
    profiles = svg_texts(client.get(f"/v1/trajectory-jobs/{job['id']}/profiles.svg"))
    assert {"v [m/s]", "a [m/s²]", "φ [rad]", "ω [rad/s]", f"level {floor['level']}"} <= set(profiles)
    etag = client.get(f"/v1/trajectory-jobs/{job['id']}/profiles.svg").headers["etag"]
    assert client.get(f"/v1/trajectory-jobs/{job['id']}/profiles.svg", headers={"If-None-Match": f"W/{etag}"}).status_code == 304
    body = assert_problem(client.get(f"/v1/trajectory-jobs/{job['id']}/floors/1.svg"), 404, "level-not-found")
    assert f"its levels are {floor['level']}" in body["detail"]


def test_a_job_without_a_result_has_no_picture(client, stored):
    submitted = client.post("/v1/trajectory-jobs", json={"building_id": stored}).json()
    cancelled = client.post(f"/v1/trajectory-jobs/{submitted['id']}/cancel")
    assert cancelled.status_code == 200, cancelled.text
    for picture in ("floors/3.svg", "profiles.svg"):
        body = assert_problem(client.get(f"/v1/trajectory-jobs/{submitted['id']}/{picture}"), 409, "job-not-finished")
        assert "cancelled" in body["detail"]
    assert_problem(client.get("/v1/trajectory-jobs/no-such-job/profiles.svg"), 404, "job-not-found")

"""Every operation of the OpenAPI document, fuzzed by schemathesis against a real server.

Schemathesis generates requests from the exported document (``test_openapi.py`` checks that it is
the app's), valid ones and invalid ones, sends
them to a live ``agv-planner serve`` and checks each answer against the same document: no 5xx,
only documented status codes, content types and headers, and bodies that match their schemas.
Schema-invalid requests must be refused with a 4xx. Not checked: that every schema-valid request
is accepted, because the cross-field rules (``x_max > x_min``, a pose inside its floor, a cursor
this server issued) cannot be stated in JSON Schema; their 422s are tested in ``test_api.py``.
Bounded to a few hundred requests so that it stays in the default suite (about 20 s); the
Hypothesis profile of ``tests/conftest.py`` decides whether they are the same on every run.
"""

from __future__ import annotations

import httpx
import pytest
import schemathesis
from hypothesis import HealthCheck, settings
from schemathesis.checks import not_a_server_error
from schemathesis.specs.openapi.checks import (
    content_type_conformance,
    negative_data_rejection,
    response_headers_conformance,
    response_schema_conformance,
    status_code_conformance,
)

from service.cli import DEFAULT_OPENAPI_PATH
from service.server_process import ServerProcess
from tests.service.conftest import REPO, SHORT_MISSION, load, poll

CHECKS = [
    not_a_server_error,
    status_code_conformance,
    content_type_conformance,
    response_headers_conformance,
    response_schema_conformance,
    negative_data_rejection,
]
EXAMPLES_PER_OPERATION = 25


@pytest.fixture(scope="module")
def live_server(tmp_path_factory):
    with ServerProcess(db=tmp_path_factory.mktemp("contract") / "agv.sqlite3", workers=1) as process:
        yield process


schema = schemathesis.openapi.from_path(REPO / DEFAULT_OPENAPI_PATH)
schema.config.generation.update(modes=["positive", "negative"], max_examples=EXAMPLES_PER_OPERATION)


def test_a_finished_jobs_result_is_the_documented_one(live_server):
    """Random job ids are almost never real, so the fuzzing seldom sees a result: check one here."""
    with httpx.Client(base_url=live_server.url, timeout=30) as client:
        submitted = client.post("/v1/trajectory-jobs", json={"building": load("scenario-1.json"), "mission": SHORT_MISSION})
        schema["/v1/trajectory-jobs"]["POST"].validate_response(submitted)
        job = poll(client, submitted.json()["id"])
        assert job["status"] == "succeeded" and job["result"]["floors"][0]["verification"]["passed"], job
        got = client.get(f"/v1/trajectory-jobs/{job['id']}")
        schema["/v1/trajectory-jobs/{job_id}"]["GET"].validate_response(got)
        # The document is closed to keys it does not describe, so it would catch an undocumented one.
        undocumented = got.json()
        undocumented["result"]["floors"][0]["extra"] = 1
        mutated = httpx.Response(200, json=undocumented, request=got.request)
        mutated.elapsed = got.elapsed
        with pytest.raises(Exception, match="extra"):
            schema["/v1/trajectory-jobs/{job_id}"]["GET"].validate_response(mutated)
        cancelled_late = client.post(f"/v1/trajectory-jobs/{job['id']}/cancel")
        assert cancelled_late.status_code == 409
        schema["/v1/trajectory-jobs/{job_id}/cancel"]["POST"].validate_response(cancelled_late)


@schema.parametrize()
@settings(max_examples=EXAMPLES_PER_OPERATION, deadline=None, suppress_health_check=list(HealthCheck))
def test_every_operation_answers_as_documented(case, live_server):
    case.call_and_validate(base_url=live_server.url, checks=CHECKS)

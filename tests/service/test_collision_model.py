"""The collision model over HTTP: exit selection and trajectory jobs on a door only the real body passes."""

from __future__ import annotations

from tests.planner_core.test_rectangle_model import door_scenario
from tests.service.test_api import assert_problem
from tests.service.test_jobs import wait_finished


def _door_body(**extra) -> dict:
    scenario = door_scenario().model_dump(mode="json", exclude_none=True)
    mission = scenario.pop("mission")
    return {"building": scenario, "mission": mission, **extra}


def test_exit_selection_on_the_default_disc_map_refuses_the_door_and_on_the_rectangle_map_drives_it(client):
    problem = assert_problem(client.post("/v1/exit-selections", json=_door_body()), 422, "no-feasible-plan")
    # The problem says where the way is too narrow, for which body, and that the real one may pass.
    (reason,) = problem["reasons"]
    assert "narrows to 0.55 m at (4.0" in reason and "disc model" in reason and "collision_model 'rectangle' may pass it" in reason
    response = client.post("/v1/exit-selections", json=_door_body(collision_model="rectangle"))
    assert response.status_code == 200, response.text
    assert [option["exits"] for option in response.json()["options"]] == [[]]


def test_a_rectangle_job_through_the_door_is_solved_optimal_and_verified(client):
    response = client.post("/v1/trajectory-jobs", json=_door_body(collision_model="rectangle"))
    assert response.status_code == 202, response.text
    job_id = response.json()["id"]
    assert client.app.state.store.get_job(job_id).plan["floor_tasks"][0]["solver"]["collision_model"] == "rectangle"
    job = wait_finished(client, job_id)
    assert job["status"] == "succeeded", job
    floor = job["result"]["floors"][0]
    assert floor["status"] == "optimal" and floor["verification"]["passed"]


def test_a_collision_model_that_is_not_one_or_two_that_differ_are_refused_by_name(client):
    problem = assert_problem(
        client.post("/v1/trajectory-jobs", json=_door_body(solver={"collision_model": "circle"})), 422, "validation-error"
    )
    assert problem["errors"][0]["location"] == "body.solver.collision_model"
    problem = assert_problem(client.post("/v1/exit-selections", json=_door_body(collision_model="circle")), 422, "validation-error")
    assert problem["errors"][0]["location"] == "body.collision_model"
    body = _door_body(collision_model="rectangle", solver={"collision_model": "disc"})
    problem = assert_problem(client.post("/v1/trajectory-jobs", json=body), 422, "validation-error")
    assert "solver.collision_model" in problem["errors"][0]["message"]
    assert client.get("/v1/trajectory-jobs").json()["items"] == []

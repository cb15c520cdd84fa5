"""The ``agv-planner`` command line as a user runs it (a real subprocess where output matters)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from planner_core.errors import NoFeasiblePlanError
from service.cli import CLI_REASONS, _planner_line, build_parser, format_table, settings_from_args
from service.server_process import free_loopback_port
from service.store import owned_database
from tests.service.conftest import REPO, SCENARIOS


def run_cli(*args: str, timeout_s: float = 120.0, env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "service.cli", *args], capture_output=True, text=True, cwd=REPO, timeout=timeout_s, env=env
    )


def test_select_exits_prints_a_table_ii_with_the_chosen_case():
    done = run_cli("select-exits", str(SCENARIOS / "scenario-1.json"))
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert lines[0].split()[:4] == ["case", "start", "end", "length"]
    rows = [line for line in lines[2:] if line[:1].isdigit() and " plans, " not in line]
    assert len(rows) == 4
    chosen = [row for row in rows if row.rstrip().endswith("<=")]
    assert len(chosen) == 1 and "*" in chosen[0] and "(exit-1, exit-2)" in chosen[0]


def test_select_exits_json_is_the_http_body(client):
    done = run_cli("select-exits", str(SCENARIOS / "scenario-2.json"), "--json", "--rule", "shortest")
    assert done.returncode == 0, done.stderr
    body = json.loads(done.stdout)
    scenario = json.loads((SCENARIOS / "scenario-2.json").read_text())
    over_http = client.post("/v1/exit-selections", json={"building": scenario, "rule": "shortest"}).json()
    assert body == over_http
    assert len(body["options"]) == 16


def test_select_exits_with_a_separate_mission_file(tmp_path):
    mission = tmp_path / "mission.json"
    mission.write_text(json.dumps({"start": {"level": 2, "x": 2.0, "y": 4.4, "heading": 0.0}, "goal": {"level": 2, "x": 5.0, "y": 4.6}}))
    done = run_cli("select-exits", str(SCENARIOS / "scenario-1.json"), "--mission", str(mission), "--json")
    assert done.returncode == 0, done.stderr
    assert [option["exits"] for option in json.loads(done.stdout)["options"]] == [[]]


@pytest.mark.parametrize(
    ("content", "named"),
    [
        (None, "cannot read"),
        ("{not json", "Invalid JSON"),
        (json.dumps({"floors": [{"level": 1, "bounds": {"x_min": 0, "y_min": 0, "x_max": -1, "y_max": 1}}]}), "x_max"),
        ("MISSION_ON_LEVEL_9", "level 9"),
    ],
)
def test_bad_input_exits_non_zero_with_one_line_naming_the_object(tmp_path, content, named):
    path = tmp_path / "building.json"
    if content == "MISSION_ON_LEVEL_9":
        scenario = json.loads((SCENARIOS / "scenario-1.json").read_text())
        scenario["mission"]["goal"]["level"] = 9
        content = json.dumps(scenario)
    if content is not None:
        path.write_text(content)
    done = run_cli("select-exits", str(path))
    assert done.returncode == 2
    assert done.stdout == ""
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and str(path) in lines[0] and named in lines[0], done.stderr


def test_plan_refuses_a_start_inside_an_obstacle_with_one_line_naming_it(tmp_path):
    mission = tmp_path / "mission.json"
    mission.write_text(json.dumps({"start": {"level": 1, "x": 4.0, "y": 4.0, "heading": 0.0}, "goal": {"level": 1, "x": 11.0, "y": 1.0}}))
    done = run_cli("plan", str(SCENARIOS / "scenario-1.json"), "--mission", str(mission))
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2 and done.stdout == ""
    assert len(lines) == 1 and str(mission) in lines[0] and "start" in lines[0], done.stderr  # the mission file's fault


def test_a_refusal_of_every_exit_plan_says_why_on_its_one_line(tmp_path):
    """A goal walled off from the start: the line gives the plan's reason, as the API's problem does."""
    building = tmp_path / "walled.json"
    building.write_text(
        json.dumps(
            {
                "format": "agv-building/1",
                "name": "walled",
                "floors": [
                    {
                        "level": 1,
                        "bounds": {"x_min": 0, "y_min": 0, "x_max": 12, "y_max": 8},
                        "obstacles": [{"id": "wall", "rect": [5.0, 0.0, 5.5, 8.0]}],
                    }
                ],
                "connectors": [],
                "mission": {"start": {"level": 1, "x": 1.0, "y": 4.0, "heading": 0.0}, "goal": {"level": 1, "x": 11.0, "y": 4.0}},
            }
        )
    )
    done = run_cli("plan", str(building))
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2 and len(lines) == 1, done.stderr
    assert "none of the 1 exit plans" in lines[0] and "separate free regions" in lines[0]


def test_a_refusal_line_gives_at_most_three_reasons_and_counts_the_rest():
    reasons = [f"['exit-{k}']: level 2: no path" for k in range(1, 6)]
    line = _planner_line(Path("b.json"), NoFeasiblePlanError("none of the 5 exit plans can be driven", subject="mission", reasons=reasons))
    assert line.startswith("b.json: mission: none of the 5 exit plans can be driven (")
    assert all(reason in line for reason in reasons[:CLI_REASONS]) and reasons[CLI_REASONS] not in line
    assert line.endswith(f"; and {len(reasons) - CLI_REASONS} more)")
    assert "(" not in _planner_line(Path("b.json"), NoFeasiblePlanError("no plan", subject="mission"))


def test_a_mission_error_names_the_mission_file_not_the_building_file(tmp_path):
    mission = tmp_path / "m9.json"
    mission.write_text(json.dumps({"start": {"level": 9, "x": 1.0, "y": 1.0}, "goal": {"level": 1, "x": 11.0, "y": 1.0}}))
    done = run_cli("select-exits", str(SCENARIOS / "scenario-1.json"), "--mission", str(mission))
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2 and len(lines) == 1, done.stderr
    assert lines[0].startswith(f"agv-planner: error: {mission}: ") and "level 9" in lines[0]


def test_plan_solves_in_process_with_progress_and_a_summary(tmp_path):
    mission = tmp_path / "mission.json"
    mission.write_text(
        json.dumps({"start": {"level": 2, "x": 2.0, "y": 4.4, "heading": 0.0}, "goal": {"level": 2, "x": 5.0, "y": 4.6, "heading": 0.0}})
    )
    out = tmp_path / "result.json"
    done = run_cli("plan", str(SCENARIOS / "scenario-1.json"), "--mission", str(mission), "--out", str(out), timeout_s=300)
    assert done.returncode == 0, done.stderr
    assert "[1/1] level 2: optimal" in done.stderr
    assert done.stdout.splitlines()[0].split() == ["level", "J*", "[s]", "CPU", "time", "[s]", "iterations", "status"]
    result = json.loads(out.read_text())
    assert result["backend"] == "in-process" and result["floors"][0]["status"] == "optimal"


def test_plan_exits_with_1_and_says_why_when_a_floor_has_no_trajectory(tmp_path):
    scenario = json.loads((SCENARIOS / "scenario-1.json").read_text())
    scenario["vehicle"] = {"v_max_m_s": 0.001}  # too slow for the t_f cap: refused before any solve
    building, out = tmp_path / "slow.json", tmp_path / "result.json"
    building.write_text(json.dumps(scenario))
    done = run_cli("plan", str(building), "--out", str(out))
    assert done.returncode == 1, done.stderr
    assert done.stdout.splitlines()[0].split()[0] == "level" and done.stdout.count("infeasible") == 3
    last = done.stderr.strip().splitlines()[-1]
    assert last.startswith("agv-planner: the mission cannot be driven: level 3 infeasible: the final time is capped"), last
    assert [floor["status"] for floor in json.loads(out.read_text())["floors"]] == ["infeasible"] * 3


def test_export_openapi_writes_the_app_document(tmp_path):
    out = tmp_path / "openapi.json"
    done = run_cli("export-openapi", "--out", str(out))
    assert done.returncode == 0, done.stderr
    assert json.loads(out.read_text()) == json.loads((REPO / "openapi" / "openapi.json").read_text())


def test_serve_flags_override_environment_variables(monkeypatch, tmp_path):
    monkeypatch.setenv("AGV_PLANNER_PORT", "9001")
    monkeypatch.setenv("AGV_PLANNER_WORKERS", "3")
    monkeypatch.setenv("AGV_PLANNER_DASK_SCHEDULER", "tcp://127.0.0.1:8786")
    settings = settings_from_args(build_parser().parse_args(["serve", "--port", "9002", "--db", str(tmp_path / "x.sqlite3")]))
    assert (settings.port, settings.workers, settings.dask_scheduler) == (9002, 3, "tcp://127.0.0.1:8786")
    assert settings.db == tmp_path / "x.sqlite3" and settings.host == "127.0.0.1"


@pytest.mark.parametrize(("flags", "named"), [(("--workers", "0"), "workers"), (("--log-level", "LOUD"), "log_level")])
def test_serve_refuses_bad_settings_with_one_line(tmp_path, flags, named):
    db = tmp_path / "sub" / "x.sqlite3"
    done = run_cli("serve", *flags, "--db", str(db))
    assert done.returncode == 2 and named in done.stderr and len(done.stderr.strip().splitlines()) == 1, done.stderr
    assert not db.parent.exists()  # refused before anything was made


def test_log_levels_are_taken_in_any_case(monkeypatch):
    monkeypatch.setenv("AGV_PLANNER_LOG_LEVEL", "WARNING")
    assert settings_from_args(build_parser().parse_args(["serve"])).log_level == "warning"


def test_serve_refuses_a_database_another_server_owns_with_one_line(tmp_path):
    db = tmp_path / "owned.sqlite3"
    with owned_database(db):
        done = run_cli("serve", "--db", str(db), "--port", str(free_loopback_port()), timeout_s=60)
    assert done.returncode == 2, done.stderr
    assert done.stderr.strip().splitlines() == [f"agv-planner: error: another server process is using {db} (one server per database)"]


def test_default_database_is_under_var():
    settings = settings_from_args(build_parser().parse_args(["serve"]))
    assert str(settings.db) == "var/agv-planner.sqlite3" and settings.port == 8000


def test_bench_rows_print_as_an_aligned_table():
    table = format_table([{"case": "a", "p50_ms": 1.234567}, {"case": "bb", "extra": 3}])
    assert table.splitlines()[0].split() == ["case", "p50_ms", "extra"]
    assert "1.235" in table


def test_select_and_plan_take_the_collision_model_a_door_only_the_real_body_passes(tmp_path):
    from tests.planner_core.test_rectangle_model import door_scenario

    building = tmp_path / "door.json"
    building.write_text(door_scenario().model_dump_json(exclude_none=True))
    refused = run_cli("select-exits", str(building))
    assert refused.returncode == 2 and "none of the 1 exit plans" in refused.stderr, refused.stderr
    selected = run_cli("select-exits", str(building), "--collision-model", "rectangle", "--json")
    assert selected.returncode == 0, selected.stderr
    assert [option["exits"] for option in json.loads(selected.stdout)["options"]] == [[]]
    out = tmp_path / "result.json"
    done = run_cli("plan", str(building), "--collision-model", "rectangle", "--out", str(out), timeout_s=300)
    assert done.returncode == 0, done.stderr
    floor = json.loads(out.read_text())["floors"][0]
    assert floor["status"] == "optimal" and floor["verification"]["passed"]
    bad = run_cli("plan", str(building), "--collision-model", "circle")
    assert bad.returncode == 2 and "--collision-model" in bad.stderr

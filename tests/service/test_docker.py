"""What can be checked of the Docker files without a Docker engine: they parse, and their commands exist."""

from __future__ import annotations

import json
import re
import shlex
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
import yaml

from service.cli import build_parser
from tests.service.conftest import REPO

DOCKER = REPO / "docker"
VENV_BIN = Path(sys.executable).parent


def _compose():
    return yaml.safe_load((DOCKER / "compose.yaml").read_text())


def _dockerfile_instructions():
    text = (DOCKER / "Dockerfile").read_text().replace("\\\n", " ")
    return [line.strip() for line in text.splitlines() if line.strip() and not line.strip().startswith("#")]


def _exec_form(instruction: str, keyword: str) -> list[str]:
    return json.loads(instruction.split(keyword, 1)[1].strip())


def test_compose_has_two_api_servers_on_postgres_a_scheduler_and_two_workers():
    services = _compose()["services"]
    assert set(services) == {"api-1", "api-2", "postgres", "scheduler", "worker-1", "worker-2"}
    scheduler_port = services["scheduler"]["command"][services["scheduler"]["command"].index("--port") + 1]
    for api in ("api-1", "api-2"):
        api_command = services[api]["command"]
        address = api_command[api_command.index("--dask-scheduler") + 1]
        assert address == f"tcp://scheduler:{scheduler_port}"
        database = api_command[api_command.index("--db") + 1]
        assert database.startswith("postgresql://") and "@postgres:5432/agv" in database
        assert services[api]["depends_on"]["postgres"] == {"condition": "service_healthy"}
    assert services["api-1"]["command"] == services["api-2"]["command"]
    for worker in ("worker-1", "worker-2"):
        assert services[worker]["command"][:3] == ["dask", "worker", f"tcp://scheduler:{scheduler_port}"]
    assert all(port.startswith("127.0.0.1:") for service in services.values() for port in service.get("ports", []))


def test_agv_planner_commands_in_the_image_parse():
    parser = build_parser()
    scripts = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["scripts"]
    assert scripts["agv-planner"] == "service.cli:main"
    cmd = next(_exec_form(line, "CMD") for line in _dockerfile_instructions() if line.startswith("CMD"))
    for command in (cmd, _compose()["services"]["api-1"]["command"]):
        assert command[0] == "agv-planner"
        args = parser.parse_args(command[1:])
        assert args.command == "serve" and args.host == "0.0.0.0"


@pytest.mark.parametrize("service_name", ["scheduler", "worker-1"])
def test_dask_commands_exist_and_accept_their_flags(service_name):
    command = _compose()["services"][service_name]["command"]
    assert command[0] == "dask" and (VENV_BIN / "dask").exists()
    help_text = subprocess.run(
        [str(VENV_BIN / "dask"), command[1], "--help"], capture_output=True, text=True, timeout=60, check=True
    ).stdout
    for flag in (part for part in command[2:] if part.startswith("--")):
        assert flag in help_text, f"dask {command[1]} has no {flag}"


def test_dockerfile_slim_python_non_root_with_healthcheck():
    instructions = _dockerfile_instructions()
    assert instructions[0] == "FROM python:3.11-slim"
    users = [line.split()[1] for line in instructions if line.startswith("USER ")]
    assert users and users[-1] not in ("root", "0")
    healthcheck = next(line for line in instructions if line.startswith("HEALTHCHECK"))
    probe = json.loads(healthcheck.split("CMD", 1)[1].strip())
    assert probe[0] == "python" and "/healthz" in probe[-1]
    compile(probe[-1], "healthcheck", "exec")
    for line in instructions:
        if line.startswith("COPY "):
            for source in shlex.split(line)[1:-1]:
                assert (REPO / source).exists(), f"COPY source {source} is missing"
    install = next(line for line in instructions if line.startswith("RUN pip install"))
    extras = re.search(r"\[(.*?)\]", install).group(1).split(",")
    assert set(extras) <= set(tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["optional-dependencies"])

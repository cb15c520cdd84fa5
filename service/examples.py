"""Request examples for the OpenAPI docs, built from ``scenarios/scenario-1.json`` so "Try it out" works."""

from __future__ import annotations

import json
from functools import lru_cache
from pathlib import Path
from typing import Any

SCENARIO_1_PATH = Path(__file__).resolve().parent.parent / "scenarios" / "scenario-1.json"


@lru_cache(maxsize=1)
def scenario_1() -> dict[str, Any]:
    """The Scenario 1 file as JSON (empty when the scenarios directory is not shipped)."""
    try:
        return json.loads(SCENARIO_1_PATH.read_text())
    except (OSError, ValueError):
        return {}


def building_1() -> dict[str, Any]:
    """Scenario 1's building without its mission and vehicle."""
    return {key: value for key, value in scenario_1().items() if key not in ("mission", "vehicle", "openness")}


def mission_1() -> dict[str, Any]:
    """Scenario 1's mission (level 3 to level 1)."""
    return scenario_1().get("mission") or {
        "start": {"level": 3, "x": 1, "y": 1, "heading": 0},
        "goal": {"level": 1, "x": 11, "y": 1, "heading": 0},
    }


def exit_selection_examples() -> dict[str, Any]:
    """OpenAPI examples of ``POST /v1/exit-selections``."""
    return {
        "stored-building": {
            "summary": "Scenario 1, building stored under id scenario-1",
            "value": {"building_id": "scenario-1", "mission": mission_1(), "rule": "utopia"},
        },
        "inline-building": {
            "summary": "Scenario 1 with the building inline",
            "value": {"building": building_1(), "mission": mission_1()},
        },
    }


def trajectory_job_examples() -> dict[str, Any]:
    """OpenAPI examples of ``POST /v1/trajectory-jobs``."""
    return {
        "stored-building": {
            "summary": "Scenario 1, hierarchical method, chosen exits",
            "value": {"building_id": "scenario-1", "mission": mission_1(), "method": "hierarchical"},
        },
        "inline-building": {
            "summary": "Scenario 1 inline with an explicit exit plan",
            "value": {"building": building_1(), "mission": mission_1(), "exits": ["exit-1", "exit-2"]},
        },
    }


def building_examples() -> dict[str, Any]:
    """OpenAPI examples of ``PUT /v1/buildings/{building_id}``."""
    return {"scenario-1": {"summary": "The paper's Scenario 1 (with its mission)", "value": scenario_1() or building_1()}}

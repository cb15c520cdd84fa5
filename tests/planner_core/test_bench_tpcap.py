"""The TPCAP harness: a planned case's row and CSV, a refused case's reason, on real solves."""

from __future__ import annotations

import csv
import json
import math

from planner_core.bench import run_tpcap_bench


def _case(directory, name: str, goal_x_m: float) -> None:
    """A TPCAP-shaped case file: one floor, a car-sized vehicle, a straight drive (or a goal inside the wall box)."""
    document = {
        "format": "agv-building/1",
        "name": name,
        "floors": [
            {"level": 1, "bounds": {"x_min": 0, "y_min": 0, "x_max": 30, "y_max": 12}, "obstacles": [{"id": "box", "rect": [24, 4, 30, 8]}]}
        ],
        "mission": {"start": {"level": 1, "x": 4, "y": 6, "heading": 0}, "goal": {"level": 1, "x": goal_x_m, "y": 6, "heading": 0}},
        "vehicle": {"wheelbase_m": 2.8, "front_overhang_m": 0.96, "rear_overhang_m": 0.929, "width_m": 1.942, "v_max_m_s": 2.5},
    }
    (directory / f"{name}.json").write_text(json.dumps(document))


def test_a_planned_case_has_its_figures_and_an_evaluator_csv(tmp_path):
    cases = tmp_path / "cases"
    cases.mkdir()
    _case(cases, "case01", 14.0)
    _case(cases, "case02", 26.0)  # the goal's rear axle inside the box
    planned, refused = run_tpcap_bench(tmp_path / "out", cases_dir=cases)
    assert planned["case"] == "case01" and planned["status"] == "optimal" and planned["verified"], planned
    assert planned["j_star_s"] > 0 and planned["cpu_s"] > 0
    with open(planned["csv"], newline="") as handle:
        lines = list(csv.reader(handle))
    assert lines[0] == ["time", "x", "y", "heading"]
    first, last = [float(v) for v in lines[1]], [float(v) for v in lines[-1]]
    assert first[:3] == [0.0, 4.0, 6.0]
    assert math.isclose(last[0], planned["j_star_s"], abs_tol=0.01) and math.isclose(last[1], 14.0, abs_tol=0.01)
    assert refused["status"] == "refused" and "goal" in refused["reason"] and "'box'" in refused["reason"] and "csv" not in refused

"""The TPCAP harness: a planned case's row and CSV, a refused case's reason, on real solves."""

from __future__ import annotations

import csv
import json
import math

from planner_core.bench import run_tpcap_bench


def _case(directory, name: str, goal_x_m: float, away_m: float = 0.0) -> None:
    """A TPCAP-shaped case file: one floor, a car-sized vehicle, a straight drive (or a goal inside the wall box),
    all moved ``away_m`` along x (TPCAP's cases 13-15 sit 1e9 m from the origin)."""
    document = {
        "format": "agv-building/1",
        "name": name,
        "floors": [
            {
                "level": 1,
                "bounds": {"x_min": away_m, "y_min": 0, "x_max": away_m + 30, "y_max": 12},
                "obstacles": [{"id": "box", "rect": [away_m + 24, 4, away_m + 30, 8]}],
            }
        ],
        "mission": {
            "start": {"level": 1, "x": away_m + 4, "y": 6, "heading": 0},
            "goal": {"level": 1, "x": away_m + goal_x_m, "y": 6, "heading": 0},
        },
        "vehicle": {"wheelbase_m": 2.8, "front_overhang_m": 0.96, "rear_overhang_m": 0.929, "width_m": 1.942, "v_max_m_s": 2.5},
    }
    (directory / f"{name}.json").write_text(json.dumps(document))


def test_a_planned_case_has_its_figures_and_an_evaluator_csv_per_model_and_a_far_case_comes_back_in_its_frame(tmp_path):
    cases = tmp_path / "cases"
    cases.mkdir()
    away_m = 4e9
    _case(cases, "case01", 14.0, away_m)
    _case(cases, "case02", 26.0)  # the goal's rear axle inside the box
    disc, rectangle, refused_disc, refused_rectangle = run_tpcap_bench(tmp_path / "out", cases_dir=cases)
    assert [row["model"] for row in (disc, rectangle)] == ["disc", "rectangle"]
    for planned, csv_name in ((disc, "case01-disc.csv"), (rectangle, "case01.csv")):
        assert planned["case"] == "case01" and planned["status"] == "optimal" and planned["verified"], planned
        assert planned["j_star_s"] > 0 and planned["cpu_s"] > 0
        assert planned["csv"].endswith(csv_name)
        with open(planned["csv"], newline="") as handle:
            lines = list(csv.reader(handle))
        assert lines[0] == ["time", "x", "y", "heading"]
        first, last = [float(v) for v in lines[1]], [float(v) for v in lines[-1]]
        assert first[:3] == [0.0, away_m + 4.0, 6.0]
        assert math.isclose(last[0], planned["j_star_s"], abs_tol=0.01) and math.isclose(last[1], away_m + 14.0, abs_tol=0.01)
    for refused in (refused_disc, refused_rectangle):
        assert refused["status"] == "refused" and "goal" in refused["reason"] and "'box'" in refused["reason"] and "csv" not in refused

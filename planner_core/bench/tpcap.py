"""``agv-planner bench tpcap``: the 20 TPCAP parking cases with their own vehicle, and a CSV per planned case.

Each case under ``scenarios/tpcap/`` is planned in this process (``plan_mission``, the default
method and solver). A row says how far it got: refused before a solve (the planner's error, which
names the pose, obstacle or passage), or the floor's status, J*, CPU time and the verifier's verdict
on the full body (the real rectangle against the raw obstacles, at most 1 cm of travel between
checks). A planned case's trajectory is written as ``caseNN.csv`` with the columns
``time,x,y,heading`` (rear-axle midpoint, seconds, metres, radians), one line per node, the input
of TPCAP's official evaluator. Figures of other planners are quoted in ``docs/benchmarks.md``
with their sources; this harness computes ours only.
"""

from __future__ import annotations

import csv
import json
import logging
import time
from pathlib import Path
from typing import Any

from planner_core.errors import PlannerError
from planner_core.map.building import Scenario
from planner_core.mission import plan_mission
from planner_core.tasks import COLLISION_MODELS, SolverOptions, Trajectory

logger = logging.getLogger(__name__)

TPCAP_DIR = Path(__file__).resolve().parents[2] / "scenarios" / "tpcap"
# A refusal's message, cut to this many characters in the table (the JSON rows keep it whole).
REASON_CHARS = 400


def write_tpcap_csv(path: Path, trajectory: Trajectory, offset: tuple[float, float] = (0.0, 0.0)) -> Path:
    """The trajectory as TPCAP's evaluator reads it: ``time,x,y,heading`` per node, shifted by ``offset`` back to the case's frame."""
    path.parent.mkdir(parents=True, exist_ok=True)
    dx, dy = offset
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["time", "x", "y", "heading"])
        writer.writerows(
            (t, x + dx, y + dy, heading) for t, x, y, heading in zip(trajectory.t, trajectory.x, trajectory.y, trajectory.theta)
        )
    return path


def run_tpcap_bench(
    out_dir: Path | None = None,
    *,
    cases_dir: Path = TPCAP_DIR,
    names: list[str] | None = None,
    collision_models: tuple[str, ...] = COLLISION_MODELS,
) -> list[dict[str, Any]]:
    """One row per case and collision model; with ``out_dir``, a CSV per case and model that has a trajectory
    (``caseNN.csv`` for the rectangle model, ``caseNN-disc.csv`` for the disc)."""
    rows = []
    for path in sorted(cases_dir.glob("case*.json")):
        if names is not None and path.stem not in names:
            continue
        scenario, offset = _in_local_frame(json.loads(path.read_text()))
        for model in collision_models:
            rows.append(_case_row(path, scenario, offset, model, out_dir))
    return rows


def _in_local_frame(case: dict[str, Any]) -> tuple[Scenario, tuple[float, float]]:
    """The case moved so that its floor's lower-left corner is the origin, and the shift to undo.

    TPCAP's cases 13-15 sit about 1e9 m from the origin, where the planner's 1e-9 m tolerances and
    the GVD's Voronoi diagram lose their meaning (every plan was refused: the poses "cannot reach
    the GVD"); a move of the frame changes nothing else.
    """
    bounds = case["floors"][0]["bounds"]
    dx, dy = bounds["x_min"], bounds["y_min"]

    def moved(point: list[float]) -> list[float]:
        return [point[0] - dx, point[1] - dy]

    for floor in case["floors"]:
        b = floor["bounds"]
        floor["bounds"] = {"x_min": b["x_min"] - dx, "y_min": b["y_min"] - dy, "x_max": b["x_max"] - dx, "y_max": b["y_max"] - dy}
        for obstacle in floor["obstacles"]:
            if "rect" in obstacle:
                x0, y0, x1, y1 = obstacle["rect"]
                obstacle["rect"] = [*moved([x0, y0]), *moved([x1, y1])]
            else:
                obstacle["polygon"] = [moved(point) for point in obstacle["polygon"]]
    for key in ("start", "goal"):
        pose = case["mission"][key]
        pose["x"], pose["y"] = moved([pose["x"], pose["y"]])
    return Scenario.model_validate(case), (dx, dy)


def _case_row(path: Path, scenario: Scenario, offset: tuple[float, float], model: str, out_dir: Path | None) -> dict[str, Any]:
    """One case planned with one collision model: how far it got, and its CSV."""
    cpu_started, wall_started = time.process_time(), time.perf_counter()
    row: dict[str, Any] = {"case": path.stem, "model": model}
    try:
        assert scenario.mission is not None, f"{path.name} has no mission"
        solver = SolverOptions(collision_model=model)
        result = plan_mission(scenario.building(), scenario.mission, vehicle=scenario.vehicle, solver=solver)
    except PlannerError as error:
        reasons = getattr(error, "reasons", None) or []  # an exit plan's, e.g. the passage too narrow for the disc
        row.update(status="refused", reason=f"{type(error).__name__}: {error}" + (f" ({reasons[0]})" if reasons else ""))
    else:
        floor = result.floors[0]
        verification = floor.verification
        row.update(
            status=floor.status,
            j_star_s=None if floor.j_star is None else round(floor.j_star, 2),
            cpu_s=round(floor.cpu_time_s, 2),
            verified=bool(verification and verification.passed),
            min_clearance_m=None if verification is None else round(verification.min_clearance_m, 3),
            reason=floor.message,
        )
        if out_dir is not None and floor.trajectory is not None:
            name = path.stem if model == "rectangle" else f"{path.stem}-{model}"
            row["csv"] = str(write_tpcap_csv(out_dir / f"{name}.csv", floor.trajectory, offset))
    row["wall_s"] = round(time.perf_counter() - wall_started, 2)
    row["process_cpu_s"] = round(time.process_time() - cpu_started, 2)
    logger.info("%s (%s): %s", path.stem, model, row["status"])
    return row


def tpcap_table_rows(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The rows for a text table: refusals cut to ``REASON_CHARS``."""
    return [{**row, "reason": (row.get("reason") or "")[:REASON_CHARS]} for row in rows]

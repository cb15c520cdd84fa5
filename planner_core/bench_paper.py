"""The paper's Sec. IV in one run: Table II, per-floor J*/CPU, method comparison, Monte Carlo, peer.

``run_paper_bench`` (behind ``agv-planner bench paper``) writes ``DIR/paper.json``,
``DIR/paper.md`` and PNG figures (:mod:`planner_core.figures`):

* ``table2``: every exit option of both scenarios (paper, Table II);
* ``per_floor``: every driven floor of the chosen plans, solved by ``hierarchical`` (M0),
  ``direct`` (M1) and ``two-stage`` (M2), with the certified :mod:`planner_core.lower_bound`
  (the paper's Table "J*/CPU time" and its method comparison on Scenario 2 level 3);
* ``monte_carlo`` (paper, Table III): Gaussian perturbations of the start of Scenario 2 level 3,
  the leg that starts at the mission start: ``x0, y0`` with 3-sigma 0.25 m, ``theta0, phi0`` with
  3-sigma 0.16 rad, one seeded sample set shared by every method. A sample whose footprint
  centre lands outside the free space of the inflated map (the planner would refuse it as
  ``infeasible``), or whose ``|phi0|`` exceeds the steering limit, is redrawn, and the redraws are
  counted by reason (we redraw rather than clip so the distribution stays the paper's Gaussian,
  truncated to feasible starts). Success = status ``optimal`` and the verifier passed;
* ``peers``: OMPL (:mod:`planner_core.peers.ompl_peer`) on the same floors.

Departures from the paper: its maps are blank in the source, so ours are rebuilt from its text
and absolute ``J*`` differ; our exit selection runs on our maps, so Scenario 2's chosen plan may
not be the paper's (1, 1). Solves run in parallel in a spawn process pool (``workers``), each
task's CPU time is that worker's process CPU time for the solve. The paper does not say how many
Monte Carlo trials it ran; we default to 200 (``quick``: 20).
"""

from __future__ import annotations

import datetime as dt
import json
import logging
import math
import multiprocessing
import os
import platform
import time
from collections import Counter
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from planner_core import figures
from planner_core.building import load_scenario
from planner_core.exits import select_exits
from planner_core.floor_map import inflation_radius_m, prepare_floor
from planner_core.floor_task import FloorTask
from planner_core.gvd import floor_gvd
from planner_core.hierarchical import METHODS
from planner_core.lower_bound import floor_lower_bound
from planner_core.mission import prepare_mission, solve_floor
from planner_core.peers import ompl_peer
from planner_core.vehicle import VehicleProfile

logger = logging.getLogger(__name__)

SCENARIOS_DIR = Path(__file__).resolve().parent.parent / "scenarios"
PAPER_SCENARIOS = ("scenario-1", "scenario-2")
MONTE_CARLO_SCENARIO = "scenario-2"
POSITION_THREE_SIGMA_M = 0.25
ANGLE_THREE_SIGMA_RAD = 0.16
MAX_DRAWS_PER_SAMPLE = 1000
DEFAULT_SAMPLES, QUICK_SAMPLES = 200, 20
DEFAULT_PEER_BUDGET_S, QUICK_PEER_BUDGET_S = 5.0, 1.0

PAPER_J_STAR_S = {("scenario-1", 1): 10.76, ("scenario-1", 2): 24.92, ("scenario-1", 3): 13.42, ("scenario-2", 1): 16.94, ("scenario-2", 3): 39.67}
PAPER_CPU_S = {("scenario-1", 1): 0.86, ("scenario-1", 2): 2.82, ("scenario-1", 3): 1.03, ("scenario-2", 1): 1.62, ("scenario-2", 3): 0.92}
PAPER_COMPARISON_S = {"hierarchical": 39.67, "direct": 40.92, "two-stage": 41.5}
PAPER_SUCCESS_RATE = {"hierarchical": 0.896, "direct": 0.725, "two-stage": 0.323}


class TextProgress:
    """A plain-text progress bar redrawn in place on ``stream`` (nothing when ``stream`` is None)."""

    def __init__(self, total: int, stream: TextIO | None, width: int = 30) -> None:
        self.total, self.done, self.stream, self.width = total, 0, stream, width
        self.started = time.monotonic()

    def advance(self, note: str) -> None:
        self.done += 1
        if self.stream is None:
            return
        filled = int(self.width * self.done / max(self.total, 1))
        elapsed_s = time.monotonic() - self.started
        self.stream.write(f"\r[{'#' * filled}{'.' * (self.width - filled)}] {self.done}/{self.total} {elapsed_s:6.0f} s  {note:<40.40}")
        if self.done == self.total:
            self.stream.write("\n")
        self.stream.flush()


# machine -----------------------------------------------------------------------------------------


def machine_info() -> dict:
    """CPU model, cores, Python, CasADi and IPOPT versions (IPOPT's from CasADi's bundled library)."""
    import casadi

    cpu = platform.processor() or "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    libraries = sorted(Path(casadi.__file__).parent.glob("libipopt.so.*.*.*")) + sorted(Path(casadi.__file__).parent.glob("libipopt*.dylib"))
    ipopt = libraries[-1].name.split(".so.")[-1] if libraries else "unknown"
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "casadi": casadi.__version__,
        "ipopt": ipopt,
        "platform": platform.platform(),
    }


# Monte Carlo samples ------------------------------------------------------------------------------


def draw_monte_carlo_starts(task: FloorTask, floor_map: Any, samples: int, seed: int) -> tuple[list[dict], dict]:
    """``samples`` perturbed starts of ``task`` (Table III) and the redraw counts by reason."""
    vehicle = VehicleProfile.model_validate(task.vehicle)
    rng = np.random.default_rng(seed)
    start = task.start
    heading_rad = start.heading or 0.0
    redraws = Counter({"obstacle": 0, "steering_limit": 0})
    starts = []
    for _ in range(samples):
        for _draw in range(MAX_DRAWS_PER_SAMPLE):
            dx, dy = rng.normal(0.0, POSITION_THREE_SIGMA_M / 3.0, 2)
            d_heading, d_phi = rng.normal(0.0, ANGLE_THREE_SIGMA_RAD / 3.0, 2)
            x_m, y_m, theta_rad, phi_rad = start.x + dx, start.y + dy, heading_rad + d_heading, start.phi + d_phi
            if abs(phi_rad) > vehicle.phi_max_rad:
                redraws["steering_limit"] += 1
                continue
            if not bool(floor_map.is_free(np.array([vehicle.footprint_centre(x_m, y_m, theta_rad)]))[0]):
                redraws["obstacle"] += 1
                continue
            starts.append({"x": float(x_m), "y": float(y_m), "heading": float(theta_rad), "phi": float(phi_rad)})
            break
        else:
            raise RuntimeError(f"no feasible perturbed start in {MAX_DRAWS_PER_SAMPLE} draws")
    return starts, {**redraws, "total": sum(redraws.values())}


# workers ------------------------------------------------------------------------------------------


def _quiet_worker() -> None:
    """IPOPT's banner and OMPL's exit messages go to the worker's stdout/stderr: send them nowhere."""
    null = os.open(os.devnull, os.O_WRONLY)
    os.dup2(null, 1)
    os.dup2(null, 2)


def _run_job(kind: str, task: dict, options: dict) -> dict:
    """One job in a worker: a floor solve or a peer plan (plain data both ways)."""
    try:
        if kind == "solve":
            return solve_floor(task)
        return ompl_peer.plan_floor(task, **options)
    except Exception as error:  # one broken task must not sink the whole benchmark
        return {"status": "error", "success": False, "message": f"{type(error).__name__}: {error}"}


def _run_jobs(jobs: list[tuple[str, dict, dict, str]], workers: int, progress: TextProgress) -> list[dict]:
    """Run ``(kind, task, options, note)`` jobs in a spawn process pool; results in job order."""
    results: list[dict | None] = [None] * len(jobs)
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=workers, mp_context=context, initializer=_quiet_worker) as pool:
        futures = {pool.submit(_run_job, kind, task, options): index for index, (kind, task, options, _) in enumerate(jobs)}
        for future in as_completed(futures):
            index = futures[future]
            results[index] = future.result()
            progress.advance(jobs[index][3])
    return results  # type: ignore[return-value]


# tables -----------------------------------------------------------------------------------------


def _table2_rows(name: str, scenario: Any, selection: Any) -> list[dict]:
    start, goal = scenario.mission.start, scenario.mission.goal
    return [
        {
            "scenario": name,
            "case": option.case,
            "start": {"level": start.level, "x": start.x, "y": start.y},
            "end": {"level": goal.level, "x": goal.x, "y": goal.y},
            "length_m": option.length_m,
            "openness": option.openness,
            "exits": list(option.exits),
            "pareto_optimal": option.pareto_optimal,
            "chosen": option.case == selection.chosen,
        }
        for option in selection.options
    ]


def _floor_row(name: str, task: FloorTask, method: str, result: dict, bound_s: float) -> dict:
    stages = result.get("stages") or []
    j_star = result.get("j_star")
    verification = result.get("verification") or {}
    return {
        "scenario": name,
        "level": task.level,
        "method": method,
        "status": result.get("status"),
        "j_star": j_star,
        "cpu_time_s": result.get("cpu_time_s"),
        "wall_time_s": result.get("wall_time_s"),
        "iterations": sum(stage["iterations"] for stage in stages),
        "stage_iterations": [stage["iterations"] for stage in stages],
        "verified": bool(verification.get("passed")),
        "lower_bound_s": bound_s,
        "j_star_over_lower_bound": j_star / bound_s if j_star is not None and bound_s > 0 else None,
    }


def _is_success(result: dict) -> bool:
    return result.get("status") == "optimal" and bool((result.get("verification") or {}).get("passed"))


def _monte_carlo_summary(results: list[dict]) -> dict:
    cpu_s = np.array([result.get("cpu_time_s", math.nan) for result in results], dtype=float)
    j_star = np.array([result["j_star"] for result in results if _is_success(result)], dtype=float)
    successes = sum(_is_success(result) for result in results)
    return {
        "success_rate": successes / len(results) if results else None,
        "successes": successes,
        "cpu_time_s_median": float(np.nanmedian(cpu_s)) if len(cpu_s) else None,
        "cpu_time_s_p95": float(np.nanpercentile(cpu_s, 95)) if len(cpu_s) else None,
        "j_star_median": float(np.median(j_star)) if len(j_star) else None,
        "statuses": dict(Counter(str(result.get("status")) for result in results)),
    }


def markdown_table(headers: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    """A GitHub-flavoured Markdown table."""
    lines = ["| " + " | ".join(headers) + " |", "|" + "|".join("---" for _ in headers) + "|"]
    lines += ["| " + " | ".join(_cell(value) for value in row) + " |" for row in rows]
    return "\n".join(lines)


def _cell(value: Any) -> str:
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else ""
    if isinstance(value, float):
        return f"{value:.2f}" if abs(value) >= 0.01 or value == 0 else f"{value:.3g}"
    return str(value)


def _pose_text(pose: dict) -> str:
    return f"L{pose['level']} ({pose['x']:g}, {pose['y']:g})"


def render_markdown(report: dict) -> str:
    """``paper.md``: every table of the report in Markdown."""
    machine = report["machine"]
    out = [
        "# Paper reproduction",
        "",
        f"Generated {report['date']} on {machine['cpu']} ({machine['cores']} cores), Python {machine['python']}, "
        f"CasADi {machine['casadi']}, IPOPT {machine['ipopt']}; {report['settings']['workers']} workers"
        + (", quick run" if report["settings"]["quick"] else "") + ".",
        "",
        "## Table II: exit plans",
        "",
        markdown_table(
            ["Scenario", "Case", "Start", "End", "Length [m]", "Openness", "Exits", "Pareto", "Chosen"],
            [[row["scenario"], row["case"], _pose_text(row["start"]), _pose_text(row["end"]), f"{row['length_m']:.4f}",
              f"{row['openness']:.4f}", "(" + ", ".join(row["exits"]) + ")", row["pareto_optimal"], row["chosen"]]
             for row in report["table2"]],
        ),
        "",
        "## Per floor: J*, CPU time, iterations and the certified lower bound",
        "",
        markdown_table(
            ["Scenario", "Level", "Method", "Status", "J* [s]", "CPU [s]", "Iterations", "Lower bound [s]", "J*/bound", "Paper J* [s]", "Paper CPU [s]"],
            [[row["scenario"], row["level"], row["method"], row["status"], row["j_star"], row["cpu_time_s"],
              "+".join(map(str, row["stage_iterations"])) or "0", row["lower_bound_s"], row["j_star_over_lower_bound"],
              PAPER_J_STAR_S.get((row["scenario"], row["level"])) if row["method"] == "hierarchical" else None,
              PAPER_CPU_S.get((row["scenario"], row["level"])) if row["method"] == "hierarchical" else None]
             for row in report["per_floor"]],
        ),
        "",
    ]
    comparison = [row for row in report["per_floor"] if row["scenario"] == MONTE_CARLO_SCENARIO and row["level"] == report["monte_carlo"]["level"]]
    reference_s = next((row["j_star"] for row in comparison if row["method"] == "hierarchical"), None)
    if comparison:
        out += [
            f"## Method comparison: {MONTE_CARLO_SCENARIO} level {report['monte_carlo']['level']} (paper: 39.67 / 40.92 / 41.5 s)",
            "",
            markdown_table(
                ["Method", "Status", "J* [s]", "J* / J*(M0)", "Paper J* [s]", "Paper ratio", "CPU [s]"],
                [[row["method"], row["status"], row["j_star"],
                  row["j_star"] / reference_s if row["j_star"] and reference_s else None,
                  PAPER_COMPARISON_S.get(row["method"]),
                  PAPER_COMPARISON_S.get(row["method"], math.nan) / PAPER_COMPARISON_S["hierarchical"],
                  row["cpu_time_s"]] for row in comparison],
            ),
            "",
        ]
    monte_carlo = report["monte_carlo"]
    redraws = monte_carlo["redraws"]
    out += [
        f"## Monte Carlo (Table III): {monte_carlo['scenario']} level {monte_carlo['level']}, {monte_carlo['samples']} samples, seed {monte_carlo['seed']}",
        "",
        f"Redrawn starts: {redraws['total']} ({redraws['obstacle']} into an obstacle, {redraws['steering_limit']} beyond the steering limit).",
        "",
        markdown_table(
            ["Method", "Success rate", "Paper", "Median CPU [s]", "p95 CPU [s]", "Median J* [s]", "Statuses"],
            [[method, f"{100 * summary['success_rate']:.1f} %", f"{100 * PAPER_SUCCESS_RATE[method]:.1f} %" if method in PAPER_SUCCESS_RATE else None,
              summary["cpu_time_s_median"], summary["cpu_time_s_p95"], summary["j_star_median"],
              ", ".join(f"{k} {v}" for k, v in sorted(summary["statuses"].items()))]
             for method, summary in monte_carlo["methods"].items()],
        ),
        "",
        "## Peer: OMPL Reeds-Shepp " + report["peers"]["ompl"]["planner"],
        "",
    ]
    peer = report["peers"]["ompl"]
    if not peer["available"]:
        out += ["OMPL is not installed here (`pip install 'agv-planner[peer]'`), so the peer did not run.", ""]
    else:
        out += [
            f"Time budget {peer['time_budget_s']:g} s per floor (wall), seed {peer['seed']}. Duration = exact S-curve per cusp-free "
            "piece under the same v/a/jerk limits; Reeds-Shepp paths ignore the steering-rate limit, so it is optimistic for the peer.",
            "",
            markdown_table(
                ["Scenario", "Level", "Success", "Planning time [s]", "Path [m]", "Cusps", "Duration [s]", "Ours J* [s]", "Lower bound [s]"],
                [[row["scenario"], row["level"], row["success"], row.get("planning_time_s"), row.get("path_length_m"), row.get("cusps"),
                  row.get("duration_s"), row.get("ours_j_star"), row.get("lower_bound_s")] for row in peer["rows"]],
            ),
            "",
        ]
    out += ["Figures: " + ", ".join(f"`{name}`" for name in report["figures"]), ""]
    return "\n".join(out)


# the run ----------------------------------------------------------------------------------------


def _floor_figure_data(building: Any, task: FloorTask, result: dict | None) -> dict:
    floor_map = prepare_floor(building.floor(task.level), task.inflation_radius_m)
    gvd = floor_gvd(floor_map)
    return {
        "level": task.level,
        "bounds": task.bounds,
        "raw_parts": task.raw_parts,
        "inflated_parts": task.inflated_parts,
        "gvd_positions": gvd.positions.tolist(),
        "gvd_edges": gvd.edges.tolist(),
        "leg_path": task.path,
        "vehicle": task.vehicle,
        "trajectory": (result or {}).get("trajectory"),
        "status": (result or {}).get("status"),
        "j_star": (result or {}).get("j_star"),
    }


def run_paper_bench(
    out_dir: str | Path,
    *,
    quick: bool = False,
    seed: int = 0,
    samples: int | None = None,
    workers: int | None = None,
    progress: TextIO | None = None,
    scenarios: Sequence[str] = PAPER_SCENARIOS,
    methods: Sequence[str] = METHODS,
    peer_budget_s: float | None = None,
    scenarios_dir: str | Path = SCENARIOS_DIR,
) -> dict:
    """Run the paper's benchmark; write ``paper.json``, ``paper.md`` and PNGs to ``out_dir``; return the report."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    samples = samples if samples is not None else (QUICK_SAMPLES if quick else DEFAULT_SAMPLES)
    workers = workers or os.cpu_count() or 1
    peer_budget_s = peer_budget_s if peer_budget_s is not None else (QUICK_PEER_BUDGET_S if quick else DEFAULT_PEER_BUDGET_S)
    started = time.monotonic()

    loaded = {name: load_scenario(Path(scenarios_dir) / f"{name}.json") for name in dict.fromkeys([*scenarios, MONTE_CARLO_SCENARIO])}
    table2, plans = [], {}
    for name in scenarios:
        scenario = loaded[name]
        selection = select_exits(scenario.building(), scenario.mission, vehicle=scenario.vehicle, openness=scenario.openness)
        table2 += _table2_rows(name, scenario, selection)
        for method in methods:
            plans[name, method] = prepare_mission(
                scenario.building(), scenario.mission, vehicle=scenario.vehicle, method=method, openness=scenario.openness
            )

    mc_scenario = loaded[MONTE_CARLO_SCENARIO]
    mc_plan = prepare_mission(mc_scenario.building(), mc_scenario.mission, vehicle=mc_scenario.vehicle, openness=mc_scenario.openness)
    mc_task = next(task for task in mc_plan.floor_tasks if task.level == mc_scenario.mission.start.level)
    mc_floor_map = prepare_floor(mc_scenario.building().floor(mc_task.level), mc_task.inflation_radius_m)
    mc_starts, redraws = draw_monte_carlo_starts(mc_task, mc_floor_map, samples, seed)

    jobs: list[tuple[str, dict, dict, str]] = []
    for (name, method), plan in plans.items():
        jobs += [("solve", task.model_dump(), {}, f"{name} L{task.level} {method}") for task in plan.floor_tasks]
    for method in methods:
        for number, start in enumerate(mc_starts):
            task = mc_task.model_copy(update={"method": method, "start": mc_task.start.model_copy(update=start)})
            jobs.append(("solve", task.model_dump(), {}, f"Monte Carlo {method} #{number + 1}"))
    peer_tasks = [(name, task) for name in scenarios for task in plans[name, methods[0]].floor_tasks]
    if ompl_peer.OMPL_AVAILABLE:
        jobs += [("peer", task.model_dump(), {"time_budget_s": peer_budget_s, "seed": seed}, f"OMPL {name} L{task.level}") for name, task in peer_tasks]
    logger.info("paper bench: %d jobs on %d workers", len(jobs), workers)
    results = _run_jobs(jobs, workers, TextProgress(len(jobs), progress))

    cursor = 0
    per_floor, solved = [], {}
    bounds_s = {}
    for (name, method), plan in plans.items():
        for task in plan.floor_tasks:
            if (name, task.level) not in bounds_s:
                bounds_s[name, task.level] = floor_lower_bound(task).time_s
            solved[name, task.level, method] = results[cursor]
            per_floor.append(_floor_row(name, task, method, results[cursor], bounds_s[name, task.level]))
            cursor += 1
    mc_results = {}
    for method in methods:
        mc_results[method] = results[cursor : cursor + samples]
        cursor += samples
    peer_rows = []
    if ompl_peer.OMPL_AVAILABLE:
        for (name, task), result in zip(peer_tasks, results[cursor:]):
            ours = solved.get((name, task.level, "hierarchical"), {})
            peer_rows.append({"scenario": name, **{k: v for k, v in result.items() if k != "path"},
                              "ours_j_star": ours.get("j_star"), "lower_bound_s": bounds_s[name, task.level]})

    figure_names = []
    for name in scenarios:
        building = loaded[name].building()
        plan = plans[name, methods[0]]
        floors = [_floor_figure_data(building, task, solved.get((name, task.level, "hierarchical"))) for task in plan.floor_tasks]
        figures.plot_floors(out_dir / f"{name}-floors.png", title=f"{name}: GVD, chosen plan {tuple(plan.exits)}, trajectories", floors=floors)
        trajectories = {f"level {floor['level']}": floor["trajectory"] for floor in floors if floor["trajectory"]}
        figures.plot_profiles(out_dir / f"{name}-profiles.png", title=f"{name}: states and controls (hierarchical)", trajectories=trajectories)
        figure_names += [f"{name}-floors.png", f"{name}-profiles.png"]
    figures.plot_pareto(out_dir / "pareto.png", options_by_scenario={name: [row for row in table2 if row["scenario"] == name] for name in scenarios})
    figure_names.append("pareto.png")
    if MONTE_CARLO_SCENARIO in scenarios:
        by_method = {method: solved[MONTE_CARLO_SCENARIO, mc_task.level, method]["trajectory"] for method in methods
                     if (solved.get((MONTE_CARLO_SCENARIO, mc_task.level, method)) or {}).get("trajectory")}
        figures.plot_method_comparison(
            out_dir / "method-comparison.png",
            title=f"{MONTE_CARLO_SCENARIO} level {mc_task.level}: methods compared",
            floor=_floor_figure_data(mc_scenario.building(), mc_task, None),
            trajectories=by_method,
            statuses={method: str(solved[MONTE_CARLO_SCENARIO, mc_task.level, method].get("status")) for method in by_method},
        )
        figure_names.append("method-comparison.png")

    report = {
        "machine": machine_info(),
        "date": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
        "settings": {"quick": quick, "seed": seed, "samples": samples, "workers": workers, "methods": list(methods),
                     "scenarios": list(scenarios), "peer_budget_s": peer_budget_s, "wall_time_s": None},
        "table2": table2,
        "per_floor": per_floor,
        "monte_carlo": {
            "scenario": MONTE_CARLO_SCENARIO,
            "level": mc_task.level,
            "exits": mc_plan.exits,
            "samples": samples,
            "seed": seed,
            "three_sigma": {"x_m": POSITION_THREE_SIGMA_M, "y_m": POSITION_THREE_SIGMA_M,
                            "theta_rad": ANGLE_THREE_SIGMA_RAD, "phi_rad": ANGLE_THREE_SIGMA_RAD},
            "redraws": redraws,
            "nominal_start": mc_task.start.model_dump(),
            "starts": mc_starts,
            "methods": {method: _monte_carlo_summary(mc_results[method]) for method in methods},
        },
        "peers": {
            "ompl": {
                "available": ompl_peer.OMPL_AVAILABLE,
                "planner": "rrtstar",
                "time_budget_s": peer_budget_s,
                "seed": seed,
                "rows": peer_rows,
            }
        },
        "figures": figure_names,
    }
    report["settings"]["wall_time_s"] = time.monotonic() - started
    (out_dir / "paper.json").write_text(json.dumps(report, indent=1))
    (out_dir / "paper.md").write_text(render_markdown(report))
    return report


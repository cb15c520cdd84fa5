"""The paper's Monte Carlo test (Sec. IV, Table III): perturbed starts and their per-method summary.

The starts perturb Scenario 2's first leg (the one that starts at the mission start) with
Gaussian noise: ``x0, y0`` with 3-sigma 0.25 m, ``theta0, phi0`` with 3-sigma 0.16 rad, one
seeded sample set shared by every method. A sample whose footprint centre lands outside the free
space of the inflated map (the planner would refuse it as ``infeasible``), or whose ``|phi0|``
exceeds the steering limit, is redrawn and counted by reason: redrawing rather than clipping keeps
the paper's Gaussian, truncated to feasible starts. Success = status ``optimal`` and the verifier
passed. The paper does not say how many trials it ran; we default to 200 (``quick``: 20).
"""

from __future__ import annotations

import math
from collections import Counter
from typing import Any

import numpy as np

from planner_core.tasks import FloorTask
from planner_core.vehicle import VehicleProfile

MONTE_CARLO_SCENARIO = "scenario-2"
POSITION_THREE_SIGMA_M = 0.25
ANGLE_THREE_SIGMA_RAD = 0.16
MAX_DRAWS_PER_SAMPLE = 1000
DEFAULT_SAMPLES, QUICK_SAMPLES = 200, 20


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


def is_success(result: dict) -> bool:
    """A Monte Carlo success: status ``optimal`` and the verifier passed."""
    return result.get("status") == "optimal" and bool((result.get("verification") or {}).get("passed"))


def monte_carlo_summary(results: list[dict]) -> dict:
    """One method's Table III row: success rate, CPU median and p95, median J*, statuses."""
    cpu_s = np.array([result.get("cpu_time_s", math.nan) for result in results], dtype=float)
    j_star = np.array([result["j_star"] for result in results if is_success(result)], dtype=float)
    successes = sum(is_success(result) for result in results)
    return {
        "success_rate": successes / len(results) if results else None,
        "successes": successes,
        "cpu_time_s_median": float(np.nanmedian(cpu_s)) if len(cpu_s) else None,
        "cpu_time_s_p95": float(np.nanpercentile(cpu_s, 95)) if len(cpu_s) else None,
        "j_star_median": float(np.median(j_star)) if len(j_star) else None,
        "statuses": dict(Counter(str(result.get("status")) for result in results)),
    }

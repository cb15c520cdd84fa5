"""Pareto front of exit plans and the rules that pick one (paper, Definition 1 and Algorithm 1, ``Pareto``).

Objectives: minimise length ``L``, maximise openness ``P_O``; a plan is on the front when no other
is at least as short and as open and strictly better in one. Departure: "at least" and "strictly"
allow :data:`OBJECTIVE_TOLERANCE` (relative), so that a plan much longer but one rounding error more
open is not a trade-off. Rules: ``utopia`` (default; min-max normalised, nearest the shortest-and-
most-open point; on Table II's numbers it picks (1, 2) in Scenario 1 and (1, 1) in Scenario 2,
as the paper does), ``weighted``
(smallest ``w_length * L_norm + w_openness * (1 - P_O_norm)``), ``shortest`` and ``most-open``
(ties broken by the other objective).
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

Rule = Literal["utopia", "weighted", "shortest", "most-open", "fastest"]
OBJECTIVE_TOLERANCE = 1e-9


def tolerance(values: np.ndarray | float) -> np.ndarray | float:
    """The rounding allowance for objective values of this size."""
    return OBJECTIVE_TOLERANCE * (1.0 + np.abs(values))


class RuleWeights(BaseModel):
    """Weights of the ``weighted`` rule on the normalised objectives."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, strict=True)

    length: float = Field(0.5, ge=0)
    openness: float = Field(0.5, ge=0)


def pareto_mask(lengths_m: np.ndarray, openness: np.ndarray) -> np.ndarray:
    """Mask of the non-dominated plans (minimise length, maximise openness)."""
    lengths_m, openness = np.asarray(lengths_m, dtype=float), np.asarray(openness, dtype=float)
    length_tol, openness_tol = tolerance(lengths_m)[:, None], tolerance(openness)[:, None]
    # Row i is plan i, column j a plan that might dominate it.
    no_worse = (lengths_m[None, :] <= lengths_m[:, None] + length_tol) & (openness[None, :] >= openness[:, None] - openness_tol)
    better = (lengths_m[None, :] < lengths_m[:, None] - length_tol) | (openness[None, :] > openness[:, None] + openness_tol)
    dominated = np.any(no_worse & better, axis=1)
    return ~dominated


def choose(
    lengths_m: np.ndarray,
    openness: np.ndarray,
    rule: Rule = "utopia",
    weights: RuleWeights | None = None,
    times_s: np.ndarray | None = None,
) -> int:
    """Index of the plan the rule picks: a member of the Pareto front, except for ``fastest``, which
    takes the least estimated mission time ``times_s`` among all the plans (ties: the shorter)."""
    lengths_m, openness = np.asarray(lengths_m, dtype=float), np.asarray(openness, dtype=float)
    if lengths_m.size == 0:
        raise ValueError("no plans to choose from")
    if rule == "fastest":
        if times_s is None:
            raise ValueError("rule 'fastest' needs the plans' estimated times")
        times = np.asarray(times_s, dtype=float)
        return int(min(range(len(times)), key=lambda i: (times[i], lengths_m[i])))
    front = np.flatnonzero(pareto_mask(lengths_m, openness))
    front_lengths, front_openness = lengths_m[front], openness[front]
    if rule == "shortest":
        keys = list(zip(front_lengths, -front_openness))
    elif rule == "most-open":
        keys = list(zip(-front_openness, front_lengths))
    else:
        length_norm = _normalise(front_lengths)
        closedness_norm = 1.0 - _normalise(front_openness)
        if rule == "utopia":
            score = np.hypot(length_norm, closedness_norm)
        elif rule == "weighted":
            w = weights or RuleWeights()
            score = w.length * length_norm + w.openness * closedness_norm
        else:
            raise ValueError(f"unknown rule '{rule}'")
        keys = list(zip(score, front_lengths))
    best = min(range(len(front)), key=lambda i: keys[i])
    return int(front[best])


def _normalise(values: np.ndarray) -> np.ndarray:
    """Min-max scaling to [0, 1]; a constant objective maps to 0 (it decides nothing)."""
    span = float(values.max() - values.min())
    if span <= float(tolerance(values).max()) or not math.isfinite(span):
        return np.zeros_like(values)
    return (values - values.min()) / span

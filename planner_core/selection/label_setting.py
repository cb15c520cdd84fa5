"""Exact Pareto search over exit plans for tall buildings, where enumeration is impossible.

A plan is a path through states ``(stage, connector)``: 30 levels with 6 lifts allow 6^29 plans.
Each state keeps the labels ``(length L, openness sum S, node count n)`` that no other label there
dominates, which is safe because every ``O_i >= 0``; :data:`_SUM_TOLERANCE` lets the same legs
summed in another order prune each other. Beyond the paper (its Table II lists every plan): a
backward pass bounds each label's final length (``L + h``) and mean openness (the best completion
``G(mu)`` on a grid of ``mu``), and a label that a completed plan beats on both is dropped. What
reaches the goal is filtered to the (length, P_O) front. Labels can still grow exponentially with
the levels, so the search counts its dominance comparisons and raises :class:`SearchTooLargeError`
beyond ``comparison_limit`` (:data:`COMPARISON_LIMIT`) rather than hold a request without end.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planner_core.errors import SearchTooLargeError
from planner_core.selection.legs import GOAL, START, LegCost, LegTable, PlanValue, evaluate, plans_total
from planner_core.selection.openness import openness_from_sum
from planner_core.selection.pareto import pareto_mask, tolerance

_SUM_TOLERANCE = 1e-9
_GRID_SIZE = 65
COMPARISON_LIMIT = 10_000_000


@dataclass(frozen=True)
class Label:
    """A partial plan's objectives and the connectors it used."""

    length_m: float
    openness_sum_m: float
    node_count: int
    exits: tuple[str, ...]

    def dominates(self, other: Label) -> bool:
        """Weak dominance: no worse in any of the three components (up to rounding of the sums).

        A label through no node dominates only another such label: completed through no node
        either, it ends closed (openness -1), below any plan through nodes, even closed ones.
        """
        return (
            self.length_m <= other.length_m + _SUM_TOLERANCE
            and self.openness_sum_m >= other.openness_sum_m - _SUM_TOLERANCE
            and self.node_count <= other.node_count
            and (self.node_count > 0 or other.node_count == 0)
        )


@dataclass(frozen=True)
class Completions:
    """For one state: the shortest completion and, per grid ``mu``, the completion maximising ``s - mu c``."""

    shortest: tuple[float, float, int] | None  # (length, s, c) or None when the goal is unreachable
    best_value: np.ndarray  # G(mu) on the grid; -inf when unreachable
    best: list[tuple[float, float, int]]  # (length, s, c) of the maximiser at each mu


def _leg_or_stay(table: LegTable, index: int, arrival: str, departure: str) -> LegCost | str | None:
    """The leg's cost, its failure reason, or None for staying in the same connector."""
    return None if arrival == departure else table.leg(index, arrival, departure)


def _backward_completions(table: LegTable, grid: np.ndarray) -> list[dict[str, Completions]]:
    """``result[i][state]``: completions from the state reached after stage ``i`` to the goal."""
    last = len(table.chain) - 1
    after: list[dict[str, Completions]] = [{} for _ in table.chain]
    after[last][GOAL] = Completions((0.0, 0.0, 0), np.zeros_like(grid), [(0.0, 0.0, 0)] * len(grid))
    for index in range(last - 1, -1, -1):
        for state in table.departures(index):
            shortest: tuple[float, float, int] | None = None
            best_value = np.full_like(grid, -np.inf)
            best: list[tuple[float, float, int]] = [(math.inf, 0.0, 0)] * len(grid)
            for following, completion in after[index + 1].items():
                cost = _leg_or_stay(table, index + 1, state, following)
                if isinstance(cost, str) or completion.shortest is None:
                    continue
                leg = (0.0, 0.0, 0) if cost is None else (cost.path.length_m, cost.openness_sum_m, cost.node_count)
                length = leg[0] + completion.shortest[0]
                if shortest is None or length < shortest[0]:
                    shortest = (length, leg[1] + completion.shortest[1], leg[2] + completion.shortest[2])
                value = leg[1] - grid * leg[2] + completion.best_value
                better = np.flatnonzero(value > best_value)
                best_value[better] = value[better]
                for k in better:
                    length_k, s_k, c_k = completion.best[k]
                    best[k] = (leg[0] + length_k, leg[1] + s_k, leg[2] + c_k)
            after[index][state] = Completions(shortest, best_value, best)
    return after


class _Incumbents:
    """The (length, mean O_i) front of the completed plans found so far, to prune labels against."""

    def __init__(self) -> None:
        self.front: list[tuple[float, float]] = []

    def add(self, length_m: float, openness_sum_m: float, node_count: int) -> None:
        if not math.isfinite(length_m):
            return
        # A plan through no GVD node (every leg zero-length) counts as closed, as in enumeration.
        mean = openness_sum_m / node_count if node_count else -math.inf
        if any(length <= length_m and other >= mean for length, other in self.front):
            return
        self.front = [(length, other) for length, other in self.front if not (length_m <= length and mean >= other)]
        self.front.append((length_m, mean))

    def beats(self, length_lower_m: float, mean_upper: float) -> bool:
        """Whether a completed plan is at least as good as both bounds and clearly better in one.

        "Clearly" is beyond rounding (:func:`planner_core.selection.pareto.tolerance`): the incumbent may be
        the label's own plan, summed in another order, and must never prune it.
        """
        if not math.isfinite(mean_upper):
            return False  # every mean is still reachable: nothing can be clearly better
        length_tol, mean_tol = tolerance(length_lower_m), tolerance(mean_upper)
        return any(
            length <= length_lower_m + length_tol
            and mean >= mean_upper - mean_tol
            and (length < length_lower_m - length_tol or mean > mean_upper + mean_tol)
            for length, mean in self.front
        )


def _mean_upper_bound(label: Label, completion: Completions, grid: np.ndarray) -> float:
    """An upper bound on the final mean ``O_i`` of any completion of ``label``.

    ``F(mu) = S - mu * n + G(mu)`` is non-negative exactly for the means a completion can reach.
    ``G`` is a maximum of lines in ``mu``, so ``F`` is convex and non-increasing. Between the last
    grid point where ``F >= 0`` and the first where it fails, ``F`` lies below its chord. The
    chord's root (pushed up by a millionth of the spacing, for rounding) therefore bounds the mean,
    much tighter than the failing grid point; the coarse bound had let a 12-level, 8-lift building
    keep 400,000 partial plans (117 s). When every grid point is reachable the bound is ``E_u``,
    the grid's last point, since every ``O_i`` is clipped to it (floors open everywhere kept every
    partial plan otherwise).
    """
    slack = label.openness_sum_m - grid * label.node_count + completion.best_value
    reachable = slack >= -tolerance(label.openness_sum_m + grid * label.node_count)
    failing = np.flatnonzero(~reachable)
    if not failing.size:
        return float(grid[-1])
    k = int(failing[0])
    if k == 0 or slack[k - 1] <= 0 or not np.isfinite(slack[k]):
        return float(grid[k])
    spacing = float(grid[k] - grid[k - 1])
    root = float(grid[k - 1]) + spacing * float(slack[k - 1] / (slack[k - 1] - slack[k]))
    return min(float(grid[k]), root + 1e-6 * spacing)


def _insert(labels: list[Label], candidate: Label) -> None:
    """Add ``candidate`` unless dominated, removing the labels it dominates."""
    if any(existing.dominates(candidate) for existing in labels):
        return
    labels[:] = [existing for existing in labels if not candidate.dominates(existing)]
    labels.append(candidate)


def pareto_labels(table: LegTable, comparison_limit: int | None = None) -> list[Label]:
    """The complete plans' labels that survive dominance and the bounds (a superset of the front).

    Raises :class:`SearchTooLargeError` once the dominance comparisons pass ``comparison_limit``
    (default ``COMPARISON_LIMIT``).
    """
    limit = COMPARISON_LIMIT if comparison_limit is None else comparison_limit
    comparisons = 0
    grid = np.linspace(0.0, table.openness.e_upper_m, _GRID_SIZE)
    completions = _backward_completions(table, grid)
    incumbents = _Incumbents()
    frontier: dict[str, list[Label]] = {START: [Label(0.0, 0.0, 0, ())]}
    for index in range(len(table.chain)):
        following: dict[str, list[Label]] = {}
        for departure in table.departures(index):
            completion = completions[index].get(departure)
            if completion is None or completion.shortest is None:
                continue
            bucket: list[Label] = []
            for arrival, labels in frontier.items():
                cost = _leg_or_stay(table, index, arrival, departure)
                if isinstance(cost, str):
                    continue
                for label in labels:
                    candidate = _extended(label, cost, departure)
                    length_lower_m = candidate.length_m + completion.shortest[0]
                    if incumbents.beats(length_lower_m, _mean_upper_bound(candidate, completion, grid)):
                        continue
                    comparisons += len(bucket)
                    if comparisons > limit:
                        raise SearchTooLargeError(
                            f"the exact search over {_count_text(plans_total(table))} exit plans passed its limit of "
                            f"{limit:,} label comparisons at level {table.chain[index]}: too many plans stay "
                            "undominated; name the exits explicitly (`exits`) or offer fewer connectors",
                            subject="connectors",
                        )
                    _insert(bucket, candidate)
            for label in bucket:
                for length_m, s, c in (completion.shortest, *completion.best[:: _GRID_SIZE // 8]):
                    incumbents.add(label.length_m + length_m, label.openness_sum_m + s, label.node_count + c)
            if bucket:
                following[departure] = bucket
        frontier = following
    return frontier.get(GOAL, [])


def _count_text(count: int) -> str:
    """A plan count in three digits; past the floats (345 levels of 8 lifts) as a power of ten."""
    exponent = int(math.log10(count)) if count > 0 else 0
    return f"{count:.3g}" if exponent < 300 else f"about 1e{exponent}"


def _extended(label: Label, cost: LegCost | None, departure: str) -> Label:
    """The label after driving ``cost`` (nothing when staying in the connector) and leaving by ``departure``."""
    exits = label.exits if departure == GOAL else (*label.exits, departure)
    if cost is None:
        return Label(label.length_m, label.openness_sum_m, label.node_count, exits)
    return Label(
        label.length_m + cost.path.length_m,
        label.openness_sum_m + cost.openness_sum_m,
        label.node_count + cost.node_count,
        exits,
    )


def pareto_plans(table: LegTable, comparison_limit: int | None = None) -> list[PlanValue]:
    """The plans on the (length, P_O) Pareto front, found without enumerating every plan."""
    labels = pareto_labels(table, comparison_limit)
    if not labels:
        return []
    lengths = np.array([label.length_m for label in labels])
    # A plan through no GVD node (every leg zero-length) counts as closed (-1), as in enumeration.
    opens = np.array(
        [openness_from_sum(label.openness_sum_m, label.node_count, table.openness) if label.node_count else -1.0 for label in labels]
    )
    front = np.flatnonzero(pareto_mask(lengths, opens))
    front = front[np.argsort(lengths[front], kind="stable")]
    return [evaluate(table, labels[i].exits) for i in front]

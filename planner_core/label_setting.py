"""Exact Pareto search over exit plans for tall buildings, where enumeration is impossible.

A plan is a path through states ``(transition index, connector)``: 30 levels with 6 lifts allow
6^29 plans. Each state keeps the labels ``(length, sum of O_i, node count)`` of the partial plans
reaching it that no other label there dominates (no longer, no smaller openness sum, no more
nodes). Pruning by dominance is safe because every ``O_i >= 0``: if ``S1 >= S2`` and ``n1 <= n2``
then ``(S1 + s) / (n1 + c) >= (S2 + s) / (n2 + c)`` for any completion ``(s, c)``, so a dominated
label can never end better in length or mean openness. The surviving complete labels are
filtered to the (length, P_O) front. Of plans with identical labels one is kept.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner_core.legs import GOAL, START, LegTable, PlanValue, evaluate
from planner_core.openness import openness_from_sum
from planner_core.pareto import pareto_mask


@dataclass(frozen=True)
class Label:
    """A partial plan's objectives and the connectors it used."""

    length_m: float
    openness_sum_m: float
    node_count: int
    exits: tuple[str, ...]

    def dominates(self, other: Label) -> bool:
        """Weak dominance: no worse in any of the three components."""
        return (
            self.length_m <= other.length_m
            and self.openness_sum_m >= other.openness_sum_m
            and self.node_count <= other.node_count
        )


def _extend(label: Label, table: LegTable, index: int, arrival: str, departure: str) -> Label | None:
    """The label after driving leg ``index`` (nothing when staying in the same connector)."""
    exits = label.exits if departure == GOAL else (*label.exits, departure)
    if arrival == departure:
        return Label(label.length_m, label.openness_sum_m, label.node_count, exits)
    cost = table.leg(index, arrival, departure)
    if isinstance(cost, str):
        return None
    return Label(
        label.length_m + cost.path.length_m,
        label.openness_sum_m + cost.openness_sum_m,
        label.node_count + cost.node_count,
        exits,
    )


def _insert(labels: list[Label], candidate: Label) -> None:
    """Add ``candidate`` unless dominated, removing the labels it dominates."""
    if any(existing.dominates(candidate) for existing in labels):
        return
    labels[:] = [existing for existing in labels if not candidate.dominates(existing)]
    labels.append(candidate)


def pareto_labels(table: LegTable) -> list[Label]:
    """The non-dominated complete plans' labels, before the final (length, P_O) filter."""
    frontier: dict[str, list[Label]] = {START: [Label(0.0, 0.0, 0, ())]}
    for index in range(len(table.chain)):
        following: dict[str, list[Label]] = {}
        for departure in table.departures(index):
            bucket: list[Label] = []
            for arrival, labels in frontier.items():
                for label in labels:
                    extended = _extend(label, table, index, arrival, departure)
                    if extended is not None:
                        _insert(bucket, extended)
            if bucket:
                following[departure] = bucket
        frontier = following
    return frontier.get(GOAL, [])


def pareto_plans(table: LegTable) -> list[PlanValue]:
    """The plans on the (length, P_O) Pareto front, found without enumerating every plan."""
    labels = [label for label in pareto_labels(table) if label.node_count > 0]
    if not labels:
        return []
    lengths = np.array([label.length_m for label in labels])
    opens = np.array([openness_from_sum(label.openness_sum_m, label.node_count, table.openness) for label in labels])
    front = np.flatnonzero(pareto_mask(lengths, opens))
    front = front[np.argsort(lengths[front], kind="stable")]
    return [evaluate(table, labels[i].exits) for i in front]

"""Pareto front and selection rules against brute force and the paper's Table II."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner_core.selection.pareto import RuleWeights, choose, pareto_mask

# Paper, Table II: (length, openness) per case.
SCENARIO_1 = [(38.3962, 0.6431), (24.4203, 0.7467), (63.7462, -0.6132), (27.4537, 0.7151)]
SCENARIO_2 = [
    (24.3702, 0.8356), (30.8029, 0.4688), (50.9403, 0.0120), (51.3589, 0.8590),
    (31.2193, 0.1406), (22.7136, -0.6237), (46.9015, -0.6604), (51.4104, 0.4534),
    (35.6377, 0.9596), (31.1825, 0.9041), (31.2482, -0.6501), (45.4489, 0.9540),
    (40.3491, 0.9847), (39.9843, 0.9628), (49.7418, 0.8289), (37.1218, -0.9388),
]  # fmt: skip

objective_lists = st.lists(
    st.tuples(st.sampled_from([10.0, 20.0, 30.0]) | st.floats(1.0, 100.0), st.sampled_from([0.0, 0.5]) | st.floats(-1, 1)),
    min_size=1,
    max_size=25,
)


def _brute_front(values, tol=1e-9):
    """Definition 1 with the documented rounding allowance ``tol * (1 + |value|)``."""

    def dominates(other, plan):
        (l2, o2), (length, opens) = other, plan
        lt, ot = tol * (1 + abs(length)), tol * (1 + abs(opens))
        return (l2 <= length + lt and o2 >= opens - ot) and (l2 < length - lt or o2 > opens + ot)

    return [i for i, plan in enumerate(values) if not any(dominates(other, plan) for other in values)]


def _normalised(front_values):
    lengths = np.array([v[0] for v in front_values])
    opens = np.array([v[1] for v in front_values])
    span_l, span_o = lengths.max() - lengths.min(), opens.max() - opens.min()
    # A span within rounding (1e-9 relative) decides nothing, as documented.
    ln = (lengths - lengths.min()) / span_l if span_l > 1e-9 * (1 + np.abs(lengths).max()) else np.zeros_like(lengths)
    cn = (opens.max() - opens) / span_o if span_o > 1e-9 * (1 + np.abs(opens).max()) else np.zeros_like(opens)
    return ln, cn


@settings(max_examples=200, deadline=None)
@given(values=objective_lists)
def test_front_equals_brute_force(values):
    mask = pareto_mask([v[0] for v in values], [v[1] for v in values])
    assert list(np.flatnonzero(mask)) == _brute_front(values)


@settings(max_examples=200, deadline=None)
@given(values=objective_lists, w_length=st.floats(0, 1))
def test_every_rule_picks_the_brute_force_best_front_member(values, w_length):
    lengths, opens = [v[0] for v in values], [v[1] for v in values]
    front = _brute_front(values)
    front_values = [values[i] for i in front]
    ln, cn = _normalised(front_values)
    weights = RuleWeights(length=w_length, openness=1 - w_length)
    expected = {
        "shortest": min(front, key=lambda i: (values[i][0], -values[i][1])),
        "most-open": min(front, key=lambda i: (-values[i][1], values[i][0])),
    }
    for rule, index in expected.items():
        assert choose(lengths, opens, rule) == index
    utopia = choose(lengths, opens, "utopia")
    assert utopia in front
    best_distance = min(math.hypot(a, b) for a, b in zip(ln, cn))
    position = front.index(utopia)
    assert math.hypot(ln[position], cn[position]) == pytest.approx(best_distance)
    weighted = choose(lengths, opens, "weighted", weights)
    best_score = min(weights.length * a + weights.openness * b for a, b in zip(ln, cn))
    position = front.index(weighted)
    assert weights.length * ln[position] + weights.openness * cn[position] == pytest.approx(best_score)


def test_utopia_reproduces_the_papers_choices_from_table_two():
    assert choose(*zip(*SCENARIO_1), "utopia") + 1 == 2  # exits (1, 2)
    assert choose(*zip(*SCENARIO_2), "utopia") + 1 == 1  # exits (1, 1)


def test_paper_scenario_two_front_and_single_objective_rules():
    lengths, opens = zip(*SCENARIO_2)
    assert list(np.flatnonzero(pareto_mask(lengths, opens)) + 1) == [1, 6, 9, 10, 13, 14]
    assert choose(lengths, opens, "shortest") + 1 == 6
    assert choose(lengths, opens, "most-open") + 1 == 13


def test_unknown_rule_and_empty_input_are_refused():
    with pytest.raises(ValueError, match="unknown rule"):
        choose([1.0, 2.0], [0.5, 0.9], "quickest")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="needs the plans' estimated times"):
        choose([1.0, 2.0], [0.5, 0.9], "fastest")
    # fastest may leave the front: plan 2 is dominated (longer, less open) but quicker.
    assert choose([1.0, 2.0], [0.9, 0.5], "fastest", times_s=[30.0, 20.0]) == 1
    with pytest.raises(ValueError, match="no plans"):
        choose([], [], "utopia")


def test_a_rounding_error_of_openness_does_not_buy_a_longer_plan():
    openness = 0.03748243175707046
    lengths, opens = [15.7, 20.1], [openness, float(np.nextafter(openness, 1.0))]
    assert list(pareto_mask(lengths, opens)) == [True, False]
    for rule in ("utopia", "weighted", "shortest", "most-open"):
        assert choose(lengths, opens, rule, RuleWeights(length=0.4, openness=0.6)) == 0

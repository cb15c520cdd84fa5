"""Openness of GVD nodes and paths (paper, Sec. III-A; DESIGN.md step 4)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from planner_core.selection.openness import OpennessParameters, node_openness, openness_from_sum, path_openness

FAST = settings(max_examples=100, deadline=None)


@st.composite
def parameters(draw: st.DrawFn) -> OpennessParameters:
    e_lower_m = draw(st.floats(0.0, 2.0))
    e_upper_m = e_lower_m + draw(st.floats(0.01, 3.0))
    return OpennessParameters(
        e_lower_m=e_lower_m,
        e_upper_m=e_upper_m,
        k_per_m=draw(st.floats(0.1, 2000.0)),
        x0_m=draw(st.floats(0.0, 500.0)),
    )


clearances_m = st.lists(st.floats(0.0, 10.0), min_size=1, max_size=30)


def paper_formula(clearance_m: list[float], p: OpennessParameters) -> float:
    """The paper's two equations written out literally, one node at a time."""
    values = []
    for r in clearance_m:
        if r <= p.e_lower_m:
            values.append(0.0)
        elif r <= p.e_upper_m:
            values.append(r)
        else:
            values.append(p.e_upper_m)
    z = -p.k_per_m * (sum(values) / len(values) - p.x0_m)
    if z > 700:  # exp overflows; the logistic is -1 to double precision
        return -1.0
    return 2.0 / (1.0 + math.exp(z)) - 1.0


@FAST
@given(clearances_m, parameters())
def test_node_openness_is_zero_when_closed_the_clearance_between_and_capped_above(clearance_m, p):
    values = node_openness(np.array(clearance_m), p)
    for r, value in zip(clearance_m, values):
        if r <= p.e_lower_m:
            assert value == 0.0
        elif r >= p.e_upper_m:
            assert value == p.e_upper_m
        else:
            assert value == r


@FAST
@given(clearances_m, parameters())
def test_path_openness_follows_the_papers_logistic_and_stays_in_minus_one_to_one(clearance_m, p):
    openness = path_openness(np.array(clearance_m), p)
    assert math.isfinite(openness)
    assert -1.0 <= openness <= 1.0
    assert openness == pytest.approx(paper_formula(clearance_m, p), abs=1e-12)


@FAST
@given(clearances_m, parameters(), st.integers(0, 29), st.floats(0.0, 5.0))
def test_a_wider_node_never_makes_a_path_less_open(clearance_m, p, index, widening_m):
    index %= len(clearance_m)
    wider = list(clearance_m)
    wider[index] += widening_m
    assert path_openness(np.array(wider), p) >= path_openness(np.array(clearance_m), p)


@FAST
@given(clearances_m, parameters())
def test_openness_from_a_sum_and_count_equals_openness_of_the_nodes(clearance_m, p):
    values = node_openness(np.array(clearance_m), p)
    assert openness_from_sum(float(values.sum()), len(values), p) == path_openness(np.array(clearance_m), p)


def test_a_path_whose_mean_openness_is_x0_has_openness_zero():
    p = OpennessParameters(e_lower_m=0.25, e_upper_m=1.5, k_per_m=5.0, x0_m=0.5)
    assert path_openness(np.array([0.5, 0.5]), p) == pytest.approx(0.0, abs=1e-15)
    assert path_openness(np.array([0.4, 0.6]), p) == pytest.approx(0.0, abs=1e-15)


def test_a_wholly_closed_path_with_a_steep_logistic_is_minus_one_not_an_overflow():
    p = OpennessParameters(e_lower_m=0.25, e_upper_m=1.5, k_per_m=1000.0, x0_m=1.0)
    assert path_openness(np.array([0.1, 0.2]), p) == pytest.approx(-1.0)


def test_openness_of_a_path_without_nodes_is_refused():
    with pytest.raises(ValueError, match="at least one node"):
        path_openness(np.array([]), OpennessParameters())


def test_default_parameters_are_a_valid_openness_band():
    p = OpennessParameters()
    assert 0 <= p.e_lower_m < p.e_upper_m
    assert p.k_per_m > 0


@pytest.mark.parametrize(
    "fields",
    [
        {"e_lower_m": 1.5, "e_upper_m": 1.5},
        {"e_lower_m": 2.0, "e_upper_m": 1.0},
        {"e_lower_m": -0.1},
        {"k_per_m": 0.0},
        {"k_per_m": float("nan")},
        {"x0_m": float("inf")},
        {"colour": "red"},
    ],
)
def test_invalid_openness_parameters_are_refused(fields):
    with pytest.raises(ValidationError):
        OpennessParameters(**fields)


def test_an_upper_threshold_not_above_the_lower_one_is_refused_by_name():
    with pytest.raises(ValidationError, match="e_upper_m"):
        OpennessParameters(e_lower_m=2.0, e_upper_m=1.0)

"""The vehicle profile: Table I defaults, the footprint and its enclosing disc."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydantic import ValidationError
from shapely.geometry import Polygon as ShapelyPolygon

from planner_core.vehicle import VehicleProfile

FAST = settings(max_examples=100, deadline=None)


@st.composite
def profiles(draw: st.DrawFn) -> VehicleProfile:
    return VehicleProfile(
        wheelbase_m=draw(st.floats(0.1, 4.0)),
        front_overhang_m=draw(st.floats(0.0, 1.5)),
        rear_overhang_m=draw(st.floats(0.0, 1.5)),
        width_m=draw(st.floats(0.1, 3.0)),
    )


def test_defaults_are_the_papers_table_one():
    vehicle = VehicleProfile()
    assert vehicle.wheelbase_m == 0.4
    assert vehicle.front_overhang_m == 0.1
    assert vehicle.rear_overhang_m == 0.1
    assert vehicle.width_m == 0.3
    assert vehicle.v_max_m_s == 0.6
    assert vehicle.v_min_m_s == -0.6
    assert vehicle.a_max_m_s2 == 0.25
    assert vehicle.phi_max_rad == pytest.approx(math.radians(33.0))
    assert vehicle.omega_max_rad_s == pytest.approx(math.radians(3.0))
    assert vehicle.jerk_max_m_s3 > 0


def test_default_footprint_is_0_6_by_0_3_m_with_a_half_diagonal_of_0_335_m():
    vehicle = VehicleProfile()
    assert vehicle.length_m == pytest.approx(0.6)
    assert vehicle.half_diagonal_m == pytest.approx(0.5 * math.hypot(0.6, 0.3))
    assert vehicle.half_diagonal_m == pytest.approx(0.33541, abs=1e-5)


def test_tpcap_car_half_diagonal():
    car = VehicleProfile(wheelbase_m=2.8, front_overhang_m=0.96, rear_overhang_m=0.929, width_m=1.942)
    assert car.length_m == pytest.approx(4.689)
    assert car.half_diagonal_m == pytest.approx(0.5 * math.hypot(4.689, 1.942))


def test_reverse_speed_limit_defaults_to_minus_the_forward_limit_unless_given():
    assert VehicleProfile(v_max_m_s=2.5).v_min_m_s == -2.5
    assert VehicleProfile(v_max_m_s=2.5, v_min_m_s=-1.0).v_min_m_s == -1.0


@FAST
@given(profiles(), st.floats(-100, 100), st.floats(-100, 100), st.floats(-10, 10))
def test_footprint_is_a_counter_clockwise_rectangle_of_the_vehicles_size(vehicle, x_m, y_m, heading_rad):
    corners = np.array(vehicle.footprint_corners(x_m, y_m, heading_rad))
    shape = ShapelyPolygon(corners)
    assert len(corners) == 4
    assert shape.exterior.is_ccw
    assert shape.area == pytest.approx(vehicle.length_m * vehicle.width_m, rel=1e-9)
    sides = np.linalg.norm(np.roll(corners, -1, axis=0) - corners, axis=1)
    np.testing.assert_allclose(sides, [vehicle.length_m, vehicle.width_m] * 2, rtol=1e-9, atol=1e-12)


@FAST
@given(profiles(), st.floats(-100, 100), st.floats(-100, 100), st.floats(-10, 10))
def test_footprint_corners_lie_on_the_half_diagonal_disc_around_the_footprint_centre(vehicle, x_m, y_m, heading_rad):
    centre = np.array([x_m, y_m]) + vehicle.center_offset_m * np.array([math.cos(heading_rad), math.sin(heading_rad)])
    corners = np.array(vehicle.footprint_corners(x_m, y_m, heading_rad))
    np.testing.assert_allclose(np.linalg.norm(corners - centre, axis=1), vehicle.half_diagonal_m, rtol=1e-9, atol=1e-9)


def test_footprint_at_heading_zero_runs_from_rear_overhang_to_front_bumper():
    vehicle = VehicleProfile()
    corners = np.array(vehicle.footprint_corners(1.0, 2.0, 0.0))
    assert corners[:, 0].min() == pytest.approx(0.9)
    assert corners[:, 0].max() == pytest.approx(1.5)
    assert corners[:, 1].min() == pytest.approx(1.85)
    assert corners[:, 1].max() == pytest.approx(2.15)


def test_footprint_turned_a_quarter_points_along_y():
    corners = np.array(VehicleProfile().footprint_corners(0.0, 0.0, math.pi / 2))
    assert corners[:, 1].min() == pytest.approx(-0.1)
    assert corners[:, 1].max() == pytest.approx(0.5)
    assert corners[:, 0].max() == pytest.approx(0.15)


def test_minimum_turning_radius_at_full_steering():
    vehicle = VehicleProfile()
    assert vehicle.min_turning_radius_m == pytest.approx(0.4 / math.tan(math.radians(33.0)))


@pytest.mark.parametrize(
    ("fields", "named_field"),
    [
        ({"width_m": 0.0}, "width_m"),
        ({"wheelbase_m": -0.4}, "wheelbase_m"),
        ({"front_overhang_m": -0.1}, "front_overhang_m"),
        ({"v_min_m_s": 0.5}, "v_min_m_s"),
        ({"phi_max_rad": math.pi / 2}, "phi_max_rad"),
        ({"a_max_m_s2": float("nan")}, "a_max_m_s2"),
        ({"v_max_m_s": float("inf")}, "v_max_m_s"),
        ({"top_speed": 1.0}, "top_speed"),
    ],
)
def test_an_invalid_profile_is_refused_naming_the_field(fields, named_field):
    with pytest.raises(ValidationError, match=named_field):
        VehicleProfile(**fields)


def test_a_profile_with_non_finite_json_numbers_is_refused():
    with pytest.raises(ValidationError, match="width_m"):
        VehicleProfile.model_validate_json('{"width_m": NaN}')
    with pytest.raises(ValidationError, match="wheelbase_m"):
        VehicleProfile.model_validate_json('{"wheelbase_m": Infinity}')

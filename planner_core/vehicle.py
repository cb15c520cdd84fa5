"""The vehicle profile: footprint and motion limits, defaults from the paper's Table I.

Table I read as: wheelbase ``L = 0.4``, overhang ``M = 0.1`` (front and rear), width ``W = 0.3``;
``v`` in [-0.6, 0.6] m/s, ``a`` in [-0.25, 0.25] m/s^2, ``phi`` in [-33, 33] deg and ``omega`` in
[-3, 3] deg/s (a steering *rate*). Departures: Table I has no jerk bound, so 0.5 m/s^3, loose enough
that acceleration, not jerk, shapes the paper's scenarios; its unexplained ``N`` and ``mu`` are unused.
The reference point ``(x, y)`` is the rear-axle midpoint (Eq. 1); the footprint's half-diagonal is the
inflation radius that makes the vehicle a point at the footprint's centre (Sec. II-D). Every limit
has a range far beyond any ground vehicle's, so an absurd value is a 422 naming the field rather
than an overflow in the time guess.
"""

from __future__ import annotations

import math
from typing import Self

from pydantic import BaseModel, ConfigDict, Field, model_validator


class VehicleProfile(BaseModel):
    """Footprint [m] and limits [m/s, m/s^2, m/s^3, rad, rad/s]; every field optional."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, strict=True)

    wheelbase_m: float = Field(0.4, ge=1e-3, le=100, description="Distance between rear and front axles (Table I, L).")
    front_overhang_m: float = Field(0.1, ge=0, le=100, description="Footprint ahead of the front axle (Table I, M).")
    rear_overhang_m: float = Field(0.1, ge=0, le=100, description="Footprint behind the rear axle (Table I, M).")
    width_m: float = Field(0.3, ge=1e-3, le=100, description="Footprint width (Table I, W).")
    v_max_m_s: float = Field(0.6, ge=1e-3, le=100, description="Forward speed limit.")
    v_min_m_s: float | None = Field(None, ge=-100, le=-1e-3, description="Reverse speed limit (negative); default -v_max_m_s.")
    a_max_m_s2: float = Field(0.25, ge=1e-4, le=100, description="|a| limit.")
    jerk_max_m_s3: float = Field(0.5, ge=1e-4, le=1e4, description="|jerk| limit (not in Table I; documented choice).")
    phi_max_rad: float = Field(math.radians(33.0), gt=0, lt=math.pi / 2, description="|steering angle| limit.")
    omega_max_rad_s: float = Field(math.radians(3.0), ge=1e-5, le=100, description="|steering rate| limit.")

    @model_validator(mode="after")
    def _resolve_reverse_limit(self) -> Self:
        if self.v_min_m_s is None:
            self.v_min_m_s = -self.v_max_m_s
        return self

    @property
    def length_m(self) -> float:
        """Footprint length from rear to front bumper."""
        return self.rear_overhang_m + self.wheelbase_m + self.front_overhang_m

    @property
    def half_diagonal_m(self) -> float:
        """Radius of the disc around the footprint centre that contains the footprint."""
        return 0.5 * math.hypot(self.length_m, self.width_m)

    @property
    def center_offset_m(self) -> float:
        """Distance from the rear-axle midpoint forward to the footprint centre."""
        return 0.5 * self.length_m - self.rear_overhang_m

    @property
    def min_turning_radius_m(self) -> float:
        """Turning radius of the rear-axle midpoint at full steering."""
        return self.wheelbase_m / math.tan(self.phi_max_rad)

    def footprint_centre(self, x_m: float, y_m: float, heading_rad: float) -> tuple[float, float]:
        """The footprint centre, ``center_offset_m`` ahead of a rear-axle pose: the point the planner
        keeps in free space in the inflated map."""
        return x_m + self.center_offset_m * math.cos(heading_rad), y_m + self.center_offset_m * math.sin(heading_rad)

    def footprint_corners(self, x_m: float, y_m: float, heading_rad: float) -> list[tuple[float, float]]:
        """The footprint rectangle's corners, counter-clockwise, for a rear-axle pose."""
        cos_h, sin_h = math.cos(heading_rad), math.sin(heading_rad)
        half_width = 0.5 * self.width_m
        front = self.wheelbase_m + self.front_overhang_m
        rear = -self.rear_overhang_m
        local = [(rear, -half_width), (front, -half_width), (front, half_width), (rear, half_width)]
        return [(x_m + cos_h * u - sin_h * w, y_m + sin_h * u + cos_h * w) for u, w in local]

"""Openness of GVD nodes and paths (paper, Sec. III-A, the two openness equations).

``O_i`` clips a node's clearance ``r_i`` to [E_l, E_u] with everything below ``E_l`` counted as
closed (0); a path's openness maps the mean of its ``O_i`` through a logistic into (-1, 1).
"""

from __future__ import annotations

import math
from typing import Self

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator
from pydantic_core import InitErrorDetails, PydanticCustomError


class OpennessParameters(BaseModel):
    """The thresholds ``E_l``, ``E_u`` [m], rate ``k`` [1/m] and centre ``x0`` [m] of the openness formula."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, strict=True)

    e_lower_m: float = Field(0.25, ge=0, description="E_l: clearance at or below which a node counts as closed.")
    e_upper_m: float = Field(1.5, gt=0, description="E_u: clearance above which a node counts as fully open.")
    k_per_m: float = Field(5.0, gt=0, description="k: steepness of the logistic.")
    x0_m: float = Field(0.5, ge=0, description="x0: mean O_i that maps to openness 0.")

    @model_validator(mode="after")
    def _check_thresholds(self) -> Self:
        # Located at e_upper_m (a ValueError here would locate it at the whole object).
        if self.e_upper_m <= self.e_lower_m:
            message = f"e_upper_m ({self.e_upper_m}) must be greater than e_lower_m ({self.e_lower_m})"
            error = InitErrorDetails(
                type=PydanticCustomError("value_error", "{message}", {"message": message}), loc=("e_upper_m",), input=self.e_upper_m
            )
            raise ValidationError.from_exception_data("OpennessParameters", [error])
        return self


def node_openness(clearance_m: np.ndarray, parameters: OpennessParameters) -> np.ndarray:
    """``O_i`` for each node clearance ``r_i``: 0 below ``E_l``, ``r_i`` between, ``E_u`` above."""
    clearance_m = np.asarray(clearance_m, dtype=float)
    clipped = np.minimum(clearance_m, parameters.e_upper_m)
    return np.where(clearance_m <= parameters.e_lower_m, 0.0, clipped)


def openness_from_sum(openness_sum_m: float, node_count: int, parameters: OpennessParameters) -> float:
    """``P_O = 2 / (1 + exp(-k (mean O_i - x0))) - 1`` from the sum and count of the ``O_i``."""
    if node_count <= 0:
        raise ValueError("a path's openness needs at least one node")
    mean_m = openness_sum_m / node_count
    # 2 / (1 + exp(-z)) - 1 == tanh(z / 2); tanh does not overflow for a steep k or a large x0.
    return math.tanh(0.5 * parameters.k_per_m * (mean_m - parameters.x0_m))


def path_openness(clearance_m: np.ndarray, parameters: OpennessParameters) -> float:
    """``P_O`` of a path from the clearances of its nodes."""
    values = node_openness(clearance_m, parameters)
    return openness_from_sum(float(values.sum()), int(values.size), parameters)

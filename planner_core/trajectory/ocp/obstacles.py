"""The obstacle model: the footprint centre kept out of the inflated convex parts (paper, Eqs. 6/20).

Check points are the footprint centres ``(x + d cos(theta), y + d sin(theta))`` at every node and
at every interval's chord midpoint (nodes alone let the chord cut corners). Each point is
constrained against its ``n_slots`` nearest parts only (:func:`nearest_slots`; the part data are
per-point NLP parameters), so the NLP does not depend on the floor's obstacle count; a solve that
meets a part outside a point's slots is repeated (:func:`planner_core.trajectory.ocp.solve.solve_ocp`).

Two models, both ``>= 0`` when the point is clear (:func:`_obstacle_function_for`):

* ``"area"``, the paper's triangle-area condition with each area divided by its base (the edge):
  ``sum_i (|h_i| - h_i) >= margin_m``, ``h_i`` the signed half height of the point over edge ``i``
  (positive inside). Departures, and why: per unit base the margin is one distance at every edge
  (raw areas scale it by the edge length and closed narrow gaps); the linear ``sum_i h_i`` is
  subtracted explicitly, since it is constant only for centrally symmetric parts; ``|.|`` is
  smoothed as ``sqrt(.^2 + eps^2)`` and the right-hand side adds ``V * eps``, which keeps the
  smoothed condition conservative.
* ``"lse"``, a smooth maximum of the half-plane distances ``n_i . p - b_i``:
  ``logsumexp(kappa * s) / kappa >= margin_m + log(V) / kappa`` (conservative by the log term).
"""

from __future__ import annotations

import functools
import math

import casadi as ca
import numpy as np

from planner_core.trajectory.ocp.problem import OcpInstance, OcpStructure

# The per-interval SX functions merge common subexpressions: 10-14 % fewer operations in the
# constraint Jacobian and Hessian blocks, evaluated some hundred times per solve.
_SX_OPTIONS = {"cse": True}


def _obstacle_width(structure: OcpStructure) -> int:
    """Parameters per part: three per vertex (edge coefficients, or normal and offset) and the threshold."""
    return 3 * structure.n_vertices + 1


def _obstacle_function(structure: OcpStructure) -> ca.Function:
    """``(point (2), obstacle data, eps_area, kappa) -> value``, >= 0 when the point is clear."""
    return _obstacle_function_for(structure.obstacle_model, structure.n_vertices)


@functools.cache
def _obstacle_function_for(obstacle_model: str, v: int) -> ca.Function:
    """The obstacle function of a model for parts of ``v`` vertices (built once per process)."""
    point = ca.SX.sym("point", 2)
    data = ca.SX.sym("obstacle", 3 * v + 1)
    eps_area, kappa = ca.SX.sym("eps_area"), ca.SX.sym("kappa")
    if obstacle_model == "area":
        total = 0
        for i in range(v):
            # Half the signed height of P over edge i (the triangle's area divided by its base) is
            # linear in P: its three coefficients are precomputed per obstacle.
            half_height = data[3 * i] + data[3 * i + 1] * point[0] + data[3 * i + 2] * point[1]
            total = total + ca.sqrt(half_height * half_height + eps_area**2) - half_height
        value = total - data[3 * v]
    else:
        scaled = ca.vertcat(*[kappa * (data[2 * i] * point[0] + data[2 * i + 1] * point[1] - data[2 * v + i]) for i in range(v)])
        value = ca.logsumexp(scaled) / kappa - data[3 * v]
    return ca.Function("obstacle", [point, data, eps_area, kappa], [value], _SX_OPTIONS)


def _obstacle_rows(structure: OcpStructure, instance: OcpInstance) -> np.ndarray:
    """One row of obstacle data per inflated part, laid out as :func:`_obstacle_function` reads it."""
    v = structure.n_vertices
    rows = []
    for part in instance.obstacles:
        part = np.asarray(part, dtype=float)
        # Repeated vertices would give zero-length edges (no normal): drop them.
        part = part[np.linalg.norm(np.roll(part, -1, axis=0) - part, axis=1) > 1e-12]
        ends = np.roll(part, -1, axis=0)
        edges = ends - part
        lengths = np.linalg.norm(edges, axis=1)
        if structure.obstacle_model == "area":
            # (A - P) x (B - P) / (2 l) = (A x B - P x (B - A)) / (2 l): constant, x and y coefficients.
            coefficients = (
                0.5 * np.column_stack([part[:, 0] * ends[:, 1] - part[:, 1] * ends[:, 0], -edges[:, 1], edges[:, 0]]) / lengths[:, None]
            )
            # Padding edges have zero coefficients: each adds eps_area, which the right-hand side covers.
            coefficients = np.vstack([coefficients, np.zeros((v - len(part), 3))])
            rhs = instance.margin_m + v * instance.eps_area
            rows.append(np.concatenate([coefficients.ravel(), [rhs]]))
        else:
            normals = np.column_stack([edges[:, 1], -edges[:, 0]]) / lengths[:, None]
            offsets = np.einsum("ij,ij->i", normals, part)
            extra = v - len(part)
            normals = np.vstack([normals, np.repeat(normals[-1:], extra, axis=0)])
            offsets = np.concatenate([offsets, np.repeat(offsets[-1:], extra)])
            threshold = instance.margin_m + math.log(v) / instance.kappa_per_m
            rows.append(np.concatenate([normals.ravel(), offsets, [threshold]]))
    return np.array(rows).reshape(len(rows), _obstacle_width(structure))


def check_points(structure: OcpStructure, states: np.ndarray, center_offset_m: float) -> np.ndarray:
    """The footprint centres the NLP constrains, shape (2, 2N + 1): the nodes, then the chord midpoints."""
    theta = states[structure.state_names.index("theta")]
    centres = np.vstack([states[0] + center_offset_m * np.cos(theta), states[1] + center_offset_m * np.sin(theta)])
    return np.hstack([centres, 0.5 * (centres[:, :-1] + centres[:, 1:])])


def obstacle_values(structure: OcpStructure, instance: OcpInstance, rows: np.ndarray, points: np.ndarray) -> np.ndarray:
    """The NLP's obstacle constraint of every point against every part, shape (points, parts); >= 0 is clear."""
    n_points, n_parts = points.shape[1], len(rows)
    if n_parts == 0:
        return np.zeros((n_points, 0))
    values = _obstacle_function(structure)(
        np.tile(points, n_parts), np.repeat(rows.T, n_points, axis=1), instance.eps_area, instance.kappa_per_m
    )
    return np.asarray(values).reshape(n_parts, n_points).T


def nearest_slots(values: np.ndarray, n_slots: int) -> np.ndarray:
    """Per check point, the ``n_slots`` parts with the smallest constraint values (the nearest ones).

    Both models' values grow roughly like a distance outside a part (the area model's like the
    sum of the distances beyond the edges facing the point), so ranking by value ranks by
    nearness; for long irregular parts only roughly, and a part ranked too far is caught by the
    re-solve of :func:`solve_ocp` once a point enters it.
    """
    return np.argsort(values, axis=1, kind="stable")[:, :n_slots]


def meets_parts_outside_slots(values: np.ndarray, slots: np.ndarray) -> bool:
    """Whether some point violates the constraint of a part that is not in its slots (so it was not constrained)."""
    outside = np.ones_like(values, dtype=bool)
    np.put_along_axis(outside, slots, False, axis=1)
    return bool(np.any(outside & (values < 0.0)))


def _slot_parameters(rows: np.ndarray, slots: np.ndarray) -> np.ndarray:
    """The obstacle parameters: for each slot, every check point's part data, column by column."""
    return np.concatenate([rows[slots[:, k]].ravel() for k in range(slots.shape[1])]) if slots.size else np.zeros(0)

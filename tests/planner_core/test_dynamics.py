import math

import casadi as ca
import numpy as np

from planner_core.trajectory.dynamics import full_rhs_casadi, full_rhs_numpy, rk4_step_casadi, rk4_step_numpy


def test_numpy_and_casadi_rk4_steps_agree():
    state = np.array([1.0, 2.0, 0.4, 0.1, 0.3, 0.2])
    control = np.array([0.2, -0.03])
    x, u = ca.SX.sym("x", 6), ca.SX.sym("u", 2)
    step = ca.Function("step", [x, u], [rk4_step_casadi(full_rhs_casadi, x, u, 0.3, 0.4)])
    assert np.allclose(np.asarray(step(state, control)).ravel(), rk4_step_numpy(state, control, 0.3, 0.4), atol=1e-12)


def test_straight_drive_at_constant_speed_moves_along_the_heading():
    state = np.array([0.0, 0.0, 0.5, 0.0, math.pi / 2, 0.0])
    after = rk4_step_numpy(state, np.zeros(2), 2.0, 0.4)
    assert np.allclose(after[:2], [0.0, 1.0], atol=1e-12)


def test_constant_steering_drives_a_circle_of_the_bicycle_radius():
    phi = 0.3
    radius_m = 0.4 / math.tan(phi)
    state = np.array([0.0, 0.0, 0.5, 0.0, 0.0, phi])
    period_s = 2 * math.pi * radius_m / 0.5
    for _ in range(400):
        state = rk4_step_numpy(state, np.zeros(2), period_s / 400, 0.4)
    assert np.allclose(state[:2], [0.0, 0.0], atol=1e-6)
    assert math.isclose(state[4], 2 * math.pi, abs_tol=1e-6)


def test_rhs_is_vectorised_over_rows():
    states = np.tile([0.0, 0.0, 1.0, 0.0, 0.0, 0.0], (3, 1))
    assert full_rhs_numpy(states, np.zeros((3, 2)), 0.4).shape == (3, 6)

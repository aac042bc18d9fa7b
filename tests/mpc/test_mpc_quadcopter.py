"""sktree_symbolic.mpc.quadcopter(): soeampc's quadcopter and its MPC (issue 24 item 2)."""

import math

import numpy as np
import pytest

pytest.importorskip("casadi")

from sktree_symbolic.mpc import quadcopter  # noqa: E402

DEG = math.pi / 180


@pytest.fixture(scope="module")
def quad():
    return quadcopter()


def f_by_hand(x, u):
    """soeampc's examples/quadcopter/dynamics/f.py, written out with its constants."""
    d0, d1, n0, kT, g = 10.0, 8.0, 10.0, 0.91, 9.8
    return np.array([x[3], x[4], x[5], g * math.tan(x[6]), g * math.tan(x[8]), kT * u[2],
                     -d1 * x[6] + x[7], -d0 * x[6] + n0 * u[0], -d1 * x[8] + x[9], -d0 * x[8] + n0 * u[1]])


def test_dynamics_against_a_hand_computation(quad):
    x = np.array([0.1, -0.2, 0.3, 0.5, -0.7, 1.1, 0.2, -1.3, -0.15, 2.0])
    u = np.array([0.3, -0.4, 2.5])
    expected = f_by_hand(x, u)
    # the values of one entry, by hand: dv_x = 9.8 tan(0.2), dx7 = -10 * 0.2 + 10 * 0.3
    assert expected[3] == pytest.approx(1.986558, abs=1e-6) and expected[7] == pytest.approx(1.0)
    np.testing.assert_allclose(quad.system.evaluate(x, u), expected, rtol=1e-14, atol=1e-14)


def test_box_inputs_cost_horizon(quad):
    lo, hi = quad.system.state_bounds.T
    np.testing.assert_allclose(lo, [-2.5, -2.5, -3, -3, -3, -5, -20 * DEG, -3 * math.pi, -20 * DEG,
                                    -3 * math.pi])
    np.testing.assert_allclose(hi, [0.145, 2.5, 2.5, 3, 3, 5, 20 * DEG, 3 * math.pi, 20 * DEG, 3 * math.pi])
    np.testing.assert_allclose(quad.system.input_bounds, [[-35 * DEG, 35 * DEG], [-35 * DEG, 35 * DEG],
                                                          [-9.81 / 0.91, 18 - 9.81 / 0.91]])
    mpc = quad.controller
    assert mpc.horizon == 11 and mpc.step == 0.1 and quad.dt == 0.1 and quad.n_steps == 100
    np.testing.assert_array_equal(np.diag(mpc.stage_weight), [1, 1, 1] + [0.01] * 7)
    np.testing.assert_array_equal(mpc.input_weight, 0.5 * np.eye(3))
    np.testing.assert_array_equal(mpc.soft_penalty, np.full(10, 1e4))  # all ten bounds soft


def test_discretisation_matches_the_continuous_plant(quad):
    from scipy.integrate import solve_ivp

    F = quad.controller.model_step()
    x = np.array([-1.0, 1.5, 0.5, 1.0, -1.0, 2.0, 0.2, 3.0, -0.25, -4.0])
    u = np.array([0.4, -0.5, 5.0])
    exact = solve_ivp(lambda t, s: f_by_hand(s, u), (0, 0.1), x, rtol=1e-12, atol=1e-12).y[:, -1]
    step = np.asarray(F(x, u)).ravel()
    np.testing.assert_allclose(step, exact, rtol=0, atol=1e-4)  # RK4, two substeps of 0.05 s
    assert np.max(np.abs(step - exact)) > 0  # a discretisation, not the exact flow


def test_terminal_weight_is_the_dare_of_the_discretised_linearisation(quad):
    mpc = quad.controller
    A, B = mpc.linearization()
    # the linearisation at the origin is block-structured: u2 only moves (x2, x5)
    assert np.all(B[[2, 5], :2] == 0) and np.all(B[[0, 3, 6, 7], 1:] == 0)
    Q, R, P = mpc.stage_weight, mpc.input_weight, mpc.terminal_matrix
    K = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
    residual = A.T @ P @ A - P - A.T @ P @ B @ K + Q
    assert np.max(np.abs(residual)) < 1e-8 * np.max(np.abs(P))


def test_mpc_solves_from_a_few_starts(quad):
    mpc = quad.controller
    lo, hi = quad.system.input_bounds.T
    # near the origin no bound is active: the first move is the LQR's, -K x
    x = np.array([0.01, -0.02, 0.01, 0.0, 0.01, 0.0, 0.001, 0.0, -0.001, 0.0])
    res = mpc.solve(x, warm_start=False)
    assert res.success and res.constraint_status == "satisfied"
    np.testing.assert_allclose(res.u0, -mpc.lqr_gain() @ x, atol=1e-6)
    rng = np.random.default_rng(0)
    for x in rng.uniform(quad.state_bounds[:, 0], quad.state_bounds[:, 1], size=(3, 10)):
        res = mpc.solve(x, warm_start=False)
        assert res.success, res.status
        assert np.all(res.u0 >= lo) and np.all(res.u0 <= hi)
        assert res.constraint_status in ("satisfied", "violated")  # soft bounds: a move everywhere

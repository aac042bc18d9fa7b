import numpy as np
import pytest

pytest.importorskip("casadi")

from sktree_symbolic.mpc import ClosedLoopResult, simulate_closed_loop  # noqa: E402


class ConstantEstimator:
    """sklearn-like: predict(X) with X of shape (n_samples, n_states)."""

    def __init__(self, value):
        self.value = value
        self.seen = []

    def predict(self, X):
        self.seen.append(np.array(X))
        return np.full(X.shape[0], self.value)


def test_estimator_policy_and_zero_order_hold(case):
    est = ConstantEstimator(54.0)
    sim = simulate_closed_loop(case.system, est, [0.6], dt=0.1, t_final=1.0)
    assert isinstance(sim, ClosedLoopResult)
    assert all(X.shape == (1, 1) for X in est.seen) and len(est.seen) == 10
    np.testing.assert_allclose(sim.x[:, 0], 0.6, atol=1e-9)  # steady state is held
    assert sim.iae == pytest.approx(0.0, abs=1e-8)


def test_open_loop_matches_analytic_solution():
    # dx/dt = -x + u with u held: x(t) = u + (x0 - u) exp(-t)
    from sktree_symbolic.mpc import NonlinearSystem

    sys = NonlinearSystem(lambda x, u: [-x[0] + u[0]], [(-5, 5)], [(-1, 1)], setpoint=0.0)
    sim = simulate_closed_loop(sys, lambda x: 1.0, [0.0], dt=0.25, t_final=2.0)
    np.testing.assert_allclose(sim.x[:, 0], 1.0 - np.exp(-sim.t), atol=1e-8)
    np.testing.assert_allclose(sim.t, 0.25 * np.arange(9))
    # IAE: sum over samples k >= 1 of |x_k - x_sp| (x_0 excluded, no dt factor)
    assert sim.iae == pytest.approx(np.sum(1.0 - np.exp(-sim.t[1:])))
    custom = simulate_closed_loop(sys, lambda x: 1.0, [0.0], dt=0.25, t_final=2.0, setpoint=1.0)
    assert custom.iae == pytest.approx(np.sum(np.exp(-sim.t[1:])))


def test_actions_are_clipped_to_input_bounds(case):
    sim = simulate_closed_loop(case.system, lambda x: np.array([500.0]), case.x0, dt=0.1, t_final=0.5)
    np.testing.assert_array_equal(sim.u, 75.0)
    sim = simulate_closed_loop(case.system, lambda x: -3.0, case.x0, dt=0.1, t_final=0.5)
    np.testing.assert_array_equal(sim.u, 0.0)


def test_mpc_closed_loop_is_reproducible_and_timed(case):
    a = simulate_closed_loop(case.system, case.controller, case.x0, dt=0.1, t_final=2.0)
    b = simulate_closed_loop(case.system, case.controller, case.x0, dt=0.1, t_final=2.0)
    np.testing.assert_array_equal(a.x, b.x)  # the controller is reset at the start
    assert a.action_time.shape == (20,) and np.all(a.action_time > 0)
    np.testing.assert_array_equal(a.setpoint, [0.6])


def test_learned_law_from_mpc_data_tracks(case):
    """A piecewise-linear interpolant of MPC labels is a policy like any other."""
    from sktree_symbolic.mpc import generate_dataset, grid_states

    data = generate_dataset(case.controller, grid_states(case.state_bounds, 161), progress=False)

    def law(x):
        return np.interp(x[0], data.X[:, 0], data.U[:, 0])

    mpc = simulate_closed_loop(case.system, case.controller, case.x0, dt=0.1, t_final=5.0)
    learned = simulate_closed_loop(case.system, law, case.x0, dt=0.1, t_final=5.0)
    assert abs(learned.x[-1, 0] - 0.6) < 1e-3
    assert learned.iae == pytest.approx(mpc.iae, rel=0.05)

import pickle

import numpy as np
import pytest

pytest.importorskip("casadi")

from sktree_symbolic.mpc import (  # noqa: E402
    MPCResult,
    NonlinearMPC,
    NonlinearSystem,
    grid_states,
    isothermal_cstr,
    simulate_closed_loop,
)


def test_reactor_preset(case):
    assert case.system.n_states == 1 and case.system.n_inputs == 1
    np.testing.assert_array_equal(case.state_bounds, [[0.1, 0.9]])
    np.testing.assert_array_equal(case.system.input_bounds, [[0.0, 75.0]])
    np.testing.assert_array_equal(case.setpoint, [0.6])
    np.testing.assert_array_equal(case.x0, [0.75])
    np.testing.assert_allclose(case.system.input_rate_bound, [50.0])
    mpc = case.controller
    assert (mpc.horizon, mpc.step, mpc.discretization) == (10, 0.5, "euler")
    np.testing.assert_allclose(mpc.terminal_weight, [[100.0]])
    # steady state of the reactor at the set point: F (1 - 0.6) / 50 = 2 * 0.6**3
    assert case.system.evaluate([0.6], [54.0])[0] == pytest.approx(0.0, abs=1e-12)


def test_solve_result(case):
    res = case.controller.solve([0.75], warm_start=False)
    assert isinstance(res, MPCResult)
    assert res.success and res.status == "Solve_Succeeded"
    assert res.x.shape == (10, 1) and res.u.shape == (9, 1) and res.u0.shape == (1,)
    assert res.x[0, 0] == 0.75
    assert res.iterations > 0 and res.solve_time > 0
    # the prediction obeys the Euler model, the bounds and the move bound h * 50 = 25
    f = case.system.evaluate
    for t in range(9):
        assert res.x[t + 1, 0] == pytest.approx(res.x[t, 0] + 0.5 * f(res.x[t], res.u[t])[0], abs=1e-7)
    assert np.all(res.x >= 0.1 - 1e-7) and np.all(res.x <= 0.9 + 1e-7)
    assert np.all(np.abs(np.diff(res.u[:, 0])) <= 25 + 1e-6)
    assert res.x[-1, 0] == pytest.approx(0.6, abs=1e-5)
    np.testing.assert_allclose(case.controller(0.75), res.u0, atol=1e-6)


def test_labels_saturate_at_upper_bound_for_high_concentration(case):
    states = grid_states([(0.7, 0.9)], 21)
    labels = np.array([case.controller.solve(x).u0[0] for x in states])
    np.testing.assert_array_equal(labels, 75.0)
    # ... and not below: at the set point the MPC holds the steady-state feed
    assert case.controller(0.6)[0] == pytest.approx(54.0, abs=1e-5)
    assert case.controller(0.4)[0] < 75.0


def test_warm_and_cold_solves_agree(case):
    mpc = case.controller
    mpc.reset()
    xs = np.linspace(0.1, 0.9, 17)
    warm = np.array([mpc.solve([x]).u0[0] for x in xs])
    cold = np.array([mpc.solve([x], warm_start=False).u0[0] for x in xs])
    np.testing.assert_allclose(warm, cold, atol=1e-5)


def test_closed_loop_reaches_setpoint(case):
    sim = simulate_closed_loop(case.system, case.controller, case.x0, dt=0.1, t_final=5.0)
    assert sim.x.shape == (51, 1) and sim.u.shape == (50, 1) and sim.t[-1] == pytest.approx(5.0)
    assert sim.x[0, 0] == 0.75
    assert abs(sim.x[-1, 0] - 0.6) < 1e-3
    assert sim.u[0, 0] == 75.0  # saturated at the start
    # concentration decreases monotonically, never undershoots the set point
    assert np.all(np.diff(sim.x[:, 0]) <= 1e-9) and sim.x[:, 0].min() > 0.6 - 1e-4
    assert np.all((sim.u >= 0) & (sim.u <= 75))
    assert sim.iae == pytest.approx(np.abs(sim.x[1:, 0] - 0.6).sum())
    assert 0.3 < sim.iae < 1.5
    assert np.all(sim.action_time > 0)


def test_two_state_two_input_system(two_by_two):
    mpc = NonlinearMPC(two_by_two, horizon=12, step=0.2, terminal_weight=10.0, move_weight=1e-3)
    res = mpc.solve([1.5, 0.2])
    assert res.success
    assert res.x.shape == (12, 2) and res.u.shape == (11, 2) and mpc([1.5, 0.2]).shape == (2,)
    assert np.all(np.abs(np.diff(res.u, axis=0)) <= 0.2 * np.array([4.0, 10.0]) + 1e-6)
    sim = simulate_closed_loop(two_by_two, mpc, [1.5, 0.2], dt=0.1, t_final=6.0)
    np.testing.assert_allclose(sim.x[-1], [0.5, 0.5], atol=1e-3)
    rk4 = NonlinearMPC(two_by_two, horizon=12, step=0.2, terminal_weight=10.0,
                       move_weight=1e-3, discretization="rk4")
    assert rk4.solve([1.5, 0.2]).success


def test_controller_pickles(case):
    mpc = case.controller
    mpc.solve([0.5])
    copy = pickle.loads(pickle.dumps(mpc))
    assert copy._solver is None  # rebuilt lazily
    np.testing.assert_allclose(copy.solve([0.55], warm_start=False).u0,
                               mpc.solve([0.55], warm_start=False).u0, rtol=0, atol=0)


def test_rk4_preset_solves():
    case = isothermal_cstr(discretization="rk4")
    res = case.controller.solve([0.75])
    assert res.success and 0 <= res.u0[0] <= 75


def test_system_from_casadi_function():
    import casadi as ca

    x, u = ca.SX.sym("x"), ca.SX.sym("u")
    fun = ca.Function("f", [x, u], [-x + u])
    sys = NonlinearSystem(fun, [(-1, 1)], [(-1, 1)], setpoint=0.2)
    assert NonlinearMPC(sys, horizon=5, step=0.1)(0.0).shape == (1,)


def test_system_with_local_dynamics_pickles_without_cloudpickle(two_by_two):
    # only the traced casadi.Function is stored, not the Python callable
    copy = pickle.loads(pickle.dumps(two_by_two))
    np.testing.assert_allclose(copy.evaluate([1.0, 0.5], [0.2, 3.0]),
                               two_by_two.evaluate([1.0, 0.5], [0.2, 3.0]))
    mpc = NonlinearMPC(copy, horizon=6, step=0.2, terminal_weight=5.0, move_weight=1e-3)
    assert mpc.solve([1.0, 1.0]).success

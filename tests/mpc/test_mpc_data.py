import numpy as np
import pytest

pytest.importorskip("casadi")

from sktree_symbolic.mpc import (  # noqa: E402
    MPCDataset,
    generate_dataset,
    grid_states,
    isothermal_cstr,
    latin_hypercube_states,
    uniform_states,
)


def test_grid_states():
    X = grid_states([(0.1, 0.9)], 5)
    np.testing.assert_allclose(X.ravel(), [0.1, 0.3, 0.5, 0.7, 0.9])
    X2 = grid_states([(0, 1), (10, 20)], [2, 3])
    assert X2.shape == (6, 2)
    np.testing.assert_allclose(X2[:3], [[0, 10], [0, 15], [0, 20]])


def test_uniform_states_seeded(case):
    A = uniform_states(case.state_bounds, 50, random_state=3)
    B = uniform_states(case, 50, random_state=3)  # a case study gives its bounds
    np.testing.assert_array_equal(A, B)
    assert A.shape == (50, 1) and A.min() >= 0.1 and A.max() <= 0.9
    assert not np.array_equal(A, uniform_states(case.state_bounds, 50, random_state=4))


def test_latin_hypercube_is_stratified():
    X = latin_hypercube_states([(0.0, 1.0), (-2.0, 2.0)], 10, random_state=0)
    assert X.shape == (10, 2)
    np.testing.assert_array_equal(np.sort(np.floor(X[:, 0] * 10)), np.arange(10))
    np.testing.assert_array_equal(np.sort(np.floor((X[:, 1] + 2) / 4 * 10)), np.arange(10))
    np.testing.assert_array_equal(X, latin_hypercube_states([(0.0, 1.0), (-2.0, 2.0)], 10, random_state=0))


def test_generate_dataset(case):
    states = grid_states(case.state_bounds, 41)
    data = generate_dataset(case.controller, states, progress=False)
    assert isinstance(data, MPCDataset)
    assert data.X.shape == (41, 1) and data.U.shape == (41, 1) and data.n_failed == 0
    np.testing.assert_array_equal(data.X, states)
    assert data.status.shape == (41,) and set(data.status) == {"Solve_Succeeded"}
    assert data.solve_time.shape == (41,) and np.all(data.solve_time > 0)
    np.testing.assert_array_equal(data.U[data.X[:, 0] >= 0.7], 75.0)
    # labels are the controller's own (warm-started along the chunk vs cold: same optimum)
    cold = np.array([case.controller.solve(x, warm_start=False).u0 for x in states[::5]])
    np.testing.assert_allclose(data.U[::5], cold, atol=1e-5)


def test_serial_and_parallel_are_identical(case):
    states = latin_hypercube_states(case.state_bounds, 120, random_state=1)
    serial = generate_dataset(case.controller, states, n_jobs=1, progress=False, chunk_size=20)
    parallel = generate_dataset(case.controller, states, n_jobs=2, progress=False, chunk_size=20)
    np.testing.assert_array_equal(serial.X, states)  # input order, although solved sorted
    np.testing.assert_array_equal(serial.X, parallel.X)
    np.testing.assert_array_equal(serial.U, parallel.U)
    np.testing.assert_array_equal(serial.status, parallel.status)
    np.testing.assert_array_equal(serial.iterations, parallel.iterations)


def test_failed_solves_are_counted_reported_and_left_out():
    case = isothermal_cstr(ipopt_options={"max_iter": 10})
    states = grid_states(case.state_bounds, 9)
    with pytest.warns(UserWarning, match=(
        r"2 of 9 MPC solves failed "
        r".*Maximum_Iterations_Exceeded.*first failed state: \[0\.7\]"
    )):
        data = generate_dataset(case.controller, states, progress=False, warm_start=False)
    assert data.n_failed == 2 and data.n_samples == 7
    np.testing.assert_allclose(data.failed_states.ravel(), [0.7, 0.9])
    assert set(data.failed_status) == {"Maximum_Iterations_Exceeded"}
    assert set(data.status) == {"Solve_Succeeded"}
    np.testing.assert_allclose(data.X.ravel(), [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.8])
    good = isothermal_cstr().controller
    np.testing.assert_allclose(data.U, [good.solve(x, warm_start=False).u0 for x in data.X], atol=1e-5)


def test_progress_bar_runs(case, capsys):
    data = generate_dataset(case.controller, [0.5, 0.6], progress=True)
    assert data.n_samples == 2
    assert "MPC solves" in capsys.readouterr().err


def test_order_and_chunking_do_not_change_labels(case):
    states = uniform_states(case.state_bounds, 30, random_state=2)
    a = generate_dataset(case.controller, states, progress=False, chunk_size=7)
    b = generate_dataset(case.controller, states, progress=False, sort=False, chunk_size=30)
    np.testing.assert_array_equal(a.X, states)
    np.testing.assert_allclose(a.U, b.U, atol=1e-5)  # same optima, different warm starts
    c = generate_dataset(case.controller, states, progress=False, warm_start=False, chunk_size=7)
    d = generate_dataset(case.controller, states, progress=False, warm_start=False, sort=False)
    np.testing.assert_array_equal(c.U, d.U)  # cold solves: bit-identical
    np.testing.assert_allclose(a.U, c.U, atol=1e-5)


def test_any_joblib_backend_gives_the_same_dataset(case):
    import joblib

    states = grid_states(case.state_bounds, 60)
    serial = generate_dataset(case.controller, states, n_jobs=1, progress=False, chunk_size=10)
    with joblib.parallel_config(backend="threading", n_jobs=2):
        threaded = generate_dataset(case.controller, states, progress=False, chunk_size=10)
    np.testing.assert_array_equal(serial.U, threaded.U)


def test_trajectory_states_follow_the_mpc_closed_loop():
    from sktree_symbolic.mpc import (
        double_integrator,
        feasible_initial_states,
        simulate_closed_loop,
        trajectory_states,
    )

    case = double_integrator()
    S = trajectory_states(case, 3, random_state=1, n_steps=6)
    assert S.shape == (18, 2)
    np.testing.assert_array_equal(S, trajectory_states(case, 3, random_state=1, n_steps=6))  # seeded
    X0 = feasible_initial_states(case, 3, random_state=1)
    np.testing.assert_array_equal(S[::6], X0)
    sim = simulate_closed_loop(case.system, case.controller.reset(), X0[1], case.dt, 6 * case.dt,
                               method=case.sim_method)
    np.testing.assert_allclose(S[6:12], sim.x[:-1], atol=1e-9)
    # labelled by generate_dataset: the MPC's own actions along the run
    data = generate_dataset(case.controller, S[6:12], progress=False, sort=False)
    np.testing.assert_allclose(data.U, sim.u, atol=1e-5)


def test_trajectory_states_of_a_law_follow_the_law():
    from sktree_symbolic.mpc import (
        double_integrator,
        feasible_initial_states,
        simulate_closed_loop,
        trajectory_states,
    )

    case = double_integrator()

    def law(x):  # a saturated LQR-like law, not the MPC
        return np.clip([-0.4 * x[0] - 1.0 * x[1]], -1.0, 1.0)

    S = trajectory_states(case, 2, random_state=4, n_steps=8, policy=law)
    X0 = feasible_initial_states(case, 2, random_state=4)
    sim = simulate_closed_loop(case.system, law, X0[1], case.dt, 8 * case.dt, method=case.sim_method)
    np.testing.assert_allclose(S[8:16], sim.x[:-1], atol=1e-9)
    # not the MPC's trajectory from the same state
    mpc = trajectory_states(case, 2, random_state=4, n_steps=8)
    assert np.abs(mpc[8:16] - S[8:16]).max() > 1e-2


def test_active_states_go_where_the_first_tree_errs():
    from sklearn.tree import DecisionTreeRegressor

    from sktree_symbolic.mpc import active_states

    X = grid_states([(0, 1), (0, 1)], 11)
    # exact (constant) on x0 < 0.5; on x0 >= 0.5 the error grows with x1
    U = np.where(X[:, 0] < 0.5, 0.0, 1.0 + X[:, 1] * np.sin(25 * X[:, 0]))
    tree = DecisionTreeRegressor(max_depth=2, random_state=0).fit(X, U)
    new = active_states(tree, X, U, [(0, 1), (0, 1)], 40, random_state=3)
    assert new.shape == (40, 2)
    np.testing.assert_array_equal(new, active_states(tree, X, U, [(0, 1), (0, 1)], 40, random_state=3))
    # the leaves' shares follow their error mass (largest remainders); none where the tree is exact
    err = np.abs(tree.predict(X) - U) / np.ptp(U)
    leaves, where = np.unique(tree.apply(X), return_inverse=True)
    mass = np.bincount(where, weights=err)
    assert mass.min() < 1e-12 < mass.max()
    counts = np.array([(tree.apply(new) == k).sum() for k in leaves])
    assert counts[mass < 1e-12].sum() == 0
    assert counts.sum() == 40 and np.all(np.abs(counts - 40 * mass / mass.sum()) < 1)
    assert active_states(tree, X, tree.predict(X), [(0, 1), (0, 1)], 5).shape == (0, 2)  # exact fit
    with pytest.raises(TypeError, match="`estimator` must be a fitted tree with `predict` and `apply`"):
        active_states(object(), X, U, [(0, 1), (0, 1)], 5)

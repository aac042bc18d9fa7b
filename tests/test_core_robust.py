"""The estimator cannot be fooled: units, one clock, bounds that bind, bad targets, defaults.

Each test is written against a way the estimator once gave a silently wrong,
late or failing result (issue "a solver core that cannot be fooled"); the data
differ from the issue's reproductions.
"""

import time
import warnings

import numpy as np
import pytest
from _clock import PastTheDeadline
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from sklearn.exceptions import ConvergenceWarning

from sktree_symbolic import SymbolicTreeRegressor
from sktree_symbolic._estimator import BoundBindingWarning
from sktree_symbolic._problem import Deadline, TreeProblem
from sktree_symbolic.methods import Greedy
from sktree_symbolic.solvers import SolveReport


def _steps(n=24, seed=0, n_features=1):
    rng = np.random.RandomState(seed)
    X = rng.uniform(0.0, 3.0, size=(n, n_features))
    y = np.where(X[:, 0] < 1.1, 0.5 + X[:, 0], np.where(X[:, 0] < 2.2, 2.0, 4.0 - X[:, 0]))
    return X, y + 0.05 * rng.randn(n)


# ----------------------------------------------------------------- units
@pytest.mark.parametrize("method", ["milp", "exact"])
@pytest.mark.parametrize("y_scale", [1e-7, 1e-4, 1e5])
def test_target_units_do_not_change_the_tree(method, y_scale):
    X, y = _steps(seed=3)
    params = dict(max_depth=2, basis="linear", coef_penalty=1e-3, split_penalty=0.01,
                  coef_bound=1e3, method=method, mip_gap=1e-6)
    ref = SymbolicTreeRegressor(**params).fit(X, y)
    scaled = SymbolicTreeRegressor(**{**params, "split_penalty": 0.01 * y_scale,
                                      "coef_bound": 1e3 * y_scale}).fit(X, y * y_scale)
    assert scaled.is_optimal_ and scaled.mip_gap_ <= 1e-6
    np.testing.assert_array_equal(scaled.tree_.feature, ref.tree_.feature)
    np.testing.assert_allclose(scaled.tree_.threshold, ref.tree_.threshold)
    assert scaled.objective_ == pytest.approx(ref.objective_ * y_scale, rel=1e-6)
    np.testing.assert_allclose(scaled.predict(X), ref.predict(X) * y_scale,
                               rtol=1e-6, atol=1e-9 * y_scale)


@pytest.mark.parametrize("method", ["milp", "exact"])
def test_huge_feature_values_with_linear_leaves(method):
    X, y = _steps(seed=5)
    offset, span = 3.0e7, 1.0e7
    Xb = offset + span * X
    params = dict(max_depth=2, basis="linear", coef_penalty=0.0, split_penalty=0.02,
                  coef_bound=1e9, method=method, mip_gap=1e-6)
    ref = SymbolicTreeRegressor(**params).fit(X, y)
    big = SymbolicTreeRegressor(**params).fit(Xb, y)
    assert big.is_optimal_
    assert big.objective_ == pytest.approx(ref.objective_, rel=1e-5)
    np.testing.assert_allclose(big.tree_.threshold[big.tree_.feature >= 0],
                               offset + span * ref.tree_.threshold[ref.tree_.feature >= 0])


def test_tiny_targets_keep_their_coefficients():
    X, y = _steps(seed=2)
    model = SymbolicTreeRegressor(max_depth=1, basis="linear", coef_penalty=0.0,
                                  coef_bound=1.0, method="exact").fit(X, y * 1e-12)
    ref = SymbolicTreeRegressor(max_depth=1, basis="linear", coef_penalty=0.0,
                                coef_bound=1e12, method="exact").fit(X, y)
    assert np.count_nonzero(model.tree_.coef) == np.count_nonzero(ref.tree_.coef) > 0
    np.testing.assert_allclose(model.predict(X), ref.predict(X) * 1e-12, rtol=1e-6)


def test_optimal_is_never_claimed_above_the_requested_gap():
    X, y = _steps()
    model = SymbolicTreeRegressor(max_depth=1, basis="constant", method="exact",
                                  mip_gap=1e-4).fit(X, y)
    problem = TreeProblem.from_user(X, model.basis_.transform(X), y[:, None],
                                    np.full(len(y), 1 / len(y)), np.ones(1), 1, 0.0, 0.0,
                                    (-100.0, 100.0))
    # A solver that says "optimal" with a bound far below its objective.
    report = SolveReport("fake", "optimal", True, True, None,
                         0.5 * model.objective_ / problem.scaling.objective_scale, 0.0, False)
    Phi = model.basis_.transform(X)
    with pytest.warns(ConvergenceWarning, match="relative gap 0.5"):
        model._set_result(model.tree_, report, problem, X, Phi, y[:, None],
                          np.full(len(y), 1 / len(y)), Deadline())
    assert not model.is_optimal_
    assert model.mip_gap_ == pytest.approx(0.5)


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(k=st.integers(-9, 9), on=st.sampled_from(["X", "y"]),
       method=st.sampled_from(["exact", "milp"]), seed=st.integers(0, 1000))
def test_property_units_scale_out(k, on, method, seed):
    """Scaling X or y by 10^k (penalties and bounds to match) gives the same splits."""
    rng = np.random.RandomState(seed)
    X = rng.uniform(-1.0, 1.0, size=(14, 2))
    y = np.where(X[:, 0] > 0.1, 1.0 + X[:, 1], -0.5 * X[:, 0]) + 0.1 * rng.randn(14)
    factor = 10.0**k
    params = dict(max_depth=2, basis="constant", split_penalty=0.02, coef_penalty=0.0,
                  coef_bound=10.0, method=method, mip_gap=1e-7)
    ref = SymbolicTreeRegressor(**params).fit(X, y)
    if on == "X":
        other = SymbolicTreeRegressor(**params).fit(X * factor, y)
        thresholds = ref.tree_.threshold * np.where(ref.tree_.feature >= 0, factor, 1.0)
        objective = ref.objective_
    else:
        other = SymbolicTreeRegressor(**{**params, "split_penalty": 0.02 * factor,
                                         "coef_bound": 10.0 * factor}).fit(X, y * factor)
        thresholds = ref.tree_.threshold
        objective = ref.objective_ * factor
    assert ref.is_optimal_ and other.is_optimal_
    assert other.objective_ == pytest.approx(objective, rel=1e-6)
    np.testing.assert_array_equal(other.tree_.feature, ref.tree_.feature)
    np.testing.assert_allclose(other.tree_.threshold, thresholds, rtol=1e-9)


def test_milp_and_exact_agree_when_both_prove_optimality():
    X, y = _steps(n=18, seed=8, n_features=2)
    params = dict(max_depth=2, basis="linear", split_penalty=0.01, coef_penalty=1e-3,
                  mip_gap=1e-8)
    milp = SymbolicTreeRegressor(method="milp", **{**params, "split_penalty": 1e-7}).fit(
        X, y * 1e-5)
    exact = SymbolicTreeRegressor(method="exact", **{**params, "split_penalty": 1e-7}).fit(
        X, y * 1e-5)
    assert exact.is_optimal_ and milp.is_optimal_
    assert milp.objective_ == pytest.approx(exact.objective_, rel=1e-6)


# ------------------------------------------------------------- the clock
@pytest.mark.parametrize("method", ["milp", "exact", "greedy"])
def test_solve_time_is_the_wall_time_of_the_whole_fit(method):
    X, y = _steps(n=30, seed=4, n_features=2)
    start = time.perf_counter()
    model = SymbolicTreeRegressor(max_depth=2, basis="linear", method=method).fit(X, y)
    wall = time.perf_counter() - start
    # 1 s of slack below: a loaded machine may stall the process between the two clocks
    assert 0.8 * wall - 1.0 <= model.solve_time_ <= wall


@pytest.mark.parametrize("method", ["milp", "exact", "greedy"])
def test_time_limit_bounds_the_whole_fit(method):
    rng = np.random.RandomState(7)
    X = rng.uniform(size=(300, 3))
    y = np.sin(4 * X[:, 0]) * X[:, 1] + X[:, 2] ** 2 + 0.1 * rng.randn(300)
    limit = 1.0
    with PastTheDeadline(limit) as clock, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = SymbolicTreeRegressor(max_depth=3, basis="polynomial", time_limit=limit,
                                      method=Greedy(refine="exact") if method == "greedy"
                                      else method).fit(X, y)
    # The limit is a wall-clock limit of fit: 1.5 x time_limit + 1 s (the
    # issue's tolerance), counted as work so that a loaded machine does not decide.
    assert clock.work_after <= 0.5 * limit + 1.0, clock
    assert model.solve_time_ <= clock.wall
    assert model.predict(X).shape == (300,)


# ------------------------------------------------------ bounds that bind
def test_binding_coefficient_bound_is_named():
    X = np.linspace(0, 1, 20).reshape(-1, 1)
    y = 700.0 + 30.0 * X[:, 0]
    with pytest.warns(BoundBindingWarning, match=r"coef_bound=\(-100, 100\) binds"):
        SymbolicTreeRegressor(max_depth=0, basis="linear", method="exact").fit(X, y)


def test_non_binding_bounds_do_not_warn():
    X = np.linspace(0, 1, 20).reshape(-1, 1)
    y = 7.0 + 3.0 * X[:, 0]
    with warnings.catch_warnings():
        warnings.simplefilter("error", BoundBindingWarning)
        SymbolicTreeRegressor(max_depth=0, basis="linear", method="exact",
                              prediction_bounds=(0.0, 20.0)).fit(X, y)


def test_binding_prediction_bounds_are_named():
    X = np.linspace(0, 1, 20).reshape(-1, 1)
    y = 3.0 * X[:, 0]
    with pytest.warns(BoundBindingWarning, match=r"prediction_bounds=\(0, 2\) bind"):
        SymbolicTreeRegressor(max_depth=0, basis="linear", method="exact",
                              prediction_bounds=(0.0, 2.0)).fit(X, y)


# --------------------------------------------------------------- targets
def test_string_targets_are_refused_with_the_reason():
    X = np.arange(6.0).reshape(-1, 1)
    with pytest.raises(ValueError, match="y must hold numbers .* got strings such as 'a'"):
        SymbolicTreeRegressor(method="exact").fit(X, ["a", "b", "a", "b", "a", "b"])


def test_bool_targets_are_zero_one_numbers():
    X = np.arange(8.0).reshape(-1, 1)
    y = X[:, 0] > 3.5
    model = SymbolicTreeRegressor(max_depth=1, basis="constant", method="exact",
                                  coef_penalty=0.0).fit(X, y)
    np.testing.assert_allclose(model.predict(X), y.astype(float), atol=1e-9)


# -------------------------------------------------------------- defaults
def test_default_is_auto_and_says_what_it_proved():
    assert SymbolicTreeRegressor().method == "auto"
    rng = np.random.RandomState(1)
    X = rng.uniform(-1, 1, size=(60, 3))
    y = np.where(X[:, 0] > 0.2, X[:, 1] ** 2, 1 - X[:, 2])
    model = SymbolicTreeRegressor().fit(X, y)
    assert model.method_ == "exact"
    assert model.is_optimal_ and model.mip_gap_ <= 1e-4


def test_decision_path_follows_apply():
    X, y = _steps(n=30, seed=6, n_features=2)
    model = SymbolicTreeRegressor(max_depth=2, basis="linear", method="exact").fit(X, y)
    path = model.decision_path(X).toarray().astype(bool)
    leaves = model.apply(X)
    assert path[:, 0].all()
    assert np.array_equal(path[np.arange(len(X)), leaves], np.ones(len(X), dtype=bool))
    # one node per level along each path: depth + 1 nodes for a sample at a leaf of that depth
    depths = model.tree_.node_depths()
    np.testing.assert_array_equal(path.sum(axis=1), depths[leaves] + 1)
    assert path[:, model.tree_.is_leaf].sum(axis=1).tolist() == [1] * len(X)

"""SymbolicTreeRegressor: optimality against an independent computation, API, errors."""

import pickle
import re
import warnings

import numpy as np
import pytest
from brute_force import best_tree_cost, leaf_cost
from sklearn.base import clone
from sklearn.exceptions import ConvergenceWarning
from sklearn.model_selection import GridSearchCV, KFold
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import StandardScaler
from sklearn.utils.estimator_checks import parametrize_with_checks

from sktree_symbolic import FunctionBasis, SymbolicTreeRegressor
from sktree_symbolic.methods import MILP
from sktree_symbolic.testing import EXPECTED_FAILED_CHECKS, PastTheDeadline, check_estimator_instances


def _data(n=10, n_features=1, seed=0, noise=0.2):
    rng = np.random.RandomState(seed)
    X = rng.uniform(0.1, 1.0, size=(n, n_features))
    y = np.sin(5 * X[:, 0]) + (X[:, 1] if n_features > 1 else 0) + noise * rng.randn(n)
    return X, y


CASES = [
    # n_features, depth, split_penalty, coef_penalty, coef_bound, prediction_bounds, basis
    (1, 0, 0.01, 0.01, 5.0, None, "polynomial"),
    (1, 1, 0.01, 0.0, 5.0, None, "polynomial"),
    (1, 2, 0.01, 0.01, 5.0, None, "polynomial"),
    (1, 2, 0.0, 0.05, (-2.0, 3.0), (-0.5, 1.2), "cubic"),
    (2, 1, 0.02, 0.01, 5.0, None, "linear"),
    (2, 2, 0.005, 0.01, 10.0, (-2.0, 2.0), "linear"),
]


@pytest.mark.parametrize("n_features, depth, lc, lm, cb, pb, basis", CASES)
def test_objective_is_the_exhaustive_optimum(n_features, depth, lc, lm, cb, pb, basis):
    X, y = _data(n=9, n_features=n_features, seed=depth + 3 * n_features)
    model = SymbolicTreeRegressor(
        max_depth=depth, basis=basis, split_penalty=lc, coef_penalty=lm, coef_bound=cb,
        prediction_bounds=pb, mip_gap=1e-9,
    ).fit(X, y)
    Phi = model.basis_.transform(X)
    bounds = (-cb, cb) if np.isscalar(cb) else cb
    expected = best_tree_cost(X, Phi, y, np.ones(len(y)), depth, lc, lm, bounds, pb)
    assert model.is_optimal_
    assert model.objective_ == pytest.approx(expected, abs=1e-6)
    assert model.objective_bound_ <= model.objective_ + 1e-9
    assert 0 <= model.mip_gap_ <= 1e-6


def test_objective_is_recomputed_from_predict_and_coefficients():
    X, y = _data(n=12, seed=4)
    model = SymbolicTreeRegressor(max_depth=2, split_penalty=0.01, coef_penalty=0.02).fit(X, y)
    mae = np.mean(np.abs(y - model.predict(X)))
    n_splits = model.tree_.node_count - model.tree_.n_leaves
    l1 = np.abs(model.tree_.coef).sum()
    assert model.objective_ == pytest.approx(mae + 0.01 * n_splits + 0.02 * l1, rel=1e-12)


def test_piecewise_exact_law_is_recovered_with_cart_thresholds():
    X = np.linspace(0.0, 2.0, 12).reshape(-1, 1)
    y = np.where(X[:, 0] < 1.0, X[:, 0] ** 2, 3.0 - X[:, 0])
    model = SymbolicTreeRegressor(max_depth=1, coef_penalty=0.0).fit(X, y)
    # the threshold sits midway between the training values on either side
    left, right = X[5, 0], X[6, 0]
    assert model.tree_.threshold[0] == pytest.approx(0.5 * (left + right))
    np.testing.assert_allclose(model.predict(X), y, atol=1e-9)
    assert model.objective_ == pytest.approx(0.0, abs=1e-9)
    assert model.get_depth() == 1 and model.get_n_leaves() == 2 and model.n_leaves_ == 2
    leaves = model.apply(X)
    assert set(leaves[:6]) == {model.tree_.children_left[0]}
    assert set(leaves[6:]) == {model.tree_.children_right[0]}


def test_split_penalty_prunes_useless_splits():
    X = np.linspace(0.0, 1.0, 10).reshape(-1, 1)
    y = 2.0 + 3.0 * X[:, 0]
    model = SymbolicTreeRegressor(max_depth=2, basis="linear", split_penalty=0.01).fit(X, y)
    assert model.get_depth() == 0 and model.tree_.node_count == 1
    np.testing.assert_allclose(model.tree_.coef[0], [2.0, 3.0], atol=1e-7)
    assert model.objective_ == pytest.approx(1e-4 * 5.0, abs=1e-7)


def test_depth_zero_is_sparse_regression_and_matches_linprog():
    X, y = _data(n=15, seed=2)
    model = SymbolicTreeRegressor(max_depth=0, basis="paper", coef_penalty=1e-3,
                                  coef_bound=50).fit(X, y)
    Phi = model.basis_.transform(X)
    w = np.full(len(y), 1 / len(y))
    ref = leaf_cost(Phi, y, w, np.ones(len(y), bool), (-50, 50), 1e-3, None)
    assert model.objective_ == pytest.approx(ref, abs=1e-7)
    assert model.tree_.coef.shape == (1, 19)
    assert model.basis_names_[0] == "1" and len(model.basis_names_) == 19


def test_sample_weight_weights_the_absolute_error():
    X, y = _data(n=10, seed=5)
    w = np.arange(1, 11, dtype=float)
    model = SymbolicTreeRegressor(max_depth=1, split_penalty=0.01, coef_penalty=0.01,
                                  coef_bound=5, mip_gap=1e-9).fit(X, y, sample_weight=w)
    Phi = model.basis_.transform(X)
    expected = best_tree_cost(X, Phi, y, w, 1, 0.01, 0.01, (-5, 5))
    assert model.objective_ == pytest.approx(expected, abs=1e-6)
    # integer weights are repeated samples
    rep = np.repeat(np.arange(10), w.astype(int))
    repeated = SymbolicTreeRegressor(max_depth=1, split_penalty=0.01, coef_penalty=0.01,
                                     coef_bound=5, mip_gap=1e-9).fit(X[rep], y[rep])
    assert repeated.objective_ == pytest.approx(model.objective_, abs=1e-6)


def test_zero_weight_samples_are_left_out():
    X, y = _data(n=12, seed=6)
    w = np.ones(12)
    w[[2, 7]] = 0
    a = SymbolicTreeRegressor(max_depth=1).fit(X, y, sample_weight=w)
    b = SymbolicTreeRegressor(max_depth=1).fit(np.delete(X, [2, 7], 0), np.delete(y, [2, 7]))
    np.testing.assert_array_equal(a.tree_.threshold, b.tree_.threshold)
    np.testing.assert_allclose(a.tree_.coef, b.tree_.coef)


def test_prediction_bounds_hold_on_every_training_sample():
    X, y = _data(n=12, seed=7)
    model = SymbolicTreeRegressor(max_depth=1, basis="cubic", coef_penalty=0.0,
                                  prediction_bounds=(-0.3, 0.9)).fit(X, y)
    Phi = model.basis_.transform(X)
    for leaf in np.flatnonzero(model.tree_.is_leaf):
        pred = Phi @ model.tree_.coef[leaf]
        assert pred.min() >= -0.3 - 1e-7 and pred.max() <= 0.9 + 1e-7


def test_same_data_same_tree():
    X, y = _data(n=14, n_features=2, seed=8)
    a = SymbolicTreeRegressor(max_depth=2, basis="linear").fit(X, y)
    b = SymbolicTreeRegressor(max_depth=2, basis="linear").fit(X, y)
    for name in ("children_left", "children_right", "feature", "threshold", "coef"):
        np.testing.assert_array_equal(getattr(a.tree_, name), getattr(b.tree_, name))


def test_fitted_attributes():
    X, y = _data(n=10, n_features=2, seed=9)
    model = SymbolicTreeRegressor(max_depth=2, basis="linear", method="milp").fit(X, y)
    t = model.tree_
    assert t.coef.shape == (t.node_count, 3)
    assert list(model.basis_names_) == ["1", "x0", "x1"]
    assert model.n_features_in_ == 2 and model.n_outputs_ == 1
    assert t.n_node_samples[0] == 10
    for n in range(t.node_count):
        if t.children_left[n] == -1:
            assert t.feature[n] == -2 and t.threshold[n] == -2
        else:
            assert t.n_node_samples[n] == (t.n_node_samples[t.children_left[n]]
                                           + t.n_node_samples[t.children_right[n]])
            assert not t.coef[n].any()
    assert model.solver_status_ == "optimal"  # a value of solvers.Status
    assert model.solve_time_ > 0 and model.method_ == "milp"
    # depth-2 tree on 10 samples, 2 features, 3 bases: z over the 4 terminal nodes
    # (40) + d (3) + a (6) binaries
    assert model.n_binary_ == 49
    assert model.n_variables_ > model.n_binary_ and model.n_constraints_ > 0


def test_export_text_shows_splits_and_expressions():
    X = np.linspace(0.0, 2.0, 12).reshape(-1, 1)
    y = np.where(X[:, 0] < 1.0, X[:, 0] ** 2, 3.0 - X[:, 0])
    model = SymbolicTreeRegressor(max_depth=1, coef_penalty=0.0).fit(X, y)
    assert model.export_text() == (
        "|--- x0 <  1\n"
        "|   |--- y = x0**2  (samples: 6)\n"
        "|--- x0 >= 1\n"
        "|   |--- y = 3 - x0  (samples: 6)\n"
    )


def test_time_limited_solve_returns_best_tree_with_warning():
    # Too large for the exact search's tie-break after the MILP (auto's rule),
    # so the MILP's own unfinished result is what the fit returns.
    X, y = _data(n=400, n_features=3, seed=10)
    model = SymbolicTreeRegressor(max_depth=2, basis="linear",
                                  method=MILP(options={"mip_max_nodes": 1}))
    with pytest.warns(ConvergenceWarning, match="stopped before proving optimality"):
        model.fit(X, y)
    assert not model.is_optimal_
    assert model.mip_gap_ > 0
    assert model.objective_bound_ < model.objective_
    assert model.predict(X).shape == (400,)


def test_time_limit_is_honoured():
    # Far from certified in 1 s: the exact search alone takes more than 20 s of CPU here
    # (the MILP plan's exact seed certified the former 60-sample depth-2 problem in its share).
    X, y = _data(n=150, n_features=3, seed=11)
    model = SymbolicTreeRegressor(max_depth=3, basis="cubic", time_limit=1.0, method="milp")
    with PastTheDeadline(1.0) as clock, warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        model.fit(X, y)
    assert model.solver_status_ == "time_limit"
    assert not model.is_optimal_
    assert clock.work_after < 9.0, clock  # work, not wall: a loaded machine does not decide
    assert any(issubclass(w.category, ConvergenceWarning) for w in caught)


def test_multi_output_fit_sums_scaled_errors():
    X, y = _data(n=10, seed=12)
    Y = np.column_stack([y, 100 * y + 3])
    model = SymbolicTreeRegressor(max_depth=1, basis="linear", coef_penalty=0.0, coef_bound=1e3,
                                  output_weights=[1.0, 0.01], mip_gap=1e-9).fit(X, Y)
    assert model.predict(X).shape == (10, 2)
    assert model.tree_.coef.shape == (model.tree_.node_count, 2, 2)
    # the second output is an affine image of the first: both fit alike
    P = model.predict(X)
    np.testing.assert_allclose(P[:, 1], 100 * P[:, 0] + 3, atol=1e-6)
    single = SymbolicTreeRegressor(max_depth=1, basis="linear", coef_penalty=0.0, coef_bound=1e3,
                                   mip_gap=1e-9).fit(X, y)
    assert model.objective_ == pytest.approx(2 * single.objective_, abs=1e-6)


# --------------------------------------------------------------- bad input
def test_paper_basis_refuses_non_positive_features():
    X = np.array([[0.5], [-0.2], [0.7]])
    with pytest.raises(ValueError, match=re.escape(
            "PaperBasis: basis function 'x0*exp(1/x0)' (and the other 1/x terms) needs "
            "feature 'x0' > 0; got 1 value(s) in [-0.2, -0.2]")):
        SymbolicTreeRegressor(basis="paper").fit(X, [1, 2, 3])


def test_paper_basis_overflow_names_function_and_range():
    X = np.array([[0.001], [0.5], [0.7]])
    with pytest.raises(ValueError, match=re.escape(
            "PaperBasis: basis function 'x0*exp(1/x0)' is not finite (overflow or outside "
            "its domain) for 1 sample(s) of feature 'x0' with values in [0.001, 0.001]")):
        SymbolicTreeRegressor(basis="paper").fit(X, [1, 2, 3])


def test_function_basis_domain_error():
    X = np.array([[1.0], [-1.0], [2.0]])
    with pytest.raises(ValueError, match=re.escape(
            "FunctionBasis: basis function 'log(x0)' is not finite")):
        SymbolicTreeRegressor(basis=FunctionBasis(["log(x)"])).fit(X, [1, 2, 3])


@pytest.mark.parametrize("param, value, message", [
    ("coef_bound", (1.0, 2.0), "coef_bound=(1.0, 2.0) must contain 0"),
    ("coef_bound", (2.0, -1.0), "coef_bound must be finite with lower < upper; got (2.0, -1.0)"),
    ("coef_bound", ("a", 1), "coef_bound must be a positive number b"),
    ("prediction_bounds", (3.0, 3.0), "prediction_bounds must be finite with lower < upper"),
    ("prediction_bounds", (0, np.inf), "prediction_bounds must be finite"),
    ("output_weights", [1.0, 2.0], "output_weights must hold 1 positive finite numbers"),
    ("basis", "nope", "The 'basis' parameter of SymbolicTreeRegressor must be a str among"),
    ("max_depth", -1, "The 'max_depth' parameter of SymbolicTreeRegressor must be an int"),
    ("split_penalty", -0.1, "The 'split_penalty' parameter"),
    ("mip_gap", 2.0, "The 'mip_gap' parameter"),
])
def test_bad_parameters_are_named(param, value, message):
    X, y = _data(n=6)
    with pytest.raises((ValueError, TypeError), match=re.escape(message)):
        SymbolicTreeRegressor(**{param: value}).fit(X, y)


def test_unknown_solver_lists_available_ones():
    X, y = _data(n=6)
    with pytest.raises(ValueError, match=r"method=MILP\(solver='no_such_solver'\): not available "
                                         r"through Pyomo on this machine\. Available: "
                                         r"\[.*'highs'.*\]"):
        SymbolicTreeRegressor(method=MILP(solver="no_such_solver")).fit(X, y)


def test_infeasible_prediction_bounds_are_explained():
    X, y = _data(n=6)
    # without a constant-reaching coefficient range, predictions of 5 are out of reach
    with pytest.raises(ValueError, match="no coefficients within coef_bound keep every "
                                         "training prediction within prediction_bounds"):
        SymbolicTreeRegressor(basis="linear", coef_bound=1.0,
                              prediction_bounds=(5.0, 6.0)).fit(X, y)


def test_zero_total_sample_weight():
    X, y = _data(n=6)
    with pytest.raises(ValueError, match="Sample weights must contain at least one non-zero number"):
        SymbolicTreeRegressor().fit(X, y, sample_weight=np.zeros(6))


def test_nan_input_is_refused():
    X, y = _data(n=6)
    X[2, 0] = np.nan
    with pytest.raises(ValueError, match="Input X contains NaN"):
        SymbolicTreeRegressor().fit(X, y)
    model = SymbolicTreeRegressor(max_depth=0).fit(*_data(n=6))
    with pytest.raises(ValueError, match="Input X contains NaN"):
        model.predict(X)


# ----------------------------------------------------- scikit-learn API
def test_clone_pickle_pipeline():
    X, y = _data(n=12, n_features=2, seed=13)
    model = SymbolicTreeRegressor(max_depth=1, basis="linear", split_penalty=0.01)
    assert clone(model).get_params() == model.get_params()
    model.fit(X, y)
    again = pickle.loads(pickle.dumps(model))
    np.testing.assert_array_equal(again.predict(X), model.predict(X))
    pipe = make_pipeline(StandardScaler(), clone(model)).fit(X, y)
    assert pipe.predict(X).shape == (12,)
    assert pipe.score(X, y) > 0.5


def test_grid_search_over_depth_and_penalties():
    X, y = _data(n=24, seed=14, noise=0.05)
    grid = GridSearchCV(
        SymbolicTreeRegressor(basis="linear"),
        {"max_depth": [0, 1], "split_penalty": [0.0, 0.05], "coef_penalty": [0.0, 1e-3]},
        cv=KFold(3, shuffle=True, random_state=0), scoring="neg_mean_absolute_error",
    ).fit(X, y)
    # sin(5x) over [0.1, 1] is far from affine: a split wins
    assert grid.best_params_["max_depth"] == 1
    assert grid.best_estimator_.get_depth() == 1
    assert len(grid.cv_results_["params"]) == 8


@parametrize_with_checks(check_estimator_instances(),
                         expected_failed_checks=lambda est: EXPECTED_FAILED_CHECKS)
def test_sklearn_compatible(estimator, check):
    check(estimator)

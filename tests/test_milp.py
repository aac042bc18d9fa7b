"""The MILP layer: lazy prediction bounds, one-feature cuts, HiGHS threads."""

import warnings

import numpy as np
import pytest
from brute_force import best_tree_cost

from sktree_symbolic import PolynomialBasis, SymbolicTreeRegressor
from sktree_symbolic._problem import Deadline, SolverSettings, TreeProblem
from sktree_symbolic._tree import leaves_of
from sktree_symbolic.solvers import Status, milp
from sktree_symbolic.solvers.milp.highs import HighsSession


def _kinked(seed, n=14):
    rng = np.random.default_rng(seed)
    X = np.sort(rng.uniform(0, 1, n))[:, None]
    y = np.where(X[:, 0] < 0.5, 8 * X[:, 0] ** 3, 1 - 3 * (X[:, 0] - 0.5))
    return X, y + 0.05 * rng.normal(size=n)


def _problem(X, y, depth, prediction_bounds, coef_bounds=(-50.0, 50.0), lc=1e-3, lm=1e-4,
             basis=None, deadline=None, **settings):
    Phi = (basis or PolynomialBasis(degree=3)).fit_transform(X)
    w = np.full(len(y), 1.0 / len(y))
    problem = TreeProblem.from_user(X, Phi, y.reshape(len(y), -1), w, np.ones(1), depth, lc, lm,
                                    coef_bounds, prediction_bounds, deadline=deadline,
                                    settings=SolverSettings(**settings))
    return problem, Phi


@pytest.mark.parametrize("seed, depth, bounds", [(1, 1, (0.0, 2.0)), (5, 1, (-0.2, 1.2)),
                                                 (1, 2, (0.0, 2.0)), (0, 2, (-0.2, 1.2))])
def test_lazy_prediction_bounds_reach_the_exhaustive_optimum(seed, depth, bounds):
    X, y = _kinked(seed)
    problem, Phi = _problem(X, y, depth, bounds, mip_gap=1e-9)
    root, report = milp.solve(problem)
    # The first incumbent left the bounds, so rows were added and the model re-solved.
    assert report.stats["rounds"] > 1
    expected = best_tree_cost(X, Phi, y, np.ones(len(y)), depth, 1e-3, 1e-4, (-50, 50), bounds)
    assert report.is_optimal
    assert problem.scaling.objective_to_user(report.objective) == pytest.approx(expected, abs=1e-6)
    for leaf in leaves_of(root):  # every leaf's expression within the bounds, in user units
        pred = problem.Phi @ leaf.coef[0] * problem.scaling.y_scale[0]
        assert pred.min() >= bounds[0] - 1e-7 and pred.max() <= bounds[1] + 1e-7
    est = SymbolicTreeRegressor(max_depth=depth, basis="cubic", coef_bound=50,
                                prediction_bounds=bounds, split_penalty=1e-3,
                                coef_penalty=1e-4, mip_gap=1e-9).fit(X, y)
    assert est.objective_ == pytest.approx(expected, abs=1e-6)


def test_without_binding_bounds_no_rows_are_added():
    X, y = _kinked(1)
    problem, _ = _problem(X, y, 1, (-100.0, 100.0))
    _, report = milp.solve(problem)
    assert report.stats["rounds"] == 1
    _, unbounded = milp.solve(_problem(X, y, 1, None)[0])
    assert report.model_size == unbounded.model_size


def test_time_limit_during_the_bound_rounds_returns_a_feasible_tree(monkeypatch):
    # The first round's incumbent leaves the bounds; pretend it used the whole time limit.
    real = HighsSession.solve

    def timed_out(self, time_limit, start=None):
        run = real(self, time_limit, start)
        run.time_limit_reached = True
        return run

    monkeypatch.setattr(HighsSession, "solve", timed_out)
    X, y = _kinked(1)
    bounds = (0.0, 2.0)
    problem, Phi = _problem(X, y, 1, bounds, deadline=Deadline(30))
    root, report = milp.solve(problem)
    assert report.stats["rounds"] == 1
    assert "prediction bounds violated at the time limit" in report.message
    assert report.status is Status.TIME_LIMIT
    assert report.time_limit_reached and not report.is_optimal
    for leaf in leaves_of(root):  # the leaf LPs restored the bounds
        pred = problem.Phi @ leaf.coef[0] * problem.scaling.y_scale[0]
        assert pred.min() >= -1e-7 and pred.max() <= 2.0 + 1e-7
    assert report.bound <= report.objective
    expected = best_tree_cost(X, Phi, y, np.ones(len(y)), 1, 1e-3, 1e-4, (-50, 50), bounds)
    assert problem.scaling.objective_to_user(report.objective) >= expected - 1e-9


@pytest.mark.parametrize("lc", [0.0, 1e-3])
def test_one_feature_cuts_keep_the_optimum_at_depth_3(lc):
    # (1b) and (9) are only valid for one feature; depth 3 has rotations at two levels.
    rng = np.random.RandomState(3)
    X = rng.uniform(0, 1, size=(11, 1))
    y = np.sin(9 * X[:, 0]) + 0.05 * rng.randn(11)
    est = SymbolicTreeRegressor(max_depth=3, basis="linear", split_penalty=lc,
                                coef_penalty=1e-3, coef_bound=20, mip_gap=1e-9).fit(X, y)
    Phi = est.basis_.transform(X)
    expected = best_tree_cost(X, Phi, y, np.ones(len(y)), 3, lc, 1e-3, (-20, 20))
    assert est.is_optimal_
    assert est.objective_ == pytest.approx(expected, abs=1e-6)


def test_threads_option_works_after_other_highs_solves():
    # HiGHS's process-wide thread pool is sized by the first solve; a later
    # different ``threads`` used to be refused, and the fit found "no tree".
    X, y = _kinked(2, n=12)
    kwargs = dict(max_depth=1, basis="linear", split_penalty=1e-3)
    default = SymbolicTreeRegressor(**kwargs).fit(X, y)
    for threads in (1, 2, 1):  # n_jobs sets HiGHS's threads for the MILP
        est = SymbolicTreeRegressor(method="milp", n_jobs=threads, **kwargs).fit(X, y)
        assert est.is_optimal_
        np.testing.assert_array_equal(est.tree_.threshold, default.tree_.threshold)
        assert est.objective_ == pytest.approx(default.objective_, abs=1e-9)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        SymbolicTreeRegressor(**kwargs).fit(X, y)


def test_bounds_without_zero_and_unused_terminal_nodes():
    # 0 is outside the bounds, and a split penalty that pays for one split only
    # leaves terminal nodes unreachable (their coefficients are 0): they must
    # not count as violations.
    rng = np.random.RandomState(0)
    X = np.sort(rng.uniform(0, 1, 12))[:, None]
    y = np.where(X[:, 0] < 0.5, 1.2, 2.0) + 0.3 * X[:, 0]
    bounds = (0.5, 3.0)
    est = SymbolicTreeRegressor(max_depth=2, basis="linear", split_penalty=0.05,
                                coef_penalty=1e-3, coef_bound=10, prediction_bounds=bounds,
                                mip_gap=1e-9).fit(X, y)
    Phi = est.basis_.transform(X)
    expected = best_tree_cost(X, Phi, y, np.ones(len(y)), 2, 0.05, 1e-3, (-10, 10), bounds)
    assert est.is_optimal_ and est.n_leaves_ == 2
    assert est.objective_ == pytest.approx(expected, abs=1e-6)


@pytest.mark.parametrize("seed", range(6))
def test_random_problems_reach_the_exhaustive_optimum(seed):
    # two features, unequal weights, bounds that sometimes bind, depth 1 or 2
    rng = np.random.default_rng(100 + seed)
    n = 9
    X = rng.integers(0, 4, size=(n, 2)).astype(float)  # ties and repeated rows
    y = rng.normal(size=n)
    w = rng.uniform(0.5, 2.0, size=n)
    depth = 1 + seed % 2
    bounds = None if seed % 3 == 0 else (-0.8, 0.8)
    Phi = PolynomialBasis(degree=1).fit_transform(X)
    problem = TreeProblem.from_user(X, Phi, y[:, None], w / w.sum(), np.ones(1), depth, 0.02,
                                    1e-3, (-5.0, 5.0), bounds,
                                    settings=SolverSettings(mip_gap=1e-9))
    root, report = milp.solve(problem)
    expected = best_tree_cost(X, Phi, y, w, depth, 0.02, 1e-3, (-5, 5), bounds)
    assert report.is_optimal
    assert problem.scaling.objective_to_user(report.objective) == pytest.approx(expected, abs=1e-7)
    assert problem.scaling.objective_to_user(report.bound) <= expected + 1e-7


def test_two_outputs_agree_with_the_exact_search():
    from sktree_symbolic.solvers import exact

    rng = np.random.default_rng(8)
    X = rng.uniform(0, 1, size=(14, 2))
    Y = np.column_stack([np.where(X[:, 0] < 0.5, X[:, 1], 1 - X[:, 1]),
                         100 * np.where(X[:, 1] < 0.3, 0.2, 0.9 * X[:, 0])])
    Phi = PolynomialBasis(degree=1).fit_transform(X)
    problem = TreeProblem.from_user(X, Phi, Y, np.full(14, 1 / 14), np.array([1.0, 0.01]), 2,
                                    1e-3, 1e-4, (-200.0, 200.0), (-1.0, 120.0),
                                    settings=SolverSettings(mip_gap=1e-9))
    _, report = milp.solve(problem)
    _, reference = exact.solve(problem)
    assert report.is_optimal and reference.is_optimal
    assert report.objective == pytest.approx(reference.objective, rel=1e-6)

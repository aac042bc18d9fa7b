"""The greedy fit hands its final leaves' leaf-LP coefficients to the polish (wide problems).

A leaf LP of 10^4 x 231 costs seconds; the polish solved the four leaves of a depth-2 tree
once more although the greedy fit had just solved them. ``IPM_MIN_WORK`` is lowered so that
small problems count as wide, and the leaf LPs go to HiGHS (``LEAF_LP_ENV``), as 10^4 samples
of 20 features do with the defaults.
"""

import numpy as np
import pytest

from sktree_symbolic import SymbolicTreeRegressor, _estimator, _leaf
from sktree_symbolic._polish import polish
from sktree_symbolic._tree import Leaf, Split
from sktree_symbolic.solvers import greedy


def _wide(monkeypatch):
    monkeypatch.setattr(_leaf, "IPM_MIN_WORK", 1.0)  # every model counts as wide
    monkeypatch.setenv(_leaf.LEAF_LP_ENV, "highs")


def _data():
    rng = np.random.default_rng(3)
    X = rng.uniform(-1, 1, (240, 3))
    return X, np.where(X[:, 0] > 0.1, X[:, 1] ** 2, 1 - X[:, 2]) + 0.05 * rng.standard_normal(240)


def _fit_counting_polish_lps(monkeypatch):
    """A greedy fit; returns the model and the leaf LPs the polish solved."""
    solves = {"in_polish": False, "n": 0}
    solve = _leaf.LeafProblem.solve

    def counting(self, samples):
        solves["n"] += solves["in_polish"]
        return solve(self, samples)

    def polishing(*args, **kwargs):
        solves["in_polish"] = True
        try:
            return polish(*args, **kwargs)
        finally:
            solves["in_polish"] = False

    monkeypatch.setattr(_leaf.LeafProblem, "solve", counting)
    monkeypatch.setattr(_estimator, "polish", polishing)
    X, y = _data()
    model = SymbolicTreeRegressor(method="greedy", max_depth=2, split_penalty=1e-3).fit(X, y)
    return model, solves["n"]


def test_the_polish_takes_the_greedy_leaves_coefficients_on_wide_problems(monkeypatch):
    _wide(monkeypatch)
    model, polish_lps = _fit_counting_polish_lps(monkeypatch)
    assert model.n_leaves_ >= 3
    assert polish_lps == 0  # every leaf's coefficients came from the greedy fit's solves
    monkeypatch.setattr(greedy, "_known_coefficients", lambda root, leaf_problem: None)
    again, polish_lps = _fit_counting_polish_lps(monkeypatch)
    assert polish_lps == again.n_leaves_  # without the hand-over: one re-solve per leaf
    # The same leaf LPs' optima: the same objective and (to HiGHS's tolerance) predictions.
    assert model.objective_ == pytest.approx(again.objective_, rel=1e-9)
    X, _ = _data()
    np.testing.assert_allclose(model.predict(X), again.predict(X), atol=1e-6)


def test_narrow_problems_keep_no_coefficients(monkeypatch):
    from brute_force import tree_problem

    monkeypatch.setenv(_leaf.LEAF_LP_ENV, "highs")
    X, y = _data()

    problem = tree_problem(X, y, max_depth=1, split_penalty=1e-3, coef_penalty=1e-4, coef_bound=100.0)
    leaf_problem = problem.leaf_problem()
    leaf_problem.solve(np.arange(50))
    assert leaf_problem.known_solution(np.arange(50)) is None


def test_the_polish_refuses_coefficients_that_are_not_the_leaf_optimum(monkeypatch):
    from brute_force import tree_problem

    _wide(monkeypatch)
    X, y = _data()
    problem = tree_problem(X, y, max_depth=1, split_penalty=1e-3, coef_penalty=1e-4, coef_bound=100.0)
    lp = problem.leaf_problem()
    left, right = np.flatnonzero(X[:, 0] < 0.1), np.flatnonzero(X[:, 0] >= 0.1)
    cost_l, coef_l = lp.solve(left)
    cost_r, coef_r = lp.solve(right)
    assert lp.known_solution(left)[0] == cost_l
    np.testing.assert_array_equal(lp.known_solution(right)[1], coef_r)
    # A copy shares the memory (the greedy fit's node models are copies of its problem's).
    assert lp.copy(rows=left).known_solution(left)[0] == cost_l
    w = np.full(X.shape[0], 1.0 / X.shape[0])

    def tree(coef_left, coef_right):
        return Split(feature=0, threshold=0.1, samples=np.arange(X.shape[0]),
                     left=Leaf(samples=left, cost=cost_l, coef=coef_left),
                     right=Leaf(samples=right, cost=cost_r, coef=coef_right))

    kept, total = polish(tree(coef_l, coef_r), lp, problem.scaling, X, w, 1)
    assert total == pytest.approx(cost_l + cost_r, rel=1e-12)
    # Coefficients that do not reach the leaf's cost (zeros), or break the coefficient
    # bounds, are not taken: those leaves are solved again, to the same optimum.
    beyond = coef_r.copy()
    beyond[0, 0] = 1e6
    solved, total2 = polish(tree(np.zeros_like(coef_l), beyond), lp, problem.scaling, X, w, 1)
    assert total2 == pytest.approx(cost_l + cost_r, rel=1e-9)
    np.testing.assert_allclose(solved.coef3, kept.coef3, atol=1e-6)
    assert np.abs(solved.coef3).max() < 1e3


def test_the_polish_refuses_coefficients_beyond_the_prediction_bounds(monkeypatch):
    from brute_force import tree_problem

    _wide(monkeypatch)
    X, y = _data()
    bounds = (float(y.min()), 0.8 * float(y.max()))  # binds: the free fit predicts beyond
    bounded = tree_problem(X, y, max_depth=1, coef_penalty=1e-4, coef_bound=100.0,
                           prediction_bounds=bounds)
    free = tree_problem(X, y, max_depth=1, coef_penalty=1e-4, coef_bound=100.0)
    lp, free_lp = bounded.leaf_problem(), free.leaf_problem()
    samples = np.arange(X.shape[0])
    cost, coef = lp.solve(samples)
    free_cost, free_coef = free_lp.solve(samples)
    assert free_cost < cost * (1 - 1e-6)  # cheaper, and infeasible for the bounded LP
    assert lp.satisfies_bounds(coef) and not lp.satisfies_bounds(free_coef)
    w = np.full(X.shape[0], 1.0 / X.shape[0])
    tree, total = polish(Leaf(samples=samples, cost=cost, coef=free_coef), lp, bounded.scaling, X, w, 1)
    assert total == pytest.approx(cost, rel=1e-9)  # solved again, not the cheaper free fit

"""The least-squares screen of candidate splits against a direct computation."""

import numpy as np
import pytest

from sktree_symbolic.solvers._screen import split_scores


def _weighted_sse(Phi, Y, w, ow, S):
    total = 0.0
    for o in range(Y.shape[1]):
        sw = np.sqrt(w[S])
        coef = np.linalg.lstsq(sw[:, None] * Phi[S], sw * Y[S, o], rcond=None)[0]
        total += ow[o] * (w[S] @ (Y[S, o] - Phi[S] @ coef) ** 2)
    return total


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_scores_are_the_two_least_squares_errors(seed):
    rng = np.random.default_rng(seed)
    n, K = 80, 4
    Phi = rng.normal(size=(n, K))
    Y = rng.normal(size=(n, 2))
    w = rng.uniform(0.1, 1.0, size=n)
    ow = np.array([1.0, 0.3])
    rows = rng.permutation(n)
    n_left = np.array([8, 30, 55, 72])
    expected = [_weighted_sse(Phi, Y, w, ow, rows[:j]) + _weighted_sse(Phi, Y, w, ow, rows[j:])
                for j in n_left]
    np.testing.assert_allclose(split_scores(Phi, Y, w, ow, rows, n_left), expected, rtol=1e-7)


def test_the_true_split_scores_best():
    x = np.linspace(0, 1, 60)
    Phi = np.column_stack([np.ones_like(x), x])
    Y = np.where(x < 0.4, 2 * x, 1 - x)[:, None]
    scores = split_scores(Phi, Y, np.full(60, 1 / 60), np.ones(1), np.arange(60),
                          np.arange(4, 56, 4))
    assert np.arange(4, 56, 4)[np.argmin(scores)] == np.searchsorted(x, 0.4)
    assert scores.min() == pytest.approx(0.0, abs=1e-7)  # the ridge only


def test_greedy_screens_large_nodes_and_keeps_the_split():
    from sktree_symbolic import SymbolicTreeRegressor

    rng = np.random.default_rng(4)
    X = rng.uniform(-1, 1, size=(1500, 3))
    y = np.where(X[:, 1] > 0.3, 1.0 + X[:, 0], -X[:, 2]) + 0.01 * rng.normal(size=1500)
    params = dict(max_depth=1, basis="linear", method="greedy", max_thresholds=16)
    full = SymbolicTreeRegressor(screen_splits=None, **params).fit(X, y)
    screened = SymbolicTreeRegressor(screen_splits=4, **params).fit(X, y)
    assert screened.tree_.feature[0] == full.tree_.feature[0] == 1
    assert screened.tree_.threshold[0] == full.tree_.threshold[0]
    assert screened.objective_ == pytest.approx(full.objective_, rel=1e-9)


def test_screening_scores_only_the_best_candidates():
    from sktree_symbolic._problem import SolverSettings, TreeProblem
    from sktree_symbolic.solvers import greedy

    rng = np.random.default_rng(5)
    X = rng.uniform(-1, 1, size=(1200, 2))
    y = np.where(X[:, 0] > 0, 1.0, 0.0) + 0.01 * rng.normal(size=1200)
    Phi = np.column_stack([np.ones(1200), X])
    counts = {}
    for screen in (None, 3):
        problem = TreeProblem.from_user(
            X, Phi, y[:, None], np.full(1200, 1 / 1200), np.ones(1), 1, 0.0, 1e-4,
            (-10.0, 10.0), settings=SolverSettings(max_thresholds=8, screen_splits=screen))
        _, report = greedy.solve(problem)
        counts[screen] = report.stats["leaf_solves"]
    # root leaf, every left child, the right children that can still win
    assert counts[None] >= 1 + 2 * 8
    assert counts[3] <= 1 + 2 * 3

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

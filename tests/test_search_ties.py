"""Issue 12 item 10: equal-cost optima are not decided by rounding or by the path.

A sample of weight 2 and the same sample given twice are the same problem;
their leaf costs differ by rounding only, and the searches must return the
same tree for both (costs are compared with a relative tolerance, ties keep
the first tree in the documented search order).
"""

import warnings

import numpy as np
import pytest
from brute_force import tree_problem
from sklearn.exceptions import ConvergenceWarning

from sktree_symbolic import SymbolicTreeRegressor
from sktree_symbolic._tree import Leaf
from sktree_symbolic.solvers import exact, greedy
from sktree_symbolic.solvers._search import ABS_TOL, REL_TOL, cutoff, improves


def _shape(node):
    """The tree's splits in preorder (feature, threshold), leaves as ``None``."""
    if isinstance(node, Leaf):
        return None
    return (node.feature, float(node.threshold), _shape(node.left), _shape(node.right))


def _tie_laden(seed, n=14):
    """Few feature levels (duplicated inputs) and three target levels: many equal costs."""
    rng = np.random.default_rng(seed)
    X = rng.integers(0, 5, size=(n, 2)).astype(float)
    y = rng.integers(0, 3, size=n) / 3.0
    k = rng.integers(0, n, size=3)
    w = np.ones(n)
    np.add.at(w, k, 1.0)  # a repeated index gets weight 3, and is repeated twice below
    return X, y, w, np.vstack([X, X[k]]), np.concatenate([y, y[k]])


def test_improves_is_relative_with_a_floor():
    assert improves(1.0, np.inf) and not improves(np.inf, np.inf)
    assert not improves(1.0 - 0.5 * REL_TOL, 1.0)  # rounding-size differences are ties
    assert improves(1.0 - 2 * REL_TOL, 1.0)
    assert not improves(0.5 * ABS_TOL, ABS_TOL) and improves(0.0, 3 * ABS_TOL)
    assert cutoff(2.0) == pytest.approx(2.0 - 2 * REL_TOL - ABS_TOL, abs=0, rel=1e-15)


@pytest.mark.parametrize("module", [exact, greedy], ids=["exact", "greedy"])
def test_weight_two_equals_the_sample_repeated(module):
    # On today's code 5 of these 25 problems gave different trees for the
    # exact search and 3 for greedy (the strict "<" let rounding choose).
    kw = dict(basis="linear", max_depth=2, split_penalty=1e-2, coef_penalty=1e-2)
    for seed in range(25):
        X, y, w, Xd, yd = _tie_laden(seed)
        weighted, rep_w = module.solve(tree_problem(X, y, sample_weight=w, **kw))
        repeated, rep_d = module.solve(tree_problem(Xd, yd, **kw))
        assert _shape(weighted) == _shape(repeated), seed
        assert rep_w.objective == pytest.approx(rep_d.objective, rel=1e-9)


@pytest.mark.parametrize("method", ["exact", "greedy"])
def test_estimator_same_tree_for_weights_repeats_and_lists(method):
    X, y, w, Xd, yd = _tie_laden(18)
    kw = dict(basis="linear", max_depth=2, split_penalty=1e-2, coef_penalty=1e-2,
              method=method, time_limit=30.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        fits = [SymbolicTreeRegressor(**kw).fit(X, y, sample_weight=w),
                SymbolicTreeRegressor(**kw).fit(Xd, yd),
                SymbolicTreeRegressor(**kw).fit(X.tolist(), y.tolist(), sample_weight=w.tolist())]
    for other in fits[1:]:
        np.testing.assert_array_equal(fits[0].tree_.feature, other.tree_.feature)
        np.testing.assert_array_equal(fits[0].tree_.threshold, other.tree_.threshold)
        np.testing.assert_allclose(fits[0].predict(X), other.predict(X), atol=1e-9)

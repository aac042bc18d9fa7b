"""Issue 12 item 8 (the searches' part): a deep ``max_depth`` is clipped or refused, never a RecursionError.

A path meets at most ``u - 1`` splits on ``u`` distinct inputs, so the
searches run at ``min(max_depth, u - 1)`` (the same optimum) and refuse more
than ``MAX_SEARCH_DEPTH`` levels with a ValueError before building anything.
"""

import time

import numpy as np
import pytest
from brute_force import tree_problem

from sktree_symbolic import SymbolicTreeRegressor
from sktree_symbolic.solvers import exact, greedy
from sktree_symbolic.solvers._search import MAX_SEARCH_DEPTH, usable_depth


def _data(n, p=1, seed=0, levels=None):
    rng = np.random.default_rng(seed)
    X = rng.uniform(0, 1, (n, p))
    if levels is not None:
        X = np.round(X * (levels - 1)) / (levels - 1)
    return X, np.sin(5 * X[:, 0]) + 0.1 * rng.normal(size=n)


def test_usable_depth_counts_distinct_inputs():
    X, _ = _data(40, p=2, levels=3)  # at most 9 distinct inputs
    u = np.unique(X, axis=0).shape[0]
    assert usable_depth(X, 1000) == u - 1 and usable_depth(X, 2) == 2
    assert usable_depth(np.zeros((5, 2)), 7) == 0


@pytest.mark.parametrize("module", [exact, greedy], ids=["exact", "greedy"])
def test_a_depth_beyond_the_data_gives_the_clipped_optimum(module):
    # Today max_depth=1000 is a RecursionError in the exact search.
    X, y = _data(9, seed=1)
    deep, rep_deep = module.solve(tree_problem(X, y, max_depth=1000, split_penalty=1e-4))
    clipped, rep = module.solve(tree_problem(X, y, max_depth=8, split_penalty=1e-4))
    assert rep_deep.stats["depth"] == 8
    assert rep_deep.objective == pytest.approx(rep.objective, rel=1e-9)
    assert rep_deep.is_optimal == rep.is_optimal


@pytest.mark.parametrize("module", [exact, greedy], ids=["exact", "greedy"])
def test_a_depth_beyond_the_search_is_refused_before_building(module):
    X, y = _data(400, seed=2)
    problem = tree_problem(X, y, max_depth=1000)
    t0 = time.process_time()  # CPU seconds: nothing is built, whatever the machine's load
    with pytest.raises(ValueError, match=rf"max_depth=1000 .*{module.__name__.rsplit('.', 1)[1]}"
                       rf".*399 levels.*max_depth <= {MAX_SEARCH_DEPTH}"):
        module.check_depth(problem)
    with pytest.raises(ValueError, match="max_depth=1000"):
        module.solve(problem)
    assert time.process_time() - t0 < 1.0
    assert module.check_depth(tree_problem(X, y, max_depth=MAX_SEARCH_DEPTH)) == MAX_SEARCH_DEPTH


def test_estimator_fits_a_deep_max_depth_on_few_samples():
    X, y = _data(12, seed=3)
    model = SymbolicTreeRegressor(max_depth=1000, method="exact", basis="linear",
                                  split_penalty=1e-3).fit(X, y)
    ref = SymbolicTreeRegressor(max_depth=11, method="exact", basis="linear",
                                split_penalty=1e-3).fit(X, y)
    assert model.objective_ == pytest.approx(ref.objective_, rel=1e-9)
    np.testing.assert_array_equal(model.tree_.threshold, ref.tree_.threshold)

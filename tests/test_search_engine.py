"""The shared search engine (solvers/_search.py): its bounds and caches, on their own."""

import numpy as np
import pytest
from brute_force import tree_problem

from sktree_symbolic._problem import Deadline
from sktree_symbolic.solvers._search import Search, SearchTimeout


@pytest.mark.parametrize("duplicates", [False, True])
def test_vectorised_side_bounds_equal_the_lookups_one_by_one(duplicates):
    rng = np.random.default_rng(1)
    X = rng.uniform(0, 1, (60, 2))
    if duplicates:
        X = np.round(X * 4) / 4  # repeated inputs: the depth clip counts distinct ones
    y = np.sin(4 * X[:, 0]) + X[:, 1]
    problem = tree_problem(X, y, max_depth=3)
    search = Search(problem.X, problem.leaf_problem(), problem.split_penalty,
                    deadline=Deadline(0.3))
    mask = np.ones(60, dtype=bool)
    try:
        search.solve(mask, 3, is_root=True)
    except SearchTimeout:
        pass
    known = 0
    for feature in search.splittable:
        rows, _, n_left = search.candidates(mask, feature)
        for depth in (1, 2):
            left, right = search._side_bounds(rows, n_left, depth)
            one_by_one_left = [search.lower_bound(search.mask(rows[:k]), depth) for k in n_left]
            one_by_one_right = [search.lower_bound(search.mask(rows[k:]), depth) for k in n_left]
            np.testing.assert_array_equal(left, one_by_one_left)
            np.testing.assert_array_equal(right, one_by_one_right)
            known += int((left > 0).sum() + (right > 0).sum())
    assert known > 0  # the comparison saw cached bounds, not only zeros


def test_exact_over_thinned_candidates_is_the_thinned_optimum():
    from test_greedy import _brute_thinned

    from sktree_symbolic.solvers import exact, greedy

    rng = np.random.default_rng(11)
    X = rng.uniform(-1, 1, (16, 2))
    y = np.clip(2 * X[:, 0] + X[:, 1] ** 2, -1, 1)
    problem = tree_problem(X, y, max_depth=2)
    expected = _brute_thinned(problem, np.ones(16, dtype=bool), 2, 3)
    _, report = exact.solve(problem, max_thresholds=3)
    assert report.objective == pytest.approx(expected, abs=1e-9)
    assert report.is_optimal and report.proven_over == "candidate thresholds"
    assert report.stats["thinned"]
    # The same optimum as greedy's thinned search of the whole tree.
    _, whole = greedy.solve(tree_problem(X, y, max_depth=2, max_thresholds=3, refine="exact",
                                         refine_depth=None), polish=False, complete=False)
    assert whole.objective == pytest.approx(report.objective, abs=1e-12)
    # Enough thresholds for every candidate: the unthinned optimum, over all splits.
    _, full = exact.solve(problem)
    _, wide = exact.solve(problem, max_thresholds=100)
    assert wide.proven_over == full.proven_over == "all splits"
    assert wide.objective == full.objective <= report.objective

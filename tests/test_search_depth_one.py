"""``solve_depth_one``: depth-1 subproblems searched once, to their optimum; the same trees."""

import numpy as np
import pytest
from brute_force import best_tree_cost, tree_problem
from hypothesis import HealthCheck, given, settings
from test_bounds import _tree_signature
from test_exact import problems

from sktree_symbolic.basis import make_basis
from sktree_symbolic.solvers import exact


def _kw(problem):
    w = problem["sample_weight"]
    return dict(max_depth=problem["max_depth"], split_penalty=problem["split_penalty"],
                coef_penalty=problem["coef_penalty"], coef_bound=problem["coef_bound"],
                prediction_bounds=problem["prediction_bounds"],
                sample_weight=np.ones(len(problem["y"])) if w is None else w)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(problems(max_samples=14, max_features=2, max_depth=3))
def test_same_tree_with_and_without(problem):
    X, y = problem["X"], problem["y"]
    root_on, on = exact.solve(tree_problem(X, y, **_kw(problem)), solve_depth_one=True)
    root_off, off = exact.solve(tree_problem(X, y, **_kw(problem)), solve_depth_one=False)
    assert _tree_signature(root_on) == _tree_signature(root_off)
    assert on.objective == pytest.approx(off.objective, rel=1e-9, abs=1e-12)
    assert on.is_optimal and on.bound == pytest.approx(on.objective, rel=1e-9, abs=1e-12)


@settings(max_examples=20, deadline=None)
@given(problems(max_samples=10, max_features=2, max_depth=2))
def test_brute_force_optimum(problem):
    X, y = problem["X"], problem["y"]
    kw = _kw(problem)
    tp = tree_problem(X, y, **kw)
    _, report = exact.solve(tp, solve_depth_one=True)
    coef_bound = kw["coef_bound"]
    bounds = coef_bound if isinstance(coef_bound, tuple) else (-coef_bound, coef_bound)
    Phi = np.asarray(make_basis("linear").fit(X).transform(X))
    ref = best_tree_cost(X, Phi, y, kw["sample_weight"], kw["max_depth"], kw["split_penalty"],
                         kw["coef_penalty"], bounds, kw["prediction_bounds"])
    assert tp.scaling.objective_to_user(report.objective) == pytest.approx(ref, abs=1e-7)


def test_depth_three_searches_fewer_leaf_lps():
    # Depth-1 subproblems re-queried under growing bounds are searched once
    # (80 samples: past the crossover measured in docs/exact_vs_milp.md).
    rng = np.random.default_rng(0)
    X = rng.uniform(0.1, 0.9, size=(80, 2))
    y = np.clip(4.0 * (X[:, 0] - 0.5) + np.sin(6.0 * X[:, 1]), -1.0, 1.0)
    kw = dict(max_depth=3, split_penalty=2e-4, coef_penalty=2e-4)
    _, on = exact.solve(tree_problem(X, y, **kw), solve_depth_one=True)
    _, off = exact.solve(tree_problem(X, y, **kw), solve_depth_one=False)
    assert on.objective == pytest.approx(off.objective, rel=1e-9)
    assert on.stats["subproblems"] < off.stats["subproblems"]
    assert on.stats["leaf_solves"] < off.stats["leaf_solves"]


def test_default_rule():
    # solve_depth_one on from depth 2 and 100 samples (exact.SOLVE_DEPTH_ONE_FROM),
    # solve_depth_two from depth 3 and 100 samples (exact.SOLVE_DEPTH_TWO_FROM), else off.
    rng = np.random.default_rng(0)
    X = rng.uniform(size=(100, 1))
    y = np.abs(X[:, 0] - 0.5) + 0.3 * np.sin(9.0 * X[:, 0])
    assert exact.SOLVE_DEPTH_ONE_FROM == (2, 100) and exact.SOLVE_DEPTH_TWO_FROM == (3, 100)
    for depth, n, one, two in [(3, 100, True, True), (2, 100, True, False), (3, 99, False, False),
                               (2, 99, False, False), (4, 100, True, True)]:
        tp = tree_problem(X[:n], y[:n], max_depth=depth)
        _, auto = exact.solve(tp)
        _, forced = exact.solve(tree_problem(X[:n], y[:n], max_depth=depth),
                                solve_depth_one=one, solve_depth_two=two)
        assert auto.stats["subproblems"] == forced.stats["subproblems"], (depth, n)
        for flipped in ((not one, two), (one, not two)) if depth >= 3 else ((not one, two),):
            _, other = exact.solve(tree_problem(X[:n], y[:n], max_depth=depth),
                                   solve_depth_one=flipped[0], solve_depth_two=flipped[1])
            assert other.stats["subproblems"] != auto.stats["subproblems"], (depth, n, flipped)

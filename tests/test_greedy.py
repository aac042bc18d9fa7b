"""method="greedy": valid trees, never better than the optimum, thinning, limits."""

import warnings

import numpy as np
import pytest
from brute_force import tree_problem
from sklearn.exceptions import ConvergenceWarning

from sktree_symbolic import SymbolicTreeRegressor, solvers
from sktree_symbolic._tree import count_splits, leaves_of
from sktree_symbolic.methods import Greedy
from sktree_symbolic.solvers import exact, greedy
from sktree_symbolic.solvers._search import candidate_splits, thin_thresholds
from sktree_symbolic.testing import PastTheDeadline


def _problem(n=40, p=2, seed=0, n_outputs=1):
    rng = np.random.RandomState(seed)
    X = rng.uniform(-1, 1, (n, p))
    Y = np.column_stack([np.clip(2 * X[:, 0] + X[:, -1] ** 2 + o * X[:, 0] * X[:, -1], -1, 1)
                         for o in range(n_outputs)])
    return X, Y


def _tp(X, Y, depth, basis="linear", **kw):
    """The scaled problem of the tests: split penalty 1e-3, coef penalty 1e-4, |c| <= 100."""
    return tree_problem(X, Y, basis=basis, max_depth=depth, split_penalty=1e-3,
                        coef_penalty=1e-4, coef_bound=100.0, **kw)


def _objective(problem, root):
    """The objective of a returned tree, from fresh leaf LPs on its leaves' samples."""
    lp = problem.leaf_problem()
    return (problem.split_penalty * count_splits(root)
            + sum(lp.solve(leaf.samples)[0] for leaf in leaves_of(root)))


@pytest.mark.parametrize("seed, p, depth, n_outputs", [(0, 1, 2, 1), (1, 2, 2, 1),
                                                       (2, 2, 3, 1), (3, 2, 2, 2)])
def test_not_better_than_the_optimum_and_consistent(seed, p, depth, n_outputs):
    X, Y = _problem(n=30, p=p, seed=seed, n_outputs=n_outputs)
    _, ex = exact.solve(_tp(X, Y, depth))
    root, rep = greedy.solve(_tp(X, Y, depth, max_thresholds=None))
    assert rep.solver == "greedy" and rep.has_solution
    assert rep.objective >= ex.objective - 1e-9
    assert rep.objective == pytest.approx(_objective(_tp(X, Y, depth), root), abs=1e-12)
    _, refined = greedy.solve(_tp(X, Y, depth, max_thresholds=None, refine="exact",
                                  refine_depth=depth))
    # Refining the whole tree exactly without thinning is the exact search.
    assert refined.objective == pytest.approx(ex.objective, abs=1e-9)
    assert refined.is_optimal and refined.bound == refined.objective
    # The estimator's objective, recomputed from the tree, is the reported one.
    model = SymbolicTreeRegressor(max_depth=depth, basis="linear", split_penalty=1e-3,
                                  coef_penalty=1e-4, coef_bound=100.0,
                                  method="greedy", max_thresholds=None,
                                  output_weights=np.ones(n_outputs)).fit(X, Y)
    scale = _tp(X, Y, depth).scaling.objective_scale
    assert model.objective_ == pytest.approx(rep.objective * scale, rel=1e-9)
    assert model.method_ == "greedy" and model.n_variables_ is None


def test_depth_one_without_thinning_is_proven_optimal():
    X, Y = _problem(n=25, p=2, seed=4)
    _, ex = exact.solve(_tp(X, Y, 1))
    _, rep = greedy.solve(_tp(X, Y, 1, max_thresholds=None))
    assert rep.is_optimal and rep.objective == pytest.approx(ex.objective, abs=1e-12)
    _, thinned = greedy.solve(_tp(X, Y, 1, max_thresholds=3))
    assert not thinned.is_optimal and thinned.bound is None  # no fake gap


def test_equals_the_cart_like_choice_on_a_constructed_case():
    # y = |x0| on x0 in [-1, 1] and noise in x1: the two-leaf score picks x0
    # at the kink (both halves then linear, cost 0), and stops there.
    x0 = np.linspace(-1, 1, 21)
    X = np.column_stack([x0, np.random.RandomState(0).uniform(size=21)])
    y = np.abs(x0)
    model = SymbolicTreeRegressor(max_depth=3, basis="linear", split_penalty=1e-3,
                                  coef_penalty=0.0, method="greedy").fit(X, y)
    assert model.tree_.feature[0] == 0
    assert -0.1 < model.tree_.threshold[0] <= 0.1
    assert model.n_leaves_ == 2
    np.testing.assert_allclose(model.predict(X), y, atol=1e-8)


def test_max_thresholds_bounds_the_leaf_lps():
    X, Y = _problem(n=200, p=3, seed=5)
    stats = greedy.solve(_tp(X, Y, 1, max_thresholds=4))[1].stats
    # root leaf + at most 2 LPs per candidate (3 features x 4 thresholds)
    assert stats["thinned"] and stats["leaf_solves"] <= 1 + 2 * 3 * 4
    model = SymbolicTreeRegressor(max_depth=1, basis="linear", method="greedy",
                                  max_thresholds=4).fit(X, Y[:, 0])
    # The threshold is one of the 4 quantile candidates of its feature.
    f, t = model.tree_.feature[0], model.tree_.threshold[0]
    xs = np.sort(X[:, f])
    mids = 0.5 * (xs[1:] + xs[:-1])
    kept = mids[np.unique(np.linspace(0, mids.size - 1, 4).round().astype(int))]
    assert np.min(np.abs(kept - t)) < 1e-12


def test_deterministic():
    X, Y = _problem(n=60, p=3, seed=6, n_outputs=2)
    kw = dict(max_depth=3, basis="linear", split_penalty=1e-3, method="greedy")
    a = SymbolicTreeRegressor(**kw).fit(X, Y)
    b = SymbolicTreeRegressor(**kw).fit(X, Y)
    np.testing.assert_array_equal(a.tree_.feature, b.tree_.feature)
    np.testing.assert_array_equal(a.tree_.threshold, b.tree_.threshold)
    assert a.objective_ == b.objective_


def test_time_limit_gives_a_valid_tree_and_a_warning():
    X, Y = _problem(n=2000, p=4, seed=7)
    model = SymbolicTreeRegressor(max_depth=3, basis="polynomial", method="greedy",
                                  time_limit=0.5)
    with PastTheDeadline(0.5) as clock, warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        model.fit(X, Y[:, 0])
    assert clock.work_after < 4.5, clock  # work, not wall: a loaded machine does not decide
    assert model.solver_status_ == "time_limit" and not model.is_optimal_
    assert model.mip_gap_ is None
    assert any(issubclass(w.category, ConvergenceWarning) for w in caught)
    assert model.predict(X).shape == (2000,)


def test_no_warning_for_a_finished_greedy_fit():
    X, Y = _problem(n=50, p=2, seed=8)
    with warnings.catch_warnings():
        warnings.simplefilter("error", ConvergenceWarning)
        model = SymbolicTreeRegressor(max_depth=2, basis="linear", method="greedy").fit(X, Y)
    assert model.solver_status_ == "heuristic" and model.mip_gap_ is None


def test_refine_milp_needs_a_time_limit_and_never_worsens():
    X, Y = _problem(n=20, p=1, seed=9)
    with pytest.raises(ValueError, match=r"method=Greedy\(refine='milp'\) needs a time_limit"):
        SymbolicTreeRegressor(method=Greedy(refine="milp")).fit(X, Y)
    kw = dict(max_depth=2, basis="linear", split_penalty=1e-3)
    g = SymbolicTreeRegressor(method="greedy", **kw).fit(X, Y)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        m = SymbolicTreeRegressor(method=Greedy(refine="milp"), time_limit=5.0, **kw).fit(X, Y)
    assert m.objective_ <= g.objective_ + 1e-9


def test_auto_picks_greedy_when_both_are_too_large(monkeypatch):
    X, Y = _problem(n=30, p=1, seed=10)
    monkeypatch.setattr(solvers, "AUTO_EXACT_MAX_LEAF_LPS", 0)
    model = SymbolicTreeRegressor(max_depth=1, basis="linear", method="auto").fit(X, Y)
    assert model.method_ == "greedy"


# --------------------------------------------------------- refine="exact"
def _brute_thinned(problem, mask, depth, k):
    """T_K(S, d) by plain enumeration: every tree over the kept quantile thresholds."""
    X, lp, lam = problem.X, problem.leaf_problem(), problem.split_penalty

    def best(mask, depth):
        leaf = lp.solve(mask)[0]
        if depth == 0 or mask.sum() < 2:
            return leaf
        value = leaf
        for f in range(X.shape[1]):
            rows = np.flatnonzero(mask)[np.argsort(X[mask, f], kind="stable")]
            thresholds, n_left = candidate_splits(X[rows, f])
            for j in thin_thresholds(thresholds.size, k):
                left = np.zeros(len(X), dtype=bool)
                left[rows[: n_left[j]]] = True
                value = min(value, lam + best(left, depth - 1) + best(mask & ~left, depth - 1))
        return value

    return best(mask, depth)


def test_refine_exact_whole_tree_is_the_thinned_dp():
    X, Y = _problem(n=14, p=2, seed=11)
    thinned = dict(max_thresholds=3, refine="exact", refine_depth=None)
    expected = _brute_thinned(_tp(X, Y, 2), np.ones(14, dtype=bool), 2, 3)
    _, rep = greedy.solve(_tp(X, Y, 2, **thinned), polish=False, complete=False)
    assert rep.objective == pytest.approx(expected, abs=1e-9)
    # Thinned: the DP's value is no lower bound on the optimum, so no gap.
    assert rep.bound is None and not rep.is_optimal and rep.status == "heuristic"
    _, polished = greedy.solve(_tp(X, Y, 2, **thinned), complete=False)
    assert polished.objective <= rep.objective + 1e-12 and polished.bound is None
    _, ex = exact.solve(_tp(X, Y, 2))
    assert polished.objective >= ex.objective - 1e-9


@pytest.mark.parametrize("seed, p, depth, k", [(12, 1, 3, 4), (13, 2, 3, 4), (14, 2, 2, 3)])
def test_refine_exact_never_below_the_optimum_nor_above_plain(seed, p, depth, k):
    X, Y = _problem(n=30, p=p, seed=seed)
    _, ex = exact.solve(_tp(X, Y, depth))
    _, plain = greedy.solve(_tp(X, Y, depth, max_thresholds=k))
    _, ref = greedy.solve(_tp(X, Y, depth, max_thresholds=k, refine="exact"), complete=False)
    assert ex.objective - 1e-9 <= ref.objective <= plain.objective + 1e-12
    assert ref.bound is None  # thinned


def test_refine_exact_within_five_percent_on_three_regimes():
    # One feature, three regimes (saturated low, nonlinear middle, saturated
    # high): the best two-leaf root split is not the root of the best tree,
    # so plain greedy is far above the optimum; the lookahead is not.
    x = np.random.RandomState(60).uniform(-1, 1, 60)
    y = np.clip(2 * x + 0.2 * x**2, -1, 1)
    X = x[:, None]
    kw = dict(max_depth=3, basis="polynomial", split_penalty=1e-3, coef_penalty=1e-4)
    opt = SymbolicTreeRegressor(method="exact", **kw).fit(X, y).objective_
    plain = SymbolicTreeRegressor(method="greedy", **kw).fit(X, y)
    assert plain.objective_ > 1.1 * opt
    # The lookahead alone (no completion): within 5 %, thinned, so no gap.
    _, ex = exact.solve(_tp(X, y, 3, basis="polynomial"))
    _, ahead = greedy.solve(_tp(X, y, 3, basis="polynomial", refine="exact"), complete=False)
    assert ex.objective - 1e-9 <= ahead.objective <= 1.05 * ex.objective
    assert ahead.bound is None
    ref = SymbolicTreeRegressor(method=Greedy(refine="exact"), **kw).fit(X, y)
    # With the exact completion (a small problem): the optimum, proven.
    assert ref.objective_ == pytest.approx(opt, abs=1e-9)
    assert ref.mip_gap_ == 0 and ref.solver_status_ == "optimal"


def test_refine_depth_is_validated_and_a_limited_refinement_is_valid():
    X, Y = _problem(n=20, p=1, seed=15)
    with pytest.raises(ValueError, match="The 'method.refine_depth' parameter"):
        SymbolicTreeRegressor(method=Greedy(refine="exact", refine_depth=0)).fit(X, Y)
    X, Y = _problem(n=2000, p=4, seed=16)
    model = SymbolicTreeRegressor(max_depth=3, basis="polynomial",
                                  method=Greedy(refine="exact", refine_depth=None), time_limit=0.5)
    with PastTheDeadline(0.5) as clock, warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        model.fit(X, Y[:, 0])
    assert model.solver_status_ == "time_limit" and model.mip_gap_ is None
    assert clock.work_after < 4.5 and model.predict(X).shape == (2000,)


# ------------------------------------------------- the exact completion
def test_completion_finds_the_optimum_the_thinned_search_misses():
    # 30 samples, 4 thresholds per feature and node: the thinned lookahead,
    # even of the whole tree, is >5 % above the optimum; the completion
    # (the unthinned exact search from the refined tree) finds and proves it.
    X, Y = _problem(n=30, p=2, seed=5)
    _, ex = exact.solve(_tp(X, Y, 2))
    for depth in (2, None):
        _, ahead = greedy.solve(_tp(X, Y, 2, max_thresholds=4, refine="exact",
                                    refine_depth=depth), complete=False)
        assert ahead.objective > 1.05 * ex.objective and ahead.bound is None
    root, rep = greedy.solve(_tp(X, Y, 2, max_thresholds=4, refine="exact"))
    assert rep.stats["completed"] is True and rep.stats["thinned"]
    assert rep.objective == pytest.approx(ex.objective, abs=1e-12)
    assert rep.is_optimal and rep.status == "optimal" and rep.bound == rep.objective
    # The reported objective is that of the returned tree.
    assert _objective(_tp(X, Y, 2), root) == pytest.approx(rep.objective, abs=1e-12)


def test_completion_stopped_by_the_deadline_keeps_the_tree_and_a_valid_bound():
    from sktree_symbolic._problem import Deadline
    from sktree_symbolic._tree import tree_cost
    from sktree_symbolic.solvers._search import Search
    from sktree_symbolic.solvers.greedy import _complete, greedy_tree

    X, Y = _problem(n=30, p=2, seed=0)
    problem = _tp(X, Y, 3)
    lam = problem.split_penalty
    _, ex = exact.solve(_tp(X, Y, 3))
    search = Search(problem.X, problem.leaf_problem(), lam, max_thresholds=4)
    mask = np.ones(30, dtype=bool)
    cost, plain = greedy_tree(search.leaves, problem.X, lam, 3, 4, None)
    assert cost == tree_cost(plain, lam) and cost > 1.05 * ex.objective
    # A deadline already past: the first new leaf LP stops the search.
    node, finished, bound = _complete(search, mask, 3, cost, Deadline(0.0))
    assert not finished and (node is None or tree_cost(node, lam) < cost)
    assert 0 <= bound <= ex.objective + 1e-12
    # Without a deadline the same call reaches the optimum.
    node, finished, bound = _complete(search, mask, 3, cost, None)
    assert finished and bound == tree_cost(node, lam)
    assert tree_cost(node, lam) == pytest.approx(ex.objective, abs=1e-12)


def test_completion_auto_skips_large_problems_without_a_limit(monkeypatch):
    X, Y = _problem(n=30, p=2, seed=5)
    settings = dict(max_thresholds=4, refine="exact")
    with pytest.raises(ValueError, match="complete"):
        greedy.solve(_tp(X, Y, 2, **settings), complete="yes")
    monkeypatch.setattr(solvers, "AUTO_EXACT_MAX_LEAF_LPS", 0)  # every problem is "large"
    _, rep = greedy.solve(_tp(X, Y, 2, **settings))
    assert rep.stats["completed"] is None and rep.bound is None and not rep.is_optimal
    _, forced = greedy.solve(_tp(X, Y, 2, **settings), complete=True)
    assert forced.is_optimal and forced.objective < rep.objective
    # Under a time limit "auto" completes whatever the estimate: the rest of the limit.
    _, timed = greedy.solve(_tp(X, Y, 2, time_limit=60.0, **settings))
    assert timed.stats["completed"] is True and timed.is_optimal
    assert timed.objective == pytest.approx(forced.objective, abs=1e-12)

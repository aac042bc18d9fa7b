"""The exact solver: same optimum as the MILP and the brute-force reference."""

import warnings

import numpy as np
import pytest
from brute_force import best_tree_cost, tree_problem
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from sklearn.exceptions import ConvergenceWarning

from sktree_symbolic import SymbolicTreeRegressor, solvers
from sktree_symbolic._tree import Leaf, Split, count_splits, leaves_of
from sktree_symbolic.basis import make_basis
from sktree_symbolic.solvers import _search, exact
from sktree_symbolic.solvers._search import candidate_splits
from sktree_symbolic.solvers.exact import estimated_leaf_lps, exact_search_fits, leaf_lp_price


@st.composite
def problems(draw, max_samples=25, max_features=3, max_depth=3):
    """Small random problems with ties in the features and random bounds."""
    n = draw(st.integers(6, max_samples))
    p = draw(st.integers(1, max_features))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    # Few distinct values per feature, so that ties are common.
    levels = draw(st.integers(2, 8))
    X = rng.integers(0, levels, size=(n, p)) / levels + 0.1
    y = np.where(X[:, 0] > 0.5, 2.0 - X[:, 0], X[:, 0] ** 2) + 0.3 * rng.normal(size=n)
    return dict(
        X=X,
        y=y,
        sample_weight=rng.uniform(0.2, 1.0, size=n) if draw(st.booleans()) else None,
        max_depth=draw(st.integers(0, max_depth)),
        split_penalty=draw(st.sampled_from([0.0, 1e-3, 0.05])),
        coef_penalty=draw(st.sampled_from([0.0, 1e-3, 0.05])),
        coef_bound=draw(st.sampled_from([2.0, 10.0, (-1.0, 5.0)])),
        prediction_bounds=draw(st.sampled_from([None, (-1.0, 3.0), (0.0, 1.5)])),
    )


def _fit(problem, **params):
    params = {**{k: v for k, v in problem.items() if k not in ("X", "y", "sample_weight")},
              "basis": "linear", **params}
    with warnings.catch_warnings():
        warnings.simplefilter("error", ConvergenceWarning)
        return SymbolicTreeRegressor(**params).fit(problem["X"], problem["y"],
                                                   sample_weight=problem["sample_weight"])


def _routed_objective(model, problem):
    """The paper's objective of the fitted tree, from its predictions on the data."""
    X, y = problem["X"], problem["y"]
    w = problem["sample_weight"]
    w = np.ones(len(y)) if w is None else w
    mae = np.sum(w * np.abs(y - model.predict(X))) / w.sum()
    n_splits = model.tree_.node_count - model.tree_.n_leaves
    return mae + model.split_penalty * n_splits + model.coef_penalty * np.abs(model.tree_.coef).sum()


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(problems())
def test_exact_matches_milp(problem):
    # Big MILPs are slow: keep the deepest trees for the smaller problems.
    if problem["X"].shape[0] * 2 ** problem["max_depth"] > 100:
        problem["max_depth"] = 1
    ex = _fit(problem, method="exact")
    mi = _fit(problem, method="milp", mip_gap=1e-9)
    assert ex.method_ == "exact" and mi.method_ == "milp"
    assert ex.is_optimal_ and ex.mip_gap_ == 0.0
    tol = 1e-6 * max(1.0, abs(mi.objective_))
    assert abs(ex.objective_ - mi.objective_) <= tol
    # The objective the search reports is the one the routed tree achieves.
    assert abs(_routed_objective(ex, problem) - ex.objective_) <= 1e-9 * max(1.0, ex.objective_)
    assert abs(ex.objective_bound_ - ex.objective_) <= 1e-9 * max(1.0, ex.objective_)


@settings(max_examples=30, deadline=None)
@given(problems(max_samples=10, max_features=2, max_depth=2))
def test_exact_matches_brute_force(problem):
    X, y = problem["X"], problem["y"]
    w = problem["sample_weight"]
    w = np.ones(len(y)) if w is None else w
    model = _fit(problem, method="exact")
    coef_bounds = problem["coef_bound"]
    if not isinstance(coef_bounds, tuple):
        coef_bounds = (-coef_bounds, coef_bounds)
    Phi = np.asarray(make_basis("linear").fit(X).transform(X))
    ref = best_tree_cost(X, Phi, y, w, problem["max_depth"], problem["split_penalty"],
                         problem["coef_penalty"], coef_bounds, problem["prediction_bounds"])
    assert model.objective_ == pytest.approx(ref, abs=1e-7)


def _problem(X, y, depth, split_penalty=1e-3, **kw):
    return tree_problem(X, y, basis="polynomial", max_depth=depth, split_penalty=split_penalty,
                        coef_penalty=1e-3, coef_bound=10.0, **kw)


def _hard_problem(n=60, seed=0):
    rng = np.random.default_rng(seed)
    X = rng.uniform(0, 1, size=(n, 3))
    y = np.sin(6 * X[:, 0]) * X[:, 1] + np.abs(X[:, 2] - 0.5) + 0.1 * rng.normal(size=n)
    return X, y


def _objective(problem, root):
    """The objective of a returned tree, from fresh leaf LPs on its leaves' samples."""
    lp = problem.leaf_problem()
    return (problem.split_penalty * count_splits(root)
            + sum(lp.solve(leaf.samples)[0] for leaf in leaves_of(root)))


def test_time_limit_returns_incumbent_and_valid_bound():
    # 200 samples: the whole search takes about 1 s here, 20 times the limit (60 samples
    # took 0.08 s once the depth-2 sweeps were compiled: too close to finish in the limit).
    X, y = _hard_problem(n=200)
    full, report_full = exact.solve(_problem(X, y, 2))
    assert report_full.is_optimal
    root, report = exact.solve(_problem(X, y, 2, time_limit=0.05))
    assert report.time_limit_reached and not report.is_optimal and report.has_solution
    assert report.status == "time_limit"
    # Incumbent no better than the optimum; bound no higher than it.
    assert report.objective >= report_full.objective - 1e-9
    assert report.bound <= report_full.objective + 1e-9
    assert report.bound >= 0.0
    assert root.samples.size == X.shape[0]


def test_expired_deadline_returns_the_root_leaf():
    X, y = _hard_problem()
    problem = _problem(X, y, 2, time_limit=0.0)
    root, report = exact.solve(problem)
    assert report.time_limit_reached and report.has_solution
    # the search found nothing yet: the tree is the root leaf, at its LP cost
    assert isinstance(root, Leaf) and root.samples.size == X.shape[0]
    lp = problem.leaf_problem()
    assert report.objective == pytest.approx(lp.solve(np.arange(X.shape[0]))[0], abs=1e-12)
    assert report.bound <= report.objective
    assert report.stats["leaf_solves"] == 1


def test_time_limit_warns_in_the_estimator():
    X, y = _hard_problem()
    model = SymbolicTreeRegressor(max_depth=2, method="exact", time_limit=0.05, coef_penalty=1e-3,
                                  split_penalty=1e-3, coef_bound=10.0)
    with pytest.warns(ConvergenceWarning, match="stopped before proving optimality"):
        model.fit(X, y)
    assert not model.is_optimal_
    assert model.objective_bound_ <= model.objective_
    assert model.mip_gap_ > 0


def test_cache_limit_keeps_results():
    X, y = _hard_problem(n=30, seed=1)
    _, big = exact.solve(_problem(X, y, 2))
    _, small = exact.solve(_problem(X, y, 2), cache_size=20)
    stats_big, stats_small = big.stats, small.stats
    assert small.objective == pytest.approx(big.objective, abs=1e-9)
    assert stats_big["leaf_cache_evictions"] == 0 and stats_big["memo_evictions"] == 0
    assert stats_small["leaf_cache_evictions"] > 0 and stats_small["memo_evictions"] > 0
    # Forgetting costs recomputation, not correctness.
    assert stats_small["leaf_solves"] > stats_big["leaf_solves"]


def test_lru_bounded():
    lru = _search.LRU(3)
    for i in range(10):
        lru.put(i, float(i))
    assert len(lru) == 3 and lru.evictions == 7
    assert lru.get(0) is None and lru.get(9) == 9.0


def test_one_feature_leaf_lps_bounded_by_intervals():
    # With one feature every node set is a contiguous run of the sorted samples.
    rng = np.random.default_rng(3)
    n = 20
    X = np.sort(rng.uniform(0, 1, size=(n, 1)), axis=0)
    y = np.abs(X[:, 0] - 0.4) + 0.05 * rng.normal(size=n)
    for depth in (1, 2, 3):
        _, report = exact.solve(_problem(X, y, depth, split_penalty=0.0))
        assert report.stats["leaf_solves"] <= n * (n + 1) // 2


def test_deterministic():
    X, y = _hard_problem(n=25, seed=2)
    kwargs = dict(max_depth=2, method="exact", coef_penalty=1e-3, coef_bound=10.0)
    a = SymbolicTreeRegressor(**kwargs).fit(X, y)
    b = SymbolicTreeRegressor(**kwargs).fit(X, y)
    np.testing.assert_array_equal(a.tree_.feature, b.tree_.feature)
    np.testing.assert_array_equal(a.tree_.threshold, b.tree_.threshold)
    np.testing.assert_array_equal(a.tree_.coef, b.tree_.coef)


def test_piecewise_target_recovered():
    X = np.linspace(0, 2, 16).reshape(-1, 1)
    y = np.where(X[:, 0] < 1, X[:, 0] ** 2, 3 - X[:, 0])
    model = SymbolicTreeRegressor(max_depth=1, coef_penalty=0, method="exact").fit(X, y)
    # Samples at k * 2 / 15: the split lies midway between 14/15 and 16/15.
    assert model.tree_.threshold[0] == pytest.approx(1.0)
    np.testing.assert_allclose(model.predict(X), y, atol=1e-6)
    assert model.n_variables_ is None


def test_auto_picks_by_estimate(monkeypatch):
    X = np.linspace(0.1, 1, 12).reshape(-1, 1)
    y = X[:, 0] ** 2
    model = SymbolicTreeRegressor(max_depth=1, method="auto").fit(X, y)
    assert model.method_ == "exact"
    monkeypatch.setattr(solvers, "AUTO_EXACT_MAX_LEAF_LPS", 0)
    model = SymbolicTreeRegressor(max_depth=1, method="auto").fit(X, y)
    assert model.method_ == "greedy"


def test_leaf_lp_price_grows_with_samples_and_the_square_of_the_basis():
    assert leaf_lp_price(300, 10) == 1.0  # the reference size
    assert leaf_lp_price(30, 3) == 1.0  # never below 1: small problems are priced as before
    assert leaf_lp_price(600, 10) == pytest.approx(2.0)
    assert leaf_lp_price(300, 20) == pytest.approx(4.0)
    assert leaf_lp_price(300, 20, n_outputs=2) == pytest.approx(8.0)


def test_auto_prices_each_leaf_lp_by_its_basis():
    # 40 x 12 with the default degree-2 basis: 91 basis functions. Its leaf-LP
    # count (4.4e5) is under the limit, but each LP costs 11 reference LPs.
    rng = np.random.default_rng(0)
    X = rng.uniform(-1, 1, (40, 12))
    y = np.where(X[:, 0] > 0.2, X[:, 1] ** 2, 1 - X[:, 2])
    assert estimated_leaf_lps(X, 2) <= solvers.AUTO_EXACT_MAX_LEAF_LPS
    assert not exact_search_fits(X, 2, 91)
    assert exact_search_fits(X[:, :3], 2, 10)  # the same samples on 3 features: exact
    model = SymbolicTreeRegressor().fit(X, y)
    assert model.method_ == "greedy" and model.basis_.n_output_features_ == 91


def test_estimated_leaf_lps():
    X = np.column_stack([np.arange(10.0), np.zeros(10)])
    assert estimated_leaf_lps(X, 0) == 1.0
    assert estimated_leaf_lps(X, 3) == 55.0  # one splittable feature: 10 * 11 / 2 runs
    X2 = np.column_stack([np.arange(10.0), np.arange(10.0) % 3])
    assert estimated_leaf_lps(X2, 2) == 1.0 + 2.0 * (9 + 2) ** 2


def test_candidate_splits_separate_adjacent_floats():
    lo = 1.0
    hi = np.nextafter(lo, 2.0)
    thresholds, n_left = candidate_splits(np.array([lo, lo, hi, 3.0]))
    np.testing.assert_array_equal(n_left, [2, 3])
    assert lo < thresholds[0] <= hi
    assert hi < thresholds[1] <= 3.0


def test_returned_objective_is_the_trees_and_a_start_is_kept_or_beaten():
    X, y = _hard_problem(n=30, seed=4)
    root, report = exact.solve(_problem(X, y, 2))
    assert report.objective == pytest.approx(_objective(_problem(X, y, 2), root), abs=1e-12)
    # A worse start (a depth-1 split) is beaten by the optimum.
    one, _ = exact.solve(_problem(X, y, 1))
    beaten, rep_b = exact.solve(_problem(X, y, 2), start=one)
    assert rep_b.is_optimal and rep_b.objective == pytest.approx(report.objective, abs=1e-12)
    assert count_splits(beaten) > 1
    # The optimum as the start is returned as given, proven optimal.
    kept, rep_k = exact.solve(_problem(X, y, 2), start=root)
    assert rep_k.is_optimal and rep_k.bound <= rep_k.objective
    assert rep_k.objective == pytest.approx(report.objective, abs=1e-12)
    assert kept is not root and np.array_equal(kept.samples, root.samples)
    # Under an expired deadline the start is returned, not the root leaf.
    late, rep_l = exact.solve(_problem(X, y, 2, time_limit=0.0), start=one)
    assert isinstance(late, Split) and rep_l.time_limit_reached
    assert rep_l.objective == pytest.approx(_objective(_problem(X, y, 2), one), abs=1e-12)


def test_thin_thresholds():
    np.testing.assert_array_equal(_search.thin_thresholds(5, None), np.arange(5))
    np.testing.assert_array_equal(_search.thin_thresholds(5, 8), np.arange(5))
    idx = _search.thin_thresholds(100, 5)
    np.testing.assert_array_equal(idx, [0, 25, 50, 74, 99])


def test_milp_under_time_limit_starts_from_exact_tree():
    # The MIP start: under a time limit the MILP returns at least the exact tree.
    X, y = _hard_problem(n=20, seed=5)
    kwargs = dict(max_depth=1, coef_penalty=1e-3, split_penalty=1e-3, coef_bound=10.0)
    ex = SymbolicTreeRegressor(method="exact", **kwargs).fit(X, y)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        mi = SymbolicTreeRegressor(method="milp", time_limit=30.0, mip_gap=1e-9, **kwargs).fit(X, y)
    assert mi.method_ == "milp" and mi.n_binary_ > 0
    assert mi.objective_ <= ex.objective_ + 1e-9
    assert mi.objective_ == pytest.approx(ex.objective_, abs=1e-6)


def test_multi_output_matches_milp():
    rng = np.random.default_rng(6)
    X = rng.uniform(0.1, 1.0, size=(14, 2)).round(1)
    Y = np.column_stack([np.abs(X[:, 0] - 0.5), 10 * np.sin(3 * X[:, 1])])
    kwargs = dict(max_depth=1, basis="linear", coef_penalty=1e-3, split_penalty=1e-2,
                  coef_bound=50.0)
    ex = SymbolicTreeRegressor(method="exact", **kwargs).fit(X, Y)
    mi = SymbolicTreeRegressor(method="milp", mip_gap=1e-9, **kwargs).fit(X, Y)
    assert ex.is_optimal_ and mi.is_optimal_
    assert ex.objective_ == pytest.approx(mi.objective_, abs=1e-6 * max(1.0, mi.objective_))
    assert ex.predict(X).shape == (14, 2)

"""Issue 23: the exact search's certificates, on random small problems, against references.

* :func:`brute_force.best_tree_cost` (every tree, leaf LPs by ``scipy.linprog``: no code
  shared with the package) and the MILP on tiny problems, against ``exact.solve``;
* the threshold-interval pruning (the bisection's gap bound ``lambda_c + l(L_a) +
  l(R_b)``, in the Python sweeps and in the compiled depth-1 sweep of
  ``solvers/_kernels.py``) against an enumeration of every tree over the same leaf
  costs, so that only the pruning is under test; with and without thinned candidates
  (``max_thresholds``: the optimum over the thinned candidates of every node);
* the compiled depth-1 sweep against the Python sweeps: the same tree.
"""

import contextlib

import numpy as np
import pytest
from brute_force import best_tree_cost, tree_problem
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sktree_symbolic._leaf import LeafProblem, censored_targets
from sktree_symbolic._problem import Deadline, SolverSettings, TreeProblem
from sktree_symbolic._tree import goes_right, leaves_of
from sktree_symbolic.basis import make_basis
from sktree_symbolic.solvers import _kernels, _search, exact
from sktree_symbolic.solvers._search import Search, candidate_splits, thin_thresholds


@st.composite
def small_problems(draw, max_samples=10, max_features=2, max_depth=2):
    """Random small problems: few distinct feature values (ties), four kinds of target."""
    n = draw(st.integers(4, max_samples))
    p = draw(st.integers(1, max_features))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    levels = draw(st.integers(2, 12))
    X = rng.integers(0, levels, size=(n, p)) / levels + 0.1
    kind = draw(st.sampled_from(["saturated", "kinked", "noisy", "smooth"]))
    drive = 3.0 * (X[:, 0] - 0.5) + (X[:, 1] if p > 1 else 0.0)
    if kind == "saturated":
        y = np.clip(drive, -0.8, 0.8)
    elif kind == "kinked":
        y = np.abs(X[:, 0] - 0.45) * 2.0 - (X[:, -1] - 0.5)
    elif kind == "noisy":
        y = np.clip(drive, -0.8, 0.8) + 0.2 * rng.normal(size=n)
    else:
        y = np.sin(2.0 * drive)
    return dict(
        X=X, y=y,
        sample_weight=rng.uniform(0.2, 1.0, size=n) if draw(st.booleans()) else None,
        max_depth=draw(st.integers(1, max_depth)),
        split_penalty=draw(st.sampled_from([0.0, 1e-3, 0.03])),
        coef_penalty=draw(st.sampled_from([0.0, 1e-3, 0.03])),
        coef_bound=draw(st.sampled_from([2.0, 10.0])),
        prediction_bounds=draw(st.sampled_from([None, (-1.0, 1.0), (-0.5, 2.0)])),
    )


def _problem(problem, **settings):
    kw = {k: v for k, v in problem.items() if k not in ("X", "y")}
    return tree_problem(problem["X"], problem["y"], basis="linear", **kw, **settings)


def _user_objective(tp, report):
    return tp.scaling.objective_to_user(report.objective)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(small_problems())
def test_exact_solve_matches_brute_force(problem):
    X, y = problem["X"], problem["y"]
    w = problem["sample_weight"]
    w = np.ones(len(y)) if w is None else w
    tp = _problem(problem)
    root, report = exact.solve(tp)
    assert report.is_optimal and report.proven_over == "all splits"
    Phi = np.asarray(make_basis("linear").fit(X).transform(X))
    b = problem["coef_bound"]
    ref = best_tree_cost(X, Phi, y, w, problem["max_depth"], problem["split_penalty"],
                         problem["coef_penalty"], (-b, b), problem["prediction_bounds"])
    assert _user_objective(tp, report) == pytest.approx(ref, rel=1e-6, abs=1e-7)


@pytest.mark.parametrize("seed", range(6))
def test_exact_solve_matches_brute_force_with_clipped_targets(seed):
    # Censored targets (clip_bounds): one-sided errors, the kernel's `censored` branch.
    rng = np.random.default_rng(seed)
    X = rng.integers(0, 6, size=(9, 2)) / 6.0
    y = np.clip(4.0 * (X[:, 0] - 0.4) + rng.normal(0, 0.2, 9), -1.0, 1.0)
    Phi = np.asarray(make_basis("linear").fit(X).transform(X))
    side = censored_targets(y[:, None], np.array([-1.0]), np.array([1.0]))
    tp = TreeProblem.from_user(X, Phi, y[:, None], np.full(9, 1 / 9), np.ones(1), 2, 1e-3, 1e-3,
                               (-10.0, 10.0), None, Deadline(None), SolverSettings(), censored=side)
    _, report = exact.solve(tp)
    ref = best_tree_cost(X, Phi, y, np.ones(9), 2, 1e-3, 1e-3, (-10.0, 10.0), side=side[:, 0])
    assert tp.scaling.objective_to_user(report.objective) == pytest.approx(ref, rel=1e-6, abs=1e-7)


@pytest.mark.slow
@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(small_problems(max_samples=7, max_depth=2))
def test_exact_solve_matches_the_milp_on_tiny_problems(problem):
    from sktree_symbolic.solvers import milp

    tp = _problem(problem, mip_gap=1e-9)
    _, ex = exact.solve(tp)
    _, mi = milp.solve(_problem(problem, mip_gap=1e-9))
    assert mi.is_optimal
    assert ex.objective == pytest.approx(mi.objective, rel=1e-6, abs=1e-8)


# ---------------------------------------------------------------- the pruning, alone
def _enumerate(X, leaf_cost, mask, depth, lam, max_thresholds=None):
    """The optimum over every tree of depth <= ``depth`` on ``mask`` (no pruning at all),
    each node's candidates thinned as ``Search.candidates`` does when ``max_thresholds``."""
    best = leaf_cost(mask)
    if depth == 0:
        return best
    for f in range(X.shape[1]):
        thresholds, _ = candidate_splits(np.sort(X[mask, f]))
        thresholds = thresholds[thin_thresholds(thresholds.size, max_thresholds)]
        for t in thresholds:
            right = mask & goes_right(X[:, f], t)
            total = (lam + _enumerate(X, leaf_cost, mask & ~right, depth - 1, lam, max_thresholds)
                     + _enumerate(X, leaf_cost, right, depth - 1, lam, max_thresholds))
            best = min(best, total)
    return best


def _leaf_costs(tp):
    """Leaf costs of ``tp`` by HiGHS (another solver than the search's), memoised."""
    lp = LeafProblem(tp.Phi, tp.Y, tp.sample_weight, tp.output_weight, (tp.coef_lower, tp.coef_upper),
                     tp.coef_penalty, None if tp.prediction_lower is None
                     else (tp.prediction_lower, tp.prediction_upper), engine="highs")
    memo = {}

    def cost(mask):
        key = mask.tobytes()
        if key not in memo:
            memo[key] = lp.solve(mask)[0]
        return memo[key]
    return cost


@contextlib.contextmanager
def _seeds_on_small_sweeps():
    """Seed the depth-1 children of every depth-2 sweep, however few its candidates
    (``_search.SEED_MIN_CANDIDATES`` keeps the seeds for long sweeps, where they pay)."""
    saved = _search.SEED_MIN_CANDIDATES
    _search.SEED_MIN_CANDIDATES = 1
    try:
        yield
    finally:
        _search.SEED_MIN_CANDIDATES = saved


@st.composite
def pruning_problems(draw):
    """Problems with many thresholds (up to 24 distinct values per feature), so that the
    bisection's gaps are long and pruning decides most of them."""
    problem = draw(small_problems(max_samples=24, max_depth=2))
    n, p = problem["X"].shape
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    problem["X"] = np.round(rng.uniform(0, 1, size=(n, p)), 2)
    problem["y"] = (np.clip(3.0 * (problem["X"][:, 0] - 0.5), -0.7, 0.7)
                    + draw(st.sampled_from([0.0, 0.1])) * rng.normal(size=n))
    problem["max_thresholds"] = draw(st.sampled_from([None, None, 3, 5]))
    return problem


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(pruning_problems(), st.booleans(), st.booleans(), st.booleans())
def test_interval_pruning_keeps_the_enumerated_optimum(problem, compiled, hints, seeds):
    k = problem.pop("max_thresholds")
    tp = _problem(problem)
    search = Search(tp.X, tp.leaf_problem(), tp.split_penalty, max_thresholds=k, compiled=compiled,
                    solve_depth_one=True, hints=hints, seeds=seeds)
    mask = np.ones(tp.n_samples, dtype=bool)
    with _seeds_on_small_sweeps():
        entry = search.solve(mask, problem["max_depth"], np.inf, is_root=True)
    ref = _enumerate(tp.X, _leaf_costs(tp), mask, problem["max_depth"], tp.split_penalty, k)
    assert entry.cost == pytest.approx(ref, rel=1e-7, abs=1e-9)


def test_the_compiled_depth_one_sweep_runs_and_returns_the_python_sweeps_tree():
    rng = np.random.default_rng(0)
    X = rng.uniform(0, 1, size=(60, 2))
    y = np.clip(4 * (X[:, 0] - 0.5) + np.sin(5 * X[:, 1]), -1, 1) + 0.05 * rng.normal(size=60)
    tp = tree_problem(X, y, basis="linear", max_depth=3, split_penalty=2e-4, coef_penalty=2e-4)
    trees = []
    for compiled in (True, False):
        lp = tp.leaf_problem()
        search = Search(tp.X, lp, tp.split_penalty, compiled=compiled, solve_depth_one=True)
        assert search._kernel_ready() == (compiled and _kernels.AVAILABLE)
        entry = search.solve(np.ones(60, dtype=bool), 3, np.inf, is_root=True)
        root = _search.build_tree(entry.tree, search.X, np.arange(60), search.leaves)
        trees.append((entry.cost, [tuple(leaf.samples) for leaf in leaves_of(root)], lp.n_solves))
    assert trees[0][1] == trees[1][1]
    assert trees[0][0] == pytest.approx(trees[1][0], rel=1e-9)


@pytest.mark.parametrize("max_thresholds", [None, 6])
def test_hinted_depth_one_children_cost_fewer_leaf_lps_and_return_the_same_tree(max_thresholds):
    # Search(hints=True, seeds=True): a depth-1 child's sweep prunes against its neighbour's
    # split's cost (Frame.prune) and bounds its leaves from a subset's sweep (subset_seeds);
    # the tree, its cost and the enumerated optimum are those without either.
    rng = np.random.default_rng(3)
    X = np.round(rng.uniform(0, 1, size=(24, 2)), 2)
    y = np.clip(4 * (X[:, 0] - 0.5) + np.sin(5 * X[:, 1]), -1, 1) + 0.05 * rng.normal(size=24)
    tp = tree_problem(X, y, basis="linear", max_depth=3, split_penalty=2e-4, coef_penalty=2e-4)
    mask = np.ones(24, dtype=bool)
    runs = []
    for hints in (True, False):
        lp = tp.leaf_problem()
        search = Search(tp.X, lp, tp.split_penalty, solve_depth_one=True, hints=hints, seeds=hints,
                        max_thresholds=max_thresholds)
        with _seeds_on_small_sweeps():
            entry = search.solve(mask, 3, np.inf, is_root=True)
        root = _search.build_tree(entry.tree, search.X, np.arange(24), search.leaves)
        runs.append((entry.cost, [tuple(leaf.samples) for leaf in leaves_of(root)],
                     search.leaves.n_solves, search.n_hints))
    assert runs[0][1] == runs[1][1] and runs[0][0] == pytest.approx(runs[1][0], rel=1e-9)
    assert runs[0][3] > 0 and runs[1][3] == 0
    assert runs[0][2] < runs[1][2]
    ref = _enumerate(tp.X, _leaf_costs(tp), mask, 3, tp.split_penalty, max_thresholds)
    assert runs[0][0] == pytest.approx(ref, rel=1e-7, abs=1e-9)


@pytest.mark.parametrize("seed", range(5))
def test_depth_three_bounds_keep_the_enumerated_optimum(seed):
    # Depth 3: depth-2 nodes below the root, whose depth-1 children get hints and the seeds
    # of both subset records (this sweep's, and a subset node's sweep: Search._subsets).
    rng = np.random.default_rng(100 + seed)
    n = 16
    X = np.round(rng.uniform(0, 1, size=(n, 2)), 2)
    y = np.clip(4 * (X[:, 0] - 0.5) + np.sin(6 * X[:, 1]), -0.8, 0.8) + 0.1 * rng.normal(size=n)
    tp = tree_problem(X, y, basis="linear", max_depth=3, split_penalty=1e-3, coef_penalty=1e-3)
    mask = np.ones(n, dtype=bool)
    search = Search(tp.X, tp.leaf_problem(), tp.split_penalty, solve_depth_one=True)
    with _seeds_on_small_sweeps():
        entry = search.solve(mask, 3, np.inf, is_root=True)
    cost = _leaf_costs(tp)
    ref = _enumerate(tp.X, cost, mask, 3, tp.split_penalty)
    assert entry.cost == pytest.approx(ref, rel=1e-7, abs=1e-9)
    # Every subproblem the search certified, not only the root: a bound too strong for a
    # depth-1 child shows here even where the root's optimum does not depend on it.
    checked = 0
    for (key, depth), sub in search.memo_items():
        if depth == 1 and sub.cost is not None:
            sub_mask = np.unpackbits(np.frombuffer(key, dtype=np.uint8))[:n].astype(bool)
            assert sub.cost == pytest.approx(_enumerate(tp.X, cost, sub_mask, 1, tp.split_penalty),
                                             rel=1e-7, abs=1e-9)
            checked += 1
    assert checked > 20
    # The records' memory cap (RECORD_FLOATS): one record per depth-2 sweep, the same optimum
    # (the Python depth-2 sweeps', which keep them for their subsets' sweeps too).
    saved = _search.RECORD_FLOATS
    _search.RECORD_FLOATS = 1
    try:
        capped = Search(tp.X, tp.leaf_problem(), tp.split_penalty, solve_depth_one=True, depth_two=False)
        with _seeds_on_small_sweeps():
            capped_entry = capped.solve(mask, 3, np.inf, is_root=True)
    finally:
        _search.RECORD_FLOATS = saved
    assert capped_entry.cost == pytest.approx(ref, rel=1e-7, abs=1e-9)
    assert capped.sweeps
    for sweep in capped.sweeps:
        assert sum(r is not None for side in sweep[4] for r in side) <= 1


@pytest.mark.parametrize("seed", range(4))
def test_subset_seeds_bound_every_leaf_of_the_superset_and_are_not_trivial(seed):
    # _kernels.subset_seeds: a subset A's leaf costs (its sweep record) bound the leaves of
    # a superset S at every candidate; checked against S's leaf costs solved by HiGHS.
    rng = np.random.default_rng(seed)
    n = 30
    X = np.round(rng.uniform(0, 1, size=(n, 2)), 2)
    y = np.clip(3 * (X[:, 0] - 0.5) + np.sin(4 * X[:, 1]), -1, 1) + 0.1 * rng.normal(size=n)
    tp = tree_problem(X, y, basis="linear", max_depth=2, split_penalty=1e-3, coef_penalty=1e-3)
    cost = _leaf_costs(tp)
    search = Search(tp.X, tp.leaf_problem(), tp.split_penalty)
    S = rng.random(n) < 0.8
    A = S & (rng.random(n) < 0.7)

    def leaves(rows, n_left):  # every candidate's left and right leaf cost
        pairs = [(r, k) for r, nl in zip(rows, n_left, strict=True) for k in nl]
        return (np.array([cost(search.mask(r[:k])) for r, k in pairs]),
                np.array([cost(search.mask(r[k:])) for r, k in pairs]))

    def layout(mask, record=False):
        rows, n_left = [], []
        for f in search.splittable:
            r, _, nl = search.candidates(mask, f)
            rows.append(r)
            n_left.append(nl)
        off = np.concatenate([[0], np.cumsum([r.size for r in rows])]).astype(np.int64)
        thr = np.concatenate([[0], np.cumsum([t.size for t in n_left])]).astype(np.int64)
        out = [np.concatenate(rows).astype(np.int64), off, np.concatenate(n_left).astype(np.int64), thr]
        if record:  # every leaf solved; a NaN (a discarded gap) where rng says
            left, right = leaves(rows, n_left)
            left[rng.random(left.size) < 0.3] = np.nan
            right[rng.random(right.size) < 0.3] = np.nan
            out += [left, right]
        return out, rows, n_left

    sub, _, _ = layout(A, record=True)
    (rows_s, off_s, nl_s, thr_s), rows, n_left = layout(S)
    seed_left, seed_right = np.zeros(nl_s.size), np.zeros(nl_s.size)
    _kernels.subset_seeds(rows_s, off_s, nl_s, thr_s, *sub, np.zeros(n, dtype=bool), seed_left, seed_right)
    true_left, true_right = leaves(rows, n_left)
    slack = 1e-9 * (1 + np.abs(true_left))
    assert np.all(seed_left <= true_left + slack) and np.all(seed_right <= true_right + slack)
    assert np.count_nonzero(seed_left > 0) > nl_s.size // 3  # not the trivial bound
    assert np.count_nonzero(seed_right > 0) > nl_s.size // 3


def test_leaf_table_answers_only_for_the_same_set():
    table = _kernels.LeafTable(130, 8)  # 3 words, 8 slots: probes collide
    rng = np.random.default_rng(1)
    masks = [rng.random(130) < 0.5 for _ in range(3)]
    for i, mask in enumerate(masks):
        table.put(mask, float(i))
    for i, mask in enumerate(masks):
        assert table.get(mask) == float(i)
    other = masks[0].copy()
    other[129] = not other[129]  # differs in the last word only
    assert table.get(other) is None
    for i in range(3, 6):  # past half the slots: cleared, then refilled
        table.put(rng.random(130) < 0.5, float(i))
    assert table.dropped == 4 and table.get(masks[0]) is None


@pytest.mark.parametrize("depth", [1, 2])
def test_the_settings_candidate_set_reaches_the_search_and_is_what_it_certifies(depth):
    # SolverSettings.exact_max_thresholds (the estimator's max_thresholds for the exact
    # search, issue 23 item 1) thins every node's candidates; the search proves the optimum
    # over those, says so, and it is the enumerated optimum over the same candidates.
    rng = np.random.default_rng(depth)
    X = np.round(rng.uniform(0, 1, size=(40, 2)), 3)
    y = np.clip(3.0 * (X[:, 0] - 0.43) + X[:, 1] ** 2, -0.7, 0.7) + 0.05 * rng.normal(size=40)
    tp = tree_problem(X, y, basis="linear", max_depth=depth, split_penalty=1e-3, coef_penalty=1e-3)
    _, full = exact.solve(tp)
    assert full.proven_over == "all splits"
    tp.settings.exact_max_thresholds = 4
    _, thinned = exact.solve(tp)
    assert thinned.is_optimal and thinned.proven_over == "candidate thresholds"
    assert thinned.stats["thinned"]
    mask = np.ones(40, dtype=bool)
    ref = _enumerate(tp.X, _leaf_costs(tp), mask, depth, tp.split_penalty, 4)
    assert thinned.objective == pytest.approx(ref, rel=1e-7, abs=1e-9)
    assert thinned.objective >= full.objective * (1 - 1e-9)
    _, explicit = exact.solve(tp, max_thresholds=None)  # the argument wins over the settings
    assert explicit.proven_over == "all splits" and explicit.objective == pytest.approx(full.objective)

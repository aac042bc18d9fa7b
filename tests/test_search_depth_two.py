"""Issue 23: the compiled depth-2 sweep (``solvers/_kernels.depth_two_sweep``).

A depth-2 subproblem (its iterative deepening, every feature's thresholds in bisection
order with the gap bound ``lambda_c + T(L_a, 1) + T(R_b, 1)``, its depth-1 children) in
compiled calls must return the tree of the Python recursion (``compiled=False``) and of
the engine before it (``depth_two=False``: compiled depth-1 sweeps only), and the optimum
of enumerations that share no pruning with it: over every candidate or thinned ones
(``max_thresholds``), with prediction bounds (leaf LPs the kernel hands back) and clipped
targets, under a deadline (the LP budget: stopped and resumed calls), and when its tables
must grow mid-search.
"""

import numpy as np
import pytest
from brute_force import best_tree_cost, tree_problem
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_exact_property import (
    _enumerate,
    _leaf_costs,
    _problem,
    _seeds_on_small_sweeps,
    pruning_problems,
    small_problems,
)

from sktree_symbolic._leaf import censored_targets
from sktree_symbolic._problem import Deadline, SolverSettings, TreeProblem
from sktree_symbolic._tree import leaves_of
from sktree_symbolic.basis import make_basis
from sktree_symbolic.solvers import _kernels, _search, exact
from sktree_symbolic.solvers._search import Search, SearchTimeout, thin_thresholds

pytestmark = pytest.mark.skipif(not _kernels.AVAILABLE, reason="numba is not installed")

ENGINES = {"depth-two": dict(compiled=True, depth_two=True),
           "depth-one": dict(compiled=True, depth_two=False),
           "python": dict(compiled=False)}


def _search_tree(tp, depth, deadline=None, **kw):
    """``(cost, leaves' sample sets, leaf LPs, search)`` of the root's search."""
    search = Search(tp.X, tp.leaf_problem(), tp.split_penalty, deadline=deadline, **kw)
    entry = search.solve(np.ones(tp.n_samples, dtype=bool), depth, np.inf, is_root=True)
    root = _search.build_tree(entry.tree, search.X, np.arange(tp.n_samples), search.leaves)
    return entry.cost, [tuple(leaf.samples) for leaf in leaves_of(root)], search.leaves.n_solves, search


def _data(seed, n=60, p=2, rounding=2):
    rng = np.random.default_rng(seed)
    X = np.round(rng.uniform(0, 1, size=(n, p)), rounding)
    y = np.clip(4 * (X[:, 0] - 0.5) + np.sin(5 * X[:, 1]), -1, 1) + 0.05 * rng.normal(size=n)
    return X, y


def test_thin_count_keeps_what_thin_thresholds_keeps():
    for k in (0, 1, 2, 3, 5, 7, 32, 33, 64):
        for count in range(0, 300):
            n_left = np.arange(10, 10 + count, dtype=np.int64)
            kept = _kernels.thin_count(n_left, 0, count, k)
            keep = thin_thresholds(count, k)
            np.testing.assert_array_equal(n_left[:kept], 10 + keep, err_msg=f"{count} {k}")


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(pruning_problems(), st.booleans(), st.booleans())
def test_depth_two_same_tree_as_python_and_the_enumerated_optimum(problem, hints, seeds):
    # Depth 2 at the root: the root's deepening in Python, its sweeps in the kernel.
    k = problem.pop("max_thresholds")
    problem["max_depth"] = 2
    tp = _problem(problem)
    with _seeds_on_small_sweeps():
        runs = {name: _search_tree(tp, 2, max_thresholds=k, hints=hints, seeds=seeds,
                                   solve_depth_one=bool(hints), **kw)
                for name, kw in ENGINES.items()}
    cost, leaves, _, search = runs["depth-two"]
    mask = np.ones(tp.n_samples, dtype=bool)
    if _search.usable_depth(tp.X, 2) == 2 and search.leaf_cost(mask) > tp.split_penalty:
        assert search._depth_two_ready() and search.n_depth_two > 0  # the root's sweeps ran in it
    for name in ("depth-one", "python"):
        assert runs[name][1] == leaves, name
        assert runs[name][0] == pytest.approx(cost, rel=1e-9, abs=1e-12), name
    ref = _enumerate(tp.X, _leaf_costs(tp), mask, 2, tp.split_penalty, k)
    assert cost == pytest.approx(ref, rel=1e-7, abs=1e-9)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(small_problems(max_samples=12, max_depth=3), st.sampled_from([None, 2, 4]))
def test_depth_two_subproblems_below_a_depth_three_root(problem, k):
    # Depth 3: every depth-2 child of the root in the kernel, from its own deepening on.
    problem["max_depth"] = 3
    tp = _problem(problem)
    with _seeds_on_small_sweeps():
        runs = {name: _search_tree(tp, 3, max_thresholds=k, solve_depth_one=True, **kw)
                for name, kw in ENGINES.items()}
    cost, leaves, _, _ = runs["depth-two"]
    for name in ("depth-one", "python"):
        assert runs[name][1] == leaves, name
        assert runs[name][0] == pytest.approx(cost, rel=1e-9, abs=1e-12), name
    depth = _search.usable_depth(tp.X, 3)
    mask = np.ones(tp.n_samples, dtype=bool)
    ref = _enumerate(tp.X, _leaf_costs(tp), mask, depth, tp.split_penalty, k)
    assert cost == pytest.approx(ref, rel=1e-7, abs=1e-9)


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("k", [None, 3])
def test_depth_two_matches_brute_force_with_clipped_targets(seed, k):
    # Censored targets (clip_bounds) and thinned candidates, against brute_force (scipy's
    # LPs, every tree): the exact solver's path, the kernel at the root's sweeps.
    rng = np.random.default_rng(seed)
    n = 10
    X = rng.integers(0, 7, size=(n, 2)) / 7.0
    y = np.clip(4.0 * (X[:, 0] - 0.4) + rng.normal(0, 0.3, n), -1.0, 1.0)
    Phi = np.asarray(make_basis("linear").fit(X).transform(X))
    side = censored_targets(y[:, None], np.array([-1.0]), np.array([1.0]))
    assert np.any(side != 0)
    settings_ = SolverSettings()
    settings_.exact_max_thresholds = k
    tp = TreeProblem.from_user(X, Phi, y[:, None], np.full(n, 1 / n), np.ones(1), 2, 1e-3, 1e-3,
                               (-10.0, 10.0), None, Deadline(None), settings_, censored=side)
    calls = []
    real = _search.Search._compiled_depth_two

    def counted(self, *args):
        calls.append(1)
        return real(self, *args)

    _search.Search._compiled_depth_two = counted
    try:
        _, report = exact.solve(tp)
    finally:
        _search.Search._compiled_depth_two = real
    assert calls and report.is_optimal
    ref = best_tree_cost(X, Phi, y, np.ones(n), 2, 1e-3, 1e-3, (-10.0, 10.0), side=side[:, 0],
                         max_thresholds=k)
    assert tp.scaling.objective_to_user(report.objective) == pytest.approx(ref, rel=1e-6, abs=1e-7)


@pytest.mark.parametrize("seed", range(3))
def test_the_kernel_is_a_transcription_same_leaf_lps(seed):
    # Without seeds (whose records the kernel keeps only within a sweep) the kernel solves
    # the very leaf LPs of the depth-1-only engine, in the same order: the same count.
    X, y = _data(seed)
    tp = tree_problem(X, y, basis="linear", max_depth=3, split_penalty=2e-4, coef_penalty=2e-4)
    two = _search_tree(tp, 3, solve_depth_one=True, seeds=False)
    one = _search_tree(tp, 3, solve_depth_one=True, seeds=False, depth_two=False)
    assert two[3].n_depth_two > 10 and one[3].n_depth_two == 0
    assert two[1] == one[1] and two[0] == pytest.approx(one[0], rel=1e-12)
    assert two[2] == one[2]
    assert two[3].n_hints == one[3].n_hints > 0


def test_leaf_lps_the_kernel_hands_back_prediction_bounds():
    # Tight prediction bounds: leaf LPs whose bound columns the kernel cannot add; the
    # leaf cache solves them and the call resumes. Same tree as the Python recursion.
    X, y = _data(4, n=40)
    tp = tree_problem(X, 1.5 * y, basis="linear", max_depth=3, split_penalty=1e-3, coef_penalty=1e-3,
                      prediction_bounds=(-0.6, 0.6))
    two = _search_tree(tp, 3, solve_depth_one=True)
    python = _search_tree(tp, 3, compiled=False, solve_depth_one=True)
    lp = two[3].leaves.leaf_problem._lps[0]
    assert lp.has_upper.any() and two[3].n_depth_two > 0
    assert two[1] == python[1] and two[0] == pytest.approx(python[0], rel=1e-9)


class _CountingDeadline(Deadline):
    """A deadline that never expires but has an end (so the kernels' LP budget applies),
    or expires from its ``expire_at``-th reading on; keeps the leaf LPs at each reading."""

    def __init__(self, expire_at=None):
        super().__init__(1e9)
        self.expire_at = expire_at
        self.readings = []
        self.leaves = None

    def expired(self):
        self.readings.append(self.leaves.n_solves if self.leaves is not None else 0)
        return self.expire_at is not None and len(self.readings) >= self.expire_at


def _budget(value):
    saved = _search.KERNEL_LP_BUDGET
    _search.KERNEL_LP_BUDGET = value
    return saved


@pytest.mark.parametrize("depth", [2, 3])
def test_stopped_and_resumed_calls_return_the_same_tree(depth):
    # A budget of 5 LPs per compiled call: hundreds of stops, each resumed with the
    # incumbent found so far; the same tree and leaf LPs as one uninterrupted search.
    X, y = _data(5, n=50)
    tp = tree_problem(X, y, basis="linear", max_depth=depth, split_penalty=2e-4, coef_penalty=2e-4)
    free = _search_tree(tp, depth, solve_depth_one=True, seeds=False)
    saved = _budget(5)
    try:
        budgeted = _search_tree(tp, depth, deadline=_CountingDeadline(), solve_depth_one=True, seeds=False)
    finally:
        _search.KERNEL_LP_BUDGET = saved
    assert budgeted[3].n_depth_two > free[3].n_depth_two + 50
    assert budgeted[1] == free[1] and budgeted[0] == pytest.approx(free[0], rel=1e-12)
    assert budgeted[2] == free[2]


@pytest.mark.parametrize("depth_two", [True, False])
@pytest.mark.parametrize("depth", [2, 3])
def test_stopped_and_resumed_seeded_sweeps_solve_the_same_leaf_lps(depth, depth_two):
    # The same with the seeds on every sweep. A depth-2 call stopped in a feature's sweep
    # resumes at the candidate it stopped at, with its children's records (KeptRecords),
    # and a compiled depth-1 sweep whose budget is spent runs again with its seeds (not in
    # the Python sweeps, which have none): the children solved after a stop are seeded as
    # in one uninterrupted search, so the same leaf LPs and the same tree.
    X, y = _data(5, n=50)
    tp = tree_problem(X, y, basis="linear", max_depth=depth, split_penalty=2e-4, coef_penalty=2e-4)
    with _seeds_on_small_sweeps():
        free = _search_tree(tp, depth, solve_depth_one=True, depth_two=depth_two)
        saved = _budget(5)
        try:
            budgeted = _search_tree(tp, depth, deadline=_CountingDeadline(), solve_depth_one=True,
                                    depth_two=depth_two)
        finally:
            _search.KERNEL_LP_BUDGET = saved
    stops = budgeted[3].n_depth_two - free[3].n_depth_two if depth_two else budgeted[3].n_kernel_stops
    assert stops > 50
    assert budgeted[1] == free[1] and budgeted[0] == pytest.approx(free[0], rel=1e-12)
    assert budgeted[2] == free[2]


def test_the_clock_is_read_every_budget_of_leaf_lps_and_stops_the_search():
    X, y = _data(6, n=60)
    tp = tree_problem(X, y, basis="linear", max_depth=3, split_penalty=2e-4, coef_penalty=2e-4)
    saved = _budget(16)
    try:
        clock = _CountingDeadline()
        search = Search(tp.X, tp.leaf_problem(), tp.split_penalty, deadline=clock, solve_depth_one=True)
        clock.leaves = search.leaves
        search.solve(np.ones(60, dtype=bool), 3, np.inf, is_root=True)
        gaps = np.diff([0] + clock.readings + [search.leaves.n_solves])
        assert search.n_depth_two > 0 and gaps.max() <= 16
        # Expired at the 40th reading: the search stops there, with at most the budget after it.
        clock = _CountingDeadline(expire_at=40)
        search = Search(tp.X, tp.leaf_problem(), tp.split_penalty, deadline=clock, solve_depth_one=True)
        clock.leaves = search.leaves
        with pytest.raises(SearchTimeout):
            search.solve(np.ones(60, dtype=bool), 3, np.inf, is_root=True)
        assert len(clock.readings) == 40 and search.leaves.n_solves == clock.readings[-1]
    finally:
        _search.KERNEL_LP_BUDGET = saved


def test_tables_that_grow_mid_search_keep_the_tree(monkeypatch):
    # Tables of 8 slots at first: the kernel asks them to grow (GROW) again and again.
    X, y = _data(7, n=50)
    tp = tree_problem(X, y, basis="linear", max_depth=3, split_penalty=2e-4, coef_penalty=2e-4)
    free = _search_tree(tp, 3, solve_depth_one=True, seeds=False)
    monkeypatch.setattr(_kernels, "TABLE_INITIAL_SLOTS", 8)
    small = _search_tree(tp, 3, solve_depth_one=True, seeds=False)
    assert small[3].leaves.table.slots > 8 and small[3].memo1.slots > 8
    assert small[3].n_depth_two > free[3].n_depth_two
    assert small[1] == free[1] and small[2] == free[2]


def _depth_three_problem(seed, n=20):
    rng = np.random.default_rng(200 + seed)
    X = np.round(rng.uniform(0, 1, size=(n, 2)), 2)
    y = np.clip(4 * (X[:, 0] - 0.5) + np.sin(6 * X[:, 1]), -0.8, 0.8) + 0.1 * rng.normal(size=n)
    return tree_problem(X, y, basis="linear", max_depth=3, split_penalty=1e-3, coef_penalty=1e-3)


@pytest.mark.parametrize("seed", range(4))
def test_depth_two_searches_seeded_by_a_subsets_record_keep_every_bound(seed):
    # Depth 3 over every candidate: the depth-2 child L_j (R_j) of a root split starts from
    # the bounds on the depth-1 children that the depth-2 search of L_a (R_b), inside it,
    # left (monotone optima), some decided by them alone (the next test); its deepening's depth-1
    # sweep from the leaf costs of L_a's (R_b's) (on every sweep here). Every depth-1 and
    # depth-2 subproblem the search stored, not only the root, against the enumeration
    # (HiGHS leaf costs, no pruning): a solved one's cost, a bounded one's lower bound; the
    # Python recursion's tree.
    tp = _depth_three_problem(seed)
    n = tp.n_samples
    with _seeds_on_small_sweeps():
        cost, leaves, _, search = _search_tree(tp, 3, solve_depth_one=True)
    python = _search_tree(tp, 3, compiled=False, solve_depth_one=True)
    assert search.n_seeded_two > 5 and search.n_deep_seeded > 5
    assert python[1] == leaves and python[0] == pytest.approx(cost, rel=1e-9, abs=1e-12)
    leaf_cost = _leaf_costs(tp)
    mask = np.ones(n, dtype=bool)
    assert cost == pytest.approx(_enumerate(tp.X, leaf_cost, mask, 3, tp.split_penalty), rel=1e-7, abs=1e-9)
    checked = 0
    for (key, depth), sub in search.memo_items():
        if depth not in (1, 2):
            continue
        sub_mask = np.unpackbits(np.frombuffer(key, dtype=np.uint8))[:n].astype(bool)
        optimum = _enumerate(tp.X, leaf_cost, sub_mask, depth, tp.split_penalty)
        if sub.cost is not None:
            assert sub.cost == pytest.approx(optimum, rel=1e-7, abs=1e-9)
        else:
            assert sub.lb <= optimum + 1e-7 * abs(optimum) + 1e-9
        checked += 1
    assert checked > 50


@pytest.mark.parametrize("seed", range(2))
def test_depth_two_seeds_cost_fewer_leaf_lps_and_keep_the_tree(seed):
    X, y = _data(seed)
    tp = tree_problem(X, y, basis="linear", max_depth=3, split_penalty=2e-4, coef_penalty=2e-4)
    seeded = _search_tree(tp, 3, solve_depth_one=True)
    plain = _search_tree(tp, 3, solve_depth_one=True, seeds=False)  # 59 candidates: no depth-1 seeds
    assert seeded[3].n_seed_decided > 0 and plain[3].n_seeded_two == 0
    assert seeded[1] == plain[1] and seeded[0] == pytest.approx(plain[0], rel=1e-9)
    assert seeded[2] < 0.9 * plain[2]


def test_larger_models_get_fewer_leaf_lps_per_compiled_call(monkeypatch):
    # The budget is also one of samples times basis functions (KERNEL_WORK_BUDGET), so that a
    # search on the exact search's 10^4 x 7 model stops within about a second of its deadline.
    X, y = _data(6, n=60)
    tp = tree_problem(X, y, basis="linear", max_depth=3, split_penalty=2e-4, coef_penalty=2e-4)
    work = 60 * tp.leaf_problem().Phi.shape[1]
    monkeypatch.setattr(_search, "KERNEL_WORK_BUDGET", 7 * work + work // 2)
    clock = _CountingDeadline()
    search = Search(tp.X, tp.leaf_problem(), tp.split_penalty, deadline=clock, solve_depth_one=True)
    clock.leaves = search.leaves
    assert search.kernel_lp_budget() == 7
    assert Search(tp.X, tp.leaf_problem(), tp.split_penalty).kernel_lp_budget() == -1  # no deadline
    search.solve(np.ones(60, dtype=bool), 3, np.inf, is_root=True)
    gaps = np.diff([0] + clock.readings + [search.leaves.n_solves])
    assert search.n_depth_two > 0 and gaps.max() <= 7
    # the 10^4 x 6 cell's model (affine leaves: 7 functions) against the defaults
    monkeypatch.undo()
    assert _search.KERNEL_WORK_BUDGET // (10_000 * 7) == 146 < _search.KERNEL_LP_BUDGET


class _FixedDeadline(Deadline):
    """A deadline with a set number of seconds left."""

    def __init__(self, left):
        super().__init__(3600.0)
        self.left = left

    def remaining(self):
        return self.left


def test_compiled_calls_near_the_deadline_get_the_leaf_lps_its_time_left_buys():
    # A 60 s search on 10^4 samples overran its limit by up to 2.7 s: 146 LPs of 5-15 ms per
    # compiled call. Once calls are timed, a call gets at most KERNEL_CALL_SHARE of the time
    # left at the measured price per LP.
    X, y = _data(6, n=60)
    tp = tree_problem(X, y, basis="linear", max_depth=3, split_penalty=2e-4, coef_penalty=2e-4)
    search = Search(tp.X, tp.leaf_problem(), tp.split_penalty, deadline=_FixedDeadline(2.0),
                    solve_depth_one=True)
    assert search.kernel_lp_budget() == _search.KERNEL_LP_BUDGET  # nothing timed yet
    search.solve(np.ones(60, dtype=bool), 3, np.inf, is_root=True)
    assert 0 < search._kernel_lps <= search.leaves.n_solves and search._kernel_seconds > 0
    search._kernel_seconds, search._kernel_lps = 1.0, 100  # 10 ms per LP
    assert search.kernel_lp_budget() == int(_search.KERNEL_CALL_SHARE * 2.0 / 0.01) == 50
    search.deadline.left = 0.01
    assert search.kernel_lp_budget() == 1  # never 0: a call always makes progress
    search.deadline.left = 1000.0
    assert search.kernel_lp_budget() == _search.KERNEL_LP_BUDGET  # far away: the budget


@pytest.mark.parametrize("seed", range(4))
def test_depth_two_subproblems_searched_in_full_are_their_optima(seed):
    # solve_depth_two: every depth-2 subproblem below a depth-3 root is searched to its
    # optimum whatever its caller's bound (the root's gap bound lambda_c + T(L_a, 2) +
    # T(R_b, 2) is then made of optima). Every stored depth-2 entry but the root set's is
    # solved, at the enumeration's optimum (HiGHS leaf costs, no pruning); without the
    # option some are only bounded (so the check has something to tell apart); the same
    # tree either way, and the Python recursion's.
    tp = _depth_three_problem(seed)
    n = tp.n_samples
    cost, leaves, _, search = _search_tree(tp, 3, solve_depth_one=True, solve_depth_two=True)
    bounded = _search_tree(tp, 3, solve_depth_one=True)
    python = _search_tree(tp, 3, compiled=False, solve_depth_one=True, solve_depth_two=True)
    for other in (bounded, python):
        assert other[1] == leaves and other[0] == pytest.approx(cost, rel=1e-9, abs=1e-12)
    leaf_cost = _leaf_costs(tp)
    assert cost == pytest.approx(_enumerate(tp.X, leaf_cost, np.ones(n, dtype=bool), 3, tp.split_penalty),
                                 rel=1e-7, abs=1e-9)

    def depth_two_entries(found):
        for (key, depth), sub in found.memo_items():
            sub_mask = np.unpackbits(np.frombuffer(key, dtype=np.uint8))[:n].astype(bool)
            if depth == 2 and not sub_mask.all():
                yield sub_mask, sub

    assert any(sub.cost is None for _, sub in depth_two_entries(bounded[3]))
    checked = 0
    for sub_mask, sub in depth_two_entries(search):
        assert sub.cost is not None
        assert sub.cost == pytest.approx(_enumerate(tp.X, leaf_cost, sub_mask, 2, tp.split_penalty),
                                         rel=1e-7, abs=1e-9)
        checked += 1
    assert checked > 10

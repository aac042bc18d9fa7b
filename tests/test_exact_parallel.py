"""Issue 15, "both cores": the exact search's root splits in worker processes (solvers/_parallel.py).

``parallel_min_work=0`` forces the processes on problems the size rule keeps
serial, so that small, fast problems check the mechanism: the same optimum
as the brute-force reference, the same tree as one process (also on exact
ties, whatever order the pieces finish in), the deadline, the bound after a
time-out, the summed counts, and failing workers.
"""

import itertools
import multiprocessing
import os
import time

import numpy as np
import pytest
from brute_force import best_tree_cost, tree_problem
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sktree_symbolic import SymbolicTreeRegressor
from sktree_symbolic._leaf import LeafProblem
from sktree_symbolic._problem import Deadline
from sktree_symbolic._tree import Leaf, count_splits, leaves_of
from sktree_symbolic.basis import make_basis
from sktree_symbolic.solvers import _parallel, _search, exact
from sktree_symbolic.solvers._parallel import RootSweep, SharedCosts
from sktree_symbolic.solvers._search import Frame, Search, bisection_order


def _shape(node):
    """A tree as nested tuples: split features and thresholds, leaf samples."""
    if isinstance(node, Leaf):
        return tuple(np.sort(node.samples))
    return node.feature, node.threshold, _shape(node.left), _shape(node.right)


def _solve(problem, n_jobs, **kw):
    return exact.solve(problem, n_jobs=n_jobs, parallel_min_work=0, **kw)


@st.composite
def small_problems(draw):
    """Few samples, few levels per feature (ties are common), 1 to 3 features."""
    n = draw(st.integers(6, 10))
    p = draw(st.integers(1, 3))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    levels = draw(st.integers(2, 6))
    X = rng.integers(0, levels, size=(n, p)) / levels + 0.1
    y = np.where(X[:, 0] > 0.5, 2.0 - X[:, 0], X[:, 0] ** 2) + 0.3 * rng.normal(size=n)
    return dict(X=X, y=y, max_depth=draw(st.integers(1, 2)),
                split_penalty=draw(st.sampled_from([0.0, 1e-3, 0.05])),
                coef_penalty=draw(st.sampled_from([0.0, 1e-3])), n_jobs=draw(st.integers(2, 3)))


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(small_problems())
def test_parallel_matches_brute_force_and_the_serial_tree(case):
    X, y = case["X"], case["y"]
    kw = dict(max_depth=case["max_depth"], split_penalty=case["split_penalty"],
              coef_penalty=case["coef_penalty"], coef_bound=10.0)
    serial_root, serial = exact.solve(tree_problem(X, y, **kw), n_jobs=1)
    problem = tree_problem(X, y, **kw)
    root, report = _solve(problem, case["n_jobs"])
    Phi = np.asarray(make_basis("linear").fit(X).transform(X))
    ref = best_tree_cost(X, Phi, y, np.ones(len(y)), case["max_depth"], case["split_penalty"],
                         case["coef_penalty"], (-10.0, 10.0))
    assert report.is_optimal
    assert problem.scaling.objective_to_user(report.objective) == pytest.approx(ref, abs=1e-7)
    assert report.bound == pytest.approx(report.objective, abs=1e-12)
    assert _shape(root) == _shape(serial_root)
    assert report.objective == pytest.approx(serial.objective, rel=1e-9, abs=1e-12)
    assert 1 <= report.stats["jobs"] <= case["n_jobs"]
    assert not _exact_workers()  # every worker was joined


def _exact_workers():
    """The exact search's worker processes still alive (other tests leave joblib's loky pool)."""
    return [p for p in multiprocessing.active_children() if p.name.startswith("sktree-exact-worker")]


def _tied_problem(depth):
    """Feature 1 duplicates feature 0: every split on one has a twin of exactly the same cost."""
    rng = np.random.default_rng(4)
    x = rng.uniform(0, 1, 40)
    X = np.column_stack([x, x, rng.uniform(0, 1, 40)])
    y = np.where(x < 0.45, 1.0 - x, 2.0 * x) + 0.05 * rng.normal(size=40)
    return tree_problem(X, y, max_depth=depth, split_penalty=1e-3, coef_penalty=1e-3)


def _search_with(problem, depth, sweep=None):
    search = Search(problem.X, problem.leaf_problem(), problem.split_penalty)
    search.root_sweep = sweep
    entry = search.solve(np.ones(problem.n_samples, dtype=bool), depth, is_root=True)
    return entry


@pytest.mark.parametrize("depth", [1, 2])
def test_exact_ties_resolve_as_in_one_process_whatever_order_the_pieces_run_in(depth):
    problem = _tied_problem(depth)
    serial = _search_with(problem, depth)
    assert serial.tree[0] == 0  # the tie goes to the first feature
    # Pieces 0, 1 are feature 0's two runs, 2, 3 its twin's, 4, 5 feature 2's
    # (3 features, 2 jobs). Run in one process with the twin's pieces first,
    # those publish their costs before feature 0 is searched: feature 0 must
    # still find its equal tree, and the merge prefer it.
    search = Search(problem.X, problem.leaf_problem(), problem.split_penalty)
    pieces, _ = RootSweep(2, depth).plan(search, np.ones(problem.n_samples, dtype=bool))
    assert [spans[0][0] for spans in pieces] == [0, 0, 1, 1, 2, 2]
    for order in ([0, 1, 2, 3, 4, 5], [5, 4, 3, 2, 1, 0], [2, 3, 4, 5, 0, 1]):
        entry = _search_with(problem, depth, RootSweep(2, depth, min_work=0, order=order))
        assert entry.tree == serial.tree, order
        assert entry.cost == pytest.approx(serial.cost, rel=1e-12)
    # And in processes, through exact.solve.
    root_1, _ = exact.solve(_tied_problem(depth), n_jobs=1)
    for n_jobs in (2, 3):
        root, report = _solve(_tied_problem(depth), n_jobs)
        assert report.stats["jobs"] == n_jobs
        assert _shape(root) == _shape(root_1)


def test_one_feature_is_cut_into_runs_of_its_thresholds():
    rng = np.random.default_rng(7)
    X = rng.uniform(0, 1, (50, 1))
    y = np.abs(X[:, 0] - 0.37) + 0.05 * rng.normal(size=50)
    problem = tree_problem(X, y, max_depth=2)
    search = Search(problem.X, problem.leaf_problem(), problem.split_penalty)
    pieces, total = RootSweep(3, 2).plan(search, np.ones(50, dtype=bool))
    assert total == 49 and [p[0][1:] for p in pieces] == [(0, 16), (16, 33), (33, 49)]
    serial_root, serial = exact.solve(tree_problem(X, y, max_depth=2), n_jobs=1)
    root, report = _solve(tree_problem(X, y, max_depth=2), 3)
    assert report.stats["jobs"] == 3
    assert _shape(root) == _shape(serial_root)
    assert report.objective == pytest.approx(serial.objective, rel=1e-9)


def test_a_span_offers_only_its_positions_of_the_bisection_order():
    order = bisection_order(9)
    assert sorted(order) == list(range(9)) and list(order[:4]) == [0, 8, 4, 2]
    rng = np.random.default_rng(2)
    X = rng.uniform(0, 1, (10, 1))
    y = rng.normal(size=10)
    problem = tree_problem(X, y, max_depth=1, split_penalty=0.0, coef_penalty=0.0)
    search = Search(problem.X, problem.leaf_problem(), 0.0)
    mask = np.ones(10, dtype=bool)
    _, thresholds, _ = search.candidates(mask, 0)

    class Every(Frame):  # takes nothing, so nothing is pruned: records what is offered
        def __init__(self):
            super().__init__(search, np.inf, np.inf, False)
            self.offered = []

        def take(self, cost, tree):
            self.offered.append(int(np.searchsorted(thresholds, tree[1])))

    for lo, hi in [(0, 9), (0, 1), (3, 7), (8, 9)]:
        frame = Every()
        search.sweep(mask, 0, 1, frame, span=(lo, hi))
        assert frame.offered == list(order[lo:hi]), (lo, hi)


def test_the_leaf_lps_are_summed_over_the_workers(monkeypatch):
    # Every leaf LP of every process, counted by the LP itself in shared memory.
    calls = multiprocessing.get_context("fork").Value("i", 0)
    solve = LeafProblem.solve

    def counted(self, samples):
        with calls.get_lock():
            calls.value += 1
        return solve(self, samples)

    monkeypatch.setattr(LeafProblem, "solve", counted)
    # Every LP through LeafProblem.solve: the leaf cache's compiled path and the compiled
    # depth-1 sweeps solve theirs without it.
    monkeypatch.setattr(LeafProblem, "solve_cost", lambda self, mask: counted(self, mask)[0])
    problem = _tied_problem(2)
    _, report = _solve(problem, 2, compiled=False)
    assert report.stats["jobs"] == 2
    assert report.stats["leaf_solves"] == calls.value
    assert report.stats["subproblems"] > 0 and report.stats["cache_hits"] > 0


def test_the_verbose_log_ends_with_the_summed_counts(capsys, monkeypatch):
    X = _tied_problem(2).X
    rng = np.random.default_rng(4)
    y = np.sin(5 * X[:, 0]) + X[:, 2] + 0.05 * rng.normal(size=X.shape[0])
    model = SymbolicTreeRegressor(max_depth=2, method="exact", basis="linear", n_jobs=2,
                                  split_penalty=1e-3, verbose=True)
    # The estimator's path, with the size rule forced (the problem is small).
    monkeypatch.setitem(exact.solve.__kwdefaults__, "parallel_min_work", 0)
    model.fit(X, y)
    lines = capsys.readouterr().out.strip().splitlines()
    assert "exact search: the root's last sweep: 6 pieces in 2 processes" in lines
    last = lines[-1].split()
    assert model.solver_stats_["jobs"] == 2
    assert int(last[1]) == model.solver_stats_["leaf_solves"]
    assert int(last[2]) == model.solver_stats_["cache_hits"]
    assert last[-1] == "optimal"


def test_small_problems_stay_serial_and_n_jobs_minus_one_is_all_cores():
    problem = _tied_problem(2)
    _, report = exact.solve(problem, n_jobs=2)  # the default size rule
    assert report.stats["jobs"] == 1
    cores = os.cpu_count()
    problem = tree_problem(_tied_problem(1).X, np.arange(40.0), max_depth=1, n_jobs=-1)
    _, report = exact.solve(problem, parallel_min_work=0)
    assert report.stats["jobs"] == min(cores, 6)
    _, report = exact.solve(_tied_problem(1), n_jobs=-1, parallel_min_work=0)
    assert report.stats["jobs"] == min(cores, 6)
    with pytest.raises(ValueError, match="n_jobs == 0"):
        exact.solve(_tied_problem(1), n_jobs=0)


def _larger_problem(time_limit=None):
    rng = np.random.default_rng(5)
    X = rng.uniform(0, 1, (80, 2))
    y = np.clip(4 * (X[:, 0] - 0.5) + np.sin(6 * X[:, 1]), -1, 1) + 0.02 * rng.normal(size=80)
    return tree_problem(X, y, max_depth=3, split_penalty=2e-4, coef_penalty=2e-4,
                        coef_bound=100.0, time_limit=time_limit)


def _check_stopped_tree(problem, root, report, full):
    """The best tree found by any worker, at its cost; a bound below the optimum."""
    lp = problem.leaf_problem()
    cost = problem.split_penalty * count_splits(root) + sum(
        lp.solve(leaf.samples)[0] for leaf in leaves_of(root))
    assert report.objective == pytest.approx(cost, rel=1e-6, abs=1e-8)
    assert report.objective >= full.objective - 1e-9
    assert 0.0 < report.bound <= full.objective + 1e-9


def test_a_deadline_in_the_parallel_sweep_stops_it_with_a_valid_bound(monkeypatch):
    # Deterministic: in every process (the forked workers inherit the patch) the
    # deadline passes after a fixed number of the sweep's leaf LPs, a sixth of the whole
    # search's, so the two processes stop about a third of the way into the sweep.
    _, full = exact.solve(_larger_problem(), n_jobs=1)
    assert full.is_optimal
    budget = full.stats["leaf_solves"] // 6
    work = _parallel._Run.work

    def stopping(run, indices):
        search = run.search
        stop_at = search.leaves.n_solves + budget
        search.deadline.expired = lambda: search.leaves.n_solves >= stop_at
        return work(run, indices)

    monkeypatch.setattr(_parallel._Run, "work", stopping)
    problem = _larger_problem()
    root, report = _solve(problem, 2)
    assert report.stats["jobs"] == 2  # stopped in the parallel sweep
    assert not _exact_workers()
    assert report.time_limit_reached and not report.is_optimal
    _check_stopped_tree(problem, root, report, full)


@pytest.mark.slow
def test_a_time_limited_parallel_fit_returns_by_its_wall_clock_deadline():
    # The same on the wall clock: a deadline a third of the way into the parallel sweep
    # (the serial part before it, iterative deepening, is the wall time less the
    # sweep's, measured without a limit). On a loaded machine the deadline may come
    # before the sweep or the search may end first, so only what holds either way is
    # asserted, with a generous margin for the workers' exit (slow: it waits on them).
    _, full = exact.solve(_larger_problem(), n_jobs=1)
    _, both = _solve(_larger_problem(), 2)
    sweep = max(both.stats["sweep_cpu"])
    limit = both.solve_time - sweep + sweep / 3
    problem = _larger_problem(limit)
    t0 = time.perf_counter()
    root, report = _solve(problem, 2)
    assert time.perf_counter() - t0 <= limit + 5.0
    assert not _exact_workers()
    if report.time_limit_reached:
        _check_stopped_tree(problem, root, report, full)
    else:
        assert report.objective == pytest.approx(full.objective, rel=1e-9, abs=1e-12)


def test_the_bound_after_a_time_out_in_the_sweep_combines_the_pieces(monkeypatch):
    # Deterministic: the deadline passes after a fixed number of leaf LPs of
    # the sweep, in one process (pieces in order).
    problem = _larger_problem()
    _, full = exact.solve(_larger_problem(), n_jobs=1)
    search = Search(problem.X, problem.leaf_problem(), problem.split_penalty,
                    deadline=Deadline(None))
    sweep = RootSweep(2, 3, min_work=0, order=[0, 1, 2, 3])
    search.root_sweep = sweep
    original = sweep.sweep

    def timed(search_, mask, depth, frame):
        budget = search_.leaves.n_solves + 1500
        search_.deadline.expired = lambda: search_.leaves.n_solves >= budget
        return original(search_, mask, depth, frame)

    monkeypatch.setattr(sweep, "sweep", timed)
    mask = np.ones(problem.n_samples, dtype=bool)
    with pytest.raises(_search.SearchTimeout):
        search.solve(mask, 3, is_root=True)
    assert sweep.lower_bound is not None
    assert 0.0 < sweep.lower_bound <= full.objective + 1e-12
    assert search.root_best[0] >= full.objective - 1e-12


def _fail_in_workers(monkeypatch, how):
    parent = os.getpid()
    sweep = Search.sweep

    def failing(self, *args, **kwargs):
        if os.getpid() != parent:
            if how == "raise":
                raise ValueError("injected failure")
            os._exit(7)
        return sweep(self, *args, **kwargs)

    monkeypatch.setattr(Search, "sweep", failing)


def test_a_failing_parent_terminates_its_workers(monkeypatch):
    parent = os.getpid()
    sweep = Search.sweep

    def failing(self, mask, feature, depth, frame, span=None):
        if span is not None:
            if os.getpid() == parent:
                raise KeyboardInterrupt  # e.g. Ctrl-C while the workers run
            time.sleep(60)  # a worker that would run long
        return sweep(self, mask, feature, depth, frame, span)

    monkeypatch.setattr(Search, "sweep", failing)
    t0 = time.perf_counter()
    with pytest.raises(KeyboardInterrupt):
        _solve(_tied_problem(2), 2)
    assert time.perf_counter() - t0 < 20  # terminated, not waited for
    assert not _exact_workers()


@pytest.mark.parametrize("how, message", [
    ("raise", r"(?s)worker 1 of the exact search failed:\n.*ValueError: injected failure"),
    ("exit", r"worker 1 of the exact search \(process \d+\) ended with exit code 7 without"),
])
def test_a_failing_worker_is_an_error_not_a_hang(monkeypatch, how, message):
    _fail_in_workers(monkeypatch, how)
    t0 = time.perf_counter()
    with pytest.raises(RuntimeError, match=message) as info:
        _solve(_tied_problem(2), 2)
    assert time.perf_counter() - t0 < 30
    assert not _exact_workers()
    assert info.type is RuntimeError


def test_shared_costs_are_seen_by_the_other_workers_only():
    costs = SharedCosts(2, 3)
    keys = [bytes([i, 7, 200]) for i in range(50)]
    for i, key in enumerate(keys):
        costs.put(key, float(i))
    assert costs.get(keys[3]) is None  # its own table: already in its own cache
    costs.own = 1
    assert [costs.get(key) for key in keys] == [float(i) for i in range(50)]
    assert costs.get(b"abc") is None
    # Written in a forked worker, read in the parent.
    ctx = multiprocessing.get_context("fork")
    costs.own = 0

    def write():
        costs.own = 1
        costs.put(b"xyz", 2.5)

    worker = ctx.Process(target=write)
    worker.start()
    worker.join()
    assert worker.exitcode == 0 and costs.get(b"xyz") == 2.5
    # A table half full takes no more sets.
    small = SharedCosts(2, 3)
    small.slots, small.count = 4, 2
    small.put(b"new", 1.0)
    small.own = 1
    assert small.get(b"new") is None


def test_where_processes_cannot_be_forked_the_search_stays_serial(monkeypatch):
    monkeypatch.setattr(_parallel, "can_fork", lambda: False)
    root_1, one = exact.solve(_tied_problem(2), n_jobs=1)
    root, report = _solve(_tied_problem(2), 2)
    assert report.stats["jobs"] == 1 and _shape(root) == _shape(root_1)
    assert report.stats["leaf_solves"] == one.stats["leaf_solves"]


def test_without_shared_costs_the_same_tree(monkeypatch):
    monkeypatch.setattr(SharedCosts, "for_machine", classmethod(lambda cls, n, k: None))
    root_1, _ = exact.solve(_tied_problem(2), n_jobs=1)
    root, report = _solve(_tied_problem(2), 2)
    assert report.stats["jobs"] == 2 and _shape(root) == _shape(root_1)


def test_a_start_tree_is_kept_when_optimal_and_beaten_when_not():
    optimum, report = exact.solve(_tied_problem(2), n_jobs=1)
    one, _ = exact.solve(_tied_problem(1), n_jobs=1)
    beaten, rep_b = _solve(_tied_problem(2), 2, start=one)
    assert rep_b.stats["jobs"] == 2 and rep_b.is_optimal
    assert _shape(beaten) == _shape(optimum)
    kept, rep_k = _solve(_tied_problem(2), 2, start=optimum)
    assert rep_k.stats["jobs"] == 2 and rep_k.is_optimal
    assert rep_k.objective == pytest.approx(report.objective, rel=1e-12)
    assert rep_k.bound <= rep_k.objective and _shape(kept) == _shape(optimum)


def test_near_zero_ties_resolve_as_in_one_process_whatever_order_the_pieces_run_in():
    # Six samples, four basis functions per leaf: most depth-1 splits fit both leaves exactly,
    # so their costs are rounding residues of 1e-16 that depend on the LP path. A piece must
    # not prune an earlier piece's tie because a later piece published a smaller residue
    # first (SHARED_ABS_SLACK; 474 of the 720 orders below returned another split without it).
    X = np.array([[0.93333333, 0.6, 0.1], [0.1, 0.1, 0.93333333], [0.76666667, 0.93333333, 0.1],
                  [0.26666667, 0.6, 0.26666667], [0.26666667, 0.43333333, 0.6],
                  [0.26666667, 0.26666667, 0.6]])
    y = np.array([1.86112886, -0.3108707, 1.14364978, 0.36901667, -0.00809067, 0.47853727])

    def problem():
        return tree_problem(X, y, max_depth=1, split_penalty=0.0, coef_penalty=0.0, coef_bound=10.0)

    serial = _search_with(problem(), 1)
    assert serial.cost < 1e-12 and serial.tree[:2] == (0, pytest.approx(0.5))
    search = Search(problem().X, problem().leaf_problem(), 0.0)
    pieces, _ = RootSweep(2, 1).plan(search, np.ones(6, dtype=bool))
    assert len(pieces) == 6
    for order in list(itertools.permutations(range(6)))[::5]:
        entry = _search_with(problem(), 1, RootSweep(2, 1, min_work=0, order=list(order)))
        assert entry.tree[:2] == serial.tree[:2], order

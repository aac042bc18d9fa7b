"""Greedy's candidate splits scored by several threads (``threads``, issue 16 item 5).

Each thread scores a fixed run of a node's candidates with its own HiGHS
model; the choice is replayed in the one-thread order afterwards, so the tree
is the one-thread tree, whatever the threads' timing.
"""

import threading

import numpy as np
import pytest
from brute_force import tree_problem

from sktree_symbolic import SymbolicTreeRegressor
from sktree_symbolic._tree import Split, leaves_of
from sktree_symbolic.solvers import greedy
from sktree_symbolic.testing import PastTheDeadline


def _structure(node):
    """Features, thresholds and leaf sample sets of a solver tree, comparable with ==."""
    if not hasattr(node, "left"):
        return ("leaf", tuple(np.sort(node.samples)))
    return (node.feature, round(float(node.threshold), 12), _structure(node.left), _structure(node.right))


def _data(n=400, seed=0):
    rng = np.random.default_rng(seed)
    X = rng.uniform(0, 1, (n, 4))
    y = (np.where(X[:, 2] > 0.6, 2 * X[:, 0], -X[:, 1]) + np.sin(4 * X[:, 3])
         + 0.05 * rng.normal(size=n))
    return X, y


@pytest.mark.parametrize("n_threads", [2, 3])
def test_threads_give_the_one_thread_tree(n_threads):
    X, y = _data()
    one_root, one = greedy.solve(tree_problem(X, y, max_depth=3, max_thresholds=16))
    root, report = greedy.solve(tree_problem(X, y, max_depth=3, max_thresholds=16, n_jobs=n_threads))
    assert _structure(root) == _structure(one_root)
    assert report.objective == pytest.approx(one.objective, rel=1e-9)
    assert report.stats["threads"] == n_threads and one.stats["threads"] == 1


def test_every_thread_solves_leaf_lps(monkeypatch):
    seen = set()
    original = greedy._score

    def spy(leaves, *args):
        seen.add(threading.get_ident())
        return original(leaves, *args)

    monkeypatch.setattr(greedy, "_score", spy)
    X, y = _data()
    greedy.solve(tree_problem(X, y, max_depth=2, max_thresholds=16, n_jobs=2))
    assert len(seen) == 2


def test_a_tie_across_threads_keeps_the_first_feature():
    # Features 0 and 2 are the same column: every split on 2 ties one on 0.
    # With two threads feature 0 is scored by the first, feature 2 by the
    # second; the replayed choice must still take feature 0 (a plain minimum
    # over the threads' results may take either).
    X, y = _data(seed=1)
    X = np.column_stack([X[:, 2], X[:, 1], X[:, 2]])
    for n_threads in (1, 2):
        root, _ = greedy.solve(tree_problem(X, y, max_depth=1, max_thresholds=8,
                                            n_jobs=n_threads))
        assert root.feature == 0, n_threads


def test_pieces_cover_every_candidate_once_in_order():
    found = [(f, None, None, None, np.arange(m)) for f, m in ((0, 5), (1, 0), (3, 7))]
    for n_pieces in (1, 2, 3, 12, 50):
        pieces = greedy._pieces(found, n_pieces)
        assert len(pieces) == min(n_pieces, 12)
        flat = [(index, int(j)) for piece in pieces for index, js in piece for j in js]
        assert flat == [(0, j) for j in range(5)] + [(2, j) for j in range(7)]
        sizes = [sum(len(js) for _, js in piece) for piece in pieces]
        assert max(sizes) - min(sizes) <= 1


def test_an_error_in_a_worker_thread_reaches_the_caller(monkeypatch):
    # the second thread's run of the root's candidates fails
    X, y = _data(n=200)
    problem = tree_problem(X, y, max_depth=2, max_thresholds=8, n_jobs=2)
    calls = {"n": 0}
    original = greedy._score

    def failing(leaves, *args):
        calls["n"] += 1
        if threading.current_thread() is not threading.main_thread():
            raise RuntimeError("worker failed")
        return original(leaves, *args)

    monkeypatch.setattr(greedy, "_score", failing)
    with pytest.raises(RuntimeError, match="worker failed"):
        greedy.solve(problem)
    assert calls["n"] >= 2


def test_a_deadline_stops_every_thread():
    X, y = _data(n=3000, seed=2)
    problem = tree_problem(X, y, basis="polynomial", max_depth=3, max_thresholds=32, n_jobs=2,
                           time_limit=0.3)
    with PastTheDeadline(0.3) as clock:
        root, report = greedy.solve(problem)
    assert report.time_limit_reached and report.status == "time_limit"
    assert clock.work_after < 1.0, clock  # work, not wall: a loaded machine does not decide
    samples = np.sort(np.concatenate([leaf.samples for leaf in leaves_of(root)]))
    np.testing.assert_array_equal(samples, np.arange(3000))


def test_estimator_threads_reach_greedy():
    X, y = _data(n=300)
    one = SymbolicTreeRegressor(max_depth=2, method="greedy").fit(X, y)
    two = SymbolicTreeRegressor(max_depth=2, method="greedy", n_jobs=2).fit(X, y)
    np.testing.assert_array_equal(one.predict(X), two.predict(X))
    assert two.solver_stats_["threads"] == 2


def test_n_jobs_follows_joblib_and_refuses_zero():
    import os

    X, y = _data(n=120)
    model = SymbolicTreeRegressor(max_depth=1, method="greedy", n_jobs=-1).fit(X, y)
    assert model.solver_stats_["threads"] == os.cpu_count()
    with pytest.raises(ValueError, match="The 'n_jobs' parameter of SymbolicTreeRegressor must be"):
        SymbolicTreeRegressor(max_depth=1, method="greedy", n_jobs=0).fit(X, y)


def test_the_nodes_of_a_level_are_split_in_parallel(monkeypatch):
    seen = []
    original = greedy._split_alone

    def spy(search, leaf, *args):
        seen.append((frozenset(leaf.samples.tolist()), threading.get_ident()))
        return original(search, leaf, *args)

    monkeypatch.setattr(greedy, "_split_alone", spy)
    X, y = _data()
    root, report = greedy.solve(tree_problem(X, y, max_depth=3, max_thresholds=16, n_jobs=2))
    depth_of = {}

    def visit(node, depth):  # every node offered a split is a node of the returned tree
        depth_of[frozenset(node.samples.tolist())] = depth
        if isinstance(node, Split):
            visit(node.left, depth + 1)
            visit(node.right, depth + 1)

    visit(root, 0)
    levels = {depth_of[samples] for samples, _ in seen}
    assert levels == {1, 2}  # the root level (one node) shares its candidates instead
    assert len({ident for _, ident in seen}) == 2
    one_root, _ = greedy.solve(tree_problem(X, y, max_depth=3, max_thresholds=16))
    assert _structure(root) == _structure(one_root)


@pytest.mark.parametrize("depth", [1, 2])
def test_an_interrupt_stops_the_other_threads_at_their_next_lp(monkeypatch, depth):
    # Ctrl-C (or any error) in one thread must not wait for the other threads to finish
    # their runs of leaf LPs: they stop at their next LP, and the error is raised.
    from sktree_symbolic._leaf import LeafProblem

    X, y = _data(n=6000, seed=8)
    problem = tree_problem(X, y, basis="polynomial", max_depth=depth, max_thresholds=32, n_jobs=2,
                           screen_splits=None)
    solved_after = []
    interrupted = threading.Event()
    cancelled = threading.Event()  # set once the fit has cancelled its other threads
    original_solve = LeafProblem.solve
    original_cancel = greedy._Threads._cancel

    def solve(self, samples):
        # counted from the cancel on, not from the interrupt: how long the interrupted
        # thread takes to reach the cancel depends on the machine's load
        if cancelled.is_set():
            solved_after.append(threading.current_thread().name)
        return original_solve(self, samples)

    def cancel(self, futures):
        self.cancelled.set()
        cancelled.set()
        return original_cancel(self, futures)

    # depth 1: the root's candidates, shared by the threads (_score per run); depth 2: the
    # two nodes of level 1, one per thread (_split_alone). The main thread's part is
    # interrupted 0.3 s in; the other thread's must stop.
    name = "_score" if depth == 1 else "_split_alone"
    original = getattr(greedy, name)

    def interrupting(*args, **kwargs):
        if threading.current_thread() is threading.main_thread():
            threading.Timer(0.3, interrupted.set).start()
            interrupted.wait()
            raise KeyboardInterrupt
        return original(*args, **kwargs)

    monkeypatch.setattr(LeafProblem, "solve", solve)
    monkeypatch.setattr(greedy._Threads, "_cancel", cancel)
    monkeypatch.setattr(greedy, name, interrupting)
    with pytest.raises(KeyboardInterrupt):
        greedy.solve(problem)
    # at most the LP each other thread was in when it was cancelled (one per output model)
    assert len(solved_after) <= 1, solved_after

"""Issue 12 item 2: every stage of the exact and greedy fits obeys the one deadline.

A search returns by ``problem.deadline`` (plus at most a leaf LP and the
build of the returned tree) with the best tree it has, never raising. The
margins below (0.5 s of work after the deadline, tests/_clock.py) are far
below what the code once overshot by on the same problems: the exact
search's greedy "grace period" (1.5 s for a 0.4 s limit) and greedy's exact
completion running on cached LPs (2.0 s for 0.5 s).
"""

import numpy as np
import pytest
from _clock import PastTheDeadline
from brute_force import tree_problem

from sktree_symbolic._tree import Leaf, count_splits, leaves_of
from sktree_symbolic.solvers import exact, greedy, run

MARGIN = 0.5


def _check_tree(problem, root, report):
    """The tree partitions the samples and its cost is the reported objective.

    (Up to the leaf LP's tolerances: a warm-started HiGHS solve and a fresh
    one can differ by about 1e-8 in these units.)
    """
    samples = np.sort(np.concatenate([leaf.samples for leaf in leaves_of(root)]))
    np.testing.assert_array_equal(samples, np.arange(problem.n_samples))
    lp = problem.leaf_problem()
    cost = (problem.split_penalty * count_splits(root)
            + sum(lp.solve(leaf.samples)[0] for leaf in leaves_of(root)))
    assert report.objective == pytest.approx(cost, rel=1e-6, abs=1e-8)
    assert report.bound is None or report.bound <= report.objective + 1e-12


def test_exact_returns_by_the_deadline_on_many_samples():
    rng = np.random.default_rng(3)
    X = rng.uniform(0, 1, (1500, 3))
    y = np.abs(X[:, 0] - 0.3) * np.cos(3 * X[:, 1]) + X[:, 2] ** 2 + 0.05 * rng.normal(size=1500)
    problem = tree_problem(X, y, basis="polynomial", max_depth=3, time_limit=0.4)
    with PastTheDeadline(0.4) as clock:
        root, report = exact.solve(problem)
    assert clock.work_after <= MARGIN, clock
    assert report.time_limit_reached and report.status == "time_limit" and not report.is_optimal
    assert report.solve_time == pytest.approx(clock.wall, abs=1.0)  # generous: a loaded machine
    _check_tree(problem, root, report)
    # At least the root leaf, which is always solved.
    assert report.objective <= problem.leaf_problem().solve(np.arange(1500))[0] + 1e-12


@pytest.mark.parametrize("refine", [None, "exact"])
def test_greedy_and_its_completion_return_by_the_deadline(refine):
    # Few samples and many levels: the completion's LPs are soon all cached,
    # and only a deadline check per subproblem stops it. With 20 samples the
    # completion does not finish in 60 s of CPU (9 samples: 1.7 s, and within the
    # 0.5 s limit on a quiet machine once the depth-2 sweeps were compiled).
    rng = np.random.default_rng(5)
    X = rng.uniform(0, 1, (20, 8))
    y = np.sin(7 * X[:, 0]) + 0.3 * rng.normal(size=20)
    problem = tree_problem(X, y, max_depth=10, time_limit=0.5, split_penalty=1e-4,
                           coef_penalty=1e-4, refine=refine, max_thresholds=3)
    with PastTheDeadline(0.5) as clock:
        root, report = greedy.solve(problem)
    assert clock.work_after <= MARGIN, clock
    _check_tree(problem, root, report)
    if refine == "exact":
        assert report.stats["completed"] is False and report.time_limit_reached


@pytest.mark.parametrize("module", [exact, greedy], ids=["exact", "greedy"])
def test_an_expired_deadline_returns_at_least_the_start(module):
    rng = np.random.default_rng(8)
    X = rng.uniform(0, 1, (40, 2))
    y = np.where(X[:, 0] < 0.5, X[:, 1], -X[:, 1]) + 0.05 * rng.normal(size=40)
    start, _ = exact.solve(tree_problem(X, y, max_depth=1))
    problem = tree_problem(X, y, max_depth=4, time_limit=0.0, refine="exact")
    with PastTheDeadline(0.0) as clock:
        root, report = module.solve(problem, start=start)
    assert clock.work_after <= MARGIN, clock
    assert not isinstance(root, Leaf) and report.has_solution
    _check_tree(problem, root, report)
    start_cost = exact.solve(tree_problem(X, y, max_depth=1))[1].objective
    assert report.objective <= start_cost + 1e-12


def test_greedy_keeps_a_better_start_and_says_so():
    rng = np.random.default_rng(9)
    X = rng.uniform(0, 1, (30, 2))
    y = np.abs(X[:, 0] - 0.4) + np.abs(X[:, 1] - 0.6)
    best, ex = exact.solve(tree_problem(X, y, max_depth=2))
    plain, gr = greedy.solve(tree_problem(X, y, max_depth=2, max_thresholds=2))
    assert gr.objective > ex.objective * (1 + 1e-6)  # the thinned greedy tree is worse
    root, report = greedy.solve(tree_problem(X, y, max_depth=2, max_thresholds=2), start=best)
    assert report.stats["start_kept"] and report.objective == pytest.approx(ex.objective, rel=1e-9)
    np.testing.assert_array_equal(root.samples, best.samples)


def test_exact_stopped_early_is_at_least_the_greedy_tree():
    # Depth 7 on 40 samples does not finish in 3 s; the search's own
    # incumbent is then a shallow tree, the greedy fallback a deep one.
    rng = np.random.default_rng(42)
    X = rng.uniform(-1, 1, (40, 2))
    y = np.sign(X[:, 0]) * X[:, 1] ** 2 + 0.2 * rng.normal(size=40)
    kw = dict(max_depth=7, split_penalty=1e-4, coef_penalty=1e-4)
    _, plain = greedy.solve(tree_problem(X, y, **kw))
    problem = tree_problem(X, y, time_limit=3.0, **kw)
    root, report = run(problem, "exact")  # the plan grows the greedy fallback first
    assert report.time_limit_reached
    assert report.objective <= plain.objective * (1 + 1e-9)
    _check_tree(problem, root, report)

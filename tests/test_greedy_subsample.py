"""Greedy's scoring of a dear node on a subsample (solvers/greedy.py, ``_subsample_split``).

The thresholds below are scaled down (``SCORE_SAMPLES``, ``SCORE_MIN_PRICE``) so that a
small problem takes the path that 10^4 samples of 20 features take with the defaults.
"""

import numpy as np
import pytest
from brute_force import tree_problem

from sktree_symbolic._leaf import LeafProblem
from sktree_symbolic._tree import Split
from sktree_symbolic.solvers import greedy

_SOLVE = LeafProblem.solve
_SOLVE_COST = LeafProblem.solve_cost


def _grid_problem(n=400, seed=0, **settings):
    """Features on a grid of 10 values (every subsample of a few dozen samples holds all of them,
    so its candidate thresholds are the node's), a step in x0 and a slope in x1."""
    rng = np.random.RandomState(seed)
    X = rng.randint(0, 10, (n, 2)) / 9.0
    y = np.where(X[:, 0] > 0.6, 1.0, -0.5) + 0.3 * X[:, 1] + 0.01 * rng.standard_normal(n)
    return tree_problem(X, y, max_depth=1, split_penalty=1e-3, coef_penalty=1e-4,
                        coef_bound=100.0, max_thresholds=None, screen_splits=4, **settings)


def _solve_counting(monkeypatch, score_samples):
    """``greedy.solve`` of the grid problem, and the leaf LPs solved on models of all 400 samples."""
    monkeypatch.setattr(greedy, "SCORE_SAMPLES", score_samples)
    monkeypatch.setattr(greedy, "SCORE_MIN_PRICE", 0.0)
    sizes = []

    def counting(self, samples):
        sizes.append(self.Phi.shape[0])
        return _SOLVE(self, samples)

    def counting_cost(self, mask):
        # the leaf cache's compiled path (solve + cost in one call); what it cannot
        # finish goes through solve, counted there
        sizes.append(self.Phi.shape[0])
        with monkeypatch.context() as inner:
            inner.setattr(LeafProblem, "solve", _SOLVE)
            return _SOLVE_COST(self, mask)

    monkeypatch.setattr(LeafProblem, "solve", counting)
    monkeypatch.setattr(LeafProblem, "solve_cost", counting_cost)
    root, report = greedy.solve(_grid_problem())
    return root, report, sizes


def test_a_dear_node_scores_its_splits_on_a_subsample_and_solves_the_chosen_one_on_all(monkeypatch):
    full_root, full_report, full_sizes = _solve_counting(monkeypatch, None)
    root, report, sizes = _solve_counting(monkeypatch, 100)
    assert isinstance(root, Split) and isinstance(full_root, Split)
    # The subsample holds every grid value: its split is the one the full scoring chooses.
    assert (root.feature, root.threshold) == (full_root.feature, full_root.threshold) == (0, 11 / 18)
    assert report.objective == pytest.approx(full_report.objective, rel=1e-12)
    # On the full models only the root leaf and the chosen split's two children are solved;
    # the candidates are scored on a 100-sample model (every 4th sample).
    assert sizes.count(400) == 3 < full_sizes.count(400)
    assert set(sizes) == {400, 100} and set(full_sizes) == {400}
    assert report.stats["leaf_solves"] == len(sizes) and report.stats["thinned"]
    assert not report.is_optimal and report.bound is None  # not every candidate was scored on all


def test_without_screening_or_on_cheap_nodes_every_candidate_is_scored_on_all_samples(monkeypatch):
    monkeypatch.setattr(greedy, "SCORE_SAMPLES", 100)
    problem = _grid_problem()
    search = greedy.Search(problem.X, problem.leaf_problem(), problem.split_penalty)
    mask = np.ones(problem.n_samples, dtype=bool)
    assert greedy._scoring_rows(search, mask, None) is None  # screen_splits=None
    assert greedy._scoring_rows(search, mask, 4) is None  # a cheap node (SCORE_MIN_PRICE)
    monkeypatch.setattr(greedy, "SCORE_MIN_PRICE", 0.0)
    rows = greedy._scoring_rows(search, mask, 4)
    assert np.array_equal(rows, np.arange(0, 400, 4))
    assert greedy._scoring_rows(search, mask & (np.arange(400) < 200), 4) is None  # 200 <= 2 x 100

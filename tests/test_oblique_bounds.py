"""Bounds of the oblique MILP (solvers/_oblique.py's line splits and the bound of the trees of
at most one split; solvers/milp/oblique.py's row (10o)) against independent computations."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.optimize import linprog

from sktree_symbolic._problem import SolverSettings, TreeProblem
from sktree_symbolic.basis import PolynomialBasis
from sktree_symbolic.solvers import milp
from sktree_symbolic.solvers._oblique import line_dichotomies, one_split_bound
from sktree_symbolic.solvers._search import LeafCache
from sktree_symbolic.solvers.milp import oblique


def _problem(X, y, depth, lc=1e-3, lm=1e-3):
    Phi = PolynomialBasis(degree=1).fit_transform(X)
    w = np.full(len(y), 1.0 / len(y))
    return TreeProblem.from_user(X, Phi, y.reshape(len(y), -1), w, np.ones(1), depth, lc, lm, (-50.0, 50.0),
                                 settings=SolverSettings(split_type="oblique", mip_gap=1e-9))


def _key(left):
    return (left if left[0] else ~left).tobytes()


def _separable(X, left):
    """Whether a line has ``left`` strictly on one side and the rest on the other (an LP)."""
    s = np.where(left, 1.0, -1.0)
    res = linprog(np.zeros(3), A_ub=np.hstack([s[:, None] * X, -s[:, None]]), b_ub=-np.ones(len(X)),
                  bounds=[(None, None)] * 3, method="highs")
    return res.status == 0


@pytest.mark.parametrize("seed", range(4))
def test_line_splits_are_the_separable_partitions(seed):
    rng = np.random.default_rng(seed)
    # odd seeds: points of a 3 x 3 integer grid, many on one line
    X = rng.integers(0, 3, (9, 2)).astype(float) if seed % 2 else rng.uniform(-1, 1, (8, 2))
    X = np.unique(X, axis=0)
    got = [_key(left) for left in line_dichotomies(X)]
    assert len(got) == len(set(got))
    brute = set()
    for bits in itertools.product([False, True], repeat=len(X)):
        left = np.array(bits)
        if left.any() and not left.all() and _separable(X, left):
            brute.add(_key(left))
    assert set(got) == brute


@pytest.mark.parametrize("seed", [0, 1])
def test_one_split_bound_is_the_depth_one_optimum_and_a_subset_bounds_it(seed):
    rng = np.random.default_rng(seed)
    X = rng.uniform(-1, 1, (11, 2))
    y = np.where(X @ [0.7, -0.5] >= 0.1, 1.0 - X[:, 0], 0.5 * X[:, 1]) + 0.05 * rng.normal(size=11)
    problem = _problem(X, y, depth=1)
    _, report = milp.solve(problem)  # HiGHS: the depth-1 optimum, proven
    assert report.is_optimal
    leaves = LeafCache(problem.leaf_problem())
    full = one_split_bound(problem, leaves, np.arange(11), [0, 1])
    # the MILP's splits keep split_margin between the sides; the bound's need not (a superset)
    assert full == pytest.approx(report.objective, rel=1e-6)
    assert one_split_bound(problem, leaves, np.arange(0, 11, 2), [0, 1]) <= full + 1e-12


def _slanted(n):
    g = np.linspace(-1, 1, n)
    X = np.array([(u, v) for u in g for v in g])
    drive = X @ [0.9, 0.6] + 0.1
    return X, drive, np.clip(drive, -0.4, 0.5)


def test_fewer_splits_row_keeps_the_optimum(monkeypatch):
    """On a saturated slanted law on a 6 x 6 grid, started from greedy's tree (the law's
    own), the model takes (10o): the start beats every tree of one split; the optimum,
    proven with and without the row, is the law's three-leaf tree (its cost from its pieces)."""
    from sktree_symbolic.solvers import greedy

    X, drive, y = _slanted(6)
    problem = _problem(X, y, depth=2, lc=1e-4, lm=1e-4)
    lp = problem.leaf_problem()
    pieces = [np.flatnonzero(p) for p in (drive >= 0.5, drive <= -0.4, (drive > -0.4) & (drive < 0.5))]
    law = 2 * problem.split_penalty + sum(lp.solve(p)[0] for p in pieces)
    start, _ = greedy.solve(problem)
    assert oblique.build_model(problem, upper_objective=None).rows[-1].n_rows == 0
    original, taken = oblique.fewer_splits_rows, []

    def recorded(model, upper):
        rows = original(model, upper)
        taken.append(rows.n_rows)
        return rows

    monkeypatch.setattr(oblique, "fewer_splits_rows", recorded)
    with_row = milp.solve(problem, start=start)[1]
    monkeypatch.setattr(oblique, "fewer_splits_rows", lambda model, upper: original(model, None))
    without = milp.solve(problem, start=start)[1]
    assert taken and all(n == 1 for n in taken)
    assert with_row.is_optimal and without.is_optimal
    for report in (with_row, without):
        assert report.objective == pytest.approx(law, rel=1e-6)
        # a row that cut off a better tree would show as a bound above the optimum
        assert report.bound <= law * (1 + 1e-6)


def test_no_fewer_splits_row_when_one_split_is_the_optimum(monkeypatch):
    """A law of one kink on a 6 x 6 grid: its two-leaf tree (the start) is the optimum at depth
    2, no better than the bound of the trees of one split, so (10o) would cut it off: the model
    does not take the row, and the MILP proves the law's tree (its cost from its pieces)."""
    from sktree_symbolic.solvers import greedy

    g = np.linspace(-1, 1, 6)
    X = np.array([(u, v) for u in g for v in g])
    drive = X @ [0.8, -0.6] + 0.1
    problem = _problem(X, np.maximum(drive, 0.0), depth=2, lc=1e-4, lm=1e-4)
    lp = problem.leaf_problem()
    law = problem.split_penalty + sum(lp.solve(np.flatnonzero(p))[0] for p in (drive > 0, drive <= 0))
    start, _ = greedy.solve(problem)
    original, taken = oblique.fewer_splits_rows, []

    def recorded(model, upper):
        rows = original(model, upper)
        taken.append(rows.n_rows)
        return rows

    monkeypatch.setattr(oblique, "fewer_splits_rows", recorded)
    _, report = milp.solve(problem, start=start)
    assert taken and all(n == 0 for n in taken)
    assert report.is_optimal
    assert report.objective == pytest.approx(law, rel=1e-6)
    assert report.bound <= law * (1 + 1e-6)

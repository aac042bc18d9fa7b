"""The refinement of an oblique greedy tree's hyperplanes (solvers/_oblique.py, refine_tree)."""

from __future__ import annotations

import numpy as np
import pytest

from sktree_symbolic import SymbolicTreeRegressor
from sktree_symbolic._problem import SolverSettings, TreeProblem
from sktree_symbolic._tree import Leaf, leaves_of
from sktree_symbolic.basis import PolynomialBasis
from sktree_symbolic.solvers import _oblique, greedy
from sktree_symbolic.solvers._oblique import _separating_hyperplane, refine_tree
from sktree_symbolic.solvers._search import LeafCache

GRID = np.linspace(-1, 1, 13)
X_GRID = np.array([(a, b) for a in GRID for b in GRID])

# y = clip(a'x + b, lo, hi) on the 13 x 13 grid: each exactly a depth-2 oblique tree with
# affine leaves. The plain greedy growth misses the first three (measured MAE 3.0e-4,
# 1.5e-5, 1.6e-4 with these settings): the root's split is the best for two leaves, and
# puts a few samples of one face on the wrong side of the subtrees grown below it.
SLANTED = [
    ((0.8, 0.5), 0.1, -0.5, 0.5),
    ((0.3329025913803601, 1.3910397824333345), 0.29705790314119446, -0.7693662049626593,
     0.4760270835854577),
    ((0.538182500265732, 1.0111433832252872), 0.2796372484704421, -0.5373391053370742,
     0.35531875590255935),
    ((-1.2, 0.8), 0.05, -0.5, 0.5),
    ((0.7, -1.3), 0.2, -0.6, 0.3),
]


def _problem(X, y, lc=0.0, lm=0.0):
    Phi = PolynomialBasis(degree=1).fit_transform(X)
    w = np.full(len(y), 1.0 / len(y))
    return TreeProblem.from_user(X, Phi, y.reshape(len(y), -1), w, np.ones(1), 2, lc, lm, (-50.0, 50.0),
                                 settings=SolverSettings(split_type="oblique"))


def _cost(node, lam):
    if isinstance(node, Leaf):
        return node.cost
    return lam + _cost(node.left, lam) + _cost(node.right, lam)


def _check_routing(node, X, margin, k):
    """Every split routes its samples to its children's, separated by the margin."""
    if isinstance(node, Leaf):
        return
    proj = X[node.samples] @ node.normal
    right = proj >= node.threshold
    np.testing.assert_array_equal(np.sort(node.samples[right]), np.sort(node.right.samples))
    np.testing.assert_array_equal(np.sort(node.samples[~right]), np.sort(node.left.samples))
    assert proj[right].min() - proj[~right].max() >= margin
    assert np.count_nonzero(node.normal) <= k
    _check_routing(node.left, X, margin, k)
    _check_routing(node.right, X, margin, k)


def _plain_growth(monkeypatch):
    """greedy.solve without the refinement it ends with."""
    monkeypatch.setattr(_oblique.ObliqueSplits, "refine", lambda self, root: (root, False))


@pytest.mark.parametrize("law", range(len(SLANTED)))
def test_refined_greedy_tree_holds_the_slanted_law_exactly(law, monkeypatch):
    a, b, lo, hi = SLANTED[law]
    y = np.clip(X_GRID @ np.array(a) + b, lo, hi)
    problem = _problem(X_GRID, y)
    _plain_growth(monkeypatch)
    root, _ = greedy.solve(problem)
    plain = _cost(root, 0.0)
    if law < 3:
        assert plain > 1e-6  # what the refinement is for
    refined, stopped = refine_tree(problem, LeafCache(problem.leaf_problem()), root)
    assert not stopped
    # no penalty: the cost is the scaled training MAE, zero for the law itself
    assert _cost(refined, 0.0) < 1e-10
    _check_routing(refined, problem.X, problem.settings.split_margin, 2)
    assert sorted(np.concatenate([leaf.samples for leaf in leaves_of(refined)]).tolist()) == list(range(169))


def _law_tree_cost(problem, drive, lo, hi):
    """The law's own tree: one face, then the other, three leaves; each leaf's cost by its LP."""
    lp = problem.leaf_problem()
    pieces = (drive >= hi, drive <= lo, (drive > lo) & (drive < hi))
    return 2 * problem.split_penalty + sum(lp.solve(np.flatnonzero(p))[0] for p in pieces)


# benchmarks/oblique_certify.py's family_law(22): greedy's root leaves two samples of the band
# with the lower face, and no hyperplane of the tree is the face's
F22 = ((-0.5334033443598653, 0.5948032446354983), -0.24686497604323265, -0.33872332495963203,
       0.3837348178975787)


@pytest.mark.parametrize("law", range(len(SLANTED) + 1))
def test_greedy_with_penalties_ends_at_the_laws_three_leaf_tree(law):
    """With split and coefficient penalties the law's tree of two splits is the optimum (the
    MILP proves it, docs/oblique.md). The greedy root cuts the linear band on laws 2-5 and
    grows four leaves, the band's coefficients twice (cost 1.3-2x the law's); the refinement's
    restructuring heads the tree with one face's hyperplane instead (law 2 needs it moved by
    one gap of the projections, law 5 a new one: the refinement step on a tree of fewer
    leaves)."""
    a, b, lo, hi = (SLANTED + [F22])[law]
    drive = X_GRID @ np.array(a) + b
    problem = _problem(X_GRID, np.clip(drive, lo, hi), lc=1e-4, lm=1e-4)
    root, report = greedy.solve(problem)
    law_cost = _law_tree_cost(problem, drive, lo, hi)
    assert report.objective == pytest.approx(law_cost, rel=1e-9)
    assert _cost(root, problem.split_penalty) == pytest.approx(law_cost, rel=1e-9)
    assert len(leaves_of(root)) == 3
    _check_routing(root, problem.X, problem.settings.split_margin, 2)


def test_restructuring_never_raises_the_cost_nor_the_depth_of_a_noisy_tree(monkeypatch):
    rng = np.random.default_rng(7)
    X = rng.uniform(-1, 1, (150, 2))
    y = np.clip(X @ [1.1, -0.7] + 0.2, -0.4, 0.5) + 0.05 * rng.normal(size=150)
    problem = _problem(X, y, lc=1e-3, lm=1e-3)
    _plain_growth(monkeypatch)
    root, report = greedy.solve(problem)
    refined, _ = refine_tree(problem, LeafCache(problem.leaf_problem()), root)
    assert _cost(refined, problem.split_penalty) <= report.objective * (1 + 1e-12)
    assert _height(refined) <= 2
    _check_routing(refined, problem.X, problem.settings.split_margin, 2)
    assert sorted(np.concatenate([leaf.samples for leaf in leaves_of(refined)]).tolist()) == list(range(150))


def _height(node):
    return 0 if isinstance(node, Leaf) else 1 + max(_height(node.left), _height(node.right))


@pytest.mark.parametrize("law", [0, 1])
def test_the_estimators_oblique_greedy_fit_recovers_the_slanted_law(law):
    # the refinement is the last step of greedy.solve's oblique growth
    a, b, lo, hi = SLANTED[law]
    y = np.clip(X_GRID @ np.array(a) + b, lo, hi)
    model = SymbolicTreeRegressor(max_depth=2, basis="linear", method="greedy", split_type="oblique",
                                  coef_penalty=0.0).fit(X_GRID, y)
    assert np.abs(model.predict(X_GRID) - y).mean() < 1e-6


def test_refinement_never_raises_the_cost_of_a_noisy_tree(monkeypatch):
    rng = np.random.default_rng(4)
    X = rng.uniform(-1, 1, (120, 2))
    y = np.where(X @ [0.6, 0.8] > 0.1, 1 - X[:, 0], 0.3 * X[:, 1]) + 0.1 * rng.normal(size=120)
    problem = _problem(X, y, lc=1e-3, lm=1e-3)
    _plain_growth(monkeypatch)
    root, report = greedy.solve(problem)
    refined, _ = refine_tree(problem, LeafCache(problem.leaf_problem()), root)
    assert _cost(refined, problem.split_penalty) <= report.objective * (1 + 1e-12)
    _check_routing(refined, problem.X, problem.settings.split_margin, 2)


def test_separating_hyperplane_takes_the_widest_margin_then_the_least_hinge_loss():
    X = np.array([[0.0, 0.0], [0.0, 1.0], [1.0, 0.0], [1.0, 1.0]])
    side = np.array([-1.0, -1.0, 1.0, 1.0])
    a, b = _separating_hyperplane(X, side, np.ones(4), [0, 1], 1e-4)
    # the widest margin with weights in [-1, 1]: x0 = 1/2, margin 1/2
    np.testing.assert_allclose(a, [1.0, 0.0], atol=1e-9)
    assert b == pytest.approx(0.5, abs=1e-9)
    # one light sample deep on the wrong side: not separable; the least weighted hinge loss,
    # checked against a brute-force search over a grid of hyperplanes
    X = np.vstack([X, [0.1, 0.5]])
    side = np.array([-1.0, -1.0, 1.0, 1.0, 1.0])
    weight = np.array([1.0, 1.0, 1.0, 1.0, 0.1])
    margin = 0.1

    def loss(a, b):
        return (weight * np.maximum(0.0, margin - side * (X @ a - b))).sum()

    a, b = _separating_hyperplane(X, side, weight, [0, 1], margin)
    assert np.abs(a).max() <= 1 + 1e-12
    grid = np.linspace(-1, 1, 41)
    brute = min(loss(np.array([u, v]), c) for u in grid for v in grid for c in np.linspace(-3, 3, 121))
    assert loss(a, b) <= brute + 1e-9

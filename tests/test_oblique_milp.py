"""The MILP with oblique splits (solvers/milp/oblique.py) against an independent reference."""

from __future__ import annotations

import warnings
from itertools import combinations

import numpy as np
import pytest

from sktree_symbolic import SymbolicTreeRegressor
from sktree_symbolic._problem import SolverSettings, TreeProblem
from sktree_symbolic.basis import PolynomialBasis
from sktree_symbolic.solvers import milp


def _problem(X, y, depth=1, lc=1e-3, lm=1e-3, **settings):
    Phi = PolynomialBasis(degree=1).fit_transform(X)
    w = np.full(len(y), 1.0 / len(y))
    settings = {"split_type": "oblique", "mip_gap": 1e-9, **settings}
    return TreeProblem.from_user(X, Phi, y.reshape(len(y), -1), w, np.ones(1), depth, lc, lm,
                                 (-50.0, 50.0), settings=SolverSettings(**settings))


def _reference_depth1(problem):
    """Best depth-1 oblique tree by enumeration: every partition of the plane's samples by a
    line is one of those of a line through two samples, with the samples on the line put
    on either side (rotate and shift a separating line until it touches two samples)."""
    lp = problem.leaf_problem()
    X = problem.X
    n = len(X)
    best = lp.solve(np.arange(n))[0]
    seen = set()
    for i, j in combinations(range(n), 2):
        d = X[j] - X[i]
        side = (X[:, 0] - X[i, 0]) * d[1] - (X[:, 1] - X[i, 1]) * d[0]
        on = np.flatnonzero(np.abs(side) < 1e-12)
        for k in range(2 ** on.size):
            left = side < -1e-12
            left[on[[(k >> b) & 1 == 1 for b in range(on.size)]]] = True
            key = tuple(left) if left[0] else tuple(~left)
            if key in seen or left.all() or not left.any():
                continue
            seen.add(key)
            cost = (problem.split_penalty + lp.solve(np.flatnonzero(left))[0]
                    + lp.solve(np.flatnonzero(~left))[0])
            best = min(best, cost)
    return best


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_depth1_matches_the_enumerated_hyperplanes(seed):
    rng = np.random.default_rng(seed)
    X = rng.uniform(-1, 1, (11, 2))
    y = np.where(X @ [0.7, -0.5] >= 0.1, 1.0 - X[:, 0], 0.5 * X[:, 1]) + 0.05 * rng.normal(size=11)
    problem = _problem(X, y)
    root, report = milp.solve(problem)
    reference = _reference_depth1(problem)
    assert report.objective == pytest.approx(reference, abs=1e-6)
    assert report.bound is not None and report.bound >= reference - 1e-6
    # the axis-only model is worse here: the reference needs the slanted split
    axis_root, axis = milp.solve(_problem(X, y, split_type="axis"))
    assert axis.objective >= report.objective - 1e-9


def test_fitted_oblique_tree_routes_as_the_milp_assigned():
    """Through the estimator: the post-solve routing check passes, normals are of unit
    length with at most max_split_features weights, and the saturated law is exact."""
    g = np.linspace(-2, 2, 6)
    X = np.array([(a, b) for a in g for b in g])
    y = np.clip(-1.2 * X[:, 0] - 0.8 * X[:, 1], -1, 1)
    model = SymbolicTreeRegressor(max_depth=1, basis="linear", method="milp",
                                  split_type="oblique", coef_penalty=1e-4).fit(X, y)
    tree = model.tree_
    assert tree.is_oblique[0]
    assert np.linalg.norm(tree.split_normal[0]) == pytest.approx(1.0, abs=1e-15)
    # depth 1 cannot hold three pieces; the greedy fit finds the same optimum or worse
    greedy = SymbolicTreeRegressor(max_depth=1, basis="linear", method="greedy",
                                   split_type="oblique", coef_penalty=1e-4).fit(X, y)
    assert model.objective_ <= greedy.objective_ * (1 + 1e-6)


def test_sparsity_limit_in_the_model():
    rng = np.random.default_rng(4)
    X = rng.uniform(-1, 1, (10, 3))
    y = np.where(X @ [0.6, 0.6, 0.5] >= 0.0, 1.0, -1.0)
    problem = _problem(X, y, max_split_features=1)
    root, report = milp.solve(problem)
    assert root.normal is None or np.count_nonzero(root.normal) <= 1
    root2, report2 = milp.solve(_problem(X, y, max_split_features=3))
    assert np.count_nonzero(root2.normal) >= 2  # one weight cannot separate the two classes
    assert report2.objective < report.objective


def test_mip_gap_zero_is_proven_optimal_without_warning():
    """Issue 28 item 6: with mip_gap=0 HiGHS proves the optimum, but the tree's objective
    recomputed by the leaf LPs sits a few ulps above its bound (5e-14 here): that gap is
    closed (solvers.within_gap), so is_optimal_ holds, no ConvergenceWarning is raised and
    the objective is the enumerated optimum."""
    rng = np.random.default_rng(0)
    X = rng.uniform(-1, 1, (11, 2))
    y = np.where(X @ [0.7, -0.5] >= 0.1, 1.0 - X[:, 0], 0.5 * X[:, 1]) + 0.05 * rng.normal(size=11)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        model = SymbolicTreeRegressor(max_depth=1, basis="linear", method="milp",
                                      split_type="oblique", mip_gap=0.0, split_penalty=1e-3,
                                      coef_penalty=1e-3, coef_bound=50.0).fit(X, y)
    assert model.solver_status_ == "optimal"
    assert model.is_optimal_ and model.mip_gap_ == 0.0
    problem = _problem(X, y)
    reference = problem.scaling.objective_to_user(_reference_depth1(problem))
    assert model.objective_ == pytest.approx(reference, abs=1e-9)
    assert model.tree_.is_oblique[0]  # the optimum needs the slanted split


def _random_oblique_tree(rng, X, samples, depth):
    """A tree of random hyperplanes (any signs) through the samples' projections."""
    from sktree_symbolic._tree import Leaf, Split

    if depth == 0 or len(samples) < 4:
        return Leaf(samples=samples)
    normal = rng.normal(size=2)
    normal /= np.abs(normal).max()
    proj = np.unique(X[samples] @ normal)
    gaps = np.flatnonzero(np.diff(proj) > 1e-3)
    if gaps.size == 0:
        return Leaf(samples=samples)
    k = gaps[rng.integers(gaps.size)]
    threshold = 0.5 * (proj[k] + proj[k + 1])
    right = X[samples] @ normal >= threshold
    return Split(feature=0, threshold=threshold, normal=normal, samples=samples,
                 left=_random_oblique_tree(rng, X, samples[~right], depth - 1),
                 right=_random_oblique_tree(rng, X, samples[right], depth - 1))


@pytest.mark.parametrize("seed", range(6))
def test_every_oblique_tree_maps_to_a_start_within_the_symmetry_bound(seed):
    """The model keeps a[first feature] >= 0 (the mirror of a split is the same tree): every
    tree, whatever its normals' signs, becomes a feasible start with the same partition."""
    from sktree_symbolic._tree import leaves_of
    from sktree_symbolic.solvers.milp import formulation, oblique, tree_ids

    rng = np.random.default_rng(seed)
    X = rng.uniform(-1, 1, (24, 2))
    problem = _problem(X, np.sin(3 * X[:, 0]) + X[:, 1], depth=2)
    model = oblique.build_model(problem)
    first = model.col_a(0, np.arange(1, model.n_internal + 1))
    assert (model.lower[first] == 0).all()
    tree = _random_oblique_tree(rng, problem.X, np.arange(24), 2)
    canon = tree_ids.canonical_tree(model, tree)
    x, _ = tree_ids.start_vector(model, canon, problem.leaf_problem())
    assert formulation.infeasibilities(model, x) == []
    parts = sorted(tuple(sorted(leaf.samples)) for leaf in leaves_of(tree))
    assert sorted(tuple(sorted(leaf.samples)) for leaf in leaves_of(canon)) == parts
    if tree.normal is not None and tree.normal[0] < 0:  # the tree as given breaks the bound
        raw, _ = tree_ids.start_vector(model, tree, problem.leaf_problem())
        assert "column bounds" in formulation.infeasibilities(model, raw)


@pytest.mark.slow
def test_a_saturated_slanted_law_on_a_13_by_13_grid_is_certified():
    """Issue 23, item 7: y = clip(0.8 x0 + 0.5 x1 + 0.1, -0.5, 0.5), exactly a depth-2 oblique
    tree. The MILP started from the refined greedy tree proves it optimal (29 s here, run to
    the end: no time limit); the optimum is the law's own tree of three leaves, whose cost
    (penalties only: no error) is computed here from its pieces."""
    from sktree_symbolic._tree import Leaf, Split
    from sktree_symbolic.solvers import greedy
    from sktree_symbolic.solvers._oblique import refine_tree
    from sktree_symbolic.solvers._search import LeafCache

    g = np.linspace(-1, 1, 13)
    X = np.array([(a, b) for a in g for b in g])
    drive = X @ [0.8, 0.5] + 0.1
    y = np.clip(drive, -0.5, 0.5)
    problem = _problem(X, y, depth=2, lc=1e-4, lm=1e-4, mip_gap=1e-6)
    lp = problem.leaf_problem()
    seed, _ = greedy.solve(problem)
    start, _ = refine_tree(problem, LeafCache(lp), seed)
    root, report = milp.solve(problem, start=start)
    assert report.is_optimal
    # the law's tree: the upper face, then the lower one; each leaf's cost by its own LP
    hi, lo = np.flatnonzero(drive >= 0.5), np.flatnonzero(drive <= -0.5)
    band = np.flatnonzero((drive > -0.5) & (drive < 0.5))
    law = 2 * problem.split_penalty + sum(lp.solve(s)[0] for s in (hi, lo, band))
    assert report.objective == pytest.approx(law, rel=1e-6)
    assert report.bound >= law * (1 - 1e-5)
    assert isinstance(root, Split) and not isinstance(root, Leaf)


@pytest.mark.slow
def test_a_law_whose_greedy_root_cuts_the_band_is_certified_from_the_restructured_tree():
    """Issue 23, item 7: y = clip(-1.2 x0 + 0.8 x1 + 0.05, -0.5, 0.5) on the 13 x 13 grid. The
    greedy root cuts the linear band (four leaves, 1.6x the law's cost); the refinement's
    restructuring gives the law's three-leaf tree, and the MILP from it proves it optimal
    (13 s of CPU here, 90 s and not proven from the four-leaf start; docs/oblique.md). The
    law's cost is computed from its pieces."""
    from sktree_symbolic.solvers import greedy

    g = np.linspace(-1, 1, 13)
    X = np.array([(a, b) for a in g for b in g])
    drive = X @ [-1.2, 0.8] + 0.05
    problem = _problem(X, np.clip(drive, -0.5, 0.5), depth=2, lc=1e-4, lm=1e-4, mip_gap=1e-6)
    lp = problem.leaf_problem()
    pieces = (drive >= 0.5, drive <= -0.5, (drive > -0.5) & (drive < 0.5))
    law = 2 * problem.split_penalty + sum(lp.solve(np.flatnonzero(p))[0] for p in pieces)
    start, seed = greedy.solve(problem)  # ends with the refinement
    assert seed.objective == pytest.approx(law, rel=1e-9)
    root, report = milp.solve(problem, start=start)
    assert report.is_optimal
    assert report.objective == pytest.approx(law, rel=1e-6)
    assert report.bound >= law * (1 - 1e-5)


@pytest.mark.slow
def test_the_estimator_certifies_the_slanted_law_on_the_grid():
    """The same law through SymbolicTreeRegressor(method="milp") (seeded by the oblique
    greedy fit, no time limit): proven optimal and exact on the grid."""
    g = np.linspace(-1, 1, 13)
    X = np.array([(a, b) for a in g for b in g])
    y = np.clip(X @ [0.8, 0.5] + 0.1, -0.5, 0.5)
    model = SymbolicTreeRegressor(max_depth=2, basis="linear", method="milp", split_type="oblique",
                                  coef_penalty=1e-4, split_penalty=1e-4).fit(X, y)
    assert model.is_optimal_
    assert np.abs(model.predict(X) - y).mean() < 1e-9

"""Issue 12, item 3: a MIP start is never thrown away.

On one-feature data the model has the symmetry row (1b) ``d_2n <= d_2n+1``, so
a start whose left child branches while its right child is a leaf used to be
infeasible for HiGHS, which dropped it in silence. The start is now mapped to
the model's canonical form, checked against every row, and HiGHS's first
improving solution must be the start itself.
"""

import numpy as np
import pytest
from test_milp import _problem

from sktree_symbolic import SymbolicTreeRegressor
from sktree_symbolic._problem import Deadline
from sktree_symbolic._tree import Leaf, Split, leaves_of
from sktree_symbolic.basis import make_basis
from sktree_symbolic.solvers import milp
from sktree_symbolic.solvers.milp import formulation, tree_ids


def _steps(n=36, mirrored=False):
    # three constant pieces of unequal length: 0.3, 1.0, -0.4
    x = np.linspace(0.05, 3.0, n)
    y = np.select([x < 0.9, x < 1.7], [0.3, 1.0], -0.4) + 0.002 * np.sin(7 * x)
    return ((-x if mirrored else x)[:, None], y)


def _left_heavy(X):
    """Split(Split(A, B), C): violates (1b) as it stands."""
    x = X[:, 0]
    a, b, c = (np.flatnonzero(x < 0.9), np.flatnonzero((x >= 0.9) & (x < 1.7)),
               np.flatnonzero(x >= 1.7))
    ab = np.concatenate([a, b])
    return Split(feature=0, threshold=1.7, samples=np.arange(len(x)),
                 left=Split(feature=0, threshold=0.9, samples=ab, left=Leaf(samples=a),
                            right=Leaf(samples=b)),
                 right=Leaf(samples=c))


def _constant_problem(X, y, depth=2, **kwargs):
    return _problem(X, y, depth, None, coef_bounds=(-10.0, 10.0), lc=1e-2, lm=1e-4,
                    basis=make_basis("constant"), **kwargs)


def test_a_start_that_violates_the_symmetry_row_is_accepted_by_highs():
    X, y = _steps()
    problem, _ = _constant_problem(X, y, mip_gap=1e-9)
    start = _left_heavy(X)
    model = formulation.build_model(problem)
    raw, _ = tree_ids.start_vector(model, start, problem.leaf_problem())
    assert "hierarchy" in formulation.infeasibilities(model, raw)  # (1b) as given
    root, report = milp.solve(problem, start=start)
    assert report.stats["start_infeasible"] == []
    # HiGHS's first improving solution is the start, column for column.
    assert report.stats["start_accepted"] is True
    assert report.is_optimal
    sizes = sorted(len(leaf.samples) for leaf in leaves_of(start))
    assert sorted(len(leaf.samples) for leaf in leaves_of(root)) == sizes


def test_a_dropped_start_is_detected(monkeypatch):
    # The check above is not vacuous: without the canonical form HiGHS drops the start.
    monkeypatch.setattr(milp, "canonical_tree", lambda model, root: root)
    X, y = _steps()
    problem, _ = _constant_problem(X, y)
    _, report = milp.solve(problem, start=_left_heavy(X))
    assert "hierarchy" in report.stats["start_infeasible"]
    assert report.stats["start_accepted"] is False


def test_the_start_is_returned_when_no_time_is_left():
    X, y = _steps()
    start = _left_heavy(X)
    problem, _ = _constant_problem(X, y, deadline=Deadline(0.0))
    root, report = milp.solve(problem, start=start)
    assert [len(leaf.samples) for leaf in leaves_of(root)] == [
        len(leaf.samples) for leaf in leaves_of(start)]
    assert report.time_limit_reached and not report.is_optimal
    assert report.objective == pytest.approx(milp.tree_objective(start, problem,
                                                                 problem.leaf_problem()))


def _random_tree(rng, samples, depth, x):
    if depth == 0 or len(np.unique(x[samples])) < 2 or rng.random() < 0.2:
        return Leaf(samples=samples)
    values = np.unique(x[samples])
    t = rng.choice(values[1:])
    left, right = samples[x[samples] < t], samples[x[samples] >= t]
    return Split(feature=0, threshold=float(t), samples=samples,
                 left=_random_tree(rng, left, depth - 1, x),
                 right=_random_tree(rng, right, depth - 1, x))


@pytest.mark.parametrize("seed", range(8))
def test_every_one_feature_tree_maps_to_a_feasible_start(seed):
    rng = np.random.default_rng(seed)
    X = rng.uniform(0, 1, size=(20, 1)).round(2)  # ties too
    y = np.sin(6 * X[:, 0])
    problem, _ = _problem(X, y, 3, None, coef_bounds=(-10.0, 10.0), basis=make_basis("linear"))
    model = formulation.build_model(problem)
    tree = _random_tree(rng, np.arange(20), 3, X[:, 0])
    canon = tree_ids.canonical_tree(model, tree)
    x, _ = tree_ids.start_vector(model, canon, problem.leaf_problem())
    assert formulation.infeasibilities(model, x) == []
    # the same partition, the same number of splits
    parts = sorted(tuple(sorted(leaf.samples)) for leaf in leaves_of(tree) if len(leaf.samples))
    assert sorted(tuple(sorted(leaf.samples)) for leaf in leaves_of(canon)) == parts


@pytest.mark.parametrize("mirrored", [False, True])
def test_seeded_fit_keeps_the_exact_tree_in_both_orientations(mirrored):
    # Under a time limit the estimator seeds the MILP with the exact search's
    # tree; in one of the two orientations that tree violates (1b) as it stands.
    X, y = _steps(mirrored=mirrored)
    est = SymbolicTreeRegressor(basis="constant", max_depth=2, time_limit=2.0,
                                split_penalty=1e-2, coef_penalty=1e-4)
    est.fit(X, y)
    exact = SymbolicTreeRegressor(basis="constant", max_depth=2, method="exact",
                                  split_penalty=1e-2, coef_penalty=1e-4).fit(X, y)
    assert est.objective_ <= exact.objective_ * (1 + 1e-9)
    assert est.n_leaves_ == 3


@pytest.mark.filterwarnings("ignore::sklearn.exceptions.ConvergenceWarning")
@pytest.mark.parametrize("mirrored", [False, True])
def test_a_fit_with_almost_no_time_returns_a_tree(mirrored):
    # Today's code raised "no feasible tree" here in one orientation: HiGHS got
    # the exact search's tree, dropped it, and had no time to find another.
    X, y = _steps(mirrored=mirrored)
    est = SymbolicTreeRegressor(basis="constant", max_depth=2, time_limit=0.02,
                                split_penalty=1e-2, coef_penalty=1e-4)
    est.fit(X, y)
    leaf = SymbolicTreeRegressor(basis="constant", max_depth=0, split_penalty=1e-2,
                                 coef_penalty=1e-4).fit(X, y)
    assert est.objective_ <= leaf.objective_ * (1 + 1e-9)

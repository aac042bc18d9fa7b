"""Leaf LPs on models of a node's samples only (``LeafProblem.copy(rows)``, greedy's node models)."""

import numpy as np
import pytest

from sktree_symbolic._leaf import LeafProblem
from sktree_symbolic.basis import make_basis
from sktree_symbolic.solvers import greedy


def _problem(prediction_bounds=None, n_outputs=1, seed=0):
    rng = np.random.default_rng(seed)
    X = rng.uniform(0, 1, (300, 2))
    Y = np.column_stack([np.sin(5 * X[:, 0]) + X[:, 1] ** 2, np.cos(3 * X[:, 1])])[:, :n_outputs]
    Y = Y + 0.05 * rng.normal(size=Y.shape)
    Phi = np.asarray(make_basis("polynomial").fit(X).transform(X))
    w = np.full(300, 1 / 300)
    return X, LeafProblem(Phi, Y, w, np.ones(n_outputs), (-50.0, 50.0), 1e-3, prediction_bounds)


@pytest.mark.parametrize("n_outputs", [1, 2])
def test_a_node_model_gives_the_full_models_costs_and_coefficients(n_outputs):
    X, full = _problem(n_outputs=n_outputs)
    node = np.flatnonzero(X[:, 0] < 0.6)
    part = full.copy(node)
    for t in (0.1, 0.25, 0.4, 0.55):
        leaf = np.flatnonzero(X[:, 0] < t)
        cost_full, coef_full = full.solve(leaf)
        cost_part, coef_part = part.solve(leaf)
        assert cost_part == pytest.approx(cost_full, rel=1e-9, abs=1e-12)
        np.testing.assert_allclose(coef_part, coef_full, rtol=1e-6, atol=1e-9)
        # the dual point comes back on the training set's indices
        alpha = part.last_dual()
        assert alpha.shape == (n_outputs, 300)
        assert np.all(alpha[:, np.setdiff1d(np.arange(300), node)] == 0)


def test_prediction_bounds_hold_on_samples_outside_the_node():
    # The bound binds where the leaf's expression, extrapolated, leaves it: on
    # samples of the training set outside the node. A node model that kept
    # the bound on its own rows only would return a cheaper, infeasible leaf.
    X, free = _problem()
    node = np.flatnonzero(X[:, 0] < 0.5)
    leaf = np.flatnonzero(X[:, 0] < 0.3)
    _, coef = free.solve(leaf)
    pred = free.Phi @ coef[0]
    hi = float(np.quantile(pred, 0.9))
    assert pred[np.setdiff1d(np.arange(300), node)].max() > hi  # binds outside the node
    _, bounded = _problem(prediction_bounds=(-10.0, hi))
    cost_full, coef_full = bounded.solve(leaf)
    cost_part, coef_part = bounded.copy(node).solve(leaf)
    assert cost_part == pytest.approx(cost_full, rel=1e-9)
    assert (bounded.Phi @ coef_part[0]).max() <= hi + 1e-7


def test_a_node_model_refuses_samples_outside_its_rows():
    X, full = _problem()
    part = full.copy(np.flatnonzero(X[:, 0] < 0.5))
    with pytest.raises(ValueError, match="holds the columns of its rows only"):
        part.solve(np.flatnonzero(X[:, 0] < 0.7))


def test_greedy_uses_node_models_and_keeps_the_tree(monkeypatch):
    rng = np.random.default_rng(4)
    X = rng.uniform(0, 1, (900, 3))
    y = np.where(X[:, 0] > 0.5, X[:, 1], -2 * X[:, 2]) + 0.05 * rng.normal(size=900)
    from brute_force import tree_problem

    copies = []
    original = LeafProblem.copy

    def spy(self, rows=None):
        copies.append(None if rows is None else len(rows))
        return original(self, rows)

    monkeypatch.setattr(LeafProblem, "copy", spy)
    root, report = greedy.solve(tree_problem(X, y, max_depth=3, max_thresholds=16))
    assert any(c is not None and c < 900 for c in copies)  # node models were built
    monkeypatch.setattr(greedy, "NODE_MODEL_MIN_SAMPLES", 10**9)
    copies.clear()
    root_shared, shared = greedy.solve(tree_problem(X, y, max_depth=3, max_thresholds=16))
    assert copies == []
    assert report.objective == pytest.approx(shared.objective, rel=1e-9)
    assert report.stats["leaf_solves"] == shared.stats["leaf_solves"]


def test_a_node_model_keeps_the_constraint_points():
    # prediction_bounds_on="box" adds constraint-only points (no error term): a node model
    # must keep the bound on them as on every training sample.
    X, free = _problem()
    leaf = np.flatnonzero(X[:, 0] < 0.3)
    _, coef = free.solve(leaf)
    # states beyond the training box, where the leaf's expression extrapolates past the bound
    outside = np.asarray(make_basis("polynomial").fit(X).transform(np.array([[1.6, 1.6], [1.6, -0.6],
                                                                              [-0.6, 1.6]])))
    hi = float((free.Phi @ coef[0]).max()) + 0.01  # no training sample binds
    assert (outside @ coef[0]).max() > hi + 0.1  # the points do
    w = np.full(300, 1 / 300)
    bounded = LeafProblem(free.Phi, free.Y, w, np.ones(1), (-50.0, 50.0), 1e-3, (-10.0, hi),
                          constraint_Phi=outside)
    cost_full, _ = bounded.solve(leaf)
    cost_part, coef_part = bounded.copy(np.flatnonzero(X[:, 0] < 0.5)).solve(leaf)
    assert cost_part == pytest.approx(cost_full, rel=1e-9)
    assert (outside @ coef_part[0]).max() <= hi + 1e-7
    assert cost_full > free.solve(leaf)[0] + 1e-9  # the points did bind

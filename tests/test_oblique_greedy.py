"""The greedy fit with oblique splits (solvers/_oblique.py) through the estimator."""

from __future__ import annotations

import numpy as np
import pytest
from _clock import PastTheDeadline

from sktree_symbolic import SymbolicTreeRegressor
from sktree_symbolic.methods import Greedy, ObliqueSplits
from sktree_symbolic.solvers._oblique import node_directions


def _saturated_grid(n=21):
    g = np.linspace(-2, 2, n)
    X = np.array([(a, b) for a in g for b in g])
    return X, np.clip(-1.2 * X[:, 0] - 0.8 * X[:, 1], -1, 1)


def _fit(X, y, **kw):
    params = dict(max_depth=2, basis="linear", coef_penalty=0, method="greedy")
    params.update(kw)
    return SymbolicTreeRegressor(**params).fit(X, y)


def test_saturated_linear_law_is_exact_with_oblique_splits_only():
    X, y = _saturated_grid()
    oblique = _fit(X, y, split_type="oblique")
    axis = _fit(X, y, split_type="axis")
    mae_oblique = np.abs(oblique.predict(X) - y).mean()
    mae_axis = np.abs(axis.predict(X) - y).mean()
    assert mae_oblique < 1e-6
    assert mae_axis > 0.05  # measured 0.135: a staircase of 4 boxes cannot follow the edges
    tree = oblique.tree_
    assert tree.is_oblique[~tree.is_leaf].any()
    # each oblique normal: unit length, at most max_split_features=2 weights, and the
    # saturation edges' direction (1.2, 0.8)/|.| within the grid's slack
    for n in np.flatnonzero(tree.is_oblique):
        a = tree.split_normal[n]
        assert np.linalg.norm(a) == pytest.approx(1.0, abs=1e-15)
        cos = abs(a @ np.array([1.2, 0.8])) / np.hypot(1.2, 0.8)
        assert cos > 0.999


def test_normal_is_unit_length_in_user_units_and_routing_is_kept():
    """Features in very different units: the fitted normal is of unit length in the
    user's units (not the scaled ones), and fit's routing check passes."""
    X, y = _saturated_grid(15)
    Xu = np.column_stack([1000.0 + 50.0 * X[:, 0], 1e-3 * X[:, 1]])
    model = _fit(Xu, y, split_type="oblique", coef_bound=1e4)  # the law has -800 u1
    assert np.abs(model.predict(Xu) - y).mean() < 1e-6
    for n in np.flatnonzero(model.tree_.is_oblique):
        a = model.tree_.split_normal[n]
        assert np.linalg.norm(a) == pytest.approx(1.0, abs=1e-15)
        # the edge in user units: (-1.2/50) u0 + (-0.8/1e-3) u1: almost all weight on u1
        assert abs(a[1]) > 0.999


def test_sparsity_limit_and_one_feature_normals():
    rng = np.random.default_rng(0)
    X = rng.uniform(-1, 1, (150, 3))
    y = np.clip(-X[:, 0] - 0.7 * X[:, 1] + 0.5 * X[:, 2], -0.5, 0.5)
    model = _fit(X, y, split_type=ObliqueSplits(max_features=2), max_depth=2)
    internal = ~model.tree_.is_leaf
    assert (np.count_nonzero(model.tree_.split_normal[internal], axis=1) <= 2).all()
    one = _fit(X, y, split_type=ObliqueSplits(max_features=1), max_depth=2)
    assert not one.tree_.is_oblique.any()  # one weight: an axis split


def test_refine_exact_is_refused_with_oblique_splits():
    X, y = _saturated_grid(7)
    with pytest.raises(ValueError, match="refine='exact' runs the exact search, which enumerates "
                                         "axis-aligned splits only"):
        _fit(X, y, split_type="oblique", method=Greedy(refine="exact"))


def test_directions_hold_the_pieces_face():
    """The piece difference of a split whose children each hold mostly one affine piece
    is the face between the pieces."""
    X, y = _saturated_grid(21)
    Xs = (X + 2) / 4
    left = X[:, 0] < -0.5  # mostly the saturated piece u = 1 on the left
    dirs = node_directions(Xs, y[:, None], np.full(len(X), 1 / len(X)), [0, 1], 2, [left])
    face = np.array([1.2, 0.8]) / np.hypot(1.2, 0.8)
    assert max(abs(d @ face) for d in dirs) == pytest.approx(1.0, abs=1e-9)
    # no duplicates, each of unit length, first weight positive
    assert all(np.linalg.norm(d) == pytest.approx(1.0) and d[np.flatnonzero(d)[0]] > 0 for d in dirs)


def test_time_limit_returns_the_best_split_scored_so_far():
    rng = np.random.default_rng(1)
    X = rng.uniform(-1, 1, (3000, 3))
    y = np.clip(-X @ [1.0, 0.7, -0.5], -0.5, 0.5)
    with PastTheDeadline(2.0) as clock, pytest.warns(Warning):  # the time limit is reported
        model = _fit(X, y, split_type="oblique", max_depth=4, time_limit=2.0)
    assert clock.work_after < 3.0, clock  # a few leaf LPs and L1 fits past it
    assert model.solver_status_ == "time_limit"
    assert model.n_leaves_ >= 2  # the root's split scored before the deadline is kept


def test_refine_milp_starts_from_the_oblique_greedy_tree():
    X, y = _saturated_grid(7)
    greedy = _fit(X, y, split_type="oblique", coef_penalty=1e-3)
    refined = _fit(X, y, split_type="oblique", coef_penalty=1e-3, method=Greedy(refine="milp"),
                   time_limit=8.0)
    # How far the MILP gets in 8 s depends on the machine's load; that it starts
    # from the greedy tree, and so ends at least as good, does not.
    assert [stage[0] for stage in refined.solver_stats_["stages"]] == ["greedy", "highs"]
    assert refined.objective_ <= greedy.objective_ * (1 + 1e-9)


def test_the_fit_is_deterministic():
    rng = np.random.default_rng(3)
    X = rng.uniform(-1, 1, (120, 3))
    y = np.clip(-X @ [1.0, 0.6, 0.3], -0.6, 0.6)
    a = _fit(X, y, split_type="oblique", max_depth=2)
    b = _fit(X.tolist(), y.tolist(), split_type="oblique", max_depth=2)
    assert a.export_text(precision=17) == b.export_text(precision=17)

"""ChannelTrees: one single-output tree per output on its own columns (the quadcopter's channels)."""

import numpy as np
import pytest

from sktree_symbolic import SymbolicTreeRegressor
from sktree_symbolic.mpc import ChannelTrees, law_of
from sktree_symbolic.mpc.imitate import tree_size


def _data():
    X = np.random.default_rng(0).uniform(-1, 1, (80, 4))
    # output 0 is a kink in column 1 only, output 1 a line in column 3, clipped at 0.5
    Y = np.column_stack([np.abs(X[:, 1]), np.minimum(2 * X[:, 3], 0.5)])
    return X, Y


def _tree(**kw):
    return SymbolicTreeRegressor(max_depth=1, basis="linear", method="greedy", split_penalty=0.0, **kw)


def test_each_output_is_fitted_on_its_own_columns():
    X, Y = _data()
    law = ChannelTrees([_tree(), _tree(clip_bounds=[[-2.0, 0.5]])], [[0, 1], [3]]).fit(X, Y)
    assert [e.n_features_in_ for e in law.estimators_] == [2, 1]
    # the kink |x1| and the clipped line are exact for a depth-1 affine tree on their own columns
    np.testing.assert_allclose(law.predict(X), Y, atol=1e-7)
    alone = _tree().fit(X[:, [0, 1]], Y[:, 0])
    np.testing.assert_allclose(law.predict(X)[:, 0], alone.predict(X[:, [0, 1]]), atol=1e-12)


def test_policy_source_and_size_agree_with_predict():
    X, Y = _data()
    law = ChannelTrees([_tree(), _tree(clip_bounds=[[-2.0, 0.5]])], [[0, 1], [3]]).fit(X, Y)
    policy = law_of(law)
    P = law.predict(X[:5])
    np.testing.assert_allclose([policy(x) for x in X[:5]], P, atol=1e-12)
    ns = {}
    exec(law.to_python(), ns)  # noqa: S102 - our own generated source
    # to_python does not clip (as a tree's): compare where the clip is not active
    rows = [i for i in range(len(X)) if 2 * X[i, 3] < 0.5][:5]
    np.testing.assert_allclose([ns["control_law"](list(X[i])) for i in rows], law.predict(X[rows]),
                               atol=1e-10)
    sizes = [tree_size(e) for e in law.estimators_]
    assert tree_size(law) == (sizes[0][0] + sizes[1][0], sizes[0][1] + sizes[1][1])


def test_clear_errors():
    X, Y = _data()
    with pytest.raises(ValueError, match="one entry per output: y has 2 outputs, got 1 estimators"):
        ChannelTrees([_tree()], [[0]]).fit(X, Y)
    with pytest.raises(ValueError, match=r"`features\[1\]` = \[4\] holds a column outside X's 4 columns"):
        ChannelTrees([_tree(), _tree()], [[0], [4]]).fit(X, Y)
    with pytest.raises(ValueError, match=r"`features\[0\]` must be a non-empty list of column indices"):
        ChannelTrees([_tree(), _tree()], [[], [1]]).fit(X, Y)

"""Multi-output trees: one shared partition, one expression per output and leaf.

The reference below enumerates every tree (as tests/brute_force.py does) and
prices a leaf as the weighted sum of the outputs' independent leaf LPs (each
output has its own coefficients, so the multi-output leaf LP separates), with
``scipy.optimize.linprog`` through ``brute_force.leaf_cost``: it shares no
code with the package's MILP, exact search or leaf LP.
"""

import itertools
import re

import numpy as np
import pytest
from brute_force import best_tree_cost, leaf_cost

from sktree_symbolic import SymbolicTreeRegressor
from sktree_symbolic.export import compile_python


def _weights(Y, w):
    """The documented default: 1 / (weighted mean absolute deviation from the median)."""
    w = w / w.sum()
    return np.array([1.0 / (w @ np.abs(Y[:, o] - np.median(Y[:, o]))) for o in range(Y.shape[1])])


def best_multi_cost(X, Phi, Y, w, ow, depth, lc, lm, bounds, rows=None):
    """Optimal objective over all trees of depth <= ``depth`` with a shared partition."""
    w = w / w.sum()
    if rows is None:
        rows = np.ones(X.shape[0], dtype=bool)
    best = sum(ow[o] * leaf_cost(Phi, Y[:, o], w, rows, bounds, lm, None)
               for o in range(Y.shape[1]))
    if depth == 0:
        return best
    for f in range(X.shape[1]):
        for lo, hi in itertools.pairwise(np.unique(X[rows, f])):
            right = rows & (X[:, f] >= 0.5 * (lo + hi))
            total = lc
            for side in (rows & ~right, right):
                total += best_multi_cost(X, Phi, Y, w, ow, depth - 1, lc, lm, bounds, side)
                if total >= best:
                    break
            best = min(best, total)
    return best


def _data(n, n_features, seed):
    rng = np.random.RandomState(seed)
    X = rng.uniform(0.1, 1.0, size=(n, n_features))
    y0 = np.sin(5 * X[:, 0]) + (X[:, 1] if n_features > 1 else 0) + 0.1 * rng.randn(n)
    # A second output in other units (x 40) that changes regime elsewhere.
    y1 = 40 * np.where(X[:, -1] > 0.6, 1 - X[:, -1], X[:, -1] ** 2) + 4 * rng.randn(n)
    return X, np.column_stack([y0, y1])


CASES = [(1, 0), (1, 1), (1, 2), (2, 1), (2, 2)]


@pytest.mark.parametrize("method", ["milp", "exact"])
@pytest.mark.parametrize("n_features, depth", CASES)
def test_two_outputs_reach_the_exhaustive_optimum(method, n_features, depth):
    X, Y = _data(8, n_features, seed=10 * n_features + depth)
    kwargs = dict(max_depth=depth, basis="linear", split_penalty=0.01, coef_penalty=0.01,
                  coef_bound=100.0, mip_gap=1e-9, method=method)
    model = SymbolicTreeRegressor(**kwargs).fit(X, Y)
    ow = _weights(Y, np.ones(len(X)))
    np.testing.assert_allclose(model.output_weights_, ow, rtol=1e-12)
    Phi = model.basis_.transform(X)
    expected = best_multi_cost(X, Phi, Y, np.ones(len(X)), ow, depth, 0.01, 0.01, (-100, 100))
    assert model.is_optimal_
    assert model.objective_ == pytest.approx(expected, rel=1e-6, abs=1e-8)
    # The objective is what predict gives: sum_o MAE_o / scale_o + penalties.
    P = model.predict(X)
    assert P.shape == (len(X), 2)
    mae = np.mean(np.abs(Y - P), axis=0)
    n_splits = model.tree_.node_count - model.tree_.n_leaves
    l1 = np.abs(model.tree_.coef).sum(axis=(0, 2))
    assert model.objective_ == pytest.approx(ow @ (mae + 0.01 * l1) + 0.01 * n_splits,
                                             rel=1e-9)
    assert model.tree_.coef.shape == (model.tree_.node_count, 2, Phi.shape[1])


def test_user_output_weights_are_used():
    X, Y = _data(8, 1, seed=3)
    ow = np.array([2.0, 0.1])
    model = SymbolicTreeRegressor(max_depth=1, basis="linear", split_penalty=0.01,
                                  coef_penalty=0.01, output_weights=ow, method="exact").fit(X, Y)
    Phi = model.basis_.transform(X)
    expected = best_multi_cost(X, Phi, Y, np.ones(8), ow, 1, 0.01, 0.01, (-100, 100))
    assert model.objective_ == pytest.approx(expected, rel=1e-6)


@pytest.mark.parametrize("method", ["milp", "exact", "greedy"])
def test_single_output_is_unchanged(method):
    # A 1-D y and a one-column Y give the single-output optimum and objective.
    X, Y = _data(9, 2, seed=5)
    y = Y[:, 0]
    kwargs = dict(max_depth=2, basis="linear", split_penalty=0.01, coef_penalty=0.01,
                  mip_gap=1e-9, method=method)
    model = SymbolicTreeRegressor(**kwargs).fit(X, y)
    column = SymbolicTreeRegressor(**kwargs).fit(X, y[:, None])
    assert model.predict(X).shape == (9,) and column.predict(X).shape == (9, 1)
    np.testing.assert_array_equal(model.output_weights_, [1.0])
    assert column.objective_ == pytest.approx(model.objective_, abs=1e-12)
    if method != "greedy":
        Phi = model.basis_.transform(X)
        expected = best_tree_cost(X, Phi, y, np.ones(9), 2, 0.01, 0.01, (-100, 100))
        assert model.objective_ == pytest.approx(expected, abs=1e-6)


@pytest.mark.parametrize("Y, message", [
    (np.column_stack([np.ones(6), [1, 2, np.nan, 4, 5, 6]]), "Input y contains NaN."),
    (np.ones((5, 2)), "Found input variables with inconsistent numbers of samples: [6, 5]"),
    (np.ones((6, 2, 1)), "Found array with dim 3, while dim <= 2 is required by "
                         "SymbolicTreeRegressor."),
])
def test_bad_targets_are_refused(Y, message):
    X = np.linspace(0, 1, 6).reshape(-1, 1)
    with pytest.raises(ValueError, match=re.escape(message)):
        SymbolicTreeRegressor(max_depth=1, method="exact").fit(X, Y)


def test_wrong_number_of_output_weights():
    X, Y = _data(6, 1, seed=0)
    with pytest.raises(ValueError, match=re.escape("output_weights must hold 2 positive")):
        SymbolicTreeRegressor(max_depth=0, output_weights=[1.0]).fit(X, Y)


def test_exports_of_two_outputs_agree_with_predict():
    X, Y = _data(10, 2, seed=7)
    model = SymbolicTreeRegressor(max_depth=2, basis="polynomial", split_penalty=1e-3,
                                  method="exact").fit(X, Y)
    P = model.predict(X)
    law = compile_python(model.to_python())
    np.testing.assert_allclose(np.array([law(list(x)) for x in X]), P, rtol=1e-10, atol=1e-10)
    policy = model.as_policy(backend="numpy")
    np.testing.assert_allclose(np.array([policy(x) for x in X]), P, rtol=1e-10, atol=1e-10)
    import sympy

    expr = model.to_sympy()
    assert expr.shape == (2, 1)
    syms = sorted(expr.free_symbols, key=str)
    f = sympy.lambdify(syms, expr, "numpy")
    np.testing.assert_allclose(np.array([np.ravel(f(*x)) for x in X]), P, rtol=1e-9, atol=1e-9)

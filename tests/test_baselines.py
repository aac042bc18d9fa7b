"""Baselines: the linear-tree adapter, the sparse regression, gplearn."""

import pickle

import numpy as np
import pytest
from sklearn.base import clone, is_regressor
from sklearn.linear_model import LinearRegression

from sktree_symbolic import SymbolicTreeRegressor
from sktree_symbolic.baselines import sparse_regression, symbolic_regressor

pytest.importorskip("lineartree")
from sktree_symbolic.baselines import LinearTreeRegressor  # noqa: E402


def piecewise_linear(n=200, seed=0):
    rng = np.random.default_rng(seed)
    X = rng.uniform(0, 1, size=(n, 1))
    x = X[:, 0]
    y = np.select([x < 0.3, x < 0.7], [1 + 2 * x, 2.2 - 2 * x], 5 * x - 2.7)
    return X, y


def test_linear_tree_recovers_piecewise_linear():
    X, y = piecewise_linear()
    model = LinearTreeRegressor(LinearRegression(), max_depth=2).fit(X, y)
    Xt, yt = piecewise_linear(100, seed=1)
    # float32 inside linear-tree, and its splits are chosen on max_bins=25
    # quantile bins, so only the samples near a kink are off
    err = np.abs(model.predict(Xt) - yt)
    assert np.median(err) < 1e-4
    assert np.mean(err) < 0.03
    assert model.n_features_in_ == 1
    assert model.apply(Xt).shape == (100,)


def test_linear_tree_sklearn_api():
    X, y = piecewise_linear(60)
    model = LinearTreeRegressor(LinearRegression(), max_depth=2, min_samples_leaf=5)
    assert is_regressor(model)
    params = model.get_params()
    assert params["max_depth"] == 2 and params["min_samples_leaf"] == 5
    assert "base_estimator" in params
    c = clone(model).fit(X, y)
    assert c.get_params()["max_depth"] == 2
    assert c.score(X, y) > 0.99
    again = pickle.loads(pickle.dumps(c))
    np.testing.assert_allclose(again.predict(X), c.predict(X))
    with pytest.raises(ValueError):
        c.predict(np.ones((3, 2)))  # wrong number of features


def test_linear_tree_is_lineartree_subclass():
    import lineartree

    assert issubclass(LinearTreeRegressor, lineartree.LinearTreeRegressor)
    assert LinearTreeRegressor.__name__ == "LinearTreeRegressor"


def test_sparse_regression_objective_is_mae():
    X = np.linspace(0.1, 0.9, 25).reshape(-1, 1)
    y = np.where(X[:, 0] < 0.5, 10.0, 40.0) + 5 * np.cos(30 * X[:, 0])  # not in the basis's span
    model = sparse_regression().fit(X, y)
    assert isinstance(model, SymbolicTreeRegressor)
    assert model.get_params()["max_depth"] == 0
    assert model.get_params()["coef_bound"] == 1000
    assert model.is_optimal_
    mae = np.mean(np.abs(model.predict(X) - y))
    np.testing.assert_allclose(model.objective_, mae, rtol=1e-6, atol=1e-7)


def test_sparse_regression_overrides():
    model = sparse_regression(coef_bound=10.0, coef_penalty=1e-3)
    assert model.coef_bound == 10.0 and model.coef_penalty == 1e-3 and model.max_depth == 0


def test_gplearn_symbolic_regressor_fits():
    pytest.importorskip("gplearn")
    X = np.linspace(0, 1, 40).reshape(-1, 1)
    y = 3 * X[:, 0] + 1
    model = symbolic_regressor(population_size=200, generations=5).fit(X, y)
    assert model.predict(X).shape == (40,)
    assert np.mean(np.abs(model.predict(X) - y)) < 0.5
    assert clone(model).get_params()["population_size"] == 200

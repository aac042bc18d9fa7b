"""Small fitted trees shared by the export, plotting and policy tests (fits well under 1 s)."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from sktree_symbolic import FunctionBasis, SymbolicTreeRegressor
from sktree_symbolic.export import find_c_compiler

needs_cc = pytest.mark.skipif(find_c_compiler() is None,
                              reason="no C compiler (cc, gcc, clang or $CC) on this machine")


@functools.lru_cache(maxsize=None)
def step_tree():
    """One feature, depth 1: y = 2 x below 1, 3 above; threshold exactly 1."""
    X = np.linspace(0, 2, 12).reshape(-1, 1)
    y = np.where(X[:, 0] < 1, 2 * X[:, 0], 3.0)
    return SymbolicTreeRegressor(max_depth=1, basis="linear", coef_penalty=0).fit(X, y), X, y


@functools.lru_cache(maxsize=None)
def two_feature_tree():
    """Two features, depth 2 allowed, quadratic basis."""
    rng = np.random.default_rng(0)
    X = rng.uniform(-1, 1, (18, 2))
    y = np.where(X[:, 0] >= 0.1, 1 + X[:, 1] ** 2, X[:, 0] * X[:, 1] - 0.5)
    y = y + 0.3 * np.where(X[:, 1] >= 0.4, X[:, 0], 0.0)
    model = SymbolicTreeRegressor(max_depth=2, basis="polynomial", split_penalty=1e-3).fit(X, y)
    return model, X, y


@functools.lru_cache(maxsize=None)
def depth0_tree():
    X = np.linspace(-1, 1, 10).reshape(-1, 1)
    y = 1.5 - 0.5 * X[:, 0] ** 2
    return SymbolicTreeRegressor(max_depth=0, basis="polynomial").fit(X, y), X, y


@functools.lru_cache(maxsize=None)
def two_output_tree():
    rng = np.random.default_rng(1)
    X = rng.uniform(-1, 1, (16, 2))
    Y = np.column_stack([np.where(X[:, 0] < 0.2, X[:, 1], 1 - X[:, 0]),
                         np.where(X[:, 0] < 0.2, 2.0, 0.5 * X[:, 1])])
    model = SymbolicTreeRegressor(max_depth=1, basis="linear", split_penalty=1e-3).fit(X, Y)
    return model, X, Y


@functools.lru_cache(maxsize=None)
def exp_tree():
    """The paper's kind of terms: exp(x), exp(-x), x exp(1/x), on x > 0."""
    X = np.linspace(0.1, 0.9, 20).reshape(-1, 1)
    y = np.where(X[:, 0] < 0.5, X[:, 0] * np.exp(1 / X[:, 0]) - np.exp(-1 / X[:, 0]),
                 np.exp(-X[:, 0]) + 3 * np.exp(X[:, 0]))
    basis = FunctionBasis(["x*exp(1/x)", "exp(-1/x)", "exp(x)", "exp(-x)", "x**3"])
    model = SymbolicTreeRegressor(max_depth=1, basis=basis, coef_penalty=1e-6).fit(X, y)
    return model, X, y


_DOMAIN_ARG = {"acosh": "x + 1"}  # acosh needs x >= 1; every other one is defined on (0.1, 0.9)


@functools.lru_cache(maxsize=None)
def every_function_model():
    """Depth 0, one feature: every function FunctionBasis accepts, each with a nonzero coefficient."""
    from sktree_symbolic.basis import ACCEPTED_FUNCTIONS

    funcs = [f"{name}({_DOMAIN_ARG.get(name, 'x')})" for name in sorted(ACCEPTED_FUNCTIONS)]
    funcs += ["x % 0.3", "x**2.5", "pi*x", "E**x"]
    X = np.linspace(0.1, 0.9, 60).reshape(-1, 1)
    basis = FunctionBasis(funcs).fit(X)
    rng = np.random.default_rng(7)
    coef = rng.uniform(0.5, 1.5, basis.n_output_features_) * rng.choice([-1, 1], basis.n_output_features_)
    y = basis.transform(X) @ coef
    # These functions are nearly collinear on the data, so an L1 fit keeps a
    # few of them only: fit a trivial target and set every coefficient by
    # hand, so that each function appears in the law.
    model = SymbolicTreeRegressor(max_depth=0, basis=basis, method="exact").fit(X, np.zeros(len(X)))
    model.tree_.coef[0] = coef
    np.testing.assert_allclose(model.predict(X), y, rtol=1e-12)
    return model


ALL = {
    "step": step_tree,
    "two_feature": two_feature_tree,
    "depth0": depth0_tree,
    "two_output": two_output_tree,
    "exp": exp_tree,
}


def random_states(X, n=200, seed=0, widen=0.0):
    """Uniform states in the training box, optionally widened by a fraction of its span."""
    lo, hi = X.min(axis=0), X.max(axis=0)
    span = hi - lo
    rng = np.random.default_rng(seed)
    return rng.uniform(lo - widen * span, hi + widen * span, (n, X.shape[1]))


def predict2d(model, X):
    return np.asarray(model.predict(X), dtype=np.float64).reshape(len(X), -1)

"""to_casadi: the law as a casadi.Function, equal to predict, differentiable in each leaf."""

from __future__ import annotations

import sys

import numpy as np
import pytest
import sympy
from _export_models import ALL, every_function_model, exp_tree, predict2d, random_states, step_tree

from sktree_symbolic.export import to_casadi

ca = pytest.importorskip("casadi")


def _close(a, b, rtol=1e-12):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return np.all(np.abs(a - b) <= rtol * np.maximum(1.0, np.abs(b)))


def _evaluate(f, X):
    """f on every row of X at once (f.map), as (n_samples, n_outputs)."""
    return np.asarray(f.map(len(X))(X.T)).T


def _states(model, X, name, n=10_000):
    tree = model.tree_
    # exp_tree's basis needs x > 0: stay inside its domain when widening
    widen = 0.0 if name == "exp" else 0.3
    states = [random_states(X, n, seed=11, widen=widen)]
    for node in np.flatnonzero(~tree.is_leaf):
        on = random_states(X, 20, seed=int(node))
        on[:, tree.feature[node]] = tree.threshold[node]  # exactly on the threshold: right
        states.append(on)
    return np.vstack(states)


@pytest.mark.parametrize("name", list(ALL))
def test_casadi_matches_predict_on_many_states(name):
    model, X, _ = ALL[name]()
    f = to_casadi(model)
    assert f.size1_in(0) == model.n_features_in_ and f.size1_out(0) == model.n_outputs_
    states = _states(model, X, name)
    assert len(states) >= 10_000
    assert _close(_evaluate(f, states), predict2d(model, states))


def test_casadi_every_accepted_function():
    model = every_function_model()
    states = np.linspace(0.12, 0.88, 101).reshape(-1, 1)
    assert _close(_evaluate(to_casadi(model), states), predict2d(model, states))


@pytest.mark.parametrize("name", ["two_feature", "two_output"])
def test_casadi_nan_gives_nan(name):
    model, X, _ = ALL[name]()
    f = to_casadi(model)
    for j in range(model.n_features_in_):
        x = X[0].copy()
        x[j] = np.nan
        assert np.isnan(np.asarray(f(x))).all()


def test_casadi_is_differentiable_inside_each_leaf():
    model, X, _ = exp_tree()
    f = to_casadi(model)
    x = ca.SX.sym("x", 1)
    jac = ca.Function("dfdx", [x], [ca.jacobian(f(x), x)])
    # the derivative of each leaf's own expression (sympy), away from the threshold
    s = sympy.Symbol("x0", real=True)
    leaves = model.to_sympy().args  # ((expr, condition), ...)
    t = model.tree_.threshold[0]
    for value in (0.2, 0.35, 0.6, 0.85):
        expr = leaves[0][0] if value < t else leaves[1][0]
        expected = float(sympy.diff(expr, s).subs(s, value))
        assert float(jac(value)) == pytest.approx(expected, rel=1e-10)
    # the piecewise-linear step: slope 2 on the left, 0 on the right
    step = to_casadi(step_tree()[0])
    jstep = ca.Function("j", [x], [ca.jacobian(step(x), x)])
    assert [float(jstep(v)) for v in (0.3, 1.7)] == pytest.approx([2.0, 0.0], abs=1e-12)


@pytest.mark.parametrize("name", ["step", "two_feature"])
def test_casadi_closed_loop_matches_predict(name):
    # x+ = x + dt (u - x) for 20 steps, once with the CasADi law (inside one
    # CasADi graph: the whole rollout is a function of x0) and once with predict
    model, X, _ = ALL[name]()
    f = to_casadi(model)
    dt = 0.1
    x0 = ca.SX.sym("x0", model.n_features_in_)
    xk = x0
    for _ in range(20):
        xk = xk + dt * (f(xk) - xk)
    rollout = ca.Function("rollout", [x0], [xk])
    start = X[len(X) // 2] * 1.1
    x = start.copy()
    for _ in range(20):
        u = float(model.predict(x.reshape(1, -1))[0])
        x = x + dt * (u - x)
    assert _close(np.asarray(rollout(start)).ravel(), x, rtol=1e-12)


def test_casadi_depth0_gradient():
    model, X, _ = ALL["depth0"]()
    f = to_casadi(model)
    x = ca.SX.sym("x", 1)
    grad = ca.Function("g", [x], [ca.gradient(f(x), x)])
    # y = 1.5 - 0.5 x^2: gradient -x
    assert float(grad(0.4)) == pytest.approx(-0.4, rel=1e-9)


def test_casadi_errors(monkeypatch):
    model, *_ = step_tree()
    with pytest.raises(ValueError, match="function_name='1law' is not usable as a CasADi function name"):
        to_casadi(model, function_name="1law")
    monkeypatch.setitem(sys.modules, "casadi", None)
    with pytest.raises(ImportError, match=r"to_casadi needs CasADi: pip install casadi"):
        to_casadi(model)


def test_casadi_estimator_basis_without_expressions():
    from sklearn.preprocessing import SplineTransformer

    from sktree_symbolic import SymbolicTreeRegressor

    X = np.linspace(0, 1, 15).reshape(-1, 1)
    model = SymbolicTreeRegressor(max_depth=0, basis=SplineTransformer(n_knots=3, degree=1)).fit(
        X, np.sin(3 * X[:, 0]))
    with pytest.raises(ValueError, match="to_casadi needs the basis functions as sympy expressions"):
        to_casadi(model)


def test_casadi_mod_is_floored_like_numpy():
    from sktree_symbolic import FunctionBasis, SymbolicTreeRegressor

    X = np.linspace(-2.3, 2.1, 23).reshape(-1, 1)
    model = SymbolicTreeRegressor(max_depth=0, basis=FunctionBasis(["x % 1", "x % -0.7"]),
                                  coef_penalty=0.0, method="exact").fit(
        X, 0.8 * (X[:, 0] % 1) + 0.3 * (X[:, 0] % -0.7))
    states = np.linspace(-3.7, 3.3, 157).reshape(-1, 1)
    assert _close(_evaluate(to_casadi(model), states), predict2d(model, states))

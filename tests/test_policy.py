"""TreePolicy: every backend agrees with predict and plugs into the closed loop."""

from __future__ import annotations

import math

import numpy as np
import pytest
from _export_models import ALL, predict2d, random_states, step_tree
from sklearn.preprocessing import SplineTransformer

from sktree_symbolic import SymbolicTreeRegressor
from sktree_symbolic.export import find_c_compiler
from sktree_symbolic.policy import TreePolicy

BACKENDS = ["python", "numpy", pytest.param("c", marks=pytest.mark.skipif(
    find_c_compiler() is None, reason="no C compiler on this machine"))]


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name", list(ALL))
def test_backends_match_predict(name, backend):
    model, X, _ = ALL[name]()
    X = np.vstack([X, random_states(X, 50, seed=3)])
    policy = TreePolicy(model, backend=backend)
    expected = predict2d(model, X)
    got = np.array([np.atleast_1d(policy(x)) for x in X])  # ndarray rows, as the closed loop passes
    assert np.all(np.abs(got - expected) <= 1e-12 * np.maximum(1, np.abs(expected)))
    out = policy(X[0])
    if model.n_outputs_ == 1:
        assert isinstance(out, float)
    else:
        assert isinstance(out, tuple) and len(out) == model.n_outputs_


@pytest.mark.parametrize("backend", BACKENDS)
def test_nan_gives_nan(backend):
    model, *_ = ALL["two_output"]()
    out = TreePolicy(model, backend=backend)(np.array([0.1, math.nan]))
    assert len(out) == 2 and all(math.isnan(v) for v in out)


def test_numpy_backend_works_for_any_basis():
    X = np.linspace(0, 1, 15).reshape(-1, 1)
    y = np.sin(3 * X[:, 0])
    model = SymbolicTreeRegressor(max_depth=0, basis=SplineTransformer(n_knots=3, degree=1)).fit(X, y)
    policy = TreePolicy(model, backend="numpy")
    assert policy.source is None
    assert np.allclose([policy(x) for x in X], model.predict(X), rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match="needs the basis functions as sympy expressions"):
        TreePolicy(model, backend="python")


def test_bad_backend_and_unfitted():
    model, *_ = step_tree()
    with pytest.raises(ValueError, match=r"backend must be one of \('python', 'c', 'numpy'\)"):
        TreePolicy(model, backend="julia")
    from sklearn.exceptions import NotFittedError

    with pytest.raises(NotFittedError):
        TreePolicy(SymbolicTreeRegressor())


def test_as_policy_and_repr():
    model, *_ = step_tree()
    policy = model.as_policy()
    assert repr(policy) == "TreePolicy(backend='python', n_features=1, n_outputs=1)"
    assert "def control_law(x):" in policy.source
    # no predict method: simulate_closed_loop must take the plain-callable path
    assert not hasattr(policy, "predict")


@pytest.fixture(scope="module")
def reactor_law():
    pytest.importorskip("casadi")
    from sktree_symbolic.mpc import generate_dataset, grid_states, isothermal_cstr

    case = isothermal_cstr()
    data = generate_dataset(case.controller, grid_states(case.state_bounds, 15), progress=False)
    model = SymbolicTreeRegressor(max_depth=1, basis="cubic", split_penalty=1e-3).fit(
        data.X, data.U[:, 0])
    return case, model


@pytest.mark.parametrize("backend", BACKENDS)
def test_closed_loop_with_policy_matches_estimator(reactor_law, backend, monkeypatch):
    from sktree_symbolic.mpc import simulate_closed_loop

    case, model = reactor_law
    ref = simulate_closed_loop(case.system, model, case.x0, dt=0.1, t_final=2.0)
    policy = model.as_policy(backend)

    def no_predict(*args, **kwargs):
        raise AssertionError("the policy must not go through predict's per-call validation")

    # No per-call validation: the policy never calls predict (its speed is measured in
    # benchmarks/policy_speed.py, not here).
    monkeypatch.setattr(type(model), "predict", no_predict)
    sim = simulate_closed_loop(case.system, policy, case.x0, dt=0.1, t_final=2.0)
    assert np.allclose(sim.u, ref.u, rtol=0, atol=1e-10)
    assert np.allclose(sim.x, ref.x, rtol=0, atol=1e-10)

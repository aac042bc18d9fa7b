"""``clip_bounds``: a law clipped to its outputs' range, fitted with one-sided errors at the bounds."""

import numpy as np
import pytest
from brute_force import best_tree_cost, leaf_cost

from sktree_symbolic import SymbolicTreeRegressor, _leaf, _simplex


def _saturated(n=30, seed=0, noise=0.1):
    rng = np.random.default_rng(seed)
    X = rng.uniform(-1, 1, (n, 2))
    y = np.clip(1.5 * X[:, 0] - 0.5 * X[:, 1] + noise * rng.normal(size=n), -0.4, 0.6)
    return X, y


ENGINES = ["highs"] + (["compiled"] if _simplex.AVAILABLE else [])


@pytest.mark.parametrize("engine", ENGINES)
def test_leaf_lp_with_censored_targets_matches_an_independent_lp(engine):
    rng = np.random.default_rng(3)
    n, K = 40, 4
    Phi = np.column_stack([np.ones(n), rng.normal(size=(n, K - 1))])
    y = np.clip(Phi @ rng.normal(size=K) + 0.2 * rng.normal(size=n), -0.5, 0.8)
    side = (y >= 0.8).astype(int) - (y <= -0.5).astype(int)
    assert 5 < np.count_nonzero(side) < n - 5
    w = rng.uniform(0.5, 1.5, n)
    w /= w.sum()
    lp = _leaf.LeafProblem(Phi, y[:, None], w, np.ones(1), (-5.0, 5.0), 1e-3, None,
                           censored=side[:, None], engine=engine)
    plain = _leaf.LeafProblem(Phi, y[:, None], w, np.ones(1), (-5.0, 5.0), 1e-3, None, engine=engine)
    for _ in range(12):
        rows = rng.random(n) < 0.6
        cost, coef = lp.solve(np.flatnonzero(rows))
        ref = leaf_cost(Phi, y, w, rows, (-5.0, 5.0), 1e-3, None, side)
        assert cost == pytest.approx(ref, rel=1e-7, abs=1e-12)
        # the cost is the one-sided error of the returned coefficients
        r = y[rows] - Phi[rows] @ coef[0]
        s = side[rows]
        err = np.where(s == 1, np.maximum(r, 0), np.where(s == -1, np.maximum(-r, 0), np.abs(r)))
        assert cost == pytest.approx(w[rows] @ err + 1e-3 * np.abs(coef[0]).sum(), rel=1e-9)
        # and censoring matters on these sets
        assert cost < plain.solve(np.flatnonzero(rows))[0] - 1e-6
    if engine == "compiled":
        assert lp._lps[0].n_fallbacks == 0


@pytest.mark.parametrize("method", ["exact", "milp"])
def test_optimum_matches_brute_force(method):
    X, y = _saturated(n=10, seed=1)
    model = SymbolicTreeRegressor(max_depth=2, basis="linear", method=method, split_penalty=2e-3,
                                  coef_penalty=1e-3, coef_bound=10.0, clip_bounds=(-0.4, 0.6)).fit(X, y)
    side = (y >= 0.6).astype(int) - (y <= -0.4).astype(int)
    assert model.n_censored_.tolist() == [np.count_nonzero(side)]
    Phi = model.basis_.transform(X)
    ref = best_tree_cost(X, Phi, y, np.ones(len(y)), 2, 2e-3, 1e-3, (-10.0, 10.0), side=side)
    assert model.is_optimal_
    assert model.objective_ == pytest.approx(ref, rel=1e-6)
    # without the clip bounds the optimum is a different, worse-fitting problem
    free = SymbolicTreeRegressor(max_depth=2, basis="linear", method=method, split_penalty=2e-3,
                                 coef_penalty=1e-3, coef_bound=10.0).fit(X, y)
    assert free.objective_ > model.objective_ + 1e-4


def test_predict_clips_and_the_fit_ignores_error_beyond_a_bound():
    X, y = _saturated(noise=0.0)
    model = SymbolicTreeRegressor(max_depth=0, basis="linear", method="exact", coef_penalty=0.0,
                                  clip_bounds=(-0.4, 0.6)).fit(X, y)
    raw = model.tree_.predict(X, model.basis_.transform(X))[:, 0]
    pred = model.predict(X)
    assert np.array_equal(pred, np.clip(raw, -0.4, 0.6))
    assert raw.max() > 0.6 and raw.min() < -0.4  # the affine law runs past the bounds
    # a saturated affine law: the clipped affine leaf reproduces it, the objective is 0
    assert np.abs(pred - y).max() < 1e-9
    assert model.objective_ < 1e-12
    free = SymbolicTreeRegressor(max_depth=0, basis="linear", method="exact", coef_penalty=0.0).fit(X, y)
    assert np.abs(free.predict(X) - y).mean() > 0.05
    np.testing.assert_array_equal(model.clip_bounds_, [[-0.4, 0.6]])


def test_open_sides_and_one_pair_per_output():
    X, y = _saturated()
    Y = np.column_stack([y, -2 * y])
    model = SymbolicTreeRegressor(max_depth=1, basis="linear", method="exact",
                                  clip_bounds=[(None, 0.6), (-1.2, np.inf)]).fit(X, Y)
    np.testing.assert_array_equal(model.clip_bounds_, [[-np.inf, 0.6], [-1.2, np.inf]])
    assert model.n_censored_.tolist() == [int(np.sum(y >= 0.6)), int(np.sum(-2 * y <= -1.2))]
    pred = model.predict(X)
    assert pred[:, 0].max() <= 0.6 and pred[:, 1].min() >= -1.2


def test_targets_beyond_a_bound_are_clipped_to_it():
    X, y = _saturated()
    a = SymbolicTreeRegressor(max_depth=1, basis="linear", method="exact", clip_bounds=(-0.4, 0.5)).fit(X, y)
    b = SymbolicTreeRegressor(max_depth=1, basis="linear", method="exact", clip_bounds=(-0.4, 0.5)).fit(
        X, np.clip(y, -0.4, 0.5))
    assert a.export_text() == b.export_text()
    assert a.objective_ == b.objective_


def test_same_tree_in_other_units():
    X, y = _saturated(n=24)
    kw = dict(max_depth=2, basis="linear", method="exact", coef_penalty=0.0, split_penalty=1e-3)
    a = SymbolicTreeRegressor(**kw, coef_bound=100.0, clip_bounds=(-0.4, 0.6)).fit(X, y)
    b = SymbolicTreeRegressor(**{**kw, "split_penalty": 1e-3 * 1000}, coef_bound=1e5,
                              clip_bounds=(-400.0, 600.0)).fit(X, 1000 * y)
    np.testing.assert_array_equal(a.tree_.threshold, b.tree_.threshold)
    np.testing.assert_allclose(1000 * a.predict(X), b.predict(X), rtol=1e-7, atol=1e-6)
    assert a.n_censored_.tolist() == b.n_censored_.tolist()


@pytest.mark.parametrize("bounds, text", [
    ((0.6, -0.4), "lower < upper"),
    ([(0, 1), (0, 1), (0, 1)], "shape (1, 2)"),
    (("a", 1.0), "clip_bounds must be a pair"),
    ((np.inf, np.inf), "lower < upper"),
    ((np.nan, 1.0), "never NaN"),
])
def test_bad_clip_bounds(bounds, text):
    X, y = _saturated()
    with pytest.raises(ValueError, match="clip_bounds") as err:
        SymbolicTreeRegressor(max_depth=1, clip_bounds=bounds).fit(X, y)
    assert text in str(err.value)


def test_numerical_failure_of_highs_gets_the_other_solver(monkeypatch):
    if not _simplex.AVAILABLE:
        pytest.skip("needs the compiled leaf LP (numba)")
    X, y = _saturated()
    Phi = np.column_stack([np.ones(len(y)), X])
    w = np.full(len(y), 1 / len(y))
    args = (Phi, y[:, None], w, np.ones(1), (-5.0, 5.0), 1e-3, None)
    ref = _leaf.LeafProblem(*args, engine="highs").solve(np.arange(20))[0]
    monkeypatch.setattr(_leaf._OutputLP, "solve", lambda self, sample_weight: ("Unknown", None))
    lp = _leaf.LeafProblem(*args, engine="highs")
    assert lp.solve(np.arange(20))[0] == pytest.approx(ref, rel=1e-9)
    monkeypatch.setattr(_leaf.LeafProblem, "other_engine", lambda self: None)
    with pytest.raises(ValueError, match=r"HiGHS could not solve a leaf LP \(status: Unknown\)"):
        _leaf.LeafProblem(*args, engine="highs").solve(np.arange(20))


def test_an_infeasible_leaf_keeps_its_message(monkeypatch):
    X, y = _saturated()
    Phi = np.column_stack([np.ones(len(y)), X])
    lp = _leaf.LeafProblem(Phi, y[:, None], np.full(len(y), 1 / len(y)), np.ones(1), (-0.01, 0.01), 0.0,
                           (5.0, 6.0), engine="highs")
    with pytest.raises(ValueError, match="no coefficients within coef_bound keep every training"):
        lp.solve(np.arange(5))


@pytest.mark.parametrize("backend", ["python", "numpy"])
def test_every_policy_backend_clips_like_predict(backend):
    from sktree_symbolic import TreePolicy

    X, y = _saturated(noise=0.0)
    Y = np.column_stack([y, 2 * y])
    model = SymbolicTreeRegressor(max_depth=1, basis="linear", method="exact", coef_penalty=0.0,
                                  clip_bounds=[(-0.4, 0.6), (-np.inf, 1.0)]).fit(X, Y)
    Z = np.random.default_rng(5).uniform(-2, 2, (50, 2))
    policy = TreePolicy(model, backend=backend)
    got = np.array([policy(z) for z in Z])
    np.testing.assert_allclose(got, model.predict(Z), rtol=1e-12, atol=1e-12)
    assert got[:, 0].max() == 0.6 and got[:, 1].max() == 1.0

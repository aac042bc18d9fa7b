"""Large leaf-LP models start with HiGHS's interior point (``_leaf.uses_interior_point``)."""

import numpy as np
import pytest

from sktree_symbolic import _leaf
from sktree_symbolic._leaf import LeafProblem, censored_targets, uses_interior_point
from sktree_symbolic.basis import make_basis


def test_the_rule_reads_sizes_only():
    # the degree-2 basis of 20 features (231 functions): 1000 samples and more
    assert uses_interior_point(1000, 231)
    assert not uses_interior_point(900, 231)
    # 66 functions: the simplex, even at 10^4 samples
    assert not uses_interior_point(10_000, 66)
    # a re-solve: only when enough of the model's samples changed their bound
    assert uses_interior_point(3000, 231, n_changed=150)
    assert not uses_interior_point(3000, 231, n_changed=149)
    assert not uses_interior_point(3000, 231, n_changed=0)


def _problem(censor, prediction_bounds, seed=0):
    rng = np.random.default_rng(seed)
    X = rng.uniform(-1, 1, (400, 3))
    y = np.where(X[:, 0] > 0.2, X[:, 1] ** 2, 1 - X[:, 2]) + 0.05 * rng.normal(size=400)
    Y = y[:, None]
    censored = None
    if censor:
        lo, hi = np.quantile(y, [0.1, 0.9])
        Y = np.clip(Y, lo, hi)
        censored = censored_targets(Y, np.array([lo]), np.array([hi]))
    Phi = np.asarray(make_basis("polynomial").fit(X).transform(X))
    w = np.full(400, 1 / 400)
    problem = LeafProblem(Phi, Y, w, np.ones(1), (-5.0, 5.0), 1e-3, prediction_bounds,
                          censored=censored, engine="highs")
    return X, problem


# Leaves in the order a greedy node scores them: growing thresholds (a few samples
# change), then another feature and the right children (most of them change).
LEAVES = [(0, t, "<") for t in (-0.5, -0.45, -0.4, 0.3)] + [(1, t, ">") for t in (0.0, 0.05, -0.6)]


@pytest.mark.parametrize("censor, prediction_bounds", [(False, None), (True, None), (False, (0.1, 1.2))])
def test_interior_point_solves_give_the_simplex_costs(monkeypatch, censor, prediction_bounds):
    X, simplex = _problem(censor, prediction_bounds)
    monkeypatch.setattr(_leaf, "IPM_MIN_WORK", 1.0)  # every model of this test is "large"
    _, interior = _problem(censor, prediction_bounds)
    runs = []
    run = _leaf._OutputLP._run_interior_point
    monkeypatch.setattr(_leaf._OutputLP, "_run_interior_point", lambda lp: runs.append(1) or run(lp))
    for feature, t, side in LEAVES:
        leaf = np.flatnonzero(X[:, feature] < t if side == "<" else X[:, feature] > t)
        cost_ipm, coef_ipm = interior.solve(leaf)
        monkeypatch.setattr(_leaf, "IPM_MIN_WORK", np.inf)
        cost_simplex, _ = simplex.solve(leaf)
        monkeypatch.setattr(_leaf, "IPM_MIN_WORK", 1.0)
        # the same optimum, to the LPs' tolerances, and a cost computed from the coefficients
        assert cost_ipm == pytest.approx(cost_simplex, rel=1e-7, abs=1e-10)
        assert cost_ipm == pytest.approx(interior.cost(leaf, coef_ipm), rel=1e-12)
        if prediction_bounds is not None:
            pred = interior.Phi @ coef_ipm[0]
            assert pred.min() >= 0.1 - 1e-6 and pred.max() <= 1.2 + 1e-6
    # the cold start and the leaves after a feature or side change: 4 of the 7
    assert len(runs) == 4


def test_interior_point_solves_are_deterministic(monkeypatch):
    monkeypatch.setattr(_leaf, "IPM_MIN_WORK", 1.0)
    runs = []
    for _ in range(2):
        X, problem = _problem(False, None)
        runs.append([problem.solve(np.flatnonzero(X[:, 0] < t))[1] for t in (0.3, -0.5, 0.6)])
    for a, b in zip(*runs, strict=True):
        np.testing.assert_array_equal(a, b)

"""The fit, certify and refit loop of sktree_symbolic.verify.refit."""

import numpy as np
import pytest

from sktree_symbolic import SymbolicTreeRegressor
from sktree_symbolic.verify import LinearMPC, check_invariance
from sktree_symbolic.verify.refit import invariance_counterexamples, refit_until_certified


def _grid(poly, k):
    box = poly.bounding_box()
    axes = [np.linspace(lo, hi, k) for lo, hi in box]
    X = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, poly.n)
    return X[np.all(X @ poly.H.T <= poly.h + 1e-12, axis=1)]


def _step(mpc, law, X):
    return X @ mpc.A.T + law.predict(X).reshape(len(X), -1) @ mpc.B.T


def _outside(K, X):
    """Distance of each row of X outside K (its worst facet; <= 0 inside)."""
    return np.max((X @ K.H.T - K.h) / np.linalg.norm(K.H, axis=1), axis=1)


@pytest.fixture(scope="module")
def case():
    """Double integrator, 3 moves, LQR-invariant terminal set (so the MPC keeps its feasible set
    invariant), labels on a coarse 9 x 9 grid: the depth-2 tree leaves the feasible set."""
    mpc = LinearMPC([[1.0, 1.0], [0.0, 1.0]], [[1.0], [0.5]], np.eye(2), [[1.0]], horizon=3,
                    state_constraints=[(-5.0, 5.0), (-5.0, 5.0)], input_constraints=[(-1.0, 1.0)],
                    P="dare", terminal_set="lqr")
    K = mpc.feasible_set()
    X = _grid(K, 9)
    U = np.array([mpc.control(x) for x in X])[:, 0]
    est = SymbolicTreeRegressor(max_depth=2, basis="linear", clip_bounds=(-1, 1), method="greedy")
    return mpc, K, X, U, est


def test_counterexamples_replay_and_match_the_milp(case):
    """Every counterexample leaves K in simulation by its reported distance; the worst one is the
    invariance MILP's maximum; the grid finds nothing worse."""
    mpc, K, X, U, est = case
    law = SymbolicTreeRegressor(**est.get_params()).fit(X, U)
    cert = check_invariance(law, mpc.A, mpc.B, K)
    assert not cert.invariant
    cx, viol = invariance_counterexamples(law, mpc.A, mpc.B, K)
    assert len(cx) >= 2 and np.all(viol > 0)
    np.testing.assert_allclose(_outside(K, _step(mpc, law, cx)), viol, atol=1e-7)
    assert viol[0] == pytest.approx(cert.violations.max(), abs=1e-7)
    G = _grid(K, 201)
    assert _outside(K, _step(mpc, law, G)).max() <= viol[0] + 1e-9
    worst, _ = invariance_counterexamples(law, mpc.A, mpc.B, K, spread="worst")
    assert len(worst) < len(cx)


def test_refit_feeds_the_counterexamples_back(case):
    """Round 0's counterexamples join the training set with the MPC's labels and weight 5; the
    refit law keeps every one of them in K (simulated), and K certifies for it; brute force on a
    grid of K agrees. Not feeding them back refits the same law, which still fails there."""
    mpc, K, X, U, est = case
    res = refit_until_certified(est, mpc, X, U, region=K, rounds=4, counterexample_weight=5.0,
                                worst_case=False)
    first, second = res.rounds[0], res.rounds[1]
    assert not first.invariance.invariant and len(first.counterexamples) > 0
    assert first.label_failures == 0
    k = len(first.counterexamples)
    assert second.n_train == len(X) + k
    np.testing.assert_allclose(res.X[len(X):len(X) + k], first.counterexamples)
    np.testing.assert_allclose(res.y[len(X):len(X) + k],
                               [mpc.control(x)[0] for x in first.counterexamples], atol=1e-7)
    np.testing.assert_array_equal(res.sample_weight[len(X):len(X) + k], 5.0)
    assert np.all(_outside(K, _step(mpc, first.estimator, first.counterexamples)) > 1e-9)
    assert np.all(_outside(K, _step(mpc, second.estimator, first.counterexamples)) <= 1e-9)
    assert res.certified and res.rounds[-1].invariance.invariant
    assert _outside(K, _step(mpc, res.estimator, _grid(K, 201))).max() <= 1e-9


def test_refit_reports_worst_case_error_and_stops_at_rounds(case):
    mpc, K, X, U, est = case
    res = refit_until_certified(est, mpc, X, U, region=K, rounds=1)
    assert len(res.rounds) == 1 and not res.certified
    wce = res.rounds[0].worst_case
    assert wce.gap == 0
    G = _grid(K, 61)
    err = np.abs(res.estimator.predict(G) - np.array([mpc.control(x)[0] for x in G]))
    assert err.max() <= wce.value + 1e-7


def test_refit_bad_inputs(case):
    mpc, K, X, U, est = case
    with pytest.raises(ValueError, match="rounds must be a positive integer"):
        refit_until_certified(est, mpc, X, U, region=K, rounds=0)
    with pytest.raises(ValueError, match=r"X must have shape \(n_samples, 2\)"):
        refit_until_certified(est, mpc, X[:, :1], U, region=K)
    with pytest.raises(ValueError, match="y has NaN"):
        refit_until_certified(est, mpc, X, np.where(np.arange(len(U)) == 0, np.nan, U), region=K)
    with pytest.raises(ValueError, match="counterexample_weight must be positive"):
        refit_until_certified(est, mpc, X, U, region=K, counterexample_weight=0)
    with pytest.raises(ValueError, match="spread must be 'vertices' or 'worst'"):
        invariance_counterexamples(est.fit(X, U), mpc.A, mpc.B, K, spread="all")

"""Issue 12, item 1 (the MILP's side): the model and its answer do not depend on units.

The solver sees the scaled problem, so the model itself is the same whatever
the user's units; ``is_optimal`` holds only with a gap at most ``mip_gap``,
computed from the objective of the returned tree and HiGHS's bound; HiGHS's
absolute gap cannot end a solve early; the bounds tightened by a known tree's
objective keep the optimum.
"""

import warnings

import numpy as np
import pytest
from brute_force import best_tree_cost
from test_milp import _problem

from sktree_symbolic import SymbolicTreeRegressor
from sktree_symbolic._tree import Leaf, Split
from sktree_symbolic.basis import make_basis
from sktree_symbolic.solvers import Status, exact, milp, relative_gap, within_gap
from sktree_symbolic.solvers.milp import formulation


def _two_regimes(n=24, seed=7):
    rng = np.random.default_rng(seed)
    X = rng.uniform(0, 1, size=(n, 2))
    y = np.where(X[:, 0] < 0.4, 2 * X[:, 1], 1.5 - X[:, 1]) + 0.05 * rng.normal(size=n)
    return X, y


def test_the_model_is_the_same_in_any_units():
    X, y = _two_regimes()
    kw = dict(prediction_bounds=None, coef_bounds=(-100.0, 100.0), basis=make_basis("linear"))
    # X and y in micro-units (x 1e6): the split penalty scales with y; coef_bound
    # and coef_penalty act per user unit of each coefficient, so the bounds are
    # mapped by hand and the penalty is 0 (one number cannot match columns of
    # different units).
    ref, _ = _problem(X, y, 2, lc=1e-3, lm=0.0, **kw)
    big, _ = _problem(X * 1e6, y * 1e6, 2, lc=1e-3 * 1e6, lm=0.0, **kw)
    big.coef_lower, big.coef_upper = ref.coef_lower, ref.coef_upper
    a, b = formulation.build_model(ref), formulation.build_model(big)
    (A1, lo1, hi1), (A2, lo2, hi2) = a.matrix(), b.matrix()
    assert abs(A1 - A2).max() < 1e-9
    np.testing.assert_allclose(lo1, lo2, atol=1e-9)
    np.testing.assert_allclose(hi1, hi2, atol=1e-9)
    np.testing.assert_allclose(a.cost, b.cost, rtol=1e-12)
    np.testing.assert_allclose(a.upper, b.upper, rtol=1e-9)
    # and the big-Ms are of the order of the scaled targets, not of the units
    assert max(np.max(m) for m in a.big_m) < 1e3


@pytest.mark.parametrize("scale", [1e-6, 1e-3])
def test_tiny_targets_give_the_same_tree_and_an_honest_gap(scale):
    # Today: with y * 1e-6 the MILP said "optimal" with a gap of 1.0 and R2 near 0.
    X, y = _two_regimes(n=18)
    kw = dict(max_depth=2, basis="linear", split_penalty=1e-3 * scale, coef_penalty=1e-4,
              coef_bound=100)
    m = SymbolicTreeRegressor(method="milp", mip_gap=1e-6, **kw).fit(X, y * scale)
    e = SymbolicTreeRegressor(method="exact", **kw).fit(X, y * scale)
    assert m.is_optimal_ and m.mip_gap_ <= 1e-6
    assert m.objective_ == pytest.approx(e.objective_, rel=1e-6)
    np.testing.assert_array_equal(m.tree_.feature, e.tree_.feature)


def test_is_optimal_only_with_a_gap_within_mip_gap():
    X, y = _two_regimes(n=16, seed=3)
    for gap in (1e-1, 1e-6):
        problem, _ = _problem(X, y, 2, None, basis=make_basis("linear"), mip_gap=gap)
        _, report = milp.solve(problem)
        assert report.is_optimal == (report.stats["gap"] <= gap)
        assert report.stats["gap"] == relative_gap(report.objective, report.bound)
        assert report.bound <= report.objective


def _tiny_objective(n=30):
    # a near-perfect fit far from zero: the scaled objective is about 5e-6
    x = np.linspace(0, 1, n)
    y = 1000.0 + np.where(x < 0.55, 0.1 * x, 0.3 - 0.2 * x) + 1e-2 * np.cos(40 * x)
    return x[:, None], y


def test_the_absolute_gap_does_not_end_a_solve_on_a_small_objective():
    X, y = _tiny_objective()
    problem, _ = _problem(X, y, 2, None, coef_bounds=(-2000.0, 2000.0), lc=1e-6, lm=1e-9,
                          basis=make_basis("linear"), mip_gap=1e-4)
    _, report = milp.solve(problem)
    _, reference = exact.solve(problem)
    assert reference.is_optimal and reference.objective < 1e-5  # the scaled objective is tiny
    assert report.is_optimal
    assert report.objective == pytest.approx(reference.objective, rel=2e-4)


def test_with_highs_own_absolute_gap_the_same_solve_is_not_called_optimal():
    # HiGHS's default mip_abs_gap (1e-6) ends this solve at once; the report says so.
    X, y = _tiny_objective()
    problem, _ = _problem(X, y, 2, None, coef_bounds=(-2000.0, 2000.0), lc=1e-6, lm=1e-9,
                          basis=make_basis("linear"), mip_gap=1e-4,
                          solver_options={"mip_abs_gap": 1e-6})
    _, report = milp.solve(problem)
    assert report.message == "Optimal"  # HiGHS's own verdict, but the gap is open:
    assert report.status is Status.HEURISTIC
    assert not report.is_optimal and report.stats["gap"] > 1e-4


def _ramp_and_flat(n=12):
    x = np.linspace(0, 1, n)
    return x[:, None], np.where(x < 0.5, 0.0, 1.0 + 5.0 * (x - 0.5))


def test_bounds_from_the_start_objective_keep_the_optimum():
    # The start is the optimum, so U is tiny; the left leaf's expression is 0 at
    # the right samples, 1 to 3.5 away from their targets. A big-M capped at
    # U / (w_i omega_o) would cut that tree off and raise the bound above it.
    X, y = _ramp_and_flat()
    problem, Phi = _problem(X, y, 1, None, coef_bounds=(-20.0, 20.0), lc=1e-3, lm=1e-4,
                            basis=make_basis("linear"), mip_gap=1e-9)
    expected = best_tree_cost(X, Phi, y, np.ones(len(y)), 1, 1e-3, 1e-4, (-20, 20))
    left, right = np.arange(6), np.arange(6, 12)
    start = Split(feature=0, threshold=0.5, samples=np.arange(12), left=Leaf(samples=left),
                  right=Leaf(samples=right))
    _, report = milp.solve(problem, start=start)
    assert report.stats["start_accepted"]
    to_user = problem.scaling.objective_to_user
    assert to_user(report.bound) <= expected + 1e-9
    assert report.is_optimal and to_user(report.objective) == pytest.approx(expected, abs=1e-9)
    # the start tightened the coefficient bounds (U / (omega lambda_k)) and capped e
    model = formulation.build_model(problem, upper_objective=report.objective)
    assert np.all(model.coef_upper < problem.coef_upper)
    assert np.all(np.isfinite(model.error_upper))


def test_features_of_magnitude_1e8_give_no_leak_error_and_no_false_optimum():
    # Today: "leaks through its integrality tolerance" or a tree 5x worse called optimal.
    X, y = _two_regimes()
    Xb = 1e7 + 9e7 * X
    kw = dict(max_depth=2, basis="linear", split_penalty=1e-3, coef_penalty=1e-4)
    exact = SymbolicTreeRegressor(method="exact", **kw).fit(Xb, y)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        loose = SymbolicTreeRegressor(method="milp", mip_gap=1e-6, **kw).fit(Xb, y)
    assert any("Narrow coef_bound or set prediction_bounds" in str(w.message) for w in caught)
    # coef_bound=100 on a 1e8 column allows predictions of 1e10: a huge big-M.
    # The MILP first solves within trusted coefficient bounds and starts the
    # full model from that tree: it finds the optimum, and says so honestly.
    assert loose.objective_ == pytest.approx(exact.objective_, rel=1e-6)
    if not loose.is_optimal_:
        assert loose.mip_gap_ > 1e-6
    bounded = SymbolicTreeRegressor(method="milp", mip_gap=1e-6, prediction_bounds=(-10, 10),
                                    **kw).fit(Xb, y)
    ref = SymbolicTreeRegressor(method="exact", prediction_bounds=(-10, 10), **kw).fit(Xb, y)
    assert bounded.is_optimal_
    assert bounded.objective_ == pytest.approx(ref.objective_, rel=1e-6)


def test_mip_gap_zero_is_proven_by_axis_and_oblique_models_alike():
    """Issue 28 item 6, the rule itself: HiGHS proves the optimum with mip_rel_gap=0, and
    the tree's objective recomputed by the leaf LPs lies up to 1e-13 above its bound; both
    MILPs call that optimal (one rule, solvers.within_gap), with the exact search's
    objective."""
    X, y = _two_regimes(n=20, seed=0)
    for split_type in ("axis", "oblique"):
        problem, _ = _problem(X, y, 1, None, coef_bounds=(-50.0, 50.0), lc=1e-3, lm=1e-3,
                              basis=make_basis("linear"), mip_gap=0.0, split_type=split_type)
        _, report = milp.solve(problem)
        assert report.message == "Optimal" and report.status is Status.OPTIMAL
        assert report.is_optimal and report.stats["gap"] == 0.0, split_type
        if split_type == "axis":
            _, reference = exact.solve(problem)
            assert reference.is_optimal
            assert report.objective == pytest.approx(reference.objective, abs=1e-12)


def test_gap_rule_closes_noise_only():
    # a noise-level difference is closed, on any objective; a real one is not, even on a
    # small objective (the absolute floor is 1e-9 of the scaled objective's order, 1)
    assert relative_gap(0.04, 0.04 - 5e-14) == 0.0 and within_gap(0.04, 0.04 - 5e-14, 0.0)
    assert relative_gap(0.0, -1e-12) == 0.0
    assert relative_gap(1e-5, 1e-5 - 1e-8) == pytest.approx(1e-3)
    assert not within_gap(1e-5, 1e-5 - 1e-8, 1e-4) and within_gap(1e-5, 1e-5 - 1e-8, 1e-3)
    assert relative_gap(1.0, None) == np.inf and relative_gap(0.0, -1e-6) == np.inf
    assert within_gap(1.0, 1.0 - 1e-4, 1e-4)  # exactly at the requested gap

"""Issue 28 item 5: features far from 0 against their spread (offset by 1e9).

The split searches, axis and oblique, work on the centred, scaled features of
:class:`~sktree_symbolic._problem.TreeProblem` and map their splits back from the
samples, so on an offset-invariant problem (constant leaves, or free affine ones)
the tree does not depend on the offset. A basis whose functions become almost
constant on such data is refused up front, for every method alike; and the post-fit
check that the polished tree costs what the solver said speaks of the solver that
ran (leaf LPs after the searches, MILP tolerances after a MILP).
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from sktree_symbolic import SymbolicTreeRegressor
from sktree_symbolic.solvers import exact, greedy


def _data(n=80, seed=0):
    rng = np.random.default_rng(seed)
    X = rng.uniform(-1, 1, (n, 2))
    y = np.where(X @ [1.0, 0.6] > 0.1, 1.0, -1.0) + 0.3 * (X[:, 0] > -0.5) + 0.1 * np.sin(5 * X[:, 1])
    return X, y


def _same_fit(ref, model, X, offset):
    np.testing.assert_array_equal(model.apply(X + offset), ref.apply(X))
    np.testing.assert_array_equal(model.tree_.feature, ref.tree_.feature)
    assert model.objective_ == pytest.approx(ref.objective_, rel=1e-9, abs=1e-12)
    internal = ~ref.tree_.is_leaf
    # X + offset is X rounded to the offset's ulps: the normal (from the spans) moves as much
    ulp = np.spacing(np.max(np.abs(offset)))
    np.testing.assert_allclose(model.tree_.split_normal[internal], ref.tree_.split_normal[internal],
                               atol=8 * ulp / np.ptp(X, axis=0).min())


@pytest.mark.parametrize("offset", [1e9, 1e12, (1e9, -3e8)])
def test_oblique_greedy_tree_does_not_depend_on_an_offset(offset):
    X, y = _data()
    offset = np.asarray(offset, dtype=float)
    kw = dict(max_depth=2, basis="constant", method="greedy", split_type="oblique")
    ref = SymbolicTreeRegressor(**kw).fit(X, y)
    assert ref.tree_.is_oblique.any()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        model = SymbolicTreeRegressor(**kw).fit(X + offset, y)
    _same_fit(ref, model, X, offset)
    np.testing.assert_array_equal(model.predict(X + offset), ref.predict(X))
    # each oblique threshold is the un-offset one moved by a . offset (to the offset's ulps)
    for n in np.flatnonzero(ref.tree_.is_oblique):
        a = model.tree_.split_normal[n]
        shift = float(np.sum(a * np.broadcast_to(offset, a.shape)))
        assert model.tree_.threshold[n] - shift == pytest.approx(ref.tree_.threshold[n],
                                                                 abs=1e-15 * abs(shift) * 64)


def test_oblique_greedy_with_free_affine_leaves_does_not_depend_on_an_offset():
    # affine leaves with unbounded coefficients: the intercept takes the offset, so the
    # problem is the same; 1e6 against a spread of 2 leaves the basis well apart
    X, y = _data(60, seed=1)
    kw = dict(max_depth=2, basis="linear", method="greedy", split_type="oblique",
              coef_bound=1e12, coef_penalty=0.0)
    ref = SymbolicTreeRegressor(**kw).fit(X, y)
    model = SymbolicTreeRegressor(**kw).fit(X + 1e6, y)
    np.testing.assert_array_equal(model.apply(X + 1e6), ref.apply(X))
    assert model.objective_ == pytest.approx(ref.objective_, rel=1e-7)
    np.testing.assert_allclose(model.predict(X + 1e6), ref.predict(X), atol=1e-6)


def test_oblique_milp_does_not_depend_on_an_offset():
    X, y = _data(12)
    kw = dict(max_depth=1, basis="constant", method="milp", split_type="oblique", mip_gap=0.0,
              split_penalty=1e-3)
    ref = SymbolicTreeRegressor(**kw).fit(X, y)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        model = SymbolicTreeRegressor(**kw).fit(X + 1e9, y)
    assert ref.is_optimal_ and model.is_optimal_
    assert model.tree_.is_oblique[0]
    _same_fit(ref, model, X, 1e9)


@pytest.mark.parametrize("method, split_type", [("greedy", "oblique"), ("greedy", "axis"),
                                                ("exact", "axis"), ("milp", "oblique")])
def test_almost_constant_basis_functions_are_refused_for_every_method(method, split_type):
    # at 1e9 +- 1, x0 and x1 are the constant to 2e-9: before, the leaf LPs disagreed by
    # 10-200 % between two solves of one leaf (a "MIP tolerance" error in fits without a
    # MIP), or gave trees thousands of times worse than at 0 without a word
    X, y = _data(30)
    model = SymbolicTreeRegressor(max_depth=1, basis="linear", method=method, split_type=split_type)
    with pytest.raises(ValueError) as info:
        model.fit(X + 1e9, y)
    message = str(info.value)
    assert message.startswith("The basis functions ['1', 'x0', 'x1'] are almost constant on "
                              "the training data: e.g. 'x")
    assert "Features [0, 1] lie far from 0 against their spread (e.g. feature " in message
    assert "Centre the features before fitting (e.g. X - X.mean(axis=0)" in message
    assert "mip" not in message.lower()
    # the same data centred fits
    SymbolicTreeRegressor(max_depth=1, basis="linear", method=method,
                          split_type=split_type).fit(X + 1e9 - (X + 1e9).mean(axis=0), y)


def test_one_almost_constant_function_alone_is_a_constant():
    from sktree_symbolic import FunctionBasis

    X, y = _data(30)
    # 'x0' alone, no constant: one column is well scaled whatever its offset
    basis = FunctionBasis(["x"], include_constant=False)
    far = SymbolicTreeRegressor(max_depth=1, basis=basis, method="exact").fit(X[:, :1] + 1e9, y)
    assert far.tree_.coef[far.tree_.is_leaf].any()


def _understating(solve):
    """``solve`` whose report claims a tenth less than the tree costs."""
    def wrapped(problem, *, start=None):
        root, report = solve(problem, start=start)
        report.objective *= 0.9
        if report.bound is not None:
            report.bound = min(report.bound, report.objective)
        return root, report
    return wrapped


def test_the_objective_check_after_a_search_speaks_of_leaf_lps(monkeypatch):
    X, y = _data(30)
    monkeypatch.setattr(exact, "solve", _understating(exact.solve))
    with pytest.raises(RuntimeError) as info:
        SymbolicTreeRegressor(max_depth=1, basis="linear", method="exact").fit(X, y)
    message = str(info.value)
    assert "the 'exact' solver reported for the same partition: solved twice on the same " \
           "samples, a leaf LP stopped at different costs, so the leaf LPs are " \
           "ill-conditioned" in message
    assert "mip" not in message.lower()


def test_a_greedy_tree_whose_leaf_lps_disagree_is_kept_with_a_warning(monkeypatch):
    X, y = _data(30)
    monkeypatch.setattr(greedy, "solve", _understating(greedy.solve))
    with pytest.warns(RuntimeWarning, match="the 'greedy' solver reported for the same partition: "
                                            "solved twice on the same samples") as caught:
        model = SymbolicTreeRegressor(max_depth=2, basis="linear", method="greedy").fit(X, y)
    assert not any("mip" in str(w.message).lower() for w in caught)
    monkeypatch.undo()
    ref = SymbolicTreeRegressor(max_depth=2, basis="linear", method="greedy").fit(X, y)
    assert model.objective_ == ref.objective_  # the polished tree's own cost
    assert not model.is_optimal_


def test_the_objective_check_after_a_milp_speaks_of_its_tolerances(monkeypatch):
    from sktree_symbolic.solvers import milp

    X, y = _data(12)
    monkeypatch.setattr(milp, "solve", _understating(milp.solve))
    with pytest.raises(RuntimeError, match=r"the 'highs' solver reported for the same partition: "
                                           r"the MILP solver's solution leaks through its "
                                           r"tolerances\. Tighten them, e\.g\. method=MILP\("
                                           r"options=\{'mip_feasibility_tolerance'"):
        SymbolicTreeRegressor(max_depth=1, basis="constant", method="milp",
                              split_type="oblique").fit(X, y)


def test_greedy_fit_near_the_limit_completes():
    # offset 1e8 (x0, x1 vary by 2e-8 of their size): accepted; one leaf LP here costs more
    # when re-solved than when the search scored it, which raised "tighten
    # mip_feasibility_tolerance" before; a greedy tree is kept with its own cost now
    rng = np.random.default_rng(2)
    X = rng.uniform(-1, 1, (40, 2))
    y = np.sin(3 * X[:, 0]) + X[:, 1] ** 2 + 0.1 * rng.normal(size=40)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        model = SymbolicTreeRegressor(max_depth=2, basis="linear", method="greedy",
                                      split_type="oblique").fit(X + 1e8, y)
    assert not any("mip_feasibility_tolerance" in str(w.message) for w in caught)
    mae = np.abs(model.predict(X + 1e8) - y).mean()
    assert model.objective_ >= mae  # MAE plus the coefficient penalty
